"""
Fault injection through the node graph: the machine fails safe, and keeps its numbers.

* lock step, one process: an emergency stop during a motion (the next sample is already a
  stop sample, the core's controlled stop at the set deceleration, ABORTED, latched until
  ~/reset_fault); following-error faults from a friction jump and from an amplifier that
  loses its current, both injected as live plant parameters mid-motion; a plant reset
  during a motion (refused); a plant that stops answering in lock step; a burst of 1,000
  service calls and parameter sets from a second client during a motion (the record stays
  bit for bit the core runner's);
* real time: the plant process killed mid-motion (stale feedback, zero current), the slave
  process killed (the plant's command watchdog switches the current off), and the slave
  silenced in-process (the current is zero from command_timeout_s on).

Every test has its own rclpy Context, ROS domain and namespace; processes are always
stopped at the end.
"""
import os
import signal
import threading
import time
import types
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import GraphClient, running_graph  # noqa: E402
from cnc_friction.client.machine import indicators_for  # noqa: E402
from cnc_friction.core import safety, trajectory  # noqa: E402
from cnc_friction.core.friction import LuGreParams  # noqa: E402
from cnc_friction.core.runner import MachineConfig, run_motion  # noqa: E402
from cnc_friction.core.safety import ControlledStop, SafetyParams  # noqa: E402
from cnc_friction.nodes import (DIAGNOSTICS_QOS, LOCK_STEP_QOS, make_executor,  # noqa: E402
                                NODE_NAMES, PLANT, SLAVE, SUPERVISOR)
from cnc_friction.nodes.launch.bring_up import Graph  # noqa: E402
from cnc_friction.nodes.launch.processes import (process_env, process_log,  # noqa: E402
                                                 start_node_process, stop_process)
from cnc_friction.nodes.protocol import messages, stamps  # noqa: E402
from cnc_friction.nodes.slave_controller import SlaveController  # noqa: E402
from cnc_friction.reliability.harness import (commanded_rows, MotionTap, plant_state,  # noqa: E402
                                              records_equal, stop_rows, until_accepted)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

TS = 1e-3
CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))          # 2153 samples
LONG_CIRCLE = trajectory.circle(0.025, trajectory.mm_min_to_m_s(1000.0))     # 9693 samples
KILL_CIRCLE = trajectory.circle(0.01, trajectory.mm_min_to_m_s(500.0))       # 7.5 s
SLOW_CIRCLE = trajectory.circle(0.002, trajectory.mm_min_to_m_s(250.0))      # 3 s
# Wall-time margins, from stalls measured on this 2-core machine under a load of about 7
# (the suite's two workers and other work): over 184,000 lock-step servo periods in one
# process the longest gap between two steps was 57 ms (99.99 % under 33 ms), and a 1 kHz
# sleep loop in a process of its own woke at most 33 ms late in 50,000 periods. A dead
# plant is caught lock_step_feedback_timeout_s (0.5 s here) plus at most two 0.1 s checks
# after it goes silent; 2 s leaves over 1.2 s, twenty times the longest stall, for stalls.
LATE_DETECTION_S = 2.0


def _namespace() -> str:
    return '/r' + uuid.uuid4().hex[:10]


@pytest.fixture
def machine(context, tmp_path, monkeypatch):
    """(graph, client, tap) in lock step, in this process."""
    monkeypatch.setenv('CNC_FRICTION_HOME', str(tmp_path))
    with running_graph(_namespace(), context) as (graph, client):
        yield graph, client, MotionTap(client)
    assert graph.error is None


def _reset_fault(client, timeout_s=5.0):
    """Retry ~/reset_fault until it is taken (the stop may still be running)."""
    ok, text = until_accepted(client, lambda: client.trigger('reset_fault'), timeout_s)
    assert ok, text
    return text


def _assert_program_refused_and_still(graph, client, tap, reason_part):
    stamp = client.reset_plant(CIRCLE.start_position_m)
    assert client.spin_until(lambda: graph.slave._sample is not None
                             and graph.slave._sample[0] == stamp, 5.0)
    before = plant_state(graph.plant)
    motion_id = f'refused-{uuid.uuid4().hex[:6]}'
    tap.send(tap.trajectory(CIRCLE, motion_id, stamp), motion_id)
    final = tap.wait_final(motion_id, 5.0)
    client.spin_until(lambda: False, 0.02)
    assert final['state'] == 'ABORTED' and reason_part in final['reason'], final
    assert plant_state(graph.plant) == before


# --------------------------------------------------------------------------- emergency stop

