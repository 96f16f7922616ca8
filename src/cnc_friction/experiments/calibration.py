"""
The calibration experiment: whether the default machine reproduces the paper's Table 3 WTFC row.

Circles R = 25 mm at F = 500, 1000, 2000, 3000 mm/min, each run four ways on a fresh
machine (core runner, no ROS):

* ``none``          - no compensation (the paper's WTFC);
* ``friction_free`` - no compensation, all friction removed from the plant: the floor that
  no compensation can beat;
* ``hand_pulse``    - a hand-set trapezoidal velocity pulse, the same at every feed (for
  reference only, not learned);
* ``dob``           - the disturbance observer, bandwidth g from the stated tuning rule
  (core/observer_tuning.py), the paper's WDOB.

The pass criterion (the calibration issue): the peak contour error at the X reversals
without compensation lies within +/-35 % of Table 3's WTFC value at every feed and rises
with the feed. The result is a plain dict, JSON-serialisable, with no wall-clock times in
it so that two runs give identical output.
"""
from __future__ import annotations

import copy
import dataclasses
import math

from . import paper_tables, versions
from .executor import Executor, or_default
from .paper_tables import FEEDS_MM_MIN, RADIUS_M
from ..core import indicators as ind
from ..core import modes as mode_table
from ..core import params as core_params
from ..core import runner, trajectory
from ..core.compensation import PulseFunctions
from ..core.observer_tuning import observer_bandwidth_rad_s, tune_bandwidth

SCHEMA = 'cnc_friction.calibration/1'

# None: the reconstructed monitoring time (core/indicators.py), t3 - t0 of the
# uncompensated circle at the same feed, used for every mode at that feed.
MONITORING_TIME_S = None
BAND = 0.35
MODES = ('none', 'friction_free', 'hand_pulse', 'dob', 'dob_paper')

# The reference pulse: the velocity pulse's hand-set (amplitude m/s, duration s), kept in
# the mode table (core/modes.py) and chosen by scan_hand_pulse() below; hand-set, not
# learned; `cnc-friction calibrate --scan-pulse` repeats the scan.
HAND_PULSE = mode_table.mode('pulse').hand_set
HAND_PULSE_SCAN_AMPLITUDES_M_S = (1.0e-3, 1.5e-3, 2.0e-3, 3.0e-3, 4.0e-3, 5.0e-3)
HAND_PULSE_SCAN_DURATIONS_S = (0.010, 0.020, 0.030, 0.040, 0.060)

# Table 3 of the paper (reverse motion of one axis, R = 25 mm), micrometres, numbers in the
# table's order; the headers were lost, so the order is inferred. One copy: paper_tables.
PAPER_TABLE3_ORDER = paper_tables.TABLE3_ORDER
PAPER_TABLE3_HEADER_INFERENCE = paper_tables.TABLE3_HEADER_INFERENCE
PAPER_TABLE3 = paper_tables.TABLE3

# Indicator keys kept per run: the eight indicators, J per axis, reversal counts.
RUN_KEYS = tuple(f'{a}_{k}' for a in ('x', 'y') for k in ind.INDICATOR_KEYS) + (
    'J_x_um', 'J_y_um', 'x_reversal_count', 'y_reversal_count', 'x_monitoring_time_s',
    'y_monitoring_time_s')


def paper_row(feed_mm_min: float) -> dict | None:
    """Table 3 at ``feed_mm_min`` as {column: {indicator key: um}}, or None if not a paper feed."""
    cells = PAPER_TABLE3.get(float(feed_mm_min))
    if cells is None:
        return None
    return {col: dict(zip(PAPER_TABLE3_ORDER, vals)) for col, vals in cells.items()}


