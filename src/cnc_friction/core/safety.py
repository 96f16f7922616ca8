"""
Fail-safe servo: fault rules, their latch, and the stop that follows a fault.

* :class:`FaultMonitor` - pure rules fed one servo sample at a time; the first fault
  latches (first-out) until :meth:`FaultMonitor.reset`, which is refused while a cause
  still holds.
* :class:`ControlledStop` - the stop category 1 of machine tools (IEC 60204-1): braking
  under control to standstill at a set deceleration, a short hold, then power removed
  (amplifiers off, currents 0).

Faults whose cause leaves the loop without a usable feedback (non-finite or stale feedback)
cannot be stopped under control: they take stop category 0, amplifiers off at once.
The servo loop (servo.py) calls these; the slave controller node measures staleness and
exposes e-stop and reset. Rules and numbers: docs/safety.md. SI units.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Sequence

import numpy as np

from .params import param
from .record import AXES

FOLLOWING_ERROR = 'following_error'
CURRENT_SATURATION = 'current_saturation'
FEEDBACK_NOT_FINITE = 'feedback_not_finite'
STALE_FEEDBACK = 'stale_feedback'
EMERGENCY_STOP = 'emergency_stop'
FAULT_CODES = (FOLLOWING_ERROR, CURRENT_SATURATION, FEEDBACK_NOT_FINITE, STALE_FEEDBACK,
               EMERGENCY_STOP)

# Without trustworthy feedback a position loop cannot brake the axis: power off at once.
CATEGORY_0_CODES = frozenset((FEEDBACK_NOT_FINITE, STALE_FEEDBACK))

_NONE_BAD = (False,) * len(AXES)


@dataclass
class SafetyParams:
    following_error_limit_m: float = param(
        1.0e-3, 'largest |position command - grating scale| per axis; far above a friction '
        'glitch (tens of um), well below a crash', 1.0e-6, 0.1)
    current_saturation_limit_s: float = param(
        0.05, 'a current command at its limit for longer than this is a fault', 0.0, 10.0)
    feedback_stale_periods: int = param(
        5, 'feedback older than this many servo periods is a fault (the node measures '
        'the age)', 1, 10000)
    stop_deceleration_m_s2: float = param(
        2.0, 'deceleration of the controlled stop (the fastest axis; the others in '
        'proportion, so all stop together)', 1.0e-3, 100.0)
    stop_hold_s: float = param(
        0.05, 'time at standstill with amplifiers on after the controlled stop, before '
        'they switch off', 0.0, 10.0)


@dataclass(frozen=True)
class Fault:
    code: str                  # one of FAULT_CODES
    reason: str
    sample_index: int | None   # servo sample at which it was detected / takes effect
    axis: str | None           # "x", "y", or None when it concerns the machine

    @property
    def stop_category(self) -> int:
        """0: amplifiers off at once; 1: controlled stop, then off."""
        return 0 if self.code in CATEGORY_0_CODES else 1


def _periods(duration_s: float, sample_period_s: float) -> int:
    """Whole servo periods in ``duration_s``; the 1e-9 absorbs 0.05 / 0.001 = 49.999..."""
    return int(math.floor(duration_s / sample_period_s + 1e-9))


class FaultMonitor:
    """
    The fault rules of both axes; pure: state only from what it is fed.

    Per sample the servo calls :meth:`check_feedback` before it computes the currents (a bad
    sample must not produce currents) and :meth:`check_current` after; :meth:`update` does
    both. Every call returns the latched fault or None. Conditions are evaluated on every
    call, latched or not, so :meth:`reset` knows whether the cause persists.
    """

    def __init__(self, params: SafetyParams, sample_period_s: float):
        self.params = params
        self.ts = float(sample_period_s)
        self.fe_limit = float(params.following_error_limit_m)
        # Saturated samples tolerated in a row: each holds its current for one period.
        self.saturation_samples = _periods(params.current_saturation_limit_s, self.ts)
        self.stale_limit = int(params.feedback_stale_periods)
        self._fault: Fault | None = None
        # The fault the last check found in its own sample, latched or not: the servo uses
        # it to see a stop that fails while another fault is latched.
        self.sample_fault: Fault | None = None
        self.history: list[Fault] = []   # every fault seen, first-out first
        self._saturated_run = [0] * len(AXES)
        self._any_run = False
        self._feedback_bad = False
        self._following_bad = _NONE_BAD
        self._stale_periods = 0

    @property
    def fault(self) -> Fault | None:
        return self._fault

    def _raise(self, fault: Fault) -> Fault | None:
        """
        Latch ``fault`` unless one is latched already (the first cause is the one to see).

        Later ones go to the history once per code.
        """
        if self._fault is None:
            self._fault = fault
            self.history.append(fault)
        elif all(f.code != fault.code for f in self.history):
            self.history.append(fault)
        return self._fault

    # -- per-sample rules ---------------------------------------------------------------------
    def check_feedback(self, k: int, position_command_m: Sequence[float] | None,
                       position_feedback_m: Sequence[float],
                       velocity_feedback_m_s: Sequence[float]) -> Fault | None:
        """
        Finite feedback, then |command - feedback| <= limit per axis, at sample ``k``.

        ``position_command_m`` None: no command (amplifiers off), no following error.
        """
        px, py = position_feedback_m
        vx, vy = velocity_feedback_m_s
        if position_command_m is None:
            return self.check_feedback_xy(k, None, None, px, vx, py, vy)
        cx, cy = position_command_m
        return self.check_feedback_xy(k, cx, cy, px, vx, py, vy)

    def check_feedback_xy(self, k: int, cx: float | None, cy: float | None, px: float,
                          vx: float, py: float, vy: float) -> Fault | None:
        """:meth:`check_feedback` on scalars: the servo's per-sample call."""
        s = px + vx + py + vy
        # s - s == 0 only when every term is finite (NaN and inf propagate); an overflow of
        # huge finite values just takes the exact path below.
        if s - s == 0.0 and cx is not None:
            lim = self.fe_limit
            ex, ey = cx - px, cy - py
            if -lim <= ex <= lim and -lim <= ey <= lim:
                self._feedback_bad = False
                self._following_bad = _NONE_BAD
                self.sample_fault = None
                return self._fault
        return self._check_feedback_exact(k, None if cx is None else (cx, cy), (px, py),
                                          (vx, vy))

    def _check_feedback_exact(self, k, command, position, velocity) -> Fault | None:
        for j, axis in enumerate(AXES):
            p, v = position[j], velocity[j]
            if not (math.isfinite(p) and math.isfinite(v)):
                self._feedback_bad = True
                self._following_bad = _NONE_BAD
                self.sample_fault = Fault(FEEDBACK_NOT_FINITE, f'{axis} feedback not finite '
                                          f'(position {p}, velocity {v})', k, axis)
                return self._raise(self.sample_fault)
        self._feedback_bad = False
        if command is None:
            self._following_bad = _NONE_BAD
            self.sample_fault = None
            return self._fault
        fault = None
        limit = self.fe_limit
        bad_axes = []
        for j, axis in enumerate(AXES):
            e = command[j] - position[j]
            bad = not (-limit <= e <= limit)
            bad_axes.append(bad)
            if bad and fault is None:
                fault = Fault(FOLLOWING_ERROR, f'{axis} following error {e * 1e3:.6g} mm exceeds '
                              f'{limit * 1e3:g} mm', k, axis)
        self._following_bad = tuple(bad_axes)
        self.sample_fault = fault
        if fault is not None:
            return self._raise(fault)
        return self._fault

    def check_current(self, k: int, current_A: Sequence[float],
                      current_limit_A: Sequence[float]) -> Fault | None:
        """
        Check for a current at its limit for more than ``current_saturation_limit_s``.

        The fault latches at the first saturated sample past the limit.
        """
        ix, iy = current_A
        lx, ly = current_limit_A
        return self.check_current_xy(k, ix, iy, lx, ly)

    def check_current_xy(self, k: int, ix: float, iy: float, lx: float, ly: float
                         ) -> Fault | None:
        """:meth:`check_current` on scalars: the servo's per-sample call."""
        if -lx < ix < lx and -ly < iy < ly and not self._any_run:
            self.sample_fault = None
            return self._fault
        fault = None
        runs = self._saturated_run
        for j, (axis, i, lim) in enumerate(zip(AXES, (ix, iy), (lx, ly))):
            if i >= lim or i <= -lim:
                run = runs[j] + 1
                runs[j] = run
                if run > self.saturation_samples and fault is None:
                    fault = Fault(CURRENT_SATURATION,
                                  f'{axis} current at its limit {lim:g} A for {run} samples '
                                  f'({run * self.ts:.6g} s > '
                                  f'{self.params.current_saturation_limit_s:g} s)', k, axis)
            else:
                runs[j] = 0
        self._any_run = any(runs)
        self.sample_fault = fault
        if fault is not None:
            return self._raise(fault)
        return self._fault

    def update(self, k: int, position_command_m, position_feedback_m, velocity_feedback_m_s,
               current_A, current_limit_A) -> Fault | None:
        """Both checks for one sample (the servo calls them apart, around the controller)."""
        self.check_feedback(k, position_command_m, position_feedback_m, velocity_feedback_m_s)
        return self.check_current(k, current_A, current_limit_A)

    # -- events from outside the sample stream --------------------------------------------
    def report_stale_feedback(self, periods: int, k: int | None = None) -> Fault | None:
        """
        Take the node's report of how many servo periods old the newest feedback is.

        The node reports every period (0 = fresh); more than ``feedback_stale_periods`` is a fault.
        """
        self._stale_periods = int(periods)
        if periods > self.stale_limit:
            self.sample_fault = Fault(STALE_FEEDBACK, f'no new feedback for {periods} servo '
                                      f'periods (limit {self.stale_limit})', k, None)
            return self._raise(self.sample_fault)
        self.sample_fault = None
        return self._fault

    def emergency_stop(self, reason: str, k: int | None = None) -> Fault:
        return self._raise(Fault(EMERGENCY_STOP, f'emergency stop: {reason}', k, None))

    def clear_current_runs(self) -> None:
        """Amplifiers off: no current, so no saturation in progress."""
        self._saturated_run = [0] * len(AXES)
        self._any_run = False

    # -- reset ----------------------------------------------------------------------------------
    def active_conditions(self) -> list[str]:
        """Return the fault causes that hold now (from the last samples fed)."""
        out = []
        if self._feedback_bad:
            out.append('feedback still not finite')
        if self._stale_periods > self.stale_limit:
            out.append(f'feedback still stale ({self._stale_periods} periods)')
        for j, axis in enumerate(AXES):
            if self._following_bad[j]:
                out.append(f'{axis} following error still above the limit')
            if self._saturated_run[j] > self.saturation_samples:
                out.append(f'{axis} current still at its limit')
        return out

    def reset(self) -> str | None:
        """Clear the latch; the reason it was refused, or None when cleared (or none)."""
        if self._fault is None:
            return None
        holding = self.active_conditions()
        if holding:
            return f'reset refused ({self._fault.code} latched): ' + '; '.join(holding)
        self._fault = None
        self.history = []
        return None