def test_emergency_stop_mid_motion_stops_under_control_from_the_next_sample(machine):
    graph, client, tap = machine
    decel, hold = 1.0, 2.0     # not the defaults: the record must show these
    client.set_slave_parameters({'safety.stop_deceleration_m_s2': decel,
                                 'safety.stop_hold_s': hold})
    safety = SafetyParams(stop_deceleration_m_s2=decel, stop_hold_s=hold)
    motion_id = tap.start(LONG_CIRCLE, 'estop')
    assert tap.wait(lambda: graph.slave.servo.k > 3000, 30.0)
    k_before = graph.slave.servo.k
    ok, text = client.trigger('emergency_stop')
    k_after = graph.slave.servo.k
    assert ok, text
    # The stop holds for 2 s of machine time: a reset now is refused with the reason.
    ok, text = client.trigger('reset_fault')
    assert not ok and 'still running' in text, text

    final = tap.wait_final(motion_id, 60.0)
    assert final['state'] == 'ABORTED' and 'emergency stop' in final['reason'], final
    assert final['fault']['code'] == 'emergency_stop'
    k_stop = final['fault']['sample_index']
    # Latched while the call was in flight; the servo had reached k_before..k_after.
    assert k_before <= k_stop <= k_after
    record = tap.wait_record(motion_id)
    assert final['samples_done'] == len(record)

    # Up to the stop the commands are the program's, bit for bit ...
    program_rows = np.column_stack([LONG_CIRCLE.position_m, LONG_CIRCLE.velocity_m_s,
                                    LONG_CIRCLE.acceleration_m_s2])
    assert np.array_equal(commanded_rows(record, 0, k_stop), program_rows[:k_stop])
    # ... and from the very next sample on the core's controlled stop from the last command
    # (stop category 1), at the set deceleration, then the hold, then power off.
    stop = ControlledStop(LONG_CIRCLE.position_m[k_stop - 1],
                          LONG_CIRCLE.velocity_m_s[k_stop - 1], safety, TS, offset=1)
    assert len(record) == k_stop + len(stop) + 1
    assert np.array_equal(commanded_rows(record, k_stop, k_stop + len(stop)),
                          stop_rows(stop))
    assert not np.array_equal(commanded_rows(record, k_stop, k_stop + 1),
                              program_rows[k_stop:k_stop + 1])
    v = np.column_stack([record.get(a, 'velocity_command_m_s') for a in 'xy'])
    fastest = int(np.argmax(np.abs(v[k_stop - 1])))
    braking = np.abs(v[k_stop - 1:k_stop + stop.standstill_index, fastest])
    assert np.allclose(np.diff(braking) / TS, -decel, rtol=1e-6)
    assert np.all(v[k_stop + stop.standstill_index:] == 0.0)
    last = [record.get(a, 'current_command_A')[-1] for a in 'xy']
    assert last == [0.0, 0.0]

    # Latched: programs are refused (and the machine stays put) until the reset.
    _assert_program_refused_and_still(graph, client, tap, 'fault latched')
    _reset_fault(client)
    record, _ = client.run_motion(CIRCLE, mode='none')
    same, why = records_equal(record, run_motion(CIRCLE, MachineConfig()))
    assert same, why


def test_emergency_stop_while_idle_powers_off_at_once_and_can_be_reset(machine):
    """
    Idle, nothing steps the servo: the stop has nothing to brake.

    The amplifiers go off at the call, the fault is on /diagnostics (ERROR) until the reset
    (OK again).
    """
    graph, client, tap = machine
    statuses = []
    name = f'cnc_friction {client.node.get_namespace()}: servo'
    client.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name == name), DIAGNOSTICS_QOS)
    record, _ = client.run_motion(CIRCLE, mode='none')
    ok, text = client.trigger('emergency_stop')
    assert ok, text
    assert not graph.slave.servo.amplifiers_enabled
    assert client.spin_until(lambda: statuses and statuses[-1].level == DiagnosticStatus.ERROR,
                             5.0)
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert values['fault code'] == 'emergency_stop' and values['amplifiers enabled'] == 'false'
    assert 'emergency stop requested' in statuses[-1].message
    assert client.state()[SLAVE]['fault']['code'] == 'emergency_stop'
    _assert_program_refused_and_still(graph, client, tap, 'fault latched')
    assert _reset_fault(client, 1.0) == 'fault reset'
    assert client.spin_until(lambda: statuses[-1].level == DiagnosticStatus.OK, 5.0)
    # The finished motion's record is untouched, and the next motion is the core's.
    assert len(graph.slave.servo.record()) == len(CIRCLE)
    record, _ = client.run_motion(CIRCLE, mode='none')
    same, why = records_equal(record, run_motion(CIRCLE, MachineConfig()))
    assert same, why


# ------------------------------------------------------------------- following-error faults

