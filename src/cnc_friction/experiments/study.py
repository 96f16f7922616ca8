"""
A fleet robustness study: the learned compensation on many machines of one product line.

N machines are drawn (seeded) from stated ranges of any machine parameter (``--vary
plant.x.friction.coulomb_N=x0.5:x2 --vary plant.seed=1:1000 --samples 200``) or given as
files of parameter changes. Each machine, one job on the executor (experiments/executor.py),
is calibrated (its uncompensated circles against Table 3), learned in each chosen mode on the
core runner and judged on the paper's cells as experiments/noise_seeds.py judges a seed
(experiments/beyond.py's checks: every peak within the friction-free floor + 1 um, every
indicator reduced by >= 85 %).

Each finished machine's row is written to ``<out>/machines/NNNN.json`` as it arrives, so a
restarted study (same plan) skips what is done; a machine whose calibration or learning
raised is written as ``NNNN.failed.json`` with its reason, and tried again on a restart.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import dataclasses
import json
import math
import os

import numpy as np

from . import calibration as cal
from .beyond import beyond_summary, FLOOR_MARGIN_UM, REQUIRED_REDUCTION
from .executor import Executor, JobFailed, LocalExecutor, or_default
from .noise_seeds import _cells
from .paper_tables import FEEDS_MM_MIN
from ..client.machine import CoreMachine
from ..core import params as core_params
from ..core import strict_json
from ..core.learning import LearningSettings
from ..core.learning.trials import learned_pulse_functions
from ..core.runner import MachineConfig

SCHEMA = 'cnc_friction.study/1'
MODES = ('pulse', 'feedforward')
CURVES = ('S1', 'S2', 'S3', 'S4')
GOALS = {'within_floor': f'every peak within the friction-free floor + {FLOOR_MARGIN_UM:g} um',
         'reduced_85': f'every indicator reduced by >= {100 * REQUIRED_REDUCTION:.0f} %'}


@dataclasses.dataclass(frozen=True)
class Vary:
    """One parameter's range: absolute [low, high], or (relative) times its base value."""

    name: str
    low: float
    high: float
    relative: bool
    integer: bool

    def bounds(self, base: Mapping) -> tuple[float, float]:
        """Return the absolute [low, high] on the machine whose flat parameters are ``base``."""
        scale = float(base[self.name]) if self.relative else 1.0
        lo, hi = sorted((self.low * scale, self.high * scale))
        if self.integer:
            lo, hi = math.ceil(lo), math.floor(hi)
        return lo, hi

    def spec(self) -> str:
        """Return the range as written on the command line."""
        x = 'x' if self.relative else ''
        return f'{self.name}={x}{self.low:g}:{x}{self.high:g}'


def parse_vary(text: str, base: MachineConfig) -> Vary:
    """Return the Vary of ``NAME=A:B`` or ``NAME=xA:xB``; ValueError with the reason if bad."""
    name, sep, rng = str(text).partition('=')
    name = name.strip()
    lo_text, colon, hi_text = rng.partition(':')
    if not (sep and name and colon):
        raise ValueError(f'--vary expects NAME=LOW:HIGH or NAME=xLOW:xHIGH, got {text!r}')
    table = {s.name: s for s in core_params.specs(base)}
    if name not in table:
        raise ValueError(f'--vary: unknown parameter {name!r}')
    default = table[name].default
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        raise ValueError(f'--vary: {name} is not a number ({default!r})')
    rel = [t.strip().lower().startswith('x') for t in (lo_text, hi_text)]
    if rel[0] != rel[1]:
        raise ValueError(f'--vary {name}: both ends relative (x0.5:x2) or neither, got {rng!r}')
    try:
        lo, hi = (float(t.strip()[1:] if rel[0] else t) for t in (lo_text, hi_text))
    except ValueError:
        raise ValueError(f'--vary {name}: the ends must be numbers, got {rng!r}') from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f'--vary {name}: the ends must be finite, got {rng!r}')
    vary = Vary(name, lo, hi, rel[0], isinstance(default, int))
    b_lo, b_hi = vary.bounds(core_params.flatten(base))
    if hi < lo or b_hi < b_lo:
        raise ValueError(f'--vary {name}: empty range {rng!r}')
    for end in (b_lo, b_hi):
        reason = core_params.check_value(table[name], end)
        if reason:
            raise ValueError(f'--vary: {reason}')
    return vary


