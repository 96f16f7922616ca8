"""
Bad input anywhere gets a clear refusal and changes nothing.

Property-based (hypothesis, derandomized so every run tries the same cases): corrupted
motion programs sent to the slave, refused parameter sets on every node, inconsistent
pulse arrays and learning settings, and service calls in the wrong state. Each must be
refused with a reason, leave the machine where it was (the plant's state and sample counter
unchanged) and the parameters as they were; a good program afterwards gives the core
runner's numbers.

One in-process graph for the module (its own rclpy Context, ROS domain and namespace), so
the suite stays fast.
"""
import dataclasses
import math
import os
import re
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import running_graph  # noqa: E402
from cnc_friction.core import trajectory  # noqa: E402
from cnc_friction.core.learning import LearningSettings, MonitoringSettings  # noqa: E402
from cnc_friction.core.runner import MachineConfig, run_motion  # noqa: E402
from cnc_friction.nodes import LOCK_STEP_QOS, NODE_NAMES, ros_context  # noqa: E402
from cnc_friction.nodes.host.learning_run import learning_parameter_values  # noqa: E402
from cnc_friction.nodes.protocol import messages, stamps  # noqa: E402
from cnc_friction.reliability.harness import (base_program, corrupt_trajectory,  # noqa: E402
                                              MotionTap, plant_state, PROGRAM_CORRUPTIONS,
                                              records_equal, STROKE_M)
from generated_cases import examples  # noqa: E402
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
import pytest  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

SLAVE, PLANT, SUPERVISOR = 'slave_controller', 'worktable_plant', 'learning_supervisor'
# The ci profile's settings (test/generated_cases.py), 30 examples there.
CASES = settings(max_examples=examples(30))
BASE = base_program()
CORE_BASE = run_motion(BASE, MachineConfig(), 'none')
CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))


@pytest.fixture(scope='module')
def machine(tmp_path_factory, new_domain_id):
    """(graph, client, tap): the four nodes in this process, a client beside them."""
    # Learned-function files (the supervisor looks for them at start-up) stay in the test's
    # own directory.
    old_home = os.environ.get('CNC_FRICTION_HOME')
    os.environ['CNC_FRICTION_HOME'] = str(tmp_path_factory.mktemp('home'))
    try:
        with ros_context(new_domain_id()) as ctx, \
                running_graph('/bad' + uuid.uuid4().hex[:8], ctx) as (graph, client):
            yield graph, client, MotionTap(client)
    finally:
        if old_home is None:
            os.environ.pop('CNC_FRICTION_HOME', None)
        else:
            os.environ['CNC_FRICTION_HOME'] = old_home
    assert graph.error is None


def _good_run_gives_the_core_numbers(client):
    record, _ = client.run_motion(BASE, mode='none')
    same, why = records_equal(record, CORE_BASE)
    assert same, why


# ------------------------------------------------------------------- services in wrong states
# First in the module: the monitor has no motion yet.