INJECTIONS = {
    # A friction jump on the running plant the loop cannot absorb within a tight limit
    # (the default 1 mm is out of reach of friction within its range: 1000 N needs ~3 A).
    # 50 um, not tighter: at 25 um the controlled stop itself, braking against 300 N with
    # the drive's delay, trips the limit again and the amplifiers go off at once.
    'friction jump': ({'safety.following_error_limit_m': 50e-6},
                      {'x.friction.coulomb_N': 300.0, 'x.friction.static_N': 300.0},
                      {'x.friction.coulomb_N': LuGreParams().coulomb_N,
                       'x.friction.static_N': LuGreParams().static_N}),
    # The amplifier delivers 0.05 A at most (16 N, below the 16.5 N Coulomb friction): the
    # command outruns the axis (default limit).
    'amplifier current drop': ({}, {'x.peak_current_A': 0.05}, {'x.peak_current_A': 20.0}),
}


@pytest.mark.parametrize('injection', list(INJECTIONS))
def test_following_error_fault_stops_from_the_measured_state_and_latches(machine, injection):
    graph, client, tap = machine
    slave_values, fault_values, restore = INJECTIONS[injection]
    defaults = client.get_parameters(SLAVE, list(slave_values))
    if slave_values:
        client.set_slave_parameters(slave_values)
    motion_id = tap.start(LONG_CIRCLE, injection.replace(' ', '_'))
    assert tap.wait(lambda: graph.slave.servo.k > 3000, 30.0)
    # Read before the change: the servo keeps stepping while the parameter call is answered.
    k_injected = graph.slave.servo.k
    client.set_plant_parameters(fault_values)
    final = tap.wait_final(motion_id, 60.0)
    assert final['state'] == 'ABORTED' and 'following_error' in final['reason'], final
    fault = final['fault']
    assert fault['code'] == 'following_error' and fault['axis'] == 'x'
    k = fault['sample_index']
    assert k >= k_injected - 1
    record = tap.wait_record(motion_id)
    # The axis is not where the command is: the stop brakes from the measured position and
    # velocity of the fault's sample (offset 0), the core's ControlledStop exactly.
    fb_p = [record.get(a, 'position_feedback_m')[k] for a in 'xy']
    fb_v = [record.get(a, 'velocity_feedback_m_s')[k] for a in 'xy']
    stop = ControlledStop(fb_p, fb_v, SafetyParams(), TS, offset=0)
    assert len(record) == k + len(stop) + 1
    assert np.array_equal(commanded_rows(record, k, k + len(stop)), stop_rows(stop))
    assert [record.get(a, 'current_command_A')[-1] for a in 'xy'] == [0.0, 0.0]
    # Latched until the reset; the motion state says why.
    assert client.state()[SLAVE]['fault']['code'] == 'following_error'
    _assert_program_refused_and_still(graph, client, tap, 'fault latched')
    client.set_plant_parameters(restore)
    if slave_values:
        client.set_slave_parameters(defaults)
    _reset_fault(client)
    record, _ = client.run_motion(CIRCLE, mode='none')
    same, why = records_equal(record, run_motion(CIRCLE, MachineConfig()))
    assert same, why


def test_the_plant_refuses_a_reset_during_a_motion_and_the_motion_runs_on(machine):
    graph, client, tap = machine
    motion_id = tap.start(LONG_CIRCLE, 'reset-refused')
    assert tap.wait(lambda: graph.slave.servo.k > 3000, 30.0)
    response = client._call(client._reset, Trigger.Request(), 5.0)
    final = tap.wait_final(motion_id, 30.0)
    assert not response.success and 'is executing' in response.message, response.message
    assert motion_id in response.message
    # Refused means nothing changed: the motion is the core runner's, bit for bit.
    assert final['state'] == 'SUCCEEDED', final
    same, why = records_equal(tap.wait_record(motion_id), run_motion(LONG_CIRCLE,
                                                                     MachineConfig()))
    assert same, why
    # Idle again: the reset is taken.
    client.reset_plant(CIRCLE.start_position_m)