def draw_machines(base: MachineConfig, varies: Sequence[Vary], samples: int,
                  seed: int) -> list[dict]:
    """Return ``samples`` machines' changes, drawn uniformly in each range (same seed, same)."""
    if samples < 1:
        raise ValueError(f'--samples must be >= 1, got {samples!r}')
    if not varies:
        raise ValueError('nothing to vary: give --vary or machine files')
    names = [v.name for v in varies]
    if len(set(names)) != len(names):
        raise ValueError(f'--vary: a parameter named twice in {names}')
    flat = core_params.flatten(base)
    rng = np.random.default_rng(seed)
    machines = []
    for i in range(samples):
        changes = {}
        for v in varies:
            lo, hi = v.bounds(flat)
            changes[v.name] = (int(rng.integers(lo, hi, endpoint=True)) if v.integer
                               else float(rng.uniform(lo, hi)))
        machines.append({'name': f'm{i:04d}', 'changes': changes})
    return machines


def machine_files(paths: Sequence[str], base: MachineConfig) -> list[dict]:
    """Return the machines of files of parameter changes (JSON: {name: value})."""
    machines = []
    for path in paths:
        try:
            with open(path) as f:
                changes = json.load(f)
        except (OSError, ValueError) as exc:
            raise ValueError(f'machine file {path}: {exc}') from None
        if not isinstance(changes, dict) or not changes:
            raise ValueError(f'machine file {path}: expected a mapping of parameter names '
                             'to values')
        try:
            core_params.replace(base, changes)
        except ValueError as exc:
            raise ValueError(f'machine file {path}: {exc}') from None
        machines.append({'name': os.path.splitext(os.path.basename(path))[0],
                         'changes': dict(changes)})
    return machines


def plan(machines: Sequence[Mapping], base_changes: Mapping, settings: LearningSettings,
         modes: Sequence[str] = MODES, feeds=FEEDS_MM_MIN, curves=CURVES,
         varies: Sequence[Vary] = (), seed: int | None = None) -> dict:
    """Return the study's plan: everything a row depends on (and so what a resume checks)."""
    base = core_params.replace(MachineConfig(), dict(base_changes))
    for m in machines:   # every machine checked before any work
        core_params.replace(base, dict(m['changes']))
    if not modes:
        raise ValueError('no modes to learn')
    return json.loads(strict_json.dumps({
        'schema': SCHEMA, 'base_changes': dict(base_changes),
        'vary': [v.spec() for v in varies], 'seed': seed,
        'learning': dataclasses.asdict(settings), 'modes': list(modes),
        'feeds_mm_min': [float(f) for f in feeds], 'curves': list(curves),
        'machines': [dict(m) for m in machines]}))


def machine_row(job) -> dict:
    """Calibrate, learn (each mode) and judge one machine: the study's one job."""
    index, study = job
    machine = study['machines'][index]
    config = core_params.replace(MachineConfig(), {**study['base_changes'],
                                                   **machine['changes']})
    feeds = tuple(study['feeds_mm_min'])
    calibration = cal.run_calibration(config, feeds, modes=('none',),
                                      executor=LocalExecutor(1))
    settings = LearningSettings(**study['learning'])
    core = CoreMachine(config)
    functions, learning = {}, {}
    for mode in study['modes']:
        learned, stats = core.learn(settings, mode=mode)
        functions[mode] = learned_pulse_functions(learned, mode)
        learning[mode] = {'trials': stats['trials'], 'machine_time_s': stats['machine_time_s']}
    results = _cells(core, functions, feeds, tuple(study['curves']),
                     {m: m for m in study['modes']})
    modes = {}
    for mode in study['modes']:
        judged = beyond_summary(results, mode)
        cells = [{'cell': f"{c['cell']} {c['axis']}", 'peak_above_floor_um':
                  c['peak_above_floor_um'], 'min_reduction': c['min_reduction'],
                  'within_floor': c['within_floor'], 'reduced_85': c['reduced_85']}
                 for c in judged['cells']]
        worst = max(cells, key=lambda c: c['peak_above_floor_um'])
        modes[mode] = {**learning[mode], 'cells': cells, 'cell_count': len(cells),
                       'within_floor_count': judged['within_floor_count'],
                       'reduced_85_count': judged['reduced_85_count'],
                       'worst_peak_above_floor_um': worst['peak_above_floor_um'],
                       'worst_cell': worst['cell'],
                       'goals': {'within_floor': all(c['within_floor'] for c in cells),
                                 'reduced_85': all(c['reduced_85'] for c in cells)}}
    return cal._clean({
        'index': index, 'name': machine['name'], 'changes': machine['changes'],
        'calibration': {'none_x_contour_error_peak_um': {
            f"{r['feed_mm_min']:g}": r['runs']['none']['x_contour_error_peak_um']
            for r in calibration['feeds']},
            'within_table3_band': calibration['summary']['all_within_band']},
        'modes': modes})


