"""
A sparse point list (a JointTrajectory's points) resampled at the servo period.

:func:`from_points` takes the points as they are when they already sit on every servo
sample, and otherwise interpolates: quintic Hermite (positions, velocities and
accelerations given), cubic Hermite (positions and velocities) or a C2 cubic spline through
the positions with zero end velocities. The result is a :class:`trajectory.MotionProgram`
like the generators' (docs/method-trajectory.md).
"""
from __future__ import annotations

import numpy as np

# The program type, its argument check, sample grid and time tolerance: one definition each,
# in program.
from .program import (_check_positive, _sample_times_s, _time_tolerance_s,
                      DEFAULT_SAMPLE_PERIOD_S, MotionProgram)
from .record import AXES


def _points_array(value, name: str, m: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name}: not a numeric array') from None
    if arr.shape != (m, len(AXES)):
        raise ValueError(f'{name} must have shape ({m}, {len(AXES)}), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains non-finite values')
    return arr


def _hermite_quintic(s, h, p0, v0, a0, p1, v1, a1):
    """Quintic Hermite on s in [0, 1] over an interval of length h: p, p', p''."""
    dp = p1 - p0
    c0, c1, c2 = p0, v0 * h, 0.5 * a0 * h * h
    c3 = 10.0 * dp - (6.0 * v0 + 4.0 * v1) * h - (1.5 * a0 - 0.5 * a1) * h * h
    c4 = -15.0 * dp + (8.0 * v0 + 7.0 * v1) * h + (1.5 * a0 - a1) * h * h
    c5 = 6.0 * dp - 3.0 * (v0 + v1) * h - 0.5 * (a0 - a1) * h * h
    p = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    dp_ds = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
    d2p_ds2 = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
    return p, dp_ds / h, d2p_ds2 / (h * h)


def _hermite_cubic(s, h, p0, v0, p1, v1):
    """Cubic Hermite on s in [0, 1] over an interval of length h: p, p', p''."""
    dp = p1 - p0
    c0, c1 = p0, v0 * h
    c2 = 3.0 * dp - (2.0 * v0 + v1) * h
    c3 = -2.0 * dp + (v0 + v1) * h
    p = c0 + s * (c1 + s * (c2 + s * c3))
    dp_ds = c1 + s * (2.0 * c2 + s * 3.0 * c3)
    d2p_ds2 = 2.0 * c2 + s * 6.0 * c3
    return p, dp_ds / h, d2p_ds2 / (h * h)


def _central_differences(position_m: np.ndarray, ts: float):
    n = position_m.shape[0]
    velocity = np.gradient(position_m, ts, axis=0, edge_order=2 if n >= 3 else 1)
    acceleration = np.zeros_like(position_m)
    if n >= 3:
        acceleration[1:-1] = (position_m[2:] - 2.0 * position_m[1:-1] + position_m[:-2]) / ts ** 2
        if n >= 4:   # second-order one-sided ends
            acceleration[0] = (2 * position_m[0] - 5 * position_m[1] + 4 * position_m[2]
                               - position_m[3]) / ts ** 2
            acceleration[-1] = (2 * position_m[-1] - 5 * position_m[-2] + 4 * position_m[-3]
                                - position_m[-4]) / ts ** 2
        else:
            acceleration[0] = acceleration[-1] = acceleration[1]
    return velocity, acceleration


