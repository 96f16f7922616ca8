"""
Faults injected into the one-process node graph, each judged against the core runner.

In lock step: an emergency stop mid-motion, following-error faults from a friction jump and
from an amplifier losing its current (live plant parameters), a plant reset during a motion,
a burst of service calls and parameter sets during a motion, a plant that stops answering;
in real time: the plant stops reporting (also to a late slave), the slave stops commanding;
and input faults (a NaN current, an emergency stop while idle, a command held across a
reset). Each returns a row for docs/reliability.md (fault_row); faults during learning are in
experiments.learning_faults.
"""
from __future__ import annotations

import math
import threading
import time
import uuid

import numpy as np

from .harness import (circle_mm, commanded_rows, core_record, MotionTap, plant_state,
                      records_equal, stop_rows, TappedGraph)
from ..core import trajectory
from ..core.safety import ControlledStop, SafetyParams
from ..nodes import PLANT, SLAVE


def fault_row(fault: str, injected: str, expected: str, observed: str, survived: bool,
              note: str = '') -> dict:
    """Return one row of the faults table of docs/reliability.md."""
    return {'fault': fault, 'injected': injected, 'expected': expected, 'observed': observed,
            'survived': bool(survived), 'note': note}


def guarded(name: str, fn, *args) -> dict:
    """One injection; an exception is an outcome too (not survived), not the end of the run."""
    t0 = time.monotonic()
    try:
        row = fn(*args)
    except Exception as exc:   # noqa: BLE001 - reported in the table
        row = fault_row(name, '', '', f'{type(exc).__name__}: {exc}'[:300], False)
    row['wall_s'] = time.monotonic() - t0
    return row


# ------------------------------------------------------------------------ fault injection

def fault_emergency_stop(m: TappedGraph) -> dict:
    decel, hold = 1.0, 0.2
    safety = SafetyParams(stop_deceleration_m_s2=decel, stop_hold_s=hold)
    m.client.set_slave_parameters({'safety.stop_deceleration_m_s2': decel,
                                   'safety.stop_hold_s': hold})
    program = circle_mm(25.0)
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
    same = records_equal(m.client.run_motion(circle_mm(), 'none')[0], core_record(circle_mm()))[0]
    ok = (final['state'] == 'ABORTED' and final['fault']['code'] == 'emergency_stop'
          and k0 <= k <= k1 and followed and braked and refused and reset and same)
    return fault_row('emergency stop', f'~/emergency_stop at sample {k} of a 9693-sample circle',
                     'controlled stop from the next sample at the set 1 m/s^2, ABORTED, latched',
                     f"{final['state']}: {final['reason']}; first stop sample {k} (call in flight "
                     f'during samples {k0}..{k1}); commands = core ControlledStop bit for bit: '
                     f'{braked}; programs refused while latched: {refused}; reset: {reset}; '
                     f'next motion = core: {same}', ok)


def _refused_while_latched(m: TappedGraph) -> bool:
    program = circle_mm()
    stamp = m.client.reset_plant(program.start_position_m)
    m.client.spin_until(lambda: m.graph.slave._sample is not None
                        and m.graph.slave._sample[0] == stamp, 5.0)
    before = plant_state(m.graph.plant)
    mid = f'latched-{uuid.uuid4().hex[:6]}'
    m.tap.send(m.tap.trajectory(program, mid, stamp), mid)
    final = m.tap.wait_final(mid, 5.0)
    return (final['state'] == 'ABORTED' and 'fault latched' in final['reason']
            and plant_state(m.graph.plant) == before)


def fault_following_error(m: TappedGraph, name: str, slave_values: dict, plant_values: dict,
                          restore: dict) -> dict:
    slave_defaults = m.client.get_parameters(SLAVE, list(slave_values)) if slave_values else {}
    if slave_values:
        m.client.set_slave_parameters(slave_values)
    program = circle_mm(25.0)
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
    same = records_equal(m.client.run_motion(circle_mm(), 'none')[0], core_record(circle_mm()))[0]
    ok = (final['state'] == 'ABORTED' and fault.get('code') == 'following_error' and braked
          and refused and reset and same)
    injected = ', '.join(f'{k} = {v:g}' for k, v in {**slave_values, **plant_values}.items())
    return fault_row(name, f'{injected} at sample ~3000 of a circle',
                     'following_error, stop from the measured state, ABORTED, latched',
                     f"{final['state']}: {final['reason']}; stop = core ControlledStop from the "
                     f'feedback of sample {k}: {braked}; refused while latched: {refused}; reset: '
                     f'{reset}; next motion = core: {same}', ok)


def fault_plant_reset(m: TappedGraph) -> dict:
    from std_srvs.srv import Trigger
    program = circle_mm(25.0)
    mid = m.tap.start(program, f'teleport-{uuid.uuid4().hex[:6]}')
    m.tap.wait(lambda: m.graph.slave.servo.k > 3000, 30.0)
    answer = m.client._call(m.client._reset, Trigger.Request(), 5.0)
    final = m.tap.wait_final(mid, 30.0)
    same = (final['state'] == 'SUCCEEDED'
            and records_equal(m.tap.wait_record(mid), core_record(program))[0])
    ok = not answer.success and same
    return fault_row('plant reset during a motion', 'worktable_plant/reset at sample ~3000',
                     'refused with a reason; the motion runs on unchanged',
                     f'reset refused: {not answer.success} ({answer.message}); motion '
                     f"{final['state']}, record = core bit for bit: {same}", ok)