def test_services_in_the_wrong_state_refuse_with_a_reason(machine):
    graph, client, tap = machine
    ok, text = client.trigger('get_indicators')
    assert not ok and 'no motion' in text

    # Pulse without pulse functions on the slave: refused, the slave keeps its mode.
    client.set_parameters(SUPERVISOR, {'set_compensation.mode': 'pulse'})
    ok, text = client.trigger('set_compensation')
    assert not ok and 'no pulse functions' in text
    assert graph.slave.params['compensation'].mode == 'none'
    client.set_parameters(SUPERVISOR, {'set_compensation.mode': 'none'})

    # Nothing learned yet, nothing learning.
    ok, text = client.trigger('enable_compensation')
    assert not ok and text
    ok, text = client.trigger('cancel_learning')
    assert not ok and 'no learning' in text

    # run_test twice: the second start is refused while the first runs; so are
    # set_compensation and start_learning.
    client.set_parameters(SUPERVISOR, {'test.radius_m': 0.005, 'test.feed_mm_min': 1000.0})
    ok, text = client.trigger('run_test')
    assert ok, text
    for service in ('run_test', 'set_compensation', 'start_learning', 'evaluate'):
        ok2, text2 = client.trigger(service)
        assert not ok2 and text2, (service, text2)
    assert client.spin_until(lambda: client.state(0.0).get(SUPERVISOR, {}).get('state')
                             in ('SUCCEEDED', 'ABORTED'), 30.0)
    assert client.state()[SUPERVISOR]['state'] == 'SUCCEEDED'

    # A program while another runs is refused; the running one is not disturbed.
    stamp = client.reset_plant(CIRCLE.start_position_m)
    tap.send(tap.trajectory(CIRCLE, 'running', stamp), 'running')
    refused = tap.send(tap.trajectory(BASE, 'intruder', 0), 'intruder')
    assert refused['state'] == 'ABORTED' and 'is running' in refused['reason']
    final = tap.wait_final('running')
    assert final['state'] == 'SUCCEEDED'
    same, why = records_equal(tap.wait_record('running'), run_motion(CIRCLE, MachineConfig()))
    assert same, why

    # A start sample that has passed.
    stamp = client.reset_plant(BASE.start_position_m)
    client.reset_plant(BASE.start_position_m)
    state = tap.send(tap.trajectory(BASE, 'late', stamp), 'late')
    final = tap.wait_final('late', 5.0)
    assert final['state'] == 'ABORTED' and 'has passed' in final['reason'], (state, final)

    # With a fault latched (an emergency stop during a motion): start_learning is refused,
    # run_test ends ABORTED with the slave's reason, programs are refused.
    stamp = client.reset_plant(CIRCLE.start_position_m)
    tap.send(tap.trajectory(CIRCLE, 'stopped', stamp), 'stopped')
    ok, _ = client.trigger('emergency_stop')
    assert ok
    assert tap.wait_final('stopped')['state'] == 'ABORTED'
    # The supervisor must have seen the fault (else it would start a learning).
    assert client.spin_until(lambda: (graph.supervisor._slave_state or {}).get('fault'), 5.0)
    ok, text = client.trigger('start_learning')
    assert not ok and 'fault' in text
    ok, text = client.trigger('run_test')
    assert client.spin_until(lambda: client.state(0.0).get(SUPERVISOR, {}).get('state')
                             == 'ABORTED', 10.0)
    assert 'fault latched' in client.state()[SUPERVISOR]['reason']
    ok, text = client.trigger('reset_fault')
    assert ok, text
    _good_run_gives_the_core_numbers(client)


# ------------------------------------------------------------------------- motion programs

JOINT_NAME_CASES = [['x', 'z'], ['x'], ['x', 'y', 'z'], ['y', 'y'], ['X', 'Y'], [],
                    ['a', 'b'], ['x', '']]


@st.composite
def corruptions(draw):
    kind = draw(st.sampled_from(sorted(PROGRAM_CORRUPTIONS)))
    n = len(BASE)
    args = {'index': draw(st.integers(0, n - 1)), 'joint': draw(st.integers(0, 1))}
    if kind == 'joint_names':
        args['names'] = draw(st.sampled_from(JOINT_NAME_CASES))
    elif kind == 'times_not_increasing':
        args['index'] = draw(st.integers(1, n - 1))
        args['back_s'] = draw(st.sampled_from([0.0, 1e-9, 5e-4, 1e-3, 0.5]))
    elif kind == 'times_not_from_zero':
        args['shift_s'] = draw(st.floats(1e-9, 10.0))
    elif kind == 'non_finite':
        args['field'] = draw(st.sampled_from(['positions', 'velocities', 'accelerations']))
        args['value'] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == 'too_long':
        args['duration_s'] = draw(st.floats(600.001, 1e6))
    elif kind == 'beyond_stroke':
        args['excess_m'] = draw(st.floats(1e-7, 0.5))
        args['positive'] = draw(st.booleans())
    elif kind == 'beyond_velocity':
        args['velocity_m_s'] = draw(st.floats(0.5001, 1e6)) * draw(st.sampled_from([1, -1]))
    elif kind == 'beyond_acceleration':
        args['acceleration_m_s2'] = draw(st.floats(5.001, 1e9)) * draw(st.sampled_from([1, -1]))
    elif kind == 'position_step':
        args['index'] = draw(st.integers(1, n - 1))
        args['step_m'] = draw(st.floats(6e-4, 0.05)) * draw(st.sampled_from([1, -1]))
    elif kind == 'not_at_rest':
        args['at_end'] = draw(st.booleans())
        args['velocity_m_s'] = draw(st.floats(0.0051, 0.5)) * draw(st.sampled_from([1, -1]))
    elif kind == 'start_elsewhere':
        d = draw(st.floats(2e-6, 0.05)) * draw(st.sampled_from([1, -1]))
        other = draw(st.floats(-0.05, 0.05))
        args['offset_m'] = (d, other) if args['joint'] == 0 else (other, d)
    return kind, args


