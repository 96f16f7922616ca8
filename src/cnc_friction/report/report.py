"""
The experiment report: report.json, report.md and the figures, from the runner's results.

``write_report(out_dir, results, records)`` renders whatever sections ``results`` (a
PaperResults, experiments/paper_results.py) holds (a quick run may leave some out; the
report says which) beside the paper's numbers
(paper_tables.py). Nothing in the output depends on the clock or on dict insertion order,
so two renderings of the same results are identical.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
import functools
import json
import math
import os

from . import circular_test
from . import controls_report
from . import figures as fig
from .figure_style import feed_label, number
from .report_tables import (DASH, INDICATOR_NAME, INDICATORS, markdown_table, mode_value, num, pct,
                            s_curve_section, um, x_circle_section, y_circle_section)
from ..core.indicators import PEAK_KEYS
from ..core.strict_json import json_safe
from ..experiments import beyond, drift, noise_seeds
from ..experiments import paper_tables as paper
from ..experiments.paper_results import BEYOND_MODE, CircleRuns, PaperResults, PULSE_OPTION_MODES

REPORT_JSON = 'report.json'
REPORT_MD = 'report.md'

SECTIONS = ('settings', 'versions', 'circle', 's_curve', 'learning', 'time_varying',
            'reconstructions')

# The project's goals for the learned velocity pulse (the "what falls short" section).
GOAL_MIN_REDUCTION_PCT = 80.0   # pulse against none, every indicator
GOAL_FLOOR_MARGIN_UM = 1.0      # pulse peaks at most this far above the friction-free plant


# ---------------------------------------------------------------------------- formatting

def _duration(seconds) -> str:
    s = number(seconds)
    if not math.isfinite(s):
        return DASH
    return f'{s:.1f} s ({s / 60.0:.1f} min)' if s >= 60.0 else f'{s:.2f} s'


def _plain(value) -> str:
    """Return a settings value as text: scalars as they are, containers as sorted JSON."""
    if isinstance(value, (Mapping, list, tuple)):
        return '`' + json.dumps(json_safe(value), sort_keys=True) + '`'
    if isinstance(value, float):
        return f'{value:g}' if math.isfinite(value) else DASH
    return str(value)


def _feed_case(entry: CircleRuns) -> tuple[str, str]:
    label = feed_label(entry.feed_mm_min)
    return f'F{label}', f'F = {label} mm/min'


# ---------------------------------------------------------------------------- shortfalls

def _cases(results: PaperResults):
    """(section, case id, case text, axis, entry) for every cell family the goals apply to."""
    for entry in results.circle or []:
        cid, text = _feed_case(entry)
        yield 'x_circle', cid, f'X circle {text}', 'x', entry
    for entry in results.circle or []:
        cid, text = _feed_case(entry)
        yield 'y_circle', cid, f'Y circle {text}', 'y', entry
    for e in results.s_curve or []:
        yield 's_curve', e.name, f'S-curve {e.name} ({e.axis.upper()})', e.axis, e


def _judge(missed: list, unchecked: list, base: dict, where: str, goal: str, values,
           met: Callable[[], bool], miss: Callable[[], str], missing: str) -> None:
    """Judge one goal of a cell: met() or missed (miss() says why); unchecked if not all finite."""
    if all(math.isfinite(v) for v in values):
        if not met():
            missed.append(dict(base, goal=goal, text=f'{where}: {miss()}'))
    else:
        unchecked.append(dict(base, goal=goal, text=f'{where}: {missing}'))


def shortfalls(results: PaperResults) -> tuple[list, list]:
    """
    Every cell where a goal is missed, and every cell the goals could not be checked on.

    Goals per indicator of the moving/reversing axis: the velocity pulse reduces it by at
    least GOAL_MIN_REDUCTION_PCT against no compensation; the pulse is better (smaller) than
    the paper's disturbance observer (dob_paper, the paper's claim; the well-designed dob is
    compared in its own section, whatever it shows); and for the two peaks the pulse is within
    GOAL_FLOOR_MARGIN_UM of the friction-free plant. Returns (missed, not_checked), lists of
    dicts with keys section, case, axis, indicator, goal, text.
    """
    missed, unchecked = [], []
    for section, cid, text, axis, entry in _cases(results):
        for key in INDICATORS:
            full = f'{axis}_{key}'
            none, dob, pulse = (mode_value(entry, m, full) for m in ('none', 'dob_paper', 'pulse'))
            free = mode_value(entry, 'friction_free', full)
            base = {'section': section, 'case': cid, 'axis': axis, 'indicator': key}
            where = f'{text}, {INDICATOR_NAME[key]}'
            red = paper.reduction_pct(none, pulse)
            judge = functools.partial(_judge, missed, unchecked, base, where)
            judge('reduction', (red,), lambda: not red < GOAL_MIN_REDUCTION_PCT,
                  lambda: (f'pulse reduces it by {red:.1f} % (< {GOAL_MIN_REDUCTION_PCT:g} %; '
                           f'none {none:.2f} µm, pulse {pulse:.2f} µm)'),
                  'reduction (pulse or none missing)')
            judge('better_than_dob_paper', (pulse, dob), lambda: pulse < dob,
                  lambda: f'pulse {pulse:.2f} µm is not better than dob_paper {dob:.2f} µm',
                  'pulse against dob_paper (a value missing)')
            if key in PEAK_KEYS:
                judge('near_floor', (pulse, free),
                      lambda: not pulse - free > GOAL_FLOOR_MARGIN_UM,
                      lambda: (f'pulse {pulse:.2f} µm is {pulse - free:.2f} µm above the '
                               f'friction-free {free:.2f} µm (> {GOAL_FLOOR_MARGIN_UM:g} µm)'),
                      'pulse against the friction-free floor (a value missing)')
    return missed, unchecked


def _dob_win_reason(entry, axis: str, key: str, pulse: float, dob: float) -> str:
    """Why the well-designed observer wins a cell, from the cell's own numbers."""
    free = mode_value(entry, 'friction_free', f'{axis}_{key}')
    if math.isfinite(free) and max(pulse, dob) - free < 0.5:
        return (f'both within 0.5 µm of the friction-free plant ({free:.2f} µm): the '
                'encoder-noise floor, the difference is not friction')
    if key in PEAK_KEYS:
        return ('the observer counters the friction step as it builds, at every reversal '
                "acceleration; the learned pulse's amplitude and duration are a compromise "
                'of its function of a')
    return ('the pulse acts only for its duration Td; the observer keeps cancelling '
            'friction over the whole monitoring time, so the tail after the pulse is smaller')


