"""
The report's figures (PNG, 150 dpi), drawn from the experiment results and servo records.

Every figure is built on its own matplotlib Figure with the Agg canvas (no pyplot state, so
repeated reports in one process neither leak nor share settings) under one fixed style, and
saved without the Software metadata: the same input gives the same bytes.

People read micrometres, milliseconds, mm/s, mm/s^2 and mm/min; the records are SI.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
import math
import os

import matplotlib

matplotlib.use('Agg')  # files only; never open a window (headless runs, CI)

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from .paper import MODES  # noqa: E402
from .paper_tables import TABLE3_ORDER  # noqa: E402
from ..core.duration_function import DurationFunction  # noqa: E402
from ..core.grnn import GRNN  # noqa: E402
from ..core.indicators import fit_circle_lsq  # noqa: E402
from ..core.learning.settings import LearningSettings  # noqa: E402
from ..core.modes import report_row  # noqa: E402

DPI = 150
M_TO_UM = 1e6

MODE_ORDER = MODES   # one order of the compared methods: experiments/paper.py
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
CHANNEL_COLORS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b')

# One explicit style: defaults of this matplotlib plus these, nothing from a user rc file.
STYLE = {
    'font.family': 'DejaVu Sans',
    'font.size': 9.0,
    'axes.titlesize': 10.0,
    'axes.labelsize': 9.0,
    'legend.fontsize': 8.0,
    'xtick.labelsize': 8.0,
    'ytick.labelsize': 8.0,
    'axes.grid': True,
    'grid.alpha': 0.35,
    'grid.linewidth': 0.6,
    'lines.linewidth': 1.3,
    'lines.markersize': 5.0,
    'savefig.dpi': DPI,
    'svg.hashsalt': 'cnc_friction',
    'image.cmap': 'viridis',
}

DEFAULT_MONITORING_TIME_S = 0.2   # the core's default T_m, used when settings omit it
# The core's default J_r, used when results omit it.
DEFAULT_REQUIRED_J_UM = LearningSettings().required_J_m * 1e6


# ---------------------------------------------------------------------------- helpers

def feed_label(feed_mm_min) -> str:
    """500.0 -> "500"; a non-integral feed keeps its decimals (file and record names)."""
    f = float(feed_mm_min)
    return str(int(round(f))) if abs(f - round(f)) < 1e-9 else f'{f:g}'


def number(value) -> float:
    """Return a plain float; None (JSON null) and non-numbers become NaN."""
    if value is None or isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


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


def monitoring_time_s(results: Mapping) -> float:
    value = number(find_setting(results.get('settings') or {}, ('monitoring_time_s',)))
    return value if math.isfinite(value) and value > 0.0 else DEFAULT_MONITORING_TIME_S


def entry_monitoring_time_s(entry: Mapping, default_s: float) -> float:
    """Return the Tm an entry's indicators used (reconstructed from its uncompensated run)."""
    none = (entry.get('modes') or {}).get('none') or {}
    value = number(none.get('x_monitoring_time_s'))
    return value if math.isfinite(value) and value > 0.0 else default_s


def required_J_um(results: Mapping) -> tuple[float, bool]:
    """(J_r in um, whether it came from the results rather than the core default)."""
    tv = results.get('time_varying') or {}
    for source in (results.get('flow') or {}, tv, results.get('settings') or {}):
        v = number(find_setting(source, ('required_J_um', 'J_r_um')))
        if math.isfinite(v) and v > 0.0:
            return v, True
        v = number(find_setting(source, ('required_J_m',)))
        if math.isfinite(v) and v > 0.0:
            return v * M_TO_UM, True
    return DEFAULT_REQUIRED_J_UM, False


def _figure(width_in: float, height_in: float, **kwargs) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, **kwargs)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str) -> str:
    # No Software/creation metadata: identical input must give identical files.
    fig.savefig(path, dpi=DPI, format='png', metadata={'Software': None})
    return path


def _styled(draw: Callable, *args, **kwargs):
    with matplotlib.rc_context(STYLE):
        return draw(*args, **kwargs)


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


