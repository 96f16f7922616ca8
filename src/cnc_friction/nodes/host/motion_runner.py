"""
Running one program on the machine from a host node (a part the learning supervisor holds).

Drives core.motion's MotionProtocol from callbacks and the node's watchdog: the protocol
decides the steps, the limits and the outcome; this carries them out on the graph
(positioning and resetting the plant, publishing the program, following the slave's states,
the record or the monitor's indicators).
"""
from __future__ import annotations

from collections.abc import Callable
import time

from rcl_interfaces.srv import SetParameters
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import MONITOR, PLANT, PROGRAM_QOS, SLAVE
from ..params.ros_params import parameter
from ..protocol import messages, programs, stamps
from ..protocol.messages import ABORTED, EXECUTING, SUCCEEDED
from ...core.indicators import INDICATOR_KEYS
from ...core.motion import (Done, EXECUTING_PHASE, Failed, MotionProtocol, MotionTimes, Publish,
                            SendReset, Wait)
from ...core.record import AXES
from ...core.strict_json import null_to_nan


def summary(indicators: dict) -> dict:
    """Return the pooled numbers of a motion's indicators (no per-reversal lists)."""
    keys = [f'{a}_{k}' for a in AXES for k in INDICATOR_KEYS]
    keys += [f'J_{a}_um' for a in AXES] + [f'{a}_reversal_count' for a in AXES]
    return {k: indicators.get(k) for k in keys}


class MotionRun:
    """One program on its way through the machine: its protocol and what the node needs."""

    def __init__(self, motion_id: str, label: str, program, on_done, task: str,
                 want_record: bool, motion: MotionProtocol):
        self.motion_id = motion_id
        self.label = label
        self.program = program
        self.on_done = on_done
        self.task = task
        self.want_record = want_record
        self.motion = motion
        self.info: dict = {}
        self.message = None
        self.step = 'positioning'        # the call in flight, named in its failure
        self.last_progress = 0.0

    @property
    def slave_state(self) -> dict | None:
        return self.motion.slave_state

    @property
    def lost(self) -> bool:
        """Return whether the run failed without an answer of the machine (no verdict)."""
        return isinstance(self.motion.end, Failed) and self.motion.end.lost


