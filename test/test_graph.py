"""
Tests of the node graph in one process.

The same numbers as the core, parameters and services that refuse with reasons, two
machines side by side, and the configuration files.

Every test has its own rclpy Context on its own ROS domain and namespace, so tests cannot
hear each other (nor other programs on this machine: discovery stays on localhost).
"""
import math
import os
from pathlib import Path
import time
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import (bring_up, config_yaml, default_parameters,  # noqa: E402
                                       GraphClient, machine_config_overrides, NODE_CLASSES,
                                       running_graph)
from cnc_friction.core import indicators as core_indicators  # noqa: E402
from cnc_friction.core import params as core_params  # noqa: E402
from cnc_friction.core import trajectory  # noqa: E402
from cnc_friction.core.compensation import CompensationParams, PulseFunctions  # noqa: E402
from cnc_friction.core.controller import ControllerParams  # noqa: E402
from cnc_friction.core.learning import LearningSettings  # noqa: E402
from cnc_friction.core.plant import WorktableParams  # noqa: E402
from cnc_friction.core.record_assembly import RecordAssembler, SAMPLE_COLUMNS  # noqa: E402
from cnc_friction.core.runner import MachineConfig, run_motion  # noqa: E402
from cnc_friction.core.safety import SafetyParams  # noqa: E402
from cnc_friction.core.strict_json import null_to_nan  # noqa: E402
from cnc_friction.core.validation import MotionLimits  # noqa: E402
from cnc_friction.nodes import DIAGNOSTICS_QOS, LATCHED_READER_QOS, PROGRAM_QOS  # noqa: E402
from cnc_friction.nodes import ros_context  # noqa: E402
from cnc_friction.nodes.params.slave_params import (controller_parameter_name,  # noqa: E402
                                                    limits_field, nominal_field, NOMINAL_PREFIX)
from cnc_friction.nodes.protocol import messages, programs, tables  # noqa: E402
from cnc_friction.nodes.protocol.diagnostics import read_axis_status  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
import yaml  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MONITORING_TIME_S = 0.2
# A short circle keeps the suite fast: R = 5 mm at 1000 mm/min, about 2150 servo samples.
CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
PULSE = PulseFunctions.constant(0.002, 0.02)
FEEDFORWARD = PulseFunctions.constant(0.17, 2.0e-6)   # A, build-up distance m


def core_result(program, mode='none', functions=None, config=None):
    record = run_motion(program, config or MachineConfig(), mode, functions)
    meta = program.metadata
    ind = core_indicators.motion_indicators(record, MONITORING_TIME_S, 'circle',
                                            meta['center_m'], meta['radius_m'])
    return record, ind


def assert_same_record(graph_record, core_record):
    assert len(graph_record) == len(core_record)
    assert graph_record.sample_period_s == core_record.sample_period_s
    for name, column in core_record.columns.items():
        assert np.array_equal(graph_record.columns[name], column), name
    assert graph_record.reversals == core_record.reversals


def assert_same_indicators(graph_ind, core_ind):
    for key, value in core_ind.items():
        if key.endswith('per_reversal'):
            assert len(graph_ind[key]) == len(value)
            for g, c in zip(graph_ind[key], value):
                for k, v in c.items():
                    assert g[k] == pytest.approx(v, abs=1e-9, nan_ok=True), (key, k)
        else:
            assert graph_ind[key] == pytest.approx(value, abs=1e-9, nan_ok=True), key


def namespace():
    return '/t' + uuid.uuid4().hex[:10]


@pytest.fixture
def machine(context):
    """(graph, client) under a fresh namespace."""
    # The shipped configuration (equal to the defaults) goes in through params_files.
    with running_graph(namespace(), context, 15.0,
                       params_files=sorted((REPO / 'config').glob('*.yaml'))) as pair:
        yield pair
    assert pair[0].error is None


# ---------------------------------------------------------------------------- same numbers

def test_ros_context_initialises_its_own_context_and_shuts_it_down(domain_id):
    with ros_context(domain_id) as ctx:
        assert ctx.ok() and ctx.get_domain_id() == domain_id
        # The discovery range is set where the context initialises (nodes.init_context).
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
    assert not ctx.ok()


