"""
Reliability of the node graph: faults injected, bad input refused, and a soak.

    python -m cnc_friction.experiments.reliability [--soak-hours H | --quick] [--out FILE]

(a) fault injections through the one-process graph (emergency stop mid-motion, a
    following-error fault from a friction jump on the running plant, a burst of service
    calls and parameter sets during a lock-step motion; in real time: the plant stops
    reporting, the slave stops commanding);
(b) bad input: corrupted motion programs, refused parameters, services in the wrong state -
    each must be refused with a reason and change nothing;
(c) a soak: ``--soak-hours`` of simulated machine time of mixed motions (circles at several
    feeds, S-curves, learning-style reversal motions, mode switches) in lock step, with the
    process's memory (VmRSS) and the wall time per servo step at the start and the end.

It writes docs/reliability.md (tables, the command and the date). The tests
(test/test_reliability.py, test/test_bad_input.py) check the same things precisely; this
module also holds the helpers they share (MotionTap, the program corruptions).
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
import contextlib
import datetime
import gc
import json
import math
import os
import platform
import sys
import threading
import time
import uuid

import numpy as np

from ..core import trajectory
from ..core.compensation import PulseFunctions
from ..core.learning import LearningSettings
from ..core.learning.session import learn_offline
from ..core.record import ServoRecord
from ..core.runner import MachineConfig, run_motion, ServoLoop
from ..core.safety import ControlledStop, SafetyParams
from ..core.trajectory import MotionProgram
from ..core.validation import MotionLimits
from ..nodes import init_context, MONITOR, PLANT, SLAVE, SUPERVISOR
from ..nodes.processes import process_env, process_log, start_node_process, stop_process

# The soak's memory bound: RSS growth from the end of the first cycle of motions (the
# imports, caches and the first programs of each kind are in by then) to the end.
MEMORY_BOUND_MB = 20.0
# The step latency bound: the last cycle's mean wall time per servo step at most this many
# times the first cycle's. A leak or a growing structure shows as a trend; a shared machine's
# load moves the mean by tens of percent from run to run, so the bound leaves room for that.
LATENCY_BOUND_RATIO = 2.0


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
        from ..nodes import messages
        from ..nodes.record_stream import RecordStream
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
        from ..nodes.messages import FINAL_STATES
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


def rss_mb() -> float:
    """Resident set size of this process (VmRSS of /proc/self/status), MB."""
    with open('/proc/self/status', encoding='ascii') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return math.nan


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


# ------------------------------------------------------------------------------ the checkout

def repo_root() -> str:
    """Return the checkout this module runs from: the report's commit and default path only."""
    return os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))


# ---------------------------------------------------------------------------- the graph

class Machine:
    """A one-process graph with its client and a tap, on a ROS domain of its own."""

    def __init__(self, clock_mode: str = 'lock_step', overrides: dict | None = None,
                 domain_id: int | None = None):
        from rclpy.context import Context

        from ..nodes.graph import running_graph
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


def _circle(radius_mm: float = 5.0, feed_mm_min: float = 1000.0, **kw) -> MotionProgram:
    return trajectory.circle(radius_mm * 1e-3, trajectory.mm_min_to_m_s(feed_mm_min), **kw)


def _core(program: MotionProgram, mode: str = 'none', functions=None) -> ServoRecord:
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


def _row(fault: str, injected: str, expected: str, observed: str, survived: bool,
         note: str = '') -> dict:
    return {'fault': fault, 'injected': injected, 'expected': expected, 'observed': observed,
            'survived': bool(survived), 'note': note}


def _guard(name: str, fn, *args) -> dict:
    """One injection; an exception is an outcome too (not survived), not the end of the run."""
    t0 = time.monotonic()
    try:
        row = fn(*args)
    except Exception as exc:   # noqa: BLE001 - reported in the table
        row = _row(name, '', '', f'{type(exc).__name__}: {exc}'[:300], False)
    row['wall_s'] = time.monotonic() - t0
    return row


# ------------------------------------------------------------------------ fault injection

def fault_emergency_stop(m: Machine) -> dict:
    decel, hold = 1.0, 0.2
    safety = SafetyParams(stop_deceleration_m_s2=decel, stop_hold_s=hold)
    m.client.set_slave_parameters({'safety.stop_deceleration_m_s2': decel,
                                   'safety.stop_hold_s': hold})
    program = _circle(25.0)
    try:
        mid = m.tap.start(program, f'estop-{uuid.uuid4().hex[:6]}')
        m.tap.wait(lambda: m.graph.slave.servo.k > 3000, 30.0)
        k0 = m.graph.slave.servo.k
        m.client.trigger('emergency_stop')
        k1 = m.graph.slave.servo.k
        final = m.tap.wait_final(mid, 60.0)
        rec = m.tap.wait_record(mid)
        k = final['fault']['sample_index']
        stop = ControlledStop(program.position_m[k - 1], program.velocity_m_s[k - 1], safety,
                              program.sample_period_s, offset=1)
        followed = np.array_equal(commanded_rows(rec, 0, k), np.column_stack(
            [program.position_m, program.velocity_m_s, program.acceleration_m_s2])[:k])
        braked = np.array_equal(commanded_rows(rec, k, k + len(stop)), stop_rows(stop))
        refused = _refused_while_latched(m)
    finally:
        m.client.set_slave_parameters({'safety.stop_deceleration_m_s2': 2.0,
                                       'safety.stop_hold_s': 0.05})
    reset, _ = m.reset_fault()
    same = records_equal(m.client.run_motion(_circle(), 'none')[0], _core(_circle()))[0]
    ok = (final['state'] == 'ABORTED' and final['fault']['code'] == 'emergency_stop'
          and k0 <= k <= k1 and followed and braked and refused and reset and same)
    return _row('emergency stop', f'~/emergency_stop at sample {k} of a 9693-sample circle',
                'controlled stop from the next sample at the set 1 m/s^2, ABORTED, latched',
                f"{final['state']}: {final['reason']}; first stop sample {k} (call in flight "
                f'during samples {k0}..{k1}); commands = core ControlledStop bit for bit: '
                f'{braked}; programs refused while latched: {refused}; reset: {reset}; '
                f'next motion = core: {same}', ok)


def _refused_while_latched(m: Machine) -> bool:
    program = _circle()
    stamp = m.client.reset_plant(program.start_position_m)
    m.client.spin_until(lambda: m.graph.slave._sample is not None
                        and m.graph.slave._sample[0] == stamp, 5.0)
    before = plant_state(m.graph.plant)
    mid = f'latched-{uuid.uuid4().hex[:6]}'
    m.tap.send(m.tap.trajectory(program, mid, stamp), mid)
    final = m.tap.wait_final(mid, 5.0)
    return (final['state'] == 'ABORTED' and 'fault latched' in final['reason']
            and plant_state(m.graph.plant) == before)


def fault_following_error(m: Machine, name: str, slave_values: dict, plant_values: dict,
                          restore: dict) -> dict:
    slave_defaults = m.client.get_parameters(SLAVE, list(slave_values)) if slave_values else {}
    if slave_values:
        m.client.set_slave_parameters(slave_values)
    program = _circle(25.0)
    try:
        mid = m.tap.start(program, f'fe-{uuid.uuid4().hex[:6]}')
        m.tap.wait(lambda: m.graph.slave.servo.k > 3000, 30.0)
        m.client.set_plant_parameters(plant_values)
        final = m.tap.wait_final(mid, 60.0)
        rec = m.tap.wait_record(mid)
        fault = final.get('fault') or {}
        k = fault.get('sample_index') or 0
        stop = ControlledStop([rec.get(a, 'position_feedback_m')[k] for a in 'xy'],
                              [rec.get(a, 'velocity_feedback_m_s')[k] for a in 'xy'],
                              SafetyParams(), program.sample_period_s, offset=0)
        braked = np.array_equal(commanded_rows(rec, k, k + len(stop)), stop_rows(stop))
        refused = _refused_while_latched(m)
    finally:
        m.client.set_plant_parameters(restore)
        if slave_defaults:
            m.client.set_slave_parameters(slave_defaults)
    reset, _ = m.reset_fault()
    same = records_equal(m.client.run_motion(_circle(), 'none')[0], _core(_circle()))[0]
    ok = (final['state'] == 'ABORTED' and fault.get('code') == 'following_error' and braked
          and refused and reset and same)
    injected = ', '.join(f'{k} = {v:g}' for k, v in {**slave_values, **plant_values}.items())
    return _row(name, f'{injected} at sample ~3000 of a circle',
                'following_error, stop from the measured state, ABORTED, latched',
                f"{final['state']}: {final['reason']}; stop = core ControlledStop from the "
                f'feedback of sample {k}: {braked}; refused while latched: {refused}; reset: '
                f'{reset}; next motion = core: {same}', ok)