@CASES
@given(case=corruptions())
def test_bad_programs_are_refused_and_the_machine_does_not_move(machine, case):
    graph, client, tap = machine
    kind, args = case
    stamp = client.reset_plant(BASE.start_position_m)
    motion_id = f'bad-{uuid.uuid4().hex[:8]}'
    msg = corrupt_trajectory(tap.trajectory(BASE, motion_id, stamp), kind, **args)
    # The machine after the reset, once the slave has seen that sample.
    assert client.spin_until(lambda: graph.slave._sample is not None
                             and graph.slave._sample[0] == stamp, 5.0)
    before = plant_state(graph.plant)
    tap.send(msg, motion_id)
    final = tap.wait_final(motion_id, 5.0)
    client.spin_until(lambda: False, 0.02)   # a late step would show now
    assert final['state'] == 'ABORTED', (kind, args, final)
    assert re.search(PROGRAM_CORRUPTIONS[kind], final['reason']), (kind, args, final['reason'])
    assert final['samples_done'] == 0
    assert plant_state(graph.plant) == before, (kind, args)
    assert not graph.slave.running and graph.slave.servo.fault is None
    # The machine still works, with the core's numbers.
    _good_run_gives_the_core_numbers(client)


def test_every_kind_of_bad_program_is_refused(machine):
    """
    Each corruption once with its fixed example.

    The property test above draws kinds at random and may miss one.
    """
    graph, client, tap = machine
    for kind, expected in PROGRAM_CORRUPTIONS.items():
        stamp = client.reset_plant(BASE.start_position_m)
        motion_id = f'{kind}-{uuid.uuid4().hex[:6]}'
        msg = corrupt_trajectory(tap.trajectory(BASE, motion_id, stamp), kind)
        assert client.spin_until(lambda: graph.slave._sample is not None
                                 and graph.slave._sample[0] == stamp, 5.0)
        before = plant_state(graph.plant)
        tap.send(msg, motion_id)
        final = tap.wait_final(motion_id, 5.0)
        client.spin_until(lambda: False, 0.02)
        assert final['state'] == 'ABORTED' and re.search(expected, final['reason']), \
            (kind, final)
        assert plant_state(graph.plant) == before, kind
        print(f"{kind}: {final['reason']}")
    _good_run_gives_the_core_numbers(client)


def test_malformed_feedback_and_commands_are_ignored(machine):
    graph, client, tap = machine
    client.reset_plant(BASE.start_position_m)
    pub_fb = client.node.create_publisher(JointState, 'joint_states', LOCK_STEP_QOS)
    pub_cmd = client.node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
    assert client.spin_until(lambda: pub_fb.get_subscription_count() > 0
                             and pub_cmd.get_subscription_count() > 0, 5.0)
    client.spin_until(lambda: False, 0.05)
    before, sample = plant_state(graph.plant), graph.slave._sample
    stamp = graph.plant.stamp_ns
    for names, values in ((['x', 'z'], [1.0, 2.0]), (['x'], [1.0]), (['x', 'y'], [1.0]),
                          (['x', 'y'], [1.0, 2.0, 3.0]), ([], [])):
        msg = JointState(name=names)
        msg.header.stamp = stamps.ns_to_time(stamp)
        msg.effort = values
        pub_cmd.publish(msg)
        fb = JointState(name=names, position=values, velocity=values)
        fb.header.stamp = stamps.ns_to_time(stamp + 10**9)
        pub_fb.publish(fb)
    client.spin_until(lambda: False, 0.2)
    assert plant_state(graph.plant) == before
    assert graph.slave._sample == sample
    client.node.destroy_publisher(pub_fb)
    client.node.destroy_publisher(pub_cmd)
    _good_run_gives_the_core_numbers(client)


