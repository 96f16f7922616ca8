"""
Carried to a control, judged (issue 20): every cell with each control's fitted and learned values.

The values come from experiments/controls.py (fitted, learn); the cells are the paper run's
(the circles, S1-S4, the off-grid circles), each judged over the Tm of its own uncompensated
run, beside none, pulse and feedforward. ``summary`` says per control whether the learned
values are at least as good as the fitted ones in every cell.
"""
from __future__ import annotations

import math

from .controls import CONTROLS, fitted, learn, values
from .paper_tables import RADIUS_M
from ..core.indicators import INDICATOR_KEYS, PEAK_KEYS, reconstructed_monitoring_times_s

RIVAL = {'sinumerik': 'pulse', 'heidenhain': 'pulse', 'fagor': 'pulse', 'isg': 'feedforward'}


def cells(results) -> list:
    """Return (name, program, axes, indicator keys, the paper run's modes) of every cell."""
    from ..core.trajectory import circle, mm_min_to_m_s, paper_s_curve
    out = []
    for e in results.circle or []:
        out.append((f'F{e.feed_mm_min:g}', circle(RADIUS_M, mm_min_to_m_s(e.feed_mm_min)),
                    ('x', 'y'), INDICATOR_KEYS, e.modes))
    for e in results.s_curve or []:
        out.append((e.name, paper_s_curve(e.name, axis=e.axis), (e.axis,),
                    INDICATOR_KEYS[1:], e.modes))
    for e in results.off_grid_circle or []:
        out.append((f'R{e.radius_mm:g} F{e.feed_mm_min:g}',
                    circle(e.radius_mm * 1e-3, mm_min_to_m_s(e.feed_mm_min)),
                    ('x', 'y'), INDICATOR_KEYS[:2], e.modes))
    return out


def carry_to_controls(machine, settings, pulse_functions, feedforward_functions,
                      results, rise_time_s: float, ts: float, progress=None,
                      only=None) -> dict:
    """
    Fit and learn every control's values, then run every cell with both (issue 20).

    ``results`` holds the paper run's cells (none, pulse, feedforward already judged there);
    the control's runs are judged over the same Tm (from an uncompensated run of the cell).
    ``only``: the controls to carry (default all).
    """
    from ..client.machine import indicators_for
    say = progress or (lambda text: None)
    fit = fitted(settings, pulse_functions, feedforward_functions, rise_time_s, ts)
    out = {'machine': machine.name, 'fitted': {c: values(p) for c, p in fit.items()},
           'learned': {}, 'learning': {}, 'cells': []}
    learned = {}
    for c in CONTROLS:
        if c not in fit or (only and c not in only):
            continue
        learned[c], stats = learn(machine, c, settings, fit[c])
        out['learned'][c] = values(learned[c])
        out['learning'][c] = stats
        say(f"{c} learned ({stats['trials']} trials, {stats['machine_time_s']:.0f} s machine "
            'time)')
    for name, program, axes, keys, paper_modes in cells(results):
        rec, _ = machine.run(program, 'none')
        tm = reconstructed_monitoring_times_s(rec)
        cell = {'cell': name, 'axes': list(axes), 'keys': list(keys), 'modes': {}}
        for m in ('none', 'pulse', 'feedforward'):
            if m in paper_modes:
                cell['modes'][m] = paper_modes[m]
        for c in learned:
            for how, p in (('fitted', fit[c]), ('learned', learned[c])):
                machine.set_control_parameters(c, p)
                rec, _ = machine.run(program, c)
                ind = indicators_for(rec, program, tm)
                cell['modes'][f'{c} {how}'] = {k: ind[k] for k in ind
                                               if not k.endswith('per_reversal')}
        out['cells'].append(cell)
        say(f'{name}: the controls judged')
    out['summary'] = summary(out)
    return out


def _reduction(modes, mode, axis, key) -> float:
    none = modes.get('none', {}).get(f'{axis}_{key}')
    v = modes.get(mode, {}).get(f'{axis}_{key}')
    if none is None or v is None or not none > 0.0:
        return math.nan
    return 1.0 - v / none


def cell_rows(carried) -> list:
    """Return one row per cell, axis and mode: peaks, smallest reduction, loss to the rival."""
    rows = []
    for cell in carried.get('cells', []):
        modes = cell['modes']
        for axis in cell['axes']:
            for mode in modes:
                peaks = [modes[mode].get(f'{axis}_{k}') for k in PEAK_KEYS if k in cell['keys']]
                red = [_reduction(modes, mode, axis, k) for k in cell['keys']]
                control = mode.split(' ')[0]
                rival = RIVAL.get(control)
                loss = math.nan
                if rival in modes and mode != rival:
                    loss = max(modes[mode][f'{axis}_{k}'] - modes[rival][f'{axis}_{k}']
                               for k in PEAK_KEYS if k in cell['keys'])
                rows.append({'cell': cell['cell'], 'axis': axis, 'mode': mode,
                             'peak_um': max(p for p in peaks if p is not None),
                             'min_reduction': min(red) if red else math.nan,
                             'worst_peak_loss_um': loss})
    return rows


def summary(carried) -> dict:
    """Return per control: learned at least as good as fitted in every cell; worst reductions."""
    rows = cell_rows(carried)
    out = {}
    by = {(r['cell'], r['axis'], r['mode']): r for r in rows}
    for c in carried.get('learned', {}):
        better = []
        for (cell, axis, mode), r in by.items():
            if mode == f'{c} learned':
                f = by[(cell, axis, f'{c} fitted')]
                better.append({'cell': cell, 'axis': axis,
                               'learned_peak_um': r['peak_um'], 'fitted_peak_um': f['peak_um'],
                               'ok': r['peak_um'] <= f['peak_um'] + 1e-9})
        worst = {how: min(r['min_reduction'] for r in rows if r['mode'] == f'{c} {how}')
                 for how in ('fitted', 'learned')}
        rival = RIVAL[c]
        worst[rival] = min((r['min_reduction'] for r in rows if r['mode'] == rival),
                           default=math.nan)
        out[c] = {'learned_at_least_as_good_cells': sum(b['ok'] for b in better),
                  'cells': len(better), 'not_as_good': [b for b in better if not b['ok']],
                  'worst_reduction': worst}
    return out
