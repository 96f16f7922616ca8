"""
Motion programs: the interpolated position command, sampled at the servo period.

A :class:`MotionProgram` is what the interpolator of the open CNC hands to the servo loop:
position, velocity (feedforward) and acceleration (feedforward) per axis at t = k * Ts.
The generators build the paper's test motions analytically (no finite differences):

* :func:`circle` - the circular tests (R = 25 mm, F = 500..3000 mm/min; learning at R = 50 mm),
  defined here;
* :func:`s_curve` / :func:`paper_s_curve` - the S-shaped one-axis motions S1..S4 with a
  trapezoidal velocity profile (in axis_motions);
* :func:`sinusoid` / :func:`reversal_motion` - the learning motions (in axis_motions);
* ``resampling.from_points`` - a sparse point list (a JointTrajectory) resampled at Ts.

The program type, the unit conversions and the argument checks are in program. Every name
is importable from here. Columns are in :data:`record.AXES` order (x, y). SI units
throughout.
"""
from __future__ import annotations

import math

import numpy as np

# The program type and the one-axis motions live in modules of their own; they are imported
# here so that core.trajectory stays the one place to import any motion from.
from .axis_motions import (paper_s_curve, PAPER_S_CURVES, reversal_motion,  # noqa: F401
                           s_curve, sinusoid)
from .program import (_check_non_negative, _check_point, _check_positive,  # noqa: F401
                      _sample_times_s, _time_tolerance_s, AxisSamples,
                      DEFAULT_SAMPLE_PERIOD_S, m_s_to_mm_min, mm_min_to_m_s, MotionProgram)


# --------------------------------------------------------------------------- circle

def _sine_squared_ramp(tau_s, peak_m_s2: float, ramp_s: float):
    """
    Arc length, speed and tangential acceleration of a rest-to-feed ramp.

    Acceleration A sin^2(pi tau / T): zero at both ends, so the jerk stays finite
    (jerk-limited) and the speed reaches A T / 2 with zero acceleration.
    """
    w = 2.0 * math.pi / ramp_s
    half_one_minus_cos = np.sin(0.5 * w * tau_s) ** 2   # (1 - cos(w tau)) / 2, no cancellation
    accel = peak_m_s2 * half_one_minus_cos
    speed = peak_m_s2 * (0.5 * tau_s - np.sin(w * tau_s) / (2.0 * w))
    arc = peak_m_s2 * (0.25 * tau_s ** 2 - half_one_minus_cos / w ** 2)
    return arc, speed, accel