def _clean(value):
    """NaN/inf -> None (strict JSON), tuples -> lists, numpy scalars -> Python numbers."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    try:
        f = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(f):
        return None
    if float(f).is_integer() and type(value).__name__.startswith('int'):
        return int(f)
    return f


def circle_program(feed_mm_min: float, radius_m: float = RADIUS_M,
                   sample_period_s: float = trajectory.DEFAULT_SAMPLE_PERIOD_S):
    """Return the calibration circle: centred on the origin, anticlockwise, trajectory defaults."""
    return trajectory.circle(radius_m, trajectory.mm_min_to_m_s(feed_mm_min),
                             sample_period_s=sample_period_s)


def run_case(config: runner.MachineConfig, feed_mm_min: float, radius_m: float, mode: str,
             hand_pulse=HAND_PULSE, monitoring_time_s: float | None = MONITORING_TIME_S) -> dict:
    """
    Run one calibration case: the indicators (RUN_KEYS) of ``mode`` at ``feed_mm_min``.

    They are taken over ``monitoring_time_s`` or (None) the reconstructed Tm of the
    uncompensated circle.
    """
    program = circle_program(feed_mm_min, radius_m, config.controller.sample_period_s)
    none = runner.run_motion(program, config, 'none')
    tm = (ind.reconstructed_monitoring_times_s(none) if monitoring_time_s is None
          else monitoring_time_s)
    # Two runs are no compensation mode: the friction-free plant and the hand-set pulse;
    # the others are modes that need no functions, run as the servo runs them.
    if mode == 'friction_free':
        record = runner.run_motion(program, config, 'none', friction_free=True)
    elif mode == 'hand_pulse':
        record = runner.run_motion(program, config, 'pulse',
                                   PulseFunctions.constant(hand_pulse[0], hand_pulse[1]))
    elif mode not in MODES:
        raise ValueError(f'unknown calibration mode {mode!r}; expected one of {MODES}')
    elif not mode_table.mode(mode).compensates:
        record = none
    else:
        record = runner.run_motion(program, config, mode)
    values = ind.motion_indicators(record, tm, contour='circle',
                                   center_m=program.metadata['center_m'], radius_m=radius_m)
    return {k: values[k] for k in RUN_KEYS}


def _job(args):
    # Module-level so a worker process can unpickle it.
    return run_case(*args)


def _observer_report(config: runner.MachineConfig) -> dict:
    g = observer_bandwidth_rad_s(config)
    fixed = config.controller.observer.bandwidth_rad_s > 0.0
    out = {'source': 'configured' if fixed else 'stated tuning rule, core/observer_tuning.py',
           'dob_paper_g_rad_s': config.controller.observer.paper_bandwidth_rad_s}
    for axis, gi in zip(('x', 'y'), g):
        row = {'g_rad_s': float(gi), 'g_hz': float(gi) / (2.0 * math.pi)}
        if not fixed:
            _, why = tune_bandwidth(config.plant.axis(axis), config.controller.axis(axis),
                                    config.controller.sample_period_s)
            row['bounded_by'] = why
        out[axis] = row
    return out


def _ratio(a, b):
    if a is None or b is None or not (isinstance(a, (int, float)) and math.isfinite(a)) or b == 0:
        return None
    return a / b


def run_calibration(config: runner.MachineConfig | None = None,
                    feeds_mm_min=FEEDS_MM_MIN, radius_m: float = RADIUS_M,
                    hand_pulse=HAND_PULSE, monitoring_time_s: float = MONITORING_TIME_S,
                    progress=None, modes=MODES, executor: Executor | None = None,
                    band: float = BAND) -> dict:
    """
    Run the calibration experiment and return its result dict (see module docstring).

    hand_pulse: (amplitude m/s, duration s) of the reference pulse.
    progress: called as progress(dict) after each run, in a fixed order, with keys
    index, total, feed_mm_min, mode, x_contour_error_peak_um.
    executor: where the runs go (experiments/executor.py; default two local processes): they
    are independent and seeded, so the numbers do not depend on it.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    feeds = [float(f) for f in feeds_mm_min]
    if not feeds:
        raise ValueError('no feeds given')
    for f in feeds:
        if not (math.isfinite(f) and f > 0.0):
            raise ValueError(f'feed must be finite and > 0 mm/min, got {f!r}')
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise ValueError(f'radius must be finite and > 0 m, got {radius_m!r}')
    amp, dur = (float(hand_pulse[0]), float(hand_pulse[1]))
    if not (amp >= 0.0 and dur >= 0.0 and math.isfinite(amp) and math.isfinite(dur)):
        raise ValueError('hand pulse must be (amplitude >= 0 m/s, duration >= 0 s), '
                         f'got {hand_pulse!r}')
    modes = tuple(modes)
    for m in modes:
        if m not in MODES:
            raise ValueError(f'unknown calibration mode {m!r}; expected one of {MODES}')
    if 'none' not in modes:
        raise ValueError("the calibration needs mode 'none' (the uncompensated runs)")
    # Fail early on a circle too short for its speed ramps, before any worker starts.
    for f in feeds:
        circle_program(f, radius_m, config.controller.sample_period_s)

    # Computed here (once) so forked local workers inherit the rule's cache.
    # The runs of a mode with the observer: compared with the paper's WDOB.
    observer_runs = [m for m in modes if mode_table.is_valid(m) and mode_table.mode(m).observer_on]
    observer = _observer_report(config) if observer_runs else None

    jobs = [(config, f, radius_m, m, (amp, dur), monitoring_time_s) for f in feeds for m in modes]

    def report(i, job, result):
        if progress:
            progress({'index': i + 1, 'total': len(jobs), 'feed_mm_min': job[1],
                      'mode': job[3],
                      'x_contour_error_peak_um': result['x_contour_error_peak_um']})

    results = or_default(executor).map(_job, jobs, report)
    by_case = {(j[1], j[3]): r for j, r in zip(jobs, results)}

    rows = []
    for f in feeds:
        paper = paper_row(f)
        runs = {m: by_case[(f, m)] for m in modes}
        none_x = {k: runs['none'][f'x_{k}'] for k in ind.INDICATOR_KEYS}
        row = {
            'feed_mm_min': f,
            'reverse_acceleration_mm_s2': trajectory.mm_min_to_m_s(f) ** 2 / radius_m * 1e3,
            'paper': paper,
            'runs': runs,
        }
        peak = none_x['contour_error_peak_um']
        if paper is not None and math.isclose(radius_m, RADIUS_M):
            wtfc = paper['WTFC']
            ratios = {k: _ratio(none_x[k], wtfc[k]) for k in PAPER_TABLE3_ORDER}
            row['paper_wtfc_peak_contour_error_um'] = wtfc['contour_error_peak_um']
            row['ratio_to_paper_wtfc'] = ratios
            # All four uncompensated X numbers of Table 3 at this feed.
            row['within_band'] = all(r is not None and abs(r - 1.0) <= band
                                     for r in ratios.values())
            for m in observer_runs:
                row[f'ratio_{m}_to_paper_wdob'] = {
                    k: _ratio(runs[m][f'x_{k}'], paper['WDOB'][k]) for k in PAPER_TABLE3_ORDER}
            if 'dob_paper' in modes:
                r = row['ratio_dob_paper_to_paper_wdob']['contour_error_peak_um']
                row['dob_paper_within_band'] = bool(r is not None and abs(r - 1.0) <= band)
        else:
            # Not a Table 3 case (other feed or radius): nothing to compare with.
            row['paper_wtfc_peak_contour_error_um'] = None
            row['ratio_to_paper_wtfc'] = None
            row['within_band'] = None
        if 'friction_free' in modes:
            floor = runs['friction_free']['x_contour_error_peak_um']
            row['friction_free_floor_x_contour_error_peak_um'] = floor
        for m in observer_runs:
            if peak:
                row[f'{m}_reduction_x_peak'] = 1.0 - runs[m]['x_contour_error_peak_um'] / peak
        if 'hand_pulse' in modes and peak:
            row['hand_pulse_reduction_x_peak'] = (
                1.0 - runs['hand_pulse']['x_contour_error_peak_um'] / peak)
        rows.append(row)

    order = sorted(rows, key=lambda r: r['feed_mm_min'])
    series = [[r['runs']['none'][f'x_{k}'] for r in order] for k in PAPER_TABLE3_ORDER]
    rising = bool(len(order) >= 2 and all(b > a for v in series for a, b in zip(v, v[1:])))
    bands = [r['within_band'] for r in rows if r['within_band'] is not None]
    summary = {
        'criterion': (f"the four uncompensated X indicators within +/-{band:.0%} of Table 3's "
                      'WTFC values at each feed (16 numbers), each rising with feed'),
        'all_within_band': bool(bands) and all(bands) if bands else None,
        'rising_with_feed': rising if len(order) >= 2 else None,
    }
    dob_bands = [r['dob_paper_within_band'] for r in rows if 'dob_paper_within_band' in r]
    if dob_bands:
        summary['dob_paper_x_peaks_within_band'] = f'{sum(dob_bands)}/{len(dob_bands)}'
    summary['passed'] = (summary['all_within_band'] is not False
                         and summary['rising_with_feed'] is not False
                         and summary['all_within_band'] is not None)

    settings = {
        'radius_m': radius_m,
        'feeds_mm_min': feeds,
        'monitoring_time_s': monitoring_time_s,
        'band': band,
        'modes': list(modes),
        'circle': {'center_m': [0.0, 0.0], 'ccw': True,
                   'defaults': 'trajectory.circle defaults (start angle -45 deg, '
                               'sine-squared speed ramps, 0.1 s dwell)'},
        'contour': 'circle (radial error of the grating feedback against the nominal circle)',
        'compared_axis': 'x',
        'hand_pulse': {'amplitude_m_s': amp, 'duration_s': dur,
                       'rise_time_s': config.compensation.rise_time_s,
                       'chosen_by': 'manual scan at F = 1000 mm/min (scan_hand_pulse)'},
        'observer': observer,
        'machine': _clean(core_params.flatten(config)) if dataclasses.is_dataclass(config)
        else None,
    }
    return _clean({
        'schema': SCHEMA,
        'experiment': 'calibration',
        'paper': {'table': 'Table 3', 'header_inference': PAPER_TABLE3_HEADER_INFERENCE,
                  'order': list(PAPER_TABLE3_ORDER)},
        'settings': settings,
        'versions': versions(),
        'feeds': rows,
        'summary': summary,
    })