@pytest.mark.parametrize('value', [math.nan, math.inf])
def test_a_non_finite_current_command_does_not_move_the_plant(machine, value):
    graph, client, tap = machine
    client.reset_plant(BASE.start_position_m)
    pub = client.node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
    try:
        assert client.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        client.spin_until(lambda: False, 0.05)
        before = plant_state(graph.plant)
        # The stamp of the plant's current sample: in lock step the plant steps on it.
        pub.publish(messages.current_command(graph.plant.stamp_ns, value, 0.0))
        client.spin_until(lambda: False, 0.2)
        after = plant_state(graph.plant)
    finally:
        client.node.destroy_publisher(pub)
        client.reset_plant(BASE.start_position_m)
    assert after == before, f'the plant stepped: x velocity {after[2][0][3]:.3g} m/s'


# ------------------------------------------------------------------------------ parameters

def _all_parameters(node):
    """Name -> (descriptor, python value) of a node's declared parameters."""
    params = node.get_parameters_by_prefix('')
    return {name: (node.describe_parameter(name), p.value) for name, p in params.items()}


def _snapshot(client, node_name, names):
    """Return what get_parameters reports (the node's service, as any host sees it)."""
    response = client._call(client._get[node_name], GetParameters.Request(names=names), 5.0)
    out = {}
    for name, value in zip(names, response.values):
        v = parameter_value_to_python(value)
        out[name] = list(v) if isinstance(v, (tuple, list)) or hasattr(v, 'typecode') else v
    return out


_DOUBLE_MAX = 1.7976931348623157e308
_WRONG = {
    ParameterType.PARAMETER_DOUBLE: ['text', True, 3, [1.0, 2.0]],
    ParameterType.PARAMETER_INTEGER: ['text', False, 2.5, [1, 2]],
    ParameterType.PARAMETER_STRING: [1.0, True, 7, ['a', 'b']],
    ParameterType.PARAMETER_BOOL: ['true', 1, 0.0, [True]],
    ParameterType.PARAMETER_DOUBLE_ARRAY: ['text', True, 1.0, ['a', 'b']],
}


def _typed(name, value):
    if isinstance(value, list) and value and isinstance(value[0], bool):
        return Parameter(name, Parameter.Type.BOOL_ARRAY, value)
    if isinstance(value, list) and value and isinstance(value[0], int):
        return Parameter(name, Parameter.Type.INTEGER_ARRAY, value)
    if isinstance(value, list) and value and isinstance(value[0], str):
        return Parameter(name, Parameter.Type.STRING_ARRAY, value)
    if isinstance(value, list):
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])
    return Parameter(name, value=value)


@st.composite
def bad_parameters(draw, table):
    """(node, Parameter): a value the node must refuse."""
    node = draw(st.sampled_from(NODE_NAMES))
    name = draw(st.sampled_from(sorted(table[node])))
    desc, current = table[node][name]
    kind = desc.type
    if desc.read_only:
        options = []
        if isinstance(current, bool):
            options.append(not current)
        elif isinstance(current, (int, float)):
            options.append(current + (1 if isinstance(current, int) else 0.5))
        elif isinstance(current, str):
            options.append(current + '_other')
        else:
            options.append([1.0, 2.0, 3.0])
        return node, _typed(name, draw(st.sampled_from(options)))
    if desc.dynamic_typing:
        return node, _typed(name, draw(st.sampled_from(['text', True, 1.0, 3])))
    wrong = _WRONG.get(kind, [])
    values = []   # wrong values of the right type
    if kind == ParameterType.PARAMETER_DOUBLE:
        values += [math.nan, math.inf, -math.inf]
        # Just outside (rclpy lets 1e-6 relative through at the edges; the core must not)
        # and far outside.
        rel = draw(st.sampled_from([1e-12, 1e-9, 1e-7, 1e-5, 1e-2, 1.0, 1e3]))
        for r in desc.floating_point_range:
            if r.from_value > -_DOUBLE_MAX:
                values.append(r.from_value - rel * (abs(r.from_value) or 1.0))
            if r.to_value < _DOUBLE_MAX:
                values.append(r.to_value + rel * (abs(r.to_value) or 1.0))
    elif kind == ParameterType.PARAMETER_INTEGER:
        for r in desc.integer_range:
            span = draw(st.sampled_from([1, 2, 1000, 10**6]))
            if r.from_value > -(2 ** 63) + span:
                values.append(r.from_value - span)
            if r.to_value < 2 ** 63 - 1 - span:
                values.append(r.to_value + span)
    elif kind == ParameterType.PARAMETER_STRING and desc.additional_constraints:
        choices = desc.additional_constraints.removeprefix('one of: ').split(', ')
        values += [c.upper() + '_' for c in choices] + ['', 'magic', choices[0] + ' ']
    elif kind == ParameterType.PARAMETER_DOUBLE_ARRAY:   # initial_position_m
        values += [[], [0.0], [0.0, 0.0, 0.0], [math.nan, 0.0], [0.0, math.inf],
                   [STROKE_M + draw(st.floats(1e-9, 10.0)), 0.0],
                   [0.0, -STROKE_M - draw(st.floats(1e-9, 10.0))]]
    # Wrong values and wrong types about equally often.
    options = values if values and (not wrong or draw(st.booleans())) else wrong
    return node, _typed(name, draw(st.sampled_from(options)))