# ------------------------------------------------------------------------- controlled stop

class StopSample(NamedTuple):
    position_m: tuple        # (x, y)
    velocity_m_s: tuple
    acceleration_m_s2: tuple
    amplifiers_enabled: bool


class ControlledStop:
    """
    Stop category 1: decelerate to standstill, hold, then amplifiers off.

    From the state (position, velocity per axis) at time 0 the axes brake along the line
    they move on (the tangent of the path), all reaching standstill together at
    T = max|v0| / d; the fastest axis decelerates at d = ``stop_deceleration_m_s2``, the
    others at |v0_i| / T <= d. Exact kinematics, sampled at t_j = (j + offset) Ts:

        v_i(t) = v0_i - a_i t,   p_i(t) = p0_i + v0_i t - a_i t^2 / 2   for t < T,

    then p_i(T) held with v = 0 for ``stop_hold_s`` (ceil to whole periods) with the
    amplifiers on, then amplifiers off. ``offset`` 1 when the state is the last executed
    command (the first stop sample is one period later), 0 when it is measured at the
    first stop sample.
    """

    def __init__(self, position_m, velocity_m_s, params: SafetyParams, sample_period_s: float,
                 offset: int = 1):
        self.ts = float(sample_period_s)
        self.p0 = tuple(float(p) for p in position_m)
        self.v0 = tuple(float(v) for v in velocity_m_s)
        self.deceleration_m_s2 = float(params.stop_deceleration_m_s2)
        self.offset = int(offset)
        vmax = max(abs(v) for v in self.v0)
        self.stop_time_s = vmax / self.deceleration_m_s2
        T = self.stop_time_s
        self.a = tuple((v / T if T > 0.0 else 0.0) for v in self.v0)   # signed, per axis
        self.stop_position_m = tuple(p + 0.5 * v * T for p, v in zip(self.p0, self.v0))
        # First sample at standstill: the first t_j >= T.
        self.standstill_index = max(0, math.ceil(T / self.ts - self.offset - 1e-9))
        hold = math.ceil(params.stop_hold_s / self.ts - 1e-9)
        # Samples with amplifiers on; sample len(self) is the first one with them off.
        self.off_index = self.standstill_index + max(0, hold)

    def __len__(self) -> int:
        return self.off_index

    def sample(self, j: int) -> StopSample:
        """Command for stop sample ``j`` (0 = the first servo sample of the stop)."""
        if j >= self.standstill_index:
            zero = (0.0,) * len(self.p0)
            return StopSample(self.stop_position_m, zero, zero, j < self.off_index)
        t = (j + self.offset) * self.ts
        pos = tuple(p + v * t - 0.5 * a * t * t for p, v, a in zip(self.p0, self.v0, self.a))
        vel = tuple(v - a * t for v, a in zip(self.v0, self.a))
        acc = tuple(-a for a in self.a)
        return StopSample(pos, vel, acc, True)

    def __iter__(self):
        """Yield the stop sample by sample, the first amplifiers-off sample included."""
        for j in range(self.off_index + 1):
            yield self.sample(j)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (position (N, 2), velocity, acceleration, amplifiers_enabled (N,)) of the stop.

        The first off sample is included; for inspection and plots.
        """
        samples = list(self)
        return (np.array([s.position_m for s in samples]),
                np.array([s.velocity_m_s for s in samples]),
                np.array([s.acceleration_m_s2 for s in samples]),
                np.array([s.amplifiers_enabled for s in samples]))