def test_graph_gives_the_core_numbers_in_lock_step(machine):
    graph, client = machine
    diagnostics = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                    DIAGNOSTICS_QOS)
    rates = {}
    runs = (('none', None), ('pulse', PULSE), ('decaying_pulse', PULSE), ('dob', None),
            ('feedforward', FEEDFORWARD), ('feedforward_dob', FEEDFORWARD), ('dob_paper', None))
    for mode, functions in runs:
        record, ind = client.run_motion(CIRCLE, mode=mode, functions=functions)
        core_record, core_ind = core_result(CIRCLE, mode, functions)
        assert_same_record(record, core_record)
        assert_same_indicators(ind, core_ind)
        assert ind['motion_mode'] == mode and ind['contour'] == 'circle'
        rates[mode] = client.state()['slave_controller']['samples_per_s']
    print(f'\nlock-step servo rate in one process: {rates}')
    assert graph.alive

    # Online diagnostics: one status per reversal, then per axis for the motion.
    n = len(runs)
    client.spin_until(lambda: sum(len(d.status) for d in diagnostics) >= n * 6, 5.0)
    statuses = [s for d in diagnostics for s in d.status]
    reversal = [s for s in statuses if s.name.endswith('x axis reversal')]
    motion = [s for s in statuses if s.name.endswith('x axis motion')]
    assert len(reversal) == n * 2 and len(motion) == n
    values = read_axis_status(reversal[0])
    first_none = core_result(CIRCLE)[1]['x_per_reversal'][0]
    assert reversal[0].hardware_id == 'x'
    assert values['J (um)'] == pytest.approx(first_none['J_um'], rel=1e-5)
    assert set(values) >= {'peak contour error (um)', 'absolute peak tracking error (um)',
                           'RMS tracking error (um)', 'absolute mean tracking error (um)',
                           'J (um)'}
    # J above the default J_r (2 um) without compensation: WARN.
    assert first_none['J_um'] > 1.0 and reversal[0].level == DiagnosticStatus.WARN

    ok, text = client.trigger('get_indicators')
    assert ok and messages.read_json(text)['motion_mode'] == 'dob_paper'   # the last motion


def test_monitor_judges_each_reversal_over_the_reconstructed_tm(machine):
    # With the learned Tm(a) anchors set, every window is Tm at the reversal's acceleration
    # (per motion: the longest over an axis' reversals), the core's numbers to 1e-9 um.
    _, client = machine
    accelerations, anchors = [0.002, 0.01, 0.04, 0.12], [0.195, 0.125, 0.094, 0.081]
    with pytest.raises(ValueError, match='3 Tm anchors for 4'):
        client.set_parameters('performance_monitor',
                              {'monitoring_time_anchors_s': anchors[:3]})
    client.set_parameters('performance_monitor', {'monitoring_time_anchors_s': anchors})
    _, ind = client.run_motion(CIRCLE, mode='pulse', functions=PULSE)
    record = run_motion(CIRCLE, MachineConfig(), 'pulse', PULSE)
    tm = {a: max(core_indicators.monitoring_time_at_s(r.reverse_acceleration_m_s2,
                                                      accelerations, anchors)
                 for r in record.reversals_of(a)) for a in ('x', 'y')}
    # The circle's reversals at v^2/R = 55.6 mm/s^2: Tm 91.5 ms, not the fixed 200 ms.
    assert tm['x'] == pytest.approx(0.0915, abs=2e-4)
    meta = CIRCLE.metadata
    assert_same_indicators(ind, core_indicators.motion_indicators(
        record, tm, 'circle', meta['center_m'], meta['radius_m']))


def test_supervisor_runs_a_test_with_the_core_numbers(machine):
    graph, client = machine
    client.set_parameters('learning_supervisor', {'test.radius_m': 0.005,
                                                  'test.feed_mm_min': 1000})
    ok, text = client.trigger('run_test')
    assert ok, text
    # A second start while the first runs is refused with the reason.
    ok2, text2 = client.trigger('run_test')
    assert not ok2 and 'is running' in text2
    done = client.spin_until(lambda: client.state(0.0).get('learning_supervisor', {})
                             .get('state') in ('SUCCEEDED', 'ABORTED'), 30.0)
    assert done
    state = client.state()['learning_supervisor']
    assert state['state'] == 'SUCCEEDED', state
    _, core_ind = core_result(CIRCLE)
    for key, value in state['indicators'].items():
        assert value == pytest.approx(core_ind[key], abs=1e-9), key


# ------------------------------------------------------------------------------- refusals

