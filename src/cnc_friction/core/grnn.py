"""
GRNN (Specht 1991) used as the optimal pulse amplitude function.

Maps a reverse acceleration (m/s^2) to the optimal pulse amplitude (m/s) learned at the
accelerations of the fine learning stage (paper Section 4.3, whose equation was lost in the
text; reconstructed in docs/method-grnn.md):

    y(a) = sum_i y_i exp(-(u(a) - u_i)^2 / (2 s^2)) / sum_i exp(-(u(a) - u_i)^2 / (2 s^2))

with u the normalised input: log10(a) (or a) mapped affinely so the training range is [0, 1].
The smoothing s (sigma) is in those normalised units; None chooses it by leave-one-out cross
validation. Evaluation subtracts the largest exponent (log-sum-exp), so the nearest point always
has weight 1 and queries far from every point tend to the nearest point's value instead of 0/0.
"""
from __future__ import annotations

import bisect
import math
from typing import Any

import numpy as np

INPUT_SCALES = ('log', 'linear')

# Search bounds for the LOO choice of smoothing, in normalised input units: below ~1e-3 the
# GRNN is already a nearest-neighbour step for any practical point spacing; above ~1 it is
# nearly the mean of the training amplitudes.
SMOOTHING_BOUNDS = (1e-3, 1.0)
SMOOTHING_GRID_SIZE = 31

# With two points every LOO prediction is "the other point", so CV(s) = (y1 - y2)^2 for every s
# and carries no information. Fallback: the smallest smoothing that still blends smoothly, chosen
# so the GRNN reproduces both training amplitudes to 1 % of their difference. The points sit at
# u = 0 and 1, where y(0) - y1 = (y2 - y1) / (1 + exp(1 / (2 s^2))); 1 % gives s = 1/sqrt(2 ln 99).
TWO_POINT_SMOOTHING = 1.0 / math.sqrt(2.0 * math.log(99.0))

# Rows per block in the array path, so the (queries x points) kernel stays small.
_BLOCK_ELEMENTS = 1 << 16

_PARAMETER_KEYS = ('points_acceleration_m_s2', 'points_amplitude_m_s', 'smoothing', 'input_scale')


def _as_points(values: Any, name: str) -> np.ndarray:
    """Return a finite 1-D float array copy, or raise ValueError saying what is wrong."""
    try:
        arr = np.array(values, dtype=float)  # np.array copies: callers keep their own data
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a 1-D sequence of numbers ({exc})') from None
    if arr.ndim != 1:
        raise ValueError(f'{name} must be 1-D, got shape {arr.shape}')
    if arr.size == 0:
        raise ValueError(f'{name} needs at least 1 point')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains NaN or inf')
    return arr


def _query(acceleration_m_s2, scalar, array):
    """Answer a query of a function of the reverse acceleration: scalar(float), else array."""
    if isinstance(acceleration_m_s2, float):  # np.float64 is a float too
        return scalar(acceleration_m_s2)
    if np.ndim(acceleration_m_s2) == 0:
        return scalar(float(acceleration_m_s2))
    return array(np.asarray(acceleration_m_s2, dtype=float))


def _check_parameters(parameters: Any, keys: tuple, owner: str) -> None:
    """Refuse (ValueError) a from_parameters input that is no dict, or misses or adds keys."""
    if not isinstance(parameters, dict):
        raise ValueError(f'{owner} parameters must be a dict, got {type(parameters).__name__}')
    missing = [k for k in keys if k not in parameters]
    if missing:
        raise ValueError(f'{owner} parameters miss keys {missing}')
    unknown = sorted(str(k) for k in parameters if k not in keys)
    if unknown:
        raise ValueError(f'{owner} parameters have unknown keys {unknown}')


def _check_input_scale(input_scale: Any) -> str:
    if not isinstance(input_scale, str) or input_scale not in INPUT_SCALES:
        raise ValueError(f'input_scale must be one of {INPUT_SCALES}, got {input_scale!r}')
    return input_scale


def _check_smoothing(smoothing: Any) -> float:
    if isinstance(smoothing, bool) or not isinstance(smoothing, (int, float, np.floating,
                                                                 np.integer)):
        raise ValueError(f'smoothing must be a number or None, got {smoothing!r}')
    s = float(smoothing)
    if not math.isfinite(s) or s <= 0.0:
        raise ValueError(f'smoothing must be finite and > 0, got {s!r}')
    return s


