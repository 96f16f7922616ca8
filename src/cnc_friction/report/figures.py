"""
The report's figures of the runs, drawn from the experiment results and servo records.

The circular-test screen, the tracking error around the reversals (the paper's Figures 9-11)
and the indicator bars here, the learned and tuned quantities in learning_figures.py, the
controls' in controls_report.py; all in figure_style.py's one style. ``write_figures`` draws
every figure the inputs allow.

People read micrometres, milliseconds, mm/s, mm/s^2 and mm/min; the records are SI.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
import math
import os

import numpy as np

from .figure_style import feed_label, M_TO_UM, new_figure, number, save_png, styled
from .learning_figures import dob_bandwidth_sweep, j_trace, learned_functions
from ..core.indicators import fit_circle_lsq
from ..core.learning.settings import LearningSettings
from ..core.modes import report_row
from ..experiments.paper_results import CircleRuns, MODES, PaperResults, SCurveRuns
from ..experiments.paper_tables import TABLE3_ORDER

MODE_ORDER = MODES   # one order of the compared methods: experiments/paper_results.py
# Labels, colours and line styles per mode: the mode table's (core/modes.py), so that a mode
# looks the same in every figure.
# A circularity-test screen shows few traces.
POLAR_MODES = ('none', 'dob_paper', 'dob', 'pulse', 'feedforward')

INDICATOR_SHORT = {
    'contour_error_peak_um': 'contour peak',
    'tracking_error_abs_mean_um': '|e| mean',
    'tracking_error_abs_peak_um': '|e| peak',
    'tracking_error_rms_um': 'e RMS',
}
# The core's default T_m and J_r, used when the results omit them.
DEFAULT_MONITORING_TIME_S = LearningSettings().monitoring_time_s
DEFAULT_REQUIRED_J_UM = LearningSettings().required_J_m * 1e6


# ---------------------------------------------------------------------------- helpers

def find_setting(tree, keys: tuple, default=None):
    """
    Return the first value under any of ``keys`` in a nested settings dict.

    The walk is sorted, so the answer does not depend on insertion order.
    """
    if isinstance(tree, Mapping):
        for key in keys:
            if key in tree and not isinstance(tree[key], Mapping):
                return tree[key]
        for key in sorted(tree, key=str):
            found = find_setting(tree[key], keys, None)
            if found is not None:
                return found
    return default


def monitoring_time_s(results: PaperResults) -> float:
    value = number(find_setting(results.settings or {}, ('monitoring_time_s',)))
    return value if math.isfinite(value) and value > 0.0 else DEFAULT_MONITORING_TIME_S


def entry_monitoring_time_s(entry: CircleRuns | SCurveRuns, default_s: float) -> float:
    """Return the Tm an entry's indicators used (reconstructed from its uncompensated run)."""
    none = entry.modes.get('none') or {}
    value = number(none.get('x_monitoring_time_s'))
    return value if math.isfinite(value) and value > 0.0 else default_s


def required_J_um(results: PaperResults) -> tuple[float, bool]:
    """(J_r in um, whether it came from the results rather than the core default)."""
    tv = results.time_varying.to_dict() if results.time_varying is not None else {}
    for source in (results.flow or {}, tv, results.settings or {}):
        v = number(find_setting(source, ('required_J_um', 'J_r_um')))
        if math.isfinite(v) and v > 0.0:
            return v, True
        v = number(find_setting(source, ('required_J_m',)))
        if math.isfinite(v) and v > 0.0:
            return v * M_TO_UM, True
    return DEFAULT_REQUIRED_J_UM, False


def _modes_present(records: Mapping, prefix: str, modes=MODE_ORDER) -> list[tuple[str, object]]:
    return [(m, records[f'{prefix}_{m}']) for m in modes if f'{prefix}_{m}' in records]


def _first_reversal(record, axis: str):
    revs = record.reversals_of(axis)
    return (revs[0], len(revs)) if revs else (None, 0)


