"""
Refusing motions the machine must not run, before they reach the servo loop.

Two checks, both returning a list of reasons (empty = acceptable) and never raising on bad
data, so a node can answer a refusal instead of crashing:

* :func:`validate_points` - the raw content of a JointTrajectory, before
  :func:`resampling.from_points` interpolates it (names, lengths, NaN/inf, times);
* :func:`validate_program` - an interpolated :class:`MotionProgram` against the machine's
  :class:`MotionLimits` (stroke, velocity, acceleration, start point, rest at both ends).

Pure Python and numpy; SI units. The rules are written in docs/safety.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .params import param
from .plant import WorktableParams
from .record import AXES
from .trajectory import MotionProgram

_PLANT_DEFAULTS = WorktableParams()

# A 1 kHz servo logs ~16 floats per sample; ten minutes is ~10^7 values, far beyond any
# test motion of the paper (seconds) and still within memory.
DEFAULT_MAX_DURATION_S = 600.0


@dataclass
class AxisStroke:
    stroke_min_m: float = param(-0.15, 'negative end of the travel a program may command',
                                -10.0, 0.0)
    stroke_max_m: float = param(0.15, 'positive end of the travel a program may command',
                                0.0, 10.0)


def _default_stroke(axis: str) -> AxisStroke:
    ap = _PLANT_DEFAULTS.axis(axis)
    return AxisStroke(ap.stroke_min_m, ap.stroke_max_m)


@dataclass
class MotionLimits:
    """What a program may command; build it from the plant with :meth:`from_worktable`."""

    x: AxisStroke = field(default_factory=lambda: _default_stroke('x'))
    y: AxisStroke = field(default_factory=lambda: _default_stroke('y'))
    max_velocity_m_s: float = param(0.5, 'largest commanded axis velocity (0.5 m/s = '
                                    '30 m/min)', 1.0e-6, 10.0)
    max_acceleration_m_s2: float = param(5.0, 'largest commanded axis acceleration',
                                         1.0e-6, 1000.0)
    start_tolerance_m: float = param(1.0e-5, "largest distance per axis between a program's "
                                     'first point and where the machine is', 0.0, 1.0)
    max_duration_s: float = param(DEFAULT_MAX_DURATION_S, 'longest program accepted (the '
                                  'servo record grows with it)', 0.0, 86400.0)

    def axis(self, name: str) -> AxisStroke:
        return self.x if name == 'x' else self.y

    @classmethod
    def from_worktable(cls, plant: WorktableParams, **kwargs) -> 'MotionLimits':
        """
        Return limits whose stroke is the plant's ``stroke_min_m``/``stroke_max_m`` per axis.

        ``kwargs`` set the other fields.
        """
        strokes = {a: AxisStroke(float(plant.axis(a).stroke_min_m),
                                 float(plant.axis(a).stroke_max_m)) for a in AXES}
        return cls(**strokes, **kwargs)


# ------------------------------------------------------------------------------ helpers

def _first_non_finite(arr: np.ndarray) -> tuple[int, int] | None:
    """(sample, axis column) of the first non-finite entry of a (N,) or (N, 2) array."""
    bad = ~np.isfinite(arr)
    if not bad.any():
        return None
    idx = np.argwhere(bad)[0]
    return int(idx[0]), (int(idx[1]) if arr.ndim == 2 else -1)


def _locate_non_finite(program) -> str:
    """Where the first non-finite value of each array is; only to make a refusal readable."""
    parts = []
    for name in ('time_s', 'position_m', 'velocity_m_s', 'acceleration_m_s2'):
        try:
            arr = np.asarray(getattr(program, name), dtype=float)
        except (TypeError, ValueError, AttributeError):
            continue
        loc = _first_non_finite(arr)
        if loc is not None:
            where = f'sample {loc[0]}' + (f', axis {AXES[loc[1]]}' if loc[1] >= 0 else '')
            parts.append(f'{name} at {where}')
    return ('; first non-finite value: ' + ', '.join(parts)) if parts else ''


def _structure_reason(program) -> str | None:
    """
    Re-run MotionProgram's own construction checks on the program's arrays.

    A MotionProgram is checked when built, but its arrays can be swapped or unlocked
    afterwards and a duck-typed object is never checked: rebuilding one is the single
    source of the shape, finiteness and uniform-time rules.
    """
    try:
        MotionProgram(program.name, program.sample_period_s, program.time_s,
                      program.position_m, program.velocity_m_s, program.acceleration_m_s2)
    except AttributeError as exc:
        return f'not a motion program ({exc})'
    except (TypeError, ValueError) as exc:
        text = str(exc)
        if 'non-finite' in text:
            text += _locate_non_finite(program)
        return f'malformed program: {text}'
    return None


def _column_peak(arr: np.ndarray, j: int) -> tuple[float, int]:
    col = np.abs(arr[:, j])
    i = int(np.argmax(col))
    return float(col[i]), i


# ------------------------------------------------------------------------------ programs

def validate_program(program: MotionProgram, limits: MotionLimits,
                     start_position_m=None, start_tolerance_m: float | None = None,
                     sample_period_s: float | None = None) -> list[str]:
    """
    Reasons to refuse ``program`` on this machine; empty when it may run.

    ``start_position_m`` (x, y): where the machine is; None skips the start check.
    ``start_tolerance_m``: None takes ``limits.start_tolerance_m``.
    ``sample_period_s``: the servo period; None skips that check.
    """
    try:
        return _validate_program(program, limits, start_position_m, start_tolerance_m,
                                 sample_period_s)
    except Exception as exc:   # noqa: BLE001 - a check that fails refuses: fail safe
        return [f'program could not be checked: {type(exc).__name__}: {exc}']


def _validate_program(program, limits, start_position_m, start_tolerance_m,
                      sample_period_s) -> list[str]:
    reason = _structure_reason(program)
    if reason:
        # The limit checks below are meaningless on malformed arrays.
        return [reason]
    reasons = []
    ts = float(program.sample_period_s)
    t = np.asarray(program.time_s, dtype=float)
    pos = np.asarray(program.position_m, dtype=float)
    vel = np.asarray(program.velocity_m_s, dtype=float)
    acc = np.asarray(program.acceleration_m_s2, dtype=float)

    if sample_period_s is not None and abs(ts - float(sample_period_s)) > 1e-12:
        reasons.append(f'program sampled at {ts} s, the servo period is {sample_period_s} s')
    duration = float(t[-1] - t[0])
    if duration > limits.max_duration_s:
        reasons.append(f'program lasts {duration:.6g} s, longer than {limits.max_duration_s} s')

    vmax, amax = limits.max_velocity_m_s, limits.max_acceleration_m_s2
    # Rounding allowance of a difference quotient of positions of magnitude |p|.
    p_scale = float(np.max(np.abs(pos)))
    eps = np.finfo(float).eps
    v_tol = 1e-9 * vmax + 4.0 * eps * p_scale / ts
    a_tol = 1e-9 * amax + 8.0 * eps * p_scale / ts ** 2
    rest_tol = amax * ts   # from rest, one servo period reaches at most a_max Ts
    for j, axis in enumerate(AXES):
        lim = limits.axis(axis)
        lo, hi = float(pos[:, j].min()), float(pos[:, j].max())
        if lo < lim.stroke_min_m or hi > lim.stroke_max_m:
            reasons.append(f'{axis} leaves the stroke [{lim.stroke_min_m}, {lim.stroke_max_m}] m'
                           f' (program spans [{lo:.9g}, {hi:.9g}] m)')
        peak, i = _column_peak(vel, j)
        if peak > vmax * (1.0 + 1e-9):
            reasons.append(f'{axis} velocity command {peak:.6g} m/s at sample {i} exceeds '
                           f'{vmax} m/s')
        peak, i = _column_peak(acc, j)
        if peak > amax * (1.0 + 1e-9):
            reasons.append(f'{axis} acceleration command {peak:.6g} m/s^2 at sample {i} '
                           f'exceeds {amax} m/s^2')
        # The position column is what the position loop follows, whatever the feedforward
        # columns say: a jump in it is a velocity (and acceleration) the axis cannot make.
        dp = np.diff(pos[:, j])
        if dp.size:
            i = int(np.argmax(np.abs(dp)))
            v_implied = abs(float(dp[i])) / ts
            if v_implied > vmax + v_tol:
                reasons.append(f'{axis} position steps by {dp[i]:.6g} m between samples {i} and '
                               f'{i + 1}: {v_implied:.6g} m/s exceeds {vmax} m/s')
        if dp.size >= 2:
            d2 = np.diff(dp)
            i = int(np.argmax(np.abs(d2)))
            a_implied = abs(float(d2[i])) / ts ** 2
            if a_implied > amax + a_tol:
                reasons.append(f"{axis} position's second difference at sample {i + 1} implies "
                               f'{a_implied:.6g} m/s^2, more than {amax} m/s^2')
        # The machine is at rest before a program and holds the last point after it.
        for label, k in (('start', 0), ('end', len(t) - 1)):
            if abs(float(vel[k, j])) > rest_tol:
                reasons.append(f'{axis} does not {label} at rest: velocity command '
                               f'{vel[k, j]:.6g} m/s at sample {k}')

    if start_position_m is not None:
        tol = limits.start_tolerance_m if start_tolerance_m is None else start_tolerance_m
        try:
            here = np.asarray(start_position_m, dtype=float).reshape(len(AXES))
        except (TypeError, ValueError):
            reasons.append(f'machine position {start_position_m!r} is not (x, y)')
        else:
            for j, axis in enumerate(AXES):
                if not math.isfinite(here[j]):
                    reasons.append(f'machine position of {axis} is not finite ({here[j]})')
                elif not abs(float(pos[0, j]) - here[j]) <= tol:
                    reasons.append(f'the program starts at {axis} = {pos[0, j]:.9g} m but the '
                                   f'machine is at {here[j]:.9g} m (tolerance {tol} m)')
    return reasons


# ------------------------------------------------------------------------------- points

def _as_float_rows(value, name: str, m: int, n: int, reasons: list[str],
                   optional: bool) -> np.ndarray | None:
    """
    (m, n) float array from per-point rows; None (with reasons) when it is not one.

    ``optional``: None, an empty list, or every row empty mean "not given" (ROS leaves
    velocities/accelerations empty when it has none).
    """
    if value is None:
        if not optional:
            reasons.append(f'{name}: missing')
        return None
    if isinstance(value, np.ndarray) and value.ndim == 2 and value.dtype.kind == 'f':
        # A float table (the slave reads serialized programs into arrays): every row has
        # shape[1] values, so the row checks below reduce to the shape - the same reasons
        # without a Python loop over 10^4 points.
        count, width = value.shape
        if optional and (count == 0 or width == 0):
            return None
        if count != m:
            reasons.append(f'{name}: {count} points for {m} times')
            return None
        if width != n:
            what = 'given for every point or none, ' if optional else ''
            reasons.append(f'{name}: must be {what}{n} per point; point 0 has {width} '
                           f'({count} such points)')
            return None
        return _finite_or_reason(np.array(value, dtype=float), name, reasons)
    try:
        rows = list(value)
    except TypeError:
        reasons.append(f'{name}: not a list of points')
        return None
    if optional and (len(rows) == 0 or all(_row_len(r) == 0 for r in rows)):
        return None
    if len(rows) != m:
        reasons.append(f'{name}: {len(rows)} points for {m} times')
        return None
    bad = [i for i, r in enumerate(rows) if _row_len(r) != n]
    if bad:
        what = 'given for every point or none, ' if optional else ''
        reasons.append(f'{name}: must be {what}{n} per point; point {bad[0]} has '
                       f'{_row_len(rows[bad[0]])} ({len(bad)} such points)')
        return None
    try:
        arr = np.array([[float(v) for v in r] for r in rows], dtype=float).reshape(m, n)
    except (TypeError, ValueError):
        reasons.append(f'{name}: not numbers')
        return None
    return _finite_or_reason(arr, name, reasons)


def _finite_or_reason(arr: np.ndarray, name: str, reasons: list[str]) -> np.ndarray | None:
    loc = _first_non_finite(arr)
    if loc is not None:
        count = int((~np.isfinite(arr)).sum())
        reasons.append(f'{name}: {count} non-finite value(s), first at point {loc[0]} '
                       f'(joint index {loc[1]})')
        return None
    return arr


def _row_len(row) -> int:
    try:
        return len(row)
    except TypeError:
        return -1


def validate_points(joint_names, time_s, positions, velocities=None, accelerations=None,
                    expected_joint_names=AXES,
                    max_duration_s: float | None = DEFAULT_MAX_DURATION_S) -> list[str]:
    """
    Reasons to refuse a JointTrajectory's points before interpolation; empty when fine.

    ``joint_names``: as in the message (any order of ``expected_joint_names``);
    ``time_s``: time_from_start of each point in s; ``positions``: one row per point in the
    message's joint order; ``velocities``/``accelerations``: rows, or None/empty when not
    given. ``max_duration_s``: None skips the duration check.
    """
    try:
        return _validate_points(joint_names, time_s, positions, velocities, accelerations,
                                tuple(expected_joint_names), max_duration_s)
    except Exception as exc:   # noqa: BLE001 - a check that fails refuses: fail safe
        return [f'points could not be checked: {type(exc).__name__}: {exc}']


def _validate_points(joint_names, time_s, positions, velocities, accelerations, expected,
                     max_duration_s) -> list[str]:
    reasons = []
    names = list(joint_names) if joint_names is not None else []
    if not names:
        reasons.append('no joint names')
    elif not all(isinstance(nm, str) for nm in names):
        reasons.append(f'joint names must be strings, got {names!r}')
    else:
        dup = sorted({nm for nm in names if names.count(nm) > 1})
        unknown = [nm for nm in names if nm not in expected]
        missing = [nm for nm in expected if nm not in names]
        if dup:
            reasons.append(f"duplicate joint names: {', '.join(dup)}")
        if unknown:
            reasons.append(f"unknown joint names: {', '.join(unknown)} (expected "
                           f"{', '.join(expected)})")
        if missing:
            reasons.append(f"missing joints: {', '.join(missing)}")
    n = len(names) if names else len(expected)

    try:
        t = np.array([float(v) for v in time_s], dtype=float) if time_s is not None else None
    except (TypeError, ValueError):
        reasons.append('times: not numbers')
        return reasons
    if t is None or t.size == 0:
        reasons.append('no points')
        return reasons
    m = t.size
    if m < 2:
        reasons.append('need at least 2 points (start and end)')
    loc = _first_non_finite(t)
    if loc is not None:
        reasons.append(f'times: non-finite value at point {loc[0]}')
    else:
        if t[0] != 0.0:
            reasons.append(f'the first point must be at time 0, got {t[0]!r} s')
        steps = np.diff(t)
        if steps.size and not np.all(steps > 0.0):
            i = int(np.argmax(~(steps > 0.0)))
            reasons.append(f'times must increase strictly: point {i + 1} at {t[i + 1]!r} s '
                           f'follows {t[i]!r} s')
        if max_duration_s is not None and t[-1] > max_duration_s:
            reasons.append(f'trajectory lasts {t[-1]:.6g} s, longer than {max_duration_s} s')

    _as_float_rows(positions, 'positions', m, n, reasons, optional=False)
    vel = _as_float_rows(velocities, 'velocities', m, n, reasons, optional=True)
    acc = _as_float_rows(accelerations, 'accelerations', m, n, reasons, optional=True)
    if acc is not None and vel is None and not any(r.startswith('velocities') for r in reasons):
        reasons.append('accelerations given without velocities')
    return reasons