def _finite_points(xs, ys) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([number(v) for v in (xs or [])], dtype=float)
    y = np.array([number(v) for v in (ys or [])], dtype=float)
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0.0)
    return x[keep], y[keep]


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

    fig = _figure(6.2, 6.6)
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
    return _save(fig, path)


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
    fig = _figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    for ax, axis in zip(axes, ('x', 'y')):
        info = _tracking_panel(ax, mode_records, axis, tm_s)
        ax.set_title(f'{axis.upper()} reversal' + (f' ({info})' if info else ' (none recorded)'),
                     fontsize=9)
    axes[0].legend(loc='best')
    fig.suptitle(f'Tracking error at the reversals, circle F = {feed_label(feed_mm_min)} mm/min')
    fig.tight_layout()
    return _save(fig, path)


def s_curve_tracking(path: str, entry: Mapping, mode_records: list, tm_s: float) -> str:
    """Draw the paper's Figure 11: tracking error around the reversal of one S-curve per mode."""
    axis = str(entry.get('axis', 'x'))
    fig = _figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    info = _tracking_panel(ax, mode_records, axis, tm_s)
    ax.legend(loc='best')
    a, v, d = (number(entry.get(k)) for k in ('acceleration_mm_s2', 'velocity_mm_s',
                                              'distance_mm'))
    ax.set_title(f"S-curve {entry.get('name', '?')} on {axis.upper()}: a = {a:g} mm/s², "
                 f'v = {v:g} mm/s, d = {d:g} mm\n' + (info or 'no reversal recorded'),
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------- 4. functions

def learned_functions(path: str, functions: Mapping, relearned: Mapping | None = None) -> str:
    """
    Draw the paper's Figure 7: (a) optimal pulse duration function, (b) amplitude array + GRNN.

    relearned: functions after the time-varying case's relearning, drawn dashed (curves
    only) so the change the friction step caused can be seen against the first learning.
    """
    channels = functions.get('channels') or {}
    again = (relearned or {}).get('channels') or {}
    fig = _figure(10.0, 5.6)
    ax_d, ax_a = fig.subplots(1, 2)
    all_a = []
    for ch in sorted(channels):
        c = channels[ch]
        for key in ('duration_accelerations_m_s2', 'optimal_accelerations_m_s2',
                    'coarse_accelerations_m_s2'):
            all_a.extend(v for v in (number(x) for x in c.get(key) or []) if v > 0.0)
        for fn in ('duration_function', 'amplitude_function'):
            all_a.extend(v for v in (number(x) for x in
                                     (c.get(fn) or {}).get('points_acceleration_m_s2') or [])
                         if v > 0.0)
    lo, hi = (min(all_a), max(all_a)) if all_a else (1e-3, 1e-1)
    grid = np.geomspace(lo / 1.5, hi * 1.5, 300)   # a little beyond the learned range

    for i, ch in enumerate(sorted(channels)):
        c = channels[ch]
        color = CHANNEL_COLORS[i % len(CHANNEL_COLORS)]
        name = f'{ch[0].upper()}{ch[1:]}' if ch else '?'
        params = c.get('duration_function')
        if params:
            df = DurationFunction.from_parameters(dict(params))
            ax_d.plot(grid * 1e3, np.asarray(df(grid)) * 1e3, color=color,
                      label=f'{name}: optimal pulse duration function')
        a, t = _finite_points(c.get('duration_accelerations_m_s2'), c.get('optimal_durations_s'))
        ax_d.plot(a * 1e3, t * 1e3, 'o', color=color, markerfacecolor='white',
                  label=f'{name}: duration learning points')
        params = c.get('amplitude_function')
        if params:
            g = GRNN.from_parameters(dict(params))
            ax_a.plot(grid * 1e3, np.asarray(g(grid)) * 1e3, color=color,
                      label=f'{name}: GRNN (optimal pulse amplitude function)')
        a, amp = _finite_points(c.get('optimal_accelerations_m_s2'),
                                c.get('optimal_amplitudes_m_s'))
        ax_a.plot(a * 1e3, amp * 1e3, 'o', color=color,
                  label=f'{name}: optimal pulse amplitude array')
        a, amp = _finite_points(c.get('coarse_accelerations_m_s2'), c.get('coarse_amplitudes_m_s'))
        if a.size:
            ax_a.plot(a * 1e3, amp * 1e3, 'x', color=color, alpha=0.7,
                      label=f'{name}: coarse amplitude array')
        r = again.get(ch) or {}
        if r.get('duration_function'):
            df = DurationFunction.from_parameters(dict(r['duration_function']))
            ax_d.plot(grid * 1e3, np.asarray(df(grid)) * 1e3, color=color, linestyle='--',
                      label=f'{name}: after relearning')
        if r.get('amplitude_function'):
            g = GRNN.from_parameters(dict(r['amplitude_function']))
            ax_a.plot(grid * 1e3, np.asarray(g(grid)) * 1e3, color=color, linestyle='--',
                      label=f'{name}: after relearning')
    for ax in (ax_d, ax_a):
        ax.set_xscale('log')
        ax.set_xlabel('reverse acceleration (mm/s², log scale)')
        # Below the axes: the curves span the whole panel, any inside spot hides some.
        ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=7,
                  frameon=False)
    ax_d.set_ylabel('pulse duration (ms)')
    ax_a.set_ylabel('pulse amplitude (mm/s)')
    ax_d.set_title('(a) optimal pulse duration function')
    ax_a.set_title('(b) optimal pulse amplitude array and function')
    learner = functions.get('learner', '?')
    fig.suptitle(f'Learned pulse characteristic functions (learner: {learner}, '
                 f"{functions.get('trial_count', '?')} trials)")
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------- 5. bars