@pytest.fixture(scope='module')
def parameter_table(machine):
    graph = machine[0]
    return {name: _all_parameters(graph.nodes[name]) for name in NODE_NAMES}


def _set(client, node, parameters, atomic):
    srv = SetParametersAtomically if atomic else SetParameters
    key = (node, atomic)
    cache = client.__dict__.setdefault('_bad_input_setters', {})
    if key not in cache:
        suffix = '_atomically' if atomic else ''
        cache[key] = client.node.create_client(srv, f'{node}/set_parameters{suffix}')
    request = srv.Request(parameters=[p.to_parameter_msg() for p in parameters])
    response = client._call(cache[key], request, 5.0)
    if atomic:
        return [(response.result.successful, response.result.reason)]
    return [(r.successful, r.reason) for r in response.results]


@settings(CASES, max_examples=examples(40))
@given(data=st.data())
def test_bad_parameters_are_refused_and_nothing_changes(machine, parameter_table, data):
    graph, client, tap = machine
    node, parameter = data.draw(bad_parameters(parameter_table))
    atomic = data.draw(st.booleans())
    names = sorted(parameter_table[node])
    before = _snapshot(client, node, names)
    results = _set(client, node, [parameter], atomic)
    assert all(not ok for ok, _ in results), (node, parameter.name, parameter.value, results)
    assert all(reason for _, reason in results)
    assert _snapshot(client, node, names) == before


# One channel's four arrays; each case is inconsistent in its own way.
_GOOD_CHANNEL = {'amplitude.points_acceleration_m_s2': [0.01, 0.05, 0.1],
                 'amplitude.points_amplitude': [0.001, 0.002, 0.003],
                 'duration.points_acceleration_m_s2': [0.01, 0.1],
                 'duration.points_duration': [0.02, 0.01]}


@st.composite
def bad_pulse_channels(draw):
    channel = draw(st.sampled_from(['x', 'y', 'x_pos', 'x_neg', 'y_pos', 'y_neg']))
    arrays = {k: list(v) for k, v in _GOOD_CHANNEL.items()}
    keys = sorted(arrays)
    how = draw(st.sampled_from(['missing', 'length', 'non_finite', 'not_positive',
                                'not_increasing', 'duration_not_positive']))
    if how == 'missing':
        for k in draw(st.lists(st.sampled_from(keys), min_size=1, max_size=3, unique=True)):
            arrays[k] = []
    elif how == 'length':
        pair = draw(st.sampled_from([('amplitude.points_acceleration_m_s2',
                                      'amplitude.points_amplitude'),
                                     ('duration.points_acceleration_m_s2',
                                      'duration.points_duration')]))
        arrays[pair[1]] = arrays[pair[1]] + [draw(st.floats(0.001, 0.01))] * draw(
            st.integers(1, 3))
    elif how == 'non_finite':
        k = draw(st.sampled_from(keys))
        arrays[k][draw(st.integers(0, len(arrays[k]) - 1))] = draw(
            st.sampled_from([math.nan, math.inf, -math.inf]))
    elif how == 'not_positive':   # log-scale GRNN input
        arrays['amplitude.points_acceleration_m_s2'][0] = draw(st.floats(-1.0, 0.0))
    elif how == 'not_increasing':
        a = draw(st.floats(0.001, 1.0))
        arrays['duration.points_acceleration_m_s2'] = [a, a * draw(st.floats(0.0, 1.0))]
    else:
        arrays['duration.points_duration'][draw(st.integers(0, 1))] = draw(
            st.floats(-1.0, 0.0))
    return channel, how, {f'pulse.{channel}.{k}': v for k, v in arrays.items()}


