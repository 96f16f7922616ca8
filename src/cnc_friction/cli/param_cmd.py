"""
``param`` and ``call``: what ``ros2 param`` and ``ros2 service call`` do, without ros2cli.

Any node of any graph, in any namespace, through the standard services every rclpy node
has (rcl_interfaces ListParameters, GetParameters, SetParameters) and the std_srvs Trigger
services of this project's nodes. A value is parsed as ``ros2 param set`` parses it (YAML
scalar rules: ``1.4`` is a double, ``1`` an integer, ``true`` a bool, ``[1.0, 2.0]`` a double
array, anything else a string). rclpy is imported only inside the commands.
"""
from __future__ import annotations

import os
import sys

from .common import CliError, usage_error

TRIGGER_TYPE = 'std_srvs/srv/Trigger'

# ros2param's labels, so the output reads as `ros2 param get` prints it.
_LABELS = {
    'PARAMETER_BOOL': ('Boolean value is:', 'bool_value'),
    'PARAMETER_INTEGER': ('Integer value is:', 'integer_value'),
    'PARAMETER_DOUBLE': ('Double value is:', 'double_value'),
    'PARAMETER_STRING': ('String value is:', 'string_value'),
    'PARAMETER_BYTE_ARRAY': ('Byte values are:', 'byte_array_value'),
    'PARAMETER_BOOL_ARRAY': ('Boolean values are:', 'bool_array_value'),
    'PARAMETER_INTEGER_ARRAY': ('Integer values are:', 'integer_array_value'),
    'PARAMETER_DOUBLE_ARRAY': ('Double values are:', 'double_array_value'),
    'PARAMETER_STRING_ARRAY': ('String values are:', 'string_array_value'),
}


def add_arguments(sub) -> list:
    """Add ``param`` (list/get/set/dump) and ``call``; returns every parser added."""
    p = sub.add_parser(
        'param', help='list, get, set or dump the parameters of a node',
        description='The parameters of any node of a running graph, through its standard '
                    'parameter services (as `ros2 param`). NODE is a node name, absolute '
                    '(/cnc1/worktable_plant) or relative to --namespace.')
    verbs = p.add_subparsers(dest='verb', metavar='VERB', required=True)
    lst = verbs.add_parser('list', help="the node's parameter names")
    get = verbs.add_parser('get', help='one parameter, with its type')
    put = verbs.add_parser('set', help='set one parameter (the node may refuse, with a reason)')
    dump = verbs.add_parser('dump', help='all parameters as a params YAML that '
                                         '--params-file takes back')
    for verb in (lst, get, put, dump):
        verb.add_argument('node', metavar='NODE')
    for verb in (get, put):
        verb.add_argument('name', metavar='NAME')
    put.add_argument('value', metavar='VALUE', help='YAML scalar or flow list, as ros2 param')
    get.add_argument('--hide-type', action='store_true', help='print the value only')
    dump.add_argument('--output', metavar='FILE',
                      help='write the YAML to FILE (default: stdout)')
    c = sub.add_parser(
        'call', help='call a std_srvs/Trigger service of a node',
        description='Call NODE/SERVICE (a std_srvs/srv/Trigger service such as '
                    'learning_supervisor/start_learning, slave_controller/emergency_stop, '
                    'slave_controller/reset_fault) and print the response as `ros2 service '
                    'call` does. Exit code 1 when the response says success=False.')
    c.add_argument('service', metavar='NODE/SERVICE')
    parsers = [lst, get, put, dump, c]
    for q in parsers:
        q.add_argument('--namespace', default='',
                       help='namespace of a relative NODE (default: the root)')
        q.add_argument('--timeout-s', type=float, default=5.0,
                       help='how long to wait for the node (default 5 s)')
    lst.set_defaults(func=cmd_param_list)
    get.set_defaults(func=cmd_param_get)
    put.set_defaults(func=cmd_param_set)
    dump.set_defaults(func=cmd_param_dump)
    c.set_defaults(func=cmd_call)
    return [p] + parsers


