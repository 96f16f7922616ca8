"""
One-axis motions: the paper's S-shaped motions and the learning motions.

* :func:`s_curve` / :func:`paper_s_curve` - the S-shaped one-axis motions S1..S4 with a
  trapezoidal velocity profile (:data:`PAPER_S_CURVES`);
* :func:`sinusoid` - the learning motion, one sinusoidal period per reverse acceleration;
* :func:`reversal_motion` - the short learning motion, reversals under a constant reverse
  acceleration.

All are importable from trajectory as well. SI units throughout.
"""
from __future__ import annotations

import math

import numpy as np

from .program import (_check_non_negative, _check_point, _check_positive, _sample_times_s,
                      DEFAULT_SAMPLE_PERIOD_S, MotionProgram)
from .record import AXES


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


def _check_axes(axes) -> tuple:
    """Return ``axes`` as a tuple of distinct axis names, or refuse them."""
    axes = tuple(axes)
    if not axes or any(ax not in AXES for ax in axes) or len(set(axes)) != len(axes):
        raise ValueError(f'axes must be distinct names from {AXES}, got {axes!r}')
    return axes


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
    axes = _check_axes(axes)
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
    axes = _check_axes(axes)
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