def test_a_reset_refused_on_a_dead_slaves_word_is_asked_again(machine):
    # A slave restarted mid-motion: the plant may still go by the dead one's last state (a
    # motion executing) when the supervisor, which has the new slave's word already, resets
    # it for a motion. The supervisor asks again until the plant hears the new slave; for
    # longer than service_timeout_s it gives up with the plant's reason.
    graph, client, _ = machine
    client.set_parameters(SUPERVISOR, {'test.radius_m': 0.005, 'test.feed_mm_min': 1000.0,
                                       'service_timeout_s': 2.0})
    plant, refusals, held = graph.plant, [], [True]
    plant_view = plant.motion_running

    def dead_slaves_word():
        if held[0]:
            refusals.append(time.monotonic())
            if len(refusals) == 3:
                held[0] = False   # the new slave's state reaches the plant
            return 'ghost-1'
        return plant_view()

    plant.motion_running = dead_slaves_word

    def run_test() -> dict:
        ok, text = client.trigger('run_test')
        assert ok, text
        assert client.spin_until(lambda: client.state(0.0).get(SUPERVISOR, {}).get('state')
                                 in ('SUCCEEDED', 'ABORTED'), 30.0)
        return client.state()[SUPERVISOR]

    final = run_test()
    assert final['state'] == 'SUCCEEDED' and len(refusals) == 3, (final, refusals)
    # Asked again after RESET_RETRY_S each time, not at once.
    assert all(b - a >= 0.2 for a, b in zip(refusals, refusals[1:])), refusals
    # A plant that keeps saying so: ABORTED with its reason, once service_timeout_s is over.
    held[0], refusals[:] = True, []
    plant.motion_running = lambda: refusals.append(time.monotonic()) or 'ghost-2'
    final = run_test()
    assert final['state'] == 'ABORTED', final
    assert messages.running_in_reset_refusal(SLAVE, final['reason'].split(': ', 1)[1]) \
        == 'ghost-2', final['reason']
    assert refusals[-1] - refusals[0] >= 2.0 - 0.25 - 1e-3 and len(refusals) >= 5, refusals


@pytest.fixture
def impatient(context):
    """(graph, client, tap) in lock step whose slave waits 0.5 s for feedback."""
    with running_graph(_namespace(), context, parameter_overrides_by_node={
            SLAVE: {'lock_step_feedback_timeout_s': 0.5}}) as (graph, client):
        yield graph, client, MotionTap(client)


def test_a_lock_step_plant_that_stops_answering_ends_the_motion(impatient):
    """
    A plant that dies in lock step is caught by wall time; a stall of the machine is not.

    Lock step never goes stale (the plant waits for the slave), so the slave waits
    lock_step_feedback_timeout_s, then amplifiers off, ABORTED. First the graph's executor
    is blocked for twice that timeout, as a loaded machine can stall it (0.6 s once ended
    this motion there): that is no dead plant, and the motion runs on.
    """
    graph, client, tap = impatient
    motion_id = tap.start(LONG_CIRCLE, 'plant-gone')
    assert tap.wait(lambda: graph.slave.servo.k > 500, 30.0)
    stalled_at_k = []

    def stall():
        if not stalled_at_k:
            stalled_at_k.append(graph.slave.servo.k)
            time.sleep(2 * 0.5)

    timer = graph.slave.create_timer(TS, stall)
    assert tap.wait(lambda: stalled_at_k and graph.slave.servo.k > stalled_at_k[0] + 1000, 30.0)
    assert tap.state(motion_id)['state'] == 'EXECUTING', tap.state(motion_id)
    graph.slave.destroy_timer(timer)
    graph.plant._step = lambda ix, iy: None     # the plant takes commands, says nothing
    silent_at = time.monotonic()
    final = tap.wait_final(motion_id, 5.0)
    took_s = time.monotonic() - silent_at
    fault = client.state()[SLAVE]['fault']
    ok, text = client.trigger('reset_fault')
    powered = graph.slave.servo.amplifiers_enabled
    last_command = graph.slave._last_command
    assert final['state'] == 'ABORTED' and 'stale_feedback' in final['reason'], final
    assert 0.5 <= took_s < LATE_DETECTION_S, took_s
    assert fault['code'] == 'stale_feedback'
    assert not powered and last_command == (0.0, 0.0)
    assert not ok and 'stale' in text, text    # still no feedback: the cause holds


def test_a_program_waiting_for_a_start_sample_that_never_comes_ends(impatient):
    """
    Lock step: a program for a sample the plant will never publish ends after a timeout.

    Here a future stamp; after a plant's death any stamp. It ends after
    lock_step_feedback_timeout_s, so a host is not left with a motion that never starts.
    """
    graph, client, tap = impatient
    stamp = client.reset_plant(CIRCLE.start_position_m)
    motion_id = f'never-{uuid.uuid4().hex[:6]}'
    t0 = time.monotonic()
    tap.send(tap.trajectory(CIRCLE, motion_id, stamp + 10**9), motion_id)
    final = tap.wait_final(motion_id, 5.0)
    took_s = time.monotonic() - t0
    before = plant_state(graph.plant)
    client.spin_until(lambda: False, 0.1)
    moved = plant_state(graph.plant) != before
    fault = client.state()[SLAVE]['fault']
    client.reset_plant(CIRCLE.start_position_m)   # fresh feedback: the cause is gone
    _reset_fault(client)
    record, _ = client.run_motion(CIRCLE, mode='none')
    assert final['state'] == 'ABORTED' and 'stale_feedback' in final['reason'], final
    assert final['samples_done'] == 0 and 0.5 <= took_s < LATE_DETECTION_S, (final, took_s)
    assert fault['code'] == 'stale_feedback' and not moved
    same, why = records_equal(record, run_motion(CIRCLE, MachineConfig()))
    assert same, why