def _validated_points(accelerations_m_s2, amplitudes_m_s, input_scale):
    a = _as_points(accelerations_m_s2, 'accelerations_m_s2')
    y = _as_points(amplitudes_m_s, 'amplitudes_m_s')
    if a.shape != y.shape:
        raise ValueError(f'accelerations_m_s2 has {a.size} points but amplitudes_m_s has '
                         f'{y.size}')
    if _check_input_scale(input_scale) == 'log' and np.any(a <= 0.0):
        raise ValueError("accelerations_m_s2 must be > 0 for input_scale='log'")
    return a, y


def _raw_inputs(a: np.ndarray, input_scale: str) -> np.ndarray:
    return np.log10(a) if input_scale == 'log' else a.copy()


def _normalise(raw: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Training inputs mapped to [0, 1]; returns (u, lo, span). span == 0: one distinct input."""
    lo = float(raw.min())
    span = float(raw.max()) - lo
    if span == 0.0:
        return np.zeros_like(raw), lo, 0.0
    return (raw - lo) / span, lo, span


def _loo_error_normalised(u: np.ndarray, y: np.ndarray, smoothing: float) -> float:
    """
    CV(s) = mean_i (y_i - y_{-i}(u_i))^2, all i at once with the kernel diagonal zeroed.

    Zeroing the diagonal is done in the exponent (-inf), then each row is shifted by its largest
    remaining exponent so the nearest other point has weight 1 (no 0/0 at tiny smoothing).
    """
    exponents = -np.square(u[:, None] - u[None, :]) / (2.0 * smoothing * smoothing)
    np.fill_diagonal(exponents, -np.inf)
    exponents -= exponents.max(axis=1, keepdims=True)
    weights = np.exp(exponents)
    predictions = (weights @ y) / weights.sum(axis=1)
    return float(np.mean(np.square(y - predictions)))


def _choose_smoothing_normalised(u: np.ndarray, y: np.ndarray,
                                 bounds: tuple[float, float], grid_size: int) -> float:
    # Two points: LOO is degenerate. One distinct input: the GRNN is a constant for any s.
    if u.size <= 2 or float(u.max() - u.min()) == 0.0:
        return TWO_POINT_SMOOTHING
    lo, hi = bounds
    log_grid = np.linspace(math.log(lo), math.log(hi), grid_size)
    cv = np.array([_loo_error_normalised(u, y, math.exp(t)) for t in log_grid])
    k = int(np.argmin(cv))  # first minimum: deterministic on ties
    best_log_s, best_cv = float(log_grid[k]), float(cv[k])
    # CV(log s) is not unimodal in general; the grid finds the basin, Brent refines inside it.
    left = float(log_grid[max(k - 1, 0)])
    right = float(log_grid[min(k + 1, grid_size - 1)])
    if right > left:
        from scipy.optimize import minimize_scalar  # lazy: nodes start 0.6 s sooner
        res = minimize_scalar(lambda t: _loo_error_normalised(u, y, math.exp(t)),
                              bounds=(left, right), method='bounded',
                              options={'xatol': 1e-4})
        if res.success and float(res.fun) < best_cv:
            best_log_s = float(res.x)
    return float(math.exp(best_log_s))


class GRNN:
    """
    The optimal pulse amplitude function: reverse acceleration (m/s^2) -> amplitude (m/s).

    Training points are copied; the instance is immutable. Queries outside the training range
    tend to the nearest end point's amplitude; on the log scale a query a <= 0 is the limit
    a -> 0+ (the amplitude at the smallest training acceleration). NaN queries raise ValueError.
    The output is always within [min amplitude, max amplitude] (a convex combination; the
    result is clamped to that interval so rounding cannot leave it).
    """

    __slots__ = ('_a', '_y', '_smoothing', '_input_scale', '_lo', '_span', '_u_sorted',
                 '_y_sorted', '_u_arr', '_y_min', '_y_max', '_left_limit', '_right_limit',
                 '_inv_two_s2', '_inv_span', '_log')

    def __init__(self, accelerations_m_s2, amplitudes_m_s, smoothing=None, input_scale='log'):
        a, y = _validated_points(accelerations_m_s2, amplitudes_m_s, input_scale)
        u, lo, span = _normalise(_raw_inputs(a, input_scale))
        if smoothing is None:
            s = _choose_smoothing_normalised(u, y, SMOOTHING_BOUNDS, SMOOTHING_GRID_SIZE)
        else:
            s = _check_smoothing(smoothing)
        a.flags.writeable = False
        y.flags.writeable = False
        self._a, self._y = a, y
        self._smoothing = s
        self._input_scale = input_scale
        self._log = input_scale == 'log'
        self._lo, self._span = lo, span
        self._inv_span = 1.0 / span if span > 0.0 else 0.0
        self._inv_two_s2 = 1.0 / (2.0 * s * s)
        # Sorted copies: a stable sort keeps duplicates deterministic; sorted u lets the scalar
        # path find the nearest point (the log-sum-exp shift) by bisection.
        order = np.argsort(u, kind='stable')
        self._u_arr = u[order]
        self._u_arr.flags.writeable = False
        self._u_sorted = tuple(float(v) for v in self._u_arr)
        self._y_sorted = tuple(float(v) for v in y[order])
        self._y_min, self._y_max = float(y.min()), float(y.max())
        # Far-away limits: only the nearest (end) input keeps weight; duplicates there average.
        # Clipped because a mean of equal values can round one ulp past them.
        self._left_limit = float(np.clip(np.mean(y[u == u.min()]), self._y_min, self._y_max))
        self._right_limit = float(np.clip(np.mean(y[u == u.max()]), self._y_min, self._y_max))

    # -- read-only views ------------------------------------------------------------------
    @property
    def points_acceleration_m_s2(self) -> np.ndarray:
        return self._a

    @property
    def points_amplitude_m_s(self) -> np.ndarray:
        return self._y

    @property
    def smoothing(self) -> float:
        return self._smoothing

    @property
    def input_scale(self) -> str:
        return self._input_scale

    def __len__(self) -> int:
        return int(self._a.size)

    def __repr__(self) -> str:
        return (f'GRNN(n_points={self._a.size}, smoothing={self._smoothing!r}, '
                f'input_scale={self._input_scale!r})')

    # -- evaluation -----------------------------------------------------------------------
    def __call__(self, acceleration_m_s2):
        """Optimal pulse amplitude (m/s): float for a scalar query, array (same shape) else."""
        return _query(acceleration_m_s2, self._scalar, self._array)

    def _scalar(self, a: float) -> float:
        # Plain Python: called once per axis reversal in the 1 kHz servo loop, where numpy's
        # per-call overhead would dominate for tens of points.
        if a != a:
            raise ValueError('reverse acceleration query is NaN')
        if self._span == 0.0:
            return self._left_limit
        if self._log:
            if a <= 0.0:
                return self._left_limit  # the limit a -> 0+
            x = math.log10(a) if a != math.inf else a
        else:
            x = a
        u = (x - self._lo) * self._inv_span
        # 2u must stay finite for the exponent below; beyond that only the end point counts.
        if u > 1e307:
            return self._right_limit
        if u < -1e307:
            return self._left_limit
        us = self._u_sorted
        k = bisect.bisect_left(us, u)
        if k == 0:
            nearest = us[0]
        elif k == len(us):
            nearest = us[-1]
        else:
            lo_u, hi_u = us[k - 1], us[k]
            nearest = lo_u if u - lo_u <= hi_u - u else hi_u
        # Exponent relative to the nearest point, (u-n)^2 - (u-u_i)^2 = (u_i-n)(2u-n-u_i):
        # the factored form cannot produce inf - inf for a huge u, and is 0 at the nearest.
        t = 2.0 * u - nearest
        c = self._inv_two_s2
        exp = math.exp
        num = 0.0
        den = 0.0
        for ui, yi in zip(us, self._y_sorted):
            w = exp((ui - nearest) * (t - ui) * c)
            num += w * yi
            den += w
        out = num / den  # den >= 1: the nearest point has weight exp(0)
        if out < self._y_min:
            return self._y_min
        if out > self._y_max:
            return self._y_max
        return out

    def _array(self, a: np.ndarray) -> np.ndarray:
        if np.any(np.isnan(a)):
            raise ValueError('reverse acceleration query contains NaN')
        flat = a.ravel()
        out = np.empty(flat.shape, dtype=float)
        if self._span == 0.0:
            out.fill(self._left_limit)
            return out.reshape(a.shape)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            if self._log:
                # a <= 0 maps to log10 = -inf: the limit a -> 0+.
                x = np.log10(np.where(flat > 0.0, flat, 0.0))
            else:
                x = flat
            u = (x - self._lo) * self._inv_span
        left = u < -1e307  # 2u must stay finite for the exponent; beyond, the end point counts
        right = u > 1e307
        inner = ~(left | right)
        out[left] = self._left_limit
        out[right] = self._right_limit
        u = u[inner]
        us = self._u_arr
        y = np.asarray(self._y_sorted)
        # Nearest training input per query (the log-sum-exp shift), from the sorted inputs.
        # span > 0 implies at least two sorted inputs, so k - 1 and k are both valid.
        k = np.clip(np.searchsorted(us, u), 1, us.size - 1)
        nearest = np.where((u - us[k - 1]) <= (us[k] - u), us[k - 1], us[k])
        result = np.empty(u.shape, dtype=float)
        rows = max(1, _BLOCK_ELEMENTS // us.size)
        with np.errstate(over='ignore'):
            for start in range(0, u.size, rows):
                stop = start + rows
                n_b = nearest[start:stop, None]
                t_b = 2.0 * u[start:stop, None] - n_b
                weights = np.exp((us[None, :] - n_b) * (t_b - us[None, :]) * self._inv_two_s2)
                result[start:stop] = (weights @ y) / weights.sum(axis=1)
        out[inner] = np.clip(result, self._y_min, self._y_max)
        return out.reshape(a.shape)

    # -- smoothing ------------------------------------------------------------------------
    def loo_error(self, smoothing: float) -> float:
        """
        Leave-one-out CV(s) = mean_i (y_i - y_{-i}(a_i))^2 (m^2/s^2) of these points at s.

        s is in normalised input units; the normalisation stays that of the full training set.
        """
        s = _check_smoothing(smoothing)
        if self._a.size < 2:
            raise ValueError('leave-one-out needs at least 2 points')
        u = (_raw_inputs(self._a, self._input_scale) - self._lo) * self._inv_span
        return _loo_error_normalised(u, self._y, s)

    @staticmethod
    def choose_smoothing(accelerations_m_s2, amplitudes_m_s, input_scale='log',
                         bounds=SMOOTHING_BOUNDS, grid_size=SMOOTHING_GRID_SIZE) -> float:
        """
        Smoothing (normalised units) minimising the LOO error over bounds.

        A log-spaced grid of grid_size values finds the basin of CV(log s); a bounded Brent
        search refines it between the grid neighbours of the best grid value. Two points (LOO
        degenerate) or a single distinct input return TWO_POINT_SMOOTHING.
        """
        a, y = _validated_points(accelerations_m_s2, amplitudes_m_s, input_scale)
        lo, hi = (float(bounds[0]), float(bounds[1]))
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise ValueError(f'bounds must satisfy 0 < lo < hi, got {bounds!r}')
        if int(grid_size) < 2:
            raise ValueError(f'grid_size must be >= 2, got {grid_size!r}')
        u, _, _ = _normalise(_raw_inputs(a, input_scale))
        return _choose_smoothing_normalised(u, y, (lo, hi), int(grid_size))

    # -- parameters -----------------------------------------------------------------------
    def to_parameters(self) -> dict:
        """Plain lists/floats/str, enough to rebuild the same function with from_parameters."""
        return {
            'points_acceleration_m_s2': [float(v) for v in self._a],
            'points_amplitude_m_s': [float(v) for v in self._y],
            'smoothing': float(self._smoothing),
            'input_scale': str(self._input_scale),
        }

    @classmethod
    def from_parameters(cls, parameters: dict) -> 'GRNN':
        """
        Rebuild from to_parameters() output; ValueError with the reason on bad input.

        smoothing may be None (choose by LOO again); unknown keys are refused so that a
        misspelt key in a parameter file is not silently ignored.
        """
        _check_parameters(parameters, _PARAMETER_KEYS, 'GRNN')
        smoothing = parameters['smoothing']
        if smoothing is not None:
            smoothing = _check_smoothing(smoothing)
        return cls(parameters['points_acceleration_m_s2'], parameters['points_amplitude_m_s'],
                   smoothing=smoothing, input_scale=parameters['input_scale'])