def comparisons(results: PaperResults) -> dict:
    """
    Return both comparisons, cell by cell.

    The paper's (pulse against dob_paper) and the honest one (pulse against the
    well-designed dob). {name: {"cells", "pulse_wins", "losses"}}.
    """
    out = {}
    for name, other in (('paper', 'dob_paper'), ('honest', 'dob')):
        cells, losses, same = 0, [], []
        for section, cid, text, axis, entry in _cases(results):
            for key in INDICATORS:
                full = f'{axis}_{key}'
                pulse, obs = mode_value(entry, 'pulse', full), mode_value(entry, other, full)
                if not (math.isfinite(pulse) and math.isfinite(obs)):
                    continue
                if pulse == obs == mode_value(entry, 'none', full):
                    # Untouched by any compensation (the resting axis' deviation in a
                    # single-axis move): no friction to compare on.
                    same.append(f'{text}, {INDICATOR_NAME[key]}')
                    continue
                cells += 1
                if not pulse < obs:
                    row = {'section': section, 'case': cid, 'text': text, 'axis': axis,
                           'indicator': key, 'pulse_um': pulse, f'{other}_um': obs}
                    if other == 'dob':
                        row['reason'] = _dob_win_reason(entry, axis, key, pulse, obs)
                    losses.append(row)
        out[name] = {'against': other, 'cells': cells, 'pulse_wins': cells - len(losses),
                     'losses': losses, 'same_for_every_method': same}
    return out