# The grid on which dob_paper's bandwidth is calibrated (rad/s).
DOB_PAPER_GRID_RAD_S = (6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 24.0, 30.0)


def calibrate_dob_paper(config: runner.MachineConfig | None = None,
                        grid_rad_s=DOB_PAPER_GRID_RAD_S, feeds_mm_min=FEEDS_MM_MIN,
                        executor: Executor | None = None) -> dict:
    """
    Fit the bandwidth of ``dob_paper`` on ``grid_rad_s`` to the paper's WDOB peaks.

    The result is the g whose X peak contour errors on the Table 3 circles are closest to the
    paper's WDOB in the worst of the four feeds (smallest max |ratio - 1|). Only the WDOB peaks
    are fitted; the other 12 numbers are reported against the paper, not fitted.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    configs = []
    for g in grid_rad_s:
        c = copy.deepcopy(config)
        c.controller.observer.paper_bandwidth_rad_s = float(g)
        configs.append(c)
    feeds = [float(f) for f in feeds_mm_min]
    jobs = [(c, f, RADIUS_M, 'dob_paper') for c in configs for f in feeds]
    results = or_default(executor).map(_job, jobs)
    rows = []
    for i, g in enumerate(grid_rad_s):
        peaks = [results[i * len(feeds) + j]['x_contour_error_peak_um'] for j in range(len(feeds))]
        ratios = [p / paper_row(f)['WDOB']['contour_error_peak_um'] for p, f in zip(peaks, feeds)]
        rows.append({'g_rad_s': float(g), 'x_contour_error_peak_um': peaks,
                     'ratio_to_paper_wdob': ratios,
                     'worst_deviation': max(abs(r - 1.0) for r in ratios)})
    best = min(rows, key=lambda r: (r['worst_deviation'], r['g_rad_s']))
    return _clean({'feeds_mm_min': feeds, 'grid': rows, 'best': best})


SWEEP_GRID_RAD_S = (2.0, 4.0, 7.0, 10.0, 14.0, 20.0, 30.0, 45.0, 70.0, 100.0, 150.0, 250.0)


def _sweep_job(args):
    config, feed, g, tm = args
    c = copy.deepcopy(config)
    c.controller.observer.bandwidth_rad_s = float(g)
    program = circle_program(feed, RADIUS_M, c.controller.sample_period_s)
    record = runner.run_motion(program, c, 'dob')
    values = ind.motion_indicators(record, tm, contour='circle',
                                   center_m=program.metadata['center_m'], radius_m=RADIUS_M)
    return values['x_contour_error_peak_um']


def dob_bandwidth_sweep(config: runner.MachineConfig | None = None,
                        grid_rad_s=SWEEP_GRID_RAD_S, feeds_mm_min=FEEDS_MM_MIN,
                        executor: Executor | None = None) -> dict:
    """
    Sweep the glitch reduction of an observer with one g on both axes over ``grid_rad_s``.

    The reduction is of the X peak contour error, against none, per feed; the rule's g (dob)
    and the paper's (dob_paper) are there for marking. Every run is judged over the Tm of the
    uncompensated circle at its feed.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    feeds = [float(f) for f in feeds_mm_min]
    none, tms = {}, {}
    for f in feeds:
        rec = runner.run_motion(circle_program(f, RADIUS_M, config.controller.sample_period_s),
                                config, 'none')
        tms[f] = ind.reconstructed_monitoring_times_s(rec)
        none[f] = ind.motion_indicators(rec, tms[f], contour='circle', center_m=(0.0, 0.0),
                                        radius_m=RADIUS_M)['x_contour_error_peak_um']
    rule_g = observer_bandwidth_rad_s(config)[0]
    paper_g = config.controller.observer.paper_bandwidth_rad_s
    grid = sorted({float(g) for g in grid_rad_s} | {float(rule_g), float(paper_g)})
    jobs = [(config, f, g, tms[f]) for f in feeds for g in grid]
    peaks = or_default(executor).map(_sweep_job, jobs)
    rows = {}
    for i, f in enumerate(feeds):
        p = peaks[i * len(grid):(i + 1) * len(grid)]
        rows[f'{f:g}'] = {'none_x_contour_error_peak_um': none[f],
                          'x_contour_error_peak_um': p,
                          'reduction_pct': [100.0 * (1.0 - v / none[f]) for v in p]}
    return _clean({'g_rad_s': grid, 'feeds_mm_min': feeds, 'by_feed': rows,
                   'dob_g_rad_s': rule_g, 'dob_paper_g_rad_s': paper_g,
                   'axis': 'x', 'indicator': 'contour_error_peak_um'})


