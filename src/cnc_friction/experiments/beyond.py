"""
Beyond the paper: the feed-forward's figures against the friction-free floor and the others.

Reads the results of experiments/paper.py (circles, S-curves, off-grid circles, the
time-varying cases) and states, cell by cell, what issue "within 1 um of the floor" asks:
every peak <= floor + 1 um, every indicator reduced by >= 85 % against no compensation, and
better than pulse, dob and dob_paper. No numbers are made here, only compared.
"""
from __future__ import annotations

from collections.abc import Mapping
import math

from .bound import BOUND_MODE
from .paper_results import BEYOND_MODE, PaperResults
from ..core.indicators import INDICATOR_KEYS, PEAK_KEYS
from ..core.modes import is_report_row, report_row

FLOOR_MARGIN_UM = 1.0
REQUIRED_REDUCTION = 0.85
RIVALS = ('pulse', 'dob', 'dob_paper')


def _cells(results: PaperResults):
    """(name, axis, keys, modes) of every compared cell: circles on X and Y, S-curves on X."""
    for entry in results.circle or []:
        for axis in ('x', 'y'):
            yield f'F{entry.feed_mm_min:g}', axis, INDICATOR_KEYS, entry.modes
    for entry in results.s_curve or []:
        # The S-curves move X alone; their contour error is the resting axis (the same for
        # every method), so it is named in the residual table and not counted.
        yield entry.name, entry.axis, INDICATOR_KEYS[1:], entry.modes


def _value(modes: Mapping, mode: str, key: str) -> float:
    v = modes.get(mode, {}).get(key)
    return math.nan if v is None else float(v)


def cell_checks(name: str, axis: str, keys, modes: Mapping, mode: str = BEYOND_MODE) -> dict:
    """Return the one cell's figures and its three verdicts."""
    row = {'cell': name, 'axis': axis, 'mode': mode}
    over, reductions, beaten = [], [], {r: True for r in RIVALS if r in modes}
    floor_reductions, allowed = [], []
    for key in keys:
        full = f'{axis}_{key}'
        best, none, floor = (_value(modes, m, full) for m in (mode, 'none', 'friction_free'))
        row[key] = {'mode_um': best, 'none_um': none, 'floor_um': floor,
                    'reduction': 1.0 - best / none if none > 0.0 else math.nan,
                    # what the friction-free machine itself reaches: where that is near
                    # 85 %, the 85 % asks a compensation to match the floor (or beat it)
                    'floor_reduction': 1.0 - floor / none if none > 0.0 else math.nan}
        reductions.append(row[key]['reduction'])
        floor_reductions.append(row[key]['floor_reduction'])
        if key in PEAK_KEYS:
            over.append(best - floor)
            # how far above the floor the value may stay and still be reduced by 85 %
            allowed.append((1.0 - REQUIRED_REDUCTION) * none - floor)
        for r in beaten:
            beaten[r] = beaten[r] and best < _value(modes, r, full)
    row['peak_above_floor_um'] = max(over) if over else math.nan
    bound = [_value(modes, BOUND_MODE, f'{axis}_{k}')
             - _value(modes, 'friction_free', f'{axis}_{k}') for k in keys if k in PEAK_KEYS]
    row['bound_peak_above_floor_um'] = max(bound) if bound else math.nan
    row['min_reduction'] = min(reductions)
    row['floor_min_reduction'] = min(floor_reductions)
    row['reduction_allows_above_floor_um'] = min(allowed) if allowed else math.nan
    row['within_floor'] = bool(over) and max(over) <= FLOOR_MARGIN_UM
    row['reduced_85'] = min(reductions) >= REQUIRED_REDUCTION
    row['better_than'] = beaten
    return row


def residual_reason(row: Mapping) -> str:
    """Why what is left between the mode and the floor is left (read from the figures)."""
    left, bound = row['peak_above_floor_um'], row['bound_peak_above_floor_um']
    if not math.isfinite(left) or left <= 0.3:
        why = ('floor: within the scatter of the friction-free run (encoder quantisation, '
               '1 mm/s per count per period)')
    elif math.isfinite(bound) and bound >= 0.8 * left:
        why = ("not the learning alone: the plant's own friction model, driven by the "
               f'command and fed forward, leaves {bound:.2f} um too (backlash crossing, '
               'presliding while the axis departs from the command)')
    else:
        why = ('the learned profile, not feed-forward as such: the full friction model fed '
               f'forward gets closer ({bound:.2f} um) than two learned numbers per reverse '
               'acceleration (friction level, build-up distance)')
    allowed = row.get('reduction_allows_above_floor_um', math.nan)
    if not row.get('reduced_85', True) and math.isfinite(allowed) and allowed < 0.5:
        # 85 % can ask for less than the encoder's scatter: say so with the figure
        why += (f'; 85 % asks the peaks within {max(allowed, 0.0):.2f} um of the floor here '
                '(the friction-free machine itself reduces them by '
                f"{100 * row['floor_min_reduction']:.0f} %)")
    return why