def from_points(time_s, positions_m, velocities_m_s=None, accelerations_m_s2=None,
                sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
                name: str = 'program') -> MotionProgram:
    """
    Resample a sparse point list (JointTrajectory style) at the servo period.

    ``time_s`` (M,) from the start (first time 0, strictly increasing), ``positions_m``
    (M, 2), optional ``velocities_m_s`` and ``accelerations_m_s2`` (M, 2), columns x, y.

    * points already at every servo sample (t_i = i Ts): taken as they are, bit for bit
      (times too); missing velocities/accelerations by central differences of position;
    * otherwise quintic Hermite (p, v, a given), cubic Hermite (p, v), or a C2 cubic spline
      through the positions with zero end velocities (programs start and end at rest).

    Samples that coincide with a point take the point's values exactly. The last sample is
    the first servo instant at or after the last point; past the last point the
    interpolant is held at its end value.
    """
    ts = _check_positive(sample_period_s, 'sample_period_s')
    try:
        t_pts = np.asarray(time_s, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('time_s: not a numeric array') from None
    if t_pts.ndim != 1:
        raise ValueError(f'time_s must be 1-D, got shape {t_pts.shape}')
    m = t_pts.shape[0]
    if m == 0:
        raise ValueError('no points')
    if m < 2:
        raise ValueError('need at least 2 points')
    if not np.all(np.isfinite(t_pts)):
        raise ValueError('time_s contains non-finite values')
    if t_pts[0] != 0.0:
        raise ValueError(f'the first point must be at time 0, got {t_pts[0]!r} s')
    if not np.all(np.diff(t_pts) > 0.0):
        raise ValueError('time_s must be strictly increasing')
    pos = _points_array(positions_m, 'positions_m', m)
    vel = None if velocities_m_s is None else _points_array(velocities_m_s, 'velocities_m_s', m)
    acc = None if accelerations_m_s2 is None else _points_array(
        accelerations_m_s2, 'accelerations_m_s2', m)
    if acc is not None and vel is None:
        raise ValueError('accelerations_m_s2 given without velocities_m_s')
    interpolation = ('quintic_hermite' if acc is not None else
                     'cubic_hermite' if vel is not None else 'cubic_spline')

    tol_s = _time_tolerance_s(ts)
    if np.max(np.abs(t_pts - np.arange(m) * ts)) <= tol_s:
        # Already the servo grid: nothing to interpolate, so nothing may change.
        if vel is None or acc is None:
            vel_fd, acc_fd = _central_differences(pos, ts)
            vel = vel_fd if vel is None else vel
            acc = acc_fd if acc is None else acc
        meta = {'source': 'points', 'interpolation': 'servo_grid', 'point_count': m}
        return MotionProgram(name, ts, t_pts, pos, vel, acc, meta)

    t = _sample_times_s(float(t_pts[-1]), ts)
    t_eval = np.minimum(t, t_pts[-1])
    if interpolation == 'cubic_spline':
        from scipy.interpolate import CubicSpline  # lazy: nodes start 0.6 s sooner
        spline = CubicSpline(t_pts, pos, axis=0, bc_type='clamped')
        position, velocity, acceleration = spline(t_eval), spline(t_eval, 1), spline(t_eval, 2)
    else:
        i = np.clip(np.searchsorted(t_pts, t_eval, side='right') - 1, 0, m - 2)
        h = (t_pts[i + 1] - t_pts[i])[:, None]
        s = ((t_eval - t_pts[i])[:, None]) / h
        if interpolation == 'quintic_hermite':
            position, velocity, acceleration = _hermite_quintic(
                s, h, pos[i], vel[i], acc[i], pos[i + 1], vel[i + 1], acc[i + 1])
        else:
            position, velocity, acceleration = _hermite_cubic(
                s, h, pos[i], vel[i], pos[i + 1], vel[i + 1])
    # Samples on a point take the point's own values (no rounding through the polynomial).
    k = np.rint(t_pts / ts).astype(int)
    on_grid = (np.abs(t_pts - k * ts) <= tol_s) & (k < t.shape[0])
    position[k[on_grid]] = pos[on_grid]
    if vel is not None:
        velocity[k[on_grid]] = vel[on_grid]
    if acc is not None:
        acceleration[k[on_grid]] = acc[on_grid]
    meta = {'source': 'points', 'interpolation': interpolation, 'point_count': m}
    return MotionProgram(name, ts, t, position, velocity, acceleration, meta)