def scan_hand_pulse(config: runner.MachineConfig | None = None, feed_mm_min: float = 1000.0,
                    radius_m: float = RADIUS_M, amplitudes_m_s=HAND_PULSE_SCAN_AMPLITUDES_M_S,
                    durations_s=HAND_PULSE_SCAN_DURATIONS_S,
                    monitoring_time_s: float = MONITORING_TIME_S,
                    executor: Executor | None = None,
                    progress=None) -> dict:
    """
    Run the small manual scan behind HAND_PULSE: peak contour errors per (amplitude, duration).

    ``best`` minimises the larger of the X and Y peak contour errors.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    pulses = [(float(a), float(d)) for a in amplitudes_m_s for d in durations_s]
    jobs = [(config, float(feed_mm_min), radius_m, 'hand_pulse', p, monitoring_time_s)
            for p in pulses]

    def report(i, job, result):
        if progress:
            progress({'index': i + 1, 'total': len(jobs), 'pulse': job[4],
                      'x_contour_error_peak_um': result['x_contour_error_peak_um']})

    results = or_default(executor).map(_job, jobs, report)
    grid = [{'amplitude_m_s': p[0], 'duration_s': p[1], **r} for p, r in zip(pulses, results)]
    best = min(grid, key=lambda g: (max(g['x_contour_error_peak_um'],
                                        g['y_contour_error_peak_um']),
                                    g['amplitude_m_s'], g['duration_s']))
    return _clean({'feed_mm_min': float(feed_mm_min), 'radius_m': radius_m,
                   'monitoring_time_s': monitoring_time_s, 'grid': grid, 'best': best})