def test_the_monitor_judges_by_the_supervisors_J_r(machine):
    """One J_r: the monitor's WARN level follows the supervisor's learning.required_J_m."""
    graph, client = machine
    assert graph.monitor.required_J_um == pytest.approx(LearningSettings().required_J_m * 1e6)
    client.set_parameters('learning_supervisor', {'learning.required_J_m': 3.5e-6})
    assert client.spin_until(lambda: graph.monitor.required_J_um == pytest.approx(3.5), 5.0)
    assert graph.monitor._level(3.4) == 'OK' and graph.monitor._level(3.6) == 'WARN'


def test_parameters_are_refused_with_reasons_and_nothing_changes(machine):
    graph, client = machine
    slave = 'slave_controller'
    names = ['gains.x.position.p', 'compensation.mode', 'pulse.x.amplitude.points_amplitude']
    before = client.get_parameters(slave, names)

    cases = [
        ({'gains.x.position.p': 1.0e6}, 'gains.x.position.p'),
        ({'compensation.mode': 'magic'}, 'compensation.mode'),
        ({'gains.x.position.p': 80.0, 'compensation.mode': 'magic'}, 'compensation.mode'),
        ({'pulse.x.amplitude.points_acceleration_m_s2': [0.01, 0.1],
          'pulse.x.amplitude.points_amplitude': [0.002],
          'pulse.x.duration.points_acceleration_m_s2': [0.01],
          'pulse.x.duration.points_duration': [0.02]}, 'pulse.x.amplitude'),
        ({'pulse.y.amplitude.points_acceleration_m_s2': [0.01],
          'pulse.y.amplitude.points_amplitude': [math.nan],
          'pulse.y.duration.points_acceleration_m_s2': [0.01],
          'pulse.y.duration.points_duration': [0.02]}, 'finite'),
        ({'pulse.x.amplitude.points_acceleration_m_s2': [0.01],
          'pulse.x.amplitude.points_amplitude': [0.002]}, 'pulse.x'),
        ({'sample_period_s': 0.002}, 'read-only'),
    ]
    for values, expected in cases:
        with pytest.raises(ValueError, match=expected.replace('.', r'\.')) as info:
            client.set_parameters(slave, values)
        print(f'refused {sorted(values)}: {info.value}')
    assert client.get_parameters(slave, names) == before
    assert graph.slave.params['controller'].x.position.p == ControllerParams().x.position.p
    assert graph.slave._functions.channels() == []

    with pytest.raises(ValueError, match='stroke'):
        client.set_plant_parameters({'initial_position_m': [0.5, 0.0]})
    with pytest.raises(ValueError, match='read-only'):
        client.set_plant_parameters({'substeps': 8})

    # A consistent set is taken at once, and the functions are the core's.
    client.set_compensation('pulse', PULSE)
    assert graph.slave.params['compensation'].mode == 'pulse'
    assert graph.slave._functions.channels() == [('x', 0), ('y', 0)]
    assert client.state()['slave_controller']['pulse_channels'] == ['x', 'y']


def test_services_refuse_bad_requests(machine):
    graph, client = machine
    sup = 'learning_supervisor'
    with pytest.raises(ValueError, match='one of'):
        client.set_parameters(sup, {'test.motion': 'spiral'})
    # Pulse without functions on the slave: refused, and the slave keeps its mode.
    client.set_parameters(sup, {'set_compensation.mode': 'pulse'})
    ok, text = client.trigger('set_compensation')
    assert not ok and 'no pulse functions' in text
    assert graph.slave.params['compensation'].mode == 'none'
    # A circle too small for its speed ramps: the core's reason comes back.
    client.set_parameters(sup, {'test.radius_m': 1.0e-4, 'test.feed_mm_min': 20000.0})
    ok, text = client.trigger('run_test')
    assert not ok and 'shorter than the two speed ramps' in text
    assert client.state()['learning_supervisor']['state'] == 'IDLE'
    # Accepted: dob needs no functions; the slave takes it.
    client.set_parameters(sup, {'set_compensation.mode': 'dob'})
    ok, text = client.trigger('set_compensation')
    assert ok, text
    assert client.spin_until(lambda: graph.slave.params['compensation'].mode == 'dob', 5.0)
    ok, text = client.trigger('get_indicators')
    assert not ok and 'no motion' in text
    # The extension hook for learning: an atomic slave parameter set with a callback, run on
    # the graph's executor thread.
    results = []
    graph.executor.create_task(lambda: graph.supervisor.set_slave_parameters(
        {'compensation.mode': 'magic'}, lambda ok, reason: results.append((ok, reason))))
    assert client.spin_until(lambda: results, 5.0)
    assert results[0][0] is False and 'one of' in results[0][1]


