"""
Stale feedback and the operator's buttons of the slave controller (a mixin of its node).

Feedback that stops coming: the node measures the silence in wall time, the core ``safety``
layer decides the fault. The buttons: ``~/emergency_stop`` and ``~/reset_fault`` (Trigger).
"""
from __future__ import annotations

import math
import time

from .messages import ABORTED


class SlaveFaults:
    """Stale feedback and the operator's buttons of the slave node."""

    def _silent_since(self) -> float:
        """
        Return the wall time since feedback last moved on.

        For a program waiting for its start sample, since the program came if that is later.
        """
        if self._waiting_start:
            return max(self._sample_wall, self._program_wall)
        return self._sample_wall

    def _feedback_lost(self, periods: int) -> None:
        """
        End the motion on stale feedback: amplifiers off at once (no feedback, no controlled stop).

        A motion that was running gets zero current.
        """
        fault = self.servo.report_stale_feedback(periods)
        if fault is None or self.servo.amplifiers_enabled:
            return
        if not self._waiting_start:
            self._send_command(self._sample[0], 0.0, 0.0)
        if self._sample is None:
            self._finish(ABORTED, f'fault {fault.code}: {fault.reason}; no feedback sample '
                                  'has come since start-up')
            return
        self._end_of_program()

    def _on_lock_step_silence_check(self, check_period_s: float) -> None:
        """
        Lock step: end the motion once the plant has said nothing for the timeout; it is gone.

        Lock step never goes stale while the plant lives (it waits for our command), and
        the silence counts from the program's arrival at the earliest: an idle plant steps
        only when asked, so its last sample may be seconds old when a motion starts. Wall
        time alone would also count our own stalls (a busy machine, a long callback): the
        check that runs first after one may come before the sample waiting in our queue.
        Both ended healthy motions on a loaded machine ("no new feedback for 605 servo
        periods"). So the silence must also have lasted through
        lock_step_feedback_timeout_s worth of our own checks, ``check_period_s`` apart,
        where checks that run in a burst after a stall count once: a stall adds one check
        at most, never a fault by itself.
        """
        now = time.monotonic()
        since = max(self._sample_wall, self._program_wall)
        if since != self._silence_key:
            self._silence_key, self._silent_checks, self._silence_checked_at = since, 0, now
            return
        if now - self._silence_checked_at < 0.5 * check_period_s:
            return
        self._silent_checks += 1
        self._silence_checked_at = now
        timeout_s = self.params['lock_step_feedback_timeout_s']
        silent_s = now - since
        if silent_s > timeout_s and self._silent_checks >= math.ceil(timeout_s / check_period_s
                                                                     - 1e-9):
            self._feedback_lost(int(silent_s / self._ts))

    def _on_staleness_check(self) -> None:
        """
        Real time: tell the servo how old the feedback is (the plant does not wait).

        The age is wall time since the newest sample arrived. A check that runs late (our
        executor was busy) may come before a sample waiting in the queue, so the age alone
        would measure our own stall: the fault also needs the same sample to have been the
        newest at ``feedback_stale_periods`` checks in a row. Steady lateness thus delays
        the fault by at most that many checks; it can never put it off for ever. Without
        any sample yet, the age counts from the program's arrival (``_silent_since``).
        """
        now = time.monotonic()
        if not self.running:
            self._unchanged_checks = 0
            return
        # No sample ever (a plant that never came up or never reached us): the silence
        # counts from the program's arrival, else a motion waiting for its start would wait
        # for ever.
        stamp = self._sample[0] if self._sample is not None else None
        if stamp != self._checked_stamp:
            self._checked_stamp, self._unchanged_checks = stamp, 0
            return
        self._unchanged_checks += 1
        periods = int(math.floor((now - self._silent_since()) / self._ts))
        if periods < 1 or self._unchanged_checks < self.params['safety'].feedback_stale_periods:
            return
        self._feedback_lost(periods)

    # -- the operator's buttons ------------------------------------------------------------------
    def _on_emergency_stop(self, request, response):
        try:
            fault = self.servo.emergency_stop('emergency stop requested on ~/emergency_stop')
            response.success = True
            response.message = (f'emergency stop latched ({fault.code}); the controlled '
                                'stop runs with the next samples' if self.running and
                                not self._waiting_start else
                                f'emergency stop latched ({fault.code})')
            if self.running and self._waiting_start:
                self._finish(ABORTED, 'emergency stop before the start')
            elif not self.running:
                self._publish_state()
        except Exception as exc:   # a service callback reports, it never raises
            response.success = False
            response.message = f'emergency stop failed: {exc}'
        return response

    def _on_reset_fault(self, request, response):
        try:
            if self.servo.fault is None:
                response.success = True
                response.message = 'no fault latched'
                return response
            reason = self.servo.reset_fault()
            response.success = reason is None
            response.message = 'fault reset' if reason is None else reason
            if reason is None:
                if self._rebuild_servo:
                    self._replace_servo()
                if not self.running:
                    self._publish_state()
        except Exception as exc:
            response.success = False
            response.message = f'reset failed: {exc}'
        return response