def beyond_summary(results: PaperResults, mode: str = BEYOND_MODE) -> dict:
    """Return every cell's checks, the counts, and the time-varying and off-grid figures."""
    rows = [cell_checks(*c, mode=mode) for c in _cells(results)]
    for row in rows:
        row['why'] = residual_reason(row)
    out = {'mode': mode, 'cells': rows, 'cell_count': len(rows),
           'within_floor_count': sum(r['within_floor'] for r in rows),
           'reduced_85_count': sum(r['reduced_85'] for r in rows),
           # the cells where removing the friction itself reaches 85 %
           'floor_reduced_85_count': sum(r['floor_min_reduction'] >= REQUIRED_REDUCTION
                                         for r in rows),
           'better_than_count': {r: sum(row['better_than'].get(r, False) for row in rows)
                                 for r in RIVALS}}
    off = [cell_checks(f'R{e.radius_mm:g} F{e.feed_mm_min:g}', axis, INDICATOR_KEYS[:2],
                       e.modes, mode)
           for e in results.off_grid_circle or [] for axis in ('x', 'y')]
    out['off_grid'] = off
    tv = results.time_varying_of.get(mode)
    if tv is not None:
        floor = next((e.modes['friction_free'] for e in results.circle or []
                      if e.feed_mm_min == 1000.0), None)
        rec = tv.after_relearning
        out['relearning'] = {
            'relearn_trials': tv.relearn_trials, 'first_trials': tv.first_trials,
            'fraction': tv.relearn_trials / tv.first_trials if tv.first_trials else None,
            'peak_above_floor_um': (None if floor is None else max(
                rec[f'{a}_{k}'] - floor[f'{a}_{k}'] for a in 'xy' for k in PEAK_KEYS))}
    return out


def _um(v) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{v:.2f}'


def _pct(v) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{100 * v:.0f} %'


def markdown(summary: Mapping) -> list:
    """Return the report's section "Beyond the paper" of one mode as Markdown lines."""
    if not summary or not summary.get('cells'):
        return []
    mode, n = summary['mode'], summary['cell_count']
    words = report_row(mode).circular_label if is_report_row(mode) else None
    out = [f"## Beyond the paper: {f'the {words}' if words else mode}", '',
           f'Mode `{mode}` (docs/method-beyond.md), learned by the same Figure 6 machinery. Of '
           f'{n} cells (circles R = 25 mm on X and Y, S1-S4 on X): every peak within '
           f'{FLOOR_MARGIN_UM:g} um of the friction-free floor in '
           f"{summary['within_floor_count']}, "
           f"all indicators reduced by >= 85 % in {summary['reduced_85_count']} (the "
           f"friction-free machine itself in {summary.get('floor_reduced_85_count', '-')}), "
           'better than '
           + ', '.join(f'{r} in {c}' for r, c in summary['better_than_count'].items()) + '.', '']
    if mode != BEYOND_MODE:
        out += ['| cell | axis | abs peak: mode / floor (um) | peaks above floor (um) | '
                'smallest reduction |', '|---|---|---|---|---|']
        for r in summary['cells']:
            peak = r.get('tracking_error_abs_peak_um', {})
            out.append(f"| {r['cell']} | {r['axis']} | {_um(peak.get('mode_um'))} / "
                       f"{_um(peak.get('floor_um'))} | {_um(r['peak_above_floor_um'])} | "
                       f"{100 * r['min_reduction']:.0f} % |")
        return out + ['']
    out += ['What is left between it and the floor, and why. "Friction model": the plant\'s '
            'own friction models driven by the command and fed forward with the same '
            'look-ahead (experiments/bound.py), the reference for any current feed-forward. It '
            'is not a strict bound: where the error is not friction alone (backlash impacts) '
            'the learned profile, tuned on the measured error, can do better.', '',
            '"Smallest reduction": of the four indicators against no compensation, the '
            "mode's and the friction-free machine's own (what removing the friction "
            'altogether reaches).', '',
            '| cell | axis | abs peak: mode / floor (um) | peaks above floor: mode / friction '
            'model (um) | smallest reduction: mode / friction-free | why |',
            '|---|---|---|---|---|---|']
    for r in summary['cells']:
        peak = r.get('tracking_error_abs_peak_um', {})
        out.append(f"| {r['cell']} | {r['axis']} | {_um(peak.get('mode_um'))} / "
                   f"{_um(peak.get('floor_um'))} | {_um(r['peak_above_floor_um'])} / "
                   f"{_um(r['bound_peak_above_floor_um'])} | "
                   f"{_pct(r['min_reduction'])} / {_pct(r.get('floor_min_reduction'))} | "
                   f"{r['why']} |")
    if summary.get('off_grid'):
        out += ['', 'Off the learning grid (between the points, and beyond a_min and a_max):', '',
                '| circle | axis | peaks above floor: mode / friction model (um) | smallest '
                'peak reduction: mode / friction-free |', '|---|---|---|---|']
        for r in summary['off_grid']:
            out.append(f"| {r['cell']} | {r['axis']} | {_um(r['peak_above_floor_um'])} / "
                       f"{_um(r.get('bound_peak_above_floor_um'))} | "
                       f"{_pct(r['min_reduction'])} / {_pct(r.get('floor_min_reduction'))} |")
    rl = summary.get('relearning')
    if rl:
        out += ['', f"After the friction step: relearned in {rl['relearn_trials']} trials "
                f"({100 * (rl['fraction'] or 0):.0f} % of {rl['first_trials']}); peaks after "
                f"relearning {_um(rl['peak_above_floor_um'])} um above the floor at 1000 mm/min."]
    return out + ['']
