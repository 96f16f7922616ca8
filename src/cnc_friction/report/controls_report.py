"""The report's section "Carried to a control" and its figure (issue 20)."""
from __future__ import annotations

from collections.abc import Mapping
import math

import numpy as np

from ..core import controls
from ..core.modes import mode as mode_row
from ..experiments.controls_carried import cell_rows, RIVAL

# Why each structure loses against the free functions A(a), T(a) (what it cannot hold).
WHY = {
    'sinumerik': 'one time constant for every acceleration, per axis (the learned duration '
                 'T(a) varies); the amplitude only through four straight segments; a step at '
                 'the reversal decaying, not a trapezoid',
    'heidenhain': 'one width for every acceleration; the time offset is a velocity, so the '
                  'time of the maximum (offset / a) changes as 1/a; the area only linear in a; '
                  'half the parabola acts before the reversal at offset 0',
    'fagor': 'one amplitude and one duration for every acceleration (per axis)',
    'isg': 'a current by velocity, not by reverse acceleration: on other radii the same '
           'velocity has another acceleration; a linear build-up over travel',
}


def _f(v, digits=2) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{v:.{digits}f}'


def _by_axis(values) -> dict:
    """Return {axis: values}: a per-axis control's {'x', 'y'}, else {'both': values}."""
    if isinstance(values, Mapping) and set(values) == set(controls.AXES):
        return dict(values)
    return {'both': values or {}}


def _values_table(carried: Mapping) -> list:
    out = ['| control | axis | parameter | fitted | learned | unit |',
           '|---|---|---|---|---|---|']
    for c, fitted in carried.get('fitted', {}).items():
        learned = _by_axis(carried.get('learned', {}).get(c, {}))
        for axis, fit in _by_axis(fitted).items():
            got = learned.get(axis, learned.get('both', {}))
            for name, v in fit.items():
                unit = controls.EXPORT[c][name][2]
                out.append(f'| {c} | {axis} | {name} | {_plain(v)} | {_plain(got.get(name))} '
                           f'| {unit} |')
    return out


def _plain(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, list):
        return '[' + ', '.join(f'{x:.4g}' for x in v) + ']'
    return str(v)


def markdown(carried: Mapping | None) -> list:
    """Return the section as Markdown lines (none when the run did not carry anything)."""
    if not carried or not carried.get('cells'):
        return []
    rows = cell_rows(carried)
    controls_run = list(carried.get('learned', {}))
    out = ['## Carried to a control', '',
           "Each control's own law (docs/method-controls.md) with values fitted to the learned "
           'functions (least squares) and learned on the machine by the bracket search '
           f"(experiments/controls.py), on the {carried.get('machine')} machine. Peak: the "
           'larger of the peak contour and absolute peak tracking errors (um); reduction: the '
           'smallest of the indicators against none. The pulse laws are compared with `pulse`, '
           'ISG with `feedforward` (the free functions they are carried from).', '',
           '| control | learning trials | machine time (s) |', '|---|---|---|']
    for c in controls_run:
        st = carried['learning'][c]
        out.append(f"| {c} | {st['trials']} | {st['machine_time_s']:.1f} |")
    out += ['', 'Values:', ''] + _values_table(carried) + ['']
    head = ['none', 'pulse', 'feedforward'] + [f'{c} {h}' for c in controls_run
                                               for h in ('fitted', 'learned')]
    out += ['| cell | axis | ' + ' | '.join(head) + ' |', '|---|---|' + '---|' * len(head)]
    by = {(r['cell'], r['axis'], r['mode']): r for r in rows}
    for cell in carried['cells']:
        for axis in cell['axes']:
            vals = []
            for m in head:
                r = by.get((cell['cell'], axis, m))
                vals.append('-' if r is None else (
                    f"{_f(r['peak_um'])}" if m == 'none' else
                    f"{_f(r['peak_um'])} ({100 * r['min_reduction']:.0f} %)"))
            out.append(f"| {cell['cell']} | {axis} | " + ' | '.join(vals) + ' |')
    out += ['', '| control | learned at least as good as fitted (cells) | smallest reduction: '
            'fitted / learned / free functions | largest peak loss against the free functions '
            '(um): fitted / learned | what the structure loses, and why |',
            '|---|---|---|---|---|']
    for c, s in carried.get('summary', {}).items():
        w = s['worst_reduction']
        loss = {h: max((r['worst_peak_loss_um'] for r in rows if r['mode'] == f'{c} {h}'
                        and math.isfinite(r['worst_peak_loss_um'])), default=math.nan)
                for h in ('fitted', 'learned')}
        out.append(f"| {c} | {s['learned_at_least_as_good_cells']} of {s['cells']} | "
                   f"{100 * w['fitted']:.0f} % / {100 * w['learned']:.0f} % / "
                   f"{100 * w[RIVAL[c]]:.0f} % | {_f(loss['fitted'])} / {_f(loss['learned'])} | "
                   f'{WHY[c]} |')
        if s['not_as_good']:
            out.append('| | not as good: ' + ', '.join(
                f"{b['cell']} {b['axis']} ({_f(b['learned_peak_um'])} against "
                f"{_f(b['fitted_peak_um'])})" for b in s['not_as_good']) + ' | | | |')
    return out + ['']