def test_slave_refuses_bad_programs(machine):
    graph, client = machine
    pub = client.node.create_publisher(JointTrajectory, 'slave_controller/joint_trajectory',
                                       PROGRAM_QOS)
    states = {}

    def on_state(msg):
        s = messages.read_json(msg)
        states[s['motion_id']] = s

    client.node.create_subscription(String, 'slave_controller/motion_state', on_state,
                                    LATCHED_READER_QOS)
    client.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    client.reset_plant(CIRCLE.start_position_m)

    def program(motion_id, **changes):
        msg = programs.program_to_trajectory(CIRCLE, {'name': 'bad', 'motion_id': motion_id})
        for key, value in changes.items():
            value(msg)
        return msg

    def nan(msg):
        msg.points[5].positions[0] = math.nan

    def backwards(msg):
        msg.points[3].time_from_start = msg.points[1].time_from_start

    def names(msg):
        msg.joint_names = ['x', 'z']

    def empty(msg):
        msg.points = []

    far = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0), center_m=(0.02, 0.0))
    outside = trajectory.circle(0.1, trajectory.mm_min_to_m_s(1000.0), center_m=(0.1, 0.0))
    cases = {
        'nan': (program('nan', a=nan), 'non-finite'),
        'backwards': (program('backwards', a=backwards), 'increase strictly'),
        'names': (program('names', a=names), 'joint names'),
        'empty': (program('empty', a=empty), 'no points'),
        'far': (programs.program_to_trajectory(far, {'name': 'far', 'motion_id': 'far'}),
                'the machine is at'),
        'outside': (programs.program_to_trajectory(outside, {'name': 'o', 'motion_id': 'outside'}),
                    'stroke'),
    }
    for motion_id, (msg, reason) in cases.items():
        pub.publish(msg)
        assert client.spin_until(lambda: states.get(motion_id, {}).get('state') in
                                 ('SUCCEEDED', 'ABORTED'), 5.0), motion_id
        assert states[motion_id]['state'] == 'ABORTED'
        assert reason in states[motion_id]['reason'], (motion_id, states[motion_id]['reason'])
        print(f"{motion_id}: {states[motion_id]['reason']}")
    # The machine still works afterwards, with the core's numbers.
    record, ind = client.run_motion(CIRCLE, mode='none')
    assert_same_indicators(ind, core_result(CIRCLE)[1])
    # An empty trajectory cancels a running motion; the samples so far still arrive.
    client.reset_plant(CIRCLE.start_position_m)
    pub.publish(programs.program_to_trajectory(CIRCLE, {'name': 'c', 'motion_id': 'cancel'}))
    assert client.spin_until(lambda: states.get('cancel', {}).get('samples_done', 0) > 0 or
                             states.get('cancel', {}).get('state') == 'EXECUTING', 5.0)
    client.cancel_motion()
    assert client.spin_until(lambda: states['cancel']['state'] == 'ABORTED', 5.0)
    assert 'canceled' in states['cancel']['reason']


def test_emergency_stop_aborts_and_the_fault_resets(machine):
    graph, client = machine
    long_circle = trajectory.circle(0.025, trajectory.mm_min_to_m_s(1000.0))
    pub = client.node.create_publisher(JointTrajectory, 'slave_controller/joint_trajectory',
                                       PROGRAM_QOS)
    client.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    stamp = client.reset_plant(long_circle.start_position_m)
    pub.publish(programs.program_to_trajectory(
        long_circle, {'name': 'long', 'motion_id': 'estop', 'reset': True}, stamp))
    slave = lambda: client.state(0.0).get('slave_controller', {})  # noqa: E731
    assert client.spin_until(lambda: slave().get('motion_id') == 'estop', 5.0)
    ok, text = client.trigger('emergency_stop')
    assert ok, text
    assert client.spin_until(lambda: slave().get('state') == 'ABORTED', 10.0)
    state = slave()
    assert 'emergency_stop' in state['reason']
    assert 0 < state['samples_done'] < len(long_circle)
    assert state['fault']['code'] == 'emergency_stop'
    # Latched: programs are refused until the fault is reset.
    with pytest.raises(RuntimeError, match='fault latched'):
        client.run_motion(CIRCLE, mode='none', timeout_s=10.0)
    ok, text = client.trigger('reset_fault')
    assert ok, text
    record, ind = client.run_motion(CIRCLE, mode='none')
    assert_same_record(record, core_result(CIRCLE)[0])


