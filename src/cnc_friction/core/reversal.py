"""
Reversal detection and the reverse acceleration, from the position command alone.

The paper detects a reversal from the sign change of the difference of consecutive position
commands, dP(k) = P(k) - P(k-1): the compensation pulse starts at the sample k where
dP(k) * dP(k-1) < 0. Generalised here so that a dwell (dP = 0) between the two motions
still counts: the sign of dP(k) is compared with the last non-zero sign.

The reverse acceleration is read from the same command, so it works on any path:

* smooth reversal: a_rev = |P(k) - 2 P(k-1) + P(k-2)| / Ts^2. On a circle this is the
  centripetal acceleration R omega^2 (to a relative error below (omega Ts)^2), on a motion
  with constant acceleration a across the reversal it is exactly a.
* after a dwell (the axis stood still for at least ``min_dwell_steps`` samples): the second
  difference no longer sees the acceleration of the new motion. If the new motion starts
  from rest at the sample t(k-1) with constant acceleration a, P(k) - P(k-1) = a Ts^2 / 2,
  so the second difference (whose P(k-1) - P(k-2) is 0) reads a / 2: an underestimate by
  exactly half. If the motion starts a time tau later (0 <= tau < Ts) it reads
  a (1 - tau/Ts)^2 / 2. The detector therefore uses, at the detection sample,
      a_rev = 2 |P(k) - P(k-1)| / Ts^2        (exact for tau = 0, reads a (1 - tau/Ts)^2),
  and, one sample later if the motion continues, the value exact for any tau:
      a_rev = 2 (sqrt|P(k+1) - P_r| - sqrt|P(k) - P_r|)^2 / Ts^2,  P_r = P(k-1) (rest),
  since sqrt(2 |P(k+j) - P_r| / a) = j Ts - tau for j = 1, 2.

``ReversalDetector.update`` runs in the 1 kHz servo loop: plain Python floats, no numpy.
"""
from __future__ import annotations

import math

from .record import AXES, Reversal


class ReversalDetector:
    """
    Online reversal detector for one axis, fed one position command per servo sample.

    After ``update`` returns a non-zero direction, ``direction``, ``index`` and
    ``reverse_acceleration_m_s2`` describe that reversal, and ``after_dwell`` tells whether a
    dwell preceded it. For a reversal after a dwell the estimate is refined at the next
    sample (``refined`` becomes True, ``reverse_acceleration_m_s2`` is overwritten).
    """

    __slots__ = ('sample_period_s', 'deadband_m', 'min_dwell_steps', '_inv_ts2', '_k',
                 '_p1', '_p2', '_sign', '_zero_steps', '_pending', '_rest_m',
                 'direction', 'index', 'reverse_acceleration_m_s2', 'after_dwell', 'refined')

    def __init__(self, sample_period_s: float, deadband_m: float = 1e-12,
                 min_dwell_steps: int = 2):
        ts = float(sample_period_s)
        if not math.isfinite(ts) or ts <= 0.0:
            raise ValueError(f'sample_period_s must be finite and > 0, got {sample_period_s!r}')
        db = float(deadband_m)
        if not math.isfinite(db) or db < 0.0:
            raise ValueError(f'deadband_m must be finite and >= 0, got {deadband_m!r}')
        if isinstance(min_dwell_steps, bool) or int(min_dwell_steps) != min_dwell_steps \
                or min_dwell_steps < 1:
            raise ValueError(f'min_dwell_steps must be an integer >= 1, got {min_dwell_steps!r}')
        self.sample_period_s = ts
        self.deadband_m = db
        # One zero step can be a smooth reversal whose apex lies mid-sample (its dP falls in
        # the deadband); two consecutive zero steps cannot, so 2 is the default for a dwell.
        self.min_dwell_steps = int(min_dwell_steps)
        self._inv_ts2 = 1.0 / (ts * ts)
        self.reset()

    def reset(self, position_m: float | None = None) -> None:
        """Forget the history. With ``position_m`` the axis is taken to be at rest there."""
        self._k = -1
        self._p1 = None if position_m is None else float(position_m)
        self._p2 = None
        self._sign = 0          # last non-zero sign of dP; 0 until the first motion
        self._zero_steps = 0    # consecutive dP within the deadband just before this sample
        self._pending = False   # a reversal after a dwell awaits its two-step estimate
        self._rest_m = 0.0
        self.direction = 0
        self.index = -1
        self.reverse_acceleration_m_s2 = 0.0
        self.after_dwell = False
        self.refined = False

    @property
    def last_direction(self) -> int:
        """Return the sign of the last non-zero command difference (0 before any motion)."""
        return self._sign

    def update(self, position_command_m: float) -> int:
        """Feed P(k); return the new direction (+1/-1) if the axis reverses at k, else 0."""
        p = float(position_command_m)
        k = self._k + 1
        self._k = k
        p1 = self._p1
        if p1 is None:
            self._p1 = p
            return 0
        d = p - p1
        db = self.deadband_m
        s = 1 if d > db else (-1 if d < -db else 0)
        if self._pending:
            self._pending = False
            if s == self.direction:
                root = math.sqrt(abs(p - self._rest_m)) - math.sqrt(abs(p1 - self._rest_m))
                self.reverse_acceleration_m_s2 = 2.0 * root * root * self._inv_ts2
                self.refined = True
        out = 0
        if s != 0:
            last = self._sign
            if last != 0 and s != last:
                out = s
                self.direction = s
                self.index = k
                self.refined = False
                if self._zero_steps >= self.min_dwell_steps:
                    self.reverse_acceleration_m_s2 = 2.0 * abs(d) * self._inv_ts2
                    self.after_dwell = True
                    self._pending = True
                    self._rest_m = p1
                else:
                    # Differences first: the large common offset cancels before rounding.
                    self.reverse_acceleration_m_s2 = abs(d - (p1 - self._p2)) * self._inv_ts2
                    self.after_dwell = False
            self._sign = s
            self._zero_steps = 0
        else:
            self._zero_steps += 1
        self._p2 = p1
        self._p1 = p
        return out


def find_reversals(program, deadband_m: float = 1e-12, refine_after_dwell: bool = False,
                   min_dwell_steps: int = 2) -> list:
    """
    All reversals of a MotionProgram, per axis with the online detector, in time order.

    By default each Reversal carries the estimate the online loop has at the detection
    sample (what sizes the pulse); ``refine_after_dwell`` takes the two-step estimate for
    reversals that follow a dwell instead.
    """
    ts = program.sample_period_s
    found = []
    for j, axis in enumerate(AXES):
        det = ReversalDetector(ts, deadband_m, min_dwell_steps)
        column = program.position_m[:, j].tolist()
        last = None
        for k, p in enumerate(column):
            if det.update(p):
                if last is not None:
                    found.append(last)
                last = (axis, det.index, det.direction, det.reverse_acceleration_m_s2,
                        det.after_dwell)
            elif refine_after_dwell and last is not None and det.refined and k == last[1] + 1:
                last = last[:3] + (det.reverse_acceleration_m_s2, last[4])
        if last is not None:
            found.append(last)
    found.sort(key=lambda r: (r[1], AXES.index(r[0])))
    return [Reversal(axis=a, index=i, time_s=float(program.time_s[i]), direction=d,
                     reverse_acceleration_m_s2=acc) for a, i, d, acc, _ in found]
