"""
The serialized (CDR) forms of the lock-step messages and of programs.

The plant, the slave and the graph client write and read the bytes themselves, so these must
be exactly what rclpy writes and reads for the same messages, and anything else must still be
understood (through rclpy's deserializer) or refused with a reason.
"""
import itertools
import math
import os
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import running_graph  # noqa: E402
from cnc_friction.core import trajectory, validation  # noqa: E402
from cnc_friction.core.runner import MachineConfig, run_motion  # noqa: E402
from cnc_friction.nodes import LOCK_STEP_QOS, PROGRAM_QOS  # noqa: E402
from cnc_friction.nodes.protocol import cdr, programs, stamps  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
VALUES = [0.0, -0.0, 1.5e-9, -0.0123456789, 3.0e3, math.pi, -1.0e-300, 5e-324]
STAMPS = [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234, (2 ** 31 - 1) * 10 ** 9]


# ------------------------------------------------------------------- feedback and commands

def test_lock_step_bytes_are_the_messages_rclpy_writes_and_reads():
    for stamp, (a, b, c, d) in zip(STAMPS * 4, itertools.permutations(VALUES, 4)):
        fb = deserialize_message(cdr.feedback_cdr(stamp, a, b, c, d), JointState)
        assert list(fb.name) == ['x', 'y'] and fb.header.frame_id == ''
        assert stamps.time_to_ns(fb.header.stamp) == stamp
        assert list(fb.position) == [a, c] and list(fb.velocity) == [b, d]
        assert len(fb.effort) == 0
        assert cdr.read_feedback_cdr(serialize_message(fb)) == (stamp, (a, b, c, d))
        assert cdr.read_feedback_cdr(cdr.feedback_cdr(stamp, a, b, c, d)) == \
            (stamp, (a, b, c, d))
        cmd = deserialize_message(cdr.command_cdr(stamp, a, b), JointState)
        assert list(cmd.name) == ['x', 'y'] and list(cmd.effort) == [a, b]
        assert len(cmd.position) == 0 and len(cmd.velocity) == 0
        assert cdr.read_command_cdr(serialize_message(cmd)) == (stamp, (a, b))
        assert cdr.read_command_cdr(cdr.command_cdr(stamp, a, b)) == (stamp, (a, b))
        clock = deserialize_message(cdr.clock_cdr(stamp), Clock)
        assert stamps.time_to_ns(clock.clock) == stamp


def test_other_joint_states_are_read_through_rclpy_or_refused():
    msg = JointState(name=['y', 'x'], position=[1.0, 2.0], velocity=[3.0, 4.0],
                     effort=[5.0, 6.0])
    msg.header.frame_id = 'table'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 7
    data = serialize_message(msg)
    assert cdr.read_feedback_cdr(data) == (3_000_000_007, (2.0, 4.0, 1.0, 3.0))
    assert cdr.read_command_cdr(data) == (3_000_000_007, (6.0, 5.0))
    for bad in (b'', b'\x00\x01\x00\x00' + b'\xff' * 80, serialize_message(JointState()),
                serialize_message(JointState(name=['x', 'z'], position=[1.0, 2.0],
                                             velocity=[1.0, 2.0], effort=[1.0, 2.0]))):
        for read in (cdr.read_feedback_cdr, cdr.read_command_cdr):
            with pytest.raises(ValueError):
                read(bad)


# ---------------------------------------------------------------------------------- programs

def _same_points(a, b):
    (na, ta, pa, va, aa), (nb, tb, pb, vb, ab) = a, b
    assert list(na) == list(nb)
    assert list(ta) == list(tb)   # bit for bit
    for x, y in ((pa, pb), (va, vb), (aa, ab)):
        assert (x is None) == (y is None)
        if x is not None:   # bit for bit, NaN and the sign of zero too
            assert [[float(v).hex() for v in r] for r in x] == \
                [[float(v).hex() for v in r] for r in y]


@pytest.mark.parametrize('pad', range(8))   # frame_id lengths: both point alignments
def test_program_bytes_are_the_program_message(pad):
    info = dict(programs.program_info(CIRCLE, 'm' + 'é' * (pad % 3)), pad='x' * pad)
    stamp = 1_000_000_000 * pad + 12345
    ref = programs.program_to_trajectory(CIRCLE, info, stamp)
    data = cdr.program_to_trajectory_cdr(CIRCLE, info, stamp)
    msg = deserialize_message(data, JointTrajectory)
    assert msg.header.frame_id == ref.header.frame_id
    assert msg.header.stamp == ref.header.stamp and list(msg.joint_names) == ['x', 'y']
    assert len(msg.points) == len(ref.points) == len(CIRCLE)
    for p, q in zip(msg.points, ref.points):
        assert p == q
    content = cdr.read_trajectory_cdr(data)
    assert content.stamp_ns == stamp and content.point_count == len(CIRCLE)
    _same_points(content.points(), programs.read_trajectory_points(ref))
    _same_points(cdr.read_trajectory_cdr(serialize_message(ref)).points(),
                 programs.read_trajectory_points(ref))
    program, got = programs.trajectory_to_program(content, CIRCLE.sample_period_s)
    expected, want = programs.trajectory_to_program(ref, CIRCLE.sample_period_s)
    assert got == want
    for name in ('time_s', 'position_m', 'velocity_m_s', 'acceleration_m_s2'):
        assert np.array_equal(getattr(program, name), getattr(expected, name)), name