@pytest.mark.wall_clock
def test_real_time_stale_feedback_is_a_fault(context):
    # 200 periods of silence are stale, not the default 5: beside two busy processes a
    # 1 kHz loop here woke up to 91 ms late, which ended the motion before the plant went
    # quiet, and then its reset was rightly taken (fresh feedback had come since).
    late = {'slave_controller': {'safety.feedback_stale_periods': 200}}
    with running_graph(namespace(), context, 15.0, clock_mode='real_time',
                       parameter_overrides_by_node=late) as (graph, client):
        program = trajectory.sinusoid(0.05, half_period_s=0.5, axes=('x',), dwell_s=0.05)
        pub = client.node.create_publisher(JointTrajectory, 'slave_controller/joint_trajectory',
                                           PROGRAM_QOS)
        client.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        client.reset_plant(program.start_position_m)
        pub.publish(programs.program_to_trajectory(program, {'name': 's', 'motion_id': 'stale'}))
        slave = lambda: client.state(0.0).get('slave_controller', {})  # noqa: E731
        assert client.spin_until(lambda: slave().get('motion_id') == 'stale', 5.0)
        client.spin_until(lambda: False, 0.2)
        step = graph.plant._step
        graph.plant._step = lambda ix, iy: None      # the plant stops reporting
        assert client.spin_until(lambda: slave().get('state') == 'ABORTED', 5.0)
        assert 'stale_feedback' in slave()['reason']
        ok, text = client.trigger('reset_fault')
        assert not ok and 'stale' in text             # refused while the cause holds
        graph.plant._step = step
        assert client.spin_until(lambda: client.trigger('reset_fault')[0], 5.0)


def test_record_assembler_takes_messages_in_any_order():
    ncol = len(SAMPLE_COLUMNS)

    def rows(lo, hi, motion=0.0):
        out = np.zeros((hi - lo, ncol))
        out[:, 0] = np.arange(lo, hi)
        out[:, 1] = motion
        return out

    def state(kind, mid, done, total=10, reversals=1):
        return {'state': kind, 'motion_id': mid, 'program': mid, 'samples_done': done,
                'samples_total': total, 'reversals': reversals, 'sample_period_s': 1e-3}

    asm = RecordAssembler()
    assert asm.add_state(state('EXECUTING', 'a', 0)) is None
    assert asm.add_samples(rows(0, 6)) is None
    rev = np.array([[3, 0, 1, 0.05, 0.0, 0.0]])
    # The final state overtakes the last block and the reversal; a controlled stop ran two
    # samples past the program's 10.
    assert asm.add_samples(rows(6, 12)) is None
    assert asm.add_state(state('ABORTED', 'a', 12)) is None
    done = asm.add_reversals(rev)
    assert done is not None and done.motion_id == 'a'
    record = done.record()
    assert len(record) == 12 and record.reversals[0].index == 3
    # The next motion's first block arrives before its EXECUTING state.
    assert asm.add_samples(rows(0, 10, motion=2.0)) is None
    asm.add_state(state('EXECUTING', 'b', 0))
    asm.add_reversals(rev)
    done = asm.add_state(state('SUCCEEDED', 'b', 10))
    assert done is not None and done.motion_id == 'b'
    assert np.all(done.record().get('x', 'position_command_m') == 2.0)
    # A refusal (nothing done) of another id does not disturb anything.
    assert asm.add_state(state('ABORTED', 'c', 0)) is None


def test_record_assembler_keeps_the_blocks_of_a_motion_cut_short_out_of_the_next():
    # A slave killed just after it started motion "a": its first blocks reached the reader
    # before (or without) the EXECUTING state; a new slave then runs "b" from sample 0.
    ncol = len(SAMPLE_COLUMNS)

    def rows(lo, hi, value):
        out = np.full((hi - lo, ncol), value)
        out[:, 0] = np.arange(lo, hi)
        return out

    def state(kind, mid, done):
        return {'state': kind, 'motion_id': mid, 'program': mid, 'samples_done': done,
                'samples_total': 10, 'reversals': 1, 'sample_period_s': 1e-3}

    asm = RecordAssembler()
    assert asm.add_samples(rows(0, 4, 1.0), 'a') is None
    assert asm.add_reversals(np.array([[2, 0, 1, 0.05, 0.0, 0.0]]), 'a') is None
    # b's first block overtakes b's EXECUTING state, as blocks may.
    assert asm.add_samples(rows(0, 5, 2.0), 'b') is None
    asm.add_state(state('EXECUTING', 'b', 0))
    asm.add_samples(rows(5, 10, 2.0), 'b')
    asm.add_reversals(np.array([[7, 1, -1, 0.05, 0.0, 0.0]]), 'b')
    done = asm.add_state(state('SUCCEEDED', 'b', 10))
    assert done is not None and done.motion_id == 'b'
    record = done.record()
    assert np.all(record.get('x', 'position_command_m') == 2.0)
    assert [(r.index, r.axis) for r in record.reversals] == [(7, 'y')]
    # A late block of b, after b is complete, is dropped, not kept for the next motion.
    asm.add_samples(rows(0, 2, 2.0), 'b')
    assert all(mid != 'b' for mid, _ in asm._pending_rows)