def _comparison_section(results: PaperResults) -> list:
    out = ["## Two comparisons: the paper's observer and a well-designed one", '']
    comp = comparisons(results)
    paper_c, honest = comp['paper'], comp['honest']
    if not paper_c['cells'] and not honest['cells']:
        return out + ['_No cells to compare in this run._', '']
    out += ["**The paper's comparison** (Tables 3 and 4 reproduced): the learned pulse against "
            '`dob_paper`, an observer whose single bandwidth was calibrated so that its X '
            "peak contour errors match Table 3's WDOB (docs/method.md). The pulse is better "
            f"in {paper_c['pulse_wins']} of {paper_c['cells']} cells."]
    if paper_c['losses']:
        out += ['', 'Cells where it is not:', '']
        out += markdown_table(['case', 'indicator', 'pulse', 'dob_paper'], [
            [r['text'], INDICATOR_NAME[r['indicator']], um(r['pulse_um']),
             um(r['dob_paper_um'])] for r in paper_c['losses']])
    out += ['', '**The honest comparison**: the learned pulse against `dob`, the observer a '
            'designer would set on this drive by the stated rule (gain and delay margins '
            "with the drive's delay and current loop, encoder noise at most 10 % of the "
            f"Coulomb friction). The pulse is better in {honest['pulse_wins']} of "
            f"{honest['cells']} cells."]
    if paper_c['same_for_every_method']:
        out += ['', f"Not counted: {len(paper_c['same_for_every_method'])} cells where no "
                'method changes anything (none, both observers and the pulse give the same '
                'value): ' + '; '.join(paper_c['same_for_every_method']) + '.']
    if honest['losses']:
        out += ['', 'Cells where the observer wins or ties, and why:', '']
        out += markdown_table(['case', 'indicator', 'pulse', 'dob', 'why'], [
            [r['text'], INDICATOR_NAME[r['indicator']], um(r['pulse_um']), um(r['dob_um']),
             r['reason']] for r in honest['losses']])
    return out + ['']


# ---------------------------------------------------------------------------- sections

def _header(results: PaperResults, missing: list) -> list:
    out = ['# Friction compensation report', '',
           'Emulation of Feng et al. 2015 (time-varying friction compensation with a learned '
           'trapezoidal velocity pulse). Values in µm unless stated; feeds in mm/min; '
           'reductions are 100 (none - method) / none. Generated from `report.json` (same '
           'directory); no timestamps are written.', '']
    for name, title in (('settings', 'Settings'), ('versions', 'Versions')):
        out += [f'## {title}', '']
        data = getattr(results, name)
        if isinstance(data, Mapping) and data:
            out += markdown_table(['key', 'value'], [[f'`{k}`', _plain(data[k])]
                                                     for k in sorted(data, key=str)])
        else:
            out.append(f'_Not in this run (section `{name}` missing)._')
        out.append('')
    flow = results.flow
    if isinstance(flow, Mapping) and flow:
        necessary = flow.get('learning_necessary')
        out += [f'Figure 6 flow: J on the test circle without compensation = '
                f"{um(flow.get('J_before_um'))} µm against J_r = {um(flow.get('J_r_um'))} µm"
                + ('' if necessary is None else
                   f": learning {'is' if necessary else 'is not'} necessary") + '.', '']
    if missing:
        out += ['Sections missing from this run: ' + ', '.join(f'`{m}`' for m in missing)
                + '.', '']
    return out


def _learning(results: PaperResults) -> list:
    out = ['## Pulse characteristic parameter learning', '']
    learning = results.learning
    if not isinstance(learning, Mapping) or not learning:
        return out + ['_Not in this run (section `learning` missing)._', '']
    # One row per learning run: the pulse, the position pulse, the relearning after the
    # friction step, and any other learner the run compared.
    tv = results.time_varying
    runs = [('velocity pulse (first learning)', learning)]
    if isinstance(learning.get('position_pulse'), Mapping):
        runs.append(('position pulse', learning['position_pulse']))
    if tv is not None:
        runs.append(('relearning after the friction step',
                     {'learner': learning.get('learner'), 'trials': tv.relearn_trials,
                      'machine_time_s': tv.relearn_machine_time_s,
                      'wall_time_s': tv.relearn_wall_time_s}))
    comparison = learning.get('comparison')
    comparison = comparison if isinstance(comparison, Mapping) else {}
    for name in sorted(comparison, key=str):
        if isinstance(comparison[name], Mapping):
            runs.append((f'comparison: {name} learner',
                         dict(comparison[name], learner=name)))
    # Indicators a comparison may carry (keys ending in _um), as extra columns.
    extra = sorted({k for _, r in runs for k, v in r.items() if str(k).endswith('_um')
                    and isinstance(v, (int, float)) and not isinstance(v, bool)})
    rows = [[what, str(r.get('learner', DASH)), num(r.get('trials'), 6),
             _duration(r.get('machine_time_s')), _duration(r.get('wall_time_s'))]
            + [um(r.get(k)) for k in extra] for what, r in runs]
    out += markdown_table(['learning run', 'learner', 'trials', 'machine time', 'wall time']
                          + [f'`{k}`' for k in extra], rows) + ['']
    out += ["Machine time is the emulated worktable's motion time (what the learning would "
            "cost on the real machine); wall time is this computer's.", '']
    notes = [n for n in learning.get('notes') or [] if isinstance(n, str)]
    if notes:
        out += [f'- {n}' for n in notes] + ['']
    functions = learning.get('functions')
    if isinstance(functions, Mapping) and functions.get('channels'):
        rows = []
        for ch in sorted(functions['channels'], key=str):
            c = functions['channels'][ch] or {}
            amp = c.get('amplitude_function') or {}
            durs = [number(v) * 1e3 for v in c.get('optimal_durations_s') or []]
            amps = [number(v) * 1e3 for v in c.get('optimal_amplitudes_m_s') or []]
            durs = [d for d in durs if math.isfinite(d)]
            amps = [a for a in amps if math.isfinite(a)]
            rows.append([f'`{ch}`', str(len(durs)),
                         f'{min(durs):.1f} - {max(durs):.1f}' if durs else DASH,
                         str(len(amps)),
                         f'{min(amps):.3f} - {max(amps):.3f}' if amps else DASH,
                         num(amp.get('smoothing')), str(amp.get('input_scale', DASH))])
        out += [f"Learned functions (learner `{functions.get('learner', DASH)}`, rise time "
                f"{number(functions.get('rise_time_s')) * 1e3:g} ms); see "
                '`learned_functions.png`:', '']
        out += markdown_table(['channel', 'duration points', 'durations (ms)',
                               'amplitude points', 'amplitudes (mm/s)', 'GRNN smoothing',
                               'GRNN input'], rows) + ['']
        more = [n for n in functions.get('notes') or [] if n not in notes]   # no repeats
        if more:
            out += [f'- {n}' for n in more] + ['']
    else:
        out += ['_No learned functions in this run._', '']
    return out