def _trajectory(names, rows, frame_id='{}'):
    msg = JointTrajectory(joint_names=names)
    msg.header.frame_id = frame_id
    for k, (pos, vel, acc, eff) in enumerate(rows):
        pt = JointTrajectoryPoint(positions=pos, velocities=vel, accelerations=acc,
                                  effort=eff)
        pt.time_from_start.sec, pt.time_from_start.nanosec = k // 3, (k % 3) * 333_333_333
        msg.points.append(pt)
    return msg


NAN = float('nan')
OTHER_PROGRAMS = {
    'swapped joints': _trajectory(['y', 'x'], [([1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [])] * 5),
    'positions only': _trajectory(['x', 'y'], [([1.0, 2.0], [], [], [])] * 5),
    'no accelerations': _trajectory(['x', 'y'], [([1.0, 2.0], [0.0, 0.0], [], [])] * 7),
    'efforts': _trajectory(['x', 'y'], [([1.0, 2.0], [0.0, 0.0], [], [1.0])] * 4),
    'ragged': _trajectory(['x', 'y'], [([1.0, 2.0], [0.0, 0.0] if k % 2 else [], [], [])
                                       for k in range(6)]),
    'three joints': _trajectory(['x', 'y', 'z'], [([1.0, 2.0, 3.0], [], [], [])] * 3),
    'one position': _trajectory(['x', 'y'], [([1.0], [], [], [])] * 3),
    'empty': _trajectory(['x', 'y'], []),
    'one point': _trajectory(['x', 'y'], [([1.0, 2.0], [], [], [])]),
    'not finite': _trajectory(['x', 'y'], [([NAN, 2.0], [], [], [])] * 3),
}


@pytest.mark.parametrize('case', sorted(OTHER_PROGRAMS))
def test_other_programs_read_as_rclpy_reads_them(case):
    msg = OTHER_PROGRAMS[case]
    content = cdr.read_trajectory_cdr(serialize_message(msg))
    _same_points(content.points(), programs.read_trajectory_points(msg))
    assert content.point_count == len(msg.points)

    def outcome(m):
        try:
            return programs.trajectory_to_program(m, CIRCLE.sample_period_s)[0].position_m
        except ValueError as exc:
            return str(exc)

    a, b = outcome(content), outcome(msg)
    assert (a == b) if isinstance(a, str) else np.array_equal(a, b)


def test_bad_program_bytes_are_refused():
    good = cdr.program_to_trajectory_cdr(CIRCLE, {'name': 'c'})
    for bad in (b'', b'\x00\x01\x00\x00' + b'\xff' * 64, good[:-9], good[:100]):
        with pytest.raises(ValueError):
            cdr.read_trajectory_cdr(bad)


def test_point_arrays_are_validated_as_point_lists():
    t = np.arange(4) * 1e-3
    cases = [np.zeros((4, 2)), np.zeros((3, 2)), np.zeros((4, 3)), np.zeros((4, 0)),
             np.zeros((0, 2)), np.array([[0.0, NAN]] * 4), np.array([[np.inf, NAN]] * 4)]
    for pos, vel in itertools.product(cases, cases + [None]):
        as_lists = validation.validate_points(['x', 'y'], t.tolist(), pos.tolist(),
                                              None if vel is None else vel.tolist())
        assert validation.validate_points(['x', 'y'], t, pos, vel) == as_lists


# ------------------------------------------------------------------------------ on the graph

def test_nodes_ignore_bytes_they_cannot_read_and_keep_the_core_numbers(context):
    with running_graph('/t' + uuid.uuid4().hex[:10], context, 15.0,
                       parameter_overrides_by_node={'worktable_plant': {'publish_clock': False}}
                       ) as (graph, client):
        node = client.node
        junk = b'\x00\x01\x00\x00' + b'\x07' * 40
        pubs = [node.create_publisher(JointState, 'joint_states', LOCK_STEP_QOS),
                node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS),
                node.create_publisher(JointTrajectory, 'slave_controller/joint_trajectory',
                                      PROGRAM_QOS)]
        assert client.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 5.0)
        for pub in pubs:
            pub.publish(junk)
        client.spin_until(lambda: False, 0.3)
        for pub in pubs:
            node.destroy_publisher(pub)
        assert graph.alive and client.state()['slave_controller']['state'] == 'IDLE'
        record, _ = client.run_motion(CIRCLE, mode='none')
        core = run_motion(CIRCLE, MachineConfig(), 'none')
        for name, column in core.columns.items():
            assert np.array_equal(record.columns[name], column), name
    assert graph.error is None