def indicator_bars(path: str, circles: list) -> str:
    """Draw grouped bars of the eight indicators per method, one panel per circle feed."""
    n = len(circles)
    ncols = 1 if n == 1 else 2
    nrows = int(math.ceil(n / ncols))
    fig = _figure(6.0 * ncols, 3.4 * nrows + 0.6)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    keys = [f'{axis}_{k}' for axis in ('x', 'y') for k in TABLE3_ORDER]
    labels = [f'{k[0].upper()} {INDICATOR_SHORT[k[2:]]}' for k in keys]
    handles = {}
    for ax, entry in zip(axes, circles):
        modes = [m for m in MODE_ORDER if m in (entry.get('modes') or {})]
        width = 0.8 / max(len(modes), 1)
        x = np.arange(len(keys))
        for j, mode in enumerate(modes):
            vals = [number(entry['modes'][mode].get(k)) for k in keys]
            # A missing value draws no bar (NaN height) rather than a misleading zero.
            bars = ax.bar(x - 0.4 + (j + 0.5) * width, vals, width,
                          color=report_row(mode).colour, label=report_row(mode).label)
            handles.setdefault(mode, bars)
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=35, ha='right')
        ax.set_ylabel('indicator (µm)')
        ax.set_title(f"circle R = {number(entry.get('radius_mm')):g} mm, "
                     f"F = {feed_label(entry.get('feed_mm_min', 0))} mm/min")
        ax.grid(axis='x', visible=False)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.legend([handles[m] for m in MODE_ORDER if m in handles],
               [report_row(m).label for m in MODE_ORDER if m in handles],
               loc='upper center', ncol=min(len(handles), 5), frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))
    return _save(fig, path)


# ---------------------------------------------------------------------------- 6. J trace

EVENT_STYLE = {'friction step': ('#d62728', '--'), 'learning necessary': ('#ff7f0e', '-.'),
               'relearned': ('#2ca02c', ':')}