def _window_trace(record, axis: str, reversal, before_s: float, after_s: float):
    """(time in ms relative to the reversal, tracking error in um) around one reversal."""
    t = np.asarray(record.time_s, dtype=float)
    e = np.asarray(record.tracking_error_m(axis), dtype=float) * M_TO_UM
    t0 = float(reversal.time_s)
    sel = (t >= t0 - before_s) & (t <= t0 + after_s)
    return (t[sel] - t0) * 1e3, e[sel]


def _nice_step(value: float) -> float:
    """Smallest 1-2-5 number >= value (scale per division)."""
    if not value > 0.0 or not math.isfinite(value):
        return 1.0
    exponent = math.floor(math.log10(value))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        step = mantissa * 10.0 ** exponent
        if step >= value * (1.0 - 1e-12):
            return step
    return 10.0 ** (exponent + 1)


# ---------------------------------------------------------------------------- 1. polar

POLAR_REFERENCE_DIVISIONS = 4.0   # radius of the reference circle on screen, in divisions
POLAR_HALF_RANGE_DIVISIONS = 3.0  # the largest error shown is this many divisions


def circle_polar(path: str, feed_mm_min: float, radius_mm: float | None,
                 mode_records: list) -> str:
    """Radial error magnified on a circularity-test screen: r_plot = R_ref + gain (r - R)."""
    traces = []
    for mode, rec in mode_records:
        xc, yc = rec.get('x', 'position_command_m'), rec.get('y', 'position_command_m')
        center, fitted_r = fit_circle_lsq(xc, yc)
        radius_m = float(radius_mm) * 1e-3 if radius_mm else fitted_r
        xf = rec.get('x', 'position_feedback_m') - center[0]
        yf = rec.get('y', 'position_feedback_m') - center[1]
        err_um = (np.hypot(xf, yf) - radius_m) * M_TO_UM
        traces.append((mode, np.arctan2(yf, xf), err_um, radius_m))
    biggest = max(float(np.max(np.abs(e))) for _, _, e, _ in traces)
    um_per_div = _nice_step(biggest / POLAR_HALF_RANGE_DIVISIONS)
    ref = POLAR_REFERENCE_DIVISIONS

    fig = new_figure(6.2, 6.6)
    ax = fig.add_axes((0.08, 0.14, 0.84, 0.76), projection='polar')
    full = np.linspace(0.0, 2.0 * math.pi, 721)
    ax.plot(full, np.full_like(full, ref), color='black', linewidth=1.0,
            label='reference circle (nominal R)')
    for mode, theta, err_um, _ in traces:
        row = report_row(mode)
        ax.plot(theta, ref + err_um / um_per_div, color=row.colour, linestyle=row.linestyle,
                linewidth=1.1, label=row.label)
    # The circle starts and stops at rest at one angle; the speed ramps leave a feature there
    # that is no reversal glitch, so say where it is.
    rec0 = mode_records[0][1]
    cx0, cy0 = fit_circle_lsq(rec0.get('x', 'position_command_m'),
                              rec0.get('y', 'position_command_m'))[0]
    start = math.atan2(float(rec0.get('y', 'position_command_m')[0]) - cy0,
                       float(rec0.get('x', 'position_command_m')[0]) - cx0)
    ax.annotate('start/stop', xy=(start, ref + POLAR_HALF_RANGE_DIVISIONS),
                xytext=(start, ref + POLAR_HALF_RANGE_DIVISIONS + 0.35), ha='center',
                va='center', fontsize=7, color='#555555',
                arrowprops={'arrowstyle': '->', 'color': '#555555', 'linewidth': 0.8})
    ticks = np.arange(ref - POLAR_HALF_RANGE_DIVISIONS, ref + POLAR_HALF_RANGE_DIVISIONS + 0.5)
    ax.set_rlim(0.0, ref + POLAR_HALF_RANGE_DIVISIONS + 0.6)
    ax.set_rticks(ticks)
    ax.set_yticklabels([f'{(t - ref) * um_per_div:+g}' if t != ref else '0' for t in ticks],
                       fontsize=7)
    ax.set_rlabel_position(112.5)
    ax.set_thetagrids(range(0, 360, 45))
    radius_shown = traces[0][3] * 1e3
    ax.set_title(f'Circular test R = {radius_shown:g} mm, F = {feed_label(feed_mm_min)} mm/min'
                 ' (radial error magnified)', pad=14)
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.04), ncol=2, frameon=False)
    fig.text(0.5, 0.015,
             f'scale: {um_per_div:g} µm per division (radial ticks: r - R in µm); '
             f'r_plot = R_ref + gain (r - R), reference circle = nominal R',
             ha='center', fontsize=8)
    return save_png(fig, path)


