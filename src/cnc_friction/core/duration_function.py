"""
The optimal pulse duration function (paper Section 3; its equation was lost in the text).

Pulse duration learning yields one optimal pulse duration at each of a few reverse
accelerations (the paper uses four: a_min, a_1, a_2, a_max). The reconstruction used here
(docs/method-grnn.md): piecewise linear in the reverse acceleration through those points,
held constant (clamped) outside [a_min, a_max], because nothing was learned there and a pulse
duration must stay positive and bounded.
"""
from __future__ import annotations

import bisect

import numpy as np

# One validator for the learned points, the queries and the parameters of both functions.
from .grnn import _as_points, _check_parameters, _query

_PARAMETER_KEYS = ('points_acceleration_m_s2', 'points_duration_s')


class DurationFunction:
    """
    Optimal pulse duration (s) as a function of the reverse acceleration (m/s^2).

    Immutable; the points are copied. A single point gives a constant. NaN queries raise
    ValueError; +-inf clamp to the end durations like any other query outside the points.
    """

    __slots__ = ('_a', '_t', '_a_list', '_t_list')

    def __init__(self, accelerations_m_s2, durations_s):
        a = _as_points(accelerations_m_s2, 'accelerations_m_s2')
        t = _as_points(durations_s, 'durations_s')
        if a.shape != t.shape:
            raise ValueError(f'accelerations_m_s2 has {a.size} points but durations_s has '
                             f'{t.size}')
        if np.any(np.diff(a) <= 0.0):
            raise ValueError('accelerations_m_s2 must be strictly increasing')
        if np.any(t <= 0.0):
            raise ValueError('durations_s must be > 0')
        a.flags.writeable = False
        t.flags.writeable = False
        self._a, self._t = a, t
        # Plain-Python copies for the scalar path (once per reversal in the servo loop).
        self._a_list = tuple(float(v) for v in a)
        self._t_list = tuple(float(v) for v in t)

    @property
    def points_acceleration_m_s2(self) -> np.ndarray:
        return self._a

    @property
    def points_duration_s(self) -> np.ndarray:
        return self._t

    def __len__(self) -> int:
        return int(self._a.size)

    def __repr__(self) -> str:
        return f'DurationFunction(n_points={self._a.size})'

    def __call__(self, acceleration_m_s2):
        """Optimal pulse duration (s): float for a scalar query, array (same shape) else."""
        return _query(acceleration_m_s2, self._scalar, self._array)

    def _scalar(self, a: float) -> float:
        if a != a:
            raise ValueError('reverse acceleration query is NaN')
        xs = self._a_list
        ts = self._t_list
        if a <= xs[0]:
            return ts[0]
        if a >= xs[-1]:
            return ts[-1]
        k = bisect.bisect_right(xs, a) - 1  # xs[k] <= a < xs[k + 1]
        # Interpolate by the fraction along the segment (in [0, 1]); a precomputed slope
        # could overflow for very close points.
        fraction = (a - xs[k]) / (xs[k + 1] - xs[k])
        return ts[k] + (ts[k + 1] - ts[k]) * fraction

    def _array(self, a: np.ndarray) -> np.ndarray:
        if np.any(np.isnan(a)):
            raise ValueError('reverse acceleration query contains NaN')
        xs, ts = self._a, self._t
        # Clamp first: outside the points the duration is held at the end values.
        clamped = np.clip(a, xs[0], xs[-1])
        if xs.size == 1:
            return np.full(a.shape, ts[0])
        k = np.clip(np.searchsorted(xs, clamped, side='right') - 1, 0, xs.size - 2)
        fraction = (clamped - xs[k]) / (xs[k + 1] - xs[k])
        inside = ts[k] + (ts[k + 1] - ts[k]) * fraction
        return np.where(clamped >= xs[-1], ts[-1], inside)  # exact end value, as the scalar

    def to_parameters(self) -> dict:
        return {
            'points_acceleration_m_s2': [float(v) for v in self._a],
            'points_duration_s': [float(v) for v in self._t],
        }

    @classmethod
    def from_parameters(cls, parameters: dict) -> 'DurationFunction':
        """Rebuild from to_parameters() output; ValueError with the reason on bad input."""
        _check_parameters(parameters, _PARAMETER_KEYS, 'DurationFunction')
        return cls(parameters['points_acceleration_m_s2'], parameters['points_duration_s'])