def _row_path(out: str, index: int, failed: bool = False) -> str:
    return os.path.join(out, 'machines', f"{index:04d}{'.failed' if failed else ''}.json")


def _write(path: str, obj) -> None:
    # Whole or not at all: a study killed mid-write leaves no half row to resume from.
    tmp = path + '.tmp'
    with open(tmp, 'w') as f:
        f.write(strict_json.dumps(obj, indent=1))
    os.replace(tmp, path)


def check_out(out: str, study: Mapping) -> None:
    """Refuse (ValueError) a directory ``out`` that holds another study; change nothing."""
    path = os.path.join(out, 'study.json')
    if os.path.exists(path):
        with open(path) as f:
            old = json.loads(f.read())
        if old != study:
            raise ValueError(f'{out} holds another study (its study.json differs); '
                             'give another --out or remove it')


def prepare(out: str, study: Mapping) -> list[int]:
    """Make ``out`` hold the study (check_out first); return the machine indices to run."""
    check_out(out, study)
    path = os.path.join(out, 'study.json')
    todo = [i for i in range(len(study['machines']))
            if not os.path.exists(_row_path(out, i))]
    os.makedirs(os.path.join(out, 'machines'), exist_ok=True)
    if not os.path.exists(path):
        _write(path, study)
    return todo


def run_study(out: str, study: Mapping, executor: Executor | None = None,
              progress: Callable[[str], None] | None = None,
              row: Callable[[tuple], dict] | None = None) -> dict:
    """
    Run the machines of ``study`` not yet in ``out``, each row written as it arrives.

    Return every row in machine order (the failed ones as {'index', 'name', 'failed'}).
    ``row``: what computes one machine's row from (index, study); machine_row unless a test
    puts a fault in its way (a worker killed mid-study).
    """
    todo = prepare(out, study)
    done = len(study['machines']) - len(todo)
    if progress is not None and done:
        progress(f'resuming: {done} of {len(study["machines"])} machines already done')
    jobs = [(i, study) for i in todo]
    for k, result in or_default(executor).completed(row or machine_row, jobs):
        i = todo[k]
        done += 1
        name = study['machines'][i]['name']
        if isinstance(result, JobFailed):
            _write(_row_path(out, i, failed=True),
                   {'index': i, 'name': name, 'failed': result.reason,
                    'details': result.details})
            text = f'FAILED: {result.reason}'
        else:
            _write(_row_path(out, i), result)
            if os.path.exists(_row_path(out, i, failed=True)):
                os.remove(_row_path(out, i, failed=True))
            text = ', '.join(f"{m} {r['within_floor_count']}/{r['cell_count']} within the "
                             f"floor ({r['trials']} trials)" for m, r in result['modes'].items())
        if progress is not None:
            progress(f"[{done}/{len(study['machines'])}] {name}: {text}")
    return collect(out, study)


def collect(out: str, study: Mapping) -> dict:
    """Return the study's rows from ``out`` in machine order, with its plan."""
    rows = []
    for i, m in enumerate(study['machines']):
        for failed in (False, True):
            path = _row_path(out, i, failed)
            if os.path.exists(path):
                with open(path) as f:
                    rows.append(json.loads(f.read()))
                break
        else:
            rows.append({'index': i, 'name': m['name'], 'failed': 'not run'})
    return {'study': study, 'rows': rows}


def _stats(values: Sequence[float]) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not v.size:
        return {'n': 0}
    q = np.quantile(v, (0.0, 0.1, 0.5, 0.9, 1.0))
    return {'n': int(v.size), 'min': float(q[0]), 'p10': float(q[1]), 'median': float(q[2]),
            'p90': float(q[3]), 'max': float(q[4])}