def fault_lock_step_plant_silent(m: TappedGraph) -> dict:
    """Lock step: the plant stops answering (a dead process): the slave's wall-time watch."""
    timeout_s = 0.5
    m.client.set_slave_parameters({'lock_step_feedback_timeout_s': timeout_s})
    mid = m.tap.start(circle_mm(25.0), f'silent-{uuid.uuid4().hex[:6]}')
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
    return fault_row('plant stops answering (lock step)', "the plant's steps stopped mid-motion",
                     f'stale_feedback after lock_step_feedback_timeout_s = {timeout_s:g} s, '
                     'amplifiers off, reset refused while the cause holds',
                     f"{final['state']} after {took:.2f} s: {final['reason']}; amplifiers off: "
                     f'{off}; reset while silent: {why}; reset after: {reset}', ok)


def fault_service_burst(m: TappedGraph, calls: int = 1000) -> dict:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from ..client.graph import GraphClient
    from ..nodes import NODE_NAMES
    program = circle_mm(25.0, revolutions=3.0)
    core = core_record(program)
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
    return fault_row('service burst', f'{calls} calls (get_parameters of every node, '
                     'get_indicators, a live plant parameter set to its value) from a second '
                     f'client during a {len(program)}-sample lock-step motion',
                     "every call answered, no servo period missed: the record = the core's",
                     f'{answered} answered in {burst_s:.2f} s, motion still running after: '
                     f'{during}; record = core bit for bit: {same} {why}', ok)


def fault_real_time_plant_silent(m: TappedGraph) -> dict:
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
    return fault_row('plant stops reporting (real time)', "the plant's steps stopped mid-motion",
                     'stale_feedback, zero current at once, reset refused while the cause holds',
                     f"{final['state']}: {final['reason']}; last command "
                     f'{commands[-1] if commands else None}; reset while stale: {why}; reset '
                     f'after: {reset}', ok)


def fault_real_time_slave_silent(m: TappedGraph) -> dict:
    """Real time: the slave's commands stop reaching the plant: its watchdog zeroes them."""
    import types
    applied = []
    step = m.graph.plant.worktable.step

    def logged(ix, iy):
        applied.append((time.monotonic(), ix, iy))
        step(ix, iy)

    m.graph.plant.worktable.step = logged
    timeout_s = m.graph.plant.params['command_timeout_s']
    mid = m.tap.start(circle_mm(), f'silent-{uuid.uuid4().hex[:6]}')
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
    return fault_row('slave stops commanding (real time)',
                     "the slave's commands stopped mid-motion",
                     f'the plant applies zero current after command_timeout_s = {timeout_s:g} s',
                     f'{len(late)} later steps, all at zero current: {zero}; the slave: '
                     f"{final['state']}: {final['reason']}", zero)


def fault_real_time_late_slave(m: TappedGraph) -> dict:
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
    return fault_row('plant stops reporting to a late slave (real time)',
                     "a 2.5 ms job on the slave's executor every 1 ms, then the plant's steps "
                     'stopped', 'stale_feedback all the same (feedback_stale_periods 20)',
                     f"{final.get('state')} after {took:.2f} s: {final.get('reason')}; reset: "
                     f'{reset}', ok)


def fault_input_cases(m_ls: TappedGraph, m_rt: TappedGraph) -> list[dict]:
    """
    Run the input-fault cases.

    A non-finite current, an emergency stop while idle, a command held across a reset.
    """
    from sensor_msgs.msg import JointState

    from ..nodes import LOCK_STEP_QOS
    from ..nodes.protocol import messages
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
    rows.append(fault_row('NaN current command', "current_command (NaN, 0) with the plant's stamp",
                          'ignored (no step, the state unchanged)',
                          f'commands refused: {m_ls.graph.plant.refused_commands - refused0}; '
                          f'state unchanged: {after == before}', after == before))
    c.reset_plant((0.0, 0.0))
    # An emergency stop while idle after a motion.
    c.run_motion(circle_mm(), 'none')
    c.trigger('emergency_stop')
    off = not m_ls.graph.slave.servo.amplifiers_enabled
    reset, why = m_ls.reset_fault(2.0)
    same = records_equal(c.run_motion(circle_mm(), 'none')[0], core_record(circle_mm()))[0]
    rows.append(fault_row('emergency stop while idle', '~/emergency_stop after a motion ended',
                          'amplifiers off at once (nothing to brake), latched, then reset',
                          f'amplifiers off at the call: {off}; reset: {reset} ({why}); next '
                          f'motion = core: {same}', off and reset and same))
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
    rows.append(fault_row('command held across a reset (real time)',
                          'a 0.3 A command, then worktable_plant/reset (command_timeout_s 0.5 s)',
                          'the reset drops it: the axes stay at rest',
                          f'moved {moved * 1e6:.3g} um in 0.1 s', moved < 1e-7))
    return rows
