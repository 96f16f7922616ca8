"""
A measured trace of one axis: CSV columns with their units, read, checked, and written.

The first row names the columns, each with its unit (``t_s``, ``position_m``, ``force_N``).
Required: ``t_s``, ``position_command_m``, ``position_m`` and one of ``force_N``,
``torque_Nm`` (converted with the screw lead) or ``current_A`` (with the torque constant).
Optional: ``velocity_command_m_s``, ``acceleration_command_m_s2`` and ``position_motor_m``
(the motor encoder as table travel). Other columns with a unit are ignored; a column that
names no unit is refused.

What the trace itself shows is inferred: the sample period and the quantisation step of the
position (the encoder or scale resolution). Every refusal names the file, the row (as in a
spreadsheet: the header is row 1) and the column, and nothing is read in part.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
import math
import os

import numpy as np

REQUIRED = ('t_s', 'position_command_m', 'position_m')
FORCE_COLUMNS = ('force_N', 'torque_Nm', 'current_A')
OPTIONAL = ('velocity_command_m_s', 'acceleration_command_m_s2', 'position_motor_m')
# Unit suffixes a column name may end in; the longest match names the unit.
UNITS = ('_m_s2', '_m_s', '_Nm', '_um', '_mm', '_rad', '_deg', '_s', '_m', '_N', '_A', '_V',
         '_pct', '_1')

# Uneven sampling: a step that differs from the median step by more than this fraction.
SAMPLING_TOLERANCE = 0.01
MIN_SAMPLES = 500
# A force that sits at its extreme value for this many samples in a row is clipped.
SATURATION_RUN = 5
# A reversal: the commanded velocity changes sign with at least this fraction of its peak
# on both sides (quantisation and noise do not make one).
REVERSAL_FRACTION = 0.05


class TraceError(ValueError):
    """A refused trace: ``file``, ``row`` (header = 1) and ``column`` name where."""

    def __init__(self, file: str, row, column: str | None, reason: str):
        self.file, self.row, self.column, self.reason = file, row, column, reason
        where = [file]
        if row is not None:
            where.append(f'row {row}')
        if column is not None:
            where.append(f'column {column}')
        super().__init__(', '.join(where) + ': ' + reason)


@dataclass
class Trace:
    """One axis's trace, in SI units, with what was inferred from it."""

    path: str
    time_s: np.ndarray
    position_command_m: np.ndarray
    position_m: np.ndarray
    force_N: np.ndarray
    sample_period_s: float
    position_step_m: float             # inferred quantisation of position_m (0: none seen)
    force_source: str                  # the column the force came from
    velocity_command_m_s: np.ndarray | None = None
    acceleration_command_m_s2: np.ndarray | None = None
    position_motor_m: np.ndarray | None = None
    motor_position_step_m: float | None = None
    reversal_count: int = 0
    notes: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def position_error_m(self) -> np.ndarray:
        """Position command minus position (the tracking error)."""
        return self.position_command_m - self.position_m

    def commanded_velocity_m_s(self) -> np.ndarray:
        """Return the velocity command, or without it the position command differentiated."""
        if self.velocity_command_m_s is not None:
            return self.velocity_command_m_s
        return np.gradient(self.position_command_m, self.sample_period_s)

    def commanded_acceleration_m_s2(self) -> np.ndarray:
        """Return the acceleration command, or the commanded velocity differentiated."""
        if self.acceleration_command_m_s2 is not None:
            return self.acceleration_command_m_s2
        return np.gradient(self.commanded_velocity_m_s(), self.sample_period_s)

    def summary(self) -> dict:
        return {'file': self.path, 'samples': len(self), 'duration_s': self.duration_s,
                'sample_period_s': self.sample_period_s,
                'position_step_m': self.position_step_m,
                'motor_position_step_m': self.motor_position_step_m,
                'force_source': self.force_source, 'reversal_count': self.reversal_count,
                'columns': [c for c in REQUIRED + ('force_N',) + OPTIONAL
                            if c in REQUIRED or c == 'force_N'
                            or getattr(self, c) is not None],
                'notes': list(self.notes)}


def unit_of(name: str) -> str | None:
    """Return the unit suffix of a column name (``_m_s``), or None when it names none."""
    for unit in UNITS:
        if name.endswith(unit) and len(name) > len(unit):
            return unit
    return None