def summary(collected: Mapping) -> dict:
    """Return the distributions per mode and cell and the machines failing each goal."""
    study, rows = collected['study'], collected['rows']
    ok = [r for r in rows if 'failed' not in r]
    band = [r['calibration']['within_table3_band'] for r in ok]
    out = {'machine_count': len(rows), 'judged_count': len(ok),
           'failed': [{'name': r['name'], 'reason': r['failed']} for r in rows if 'failed' in r],
           # None where no judged feed is a Table 3 feed
           'calibration_within_table3_band_count': (sum(bool(b) for b in band)
                                                    if None not in band else None),
           'modes': {}}
    varied = sorted({k for r in rows for k in study['machines'][r['index']]['changes']})
    for mode in study['modes']:
        cells = {}
        for r in ok:
            for c in r['modes'][mode]['cells']:
                cells.setdefault(c['cell'], []).append(c)
        per = {'trials': _stats([r['modes'][mode]['trials'] for r in ok]),
               'machine_time_s': _stats([r['modes'][mode]['machine_time_s'] for r in ok]),
               'worst_peak_above_floor_um': _stats(
                   [r['modes'][mode]['worst_peak_above_floor_um'] for r in ok]),
               'cells': {name: {'peak_above_floor_um': _stats([c['peak_above_floor_um']
                                                              for c in cs]),
                                'min_reduction': _stats([c['min_reduction'] for c in cs]),
                                'within_floor_count': sum(c['within_floor'] for c in cs),
                                'reduced_85_count': sum(c['reduced_85'] for c in cs)}
                         for name, cs in cells.items()},
               'goals': {}}
        for goal in GOALS:
            failing = [r for r in ok if not r['modes'][mode]['goals'][goal]]
            # What the failing machines share: each varied parameter's range among them,
            # against its range over every judged machine.
            shared = {k: {'failing': _span([r['changes'].get(k) for r in failing]),
                          'all': _span([r['changes'].get(k) for r in ok])} for k in varied}
            per['goals'][goal] = {'failing': [r['name'] for r in failing],
                                  'parameters': shared}
        out['modes'][mode] = per
    return out


def _span(values) -> list | None:
    v = [x for x in values if isinstance(x, (int, float))]
    return [min(v), max(v)] if v else None


def _range(span) -> str:
    return '-' if span is None else f'{span[0]:.4g} to {span[1]:.4g}'


def _f(v, digits=2) -> str:
    return '-' if v is None or not math.isfinite(v) else f'{v:.{digits}f}'


