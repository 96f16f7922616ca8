"""
The motion program type and what its generators share.

:class:`MotionProgram` (the interpolated command sampled at the servo period), the unit
conversions of the feed rate, the argument checks and the exact sample grid used by the
generators in trajectory, axis_motions and resampling. Columns are in :data:`record.AXES`
order (x, y). SI units throughout.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np

from .record import AXES

DEFAULT_SAMPLE_PERIOD_S = 1e-3


def _time_tolerance_s(sample_period_s: float) -> float:
    # Times from a JointTrajectory are integer nanoseconds, so a grid time can be off by
    # half a nanosecond after conversion; 1 ns (or 1e-6 Ts if larger) absorbs that.
    return max(1e-9, 1e-6 * sample_period_s)


# --------------------------------------------------------------------------- units

def mm_min_to_m_s(feed_mm_min: float) -> float:
    """Feed rate in mm/min (CNC convention) to m/s."""
    return feed_mm_min / 60000.0


def m_s_to_mm_min(velocity_m_s: float) -> float:
    """Velocity in m/s to a feed rate in mm/min."""
    return velocity_m_s * 60000.0


# --------------------------------------------------------------------------- program

class AxisSamples(NamedTuple):
    """One axis of a program (read-only views into the program's arrays)."""

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray


def _frozen_array(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name}: not a numeric array ({exc})') from None
    arr.setflags(write=False)  # the program is immutable; a copy protects the caller's array
    return arr


@dataclass(frozen=True, eq=False)
class MotionProgram:
    """
    A motion sampled at the servo period: sample k is the command for t = time_s[k].

    eq=False: programs compare by identity (element-wise array equality is not a bool).
    Arrays are copied on construction and made read-only.
    """

    name: str
    sample_period_s: float
    time_s: np.ndarray              # (N,)
    position_m: np.ndarray          # (N, 2), columns in AXES order
    velocity_m_s: np.ndarray        # (N, 2)
    acceleration_m_s2: np.ndarray   # (N, 2)
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise ValueError(f'name must be a str, got {type(self.name).__name__}')
        ts = self.sample_period_s
        if isinstance(ts, bool) or not isinstance(ts, (int, float, np.floating)) \
                or not math.isfinite(ts) or ts <= 0.0:
            raise ValueError(f'sample_period_s must be a finite number > 0, got {ts!r}')
        object.__setattr__(self, 'sample_period_s', float(ts))
        t = _frozen_array(self.time_s, 'time_s')
        if t.ndim != 1:
            raise ValueError(f'time_s must be 1-D, got shape {t.shape}')
        n = t.shape[0]
        if n < 2:
            raise ValueError(f'a program needs at least 2 samples, got {n}')
        object.__setattr__(self, 'time_s', t)
        for name in ('position_m', 'velocity_m_s', 'acceleration_m_s2'):
            arr = _frozen_array(getattr(self, name), name)
            if arr.shape != (n, len(AXES)):
                raise ValueError(f'{name} must have shape ({n}, {len(AXES)}), got {arr.shape}')
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{name} contains non-finite values')
            object.__setattr__(self, name, arr)
        if not np.all(np.isfinite(t)):
            raise ValueError('time_s contains non-finite values')
        if not np.all(np.diff(t) > 0.0):
            raise ValueError('time_s must be strictly increasing')
        grid_error_s = np.max(np.abs(t - t[0] - np.arange(n) * self.sample_period_s))
        if grid_error_s > _time_tolerance_s(self.sample_period_s):
            raise ValueError(f'time_s is not uniform at sample_period_s = {self.sample_period_s} s'
                             f' (largest deviation from the grid {grid_error_s:.3g} s)')
        if not isinstance(self.metadata, dict):
            raise ValueError('metadata must be a dict')

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def start_position_m(self) -> np.ndarray:
        return self.position_m[0].copy()

    def axis(self, name: str) -> AxisSamples:
        """Position, velocity and acceleration columns of axis ``name`` ("x" or "y")."""
        if name not in AXES:
            raise ValueError(f'unknown axis {name!r}; expected one of {AXES}')
        j = AXES.index(name)
        return AxisSamples(self.position_m[:, j], self.velocity_m_s[:, j],
                           self.acceleration_m_s2[:, j])


# --------------------------------------------------------------------------- checks

def _check_positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return value


def _check_non_negative(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
    return value


def _check_point(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (len(AXES),) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be {len(AXES)} finite numbers (x, y), got {value!r}')
    return arr


def _sample_times_s(duration_s: float, sample_period_s: float) -> np.ndarray:
    # Integer multiples of Ts (not cumulative sums) so the grid is exact; the last sample is
    # the first one at or after the end of the motion, the motion being at rest from there on.
    n_steps = max(1, math.ceil(duration_s / sample_period_s - 1e-9))
    return np.arange(n_steps + 1) * sample_period_s