# ----------------------------------------------------------------------------- names

def full_name(name: str, namespace: str = '') -> str:
    """Return the fully qualified name of NODE or NODE/SERVICE; refuse a malformed one."""
    name = name.strip()
    if not name or name.endswith('/') or '//' in name:
        raise usage_error(f'not a node or service name: {name!r}')
    if not name.startswith('/'):
        ns = namespace.strip().strip('/')
        name = f'/{ns}/{name}' if ns else f'/{name}'
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.exceptions import InvalidTopicNameException
    try:
        validate_full_topic_name(name)
    except InvalidTopicNameException:
        raise usage_error(f'not a valid ROS name: {name!r}') from None
    return name


# --------------------------------------------------------------------------- session

class Session:
    """An rclpy context and node of their own, spun only inside each call."""

    def __init__(self, timeout_s: float):
        if not timeout_s > 0.0:
            raise usage_error('--timeout-s must be > 0')
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from ..nodes import init_context

        self.timeout_s = timeout_s
        self.context = Context()
        # Discovery on this host unless told otherwise, as for every other command.
        init_context(self.context)
        self.node = Node(f'cnc_friction_cli_{os.getpid()}', context=self.context,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        import rclpy
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def call(self, srv_type, service: str, request):
        """Return the response of ``service``; CliError when absent or silent."""
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=self.timeout_s):
                raise CliError(f'service {service} not available within {self.timeout_s:g} s '
                               f'(is the node running, in this namespace and ROS domain?)')
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=self.timeout_s)
            if not future.done():
                raise CliError(f'no answer from {service} within {self.timeout_s:g} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def service_type(self, service: str) -> str | None:
        """Return the type of ``service`` once discovered (None: not within the timeout)."""
        import time
        end = time.monotonic() + self.timeout_s
        while True:
            for name, types in self.node.get_service_names_and_types():
                if name == service and types:
                    return types[0]
            if time.monotonic() >= end:
                return None
            self.executor.spin_once(timeout_sec=0.05)

    def parameter_names(self, node: str) -> list:
        from rcl_interfaces.srv import ListParameters
        response = self.call(ListParameters, f'{node}/list_parameters',
                             ListParameters.Request(depth=0))
        return sorted(response.result.names)

    def parameter_values(self, node: str, names: list) -> list:
        from rcl_interfaces.srv import GetParameters
        response = self.call(GetParameters, f'{node}/get_parameters',
                             GetParameters.Request(names=list(names)))
        return list(response.values)


# ---------------------------------------------------------------------------- values

def type_name(value) -> str:
    from rcl_interfaces.msg import ParameterType
    for attr in dir(ParameterType):
        if attr.startswith('PARAMETER_') and getattr(ParameterType, attr) == value.type:
            return attr
    return f'type {value.type}'


def python_value(value):
    """Return a ParameterValue as Python: arrays as lists, NOT_SET as None."""
    label = _LABELS.get(type_name(value))
    if label is None:
        return None
    got = getattr(value, label[1])
    return list(got) if not isinstance(got, (bool, int, float, str)) else got


def parse_value(text: str):
    """Return the ParameterValue ``ros2 param set`` sends for ``text`` (YAML scalar rules)."""
    from rclpy.parameter import get_parameter_value
    try:
        value = get_parameter_value(text)
    except Exception:   # YAML that is not a scalar or list (e.g. a mapping): ros2 fails too
        raise usage_error(f'VALUE {text!r} is neither a YAML scalar nor a flow list') from None
    if not isinstance(value.string_value, str):
        raise usage_error(f'VALUE {text!r} is neither a YAML scalar nor a flow list')
    return value


def yaml_value(value) -> str:
    """Return one value as a params file holds it (nodes.config_files.yaml_value)."""
    from ..nodes.launch.config_files import yaml_value as config_yaml_value
    try:
        return config_yaml_value(value)
    except TypeError:
        raise CliError(f'no params-file form for {value!r}') from None


def dump_yaml(node: str, values: dict) -> str:
    """
    Return a params file of ``node`` with ``values`` (name -> Python value).

    An empty list is written as a comment: rcl's params-file parser reads ``[]`` as a value
    without type (NOT_SET), which would replace the node's typed empty default.
    """
    lines = [f'{node}:', '  ros__parameters:']
    for name in sorted(values):
        value = values[name]
        if value == []:
            lines.append(f'    # {name}: []  (the default; rcl cannot type an empty list)')
        elif value is not None:
            lines.append(f'    {name}: {yaml_value(value)}')
    return '\n'.join(lines) + '\n'


# -------------------------------------------------------------------------- commands

def cmd_param_list(args) -> int:
    node = full_name(args.node, args.namespace)
    with Session(args.timeout_s) as session:
        for name in session.parameter_names(node):
            print(f'  {name}')
    return 0


def cmd_param_get(args) -> int:
    node = full_name(args.node, args.namespace)
    with Session(args.timeout_s) as session:
        values = session.parameter_values(node, [args.name])
    # rclpy answers an undeclared name with no value at all, rclcpp with NOT_SET.
    kind = type_name(values[0]) if values else None
    if kind not in _LABELS:
        raise CliError(f'parameter {args.name!r} not set on {node}')
    shown = python_value(values[0])
    print(shown if args.hide_type else f'{_LABELS[kind][0]} {shown}')
    return 0


def cmd_param_set(args) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    node = full_name(args.node, args.namespace)
    request = SetParameters.Request(
        parameters=[Parameter(name=args.name, value=parse_value(args.value))])
    with Session(args.timeout_s) as session:
        response = session.call(SetParameters, f'{node}/set_parameters', request)
    (result,) = response.results
    if not result.successful:
        # The node's own reason: range, type, or an unknown name; nothing was changed.
        raise CliError('Set parameter failed' + (f': {result.reason}' if result.reason else ''))
    print('Set parameter successful' + (f': {result.reason}' if result.reason else ''))
    return 0


def cmd_param_dump(args) -> int:
    node = full_name(args.node, args.namespace)
    with Session(args.timeout_s) as session:
        names = session.parameter_names(node)
        values = session.parameter_values(node, names)
    text = dump_yaml(node, {n: python_value(v) for n, v in zip(names, values)})
    if not args.output:
        sys.stdout.write(text)
        return 0
    try:
        directory = os.path.dirname(os.path.abspath(args.output))
        os.makedirs(directory, exist_ok=True)
        with open(args.output, 'w', encoding='utf-8') as fh:
            fh.write(text)
    except OSError as exc:
        raise CliError(f'cannot write {args.output}: {exc.strerror or exc}') from None
    print(f'wrote {len(names)} parameters of {node} to {args.output}')
    return 0


def cmd_call(args) -> int:
    service = full_name(args.service, args.namespace)
    if service.count('/') < 2:
        raise usage_error(f'expected NODE/SERVICE, got {args.service!r}')
    from std_srvs.srv import Trigger

    with Session(args.timeout_s) as session:
        kind = session.service_type(service)
        if kind is None:
            raise CliError(f'service {service} not found within {args.timeout_s:g} s')
        if kind != TRIGGER_TYPE:
            raise usage_error(f'{service} is a {kind} service; call takes {TRIGGER_TYPE} '
                              'services only')
        request = Trigger.Request()
        print(f'requester: making request: {_repr(request)}\n')
        response = session.call(Trigger, service, request)
    print(f'response:\n{_repr(response)}\n')
    return 0 if response.success else 1


def _repr(msg) -> str:
    # What ros2 service call prints: the message's repr (it names the package).
    return repr(msg)
