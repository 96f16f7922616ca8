"""
Running one program on the machine from a host node (a part the learning supervisor holds).

Position the plant, reset it, send the program until the slave takes it, follow the
slave's states, wait for the record or the monitor's indicators, and time out on a silent
slave.
"""
from __future__ import annotations

from collections.abc import Callable
import math
import time

from rcl_interfaces.srv import SetParameters
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from . import messages, programs, stamps
from . import MONITOR, PLANT, PROGRAM_QOS, PROGRAM_RESEND_S, SLAVE
from .messages import ABORTED, EXECUTING, SUCCEEDED
from .ros_params import parameter
from ..core.indicators import INDICATOR_KEYS
from ..core.record import AXES
from ..core.strict_json import null_to_nan

RESET_RETRY_S = 0.25    # a reset refused on a dead slave's word: asked again after this
PROGRAM_SENDS = 10


def summary(indicators: dict) -> dict:
    """Return the pooled numbers of a motion's indicators (no per-reversal lists)."""
    keys = [f'{a}_{k}' for a in AXES for k in INDICATOR_KEYS]
    keys += [f'J_{a}_um' for a in AXES] + [f'{a}_reversal_count' for a in AXES]
    return {k: indicators.get(k) for k in keys}


class MotionRun:
    """One program on its way through the machine."""

    def __init__(self, motion_id: str, label: str, program, on_done, task: str,
                 reset: bool, want_record: bool, timeout_s: float | None):
        self.motion_id = motion_id
        self.label = label
        self.program = program
        self.on_done = on_done
        self.task = task
        self.reset = reset
        self.want_record = want_record
        self.timeout_s = timeout_s
        self.info: dict = {}
        self.message = None
        self.sends = 0
        self.phase = 'positioning'
        self.deadline = 0.0
        self.slave_state: dict | None = None
        self.indicators: dict | None = None
        self.record = None
        self.last_progress = 0.0
        self.last_heard = 0.0            # when the slave last reported this motion
        self.reset_retry_until = None    # resets refused on a gone slave's word: retried
        self.retry_at = 0.0              # until then, every RESET_RETRY_S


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
        timeout_s: longest execution (None: as long as it takes).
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
        run = MotionRun(motion_id, label, program, on_done, task, reset, record, timeout_s)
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
        if reset:
            start = [float(v) for v in program.start_position_m]
            request = SetParameters.Request(
                parameters=[parameter('initial_position_m', start).to_parameter_msg()])
            self._await('plant_params', request, self._after_positioning)
        else:
            run.phase = 'sending'
            # Stamp 0: the next sample the slave has not answered, where the last motion left
            # the machine (the core's ServoLoop.run without a reset).
            run.message = programs.program_to_trajectory(program, run.info, 0)
            self._send_program()
        return None

    def _await(self, service: str, request, then) -> None:
        run = self._run
        run.deadline = math.inf   # the call has its own deadline

        def answered(response):
            if self._run is not run:
                return   # the run ended before the answer came
            try:
                then(response)
            except Exception as exc:   # an answer we cannot use ends the run, not the node
                self._end(ABORTED, None, f'{run.phase}: {exc}')

        def failed(reason):
            if self._run is run:
                self._end(ABORTED, None, f'{run.phase}: {reason}')

        self._calls.call(service, request, answered, failed)

    def _after_positioning(self, response) -> None:
        result = response.results[0]
        if not result.successful:
            self._end(ABORTED, None, f'{PLANT} refused the start position: {result.reason}')
            return
        self._run.phase = 'resetting'
        self._await('plant_reset', Trigger.Request(), self._after_reset)

    def _after_reset(self, response) -> None:
        run = self._run
        if not response.success:
            running = messages.running_in_reset_refusal(SLAVE, response.message)
            now = time.monotonic()
            first = run.reset_retry_until is None
            if first:
                run.reset_retry_until = now + self._params['service_timeout_s']
            if (running is not None and now < run.reset_retry_until
                    and running != (self._slave_state() or {}).get('executing_motion_id')):
                # The plant goes by the last state it has of the slave; that of a slave just
                # restarted may not have reached it yet, so it speaks for the dead one, whose
                # motion we know has ended: ask again shortly.
                if first:
                    self._node.get_logger().info(
                        f'{PLANT} refused the reset: it still has {SLAVE} executing {running} '
                        f'(a slave restarted?); asking again for up to '
                        f"{self._params['service_timeout_s']:g} s")
                run.phase, run.retry_at = 'reset_wait', now + RESET_RETRY_S
                return
            self._end(ABORTED, None, f'{PLANT} reset failed: {response.message}')
            return
        stamp_ns = messages.start_stamp_after_reset(response.message)
        run.phase = 'sending'
        run.message = programs.program_to_trajectory(run.program, run.info, stamp_ns)
        self._send_program()

    def _send_program(self) -> None:
        # Repeated until the slave reports the motion: a program sent before the slave has
        # discovered our publisher is lost; the slave ignores a repeat of a motion id it has.
        run = self._run
        run.sends += 1
        run.deadline = time.monotonic() + PROGRAM_RESEND_S
        self._pub_program.publish(run.message)

    def on_slave_state(self, state: dict, completed) -> None:
        """Follow the slave's state of our motion; ``completed``: a record it completed."""
        run = self._run
        if run is not None and str(state.get('motion_id', '')) == run.motion_id:
            self._run_state(run, state)
        if completed is not None:
            self.record_complete(completed)

    def _run_state(self, run: MotionRun, state: dict) -> None:
        run.slave_state = state
        run.last_heard = time.monotonic()
        if run.phase == 'sending':
            run.phase = 'executing'
            run.deadline = (math.inf if run.timeout_s is None
                            else time.monotonic() + run.timeout_s)
        if state.get('state') == ABORTED:
            self._end(ABORTED, None, f"{SLAVE}: {state.get('reason', '')}")
        elif state.get('state') == SUCCEEDED:
            run.phase = 'evaluating'
            run.deadline = time.monotonic() + self._params['result_timeout_s']
            self._maybe_done()
        elif time.monotonic() - run.last_progress > 0.5:
            run.last_progress = time.monotonic()
            self._state.publish(samples_done=state.get('samples_done'),
                                samples_total=state.get('samples_total'))

    def record_complete(self, assembly) -> None:
        run = self._run
        if assembly is None or run is None or assembly.motion_id != run.motion_id \
                or not run.want_record:
            return
        if assembly.final.get('state') == SUCCEEDED:
            run.record = assembly.record()
            self._maybe_done()

    def on_indicators(self, msg: String) -> None:
        try:
            indicators = null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        run = self._run
        if run is not None and not run.want_record \
                and indicators.get('motion_id') == run.motion_id:
            run.indicators = indicators
            self._maybe_done()

    def _maybe_done(self) -> None:
        run = self._run
        if run is None or run.slave_state is None \
                or run.slave_state.get('state') != SUCCEEDED:
            return
        if run.want_record and run.record is not None:
            self._end(SUCCEEDED, run.record, '')
        elif not run.want_record and run.indicators is not None:
            self._end(SUCCEEDED, run.indicators, '')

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

        A reset to ask again, a program to resend, a slave gone silent, a deadline passed.
        """
        run = self._run
        if run is not None and run.phase == 'reset_wait' and now >= run.retry_at:
            run.phase = 'resetting'
            self._await('plant_reset', Trigger.Request(), self._after_reset)
            return
        if run is not None and run.phase == 'sending' and time.monotonic() > run.deadline \
                and run.sends < PROGRAM_SENDS:
            self._send_program()
            return
        if run is not None and run.phase == 'executing' \
                and now - run.last_heard > self._params['slave_timeout_s']:
            run.phase = 'silent'   # the machine is not answering: no verdict on the trial
            self._end(ABORTED, None, f'no word from {SLAVE} for '
                                     f'{now - run.last_heard:.1f} s during the motion (it '
                                     'reports every 0.5 s while executing): is it running?')
            return
        if run is not None and time.monotonic() > run.deadline:
            what = {'sending': f'{SLAVE} to take the program',
                    'executing': f'{SLAVE} to finish the motion',
                    'evaluating': 'the record' if run.want_record
                    else f'{MONITOR} indicators'}.get(run.phase, run.phase)
            if run.phase == 'executing':
                # The motion may still run: stop it, so the next program is not refused.
                self._pub_program.publish(JointTrajectory(joint_names=stamps.JOINT_NAMES))
            self._end(ABORTED, None, f'timed out waiting for {what}')