def quantisation_step(values: np.ndarray) -> float:
    """
    Return the position's quantisation step: the smallest gap between distinct values.

    A quantised signal takes only multiples of its step, and a trace long enough to move
    visits neighbouring levels; 0 when the values are not quantised at all (gaps at the
    level of the printed digits).
    """
    levels = np.unique(values)
    if levels.size < 2:
        return 0.0
    gaps = np.diff(levels)
    step = float(gaps.min())
    scale = float(np.max(np.abs(levels))) or 1.0
    return step if step > 1e-11 * scale else 0.0


def count_reversals(velocity_m_s: np.ndarray) -> int:
    """Return the sign changes of the velocity beyond REVERSAL_FRACTION of its peak."""
    v = np.asarray(velocity_m_s, dtype=float)
    peak = float(np.max(np.abs(v))) if v.size else 0.0
    if peak <= 0.0:
        return 0
    s = np.where(v > REVERSAL_FRACTION * peak, 1, np.where(v < -REVERSAL_FRACTION * peak, -1, 0))
    s = s[s != 0]
    return int(np.count_nonzero(np.diff(s)))


def read_trace(path: str, screw_lead_m: float | None = None,
               torque_constant_Nm_A: float | None = None,
               force_limit_N: float | None = None) -> Trace:
    """
    Read and check one trace CSV; raise TraceError naming file, row and column.

    ``screw_lead_m`` converts a ``torque_Nm`` column to force at the table, with
    ``torque_constant_Nm_A`` a ``current_A`` column; ``force_limit_N`` is the drive's limit,
    a force at it is saturated.
    """
    name = os.fspath(path)
    try:
        with open(name, newline='', encoding='utf-8') as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, 'strerror', None) or exc
        raise TraceError(name, None, None, f'cannot read: {why}') from None
    if not rows:
        raise TraceError(name, 1, None, 'empty file: the first row must name the columns')
    header = [h.strip() for h in rows[0]]
    for h in header:
        if not h:
            raise TraceError(name, 1, None, 'an empty column name')
        if unit_of(h) is None:
            raise TraceError(name, 1, h, 'names no unit (expected a unit suffix such as '
                             f'{h}_m, {h}_s or {h}_N)')
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise TraceError(name, 1, dup, 'the column appears twice')
    for c in REQUIRED:
        if c not in header:
            raise TraceError(name, 1, c, f'missing (required: {", ".join(REQUIRED)} and one '
                             f'of {", ".join(FORCE_COLUMNS)})')
    forces = [c for c in FORCE_COLUMNS if c in header]
    if not forces:
        raise TraceError(name, 1, FORCE_COLUMNS[0], 'missing: the trace needs one of '
                         f'{", ".join(FORCE_COLUMNS)}')
    force_col = forces[0]
    if force_col == 'torque_Nm' and not screw_lead_m:
        raise TraceError(name, 1, force_col, 'a torque needs the screw lead '
                         '(plant.<axis>.screw_lead_m) to become a force at the table')
    if force_col == 'current_A' and not (screw_lead_m and torque_constant_Nm_A):
        raise TraceError(name, 1, force_col, 'a current needs the torque constant and the '
                         'screw lead (plant.<axis>.torque_constant_Nm_A, screw_lead_m)')
    wanted = list(REQUIRED) + [force_col] + [c for c in OPTIONAL if c in header]
    index = {c: header.index(c) for c in wanted}
    data = {c: np.empty(len(rows) - 1) for c in wanted}
    for r, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise TraceError(name, r + 2, None, f'{len(row)} cells, the header has '
                             f'{len(header)}')
        for c, j in index.items():
            text = row[j].strip()
            try:
                value = float(text)
            except ValueError:
                raise TraceError(name, r + 2, c, f'not a number: {text!r}') from None
            if not math.isfinite(value):
                raise TraceError(name, r + 2, c, f'{text} (NaN and inf are refused)')
            data[c][r] = value
    n = len(rows) - 1
    if n < MIN_SAMPLES:
        raise TraceError(name, n + 1, 't_s', f'too few samples: {n}, at least {MIN_SAMPLES} '
                         'are needed')
    t = data['t_s']
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        raise TraceError(name, int(bad[0]) + 3, 't_s', f'time does not increase ({t[bad[0]]!r} '
                         f'then {t[bad[0] + 1]!r})')
    ts = float(np.median(dt))
    uneven = np.flatnonzero(np.abs(dt - ts) > SAMPLING_TOLERANCE * ts)
    if uneven.size:
        k = int(uneven[0])
        raise TraceError(name, k + 3, 't_s', f'unevenly sampled: step {dt[k]:.6g} s against '
                         f'the median {ts:.6g} s (tolerance {SAMPLING_TOLERANCE:.0%})')
    force = data[force_col]
    if force_col == 'torque_Nm':
        force = force * (2.0 * math.pi / screw_lead_m)
    elif force_col == 'current_A':
        force = force * (torque_constant_Nm_A * 2.0 * math.pi / screw_lead_m)
    _check_saturation(name, force_col, force, data[force_col], force_limit_N)
    trace = Trace(name, t - t[0], data['position_command_m'], data['position_m'], force, ts,
                  quantisation_step(data['position_m']), force_col,
                  data.get('velocity_command_m_s'), data.get('acceleration_command_m_s2'),
                  data.get('position_motor_m'))
    if trace.position_motor_m is not None:
        trace.motor_position_step_m = quantisation_step(trace.position_motor_m)
    trace.reversal_count = count_reversals(trace.commanded_velocity_m_s())
    if trace.reversal_count == 0:
        col = 'velocity_command_m_s' if 'velocity_command_m_s' in index else 'position_command_m'
        raise TraceError(name, f'2-{n + 1}', col, 'no reversal of the motion: the Coulomb '
                         'level per direction and the offset cannot be told apart, and '
                         'Stribeck, the bristles and the backlash are not excited')
    if t[0] != 0.0:
        trace.notes.append(f'time starts at {t[0]:g} s; shifted to 0')
    return trace


