"""
The slave controller's feedback watch and the operator's buttons (parts its node holds).

Feedback that stops coming: the watch measures the silence in wall time and says when it is
a fault; the core ``safety`` layer latches it (the node reports it to the servo). No rclpy:
every check is given the time, the node's timers call them. The buttons:
``~/emergency_stop`` and ``~/reset_fault`` (Trigger).
"""
from __future__ import annotations

from collections.abc import Callable
import math
import time


class FeedbackWatch:
    """
    When the slave's feedback has been silent too long: how many servo periods, or None.

    The node tells it when a sample and a program arrive (``sample_arrived``,
    ``program_arrived``) and asks at each of its checks.
    """

    def __init__(self, sample_period_s: float):
        self._ts = sample_period_s
        self._sample_wall = 0.0        # when the newest sample arrived (wall time)
        self._program_wall = 0.0       # when the running program arrived
        self._checked_stamp = -1       # the staleness check: the newest stamp it saw,
        self._unchanged_checks = 0     # and at how many checks in a row since
        self._silence_key = None       # lock step: the silence the checks count (its start),
        self._silent_checks = 0        # how many checks of ours it has lasted,
        self._silence_checked_at = 0.0  # and when the last counted one ran

    def sample_arrived(self, now: float) -> None:
        self._sample_wall = now

    def program_arrived(self, now: float) -> None:
        self._program_wall = now

    def _silent_since(self, waiting_start: bool) -> float:
        """
        Return the wall time since feedback last moved on.

        For a program waiting for its start sample, since the program came if that is later.
        """
        if waiting_start:
            return max(self._sample_wall, self._program_wall)
        return self._sample_wall

    def lock_step_silence(self, now: float, check_period_s: float,
                          timeout_s: float) -> int | None:
        """
        Lock step: the periods of silence once the plant has said nothing for the timeout.

        Lock step never goes stale while the plant lives (it waits for our command), and
        the silence counts from the program's arrival at the earliest: an idle plant steps
        only when asked, so its last sample may be seconds old when a motion starts. Wall
        time alone would also count our own stalls (a busy machine, a long callback): the
        check that runs first after one may come before the sample waiting in our queue.
        Both ended healthy motions on a loaded machine ("no new feedback for 605 servo
        periods"). So the silence must also have lasted through ``timeout_s`` worth of our
        own checks, ``check_period_s`` apart, where checks that run in a burst after a stall
        count once: a stall adds one check at most, never a fault by itself.
        """
        since = max(self._sample_wall, self._program_wall)
        if since != self._silence_key:
            self._silence_key, self._silent_checks, self._silence_checked_at = since, 0, now
            return None
        if now - self._silence_checked_at < 0.5 * check_period_s:
            return None
        self._silent_checks += 1
        self._silence_checked_at = now
        silent_s = now - since
        if silent_s > timeout_s and self._silent_checks >= math.ceil(timeout_s / check_period_s
                                                                     - 1e-9):
            return int(silent_s / self._ts)
        return None

    def stale_periods(self, now: float, running: bool, stamp: int | None, waiting_start: bool,
                      checks_needed: int) -> int | None:
        """
        Real time: how old the feedback is, in periods, once that is to be reported.

        The age is wall time since the newest sample arrived. A check that runs late (our
        executor was busy) may come before a sample waiting in the queue, so the age alone
        would measure our own stall: the fault also needs the same sample (``stamp``: the
        newest, None before any) to have been the newest at ``checks_needed`` checks in a
        row. Steady lateness thus delays the fault by at most that many checks; it can never
        put it off for ever. Without any sample yet, the age counts from the program's
        arrival, else a motion waiting for its start would wait for ever.
        """
        if not running:
            self._unchanged_checks = 0
            return None
        if stamp != self._checked_stamp:
            self._checked_stamp, self._unchanged_checks = stamp, 0
            return None
        self._unchanged_checks += 1
        periods = int(math.floor((now - self._silent_since(waiting_start)) / self._ts))
        if periods < 1 or self._unchanged_checks < checks_needed:
            return None
        return periods


