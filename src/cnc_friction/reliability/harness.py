"""
The test harness of the node graph, from an installed package (no checkout needed).

What the graph tests (test/test_reliability.py, test/test_bad_input.py,
test/test_two_computers.py, test/test_graph_learning.py, ...) and the reliability scenarios
(experiments.faults, experiments.learning_faults, experiments.refusals, experiments.soak)
share: a tap that sends programs and collects their states and records (MotionTap), record
and plant-state comparisons, the program corruptions a slave must refuse, a one-process
graph on a ROS domain of its own (TappedGraph), the core runner's reference records, and a
small learning. Nodes as processes of their own are started by nodes.processes (the console
scripts next to the running Python, else ``python -m``).
"""
from __future__ import annotations

from collections.abc import Callable
import contextlib
import math
import os
import uuid

import numpy as np

from ..core import trajectory
from ..core.learning import LearningSettings
from ..core.record import ServoRecord
from ..core.runner import MachineConfig, run_motion
from ..core.safety import ControlledStop
from ..core.trajectory import MotionProgram
from ..core.validation import MotionLimits
from ..nodes import init_context, SLAVE


# ------------------------------------------------------------- programs out, records back

class MotionTap:
    """
    Sends programs and collects their motion states and records, on a GraphClient's node.

    It does not block (GraphClient.run_motion waits for the end; fault tests need to act
    while a motion runs).

    ``states[motion_id]`` is every motion state of that id in arrival order; records come
    from a RecordAssembler of our own.
    """

    def __init__(self, client):
        from ..nodes.protocol import messages
        from ..nodes.protocol.record_stream import RecordStream
        self.client = client
        self.messages = messages
        self.states: dict[str, list[dict]] = {}
        self.records: dict[str, ServoRecord] = {}
        self.latest: dict = {}
        self._stream = RecordStream(client.node, self._on_state, self._done)

    def _done(self, assembly) -> None:
        if assembly is not None:
            self.records[assembly.motion_id] = assembly.record()
            while len(self.records) > 20:   # a soak must not keep every record
                del self.records[next(iter(self.records))]

    def _on_state(self, state: dict, completed) -> None:
        self.latest = state
        history = self.states.setdefault(str(state.get('motion_id')), [])
        history.append(state)
        del history[:-50]
        while len(self.states) > 200:
            del self.states[next(iter(self.states))]
        self._done(completed)

    # -- sending ---------------------------------------------------------------------------
    def trajectory(self, program: MotionProgram, motion_id: str, stamp_ns: int = 0,
                   reset: bool = True):
        info = self.messages.program_info(program, motion_id)
        info['reset'] = bool(reset)
        return self.messages.program_to_trajectory(program, info, stamp_ns)

    def send(self, msg, motion_id: str, timeout_s: float = 10.0) -> dict:
        """GraphClient.send_program, then the first state of ``motion_id`` this tap saw."""
        self.client.send_program(msg, motion_id, timeout_s)
        # The client's own reader of the same state may have run first.
        if not self.wait(lambda: motion_id in self.states, timeout_s):
            raise TimeoutError(f'{SLAVE} did not report program {motion_id}')
        return self.states[motion_id][0]

    def start(self, program: MotionProgram, motion_id: str | None = None,
              reset: bool = True, timeout_s: float = 10.0) -> str:
        """
        Reset the plant to the program's start and send the program.

        Lock step: the slave starts at that sample. Returns its motion id at once.
        """
        motion_id = motion_id or f'tap-{uuid.uuid4().hex[:8]}'
        stamp = self.client.reset_plant(program.start_position_m, timeout_s) if reset else 0
        self.send(self.trajectory(program, motion_id, stamp, reset), motion_id, timeout_s)
        return motion_id

    # -- waiting ---------------------------------------------------------------------------
    def state(self, motion_id: str) -> dict:
        history = self.states.get(motion_id)
        return dict(history[-1]) if history else {}

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        return self.client.spin_until(predicate, timeout_s)

    def wait_final(self, motion_id: str, timeout_s: float = 60.0) -> dict:
        from ..nodes.protocol.messages import FINAL_STATES
        if not self.wait(lambda: self.state(motion_id).get('state') in FINAL_STATES,
                         timeout_s):
            raise TimeoutError(f'motion {motion_id} did not end within {timeout_s} s '
                               f'(last state {self.state(motion_id)})')
        return self.state(motion_id)

    def wait_record(self, motion_id: str, timeout_s: float = 10.0) -> ServoRecord:
        if not self.wait(lambda: motion_id in self.records, timeout_s):
            raise TimeoutError(f'the record of {motion_id} did not arrive')
        return self.records[motion_id]