class MotionRunner:
    """
    The motion in flight (``run``) and its steps.

    Takes the node (names, logging, the program publisher), its service clients, its state,
    its parameters, the latest slave state (``slave_state()``) and ``on_end()``: what the node
    does once no motion is in flight any more (its policy, called after the motion's own
    ``on_done``). ``session`` makes motion ids unique across restarts.
    """

    def __init__(self, node, calls, state, params, slave_state: Callable[[], dict | None],
                 on_end: Callable[[], None], session: str):
        self._node = node
        self._calls = calls
        self._state = state
        self._params = params
        self._slave_state = slave_state
        self._on_end = on_end
        self._session = session
        self._counter = 0
        self._run: MotionRun | None = None
        self._pub_program = node.create_publisher(JointTrajectory, f'{SLAVE}/joint_trajectory',
                                                  PROGRAM_QOS)

    @property
    def run(self) -> MotionRun | None:
        """Return the motion in flight, or None."""
        return self._run

    # -- running one program ---------------------------------------------------------------------
    def start(self, program, label: str,
              on_done: Callable[[str, object, str], None] | None = None,
              info: dict | None = None, reset: bool = True, record: bool = False,
              timeout_s: float | None = None, task: str | None = None) -> str | None:
        """
        Run ``program`` on the machine; None when started, else the reason not.

        reset: put the plant at rest at the program's start first (the slave starts afresh
        too); otherwise the program starts at the next sample where the machine is.
        record: wait for the record rebuilt from the slave's sample blocks instead of the
        monitor's indicators. ``on_done(state, result, reason)`` is called with SUCCEEDED
        and the indicators (or the ServoRecord), or ABORTED, None and the reason.
        timeout_s: longest motion (None: the protocol's rule from the program's duration).
        task: the task the motion belongs to; None: the motion is a task of its own and its
        outcome is the supervisor's state.
        """
        if self._run is not None:
            return f'{self._run.label} ({self._run.motion_id}) is running'
        needed = [(self._pub_program.get_subscription_count() > 0,
                   f'{SLAVE} is not listening on joint_trajectory')]
        if reset:
            needed = [(self._calls.ready('plant_params'),
                       f'service {PLANT}/set_parameters is not available'),
                      (self._calls.ready('plant_reset'),
                       f'service {PLANT}/reset is not available')] + needed
        for ok, reason in needed:
            if not ok:
                return reason
        self._counter += 1
        # Unique across restarts: the slave ignores a motion id it already has.
        motion_id = f'{self._node.get_name()}-{self._session}-{self._counter}'
        task = task or 'motion'
        p = self._params
        times = MotionTimes(silent_s=p['slave_timeout_s'], result_s=p['result_timeout_s'],
                            reset_retry_s=p['service_timeout_s'])
        motion = MotionProtocol(motion_id, program.duration_s, program.start_position_m,
                                reset=reset, want_record=record, want_indicators=not record,
                                timeout_s=timeout_s, times=times, slave=SLAVE, plant=PLANT,
                                monitor=MONITOR)
        run = MotionRun(motion_id, label, program, on_done, task, record, motion)
        run.info = programs.program_info(program, motion_id)
        # Reset: the plant is put at rest below, so the slave starts afresh too; otherwise
        # integrators and reversal detectors carry over, as in the core's ServoLoop.
        run.info['reset'] = bool(reset)
        run.info.update(info or {})
        self._run = run
        fields = {'test': label, 'motion_id': motion_id, 'program': program.name,
                  'samples_done': 0, 'samples_total': len(program)}
        if task != 'learning':
            fields.update(state=EXECUTING, task=task, reason='', indicators=None, stage='')
        self._state.publish(**fields)
        self._act(run, motion.start(time.monotonic()))
        return None

    def _act(self, run: MotionRun, action) -> None:
        """Carry out what the protocol answered (nothing once the run is over)."""
        if self._run is not run:
            return
        if isinstance(action, SendReset):
            if action.position_m is None:
                self._reset(run)
            else:
                run.step = 'positioning'
                request = SetParameters.Request(parameters=[parameter(
                    'initial_position_m', list(action.position_m)).to_parameter_msg()])
                self._await(run, 'plant_params', request, self._after_positioning)
        elif isinstance(action, Publish):
            if run.message is None:
                run.message = programs.program_to_trajectory(run.program, run.info,
                                                             action.stamp_ns)
            self._pub_program.publish(run.message)
        elif isinstance(action, Done):
            self._end(SUCCEEDED, action.record if run.want_record else action.indicators, '')
        elif isinstance(action, Failed):
            if action.cancel:
                # The motion may still run: stop it, so the next program is not refused.
                self._pub_program.publish(JointTrajectory(joint_names=stamps.JOINT_NAMES))
            self._end(ABORTED, None, action.reason)
        else:
            assert isinstance(action, Wait), action

    def _await(self, run: MotionRun, service: str, request, then) -> None:
        def answered(response):
            if self._run is not run:
                return   # the run ended before the answer came
            try:
                then(run, response)
            except Exception as exc:   # an answer we cannot use ends the run, not the node
                self._act(run, run.motion.lost(time.monotonic(), f'{run.step}: {exc}'))

        def failed(reason):
            if self._run is run:
                self._act(run, run.motion.lost(time.monotonic(), f'{run.step}: {reason}'))

        self._calls.call(service, request, answered, failed)

    def _after_positioning(self, run: MotionRun, response) -> None:
        result = response.results[0]
        if not result.successful:
            self._act(run, run.motion.lost(
                time.monotonic(), f'{PLANT} refused the start position: {result.reason}'))
            return
        self._reset(run)

    def _reset(self, run: MotionRun) -> None:
        run.step = 'resetting'
        self._await(run, 'plant_reset', Trigger.Request(), self._after_reset)

    def _after_reset(self, run: MotionRun, response) -> None:
        now = time.monotonic()
        if response.success:
            self._act(run, run.motion.reset_answered(
                now, messages.start_stamp_after_reset(response.message)))
            return
        # The plant goes by the last state it has of the slave; that of a slave just
        # restarted may not have reached it yet, so it speaks for the dead one, whose motion
        # we know has ended: worth asking again shortly.
        running = messages.running_in_reset_refusal(SLAVE, response.message)
        retry = running is not None and \
            running != (self._slave_state() or {}).get('executing_motion_id')
        action = run.motion.reset_refused(now, response.message, retry)
        if isinstance(action, Wait) and run.motion.refusals == 1:
            self._node.get_logger().info(
                f'{PLANT} refused the reset: it still has {SLAVE} executing {running} '
                f'(a slave restarted?); asking again for up to '
                f"{self._params['service_timeout_s']:g} s")
        self._act(run, action)

    def on_slave_state(self, state: dict, completed) -> None:
        """Follow the slave's state of our motion; ``completed``: a record it completed."""
        run = self._run
        if run is not None:
            self._act(run, run.motion.slave_state_seen(time.monotonic(), state))
            if self._run is run and run.motion.phase == EXECUTING_PHASE \
                    and str(state.get('motion_id', '')) == run.motion_id \
                    and time.monotonic() - run.last_progress > 0.5:
                run.last_progress = time.monotonic()
                self._state.publish(samples_done=state.get('samples_done'),
                                    samples_total=state.get('samples_total'))
        if completed is not None:
            self.record_complete(completed)

    def record_complete(self, assembly) -> None:
        run = self._run
        # Only a motion that succeeded has a record to rebuild.
        if assembly is not None and run is not None and assembly.motion_id == run.motion_id \
                and run.want_record and assembly.final.get('state') == SUCCEEDED:
            self._act(run, run.motion.record_arrived(time.monotonic(), assembly.motion_id,
                                                     assembly.record()))

    def on_indicators(self, msg: String) -> None:
        try:
            indicators = null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        run = self._run
        if run is not None:
            self._act(run, run.motion.indicators_arrived(
                time.monotonic(), str(indicators.get('motion_id')), indicators))

    def _end(self, state: str, result, reason: str) -> None:
        run, self._run = self._run, None
        if reason:
            self._node.get_logger().warn(f'{run.label} ({run.motion_id}) {state}: {reason}')
        if run.task == 'motion':
            self._state.publish(state=state, reason=reason, indicators=summary(result)
                                if isinstance(result, dict) else None)
        if run.on_done is not None:
            try:
                run.on_done(state, result, reason)
            except Exception as exc:   # a bug in a continuation must not stop the node
                self._node.get_logger().error(f'after {run.motion_id}: {exc!r}')
        if self._run is None:
            self._on_end()

    def check(self, now: float) -> None:
        """
        Check the motion in flight (the watchdog's look).

        The protocol's tick: a reset to ask again, a program to resend, a limit passed.
        """
        run = self._run
        if run is not None:
            self._act(run, run.motion.tick(now))