# ------------------------------------------------------------------------ a burst of calls

def test_a_burst_of_service_calls_during_a_motion_misses_no_servo_period(machine, context):
    graph, client, tap = machine
    program = trajectory.circle(0.025, trajectory.mm_min_to_m_s(1000.0), revolutions=3.0)
    core = run_motion(program, MachineConfig())
    result = {}

    def run():
        try:
            result['out'] = client.run_motion(program, mode='none', timeout_s=600.0)
        except BaseException as exc:   # reported by the main thread
            result['error'] = exc

    # The second client: its own node and executor, driven from this thread.
    other = GraphClient(client.node.get_namespace(), context)
    watch = MotionTap(other)
    try:
        other.spin_until(lambda: other._get[SLAVE].service_is_ready(), 5.0)
        motion = threading.Thread(target=run)
        motion.start()
        mine = f'{client.node.get_name()}-'
        assert other.spin_until(lambda: watch.latest.get('state') == 'EXECUTING' and
                                str(watch.latest.get('motion_id')).startswith(mine), 30.0)
        motion_id = watch.latest['motion_id']
        set_same = other.node.create_client(SetParameters, f'{PLANT}/set_parameters')
        indicators = other._triggers['get_indicators']
        names = {n: list(graph.nodes[n].get_parameters_by_prefix(''))[:20]
                 for n in NODE_NAMES}
        friction = graph.plant.params['plant'].x.friction.coulomb_N
        calls = []
        for i in range(1000):
            kind = i % 6
            if kind < 4:
                node = NODE_NAMES[kind]
                calls.append((other._get[node], GetParameters.Request(names=names[node])))
            elif kind == 4:
                calls.append((indicators, Trigger.Request()))
            else:   # a live plant parameter set to the value it has
                calls.append((set_same, SetParameters.Request(parameters=[
                    Parameter('x.friction.coulomb_N', value=friction).to_parameter_msg()])))
        t0 = time.monotonic()
        in_flight, answered, refused_sets = [], 0, 0
        pending = iter(calls)
        for srv_client, request in pending:
            in_flight.append((srv_client, srv_client.call_async(request)))
            while len(in_flight) >= 16:
                other.executor.spin_once(timeout_sec=0.05)
                done = [(c, f) for c, f in in_flight if f.done()]
                for c, f in done:
                    answered += 1
                    if c is set_same and not f.result().results[0].successful:
                        refused_sets += 1
                in_flight = [(c, f) for c, f in in_flight if not f.done()]
            assert time.monotonic() - t0 < 120.0, 'the burst stalled'
        assert other.spin_until(lambda: all(f.done() for _, f in in_flight), 30.0)
        answered += len(in_flight)
        burst_s = time.monotonic() - t0
        still_running = watch.state(motion_id).get('state') == 'EXECUTING'
        motion.join(600.0)
    finally:
        other.close()
    assert 'error' not in result, result.get('error')
    assert answered == 1000 and refused_sets == 0
    print(f'\n1000 calls in {burst_s:.2f} s during the motion '
          f"({len(program)} samples, {client.state()[SLAVE].get('samples_per_s', 0):.0f} "
          f'samples/s)')
    assert still_running, 'the motion ended before the burst did; use a longer one'
    record, ind = result['out']
    same, why = records_equal(record, core)
    assert same, why
    for key, value in indicators_for(core, program).items():
        if not key.endswith('per_reversal'):
            assert ind[key] == pytest.approx(value, abs=1e-9, nan_ok=True), key


# --------------------------------------------------------------------------------- real time