@CASES
@given(case=bad_pulse_channels())
def test_inconsistent_pulse_arrays_are_refused(machine, case):
    graph, client, tap = machine
    channel, how, values = case
    names = sorted(values) + ['compensation.mode']
    before = _snapshot(client, SLAVE, names)
    functions = graph.slave._functions.channels()
    parameters = [Parameter(n, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in v])
                  for n, v in values.items()]
    (ok, reason), = _set(client, SLAVE, parameters + [Parameter('compensation.mode',
                                                                value='pulse')], True)
    assert not ok and f'pulse.{channel}' in reason, (how, values, reason)
    assert _snapshot(client, SLAVE, names) == before
    assert graph.slave._functions.channels() == functions


def test_learning_parameters_exist(machine):
    """Every core LearningSettings field is a supervisor parameter, at the core's default."""
    graph, client, tap = machine
    expected = learning_parameter_values(LearningSettings())
    assert 'learning.a_min_m_s2' in expected
    assert client.get_parameters(SUPERVISOR, list(expected)) == expected


@CASES
@given(values=st.lists(st.floats(1e-5, 50.0), min_size=4, max_size=4))
def test_inconsistent_learning_settings_are_refused(machine, values):
    graph, client, tap = machine
    assume(not (values[0] < values[1] < values[2] < values[3]))
    names = ['learning.a_min_m_s2', 'learning.a_1_m_s2', 'learning.a_2_m_s2',
             'learning.a_max_m_s2']
    before = _snapshot(client, SUPERVISOR, names)
    (ok, reason), = _set(client, SUPERVISOR, [Parameter(n, value=float(v))
                                              for n, v in zip(names, values)], True)
    assert not ok and 'inconsistent learning settings' in reason, (values, reason)
    assert _snapshot(client, SUPERVISOR, names) == before


def test_a_min_above_a_max_alone_is_refused(machine):
    graph, client, tap = machine
    before = _snapshot(client, SUPERVISOR, ['learning.a_min_m_s2', 'learning.a_max_m_s2'])
    with pytest.raises(ValueError, match='a_min < a_1 < a_2 < a_max'):
        client.set_parameters(SUPERVISOR, {'learning.a_min_m_s2': 0.5})
    # A monitoring window shorter than the shortest pulse (2 T_r).
    with pytest.raises(ValueError, match='monitoring_time_s'):
        client.set_parameters(SUPERVISOR, {'learning.rise_time_s': 0.01,
                                           'learning.monitoring_time_s': 0.015})
    assert _snapshot(client, SUPERVISOR, list(before)) == before


def test_monitoring_settings_out_of_range_are_refused_with_the_range(machine):
    graph, client, tap = machine
    names = [f'monitoring.{f.name}' for f in dataclasses.fields(MonitoringSettings)]
    before = _snapshot(client, SUPERVISOR, names)
    monitor = graph.supervisor.monitoring.monitor
    for name, value, words in (('monitoring.window_reversals', 0, '1'),
                               ('monitoring.reference_reversals', 100, '99'),
                               ('monitoring.peak_margin', 0.0, '0.01'),
                               ('monitoring.J_floor_m', -1e-7, '0'),
                               ('monitoring.band_ratio', 1.0, '1.01')):
        (ok, reason), = _set(client, SUPERVISOR, [Parameter(name, value=value)], True)
        assert not ok and name.split('.')[1] in reason and words in reason, (name, reason)
    assert _snapshot(client, SUPERVISOR, names) == before
    assert graph.supervisor.monitoring.monitor is monitor   # the monitor in use was not replaced