def _check_saturation(name, column, force, raw, force_limit_N) -> None:
    """Refuse a clipped force: at the drive's limit, or flat at its extreme for a run."""
    if force_limit_N is not None and force_limit_N > 0.0:
        at = np.flatnonzero(np.abs(force) >= 0.999 * force_limit_N)
        if at.size:
            k = int(at[0])
            raise TraceError(name, k + 2, column, f'saturated: {raw[k]:g} reaches the drive '
                             f'limit ({force_limit_N:g} N at the table)')
    for extreme in (float(np.max(raw)), float(np.min(raw))):
        if extreme == 0.0:
            continue
        at = np.concatenate(([False], raw == extreme, [False])).astype(np.int8)
        starts = np.flatnonzero(np.diff(at) == 1)
        ends = np.flatnonzero(np.diff(at) == -1)
        long_runs = np.flatnonzero(ends - starts >= SATURATION_RUN)
        if long_runs.size:
            k = int(starts[long_runs[0]])
            raise TraceError(name, k + 2, column, f'saturated: {ends[long_runs[0]] - k} '
                             f'samples in a row at its extreme {extreme:g}')


def read_traces(paths, **kwargs) -> tuple[list, Trace | None]:
    """
    Read every trace; return (the fitted ones, the held-out one).

    The last file is held out as an unseen test when more than one is given (cross
    validation); with one file nothing is held out. Every file is checked before any is used.
    """
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise TraceError('-', None, None, 'no trace given')
    traces = [read_trace(p, **kwargs) for p in paths]
    if len(traces) == 1:
        return traces, None
    return traces[:-1], traces[-1]


def write_trace(path: str, columns: dict) -> str:
    """
    Write ``columns`` (name with unit -> 1-D array) as a trace CSV; return the path.

    Written to a temporary file first, so an interrupted write leaves no half trace.
    """
    names = list(columns)
    for c in names:
        if unit_of(c) is None:
            raise ValueError(f'column {c!r} names no unit')
    arrays = [np.asarray(columns[c], dtype=float) for c in names]
    n = arrays[0].shape[0]
    if any(a.shape != (n,) for a in arrays):
        raise ValueError('every column needs the same number of samples')
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = path + '.tmp'
    np.savetxt(tmp, np.column_stack(arrays), delimiter=',', header=','.join(names),
               comments='', fmt='%.12g')
    os.replace(tmp, path)
    return path