def circle(radius_m: float, feed_m_s: float, center_m=(0.0, 0.0), ccw: bool = True,
           start_angle_rad: float = -math.pi / 4, revolutions: float = 1.0,
           tangential_acceleration_m_s2: float = 0.5, dwell_s: float = 0.1,
           sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S) -> MotionProgram:
    """
    Circular interpolation x = cx + R cos(theta), y = cy + R sin(theta).

    The path speed ramps from rest to the feed F and back to rest with a sine-squared
    tangential acceleration of peak ``tangential_acceleration_m_s2`` (ramp time 2 F / A);
    at the feed theta' = omega = F / R. A dwell at rest precedes and follows the arc so the
    servo settles. Reversals of X (theta = m pi) and Y (theta = pi/2 + m pi) that fall in
    the constant-feed part have the reverse acceleration F^2 / R.
    """
    radius_m = _check_positive(radius_m, 'radius_m')
    feed_m_s = _check_positive(feed_m_s, 'feed_m_s')
    revolutions = _check_positive(revolutions, 'revolutions')
    peak_m_s2 = _check_positive(tangential_acceleration_m_s2, 'tangential_acceleration_m_s2')
    dwell_s = _check_non_negative(dwell_s, 'dwell_s')
    ts = _check_positive(sample_period_s, 'sample_period_s')
    center = _check_point(center_m, 'center_m')
    if not math.isfinite(start_angle_rad):
        raise ValueError(f'start_angle_rad must be finite, got {start_angle_rad!r}')
    sense = 1.0 if ccw else -1.0

    ramp_s = 2.0 * feed_m_s / peak_m_s2
    ramp_arc_m = 0.5 * feed_m_s * ramp_s
    arc_total_m = 2.0 * math.pi * radius_m * revolutions
    cruise_s = (arc_total_m - 2.0 * ramp_arc_m) / feed_m_s
    if cruise_s < 0.0:
        raise ValueError(f'arc of {arc_total_m:.6g} m is shorter than the two speed ramps '
                         f'({2 * ramp_arc_m:.6g} m); raise tangential_acceleration_m_s2 or '
                         'revolutions, or lower the feed')
    t_ramp_up_s = dwell_s
    t_cruise_s = t_ramp_up_s + ramp_s
    t_ramp_down_s = t_cruise_s + cruise_s
    t_rest_s = t_ramp_down_s + ramp_s
    t = _sample_times_s(t_rest_s + dwell_s, ts)

    arc = np.zeros_like(t)
    speed = np.zeros_like(t)
    accel = np.zeros_like(t)
    up = (t >= t_ramp_up_s) & (t < t_cruise_s)
    cruise = (t >= t_cruise_s) & (t < t_ramp_down_s)
    down = (t >= t_ramp_down_s) & (t < t_rest_s)
    rest = t >= t_rest_s
    arc[up], speed[up], accel[up] = _sine_squared_ramp(t[up] - t_ramp_up_s, peak_m_s2, ramp_s)
    arc[cruise] = ramp_arc_m + feed_m_s * (t[cruise] - t_cruise_s)
    speed[cruise] = feed_m_s
    tau = t[down] - t_ramp_down_s
    a_up, v_up, acc_up = _sine_squared_ramp(tau, peak_m_s2, ramp_s)
    arc[down] = ramp_arc_m + feed_m_s * cruise_s + feed_m_s * tau - a_up
    speed[down] = feed_m_s - v_up
    accel[down] = -acc_up
    arc[rest] = arc_total_m

    theta = start_angle_rad + sense * arc / radius_m
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    centripetal = speed ** 2 / radius_m
    # Chain rule with theta' = sense * speed / R, theta'' = sense * accel / R.
    position = np.column_stack((center[0] + radius_m * cos_t, center[1] + radius_m * sin_t))
    velocity = np.column_stack((-sense * speed * sin_t, sense * speed * cos_t))
    acceleration = np.column_stack((-centripetal * cos_t - sense * accel * sin_t,
                                    -centripetal * sin_t + sense * accel * cos_t))

    def ramp_time_for_arc_s(s_m: float) -> float:
        from scipy.optimize import brentq  # lazy: nodes start 0.6 s sooner
        return brentq(lambda x: float(_sine_squared_ramp(np.float64(x), peak_m_s2, ramp_s)[0])
                      - s_m, 0.0, ramp_s, xtol=1e-15)

    def time_at_arc_s(s_m: float) -> float:
        if s_m <= ramp_arc_m:
            return t_ramp_up_s + ramp_time_for_arc_s(s_m)
        if s_m <= ramp_arc_m + feed_m_s * cruise_s:
            return t_cruise_s + (s_m - ramp_arc_m) / feed_m_s
        # The ramp-down is the mirror image of the ramp-up.
        return t_rest_s - ramp_time_for_arc_s(arc_total_m - s_m)

    # Expected reversals: interior crossings of theta = m pi / 2 (X at m even, Y at m odd).
    expected = []
    theta_end = start_angle_rad + sense * arc_total_m / radius_m
    lo, hi = sorted((start_angle_rad, theta_end))
    for m in range(math.floor(lo / (math.pi / 2)) - 1, math.ceil(hi / (math.pi / 2)) + 2):
        angle = m * math.pi / 2
        if not (lo < angle < hi):
            continue
        s_m = abs(angle - start_angle_rad) * radius_m
        after = angle + sense * 1e-6
        if m % 2 == 0:
            axis, direction = 'x', int(np.sign(-sense * math.sin(after)))
        else:
            axis, direction = 'y', int(np.sign(sense * math.cos(after)))
        t_rev = time_at_arc_s(s_m)
        expected.append({'axis': axis, 'angle_rad': angle, 'time_s': t_rev,
                         'direction': direction,
                         'at_feed': bool(t_cruise_s <= t_rev <= t_ramp_down_s)})
    expected.sort(key=lambda r: r['time_s'])

    metadata = {
        'motion': 'circle',
        'radius_m': radius_m,
        'feed_m_s': feed_m_s,
        'feed_mm_min': m_s_to_mm_min(feed_m_s),
        'center_m': (float(center[0]), float(center[1])),
        'ccw': bool(ccw),
        'start_angle_rad': float(start_angle_rad),
        'revolutions': revolutions,
        'angular_velocity_rad_s': feed_m_s / radius_m,
        'reverse_acceleration_m_s2': feed_m_s ** 2 / radius_m,
        'tangential_acceleration_m_s2': peak_m_s2,
        'ramp_s': ramp_s,
        'dwell_s': dwell_s,
        'feed_start_time_s': t_cruise_s,
        'feed_end_time_s': t_ramp_down_s,
        'motion_end_time_s': t_rest_s,
        'expected_reversals': expected,
    }
    name = f'circle_R{radius_m * 1e3:g}mm_F{m_s_to_mm_min(feed_m_s):g}mm_min'
    return MotionProgram(name, ts, t, position, velocity, acceleration, metadata)