# ---------------------------------------------------------------------------- 2./3. tracking

def _tracking_panel(ax, mode_records, axis: str, tm_s: float) -> str:
    """Draw one reversal's tracking error per mode; returns a title fragment."""
    info = ''
    for mode, rec in mode_records:
        rev, count = _first_reversal(rec, axis)
        if rev is None:
            continue
        t_ms, e_um = _window_trace(rec, axis, rev, 0.25 * tm_s, 1.25 * tm_s)
        row = report_row(mode)
        ax.plot(t_ms, e_um, color=row.colour, linestyle=row.linestyle, label=row.label)
        if not info:
            sign = '+' if rev.direction > 0 else '-'
            info = (f'estimated a = {rev.reverse_acceleration_m_s2 * 1e3:.3g} mm/s², new '
                    f'direction {sign}' + (f', first of {count}' if count > 1 else ''))
    ax.axvspan(0.0, tm_s * 1e3, color='#ffd54f', alpha=0.25, linewidth=0,
               label=f'monitoring time T_m = {tm_s * 1e3:g} ms')
    ax.axhline(0.0, color='black', linewidth=0.6)
    ax.set_xlabel('time from the reversal (ms)')
    ax.set_ylabel(f'{axis.upper()} tracking error (µm)')
    return info


def reversal_tracking(path: str, feed_mm_min: float, mode_records: list, tm_s: float) -> str:
    """Draw the paper's Figures 9-10: tracking error around the X and the Y reversal per mode."""
    fig = new_figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    for ax, axis in zip(axes, ('x', 'y')):
        info = _tracking_panel(ax, mode_records, axis, tm_s)
        ax.set_title(f'{axis.upper()} reversal' + (f' ({info})' if info else ' (none recorded)'),
                     fontsize=9)
    axes[0].legend(loc='best')
    fig.suptitle(f'Tracking error at the reversals, circle F = {feed_label(feed_mm_min)} mm/min')
    fig.tight_layout()
    return save_png(fig, path)


def s_curve_tracking(path: str, entry: SCurveRuns, mode_records: list, tm_s: float) -> str:
    """Draw the paper's Figure 11: tracking error around the reversal of one S-curve per mode."""
    axis = entry.axis
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    info = _tracking_panel(ax, mode_records, axis, tm_s)
    ax.legend(loc='best')
    a, v, d = entry.acceleration_mm_s2, entry.velocity_mm_s, entry.distance_mm
    ax.set_title(f'S-curve {entry.name} on {axis.upper()}: a = {a:g} mm/s², '
                 f'v = {v:g} mm/s, d = {d:g} mm\n' + (info or 'no reversal recorded'),
                 fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)


# ---------------------------------------------------------------------------- 4. bars

