"""
ROS subcommands: ``up``, ``mode``, ``watch``, ``state``.

rclpy is imported only here, inside the command functions, so the rest of the CLI starts
without it.
"""
from __future__ import annotations

import time

from . import graph_link
from .common import add_machine_file_argument, CliError, dumps, eprint, usage_error
from ..core import modes


def add_arguments(sub) -> None:
    up = sub.add_parser('up', help='bring the whole node graph up and spin until Ctrl-C',
                        description='Start the node graph (plant, slave controller, learning '
                                    'supervisor, performance monitor). By default all nodes '
                                    'run in this process; --processes starts one process '
                                    'per node.')
    up.add_argument('--processes', action='store_true', help='one process per node')
    up.add_argument('--realtime', action='store_true',
                    help='run the servo clock at wall-clock speed (default: lock step, '
                         'as fast as the graph goes)')
    up.add_argument('--params-file', metavar='YAML', help='ROS parameters file for all nodes')
    up.add_argument('--namespace', default='', help='namespace for the nodes')
    add_machine_file_argument(up)

    m = sub.add_parser('mode', help='set the compensation mode of a running graph')
    m.add_argument('mode', choices=modes.names())
    m.add_argument('--timeout-s', type=float, default=5.0,
                   help='how long to wait for the graph (default 5 s)')
    m.add_argument('--namespace', default='', help="the graph's namespace")

    w = sub.add_parser('watch', help='print live indicators from /diagnostics',
                       description='Print each DiagnosticArray on /diagnostics (the '
                                   'equivalent of `ros2 topic echo /diagnostics`).')
    w.add_argument('--count', type=int, default=0,
                   help='stop after this many messages (default 0: until Ctrl-C)')
    w.add_argument('--timeout-s', type=float, default=0.0,
                   help='give up after this long without a message (default 0: never)')
    w.add_argument('--filter', metavar='TEXT', help='only statuses whose name contains TEXT')
    w.add_argument('--json', action='store_true', help='one JSON object per message')

    s = sub.add_parser('state', help='print the state of a running graph')
    s.add_argument('--timeout-s', type=float, default=5.0,
                   help='how long to wait for the graph (default 5 s)')
    s.add_argument('--namespace', default='', help="the graph's namespace")
    s.add_argument('--json', action='store_true', help='print JSON')


# --------------------------------------------------------------------------------- up

def cmd_up(args) -> int:
    if args.processes:
        return graph_link.up_processes(args)
    mod = graph_link.require_graph_module()
    return graph_link.up_in_process(mod, args)


# ------------------------------------------------------------------------------- mode

def cmd_mode(args) -> int:
    client = graph_link.find_graph(args.timeout_s, required=True, namespace=args.namespace)
    try:
        message = graph_link.set_mode(client, args.mode)
    finally:
        graph_link.close(client)
    print(message or f'compensation mode set to {args.mode}')
    return 0


# ------------------------------------------------------------------------------ state

def cmd_state(args) -> int:
    client = graph_link.find_graph(args.timeout_s, required=True, namespace=args.namespace)
    try:
        state = graph_link.state(client)
    finally:
        graph_link.close(client)
    print(dumps(state) if args.json else format_state(state))
    return 0


# Long or bulky entries of the latched states that the text view leaves to --json.
_STATE_SKIP = ('program_info', 'x_per_reversal', 'y_per_reversal', 'pulse_channels')


def format_state(state: dict) -> str:
    lines = [f"namespace  {state['namespace']}",
             'nodes      ' + ', '.join(state['nodes'])]
    for node, values in state['parameters'].items():
        lines.append(f'{node} parameters: ' + ', '.join(f'{k} = {v}' for k, v in values.items()))
    for node, st in (state.get('states') or {}).items():
        if not isinstance(st, dict):
            lines.append(f'{node}: {st}')
            continue
        lines.append(f'{node}:')
        for k, v in st.items():
            if k in _STATE_SKIP or v in ('', None):
                continue
            if isinstance(v, float):
                v = f'{v:.6g}'
            lines.append(f'    {k}: {v}')
    return '\n'.join(lines)


# ------------------------------------------------------------------------------ watch

def format_diagnostics(msg, name_filter: str | None = None) -> str:
    """Format a DiagnosticArray as text: a block per status, values as sent (units in the keys)."""
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    levels = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
    lines = [f'--- t = {stamp:.3f} s']
    for st in msg.status:
        if name_filter and name_filter not in st.name:
            continue
        level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, 'little')
        hw = f' [{st.hardware_id}]' if st.hardware_id else ''
        lines.append(f'{st.name}{hw}: {levels.get(level, level)} {st.message}'.rstrip())
        width = max((len(kv.key) for kv in st.values), default=0)
        for kv in st.values:
            lines.append(f'    {kv.key.ljust(width)}  {kv.value}')
    return '\n'.join(lines)


def diagnostics_dict(msg, name_filter: str | None = None) -> dict:
    out = {'stamp_s': msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 'status': []}
    for st in msg.status:
        if name_filter and name_filter not in st.name:
            continue
        level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, 'little')
        out['status'].append({'name': st.name, 'hardware_id': st.hardware_id, 'level': level,
                              'message': st.message,
                              'values': {kv.key: kv.value for kv in st.values}})
    return out


def cmd_watch(args) -> int:
    if args.count < 0 or args.timeout_s < 0:
        raise usage_error('--count and --timeout-s must be >= 0')
    from ..nodes import ros_context
    with ros_context() as ctx:
        return _watch(ctx, args)


def _watch(ctx, args) -> int:
    import json

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from diagnostic_msgs.msg import DiagnosticArray

    node = Node('cnc_friction_watch', context=ctx)
    state = {'n': 0, 'last': time.monotonic()}

    def on_msg(msg):
        state['n'] += 1
        state['last'] = time.monotonic()
        if args.json:
            print(json.dumps(diagnostics_dict(msg, args.filter)), flush=True)
        else:
            print(format_diagnostics(msg, args.filter), flush=True)

    # /diagnostics is absolute by convention; depth 10 like ros2 topic echo.
    node.create_subscription(DiagnosticArray, '/diagnostics', on_msg, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    eprint('watch: listening on /diagnostics (Ctrl-C to stop)')
    try:
        while ctx.ok():
            ex.spin_once(timeout_sec=0.2)
            if args.count and state['n'] >= args.count:
                break
            if args.timeout_s and time.monotonic() - state['last'] > args.timeout_s:
                raise CliError(f'no message on /diagnostics for {args.timeout_s:g} s')
    except KeyboardInterrupt:
        pass
    finally:
        ex.remove_node(node)
        node.destroy_node()
    return 0