def fault_plant_reset(m: Machine) -> dict:
    from std_srvs.srv import Trigger
    program = _circle(25.0)
    mid = m.tap.start(program, f'teleport-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 3000, 30.0)
    answer = m.client._call(m.client._reset, Trigger.Request(), 5.0)
    final = m.tap.wait_final(mid, 30.0)
    same = (final['state'] == 'SUCCEEDED'
            and records_equal(m.tap.wait_record(mid), _core(program))[0])
    ok = not answer.success and same
    return _row('plant reset during a motion', 'worktable_plant/reset at sample ~3000',
                'refused with a reason; the motion runs on unchanged',
                f'reset refused: {not answer.success} ({answer.message}); motion '
                f"{final['state']}, record = core bit for bit: {same}", ok)


def fault_lock_step_plant_silent(m: Machine) -> dict:
    """Lock step: the plant stops answering (a dead process): the slave's wall-time watch."""
    timeout_s = 0.5
    m.client.set_slave_parameters({'lock_step_feedback_timeout_s': timeout_s})
    mid = m.tap.start(_circle(25.0), f'silent-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 2000, 30.0)
    step = m.graph.plant._step
    m.graph.plant._step = lambda ix, iy: None
    t0 = time.monotonic()
    try:
        final = m.tap.wait_final(mid, 10.0)
        took = time.monotonic() - t0
        off = not m.graph.slave.servo.amplifiers_enabled
        refused, why = m.client.trigger('reset_fault')
    finally:
        m.graph.plant._step = step
        m.client.set_slave_parameters({'lock_step_feedback_timeout_s': 5.0})
    m.client.reset_plant((0.0, 0.0))      # fresh feedback: the cause is gone
    reset, _ = m.reset_fault(5.0)
    ok = 'stale_feedback' in final['reason'] and off and not refused and reset
    return _row('plant stops answering (lock step)', "the plant's steps stopped mid-motion",
                f'stale_feedback after lock_step_feedback_timeout_s = {timeout_s:g} s, '
                'amplifiers off, reset refused while the cause holds',
                f"{final['state']} after {took:.2f} s: {final['reason']}; amplifiers off: "
                f'{off}; reset while silent: {why}; reset after: {reset}', ok)


def fault_service_burst(m: Machine, calls: int = 1000) -> dict:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from ..nodes import NODE_NAMES
    from ..nodes.graph import GraphClient
    program = _circle(25.0, revolutions=3.0)
    core = _core(program)
    result = {}

    def run():
        try:
            result['out'] = m.client.run_motion(program, mode='none', timeout_s=600.0)
        except Exception as exc:   # noqa: BLE001
            result['error'] = exc

    other = GraphClient(m.namespace, m.context)
    watch = MotionTap(other)
    try:
        other.spin_until(lambda: other._get[SLAVE].service_is_ready(), 5.0)
        thread = threading.Thread(target=run)
        thread.start()
        mine = m.client.node.get_name()
        other.spin_until(lambda: watch.latest.get('state') == 'EXECUTING' and
                         str(watch.latest.get('motion_id')).startswith(mine), 30.0)
        motion_id = watch.latest.get('motion_id')
        setter = other.node.create_client(SetParameters, f'{PLANT}/set_parameters')
        friction = m.graph.plant.params['plant'].x.friction.coulomb_N
        names = {n: list(m.graph.nodes[n].get_parameters_by_prefix(''))[:20] for n in NODE_NAMES}
        requests = []
        for i in range(calls):
            kind = i % 6
            if kind < 4:
                requests.append((other._get[NODE_NAMES[kind]],
                                 GetParameters.Request(names=names[NODE_NAMES[kind]])))
            elif kind == 4:
                requests.append((other._triggers['get_indicators'], Trigger.Request()))
            else:
                requests.append((setter, SetParameters.Request(parameters=[Parameter(
                    'x.friction.coulomb_N', value=friction).to_parameter_msg()])))
        t0 = time.monotonic()
        flying, answered = [], 0
        for srv, req in requests:
            flying.append(srv.call_async(req))
            while len(flying) >= 16:
                other.executor.spin_once(timeout_sec=0.05)
                answered += sum(f.done() for f in flying)
                flying = [f for f in flying if not f.done()]
        other.spin_until(lambda: all(f.done() for f in flying), 30.0)
        answered += sum(f.done() for f in flying)
        burst_s = time.monotonic() - t0
        during = watch.state(motion_id).get('state') == 'EXECUTING'
        thread.join(600.0)
    finally:
        other.close()
    if 'error' in result:
        raise result['error']
    same, why = records_equal(result['out'][0], core)
    ok = answered == calls and during and same
    return _row('service burst', f'{calls} calls (get_parameters of every node, get_indicators, '
                'a live plant parameter set to its value) from a second client during a '
                f'{len(program)}-sample lock-step motion',
                "every call answered, no servo period missed: the record = the core's",
                f'{answered} answered in {burst_s:.2f} s, motion still running after: {during}; '
                f'record = core bit for bit: {same} {why}', ok)


def fault_real_time_plant_silent(m: Machine) -> dict:
    """Real time: the plant stops stepping (its process hangs): stale feedback, zero current."""
    from sensor_msgs.msg import JointState

    from ..nodes import LOCK_STEP_QOS
    commands = []
    m.client.node.create_subscription(JointState, 'current_command',
                                      lambda msg: commands.append(tuple(msg.effort)),
                                      LOCK_STEP_QOS)
    program = trajectory.sinusoid(0.05, half_period_s=1.0, axes=('x',), dwell_s=0.05)
    mid = m.tap.start(program, f'stale-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 300, 10.0)
    step = m.graph.plant._step
    m.graph.plant._step = lambda ix, iy: None
    try:
        final = m.tap.wait_final(mid, 10.0)
        m.client.spin_until(lambda: False, 0.1)
        refused, why = m.client.trigger('reset_fault')
    finally:
        m.graph.plant._step = step
    reset, _ = m.reset_fault(5.0)
    ok = ('stale_feedback' in final['reason'] and commands and commands[-1] == (0.0, 0.0)
          and not refused and reset)
    return _row('plant stops reporting (real time)', "the plant's steps stopped mid-motion",
                'stale_feedback, zero current at once, reset refused while the cause holds',
                f"{final['state']}: {final['reason']}; last command "
                f'{commands[-1] if commands else None}; reset while stale: {why}; reset after: '
                f'{reset}', ok)


def fault_real_time_slave_silent(m: Machine) -> dict:
    """Real time: the slave's commands stop reaching the plant: its watchdog zeroes them."""
    import types
    applied = []
    step = m.graph.plant.worktable.step

    def logged(ix, iy):
        applied.append((time.monotonic(), ix, iy))
        step(ix, iy)

    m.graph.plant.worktable.step = logged
    timeout_s = m.graph.plant.params['command_timeout_s']
    mid = m.tap.start(_circle(), f'silent-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 500, 10.0)
    publisher = m.graph.slave._pub_cmd
    m.graph.slave._pub_cmd = types.SimpleNamespace(publish=lambda msg: None)
    silent_at = time.monotonic()
    try:
        final = m.tap.wait_final(mid, 10.0)
        m.client.spin_until(lambda: False, 0.2)
    finally:
        m.graph.slave._pub_cmd = publisher
        m.graph.plant.worktable.step = step
    late = [(ix, iy) for t, ix, iy in applied if t > silent_at + timeout_s + 0.003]
    zero = bool(late) and all(c == (0.0, 0.0) for c in late)
    m.reset_fault(5.0)
    return _row('slave stops commanding (real time)', "the slave's commands stopped mid-motion",
                f'the plant applies zero current after command_timeout_s = {timeout_s:g} s',
                f'{len(late)} later steps, all at zero current: {zero}; the slave: '
                f"{final['state']}: {final['reason']}", zero)


def fault_real_time_late_slave(m: Machine) -> dict:
    """
    Real time: the slave's executor runs late every period, then the plant stops.

    Another 2.5 ms job per 1 ms period; the stale-feedback watch must still fire.
    """
    m.client.set_slave_parameters({'safety.feedback_stale_periods': 20})
    program = trajectory.sinusoid(0.05, half_period_s=2.0, axes=('x',), dwell_s=0.05)
    mid = m.tap.start(program, f'late-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 200, 10.0)
    timer = m.graph.slave.create_timer(1e-3, lambda: time.sleep(0.0025))
    step = m.graph.plant._step
    try:
        m.client.spin_until(lambda: False, 0.3)
        m.graph.plant._step = lambda ix, iy: None
        t0 = time.monotonic()
        m.tap.wait(lambda: m.tap.state(mid).get('state') == 'ABORTED', 5.0)
        took = time.monotonic() - t0
        final = m.tap.state(mid)
    finally:
        m.graph.slave.destroy_timer(timer)
        m.graph.plant._step = step
    m.client.spin_until(lambda: False, 0.1)
    reset, _ = m.reset_fault(5.0)
    m.client.set_slave_parameters({'safety.feedback_stale_periods': 5})
    ok = 'stale_feedback' in final.get('reason', '') and reset
    return _row('plant stops reporting to a late slave (real time)',
                "a 2.5 ms job on the slave's executor every 1 ms, then the plant's steps "
                'stopped', 'stale_feedback all the same (feedback_stale_periods 20)',
                f"{final.get('state')} after {took:.2f} s: {final.get('reason')}; reset: "
                f'{reset}', ok)


def fault_input_cases(m_ls: Machine, m_rt: Machine) -> list[dict]:
    """
    Run the input-fault cases.

    A non-finite current, an emergency stop while idle, a command held across a reset.
    """
    from sensor_msgs.msg import JointState

    from ..nodes import LOCK_STEP_QOS
    from ..nodes import messages
    rows = []
    # A non-finite current command to the lock-step plant.
    c = m_ls.client
    c.reset_plant((0.0, 0.0))
    pub = c.node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
    c.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    c.spin_until(lambda: False, 0.05)
    before = plant_state(m_ls.graph.plant)
    refused0 = m_ls.graph.plant.refused_commands
    pub.publish(messages.current_command(m_ls.graph.plant.stamp_ns, math.nan, 0.0))
    c.spin_until(lambda: False, 0.2)
    after = plant_state(m_ls.graph.plant)
    c.node.destroy_publisher(pub)
    rows.append(_row('NaN current command', "current_command (NaN, 0) with the plant's stamp",
                     'ignored (no step, the state unchanged)',
                     f'commands refused: {m_ls.graph.plant.refused_commands - refused0}; '
                     f'state unchanged: {after == before}', after == before))
    c.reset_plant((0.0, 0.0))
    # An emergency stop while idle after a motion.
    c.run_motion(_circle(), 'none')
    c.trigger('emergency_stop')
    off = not m_ls.graph.slave.servo.amplifiers_enabled
    reset, why = m_ls.reset_fault(2.0)
    same = records_equal(c.run_motion(_circle(), 'none')[0], _core(_circle()))[0]
    rows.append(_row('emergency stop while idle', '~/emergency_stop after a motion ended',
                     'amplifiers off at once (nothing to brake), latched, then reset',
                     f'amplifiers off at the call: {off}; reset: {reset} ({why}); next motion '
                     f'= core: {same}', off and reset and same))
    # A reset in real time right after a command.
    rc = m_rt.client
    rc.set_plant_parameters({'command_timeout_s': 0.5})
    rc.reset_plant((0.0, 0.0))
    pub = rc.node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
    rc.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    pub.publish(messages.current_command(m_rt.graph.plant.stamp_ns, 0.3, 0.3))
    rc.spin_until(lambda: False, 0.05)
    rc.reset_plant((0.0, 0.0))
    rc.spin_until(lambda: False, 0.1)
    moved = abs(m_rt.graph.plant.worktable.axes[0].xt)
    rc.node.destroy_publisher(pub)
    rc.set_plant_parameters({'command_timeout_s': 0.01})
    rows.append(_row('command held across a reset (real time)',
                     'a 0.3 A command, then worktable_plant/reset (command_timeout_s 0.5 s)',
                     'the reset drops it: the axes stay at rest',
                     f'moved {moved * 1e6:.3g} um in 0.1 s', moved < 1e-7))
    return rows


# ------------------------------------------------------------------- faults during learning

# A small learning (71 trials of 0.7 s): coarse duration steps, short trial motions (the
# graph learning tests' TINY too).
SMALL_LEARNING = LearningSettings(n1=1, n2=1, n3=1, coarse_iterations=4, fine_iterations=2,
                                  learner='efficient', amplitude_increment_m_s=0.001,
                                  duration_increment_s=0.012, monitoring_time_s=0.1,
                                  learning_approach_s=0.15)


def _small_learning_values() -> dict:
    from ..nodes.learning_supervisor import learning_parameter_values
    return learning_parameter_values(SMALL_LEARNING)


def watch_learning_trials(client) -> dict:
    """
    Return motion id -> (learning id, trial, final state, started from a reset).

    The dict is filled as the slave ends learning motions.
    """
    from std_msgs.msg import String

    from ..nodes import LATCHED_READER_QOS, messages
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


def _reference_learning(**interruptions):
    return learn_offline(SMALL_LEARNING, ServoLoop(MachineConfig()), **interruptions)[0]


def _start_learning(client, timeout_s: float = 30.0) -> str:
    ok, text = until_accepted(client, client.start_learning, timeout_s)
    if not ok:
        raise RuntimeError(f'start_learning refused: {text}')
    return text


def learning_fault_in_a_trial() -> dict:
    m = Machine(domain_id=110 + os.getpid() % 10)
    try:
        ended = watch_learning_trials(m.client)
        slave = m.graph.slave
        step, injected = slave._step, []

        def faulty(stamp, fb):
            info = slave._motion.get('program_info') or {}
            if info.get('trial') == 6 and slave.servo.k == 100 and not injected:
                injected.append(True)
                fb = (fb[0] + 2e-3,) + tuple(fb[1:])
            step(stamp, fb)

        slave._step = faulty
        m.client.set_parameters('learning_supervisor', _small_learning_values())
        _start_learning(m.client)
        final = m.client.wait_learning(300.0)
        aborted = sorted(n for _, n, st, _ in ended.values() if st == 'ABORTED')
        same = (final['state'] == 'SUCCEEDED' and {**m.client.learned_functions().to_dict(),
                                                   'notes': []}
                == {**_reference_learning(invalid={6}).to_dict(), 'notes': []})
    finally:
        m.close()
    return _row('following error in a learning trial',
                '2 mm of position feedback error at sample 100 of trial 6',
                "the trial's fault stops the axes, is reset by the supervisor, the trial is "
                'invalid (retried), the learning goes on',
                f"trials ABORTED: {aborted}; learning {final['state']} after "
                f"{final['trial_count']} trials; functions = the core's learning with trial 6 "
                f'invalid, bit for bit: {same}', aborted == [6] and same)


def learning_emergency_stop() -> dict:
    m = Machine(domain_id=112 + os.getpid() % 10)
    try:
        ended = watch_learning_trials(m.client)
        m.client.set_parameters('learning_supervisor', _small_learning_values())
        _start_learning(m.client)
        m.client.spin_until(lambda: m.client.supervisor_state().get('trial_count', 0) >= 10,
                            60.0)
        m.client.trigger('emergency_stop')
        stopped = m.client.wait_learning(30.0)
        told = stopped['trial_count']
        refused, why = m.client.start_learning()
        m.reset_fault()
        text = _start_learning(m.client)
        final = m.client.wait_learning(300.0)
        resets = {n for lid, n, st, r in ended.values() if r and lid == final['learning_id']}
        again = sorted(n for lid, n, st, _ in ended.values() if lid == final['learning_id'])
        same = (final['state'] == 'SUCCEEDED' and m.client.learned_functions().to_dict()
                == _reference_learning(resets=resets).to_dict())
    finally:
        m.close()
    ok = (stopped['state'] == 'ABORTED' and not refused and f'{told} trials replayed' in text
          and again[0] == told + 1 and same)
    return _row('emergency stop during learning', '~/emergency_stop after 10 trials',
                'the learning stops (ABORTED, checkpoint kept); refused while latched; after '
                '~/reset_fault it resumes without repeating a completed trial',
                f"{stopped['state']}: {stopped['reason'][:160]}...; start while latched: {why}; "
                f'resumed: {text[:60]}...; first trial run again: {again[0]}; functions = the '
                f"core's learning with the same resets, bit for bit: {same}", ok)


def _checkpoint_lines(path: str) -> list[dict]:
    """
    Return the told trials in a checkpoint, after its header line.

    A line cut by a kill is not one.
    """
    with open(path, encoding='utf-8') as f:
        lines = [ln for ln in f.read().split('\n')[1:] if ln.strip()]
    trials = []
    for line in lines:
        try:
            trials.append(json.loads(line))
        except ValueError:
            break
    return trials


def _checkpoint_trials(path: str) -> tuple[int, set[int]]:
    """(trials in a checkpoint, the numbers of those with an invalid result)."""
    trials = _checkpoint_lines(path)
    return len(trials), {i + 1 for i, t in enumerate(trials) if not t['result']['valid']}


def first_difference(told: list[dict], history: list) -> dict | None:
    """
    Return the first trial where the graph's told trials and the core's history differ.

    The graph's told trials are checkpoint lines, the core's history (trial, result) pairs;
    the difference shows both sides as checkpoint lines. None when one is a prefix of the
    other.
    """
    from ..core.learning.checkpoint import result_to_dict, trial_to_dict
    for n, (line, (trial, result)) in enumerate(zip(told, history), start=1):
        core = json.loads(json.dumps({'trial': trial_to_dict(trial),
                                      'result': result_to_dict(result)}))
        if line != core:
            return {'trial': n, 'graph': line, 'core': core}
    return None


def _follow_checkpoint(path: str, told: list, stop: threading.Event) -> None:
    """Keep in ``told`` the longest run of trials the checkpoint at ``path`` has held."""
    while not stop.wait(0.05):
        try:
            lines = _checkpoint_lines(path)
        except (OSError, ValueError, KeyError):
            continue
        if len(lines) > len(told):
            told[:] = lines


def learning_through_killed_processes(work_dir: str, domain_id: int | None = None,
                                      kill_delays_s: tuple = (0.0, 0.0, 0.0)) -> dict:
    """
    Run the four nodes as processes (scripts/*) and kill them one at a time mid-learning.

    SIGKILL to the supervisor mid-learning and a new one resumes; then SIGKILL to the
    plant: the learning stops with a clear state, a new plant, ~/reset_fault, and it
    resumes; then the same kill with the slave. A start while a restarted node does not
    answer the supervisor yet stops in its preparation and is made again
    (``restarted_preparations``). What happened, for the caller to judge: the trials kept
    at each kill, the answers, which trials ran in which learning, and whether the
    functions equal the core's learning with the same resets (if not, the first trial that
    differs). kill_delays_s: waits (supervisor, plant, slave) after the 12 trials before
    each kill, to land the kills in other phases of a trial.
    """
    import signal

    import rclpy
    from rclpy.context import Context

    from ..core.learning.checkpoint import checkpoint_path
    from ..nodes import NODE_NAMES
    from ..nodes.graph import GraphClient
    from ..nodes.learning_supervisor import default_functions_file
    domain = domain_id if domain_id is not None else 20 + os.getpid() % 40
    ns = '/k' + uuid.uuid4().hex[:10]
    home = os.path.join(work_dir, 'home')
    env = process_env(domain, udp_only=True, CNC_FRICTION_HOME=home)
    # A dead plant is seen within 3 s (5 s by default); a loaded machine can stall a live
    # one for a second.
    parameters = {SLAVE: {'lock_step_feedback_timeout_s': 3.0}}
    procs, runs, out = {}, {}, {}

    def start(name):
        runs[name] = runs.get(name, 0) + 1
        procs[name] = start_node_process(name, ns, env, os.path.join(
            work_dir, f'{name}.{runs[name]}.log'), parameters.get(name))

    def kill(name):
        delay = dict(zip((SUPERVISOR, PLANT, SLAVE), kill_delays_s))[name]
        if delay > 0:
            client.spin_until(lambda: False, delay)   # states keep coming in meanwhile
        stop_process(procs[name], signal.SIGKILL)

    def plant_answers() -> bool:
        try:
            client.get_parameters(PLANT, ['clock_mode'], timeout_s=1.0)
            return True
        except TimeoutError:
            return False

    ctx = Context()
    init_context(ctx, domain_id=domain)
    client = GraphClient(ns, ctx)
    stop_tail = threading.Event()
    old_home = os.environ.get('CNC_FRICTION_HOME')
    os.environ['CNC_FRICTION_HOME'] = home   # this process reads the same files
    try:
        ended = watch_learning_trials(client)
        for name in NODE_NAMES:
            start(name)
        if not client.wait_for_graph(90.0):
            raise RuntimeError('the processes did not come up')
        path = checkpoint_path(default_functions_file(ns, 'pulse'))
        # Every told trial, for a learning that does not end as the core's: the checkpoint
        # only grows (a resume rewrites the same lines) until the learning's end removes it.
        told: list[dict] = []
        tail = threading.Thread(target=_follow_checkpoint, args=(path, told, stop_tail),
                                daemon=True)
        tail.start()

        def state():
            return client.supervisor_state(0.0)

        def wait(predicate, timeout_s, what, learning_id=None):
            """Until predicate(); a learning (learning_id) that ends meanwhile fails at once."""
            def done():
                s = state()
                if (learning_id is not None and s.get('learning_id') == learning_id
                        and s.get('state') in ('ABORTED', 'CANCELED', 'SUCCEEDED')):
                    return True
                return predicate()
            if not client.spin_until(done, timeout_s) or not predicate():
                raise TimeoutError(f'waited {timeout_s:g} s for {what}; the supervisor: '
                                   f'{json.dumps(state())[:1500]}\nnode logs:\n'
                                   + '\n'.join(f'--- {p.log_path}\n{process_log(p, 600)}'
                                               for p in procs.values()))

        def resume(timeout_s: float) -> str:
            """
            ~/start_learning until a learning gets past its preparation; the answer.

            A node just restarted may not answer the supervisor for some seconds (DDS
            discovery; the dead node's endpoints stay matched until its lease ends), and a
            learning started then stops in its preparation ("no answer from ..."), nothing
            run, the checkpoint kept: the user's remedy, starting it again, is applied here.
            """
            deadline = time.monotonic() + timeout_s
            while True:
                text = _start_learning(client, max(1.0, deadline - time.monotonic()))
                lid = client._learning_id
                wait(lambda: state().get('learning_id') == lid
                     and state().get('stage') not in ('preparing', ''),
                     max(1.0, deadline - time.monotonic()), f'learning {lid} to start')
                s = state()
                if not (s.get('state') == 'ABORTED' and s.get('stage') == 'failed'
                        and 'no answer from' in s.get('reason', '')
                        and time.monotonic() < deadline):
                    return text
                out.setdefault('restarted_preparations', []).append(s['reason'])

        # The supervisor is killed mid-learning; a new one resumes from the checkpoint.
        client.set_parameters(SUPERVISOR, _small_learning_values())
        resume(60.0)
        ids = [client._learning_id]
        wait(lambda: state().get('trial_count', 0) >= 12, 120.0, '12 trials', ids[0])
        kill(SUPERVISOR)
        told1, _ = _checkpoint_trials(path)
        out['kept_at_supervisor_kill'] = told1
        start(SUPERVISOR)
        wait(lambda: state().get('learning_id') != ids[0] and state().get('slave_seen')
             and state().get('state') == 'IDLE', 60.0, 'the new supervisor')
        client.set_parameters(SUPERVISOR, _small_learning_values(), timeout_s=30.0)
        out['resume_after_supervisor'] = resume(60.0)
        ids.append(client._learning_id)

        def kill_mid_learning(name: str, after: int, key: str) -> set[int]:
            """12 more trials, SIGKILL to ``name``: the learning must stop by itself."""
            wait(lambda: state().get('trial_count', 0) >= after + 12, 120.0, '12 more trials',
                 ids[-1])
            kill(name)
            stopped = client.wait_learning(60.0, learning_id=ids[-1])
            out[f'after_{key}_kill'] = {k: stopped.get(k)
                                        for k in ('state', 'reason', 'trial_count')}
            out[f'kept_at_{key}_kill'], invalid = _checkpoint_trials(path)
            return invalid

        # The plant is killed mid-learning: stale feedback on the slave, the learning stops.
        kill_mid_learning(PLANT, told1, 'plant')
        start(PLANT)
        out['reset_fault'] = until_accepted(client, lambda: client.trigger('reset_fault', 2.0),
                                            60.0)[0]
        # The dead plant's services stay matched until its DDS lease runs out.
        client.spin_until(plant_answers, 60.0)
        out['resume_after_plant'] = resume(60.0)
        ids.append(client._learning_id)
        # The slave is killed mid-learning: no answer from it, the learning stops. Invalid
        # trials (a record cut off by the dying slave is one) are replayed as such below.
        invalid = kill_mid_learning(SLAVE, out['kept_at_plant_kill'], 'slave')
        out['invalid'] = sorted(invalid)
        start(SLAVE)
        wait(lambda: client.state(0.0).get(SLAVE, {}).get('state') == 'IDLE', 60.0,
             'the new slave')
        out['resume_after_slave'] = resume(60.0)
        final = client.wait_learning(300.0)
        ids.append(final['learning_id'])
        out['final'] = {k: final.get(k) for k in ('state', 'reason', 'trial_count')}
        out['checkpoint_left'] = os.path.exists(path)
        out['trials'] = {lid: sorted({(n, st, r) for i, n, st, r in ended.values() if i == lid})
                         for lid in ids}
        out['learning_ids'] = ids
        resets = {n for i, n, st, r in ended.values() if r}
        out['resets'] = sorted(resets)
        history: list = []
        reference = _reference_learning(resets=resets, invalid=invalid, history=history)
        out['same_as_core'] = (final['state'] == 'SUCCEEDED' and
                               client.learned_functions().to_dict() == reference.to_dict())
        if not out['same_as_core']:
            out['told_trials'], out['core_trials'] = len(told), len(history)
            out['first_difference'] = first_difference(told, history)
    finally:
        stop_tail.set()
        if old_home is None:
            os.environ.pop('CNC_FRICTION_HOME', None)
        else:
            os.environ['CNC_FRICTION_HOME'] = old_home
        client.close()
        rclpy.try_shutdown(context=ctx)
        for proc in procs.values():
            stop_process(proc)
    return out


def learning_processes_killed() -> dict:
    import tempfile
    with tempfile.TemporaryDirectory(prefix='cnc_friction_kill_') as work:
        o = learning_through_killed_processes(work)
    t1, t2, t3 = o['kept_at_supervisor_kill'], o['kept_at_plant_kill'], o['kept_at_slave_kill']
    ok = (f'{t1} trials replayed' in o['resume_after_supervisor']
          and o['after_plant_kill']['state'] == 'ABORTED'
          and 'stale_feedback' in o['after_plant_kill']['reason']
          and f'{t2} trials replayed' in o['resume_after_plant']
          and o['after_slave_kill']['state'] == 'ABORTED'
          and f'{t3} trials replayed' in o['resume_after_slave']
          and o['final']['state'] == 'SUCCEEDED' and o['same_as_core']
          and o['resets'] == [1, t1 + 1, t2 + 1, t3 + 1])
    return _row('processes killed during learning', 'SIGKILL to the learning_supervisor '
                'process after 12 trials, a new one; then to the worktable_plant process, a '
                'new one; then to the slave_controller process, a new one',
                'resume from the checkpoint each '
                'time (a start while a node does not answer stops in its preparation, nothing '
                'run, and the next start resumes), no completed trial repeated, nothing '
                'accepted lost',
                f'supervisor killed with {t1} trials kept, a new one resumed; plant killed: '
                f"learning {o['after_plant_kill']['state']} "
                f"({o['after_plant_kill']['reason'][:70]}...), {t2} trials kept; starts "
                f"stopped in preparation: {len(o.get('restarted_preparations', []))}; "
                'slave killed: '
                f"learning {o['after_slave_kill']['state']} "
                f"({o['after_slave_kill']['reason'][:70]}...), {t3} trials kept; each resumed; "
                f"{o['final']['state']} after {o['final']['trial_count']} trials; resets at "
                f"trials {o['resets']}, invalid {o['invalid']}; functions = the core's learning "
                f"with those, bit for bit: {o['same_as_core']}", ok)


def run_faults() -> list[dict]:
    rows = []
    m = Machine()
    try:
        rows.append(_guard('emergency stop', fault_emergency_stop, m))
        rows.append(_guard('friction jump', fault_following_error, m, 'friction jump',
                           {'safety.following_error_limit_m': 25e-6},
                           {'x.friction.coulomb_N': 300.0, 'x.friction.static_N': 300.0},
                           {'x.friction.coulomb_N': 33.0, 'x.friction.static_N': 43.0}))
        rows.append(_guard('amplifier current drop', fault_following_error, m,
                           'amplifier current drop', {}, {'x.peak_current_A': 0.1},
                           {'x.peak_current_A': 20.0}))
        rows.append(_guard('plant reset during a motion', fault_plant_reset, m))
        rows.append(_guard('service burst', fault_service_burst, m))
        rt = Machine('real_time', domain_id=190 + os.getpid() % 40)
        try:
            rows.append(_guard('plant stops reporting', fault_real_time_plant_silent, rt))
            rows.append(_guard('slave stops commanding', fault_real_time_slave_silent, rt))
            rows.append(_guard('late slave', fault_real_time_late_slave, rt))
            try:
                rows += fault_input_cases(m, rt)
            except Exception as exc:   # noqa: BLE001
                rows.append(_row('input cases', '', '', f'{type(exc).__name__}: {exc}', False))
        finally:
            rt.close()
        rows.append(_guard('plant stops answering', fault_lock_step_plant_silent, m))
    finally:
        m.close()
    rows.append(_guard('learning: fault in a trial', learning_fault_in_a_trial))
    rows.append(_guard('learning: emergency stop', learning_emergency_stop))
    rows.append(_guard('learning: processes killed', learning_processes_killed))
    return rows


# ------------------------------------------------------------------------------ bad input

def _raw_set(m: Machine, node: str, parameters) -> tuple[bool, str]:
    from rcl_interfaces.srv import SetParametersAtomically
    client = m.client.node.create_client(SetParametersAtomically,
                                         f'{node}/set_parameters_atomically')
    try:
        request = SetParametersAtomically.Request(
            parameters=[p.to_parameter_msg() for p in parameters])
        result = m.client._call(client, request, 5.0).result
    finally:
        m.client.node.destroy_client(client)
    return result.successful, result.reason


def _snapshot(m: Machine, node: str) -> dict:
    params = m.graph.nodes[node].get_parameters_by_prefix('')
    names = sorted(params)
    values = m.client.get_parameters(node, names)
    return {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items()}


def bad_parameter_cases():
    """(node, description, [rclpy Parameter]) - every one must be refused."""
    from rclpy.parameter import Parameter
    P, DA = Parameter, Parameter.Type.DOUBLE_ARRAY

    def pulse(ch, a_acc, a_amp, d_acc, d_dur):
        return [P(f'pulse.{ch}.amplitude.points_acceleration_m_s2', DA, a_acc),
                P(f'pulse.{ch}.amplitude.points_amplitude', DA, a_amp),
                P(f'pulse.{ch}.duration.points_acceleration_m_s2', DA, d_acc),
                P(f'pulse.{ch}.duration.points_duration_s', DA, d_dur)]

    return [
        (SLAVE, 'gain out of range (1e6)', [P('gains.x.position.p', value=1.0e6)]),
        (SLAVE, 'gain NaN', [P('gains.x.position.p', value=math.nan)]),
        (SLAVE, 'gain of the wrong type (string)', [P('gains.x.position.p', value='fast')]),
        (SLAVE, 'gain of the wrong type (integer)', [P('gains.x.position.p', value=80)]),
        (SLAVE, 'unknown compensation mode', [P('compensation.mode', value='magic')]),
        (SLAVE, 'a good gain with an unknown mode (atomic)',
         [P('gains.x.position.p', value=80.0), P('compensation.mode', value='magic')]),
        (SLAVE, 'read-only servo period', [P('sample_period_s', value=0.002)]),
        (SLAVE, 'read-only nominal plant', [P('nominal.x.table_mass_kg', value=30.0)]),
        (SLAVE, 'following-error limit inf', [P('safety.following_error_limit_m',
                                                value=math.inf)]),
        (SLAVE, 'pulse arrays of different lengths',
         pulse('x', [0.01, 0.1], [0.002], [0.01], [0.02])),
        (SLAVE, 'pulse amplitude NaN', pulse('y', [0.01], [math.nan], [0.01], [0.02])),
        (SLAVE, "two of a channel's four arrays",
         pulse('x_pos', [0.01], [0.002], [], [])),
        (SLAVE, 'pulse durations not increasing in acceleration',
         pulse('x_neg', [0.01], [0.002], [0.1, 0.01], [0.02, 0.01])),
        (SLAVE, 'pulse acceleration <= 0 on a log-scale GRNN',
         pulse('y_pos', [0.0, 0.1], [0.002, 0.003], [0.01], [0.02])),
        (SLAVE, 'block size 0', [P('block_size', value=0)]),
        (PLANT, 'initial position outside the stroke', [P('initial_position_m', DA, [0.5, 0.0])]),
        (PLANT, 'initial position NaN', [P('initial_position_m', DA, [math.nan, 0.0])]),
        (PLANT, 'initial position of 3 values', [P('initial_position_m', DA, [0.0, 0.0, 0.0])]),
        (PLANT, 'negative friction', [P('x.friction.coulomb_N', value=-1.0)]),
        (PLANT, 'read-only substeps', [P('substeps', value=8)]),
        (PLANT, 'read-only clock mode', [P('clock_mode', value='real_time')]),
        (PLANT, 'command timeout inf', [P('command_timeout_s', value=math.inf)]),
        (SUPERVISOR, 'unknown test motion', [P('test.motion', value='spiral')]),
        (SUPERVISOR, 'circle radius 0', [P('test.radius_m', value=0.0)]),
        (SUPERVISOR, 'a_min > a_1 (inconsistent learning settings)',
         [P('learning.a_min_m_s2', value=0.5)]),
        (SUPERVISOR, 'a_min > a_max, all four anchors at once',
         [P('learning.a_min_m_s2', value=0.2), P('learning.a_1_m_s2', value=0.15),
          P('learning.a_2_m_s2', value=0.1), P('learning.a_max_m_s2', value=0.05)]),
        (SUPERVISOR, 'monitoring time shorter than the shortest pulse',
         [P('learning.rise_time_s', value=0.01), P('learning.monitoring_time_s', value=0.015)]),
        (SUPERVISOR, 'unknown learning mode', [P('learning.mode', value='dob')]),
        (MONITOR, 'negative monitoring time', [P('monitoring_time_s', value=-1.0)]),
        (SUPERVISOR, 'J_r NaN', [P('learning.required_J_m', value=math.nan)]),
        (MONITOR, 'undeclared parameter', [P('no.such.parameter', value=1.0)]),
    ]


def run_bad_parameters(m: Machine) -> list[dict]:
    rows = []
    for node, what, parameters in bad_parameter_cases():
        if any(not m.graph.nodes[node].has_parameter(p.name) for p in parameters) and \
                what != 'undeclared parameter':
            rows.append({'where': node, 'input': what, 'refused': None,
                         'reason': 'parameters not declared (skipped)', 'unchanged': None})
            continue
        before = _snapshot(m, node)
        ok, reason = _raw_set(m, node, parameters)
        rows.append({'where': node, 'input': what, 'refused': not ok, 'reason': reason,
                     'unchanged': _snapshot(m, node) == before})
    return rows


def run_bad_programs(m: Machine) -> list[dict]:
    import re
    rows = []
    program = base_program()
    for kind, expected in PROGRAM_CORRUPTIONS.items():
        stamp = m.client.reset_plant(program.start_position_m)
        m.client.spin_until(lambda: m.graph.slave._sample is not None
                            and m.graph.slave._sample[0] == stamp, 5.0)
        before = plant_state(m.graph.plant)
        mid = f'{kind}-{uuid.uuid4().hex[:6]}'
        m.tap.send(corrupt_trajectory(m.tap.trajectory(program, mid, stamp), kind), mid)
        final = m.tap.wait_final(mid, 5.0)
        m.client.spin_until(lambda: False, 0.02)
        rows.append({'where': SLAVE + '/joint_trajectory', 'input': kind.replace('_', ' '),
                     'refused': final['state'] == 'ABORTED'
                     and bool(re.search(expected, final['reason'])),
                     'reason': final['reason'], 'unchanged': plant_state(m.graph.plant) == before})
    same = records_equal(m.client.run_motion(program, 'none')[0], _core(program))[0]
    rows.append({'where': SLAVE, 'input': 'a good program after them', 'refused': None,
                 'reason': f"ran; record = the core runner's bit for bit: {same}",
                 'unchanged': same})
    return rows


def run_wrong_states(m: Machine) -> list[dict]:
    """Services called when they must refuse (a fresh graph: no motion yet)."""
    c, rows = m.client, []

    def trig(service, what):
        ok, text = c.trigger(service)
        rows.append({'where': service, 'input': what, 'refused': not ok, 'reason': text,
                     'unchanged': None})

    trig('get_indicators', 'before any motion')
    c.set_parameters(SUPERVISOR, {'compensation.mode': 'pulse'})
    trig('set_compensation', 'mode pulse, the slave has no pulse functions')
    rows[-1]['unchanged'] = m.graph.slave.params['compensation'].mode == 'none'
    c.set_parameters(SUPERVISOR, {'compensation.mode': 'none'})
    trig('enable_compensation', 'nothing learned')
    trig('cancel_learning', 'no learning running')
    c.set_parameters(SUPERVISOR, {'test.radius_m': 0.005, 'test.feed_mm_min': 1000.0})
    ok, text = c.trigger('run_test')
    for service in ('run_test', 'set_compensation', 'start_learning', 'evaluate'):
        trig(service, 'while ~/run_test runs')
    c.spin_until(lambda: c.state(0.0).get(SUPERVISOR, {}).get('state')
                 in ('SUCCEEDED', 'ABORTED'), 30.0)
    program = _circle()
    stamp = c.reset_plant(program.start_position_m)
    m.tap.send(m.tap.trajectory(program, 'running', stamp), 'running')
    state = m.tap.send(m.tap.trajectory(base_program(), 'intruder', 0), 'intruder')
    m.tap.wait_final('running')
    same = records_equal(m.tap.wait_record('running'), _core(program))[0]
    rows.append({'where': SLAVE + '/joint_trajectory', 'input': 'a program while another runs',
                 'refused': state['state'] == 'ABORTED', 'reason': state.get('reason', ''),
                 'unchanged': same})
    stamp = c.reset_plant(program.start_position_m)
    c.reset_plant(program.start_position_m)
    m.tap.send(m.tap.trajectory(program, 'late', stamp), 'late')
    final = m.tap.wait_final('late', 5.0)
    rows.append({'where': SLAVE + '/joint_trajectory', 'input': 'a start sample that has passed',
                 'refused': final['state'] == 'ABORTED', 'reason': final['reason'],
                 'unchanged': None})
    # A fault latched by an e-stop during a motion (its stop held for 1 s of machine time).
    c.set_slave_parameters({'safety.stop_hold_s': 1.0})
    long = _circle(25.0)
    stamp = c.reset_plant(long.start_position_m)
    m.tap.send(m.tap.trajectory(long, 'stopped', stamp), 'stopped')
    c.trigger('emergency_stop')
    trig('reset_fault', 'while the controlled stop runs')
    m.tap.wait_final('stopped', 30.0)
    c.spin_until(lambda: (m.graph.supervisor._slave_state or {}).get('fault'), 5.0)
    trig('start_learning', 'with a fault latched')
    m.reset_fault()
    c.set_slave_parameters({'safety.stop_hold_s': 0.05})
    return rows


def run_refusals() -> dict:
    m = Machine()
    try:
        return {'services': run_wrong_states(m), 'programs': run_bad_programs(m),
                'parameters': run_bad_parameters(m)}
    finally:
        m.close()


# ----------------------------------------------------------------------------------- soak

def soak_mix() -> list[tuple[str, MotionProgram, str, PulseFunctions | None]]:
    """
    Return one cycle of the soak.

    Circles at several feeds, the paper's S-curves, learning-style reversal motions, and
    the compensation mode switched from motion to motion.
    """
    velocity = PulseFunctions.constant(0.002, 0.02)
    position = PulseFunctions.constant(2e-6, 0.02)
    mix = [('circle R5 F1000', _circle(5.0, 1000.0), 'none', None),
           ('circle R10 F2000', _circle(10.0, 2000.0), 'pulse', velocity),
           ('circle R25 F1000', _circle(25.0, 1000.0), 'dob', None),
           ('circle R20 F4000', _circle(20.0, 4000.0), 'none', None),
           ('circle R5 F500', _circle(5.0, 500.0), 'position_pulse', position)]
    for name, axis, mode in (('S1', 'x', 'pulse'), ('S2', 'y', 'none'), ('S3', 'x', 'dob'),
                             ('S4', 'y', 'pulse')):
        mix.append((f'S-curve {name} {axis}', trajectory.paper_s_curve(name, axis), mode,
                    velocity if mode == 'pulse' else None))
    for a, mode in ((0.01, 'pulse'), (0.05, 'none'), (0.12, 'position_pulse')):
        fns = velocity if mode == 'pulse' else position if mode == 'position_pulse' else None
        mix.append((f'reversal a={a * 1e3:g} mm/s^2', trajectory.reversal_motion(a), mode, fns))
    return mix


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else math.nan


def run_soak(hours: float, progress: Callable[[str], None] | None = None) -> dict:
    """
    Run mixed motions for ``hours`` of simulated machine time through the one-process graph.

    In lock step; memory and servo-step timing at the start and the end.
    """
    say = progress or (lambda text: None)
    mix = soak_mix()
    cycle_s = sum(len(p) * p.sample_period_s for _, p, _, _ in mix)   # machine time
    target_s = hours * 3600.0
    m = Machine()
    steps: list[float] = []
    plant = m.graph.plant
    step = getattr(plant, '_step', None)
    if step is not None:
        def timed(ix, iy, _step=step, _now=time.perf_counter, _log=steps.append):
            _log(_now())
            _step(ix, iy)
        plant._step = timed   # one timestamp per servo period: the wall time of each step
    out = {'hours_requested': hours, 'motions': 0, 'errors': [], 'identical': [],
           'rss_mb': [], 'by_kind': {}, 'modes': [(label, mode) for label, _, mode, _ in mix]}
    gc.collect()
    out['rss_start_mb'] = rss_mb()
    out['objects_start'] = len(gc.get_objects())
    start_intervals, end_intervals, start_rates, end_rates = [], [], [], []
    simulated = 0.0
    t0 = time.monotonic()
    cycle = 0
    last_report = 0.0
    try:
        while simulated < target_s:
            last_cycle = simulated + cycle_s >= target_s
            cycle_intervals, cycle_rates = [], []
            for label, program, mode, functions in mix:
                steps.clear()
                try:
                    record, _ = m.client.run_motion(program, mode=mode, functions=functions)
                except Exception as exc:   # noqa: BLE001 - counted; the soak goes on
                    out['errors'].append(f'{label}: {type(exc).__name__}: {exc}'[:300])
                    m.reset_fault(2.0)
                    continue
                out['motions'] += 1
                out['by_kind'][label] = out['by_kind'].get(label, 0) + 1
                simulated += len(program) * program.sample_period_s
                state = m.client.state(0.0).get(SLAVE, {})
                if state.get('samples_per_s'):
                    cycle_rates.append((len(program), float(state['samples_per_s'])))
                if len(steps) > 1:
                    cycle_intervals.append(np.diff(np.asarray(steps)))
                if cycle == 0 or last_cycle:
                    same, why = records_equal(record, _core(program, mode, functions))
                    out['identical'].append((cycle, label, same, why))
            if cycle == 0:
                gc.collect()
                out['rss_warm_mb'] = rss_mb()
                out['objects_warm'] = len(gc.get_objects())
                start_intervals, start_rates = cycle_intervals, cycle_rates
            end_intervals, end_rates = cycle_intervals, cycle_rates
            cycle += 1
            wall = time.monotonic() - t0
            out['rss_mb'].append((simulated, wall, rss_mb()))
            if wall - last_report > 30.0 or simulated >= target_s:
                last_report = wall
                say(f'soak: {simulated / 60:.1f} of {target_s / 60:.1f} min simulated in '
                    f'{wall:.0f} s ({simulated / max(wall, 1e-9):.1f}x real time), '
                    f"{out['motions']} motions, RSS {rss_mb():.1f} MB")
    finally:
        out['graph_alive'] = m.graph.alive and m.graph.error is None
        m.close()
    gc.collect()
    out['rss_end_mb'] = rss_mb()
    out['objects_end'] = len(gc.get_objects())
    out['simulated_s'] = simulated
    out['wall_s'] = time.monotonic() - t0
    out['cycles'] = cycle
    out['cycle_s'] = cycle_s

    def timing(intervals, rate_list):
        x = np.concatenate(intervals) if intervals else np.array([])
        samples = sum(n for n, _ in rate_list)
        slave_mean = (sum(n / r for n, r in rate_list) / samples * 1e6) if samples else math.nan
        return {'steps': int(x.size), 'mean_us': float(x.mean() * 1e6) if x.size else math.nan,
                'p99_us': _percentile(x, 99.0) * 1e6, 'max_us': float(x.max() * 1e6)
                if x.size else math.nan, 'slave_mean_us': slave_mean}

    out['timing_start'] = timing(start_intervals, start_rates)
    out['timing_end'] = timing(end_intervals, end_rates)
    base = out.get('rss_warm_mb', out['rss_start_mb'])
    out['rss_growth_mb'] = out['rss_end_mb'] - base
    out['memory_bound_mb'] = MEMORY_BOUND_MB
    out['memory_ok'] = out['rss_growth_mb'] < out['memory_bound_mb']
    out['identical_ok'] = all(s for _, _, s, _ in out['identical'])
    out['latency_bound_ratio'] = LATENCY_BOUND_RATIO
    out['latency_ratio'] = (out['timing_end']['mean_us']
                            / max(out['timing_start']['mean_us'], 1e-9))
    out['latency_ok'] = out['latency_ratio'] <= LATENCY_BOUND_RATIO
    out['passed'] = (out['memory_ok'] and out['latency_ok'] and out['identical_ok']
                     and not out['errors'] and out['graph_alive'])
    return out


# --------------------------------------------------------------------------------- report

def _yes(value) -> str:
    return '—' if value is None else ('yes' if value else '**NO**')


def _table(header: list[str], rows: list[list]) -> list[str]:
    from .report import markdown_table
    return markdown_table(header, rows) + ['']


def _git_revision() -> str:
    import subprocess
    try:
        sha = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=repo_root(),
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=repo_root(), capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return sha + (' with uncommitted changes' if dirty else '') if sha else 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def render(results: dict) -> str:
    lines = ['# Reliability: faults injected, bad input refused, soak', '',
             f"Written by `{results['command']}` on {results['date']} "
             f"({results['machine']}; commit {results['revision']}; {results['wall_s']:.0f} s "
             'of wall time). The tests check the same things precisely: '
             '`test/test_reliability.py`, `test/test_bad_input.py`, '
             '`test/test_two_computers.py`, `test/test_graph_learning.py`, '
             '`test/test_learning_processes.py`. Rules: `docs/safety.md`.', '']
    faults = results.get('faults')
    if faults is not None:
        survived = sum(r['survived'] for r in faults)
        lines += ['## Faults injected', '',
                  f'{survived} of {len(faults)} survived: the expected safe reaction, the fault '
                  "latched where it should be, and afterwards a motion with the core runner's "
                  'numbers. Lock step unless marked real time; one-process graph.', '']
        lines += _table(['fault', 'injected', 'expected', 'observed', 'survived'],
                        [[r['fault'], r['injected'], r['expected'],
                          r['observed'] + (f" ({r['note']})" if r.get('note') else ''),
                          _yes(r['survived'])] for r in faults])
    refusals = results.get('refusals')
    if refusals is not None:
        total = sum(1 for v in refusals.values() for r in v if r['refused'] is not None)
        refused = sum(1 for v in refusals.values() for r in v if r['refused'])
        lines += ['## Bad input refused', '',
                  f"{refused} of {total} inputs refused with a reason. \"Unchanged\": the plant's "
                  'state and sample '
                  'counter (programs), every parameter of the node as get_parameters reports '
                  'it (parameters), or what the row names.', '']
        for key, title in (('services', 'Services in the wrong state'),
                           ('programs', 'Motion programs (fixed examples; the property test '
                                        'draws 30 more)'),
                           ('parameters', 'Parameters (set atomically)')):
            lines += [f'### {title}', '']
            lines += _table(['where', 'input', 'refused', 'reason', 'unchanged'],
                            [[r['where'], r['input'], _yes(r['refused']), r['reason'][:220],
                              _yes(r['unchanged'])] for r in refusals[key]])
    soak = results.get('soak')
    if soak is not None:
        hours = soak['simulated_s'] / 3600.0
        rate = soak['simulated_s'] / max(soak['wall_s'], 1e-9)
        ts, te = soak['timing_start'], soak['timing_end']
        lines += ['## Soak', '',
                  f"**{'PASS' if soak['passed'] else 'FAIL'}.** {soak['simulated_s']:.0f} s "
                  f'({hours:.3f} h) of simulated machine time, requested '
                  f"{soak['hours_requested']:g} h, in {soak['wall_s']:.0f} s of wall time "
                  f"({rate:.1f}x real time): {soak['motions']} motions in {soak['cycles']} "
                  f"cycles of {soak['cycle_s']:.1f} s, lock step, one process (graph and "
                  'client), with the mode switched from motion to motion.', '',
                  f'Memory bound: RSS growth from the end of the first cycle to the end '
                  f"< {soak['memory_bound_mb']:g} MB: growth {soak['rss_growth_mb']:+.1f} MB "
                  f"({soak['rss_growth_mb'] / max(soak.get('rss_warm_mb', 1.0), 1e-9) * 100:+.1f} "
                  f"%) - {'pass' if soak['memory_ok'] else 'FAIL'}. Latency bound: the last "
                  f"cycle's mean wall time per servo step <= {soak['latency_bound_ratio']:g} x "
                  f"the first cycle's: {soak['latency_ratio']:.2f} x - "
                  f"{'pass' if soak['latency_ok'] else 'FAIL'}. Records bit for bit the "
                  f"core runner's (first and last cycle, {len(soak['identical'])} motions): "
                  f"{'pass' if soak['identical_ok'] else 'FAIL'}. Errors: "
                  f"{len(soak['errors'])}. Graph alive at the end: {soak['graph_alive']}.", '']
        lines += _table(['quantity', 'start', 'end'], [
            ['RSS (MB): at start / after the first cycle', f"{soak['rss_start_mb']:.1f} / "
             f"{soak.get('rss_warm_mb', math.nan):.1f}", f"{soak['rss_end_mb']:.1f}"],
            ['Python objects (gc)', f"{soak['objects_warm']}" if 'objects_warm' in soak
             else '', f"{soak['objects_end']}"],
            ["wall time per servo step, mean (us), slave's samples_per_s",
             f"{ts['slave_mean_us']:.1f}", f"{te['slave_mean_us']:.1f}"],
            ['wall time per servo step, mean (us), plant step to step',
             f"{ts['mean_us']:.1f}", f"{te['mean_us']:.1f}"],
            ['wall time per servo step, p99 (us)', f"{ts['p99_us']:.1f}", f"{te['p99_us']:.1f}"],
            ['wall time per servo step, max (us)', f"{ts['max_us']:.0f}", f"{te['max_us']:.0f}"],
            ['servo steps timed (first / last cycle)', f"{ts['steps']}", f"{te['steps']}"]])
        series = soak['rss_mb']
        if series:
            pick = sorted({0, len(series) - 1} | {round(i * (len(series) - 1) / 6)
                                                  for i in range(7)})
            lines += ['RSS along the soak:', '']
            lines += _table(['simulated (min)', 'wall (s)', 'RSS (MB)'],
                            [[f'{series[i][0] / 60:.1f}', f'{series[i][1]:.0f}',
                              f'{series[i][2]:.1f}'] for i in pick])
        lines += ['Motions run, by kind (one cycle has one of each, with its mode): ' +
                  '; '.join(f"{label} ({mode}) x{soak['by_kind'].get(label, 0)}"
                            for label, mode in soak['modes']) + '.', '']
        if soak['errors']:
            lines += ['Errors:', ''] + [f'- {e}' for e in soak['errors'][:20]] + ['']
        bad = [f'{label} (cycle {c}): {why}' for c, label, same, why in soak['identical']
               if not same]
        if bad:
            lines += ["Records that differ from the core's:", ''] + [f'- {b}' for b in bad] + ['']
    return '\n'.join(lines).rstrip() + '\n'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/reliability',
        description='Fault injection, bad-input refusals and a soak through the node graph; '
                    'writes docs/reliability.md.')
    parser.add_argument('--soak-hours', type=float, default=1.0,
                        help='simulated machine time of the soak (h, default 1.0)')
    parser.add_argument('--quick', action='store_true', help='a 0.05 h soak')
    parser.add_argument('--no-soak', action='store_true', help='faults and refusals only')
    parser.add_argument('--out', default=os.path.join(repo_root(), 'docs', 'reliability.md'),
                        help='the Markdown file to write (default docs/reliability.md)')
    args = parser.parse_args(argv)
    hours = 0.05 if args.quick else args.soak_hours
    if hours <= 0 and not args.no_soak:
        parser.error('--soak-hours must be > 0')
    shown = sys.argv[1:] if argv is None else list(argv)
    results = {'command': ' '.join(['scripts/reliability'] + shown),
               'date': datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z'),
               'machine': f'{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs, '
                          f'load average {os.getloadavg()[0]:.1f} at the start',
               'revision': _git_revision()}
    t0 = time.monotonic()

    def say(text):
        print(text, file=sys.stderr, flush=True)

    say('reliability: fault injection')
    results['faults'] = run_faults()
    say('reliability: bad input')
    results['refusals'] = run_refusals()
    if not args.no_soak:
        say(f'reliability: soak of {hours:g} h simulated')
        results['soak'] = run_soak(hours, say)
    results['wall_s'] = time.monotonic() - t0
    results['machine'] += f', {os.getloadavg()[0]:.1f} at the end'
    text = render(results)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, 'w', encoding='utf-8') as f:
        f.write(text)
    refusals_ok = all(r['refused'] is not False and r['unchanged'] is not False
                      for v in results['refusals'].values() for r in v)
    soak_ok = results.get('soak', {}).get('passed', True)
    say(f'reliability: wrote {args.out}: faults survived '
        f"{sum(r['survived'] for r in results['faults'])}/{len(results['faults'])}, "
        f"refusals ok: {refusals_ok}, soak: {'pass' if soak_ok else 'FAIL'}")
    faults_ok = all(r['survived'] for r in results['faults'])
    return 0 if (soak_ok and refusals_ok and faults_ok) else 1


if __name__ == '__main__':
    sys.exit(main())