class SlaveFaults:
    """
    The faults the slave node itself notices: silent feedback, and the operator's buttons.

    Holds the FeedbackWatch (``watch``: the node tells it of samples and programs) and acts
    on the motion in hand only through what it is given: ``servo()`` (the node's
    ServoController now), ``phase()`` ('idle', 'waiting' for the start sample, or
    'stepping'), ``stamp()`` (of the newest sample, None before any), ``abort(reason)`` (end
    the motion in hand), ``cut_current()`` (zero current at the newest sample),
    ``end_motion()`` (the servo's own end: its fault's reason), ``publish_state()`` and
    ``after_reset()`` (what the node does once a fault is reset). ``params``: the node's.
    """

    def __init__(self, sample_period_s: float, params, *, servo: Callable, phase: Callable,
                 stamp: Callable, abort: Callable[[str], None], cut_current: Callable,
                 end_motion: Callable, publish_state: Callable, after_reset: Callable):
        self.watch = FeedbackWatch(sample_period_s)
        self._params = params
        self._servo, self._phase, self._stamp = servo, phase, stamp
        self._abort, self._cut_current, self._end_motion = abort, cut_current, end_motion
        self._publish_state, self._after_reset = publish_state, after_reset

    def on_lock_step_check(self, check_period_s: float) -> None:
        """Lock step: end a motion whose plant has gone silent (see lock_step_silence)."""
        if self._phase() == 'idle' or self._stamp() is None or \
                not self._servo().amplifiers_enabled:
            return
        periods = self.watch.lock_step_silence(time.monotonic(), check_period_s,
                                               self._params['lock_step_feedback_timeout_s'])
        if periods is not None:
            self._feedback_lost(periods)

    def on_staleness_check(self) -> None:
        """Real time: tell the servo how old the feedback is (the plant does not wait)."""
        phase = self._phase()
        periods = self.watch.stale_periods(time.monotonic(), phase != 'idle', self._stamp(),
                                           phase == 'waiting',
                                           self._params['safety'].feedback_stale_periods)
        if periods is not None:
            self._feedback_lost(periods)

    def _feedback_lost(self, periods: int) -> None:
        """
        End the motion on stale feedback: amplifiers off at once (no feedback, no controlled stop).

        A motion that was running gets zero current.
        """
        servo = self._servo()
        fault = servo.report_stale_feedback(periods)
        if fault is None or servo.amplifiers_enabled:
            return
        if self._phase() != 'waiting':
            self._cut_current()
        if self._stamp() is None:
            self._abort(f'fault {fault.code}: {fault.reason}; no feedback sample has come '
                        'since start-up')
            return
        self._end_motion()

    # -- the operator's buttons ------------------------------------------------------------------
    def on_emergency_stop(self, request, response):
        try:
            fault = self._servo().emergency_stop('emergency stop requested on ~/emergency_stop')
            phase = self._phase()
            response.success = True
            response.message = (f'emergency stop latched ({fault.code}); the controlled '
                                'stop runs with the next samples' if phase == 'stepping' else
                                f'emergency stop latched ({fault.code})')
            if phase == 'waiting':
                self._abort('emergency stop before the start')
            elif phase == 'idle':
                self._publish_state()
        except Exception as exc:   # a service callback reports, it never raises
            response.success = False
            response.message = f'emergency stop failed: {exc}'
        return response

    def on_reset_fault(self, request, response):
        try:
            servo = self._servo()
            if servo.fault is None:
                response.success = True
                response.message = 'no fault latched'
                return response
            reason = servo.reset_fault()
            response.success = reason is None
            response.message = 'fault reset' if reason is None else reason
            if reason is None:
                self._after_reset()
        except Exception as exc:
            response.success = False
            response.message = f'reset failed: {exc}'
        return response
