"""
Motion programs: the interpolated position command, sampled at the servo period.

A :class:`MotionProgram` is what the interpolator of the open CNC hands to the servo loop:
position, velocity (feedforward) and acceleration (feedforward) per axis at t = k * Ts.
The generators build the paper's test motions analytically (no finite differences):

* :func:`circle` - the circular tests (R = 25 mm, F = 500..3000 mm/min; learning at R = 50 mm);
* :func:`s_curve` / :func:`paper_s_curve` - the S-shaped one-axis motions S1..S4 with a
  trapezoidal velocity profile;
* :func:`sinusoid` - the learning motion, one sinusoidal period per reverse acceleration;
* ``resampling.from_points`` - a sparse point list (a JointTrajectory) resampled at Ts.

Columns are in :data:`record.AXES` order (x, y). SI units throughout.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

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


# --------------------------------------------------------------------------- S-curve

# The paper's S-shaped motions (Section 4): acceleration, cruise velocity, distance.
PAPER_S_CURVES = {
    'S1': {'acceleration_mm_s2': 10.0, 'velocity_mm_s': 10.0, 'distance_mm': 30.0},
    'S2': {'acceleration_mm_s2': 20.0, 'velocity_mm_s': 20.0, 'distance_mm': 30.0},
    'S3': {'acceleration_mm_s2': 20.0, 'velocity_mm_s': 30.0, 'distance_mm': 50.0},
    'S4': {'acceleration_mm_s2': 30.0, 'velocity_mm_s': 30.0, 'distance_mm': 80.0},
}


def _evaluate_segments(t, segments):
    """
    Return samples of a piecewise-constant-acceleration motion.

    ``segments``: (start_s, position_m, velocity_m_s, acceleration_m_s2) in time order; the
    last segment lasts forever. A sample on a boundary belongs to the later segment.
    """
    starts = np.array([s[0] for s in segments])
    j = np.searchsorted(starts, t, side='right') - 1
    j = np.clip(j, 0, len(segments) - 1)
    p0 = np.array([s[1] for s in segments])[j]
    v0 = np.array([s[2] for s in segments])[j]
    a0 = np.array([s[3] for s in segments])[j]
    tau = np.maximum(t - starts[j], 0.0)
    return p0 + v0 * tau + 0.5 * a0 * tau ** 2, v0 + a0 * tau, a0.copy()


def s_curve(axis: str = 'x', *, acceleration_m_s2: float, velocity_m_s: float,
            distance_m: float, cycles: int = 1, dwell_s: float = 0.0, start_m=(0.0, 0.0),
            sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
            settle_s: float = 0.1) -> MotionProgram:
    """
    One-axis back-and-forth motion with a trapezoidal velocity profile (the paper's S1..S4).

    From rest: accelerate at a to v, cruise, decelerate to rest at start + d; after
    ``dwell_s`` return the same way; ``cycles`` such back-and-forth moves. With no dwell the
    axis reverses while decelerating/accelerating at a, so the reverse acceleration is a.
    If d is too short to reach v the profile is triangular with peak sqrt(a |d|).
    A negative d moves towards negative positions first. The other axis stands still.
    """
    if axis not in AXES:
        raise ValueError(f'unknown axis {axis!r}; expected one of {AXES}')
    a = _check_positive(acceleration_m_s2, 'acceleration_m_s2')
    v = _check_positive(velocity_m_s, 'velocity_m_s')
    if isinstance(distance_m, bool) or not math.isfinite(float(distance_m)) or distance_m == 0:
        raise ValueError(f'distance_m must be finite and non-zero, got {distance_m!r}')
    distance_m = float(distance_m)
    if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
        raise ValueError(f'cycles must be an integer >= 1, got {cycles!r}')
    cycles = int(cycles)
    dwell_s = _check_non_negative(dwell_s, 'dwell_s')
    settle_s = _check_non_negative(settle_s, 'settle_s')
    ts = _check_positive(sample_period_s, 'sample_period_s')
    start = _check_point(start_m, 'start_m')

    length_m = abs(distance_m)
    if v * v / a <= length_m:
        profile, peak_m_s = 'trapezoidal', v
        accel_s = v / a
        cruise_s = (length_m - v * v / a) / v
    else:
        profile, peak_m_s = 'triangular', math.sqrt(a * length_m)
        accel_s = peak_m_s / a
        cruise_s = 0.0
    leg_s = 2.0 * accel_s + cruise_s

    j = AXES.index(axis)
    q0 = float(start[j])
    sign_first = 1.0 if distance_m > 0 else -1.0
    segments = [(0.0, q0, 0.0, 0.0)]
    turnaround_times_s = []
    t_now = settle_s
    legs = 2 * cycles
    for leg in range(legs):
        sgn = sign_first if leg % 2 == 0 else -sign_first
        q_from = q0 if leg % 2 == 0 else q0 + distance_m
        q_to = q0 + distance_m if leg % 2 == 0 else q0
        ramp_m = 0.5 * a * accel_s ** 2
        segments.append((t_now, q_from, 0.0, sgn * a))
        if cruise_s > 0.0:
            segments.append((t_now + accel_s, q_from + sgn * ramp_m, sgn * peak_m_s, 0.0))
        segments.append((t_now + accel_s + cruise_s, q_to - sgn * ramp_m, sgn * peak_m_s,
                         -sgn * a))
        t_now += leg_s
        # Rest states snap to the exact target so repeated cycles do not drift.
        segments.append((t_now, q_to, 0.0, 0.0))
        if leg < legs - 1:
            turnaround_times_s.append(t_now + 0.5 * dwell_s)
            t_now += dwell_s
    motion_end_s = t_now
    # A zero-length dwell leaves a rest segment of zero duration; drop it so the sample at
    # the turnaround belongs to the next leg.
    segments = [s for i, s in enumerate(segments)
                if i == len(segments) - 1 or segments[i + 1][0] > s[0]]
    t = _sample_times_s(motion_end_s + settle_s, ts)
    q, dq, ddq = _evaluate_segments(t, segments)

    position = np.tile(start, (t.shape[0], 1))
    velocity = np.zeros_like(position)
    acceleration = np.zeros_like(position)
    position[:, j], velocity[:, j], acceleration[:, j] = q, dq, ddq
    metadata = {
        'motion': 's_curve',
        'axis': axis,
        'acceleration_m_s2': a,
        'velocity_m_s': v,
        'distance_m': distance_m,
        'cycles': cycles,
        'dwell_s': dwell_s,
        'settle_s': settle_s,
        'start_m': (float(start[0]), float(start[1])),
        'profile': profile,
        'peak_velocity_m_s': peak_m_s,
        'leg_s': leg_s,
        'reverse_acceleration_m_s2': a,
        'turnaround_times_s': turnaround_times_s,
        'motion_end_time_s': motion_end_s,
    }
    name = (f's_curve_{axis}_a{a * 1e3:g}mm_s2_v{v * 1e3:g}mm_s_d{distance_m * 1e3:g}mm')
    return MotionProgram(name, ts, t, position, velocity, acceleration, metadata)


def paper_s_curve(name: str, axis: str = 'x', **kwargs) -> MotionProgram:
    """Return the paper's S-shaped motion ``name`` (S1..S4) on ``axis``; kwargs go to s_curve."""
    if name not in PAPER_S_CURVES:
        raise ValueError(f'unknown S-curve {name!r}; expected one of {sorted(PAPER_S_CURVES)}')
    p = PAPER_S_CURVES[name]
    prog = s_curve(axis, acceleration_m_s2=p['acceleration_mm_s2'] * 1e-3,
                   velocity_m_s=p['velocity_mm_s'] * 1e-3,
                   distance_m=p['distance_mm'] * 1e-3, **kwargs)
    meta = dict(prog.metadata, paper_name=name)
    return MotionProgram(name, prog.sample_period_s, prog.time_s, prog.position_m,
                         prog.velocity_m_s, prog.acceleration_m_s2, meta)


# --------------------------------------------------------------------------- sinusoid

def _on_axes(start, axes, q, dq, ddq):
    """
    Return (position, velocity, acceleration) arrays: the 1-D motion q on the listed axes.

    The other axes stand at the start.
    """
    position = np.tile(start, (q.shape[0], 1))
    velocity = np.zeros_like(position)
    acceleration = np.zeros_like(position)
    for ax in axes:
        j = AXES.index(ax)
        position[:, j] += q
        velocity[:, j] = dq
        acceleration[:, j] = ddq
    return position, velocity, acceleration


def sinusoid(reverse_acceleration_m_s2: float, half_period_s: float = 0.6,
             axes=('x', 'y'), start_m=(0.0, 0.0), direction: int = +1, dwell_s: float = 0.1,
             sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S, periods: int = 1) -> MotionProgram:
    """
    Return the learning motion: one sinusoidal period per listed axis, one reversal at T_h.

    q(t) = q0 + direction * A (1 - cos(pi t / T_h)), 0 <= t <= 2 T_h, A = a T_h^2 / pi^2:
    starts and ends at rest at q0, and at t = T_h the axis reverses (direction +1: from
    positive to negative motion) with acceleration magnitude exactly a. It is one axis of a
    circle of radius A at omega = pi / T_h. Unlisted axes stand still. With ``periods`` > 1
    the motion repeats: every reversal after the first alternates direction and is smooth,
    so per-direction learning sees both directions in one motion.
    """
    a = _check_positive(reverse_acceleration_m_s2, 'reverse_acceleration_m_s2')
    half_s = _check_positive(half_period_s, 'half_period_s')
    dwell_s = _check_non_negative(dwell_s, 'dwell_s')
    ts = _check_positive(sample_period_s, 'sample_period_s')
    start = _check_point(start_m, 'start_m')
    axes = tuple(axes)
    if not axes or any(ax not in AXES for ax in axes) or len(set(axes)) != len(axes):
        raise ValueError(f'axes must be distinct names from {AXES}, got {axes!r}')
    if direction not in (1, -1):
        raise ValueError(f'direction must be +1 or -1, got {direction!r}')
    if isinstance(periods, bool) or int(periods) != periods or periods < 1:
        raise ValueError(f'periods must be an integer >= 1, got {periods!r}')
    span_s = 2.0 * half_s * int(periods)

    omega_rad_s = math.pi / half_s
    amplitude_m = a / omega_rad_s ** 2
    t = _sample_times_s(2.0 * dwell_s + span_s, ts)
    tau = t - dwell_s
    moving = (tau >= 0.0) & (tau <= span_s)
    phase = omega_rad_s * tau[moving]
    q = np.zeros_like(t)
    dq = np.zeros_like(t)
    ddq = np.zeros_like(t)
    # 2 sin^2(x/2) = 1 - cos(x), free of cancellation near the start and end.
    q[moving] = direction * 2.0 * amplitude_m * np.sin(0.5 * phase) ** 2
    dq[moving] = direction * amplitude_m * omega_rad_s * np.sin(phase)
    ddq[moving] = direction * a * np.cos(phase)

    position, velocity, acceleration = _on_axes(start, axes, q, dq, ddq)
    metadata = {
        'motion': 'sinusoid',
        'reverse_acceleration_m_s2': a,
        'half_period_s': half_s,
        'amplitude_m': amplitude_m,
        'angular_velocity_rad_s': omega_rad_s,
        'peak_velocity_m_s': amplitude_m * omega_rad_s,
        'axes': axes,
        'start_m': (float(start[0]), float(start[1])),
        'direction': int(direction),
        'dwell_s': dwell_s,
        'reversal_time_s': dwell_s + half_s,
        # (time, new direction) of every reversal: at T_h, 2 T_h, ... within the motion.
        'reversal_times_s': [(dwell_s + j * half_s, -int(direction) if j % 2 else int(direction))
                             for j in range(1, 2 * int(periods))],
        'periods': int(periods),
        'motion_end_time_s': dwell_s + span_s,
    }
    name = f'sinusoid_a{a * 1e3:g}mm_s2_Th{half_s:g}s'
    return MotionProgram(name, ts, t, position, velocity, acceleration, metadata)


def reversal_motion(reverse_acceleration_m_s2: float, approach_s: float = 0.25,
                    axes=('x', 'y'), start_m=(0.0, 0.0), reversals: int = 1,
                    dwell_s: float = 0.05,
                    sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S) -> MotionProgram:
    """
    Return the short learning motion: reversals under a constant reverse acceleration.

    Near an axis reversal a circle of radius R at angular velocity omega moves with the
    constant acceleration R omega^2 (to cos(omega t)); the paper learns on R = 50 mm circles,
    whose reversals at the learned accelerations take seconds to reach. This motion keeps
    only what the friction sees: from rest it accelerates at +a for the approach time t1,
    then the acceleration -a (then +a, ...) holds for 2 t1 across each reversal, and it comes
    to rest after the last one at its start point. Velocity profile for one reversal:
    0 -> a t1 -> -a t1 -> 0; reversal at 2 t1 with new direction -1, the next into +1.
    """
    a = _check_positive(reverse_acceleration_m_s2, 'reverse_acceleration_m_s2')
    t1 = _check_positive(approach_s, 'approach_s')
    dwell_s = _check_non_negative(dwell_s, 'dwell_s')
    ts = _check_positive(sample_period_s, 'sample_period_s')
    start = _check_point(start_m, 'start_m')
    axes = tuple(axes)
    if not axes or any(ax not in AXES for ax in axes) or len(set(axes)) != len(axes):
        raise ValueError(f'axes must be distinct names from {AXES}, got {axes!r}')
    if isinstance(reversals, bool) or int(reversals) != reversals or reversals < 1 \
            or reversals % 2 == 0:
        # An odd count brings the axis back to its start, so trials do not walk the table.
        raise ValueError(f'reversals must be an odd integer >= 1, got {reversals!r}')
    n = int(reversals)
    # Segments of constant acceleration: +a for t1, then n of 2 t1 alternating, then the
    # last t1 that brings the axis to rest (sign opposite to the last long segment).
    accel = [a] + [(-a if j % 2 == 0 else a) for j in range(n)] + [a]
    durations = [t1] + [2.0 * t1] * n + [t1]
    segments = [(0.0, 0.0, 0.0, 0.0)]
    t0, p0, v0 = dwell_s, 0.0, 0.0
    for acc, d in zip(accel, durations):
        segments.append((t0, p0, v0, acc))
        p0, v0, t0 = p0 + v0 * d + 0.5 * acc * d * d, v0 + acc * d, t0 + d
    # At rest at the start again (p0 = 0 up to rounding); hold exactly there.
    segments.append((t0, 0.0, 0.0, 0.0))
    t = _sample_times_s(t0 + dwell_s, ts)
    q, dq, ddq = _evaluate_segments(t, segments)
    position, velocity, acceleration = _on_axes(start, axes, q, dq, ddq)
    metadata = {
        'motion': 'reversal',
        'reverse_acceleration_m_s2': a,
        'approach_s': t1,
        'axes': axes,
        'start_m': (float(start[0]), float(start[1])),
        'dwell_s': dwell_s,
        'peak_velocity_m_s': a * t1,
        'reversal_times_s': [(dwell_s + (2 * j + 2) * t1, -1 if j % 2 == 0 else 1)
                             for j in range(n)],
        'motion_end_time_s': t0,
    }
    name = f'reversal_a{a * 1e3:g}mm_s2'
    return MotionProgram(name, ts, t, position, velocity, acceleration, metadata)