def test_messages_round_trip():
    # Joints in either order, every sample bit for bit.
    msg = programs.program_to_trajectory(CIRCLE, programs.program_info(CIRCLE, 'm1'), 12345)
    program, info = programs.trajectory_to_program(msg, CIRCLE.sample_period_s)
    assert info['motion_id'] == 'm1' and info['radius_m'] == CIRCLE.metadata['radius_m']
    assert tuple(info['center_m']) == CIRCLE.metadata['center_m']
    for name in ('position_m', 'velocity_m_s', 'acceleration_m_s2'):
        assert np.array_equal(getattr(program, name), getattr(CIRCLE, name)), name
    msg.joint_names = ['y', 'x']
    for pt in msg.points:
        pt.positions = [pt.positions[1], pt.positions[0]]
        pt.velocities = [pt.velocities[1], pt.velocities[0]]
        pt.accelerations = [pt.accelerations[1], pt.accelerations[0]]
    swapped, _ = programs.trajectory_to_program(msg, CIRCLE.sample_period_s)
    assert np.array_equal(swapped.position_m, CIRCLE.position_m)
    # Sparse points are resampled by the core.
    sparse = programs.program_to_trajectory(CIRCLE, {'name': 's'})
    sparse.points = sparse.points[::50] + [sparse.points[-1]]
    resampled, info = programs.trajectory_to_program(sparse, CIRCLE.sample_period_s)
    assert info['name'] == 's' and abs(len(resampled) - len(CIRCLE)) <= 1
    # Tables are read by column name, whatever the order.
    rows = np.arange(2 * len(SAMPLE_COLUMNS), dtype=float).reshape(2, -1)
    block = tables.samples_block(rows)
    assert block.layout.dim[0].label == 'samples' and tables.block_motion_id(block) == ''
    named = tables.samples_block(rows, 'host-1/x')
    assert named.layout.dim[0].label == 'samples/host-1/x'
    assert tables.block_motion_id(named) == 'host-1/x'
    assert np.array_equal(tables.read_samples_block(named), rows)
    assert block.layout.dim[1].label.split(',') == list(SAMPLE_COLUMNS)
    names = block.layout.dim[1].label.split(',')
    order = list(reversed(range(len(names))))
    block.layout.dim[1].label = ','.join(names[i] for i in order)
    block.data = rows[:, order].ravel().tolist()
    assert np.array_equal(tables.read_samples_block(block), rows)
    # JSON: strict (NaN as null) and back.
    text = messages.to_json({'a': math.nan, 'b': [1.0, math.inf], 'c': 0.1})
    assert 'NaN' not in text
    back = null_to_nan(messages.read_json(text))
    assert math.isnan(back['a']) and back['c'] == 0.1


# ---------------------------------------------------------------------- two machines

def test_two_worktables_side_by_side_without_crosstalk(context):
    import threading
    heavy = {'x.friction.coulomb_N': 50.0, 'x.friction.static_N': 65.0,
             'drift.step_coulomb_scale': 1.2}
    # The test's own domain keeps these names private; cnc2 leaves /clock to cnc1.
    graphs = {'/cnc1': bring_up('/cnc1', context),
              '/cnc2': bring_up('/cnc2', context, {'worktable_plant': {'publish_clock': False}})}
    clients = {k: GraphClient(g.plant.get_namespace(), context) for k, g in graphs.items()}
    try:
        for c in clients.values():
            assert c.wait_for_graph(15.0)
        # Friction and drift changed on the running plant: they apply at once.
        clients['/cnc2'].set_plant_parameters(heavy)
        results = {}

        def run(key):
            results[key] = clients[key].run_motion(CIRCLE, mode='pulse', functions=PULSE)

        threads = [threading.Thread(target=run, args=(k,)) for k in clients]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60.0)
        assert set(results) == {'/cnc1', '/cnc2'}
        config2 = MachineConfig()
        config2.plant = core_params.replace(config2.plant, heavy)
        core1 = core_result(CIRCLE, 'pulse', PULSE)
        core2 = core_result(CIRCLE, 'pulse', PULSE, config2)
        assert_same_record(results['/cnc1'][0], core1[0])
        assert_same_record(results['/cnc2'][0], core2[0])
        assert_same_indicators(results['/cnc1'][1], core1[1])
        assert_same_indicators(results['/cnc2'][1], core2[1])
        assert results['/cnc1'][1]['J_x_um'] != results['/cnc2'][1]['J_x_um']
    finally:
        for c in clients.values():
            c.close()
        for g in graphs.values():
            g.shutdown()