def _key_name(key: str) -> str:
    """
    Return the name of an indicator key.

    "J_x_um" -> "J at X reversals", "y_tracking_error_rms_um" -> "Y RMS tracking error".
    """
    if key.startswith('J_'):
        return f'J at {key[2].upper()} reversals'
    return f'{key[0].upper()} {INDICATOR_NAME.get(key[2:], key[2:])}'


def _time_varying(results: PaperResults) -> list:
    out = ['## Time-varying friction: detection and relearning', '']
    tv = results.time_varying
    if tv is None:
        return out + ['_Not in this run (section `time_varying` missing)._', '']
    phases = ((tv.before, 'before the step'), (tv.after_step, 'after the step, old functions'),
              (tv.after_step_none, 'after the step, no compensation'),
              (tv.after_relearning, 'after relearning'))
    keys = ['J_x_um', 'J_y_um'] + [f'{a}_{k}' for a in ('x', 'y') for k in INDICATORS]
    present = [k for k in keys if any(k in p for p, _ in phases)]
    if present:
        rows = [[_key_name(k)] + [um(p.get(k)) for p, _ in phases] for k in present]
        out += markdown_table(['value (µm)'] + [t for _, t in phases], rows) + ['']
    step = tv.step
    jr, given = fig.required_J_um(results)
    lines = []
    if step:
        lines.append('friction step: ' + ', '.join(f'`{k}` = {_plain(step[k])}'
                                                   for k in sorted(step, key=str)))
    lines.append(f'required performance J_r = {jr:g} µm'
                 + ('' if given else ' (not in the results: the core default)'))
    det = tv.detected_after_reversals
    lines.append('learning necessary detected after '
                 + (f'{num(det, 6)} reversals after the step' if det is not None
                    else '— (not detected or not recorded)'))
    relearn, first = number(tv.relearn_trials), number(tv.first_trials)
    share = 100.0 * relearn / first if math.isfinite(relearn) and first > 0 else math.nan
    lines.append(f'relearning: {num(relearn, 6)} trials against {num(first, 6)} in the first '
                 f'learning ({pct(share)})')
    lines.append(f'relearning machine time {_duration(tv.relearn_machine_time_s)}, '
                 f'wall time {_duration(tv.relearn_wall_time_s)}')
    if tv.functions_after_relearning:
        lines.append('the relearned functions are drawn dashed in `learned_functions.png`')
    lines.append(f'`mode` = {_plain(tv.mode)}')
    out += [f'- {line}' for line in lines] + ['']
    return out


def _shortfall_section(results: PaperResults) -> list:
    missed, unchecked = shortfalls(results)
    out = ['## What falls short', '',
           f'Goals, per indicator of the reversing (or moving) axis: the velocity pulse '
           f'reduces it by at least {GOAL_MIN_REDUCTION_PCT:g} % against no compensation; the '
           f"pulse is better than the disturbance observer; the pulse's peak contour and peak "
           f'tracking errors are within {GOAL_FLOOR_MARGIN_UM:g} µm of the friction-free plant. '
           'Computed from the values above.', '']
    if not (results.circle or results.s_curve):
        return out + ['_Nothing to check: no circle or S-curve results._', '']
    if missed:
        out += [f'{len(missed)} cells miss a goal:', ''] + [f"- {m['text']}" for m in missed]
    else:
        out.append('Every checked cell meets every goal.')
    out.append('')
    if unchecked:
        out += [f'{len(unchecked)} checks could not be made (values missing):', '']
        out += [f"- {u['text']}" for u in unchecked] + ['']
    return out