@pytest.mark.wall_clock
def test_a_silent_slave_gets_zero_current_after_the_command_timeout(context):
    """
    Real time, in this process: the slave's commands stop reaching the plant.

    The plant holds the last one for command_timeout_s, then applies zero current (its
    watchdog); the axis comes to rest and the slave sees it no longer follows.
    """
    with running_graph(_namespace(), context, clock_mode='real_time') as (graph, client):
        tap = MotionTap(client)
        timeout_s = graph.plant.params['command_timeout_s']
        applied = []
        step = graph.plant.worktable.step

        def logged(ix, iy):
            applied.append((time.monotonic(), ix, iy))
            step(ix, iy)

        graph.plant.worktable.step = logged
        motion_id = tap.start(CIRCLE, 'silenced')
        assert tap.wait(lambda: graph.slave.servo.k > 500, 10.0)
        publisher = graph.slave._pub_cmd
        graph.slave._pub_cmd = types.SimpleNamespace(publish=lambda msg: None)
        silent_at = time.monotonic()
        final = tap.wait_final(motion_id, 10.0)
        client.spin_until(lambda: False, 0.2)
        graph.slave._pub_cmd = publisher
        graph.plant.worktable.step = step
    before = [(ix, iy) for t, ix, iy in applied if t < silent_at]
    late = [(ix, iy) for t, ix, iy in applied if t > silent_at + timeout_s + 3 * TS]
    assert any(ix != 0.0 for ix, _ in before[-50:])
    assert len(late) > 100 and all(c == (0.0, 0.0) for c in late)
    # Without current the table stops; the slave's command runs on and it faults.
    assert final['state'] == 'ABORTED' and 'following_error' in final['reason'], final
    print(f"\nsilent slave: {len(late)} steps at zero current, {final['reason']}")


@pytest.mark.wall_clock
def test_a_reset_drops_the_held_command(context):
    with running_graph(_namespace(), context, clock_mode='real_time') as (graph, client):
        # A long timeout makes the effect deterministic; at 10 ms it depends on timing.
        client.set_plant_parameters({'command_timeout_s': 0.5})
        client.reset_plant(CIRCLE.start_position_m)
        pub = client.node.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
        assert client.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        pub.publish(messages.current_command(graph.plant.stamp_ns, 0.3, 0.3))
        client.spin_until(lambda: False, 0.05)
        client.reset_plant(CIRCLE.start_position_m)
        client.spin_until(lambda: False, 0.1)
        x = graph.plant.worktable.axes[0].xt
    moved = x - CIRCLE.start_position_m[0]
    assert abs(moved) < 1e-7, f'moved {moved * 1e6:.1f} um'


@pytest.mark.wall_clock
def test_stale_feedback_is_detected_when_the_slave_runs_late(context):
    late = {SLAVE: {'safety.feedback_stale_periods': 20}}
    with running_graph(_namespace(), context, clock_mode='real_time',
                       parameter_overrides_by_node=late) as (graph, client):
        tap = MotionTap(client)
        program = trajectory.sinusoid(0.05, half_period_s=2.0, axes=('x',), dwell_s=0.05)
        motion_id = tap.start(program, 'late-slave')
        assert tap.wait(lambda: graph.slave.servo.k > 200, 10.0)
        # Another job on the slave's executor: each period it takes 2.5 ms.
        graph.slave.create_timer(TS, lambda: time.sleep(0.0025))
        client.spin_until(lambda: False, 0.3)
        graph.plant._step = lambda ix, iy: None          # the plant stops reporting
        final = tap.wait(lambda: tap.state(motion_id).get('state') == 'ABORTED', 3.0)
        state = tap.state(motion_id)
    assert final and 'stale_feedback' in state['reason'], state.get('reason')


@pytest.mark.wall_clock
def test_a_real_time_program_whose_feedback_never_comes_ends(context):
    """
    Real time, a slave alone (no plant): a program whose feedback never arrives ends.

    With no sample ever, the silence counts from the program's arrival: stale_feedback
    latches after feedback_stale_periods (the reason says no sample ever came), and a reset
    is refused while there is still none. Margins are generous: this is about the fault
    latching at all, not its speed.
    """
    stale = 50
    slave = SlaveController(context=context, namespace=_namespace(), parameter_overrides=[
        Parameter('clock_mode', value='real_time'),
        Parameter('safety.feedback_stale_periods', value=stale)])
    executor = make_executor(context)
    executor.add_node(slave)
    with Graph({SLAVE: slave}, executor, context, False):
        client = GraphClient(slave.get_namespace(), context)
        try:
            tap = MotionTap(client)
            sent_at = time.monotonic()
            tap.send(tap.trajectory(CIRCLE, 'no-feedback'), 'no-feedback')
            final = tap.wait_final('no-feedback', 10.0)
            took_s = time.monotonic() - sent_at
            fault = client.state()[SLAVE]['fault']
            ok, text = client.trigger('reset_fault')
        finally:
            client.close()
    assert final['state'] == 'ABORTED' and 'stale_feedback' in final['reason'], final
    assert 'no feedback sample' in final['reason'] and final['samples_done'] == 0, final
    assert stale * TS <= took_s < stale * TS + 5.0, took_s
    assert fault['code'] == 'stale_feedback', fault
    assert not ok and 'stale' in text, text     # still no feedback: the cause holds