def indicator_bars(path: str, circles: list[CircleRuns]) -> str:
    """Draw grouped bars of the eight indicators per method, one panel per circle feed."""
    n = len(circles)
    ncols = 1 if n == 1 else 2
    nrows = int(math.ceil(n / ncols))
    fig = new_figure(6.0 * ncols, 3.4 * nrows + 0.6)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    keys = [f'{axis}_{k}' for axis in ('x', 'y') for k in TABLE3_ORDER]
    labels = [f'{k[0].upper()} {INDICATOR_SHORT[k[2:]]}' for k in keys]
    handles = {}
    for ax, entry in zip(axes, circles):
        modes = [m for m in MODE_ORDER if m in entry.modes]
        width = 0.8 / max(len(modes), 1)
        x = np.arange(len(keys))
        for j, mode in enumerate(modes):
            vals = [number(entry.modes[mode].get(k)) for k in keys]
            # A missing value draws no bar (NaN height) rather than a misleading zero.
            bars = ax.bar(x - 0.4 + (j + 0.5) * width, vals, width,
                          color=report_row(mode).colour, label=report_row(mode).label)
            handles.setdefault(mode, bars)
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=35, ha='right')
        ax.set_ylabel('indicator (µm)')
        ax.set_title(f'circle R = {entry.radius_mm:g} mm, '
                     f'F = {feed_label(entry.feed_mm_min)} mm/min')
        ax.grid(axis='x', visible=False)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.legend([handles[m] for m in MODE_ORDER if m in handles],
               [report_row(m).label for m in MODE_ORDER if m in handles],
               loc='upper center', ncol=min(len(handles), 5), frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))
    return save_png(fig, path)


# ---------------------------------------------------------------------------- all

def write_figures(out_dir: str, results: PaperResults, records: Mapping,
                  progress: Callable | None = None) -> tuple[dict, list]:
    """
    Draw every figure the inputs allow.

    Return ({file name: path}, [notes on what is missing or failed]); a figure that fails is
    reported, not raised, so that the rest of a long run's report still gets written.
    """
    files: dict = {}
    notes: list = []
    tm_s = monitoring_time_s(results)
    records = records or {}

    def attempt(name: str, draw: Callable, *args):
        path = os.path.join(out_dir, name)
        try:
            styled(draw, path, *args)
        except Exception as exc:  # noqa: BLE001 - keep the report; say what broke
            notes.append(f'figure {name} not drawn: {type(exc).__name__}: {exc}')
            return
        files[name] = path
        if progress is not None:
            progress(f'wrote {path}')

    circles = list(results.circle or [])
    for entry in circles:
        feed = entry.feed_mm_min
        prefix = f'circle_F{feed_label(feed)}'
        polar_recs = _modes_present(records, prefix, POLAR_MODES)
        if polar_recs:
            attempt(f'circle_polar_F{feed_label(feed)}.png', circle_polar, feed,
                    entry.radius_mm, polar_recs)
        else:
            notes.append(f'no records {prefix}_<mode>: circle_polar_F{feed_label(feed)}.png '
                         'not drawn')
        recs = _modes_present(records, prefix)
        if recs:
            attempt(f'reversal_tracking_F{feed_label(feed)}.png', reversal_tracking, feed,
                    recs, entry_monitoring_time_s(entry, tm_s))
        else:
            notes.append(f'no records {prefix}_<mode>: reversal_tracking_F{feed_label(feed)}'
                         '.png not drawn')
    for entry in results.s_curve or []:
        name = entry.name
        recs = _modes_present(records, f's_curve_{name}')
        if recs:
            attempt(f's_curve_tracking_{name}.png', s_curve_tracking, entry, recs,
                    entry_monitoring_time_s(entry, tm_s))
        else:
            notes.append(f'no records s_curve_{name}_<mode>: s_curve_tracking_{name}.png '
                         'not drawn')
    if results.dob_bandwidth_sweep:
        attempt('dob_bandwidth_sweep.png', dob_bandwidth_sweep, results.dob_bandwidth_sweep)
    tv = results.time_varying
    functions = (results.learning or {}).get('functions')
    if functions and functions.get('channels'):
        attempt('learned_functions.png', learned_functions, functions,
                tv.functions_after_relearning if tv is not None else None)
    else:
        notes.append('no learned functions in results: learned_functions.png not drawn')
    if results.controls and functions and functions.get('channels'):
        from .controls_report import figure as controls_figure
        attempt('controls_characteristics.png', controls_figure, results.controls, functions)
    if circles:
        attempt('indicator_bars.png', indicator_bars, circles)
    if tv is not None and tv.j_trace:
        jr, given = required_J_um(results)
        attempt('j_trace.png', j_trace, tv, jr, given)
    else:
        notes.append('no time-varying J trace in results: j_trace.png not drawn')
    return files, notes
