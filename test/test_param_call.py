"""`cnc-friction param` and `call` on a running graph: known answers, refusals, round trip."""
import ast
import json
import os
import re

from cnc_friction.cli import graph_link
from cnc_friction.cli.main import main
from cnc_friction.cli.param_cmd import full_name, parse_value, yaml_value
from cnc_friction.nodes import NODE_NAMES
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context

PLANT = '/worktable_plant'
STEP = 'drift.step_coulomb_scale'
CIRCLE = ['run', 'circle', '--radius-mm', '5', '--json']


@pytest.fixture
def graph_factory(monkeypatch, domain_id):
    """Bring up graphs (in this process) on the test's domain; all shut down at the end."""
    if graph_link.graph_module() is None:
        pytest.skip('no graph module')
    # The CLI's own contexts join the test's domain through the environment.
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    mod = graph_link.graph_module()
    made = []

    def bring_up(namespace, **kwargs):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        made.append((mod.bring_up(namespace=namespace, context=ctx, **kwargs), ctx))
        return made[-1][0]

    yield bring_up
    for graph, ctx in made:
        graph.shutdown()
        rclpy.try_shutdown(context=ctx)


def _run(capfd, argv):
    code = main(argv)
    out, err = capfd.readouterr()
    return code, out, err


def _json(capfd, argv):
    code, out, err = _run(capfd, argv)
    assert code == 0, err
    return json.loads(out)


def _trigger_response(out):
    match = re.search(r'Trigger_Response\(success=(True|False), message=(.*)\)\s*$', out, re.S)
    assert match, out
    return match.group(1) == 'True', ast.literal_eval(match.group(2))


def test_param_set_get_call_on_a_graph(graph_factory, capfd):
    ns = f'/test_param_{os.getpid()}'
    graph_factory(ns, parameter_overrides_by_node={'worktable_plant': {'publish_clock': False}})
    plant = ns + PLANT
    base = _json(capfd, CIRCLE + ['--graph', '--namespace', ns])

    code, out, err = _run(capfd, ['param', 'set', plant, STEP, '1.4'])
    assert (code, out) == (0, 'Set parameter successful\n'), err
    code, out, _ = _run(capfd, ['param', 'get', plant, STEP])
    assert (code, out) == (0, 'Double value is: 1.4\n')

    # The next circle runs with 1.4 x the Coulomb friction: the core's answer for it.
    stepped = _json(capfd, CIRCLE + ['--graph', '--namespace', ns])
    core = _json(capfd, CIRCLE + ['--embedded', '--set', f'plant.{STEP}=1.4'])
    assert stepped['indicators'] == core['indicators']
    assert stepped['indicators'] != base['indicators']
    assert (stepped['indicators']['x_contour_error_peak_um']
            > base['indicators']['x_contour_error_peak_um'])

    # Refused (above the declared range; an int for a double, as ros2 param sends it):
    # the node's reason, exit 1, the parameter unchanged.
    for bad, reason in (('9.0', 'out of range'), ('2', 'Wrong parameter type')):
        code, out, err = _run(capfd, ['param', 'set', plant, STEP, bad])
        assert code == 1 and out == ''
        assert 'Set parameter failed: ' in err and reason in err
        assert 'Traceback' not in err
    code, out, _ = _run(capfd, ['param', 'get', 'worktable_plant', STEP, '--namespace', ns,
                                '--hide-type'])
    assert (code, out) == (0, '1.4\n')

    # call: the monitor's Trigger answers with the indicators of the last motion.
    code, out, _ = _run(capfd, ['call', f'{ns}/performance_monitor/get_indicators'])
    assert code == 0
    assert out.startswith('requester: making request: std_srvs.srv.Trigger_Request()\n')
    success, message = _trigger_response(out)
    assert success
    got = json.loads(message)
    assert got['motion_id'] == stepped['graph_monitor_indicators']['motion_id']
    assert got['x_contour_error_peak_um'] == stepped['indicators']['x_contour_error_peak_um']
    # A Trigger that refuses: success False is printed and the exit code says so.
    code, out, _ = _run(capfd, ['call', 'slave_controller/reset_fault', '--namespace', ns])
    success, message = _trigger_response(out)
    assert code == (0 if success else 1) and message

    # Not a Trigger service, and a name that is not one: usage errors, nothing called.
    code, _, err = _run(capfd, ['call', f'{plant}/get_parameters'])
    assert code == 2 and 'rcl_interfaces/srv/GetParameters' in err
    code, _, err = _run(capfd, ['param', 'get', f'{plant}/', STEP])
    assert code == 2 and 'not a node or service name' in err


def test_param_dump_round_trips_through_params_file(graph_factory, capfd, tmp_path):
    ns = f'/test_dump_{os.getpid()}'
    first = graph_factory(ns, parameter_overrides_by_node={
        'worktable_plant': {'publish_clock': False, STEP: 1.25},
        'learning_supervisor': {'learning.auto_relearn': True}})
    files = []
    for node in NODE_NAMES:
        path = tmp_path / f'{node}.yaml'
        code, _, err = _run(capfd, ['param', 'dump', f'{ns}/{node}', '--output', str(path)])
        assert code == 0, err
        files.append(str(path))
    first.shutdown()

    graph_factory(ns, params_files=files)
    for node, path in zip(NODE_NAMES, files):
        code, out, err = _run(capfd, ['param', 'dump', node, '--namespace', ns])
        assert code == 0, err
        assert out == open(path, encoding='utf-8').read()
    code, out, _ = _run(capfd, ['param', 'get', f'{ns}/learning_supervisor',
                                'learning.auto_relearn'])
    assert out == 'Boolean value is: True\n'
    code, out, _ = _run(capfd, ['param', 'get', f'{ns}{PLANT}', STEP, '--hide-type'])
    assert out == '1.25\n'
    code, out, _ = _run(capfd, ['param', 'list', f'{ns}{PLANT}'])
    assert f'  {STEP}\n' in out


@pytest.mark.parametrize('text, kind, attr, value', [
    ('1.4', ParameterType.PARAMETER_DOUBLE, 'double_value', 1.4),
    ('3', ParameterType.PARAMETER_INTEGER, 'integer_value', 3),
    ('true', ParameterType.PARAMETER_BOOL, 'bool_value', True),
    ('pulse', ParameterType.PARAMETER_STRING, 'string_value', 'pulse'),
    ('"1.4"', ParameterType.PARAMETER_STRING, 'string_value', '1.4'),
    ('[0.0, 0.01]', ParameterType.PARAMETER_DOUBLE_ARRAY, 'double_array_value', [0.0, 0.01]),
    ('[a, b]', ParameterType.PARAMETER_STRING_ARRAY, 'string_array_value', ['a', 'b']),
])
def test_values_parse_as_ros2_param(text, kind, attr, value):
    parsed = parse_value(text)
    assert parsed.type == kind
    got = getattr(parsed, attr)
    assert (list(got) if isinstance(value, list) else got) == value


def test_names_and_yaml_forms():
    assert full_name('worktable_plant', 'cnc1') == '/cnc1/worktable_plant'
    assert full_name('/cnc1/worktable_plant', 'other') == '/cnc1/worktable_plant'
    assert full_name('slave_controller/reset_fault') == '/slave_controller/reset_fault'
    assert [yaml_value(v) for v in (1e-07, 2.0, 3, True, 'on', [], [1.5])] == [
        '1.0e-07', '2.0', '3', 'true', '"on"', '[]', '[1.5]']