def test_a_changed_machine_config_brings_up_the_same_machine(context):
    # What demo --set changes on the core runner becomes node parameters: plant, the slave's
    # nominal model (the observer tuning rule reads it), gains and compensation.
    changes = {'plant.seed': 3, 'plant.x.friction.coulomb_N': 25.0,
               'plant.x.table_mass_kg': 40.0, 'controller.y.velocity.p': 80.0,
               'compensation.lookahead_periods': 4.0}
    config = core_params.replace(MachineConfig(), changes)
    overrides = machine_config_overrides(config)
    assert overrides['worktable_plant'] == {'seed': 3, 'x.friction.coulomb_N': 25.0,
                                            'x.table_mass_kg': 40.0}
    assert overrides['slave_controller'] == {
        'nominal.x.friction.coulomb_N': 25.0, 'nominal.x.table_mass_kg': 40.0,
        'gains.y.velocity.p': 80.0, 'compensation.lookahead_periods': 4.0}
    assert machine_config_overrides(MachineConfig()) == {}
    with running_graph(namespace(), context, 15.0,
                       parameter_overrides_by_node=overrides) as (graph, client):
        for mode, functions in (('feedforward', FEEDFORWARD), ('dob', None)):
            record, ind = client.run_motion(CIRCLE, mode=mode, functions=functions)
            core_record, core_ind = core_result(CIRCLE, mode, functions, config)
            assert_same_record(record, core_record)
            assert_same_indicators(ind, core_ind)
            # and not the default machine's numbers
            assert not np.array_equal(record.columns['x.position_feedback_m'],
                                      core_result(CIRCLE, mode, functions)[0]
                                      .columns['x.position_feedback_m'])
        assert graph.error is None


@pytest.mark.wall_clock
def test_real_time_mode_runs_at_the_servo_period(context):
    with running_graph(namespace(), context, 15.0, clock_mode='real_time') as (graph, client):
        program = trajectory.sinusoid(0.05, half_period_s=0.2, axes=('x',), dwell_s=0.05)
        t0 = time.monotonic()
        record, ind = client.run_motion(program, mode='none')
        wall = time.monotonic() - t0
        assert len(record) == len(program)
        # Not faster than real time; the wall timer in Python keeps roughly to Ts.
        assert wall >= 0.9 * program.duration_s
        assert ind['contour'] == 'path' and ind['x_reversal_count'] == 1
        assert 0.0 < ind['J_x_um'] < 100.0


# ------------------------------------------------------------------------ configuration

def _yaml_parameters(name):
    text = (REPO / 'config' / f'{name}.yaml').read_text()
    data = yaml.safe_load(text)
    assert list(data) == [f'/**/{name}']
    return data[f'/**/{name}']['ros__parameters']


def _same(a, b):
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or a is None or b is None:
        return list(a or []) == list(b or [])
    return type(a) is type(b) and a == b


@pytest.mark.parametrize('name', list(NODE_CLASSES))
def test_config_files_hold_the_defaults(name, context):
    from_file = _yaml_parameters(name)
    declared = {k: v for k, (v, _) in default_parameters(name, context).items()}
    assert list(from_file) == list(declared), 'regenerate: python -m cnc_friction.client.graph ' \
                                              '--write-config config'
    for key, value in declared.items():
        assert _same(from_file[key], value), (key, from_file[key], value)
    assert (REPO / 'config' / f'{name}.yaml').read_text() == config_yaml(name)
    # The file loads into the node with the same values and types.
    node = NODE_CLASSES[name](context=context, namespace=namespace(), cli_args=[
        '--ros-args', '--params-file', str(REPO / 'config' / f'{name}.yaml')])
    try:
        for key, value in declared.items():
            assert _same(messages_value(node.get_parameter(key).value), value), key
    finally:
        node.destroy_node()