FIGURE_CAPTIONS = (
    ('circle_polar_F', 'circular test screen: radial error of none, dob and pulse, magnified'),
    ('reversal_tracking_F', 'tracking error around the X and the Y reversal (paper Figures '
                            '9-10)'),
    ('s_curve_tracking_', "tracking error around an S-curve's reversal (paper Figure 11)"),
    ('learned_functions', 'learned pulse duration and amplitude functions (paper Figure 7)'),
    ('indicator_bars', 'the eight indicators per method and feed'),
    ('controls_characteristics', "the learned A(a), T(a) against each control's law, fitted "
                                 'and learned (section "Carried to a control")'),
    ('j_trace', 'J per reversal through the friction step, detection and relearning'),
)


def _figure_section(files: Mapping, notes: list) -> list:
    out = ['## Figures', '']
    for name in files:   # drawing order: per feed, then S-curves, then the summaries
        caption = next((c for p, c in FIGURE_CAPTIONS if name.startswith(p)), '')
        out.append(f'- `{name}`: {caption}')
    if not files:
        out.append('_No figures were drawn._')
    out.append('')
    if notes:
        out += ['Not drawn:', ''] + [f'- {n}' for n in notes] + ['']
    return out


def _reconstructions(results: PaperResults) -> list:
    out = ['## Reconstruction choices', '']
    items = results.reconstructions
    if not items:
        return out + ['_Not in this run (section `reconstructions` missing)._', '']
    return out + [f'- {item}' for item in items] + ['']


def render_markdown(results: PaperResults, files: Mapping | None = None,
                    notes: list | None = None) -> str:
    missing = [s for s in SECTIONS if not getattr(results, s)]
    lines = (_header(results, missing) + x_circle_section(results) + y_circle_section(results)
             + s_curve_section(results) + _comparison_section(results) + _learning(results)
             + _time_varying(results) + beyond.markdown(results.beyond.get(BEYOND_MODE))
             + [line for mode in PULSE_OPTION_MODES
                for line in beyond.markdown(results.beyond.get(mode))]
             + noise_seeds.markdown(results.noise_seeds)
             + drift.markdown(results.drift_study)
             + controls_report.markdown(results.controls)
             + _shortfall_section(results) + _figure_section(files or {}, notes or [])
             + _reconstructions(results))
    lines += circular_test.markdown(results)   # ISO 230-4 section, when write_report added it
    return '\n'.join(lines).rstrip() + '\n'


# ---------------------------------------------------------------------------- entry point

def write_report(out_dir, results: PaperResults | Mapping | None,
                 records: Mapping | None = None, progress: Callable | None = None) -> dict:
    """
    Write report.json, report.md and the figures into out_dir.

    results: the runner's PaperResults, or a dict in report.json's layout (sections may be
    missing, as in a quick or a hand-built run); records: name ->
    ServoRecord (``circle_F500_pulse``, ``s_curve_S1_dob``, ...). progress(text) is called
    once per file written. Returns {file name: path} for every file written.
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    if not isinstance(results, PaperResults):
        results = PaperResults.from_dict(results or {})
    results = circular_test.with_circular_test(results, records)   # report.json and .md
    files, notes = fig.write_figures(out_dir, results, records or {}, progress)

    md_path = os.path.join(out_dir, REPORT_MD)
    with open(md_path, 'w', encoding='utf-8') as fh:
        fh.write(render_markdown(results, files, notes))
    files[REPORT_MD] = md_path
    if progress is not None:
        progress(f'wrote {md_path}')

    json_path = os.path.join(out_dir, REPORT_JSON)
    files[REPORT_JSON] = json_path
    data = json_safe(results.to_dict())
    data['comparisons'] = json_safe(comparisons(results))
    data['report_files'] = sorted(files)
    with open(json_path, 'w', encoding='utf-8') as fh:
        json.dump(data, fh, indent=2, sort_keys=True, allow_nan=False)
        fh.write('\n')
    if progress is not None:
        progress(f'wrote {json_path}')
    return dict(sorted(files.items()))