# -- the figure ----------------------------------------------------------------------------
def law_characteristic(control: str, values: Mapping, grid, ts: float = 1.0e-3):
    """Return (peak amplitude m/s, equivalent duration s) of a pulse law over ``grid``."""
    p = controls.CONTROL_PARAMS[control](**values)
    peaks, durations = [], []
    for a in grid:
        lo, hi = controls.pulse_window_s(control, p, a)
        t = np.arange(math.floor(lo / ts), math.ceil(hi / ts) + 1) * ts
        v = np.asarray(controls.pulse_m_s(control, p, a, 1, t), dtype=float)
        peak = float(np.abs(v).max()) if v.size else 0.0
        peaks.append(peak)
        durations.append(float(v.sum() * ts / peak) if peak > 0.0 else math.nan)
    return np.array(peaks), np.array(durations)


def figure(path: str, carried: Mapping, functions: Mapping) -> str:
    """
    Draw the learned A(a), T(a) against each pulse law's characteristic, fitted and learned.

    ``functions``: the learned pulse functions as the results keep them. A law's duration is
    its equivalent one: area / peak + Tr, which is T for the trapezoid.
    """
    from .figure_style import new_figure, save_png
    from ..core.learning.trials import learned_pulse_functions
    from ..core.learning.types import LearnedFunctions
    learned = LearnedFunctions.from_dict(functions)
    pulse_functions = learned_pulse_functions(learned)
    rise_time_s = learned.rise_time_s
    s = carried.get('settings', {})
    grid = np.geomspace(s.get('a_min_m_s2', 0.002) / 1.5, s.get('a_max_m_s2', 0.12) * 1.5, 60)
    fig = new_figure(9.0, 3.6)
    ax_a, ax_t = fig.subplots(1, 2)
    for ch in pulse_functions.channels():
        amp, dur = pulse_functions.amplitude[ch], pulse_functions.duration[ch]
        label = f'learned pulse {ch[0]}'
        ax_a.plot(grid * 1e3, [1e3 * float(amp(a)) for a in grid], 'k-', lw=1.5, label=label,
                  alpha=0.5 if ch[0] == 'y' else 1.0)
        ax_t.plot(grid * 1e3, [1e3 * float(dur(a)) for a in grid], 'k-', lw=1.5, label=label,
                  alpha=0.5 if ch[0] == 'y' else 1.0)
    for c in ('sinumerik', 'heidenhain', 'fagor'):
        row = mode_row(c)
        for how, style in (('fitted', '--'), ('learned', '-')):
            values = carried.get(how, {}).get(c)
            if values is None:
                continue
            for axis, v in _by_axis(values).items():
                peak, eq = law_characteristic(c, v, grid)
                label = f'{row.summary_label} {how}' + ('' if axis == 'both' else f' {axis}')
                alpha = 0.5 if axis == 'y' else 1.0
                ax_a.plot(grid * 1e3, peak * 1e3, style, color=row.colour, label=label,
                          alpha=alpha)
                ax_t.plot(grid * 1e3, (eq + rise_time_s) * 1e3, style, color=row.colour,
                          label=label, alpha=alpha)
    for ax, what in ((ax_a, 'amplitude (mm/s)'), (ax_t, 'duration (ms)')):
        ax.set_xscale('log')
        ax.set_xlabel('reverse acceleration (mm/s^2)')
        ax.set_ylabel(what)
    ax_t.legend(fontsize=6, loc='best')
    fig.suptitle("Learned pulse against each control's law (equivalent duration: area / "
                 'peak + Tr)', fontsize=9)
    return save_png(fig, path)