def records_equal(a: ServoRecord, b: ServoRecord) -> tuple[bool, str]:
    """(every column bit for bit and the same reversals, what differs first)."""
    if len(a) != len(b):
        return False, f'{len(a)} samples against {len(b)}'
    for name, column in b.columns.items():
        if not np.array_equal(a.columns[name], column):
            k = int(np.flatnonzero(a.columns[name] != column)[0])
            return False, f'{name} differs first at sample {k}'
    if a.reversals != b.reversals:
        return False, 'reversals differ'
    return True, ''


def plant_state(plant_node) -> tuple:
    """Return the plant's mechanical state and sample counter (what "the machine moved" means)."""
    wt = plant_node.worktable
    axes = tuple((ax.xm, ax.vm, ax.xt, ax.vt) for ax in wt.axes)
    return (plant_node.stamp_ns, wt.step_count, axes)


# ---------------------------------------------------------------------------- bad programs

# What each corruption must be refused with (a regular expression on the slave's reason).
PROGRAM_CORRUPTIONS = {
    'empty': 'no points',
    'one_point': 'at least 2 points',
    'joint_names': 'joint',
    'times_not_increasing': 'increase strictly',
    'times_not_from_zero': 'time 0',
    'non_finite': 'non-finite',
    'ragged_row': 'per point',
    'velocities_partial': 'every point or none',
    'accelerations_without_velocities': 'without velocities',
    'too_long': 'longer than',
    'beyond_stroke': 'stroke',
    'beyond_velocity': 'velocity command',
    'beyond_acceleration': 'acceleration command',
    'position_step': 'position steps|second difference',
    'not_at_rest': 'at rest',
    'start_elsewhere': 'the machine is at',
}
# The slave's default limits: the corruptions go beyond them.
LIMITS = MotionLimits()
STROKE_M = LIMITS.x.stroke_max_m   # the nominal stroke is +-STROKE_M on both axes