def j_trace(path: str, time_varying: Mapping, jr_um: float, jr_given: bool) -> str:
    """J per reversal through the time-varying case, with J_r and the events marked."""
    rows = list(time_varying.get('j_trace') or [])
    idx = np.array([number(r.get('index', i)) for i, r in enumerate(rows)], dtype=float)
    fig = _figure(8.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    for key, color, label in (('J_x_um', '#1f77b4', 'J at X reversals'),
                              ('J_y_um', '#ff7f0e', 'J at Y reversals')):
        vals = np.array([number(r.get(key)) for r in rows], dtype=float)
        # Each row carries J of one axis only (null for the other): join an axis' own points.
        keep = np.isfinite(vals) & np.isfinite(idx)
        if np.any(keep):
            ax.plot(idx[keep], vals[keep], marker='.', color=color, label=label)
    ax.axhline(jr_um, color='black', linewidth=1.0,
               label=f'J_r = {jr_um:g} µm' + ('' if jr_given else ' (core default)'))
    seen = set()
    for i, r in zip(idx, rows):
        event = str(r.get('event') or '')
        if not event:
            continue
        color, style = EVENT_STYLE.get(event, ('#555555', '--'))
        ax.axvline(i, color=color, linestyle=style, linewidth=1.2,
                   label=event if event not in seen else None)
        seen.add(event)
    step = time_varying.get('step') or {}
    scale = number(step.get('step_coulomb_scale'))
    ax.set_xlabel('reversal number')
    ax.set_ylabel('evaluation function J (µm)')
    ax.set_ylim(bottom=0.0)
    ax.set_title('Online monitoring through a friction step'
                 + (f' (Coulomb friction x {scale:g})' if math.isfinite(scale) else ''))
    ax.legend(loc='best')
    fig.tight_layout()
    return _save(fig, path)


def dob_bandwidth_sweep(path: str, sweep: Mapping) -> str:
    """Glitch reduction against the observer's bandwidth at each feed, dob and dob_paper marked."""
    g = [number(v) for v in sweep.get('g_rad_s') or []]
    fig = _figure(6.4, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for label, row in (sweep.get('by_feed') or {}).items():
        ax.semilogx(g, [number(v) for v in row['reduction_pct']], marker='o', markersize=3,
                    label=f'F = {label} mm/min')
    for key, name, style in (('dob_g_rad_s', 'dob (stated rule)', '-'),
                             ('dob_paper_g_rad_s', 'dob_paper (calibrated to WDOB)', '--')):
        v = number(sweep.get(key))
        if math.isfinite(v):
            ax.axvline(v, color='#333333', linestyle=style, linewidth=1.0,
                       label=f'{name}: {v:.0f} rad/s')
    ax.set_xlabel('observer bandwidth g (rad/s)')
    ax.set_ylabel('X peak contour error reduction vs none (%)')
    ax.set_title('Disturbance observer: glitch reduction against bandwidth (R = 25 mm)')
    ax.legend(loc='upper left')
    return _save(fig, path)


# ---------------------------------------------------------------------------- all

def write_figures(out_dir: str, results: Mapping, records: Mapping,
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
            _styled(draw, path, *args)
        except Exception as exc:  # noqa: BLE001 - keep the report; say what broke
            notes.append(f'figure {name} not drawn: {type(exc).__name__}: {exc}')
            return
        files[name] = path
        if progress is not None:
            progress(f'wrote {path}')

    circles = list(results.get('circle') or [])
    for entry in circles:
        feed = entry.get('feed_mm_min')
        prefix = f'circle_F{feed_label(feed)}'
        polar_recs = _modes_present(records, prefix, POLAR_MODES)
        if polar_recs:
            attempt(f'circle_polar_F{feed_label(feed)}.png', circle_polar, feed,
                    entry.get('radius_mm'), polar_recs)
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
    for entry in results.get('s_curve') or []:
        name = str(entry.get('name', '?'))
        recs = _modes_present(records, f's_curve_{name}')
        if recs:
            attempt(f's_curve_tracking_{name}.png', s_curve_tracking, entry, recs,
                    entry_monitoring_time_s(entry, tm_s))
        else:
            notes.append(f'no records s_curve_{name}_<mode>: s_curve_tracking_{name}.png '
                         'not drawn')
    if results.get('dob_bandwidth_sweep'):
        attempt('dob_bandwidth_sweep.png', dob_bandwidth_sweep, results['dob_bandwidth_sweep'])
    functions = (results.get('learning') or {}).get('functions')
    if functions and functions.get('channels'):
        attempt('learned_functions.png', learned_functions, functions,
                (results.get('time_varying') or {}).get('functions_after_relearning'))
    else:
        notes.append('no learned functions in results: learned_functions.png not drawn')
    if results.get('controls') and functions and functions.get('channels'):
        from .controls_report import figure as controls_figure
        attempt('controls_characteristics.png', controls_figure, results['controls'], functions)
    if circles:
        attempt('indicator_bars.png', indicator_bars, circles)
    tv = results.get('time_varying')
    if tv and tv.get('j_trace'):
        jr, given = required_J_um(results)
        attempt('j_trace.png', j_trace, tv, jr, given)
    else:
        notes.append('no time-varying J trace in results: j_trace.png not drawn')
    return files, notes