@pytest.fixture
def real_time_processes(tmp_path, domain_id):
    """Plant and slave as processes in real time (console scripts), on a domain of their own."""
    domain = domain_id
    ns = _namespace()
    # UDP only: processes this test kills must not leave it shared-memory ports.
    env = process_env(domain, udp_only=True, CNC_FRICTION_HOME=str(tmp_path))
    procs = {}
    # Across processes a Python loop can miss tens of ms (measured on this machine under a
    # load of about 7: a 1 kHz loop woke at most 33 ms late in 50,000 periods, lock-step
    # servo steps were at most 57 ms apart in 184,000; beside two busy processes a 1 kHz
    # loop woke up to 91 ms late), more on a busier one: the margins below are at least
    # five times the longest stall seen:
    # the slave takes 500 periods of silence as stale (a stall before the kill must not
    # end the motion it kills into) and 10 mm of following error as a fault (the motion
    # after the restart must not trip on a stall; the plant's 10 ms watchdog lets the
    # table stop meanwhile).
    # A stall also holds a current at its limit for longer than 50 ms: 0.5 s before that
    # faults (the motion after the restart must run clean; the kills are what is tested).
    params = {PLANT: {'clock_mode': 'real_time'},
              SLAVE: {'clock_mode': 'real_time', 'safety.feedback_stale_periods': 500,
                      'safety.following_error_limit_m': 0.01,
                      'safety.current_saturation_limit_s': 0.5}}

    def start(name):
        procs[name] = start_node_process(name, ns, env, str(tmp_path / f'{name}.log'),
                                         params[name])
        return procs[name]

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    client = GraphClient(ns, ctx)
    try:
        start(PLANT)
        start(SLAVE)
        yield client, start, procs
    except Exception:
        for proc in procs.values():
            print(f'--- {proc.args}\n{process_log(proc)}')
        raise
    finally:
        client.close()
        rclpy.try_shutdown(context=ctx)
        for proc in procs.values():
            stop_process(proc)


def _answers(client, node) -> bool:
    try:
        client.get_parameters(node, ['clock_mode'], timeout_s=1.0)
        client.reset_plant(timeout_s=1.0) if node == PLANT else None
        return True
    except TimeoutError:
        return False


def _plant_resets(client) -> bool:
    try:
        client.reset_plant(CIRCLE.start_position_m, timeout_s=1.0)
        return True
    except TimeoutError:
        return False
    except RuntimeError as exc:
        if messages.running_in_reset_refusal(SLAVE, str(exc)) is None:
            raise
        return False


def _stall_fault(reason: str) -> bool:
    """Return whether a motion's end reason is a fault a stall of the computer can cause."""
    return any(f'fault {code}' in reason
               for code in (safety.STALE_FEEDBACK, safety.CURRENT_SATURATION))


def _slave_hears_plant(client) -> bool:
    return client.state(0.0).get(SLAVE, {}).get('stamp_ns') is not None


def _into_the_feed(tap, motion_id, feedback, after_s=0.3) -> bool:
    """
    Return True once the slave runs the motion and the table is into its feed.

    samples_done > 0: the servo steps (a program waiting for its start is not a motion to
    kill into); then a sample stamped ``after_s`` past the start, by the plant's clock.
    """
    state = tap.state(motion_id)
    if state.get('state') != 'EXECUTING' or not state.get('samples_done'):
        return False
    return bool(feedback) and feedback[-1][0] >= state['start_stamp_ns'] + after_s * 1e9