def messages_value(value):
    return list(value) if hasattr(value, 'typecode') or isinstance(value, (list, tuple)) \
        else value


def test_config_defaults_are_the_core_dataclass_defaults():
    plant = _yaml_parameters('worktable_plant')
    for key, value in core_params.flatten(WorktableParams()).items():
        assert _same(plant[key], value), key
    slave = _yaml_parameters('slave_controller')
    for key, value in core_params.flatten(ControllerParams()).items():
        assert _same(slave[controller_parameter_name(key)], value), key
    for key, value in core_params.flatten(CompensationParams()).items():
        assert _same(slave['compensation.' + key], value), key
    for key, value in core_params.flatten(WorktableParams()).items():
        if nominal_field(key):
            assert _same(slave[NOMINAL_PREFIX + key], value), key
    for key, value in core_params.flatten(SafetyParams()).items():
        assert _same(slave['safety.' + key], value), key
    for key, value in core_params.flatten(MotionLimits()).items():
        if limits_field(key):
            assert _same(slave['limits.' + key], value), key
    monitor = _yaml_parameters('performance_monitor')
    from cnc_friction.core.learning import LearningSettings
    settings = LearningSettings()
    assert monitor['monitoring_time_s'] == settings.monitoring_time_s
    assert 'required_J_um' not in monitor   # J_r is the supervisor's learning.required_J_m


def test_a_controls_law_gives_the_core_numbers_and_refuses_bad_values(machine):
    graph, client = machine
    slave = 'slave_controller'
    values = {'compensation.sinumerik.FRICT_COMP_CONST_MAX_mm_min': 90.0,
              'compensation.sinumerik.FRICT_COMP_TIME_s': 0.012,
              'compensation.sinumerik.FRICT_COMP_ACCEL3_m_s2': 0.06}
    client.set_parameters(slave, values)
    record, ind = client.run_motion(CIRCLE, mode='sinumerik')
    config = MachineConfig()
    config.compensation = core_params.replace(
        config.compensation, {k[len('compensation.'):]: v for k, v in values.items()})
    core_record, core_ind = core_result(CIRCLE, 'sinumerik', config=config)
    assert_same_record(record, core_record)
    assert_same_indicators(ind, core_ind)
    assert np.abs(record.columns['x.velocity_pulse_m_s']).max() > 0.0

    names = sorted(values) + ['compensation.sinumerik.FRICT_COMP_ACCEL2_m_s2']
    before = client.get_parameters(slave, names)
    for bad, words in (({'compensation.sinumerik.FRICT_COMP_ACCEL2_m_s2': 0.07}, 'a1 < a2 < a3'),
                       ({'compensation.sinumerik.FRICT_COMP_TIME_s': 2.0,
                         'compensation.sinumerik.FRICT_COMP_CONST_MAX_mm_min': 10.0},
                        r'FRICT_COMP_TIME_s out of range Min: 0.0005, Max: 1.0'),
                       ({'compensation.fagor.BAKTIME_ms': 101.0}, 'BAKTIME_ms .*Max: 100.0')):
        with pytest.raises(ValueError, match=words):
            client.set_parameters(slave, bad)
    assert client.get_parameters(slave, names) == before
    assert graph.slave.params['compensation'].sinumerik.FRICT_COMP_CONST_MAX_mm_min == 90.0

    # per-axis machine data: Y its own set, as on the core
    per_axis = {'compensation.per_axis_machine_data_ENABLE': True,
                'compensation.sinumerik_y.FRICT_COMP_TIME_s': 0.03}
    with pytest.raises(ValueError, match='a1 < a2 < a3'):
        client.set_parameters(slave, {'compensation.sinumerik_y.FRICT_COMP_ACCEL2_m_s2': 0.2})
    client.set_parameters(slave, per_axis)
    try:
        record, ind = client.run_motion(CIRCLE, mode='sinumerik')
        config.compensation = core_params.replace(
            config.compensation, {k[len('compensation.'):]: v for k, v in per_axis.items()})
        core_record, core_ind = core_result(CIRCLE, 'sinumerik', config=config)
        assert_same_record(record, core_record)
        assert_same_indicators(ind, core_ind)
    finally:
        client.set_parameters(slave, {'compensation.per_axis_machine_data_ENABLE': False})