def markdown(collected: Mapping, summ: Mapping, figures: Sequence[str] = ()) -> str:
    """Return the study's report (study.md)."""
    study = collected['study']
    by_name = {r['name']: r for r in collected['rows']}
    lines = ['# Fleet robustness study', '',
             f"{summ['machine_count']} machines ({summ['judged_count']} judged), modes "
             f"{', '.join(study['modes'])}, learned on the core runner and judged on "
             f"circles R = 25 mm at {', '.join(f'{f:g}' for f in study['feeds_mm_min'])} "
             f"mm/min (X and Y) and {', '.join(study['curves'])} on X. Machines: "
             + (', '.join(f'`--vary {v}`' for v in study['vary'])
                + f" (seed {study['seed']})" if study['vary'] else 'machine files')
             + ('; every machine also `' + ' '.join(f'--set {k}={v}' for k, v in
                                                    study['base_changes'].items()) + '`'
                if study['base_changes'] else '') + '.', '',
             'Goals: ' + '; '.join(f'`{g}`: {t}' for g, t in GOALS.items()) + '.', '']
    if summ['calibration_within_table3_band_count'] is not None:
        lines += [f'Calibration: the uncompensated X indicators within +/-{100 * cal.BAND:.0f} '
                  "% of Table 3's WTFC at every judged feed on "
                  f"{summ['calibration_within_table3_band_count']} of {summ['judged_count']} "
                  "machines (a machine unlike the paper's is no fault of the learning).", '']
    for mode, per in summ['modes'].items():
        t, mt = per['trials'], per['machine_time_s']
        lines += [f'## {mode}', '',
                  f"Learning: {t.get('median', math.nan):.0f} trials median "
                  f"({t.get('min', math.nan):.0f}-{t.get('max', math.nan):.0f}), machine time "
                  f"{_f(mt.get('median'), 1)} s median ({_f(mt.get('min'), 1)}-"
                  f"{_f(mt.get('max'), 1)} s).", '',
                  '| cell | peak above the floor (um): min / p10 / median / p90 / max | '
                  'smallest reduction: min / median / max | within floor + '
                  f'{FLOOR_MARGIN_UM:g} um | reduced >= 85 % |', '|---|---|---|---|---|']
        for cell, c in per['cells'].items():
            p, r = c['peak_above_floor_um'], c['min_reduction']
            n = p.get('n', 0)
            lines.append(
                f"| {cell} | {_f(p.get('min'))} / {_f(p.get('p10'))} / {_f(p.get('median'))}"
                f" / {_f(p.get('p90'))} / {_f(p.get('max'))} | "
                f"{_f(100 * r.get('min', math.nan), 0)} / "
                f"{_f(100 * r.get('median', math.nan), 0)} / "
                f"{_f(100 * r.get('max', math.nan), 0)} % | {c['within_floor_count']}/{n} | "
                f"{c['reduced_85_count']}/{n} |")
        lines.append('')
        for goal, g in per['goals'].items():
            if not g['failing']:
                lines += [f'Every judged machine meets `{goal}`.', '']
                continue
            worst = {n: by_name[n]['modes'][mode] for n in g['failing']}
            lines.append(f"Machines failing `{goal}` ({len(g['failing'])}): "
                         + ', '.join(f"{n} (largest {_f(w['worst_peak_above_floor_um'])} um "
                                     f"above the floor, {w['worst_cell']})"
                                     for n, w in worst.items()))
            lines.append('')
            for k, s in g['parameters'].items():
                lines.append(f"- `{k}`: {_range(s['failing'])} among them, {_range(s['all'])} "
                             'over all machines')
            lines.append('')
        lines.append('')
    if summ['failed']:
        lines += ['## Machines that failed', '', '| machine | reason |', '|---|---|']
        lines += [f"| {f['name']} | {f['reason']} |" for f in summ['failed']]
        lines.append('')
    for fig in figures:
        lines += [f'![{os.path.basename(fig)}]({os.path.basename(fig)})', '']
    return '\n'.join(lines)


def figures(out: str, collected: Mapping) -> list[str]:
    """Write the box plots per mode and cell and the parameter scatter; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    study = collected['study']
    ok = [r for r in collected['rows'] if 'failed' not in r]
    if not ok:
        return []
    modes = study['modes']
    paths = []
    fig, axes = plt.subplots(len(modes), 1, figsize=(10, 3.2 * len(modes)), squeeze=False)
    for ax, mode in zip(axes[:, 0], modes):
        names = [c['cell'] for c in ok[0]['modes'][mode]['cells']]
        data = [[c['peak_above_floor_um'] for r in ok for c in r['modes'][mode]['cells']
                 if c['cell'] == n] for n in names]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize=8)
        ax.axhline(FLOOR_MARGIN_UM, color='tab:red', lw=0.8, ls='--')
        ax.set_ylabel('peak above floor (um)')
        ax.set_title(f'{mode}: {len(ok)} machines')
    fig.tight_layout()
    paths.append(os.path.join(out, 'study_box.png'))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    varied = sorted({k for r in ok for k in r['changes']})
    if varied:
        fig, axes = plt.subplots(1, len(varied), figsize=(4.5 * len(varied), 3.6),
                                 squeeze=False)
        for ax, k in zip(axes[0], varied):
            for mode in modes:
                pts = [(r['changes'][k], r['modes'][mode]['worst_peak_above_floor_um'])
                       for r in ok if k in r['changes']]
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=14, label=mode)
            ax.axhline(FLOOR_MARGIN_UM, color='tab:red', lw=0.8, ls='--')
            ax.set_xlabel(k, fontsize=8)
            ax.set_ylabel('largest peak above floor (um)')
            ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(os.path.join(out, 'study_scatter.png'))
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def write_report(out: str, collected: Mapping) -> dict:
    """Write study_results.json, study.md and the figures; return the summary."""
    summ = summary(collected)
    figs = figures(out, collected)
    _write(os.path.join(out, 'study_results.json'), {**collected, 'summary': summ})
    with open(os.path.join(out, 'study.md'), 'w') as f:
        f.write(markdown(collected, summ, figs))
    return summ
