"""
Running one motion on the machine, without I/O.

The protocol is told what happens and answers with what to do next; its driver carries
the action out and tells it the answer:

    action = motion.start(now)
    SendReset   put the plant at rest at position_m (None: again, the position is set)
                                              -> reset_answered(now, stamp) / reset_refused
    Publish     publish the program from stamp_ns (again: the same message)  -> tick(now)
    Wait        nothing to do until an event or ``until``                     -> tick(now)
    Done        the motion SUCCEEDED and the results wanted arrived
    Failed      it did not: the reason, and whether the machine answered at all

Events: slave_state_seen, record_arrived, indicators_arrived (any motion's; others are
ignored), lost (a call of the driver's to the machine failed) and tick (the time now).

The states: resetting -> (reset_wait ->) sending -> executing -> evaluating -> done, or
failed from any of them. One timeout rule: the whole motion has ``timeout_s`` (default
``motion_timeout_s``: 60 s + 20 x the program's duration) from start; a program not taken
is published again every resend_s, ``sends`` times at most; a slave silent for silent_s
while executing is gone; after SUCCEEDED the results get at least result_s. A limit is
reached at its instant (now >= limit). The graph client (synchronously) and the learning
supervisor's motion runner (from callbacks and its watchdog) both drive it.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from .states import ABORTED, EXECUTING, IDLE, SUCCEEDED

# Phases of the protocol.
RESETTING, RESET_WAIT, SENDING, EXECUTING_PHASE, EVALUATING, DONE, FAILED = (
    'resetting', 'reset_wait', 'sending', 'executing', 'evaluating', 'done', 'failed')
# Kinds of failure: the slave ended the motion otherwise than SUCCEEDED; a limit passed
# while the slave answered; the machine did not answer (no verdict on the motion).
ENDED, TIMEOUT, LOST = 'ended', 'timeout', 'lost'


def motion_timeout_s(duration_s: float) -> float:
    """Return the longest a motion may take, reset to results: 60 s + 20 x its duration."""
    # Generous: lock step on a loaded machine runs far slower than real time; the limit
    # catches a hang, not a slow machine.
    return 60.0 + 20.0 * duration_s


@dataclass(frozen=True)
class MotionTimes:
    resend_s: float = 1.0              # a program not taken yet is published again after this
    sends: int = 10                    # ... this many times in all; then the slave is gone
    silent_s: float | None = 5.0       # the slave reports every 0.5 s while executing
    result_s: float = 30.0             # after SUCCEEDED, for the record / indicators
    reset_retry_s: float = 5.0         # a refusal that may pass is asked again this long
    reset_retry_every_s: float = 0.25


# -- what to do next ----------------------------------------------------------------------------
@dataclass(frozen=True)
class SendReset:
    position_m: tuple | None           # None: ask again, the start position is set already


@dataclass(frozen=True)
class Publish:
    stamp_ns: int                      # where the program starts (the reset's answer)
    send: int                          # 1 the first time


@dataclass(frozen=True)
class Wait:
    until: float                       # tick by then at the latest (inf: only events)


@dataclass(frozen=True)
class Done:
    slave_state: dict
    record: object = None              # what record_arrived was given, when wanted
    indicators: dict | None = None


@dataclass(frozen=True)
class Failed:
    reason: str
    kind: str                          # ENDED, TIMEOUT or LOST
    cancel: bool = False               # the motion may still run: stop it
    slave_state: dict | None = None    # the slave's last state of the motion

    @property
    def lost(self) -> bool:
        return self.kind == LOST


class MotionProtocol:
    """
    One motion's way through the machine: reset, program, slave states, results.

    want_record / want_indicators: the results that must arrive after SUCCEEDED; timeout_s:
    None for motion_timeout_s(duration_s). slave, plant, monitor: names in the reasons.
    """

    def __init__(self, motion_id: str, duration_s: float, start_position_m=None, *,
                 reset: bool = True, want_record: bool = False, want_indicators: bool = False,
                 timeout_s: float | None = None, times: MotionTimes = MotionTimes(),
                 slave: str = 'the slave', plant: str = 'the plant',
                 monitor: str = 'the monitor'):
        self.motion_id = motion_id
        self.timeout_s = motion_timeout_s(duration_s) if timeout_s is None else timeout_s
        self.start_position_m = start_position_m
        self.reset = reset
        self.want_record = want_record
        self.want_indicators = want_indicators
        self.times = times
        self.names = {'slave': slave, 'plant': plant, 'monitor': monitor}
        self.phase: str | None = None
        self.deadline = math.inf
        self.slave_state: dict | None = None
        self.record = None
        self.indicators: dict | None = None
        self.sends = 0
        self.refusals = 0                  # resets refused so far
        self.end: Done | Failed | None = None
        self._stamp_ns = 0
        self._sent_at = self._heard_at = self._final_at = 0.0
        self._retry_at = self._retry_until = None

    @property
    def taken(self) -> bool:
        """Return whether the slave has reported the motion."""
        return self.slave_state is not None

    # -- events --------------------------------------------------------------------------------
    def start(self, now: float):
        self.deadline = now + self.timeout_s
        if self.reset:
            self.phase = RESETTING
            return SendReset(tuple(float(v) for v in self.start_position_m))
        # Stamp 0: the next sample, where the last motion left the machine.
        return self._publish(now, 0)

    def reset_answered(self, now: float, stamp_ns: int):
        if self.phase != RESETTING:
            return self.tick(now)
        return self._publish(now, stamp_ns)

    def reset_refused(self, now: float, reason: str, retry: bool = False):
        """
        Take the plant's refusal of the reset.

        retry: the driver judges the refusal may pass (the plant speaks for a slave just
        gone); asked again every reset_retry_every_s for reset_retry_s from the first.
        """
        if self.phase != RESETTING:
            return self.tick(now)
        self.refusals += 1
        if self._retry_until is None:
            self._retry_until = now + self.times.reset_retry_s
        if retry and now < self._retry_until:
            self.phase = RESET_WAIT
            self._retry_at = now + self.times.reset_retry_every_s
            return self._wait()
        return self._fail(f"{self.names['plant']} reset failed: {reason}", LOST)

    def lost(self, now: float, reason: str):
        """Fail: a call of the driver's to the machine failed (no answer, or unusable)."""
        if self.end is not None:
            return self.end
        return self._fail(reason, LOST)

    def slave_state_seen(self, now: float, state: dict):
        if self.end is not None or str(state.get('motion_id', '')) != self.motion_id \
                or self.phase not in (SENDING, EXECUTING_PHASE):
            return self._settle()
        self.slave_state, self._heard_at = state, now
        self.phase = EXECUTING_PHASE
        s = state.get('state')
        if s == SUCCEEDED:
            self.phase, self._final_at = EVALUATING, now
            return self._settle()
        if s in (EXECUTING, IDLE):
            return self._wait()
        reason = state.get('reason', '')
        slave = self.names['slave']
        return self._fail(f'{slave}: {reason}' if s == ABORTED
                          else f'{slave} ended it {s}: {reason}', ENDED)

    def record_arrived(self, now: float, motion_id: str, record):
        if self.want_record and self.end is None and motion_id == self.motion_id:
            self.record = record
        return self._settle()

    def indicators_arrived(self, now: float, motion_id: str, indicators: dict):
        if self.want_indicators and self.end is None and motion_id == self.motion_id:
            self.indicators = indicators
        return self._settle()

    def tick(self, now: float):
        """Answer what the time asks for: a reset again, a resend, a limit passed, or waiting."""
        if self.end is not None:
            return self.end
        settled = self._settle()
        if not isinstance(settled, Wait):
            return settled
        phase, names, t = self.phase, self.names, self.times
        if phase == RESET_WAIT and now >= self._retry_at:
            self.phase = RESETTING
            return SendReset(None)
        if now >= self._limit():
            if phase == EVALUATING:
                return self._fail(f'timed out waiting for {self._missing()}', TIMEOUT)
            if phase == EXECUTING_PHASE:
                return self._fail(f"timed out waiting for {names['slave']} to finish the "
                                  'motion', TIMEOUT, cancel=True)
            what = (f"{names['slave']} to take the program" if phase == SENDING
                    else f"{names['plant']} to reset")
            return self._fail(f'timed out waiting for {what}', LOST)
        if phase == SENDING and now >= self._sent_at + t.resend_s:
            if self.sends < t.sends:
                return self._send(now)
            return self._fail(f"timed out waiting for {names['slave']} to take the program",
                              LOST)
        if phase == EXECUTING_PHASE and t.silent_s is not None \
                and now >= self._heard_at + t.silent_s:
            return self._fail(f"no word from {names['slave']} for {now - self._heard_at:.1f} s "
                              'during the motion (it reports every 0.5 s while executing): '
                              'is it running?', LOST)
        return self._wait()

    # -- rules -----------------------------------------------------------------------------------
    def _limit(self) -> float:
        if self.phase == EVALUATING:
            return max(self.deadline, self._final_at + self.times.result_s)
        return self.deadline

    def _due(self) -> float:
        """Return when the time may next ask for something."""
        t, due = self.times, self._limit()
        if self.phase == RESET_WAIT:
            due = min(due, self._retry_at)
        elif self.phase == SENDING:
            due = min(due, self._sent_at + t.resend_s)
        elif self.phase == EXECUTING_PHASE and t.silent_s is not None:
            due = min(due, self._heard_at + t.silent_s)
        return due

    def _wait(self) -> Wait:
        return Wait(self._due())

    def _missing(self) -> str:
        missing = []
        if self.want_record and self.record is None:
            missing.append('the record')
        if self.want_indicators and self.indicators is None:
            missing.append(f"{self.names['monitor']} indicators")
        return ' and '.join(missing)

    def _settle(self):
        """Apply the end-of-motion rule: SUCCEEDED and every result wanted arrived."""
        if self.end is not None:
            return self.end
        if self.phase == EVALUATING and not self._missing():
            self.phase = DONE
            self.end = Done(self.slave_state, self.record, self.indicators)
            return self.end
        return self._wait()

    def _publish(self, now: float, stamp_ns: int) -> Publish:
        self.phase, self._stamp_ns = SENDING, int(stamp_ns)
        return self._send(now)

    def _send(self, now: float) -> Publish:
        # Resent until the slave reports the motion: a program sent before the slave has
        # discovered the publisher is lost; the slave ignores a repeat of a motion id it has.
        self.sends += 1
        self._sent_at = now
        return Publish(self._stamp_ns, self.sends)

    def _fail(self, reason: str, kind: str, cancel: bool = False) -> Failed:
        self.phase = FAILED
        self.end = Failed(reason, kind, cancel, self.slave_state)
        return self.end