@pytest.mark.wall_clock
def test_real_time_processes_killed_mid_motion_fail_safe(real_time_processes):
    client, start, procs = real_time_processes
    tap = MotionTap(client)
    # Kept with the samples' own stamps (the plant's clock): under load this client's
    # 1 kHz subscriptions lag and drop samples, so their receive times say little.
    commands, feedback = [], []
    client.node.create_subscription(
        JointState, 'current_command',
        lambda m: commands.append((time.monotonic(), stamps.time_to_ns(m.header.stamp),
                                   tuple(m.effort))), LOCK_STEP_QOS)
    client.node.create_subscription(
        JointState, 'joint_states',
        lambda m: feedback.append((stamps.time_to_ns(m.header.stamp), m.position[0],
                                   m.velocity[0], m.velocity[1])), LOCK_STEP_QOS)
    assert client.wait_for_graph(60.0, nodes=(PLANT, SLAVE)), 'processes did not come up'
    # Seeing both nodes is not the slave hearing the plant: wait for its first sample.
    assert client.spin_until(lambda: _slave_hears_plant(client), 60.0), client.state()

    # The kills go into a 7.5 s motion, which they end: this client's view of it lags, by
    # over 1.8 s on this machine under a load of about 12 (the 2.2 s circle had ended
    # before a kill that this client judged to come 0.3 s into the feed). At 500 mm/min a
    # stall of the slave must last 1.2 s to put the table 10 mm behind (at 1000 mm/min one
    # of 0.6 s did, under that load).
    # 1. The plant dies: the slave reports stale feedback and sends zero current at once.
    motion_id = tap.start(KILL_CIRCLE, 'plant-killed')
    assert tap.wait(lambda: _into_the_feed(tap, motion_id, feedback), 30.0), \
        tap.state(motion_id)
    killed_at = time.monotonic()
    procs[PLANT].send_signal(signal.SIGKILL)
    procs[PLANT].wait(5.0)
    final = tap.wait_final(motion_id, 30.0)
    assert final['state'] == 'ABORTED' and 'stale_feedback' in final['reason'], final
    # The slave's last word is zero current (sent when the fault latched), after the kill;
    # on another topic than the state, so it may come after it.
    client.spin_until(lambda: commands and commands[-1][2] == (0.0, 0.0), 5.0)
    assert commands[-1][2] == (0.0, 0.0) and commands[-1][0] > killed_at, commands[-3:]
    ok, text = client.trigger('reset_fault')
    assert not ok and 'stale' in text, text            # the cause holds: no plant
    # A new plant: fresh feedback clears the cause; the fault resets and a motion runs.
    start(PLANT)
    assert client.spin_until(lambda: client.trigger('reset_fault')[0], 60.0)
    # The dead plant's services stay matched until its DDS lease runs out, so
    # service_is_ready() is no proof: a request may go to it alone and be lost. Retry
    # until the new plant answers.
    assert client.spin_until(lambda: _answers(client, PLANT), 60.0)
    # Slow, so that a stall must last 2.4 s to put the table 10 mm behind. A stall of a loaded
    # machine can still fault it (0.5 s without feedback, or of a saturated current): that is
    # the slave doing its job, not what is tested here, so such a fault gets a reset and
    # another try; any other end fails at once.
    for attempt in range(3):
        motion_id = tap.start(SLOW_CIRCLE, f'after-restart-{attempt}')   # the tap's record
        final = tap.wait_final(motion_id, 60.0)
        if final['state'] == 'SUCCEEDED' or not _stall_fault(final.get('reason', '')):
            break
        print(f'\nafter-restart try {attempt}: {final["reason"]}')
        assert client.spin_until(lambda: client.trigger('reset_fault')[0], 30.0)
    assert final['state'] == 'SUCCEEDED', (final.get('reason'), final)
    assert len(tap.wait_record(motion_id)) == len(SLOW_CIRCLE)

    # 2. The slave dies mid-motion: the plant's watchdog removes the current, the table
    # comes to rest (with the last current held it would run on).
    # The plant's reset interlock reads the slave's state on a subscription of its own,
    # which may lag ours under load: ask until it has seen the last motion end.
    assert client.spin_until(lambda: _plant_resets(client), 30.0), 'the plant refused resets'
    motion_id = tap.start(KILL_CIRCLE, 'slave-killed')
    since, commands_since = len(feedback), len(commands)   # the new plant's stamps only
    assert tap.wait(lambda: _into_the_feed(tap, motion_id, feedback), 30.0), \
        tap.state(motion_id)
    procs[SLAVE].send_signal(signal.SIGKILL)
    procs[SLAVE].wait(5.0)

    def rest():
        # 0.2-1.2 s of plant time after the slave's last command, what the plant measured
        # then however late it came here. The watchdog acts 10 ms after that command and
        # the table stops some 50 ms later; with the current held it would still be
        # speeding up (near the kill: no stroke end to stop it).
        last_ns = commands[-1][1]
        return [(stamp, p, v) for stamp, p, v, _ in feedback[since:]
                if last_ns + 0.2e9 < stamp <= last_ns + 1.2e9]

    client.spin_until(lambda: len(rest()) > 200 and rest()[-1][0] - rest()[0][0] > 0.5e9,
                      20.0)
    client.spin_until(lambda: False, 0.2)      # a late command moves the window on
    assert len(commands) > commands_since, 'no command of this motion came'
    last_ns = commands[-1][1]
    before = [(vx, vy) for stamp, _, vx, vy in feedback[since:] if stamp <= last_ns]
    moving = [np.hypot(vx, vy) for vx, vy in before[-50:]]
    assert moving and max(moving) > 1e-3, tap.state(motion_id)   # it was moving
    at_rest = rest()
    assert len(at_rest) > 200 and at_rest[-1][0] - at_rest[0][0] > 0.5e9, \
        (len(at_rest), at_rest[-1][0] - at_rest[0][0] if at_rest else None)
    positions = [p for _, p, _ in at_rest]
    assert max(positions) - min(positions) < 1e-6       # still, to the scale's resolution
    assert all(abs(v) <= 2e-5 for _, _, v in at_rest)   # an encoder count at most