def _duration(ns: int):
    from builtin_interfaces.msg import Duration
    return Duration(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _ns(duration) -> int:
    return int(duration.sec) * 1_000_000_000 + int(duration.nanosec)


def corrupt_trajectory(msg, kind: str, **a):
    """
    Make the JointTrajectory ``msg`` bad in the way ``kind`` says.

    ``msg`` has one point per sample of a program within the stroke; ``kind`` is a key of
    PROGRAM_CORRUPTIONS; ``a`` picks where and how much (defaults: a fixed example).
    Changes ``msg`` in place and returns it.
    """
    import array
    pts = msg.points
    n = len(pts)
    i = int(a.get('index', n // 2)) % n
    j = int(a.get('joint', 0)) % 2
    if kind == 'empty':
        msg.points = []
    elif kind == 'one_point':
        msg.points = pts[:1]
    elif kind == 'joint_names':
        msg.joint_names = list(a.get('names', ['x', 'z']))
    elif kind == 'times_not_increasing':
        i = max(i, 1)
        back = int(round(float(a.get('back_s', 0.0)) * 1e9))
        pts[i].time_from_start = _duration(max(0, _ns(pts[i - 1].time_from_start) - back))
    elif kind == 'times_not_from_zero':
        shift = max(1, int(round(float(a.get('shift_s', 0.01)) * 1e9)))
        for pt in pts:
            pt.time_from_start = _duration(_ns(pt.time_from_start) + shift)
    elif kind == 'non_finite':
        field = a.get('field', 'positions')
        getattr(pts[i], field)[j] = float(a.get('value', math.nan))
    elif kind == 'ragged_row':
        pts[i].positions = array.array('d', list(pts[i].positions) + [0.0])
    elif kind == 'velocities_partial':
        pts[i].velocities = array.array('d')
    elif kind == 'accelerations_without_velocities':
        for pt in pts:
            pt.velocities = array.array('d')
    elif kind == 'too_long':
        end = pts[-1]
        end.time_from_start = _duration(int(float(a.get('duration_s', 700.0)) * 1e9))
        msg.points = [pts[0], end]
    elif kind == 'beyond_stroke':
        # Shift one axis so that it leaves the stroke by ``excess_m`` at its far end.
        column = [pt.positions[j] for pt in pts]
        excess = float(a.get('excess_m', 1e-3))
        shift = (STROKE_M - max(column) + excess if a.get('positive', True)
                 else -STROKE_M - min(column) - excess)
        for pt in pts:
            pt.positions[j] += shift
    elif kind == 'beyond_velocity':
        pts[i].velocities[j] = float(a.get('velocity_m_s', 2.0 * LIMITS.max_velocity_m_s))
    elif kind == 'beyond_acceleration':
        pts[i].accelerations[j] = float(a.get('acceleration_m_s2',
                                              2.0 * LIMITS.max_acceleration_m_s2))
    elif kind == 'position_step':
        step = float(a.get('step_m', 2e-3))
        for pt in pts[max(i, 1):]:
            pt.positions[j] += step
    elif kind == 'not_at_rest':
        k = -1 if a.get('at_end', False) else 0
        pts[k].velocities[j] = float(a.get('velocity_m_s', 0.05))
    elif kind == 'start_elsewhere':
        dx, dy = a.get('offset_m', (1e-3, 0.0))
        for pt in pts:
            pt.positions[0] += dx
            pt.positions[1] += dy
    else:
        raise ValueError(f'unknown corruption {kind!r}; expected one of '
                         f'{sorted(PROGRAM_CORRUPTIONS)}')
    return msg


def base_program() -> MotionProgram:
    """
    Return the short program the corruptions start from and the good one run after them.

    A learning-style reversal on both axes (1.1 s).
    """
    return trajectory.reversal_motion(0.05, axes=('x', 'y'))


# ---------------------------------------------------------------------------- the graph

class TappedGraph:
    """A one-process graph with its client and a tap, on a ROS domain of its own."""

    def __init__(self, clock_mode: str = 'lock_step', overrides: dict | None = None,
                 domain_id: int | None = None):
        from rclpy.context import Context

        from ..client.graph import running_graph
        self.context = Context()
        init_context(self.context,
                     domain_id=domain_id if domain_id is not None else 150 + os.getpid() % 40)
        self.namespace = '/rel' + uuid.uuid4().hex[:8]
        self._stack = contextlib.ExitStack()
        try:
            self.graph, self.client = self._stack.enter_context(running_graph(
                self.namespace, self.context, 30.0, parameter_overrides_by_node=overrides,
                clock_mode=clock_mode))
        except BaseException:
            self.close()
            raise
        self.tap = MotionTap(self.client)

    def reset_fault(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        return until_accepted(self.client, lambda: self.client.trigger('reset_fault'),
                              timeout_s)

    def close(self) -> None:
        import rclpy
        try:
            self._stack.close()
        finally:
            rclpy.try_shutdown(context=self.context)


def until_accepted(client, call: Callable[[], tuple[bool, str]],
                   timeout_s: float) -> tuple[bool, str]:
    """
    Call ``call()`` (a service's (accepted, message)) until accepted or ``timeout_s`` passes.

    Again and again, spinning the client; returns the last answer. A call not answered in
    its own time counts as not accepted (a node just restarted may not answer at first).
    """
    last = [(False, 'not called')]

    def accepted() -> bool:
        try:
            last[0] = call()
        except TimeoutError as exc:
            last[0] = (False, str(exc))
        return last[0][0]

    client.spin_until(accepted, timeout_s)
    return last[0]


def circle_mm(radius_mm: float = 5.0, feed_mm_min: float = 1000.0, **kw) -> MotionProgram:
    """Return trajectory.circle with the radius in mm and the feed in mm/min."""
    return trajectory.circle(radius_mm * 1e-3, trajectory.mm_min_to_m_s(feed_mm_min), **kw)


def core_record(program: MotionProgram, mode: str = 'none', functions=None) -> ServoRecord:
    """Return the core runner's record of ``program``: what the graph's must equal."""
    return run_motion(program, MachineConfig(), mode, functions)


def commanded_rows(record: ServoRecord, k0: int = 0, k1: int | None = None) -> np.ndarray:
    """
    Return samples k0..k1 of a record's commands, as ``stop_rows`` gives them.

    Rows of position, velocity, acceleration (x, y each).
    """
    return np.column_stack([record.get(a, c)[k0:k1] for c in
                            ('position_command_m', 'velocity_command_m_s',
                             'acceleration_command_m_s2') for a in 'xy'])


def stop_rows(stop: ControlledStop) -> np.ndarray:
    """Return a controlled stop's commands, as rows of ``commanded_rows``."""
    return np.array([list(s.position_m) + list(s.velocity_m_s) + list(s.acceleration_m_s2)
                     for s in (stop.sample(j) for j in range(len(stop)))])


# ------------------------------------------------------------------------------ learning

# A small learning (71 trials of 0.7 s): coarse duration steps, short trial motions (the
# graph learning tests' TINY too).
SMALL_LEARNING = LearningSettings(n1=1, n2=1, n3=1, coarse_iterations=4, fine_iterations=2,
                                  learner='efficient', amplitude_increment_m_s=0.001,
                                  duration_increment_s=0.012, monitoring_time_s=0.1,
                                  learning_approach_s=0.15)


def watch_learning_trials(client) -> dict:
    """
    Return motion id -> (learning id, trial, final state, started from a reset).

    The dict is filled as the slave ends learning motions.
    """
    from std_msgs.msg import String

    from ..nodes import LATCHED_READER_QOS
    from ..nodes.protocol import messages
    ended = {}

    def on_state(msg):
        state = messages.read_json(msg)
        info = state.get('program_info') or {}
        if info.get('learning_id') and state.get('state') in ('SUCCEEDED', 'ABORTED'):
            ended[state['motion_id']] = (info['learning_id'], info['trial'], state['state'],
                                         bool(info.get('reset')))

    client.node.create_subscription(String, f'{SLAVE}/motion_state', on_state,
                                    LATCHED_READER_QOS)
    return ended
