"""
How much of a figure is the encoder's luck: the best mode learned and judged on other seeds.

The plant's one random input is the grating scale's 20 nm noise (``plant.seed``), but through
the 1 um count of the motor encoder it decides when counts fall, and so moves a run's peaks
by up to a count. This study repeats, on the core runner, the part of the demo that judges
the best mode against the friction-free floor (the twelve cells of experiments/beyond.py)
with other noise seeds, twice per seed:

- learned on that seed and judged on it: what a user of that machine would see;
- with the demo's own functions (learned on the machine's seed), judged on that seed: the
  judging's luck alone, with the learning held.

No numbers are made here that the demo does not make; only the seed differs.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import copy

from .beyond import beyond_summary, FLOOR_MARGIN_UM
from .executor import Executor, or_default
from .paper import Progress, time_varying_case
from .paper_results import BEYOND_MODE, CircleRuns, PaperResults, SCurveRuns
from .paper_tables import FEEDS_MM_MIN, RADIUS_M
from ..client.machine import CoreMachine, indicators_for
from ..core.indicators import reconstructed_monitoring_times_s
from ..core.learning import LearnedFunctions, LearningSettings
from ..core.learning.trials import learned_pulse_functions
from ..core.runner import MachineConfig
from ..core.trajectory import circle, mm_min_to_m_s, paper_s_curve, PAPER_S_CURVES

SEEDS = (2, 3, 4)


def _cells(machine: CoreMachine, functions: Mapping, feeds, curves,
           modes_of: Mapping | None = None) -> PaperResults:
    """
    Results as experiments/paper.py's: none, friction-free and each function set.

    Each set runs in its mode in ``modes_of`` (name -> mode), else in BEYOND_MODE.
    """
    def modes(program):
        out, tm = {}, None
        for name in ('none', 'friction_free', *functions):
            if name in functions:
                rec, _ = machine.run(program, (modes_of or {}).get(name, BEYOND_MODE),
                                     functions[name])
            else:
                rec, _ = machine.run(program, 'none', friction_free=name == 'friction_free')
            if tm is None:   # "none" first: its record gives every run's Tm, as in the demo
                tm = reconstructed_monitoring_times_s(rec)
            out[name] = indicators_for(rec, program, tm)
        return out
    return PaperResults(
        circle=[CircleRuns.of(RADIUS_M, f, modes(circle(RADIUS_M, mm_min_to_m_s(f))))
                for f in feeds],
        s_curve=[SCurveRuns.of(n, modes(paper_s_curve(n, axis='x'))) for n in curves])


def _verdict(results: PaperResults, name: str) -> dict:
    """Return beyond.py's counts for the function set ``name`` (own: with its relearning)."""
    s = beyond_summary(results, name)
    worst = max(s['cells'], key=lambda r: r['peak_above_floor_um'])
    out = {'within_floor_count': s['within_floor_count'],
           'reduced_85_count': s['reduced_85_count'], 'cell_count': s['cell_count'],
           'worst_peak_above_floor_um': worst['peak_above_floor_um'],
           'worst_cell': f"{worst['cell']} {worst['axis']}"}
    if 'relearning' in s:
        out['relearning'] = s['relearning']
    return out


def seed_row(config: MachineConfig, seed: int, settings: LearningSettings,
             held_functions=None, feeds=FEEDS_MM_MIN, curves=tuple(PAPER_S_CURVES),
             friction_step: float | None = None) -> dict:
    """
    Return one seed's learning and its two verdicts (``held_functions``: the demo's).

    With ``friction_step`` the own functions also go through the demo's time-varying case
    (step, online monitoring, relearning); its verdict needs 1000 mm/min in ``feeds``.
    """
    config = copy.deepcopy(config)
    config.plant.seed = int(seed)
    machine = CoreMachine(config)
    learned, stats = machine.learn(settings, mode=BEYOND_MODE)
    functions = {'own': learned_pulse_functions(learned, BEYOND_MODE)}
    if held_functions is not None:
        functions['held'] = held_functions
    results = _cells(machine, functions, feeds, curves)
    if friction_step is not None:
        results.time_varying_of['own'] = time_varying_case(
            machine, settings, learned, functions['own'], friction_step, Progress(0),
            BEYOND_MODE)
    row = {'seed': int(seed), 'trials': stats['trials'],
           'machine_time_s': stats['machine_time_s'], 'own': _verdict(results, 'own')}
    if held_functions is not None:
        row['held'] = _verdict(results, 'held')
    return row


def _job(args):
    # Module-level so a worker process can unpickle it.
    return seed_row(*args)


def noise_seed_study(config: MachineConfig | None, demo_results: PaperResults,
                     seeds: Sequence[int] = SEEDS, executor: Executor | None = None,
                     progress: Callable[[str], None] | None = None) -> dict:
    """
    Return the study for ``seeds`` beside the demo's results (its settings and functions).

    The demo's learning settings and its learned best-mode functions come from
    ``demo_results`` (experiments/paper.py's); rows in seed order, progress(text)
    after each; the seeds run on ``executor`` (default two local processes).
    """
    config = copy.deepcopy(config or MachineConfig())
    settings = LearningSettings(**demo_results.settings['learning'])
    held = learned_pulse_functions(LearnedFunctions.from_dict(
        demo_results.learning[BEYOND_MODE]['functions']), BEYOND_MODE)
    step = demo_results.settings.get('friction_step_coulomb_scale')
    # The machine's own seed is the demo's row already (demo --set plant.seed=2).
    jobs = [(config, s, settings, held, FEEDS_MM_MIN, tuple(PAPER_S_CURVES), step)
            for s in seeds if s != config.plant.seed]

    def done(_, job, row):
        if progress is not None:
            own = row['own']
            progress(f"seed {row['seed']}: {row['trials']} trials, within the floor + "
                     f"{FLOOR_MARGIN_UM:g} um in {own['within_floor_count']} of "
                     f"{own['cell_count']}, largest {own['worst_peak_above_floor_um']:.2f} um; "
                     f"relearned {_relearning(own.get('relearning'))} um")
    rows = or_default(executor).map(_job, jobs, done)   # in seed order
    demo = demo_results.beyond.get(BEYOND_MODE) or {}
    demo_worst = max(demo.get('cells') or [{'peak_above_floor_um': float('nan')}],
                     key=lambda r: r['peak_above_floor_um'])
    return {'mode': BEYOND_MODE, 'demo_seed': config.plant.seed, 'rows': rows,
            'demo': {'within_floor_count': demo.get('within_floor_count'),
                     'reduced_85_count': demo.get('reduced_85_count'),
                     'worst_peak_above_floor_um': demo_worst['peak_above_floor_um'],
                     'relearning': demo.get('relearning')}}


def _relearning(rl: Mapping | None) -> str:
    if not rl:
        return '-'
    peak = rl.get('peak_above_floor_um')
    return (f"{rl['relearn_trials']} ({100 * (rl.get('fraction') or 0.0):.0f} %), "
            + ('-' if peak is None else f'{peak:.2f}'))


def markdown(study: Mapping) -> list:
    """Return the report's section on the noise seeds as Markdown lines."""
    if not study or not study.get('rows'):
        return []
    n = study['rows'][0]['own']['cell_count']
    demo = study['demo']
    out = ["## Beyond the paper: how much is the encoder's luck (noise seeds)", '',
           f"Mode `{study['mode']}` learned and judged again on the core runner with other "
           "seeds of the plant's noise (`plant.seed`; the demo's is "
           f"{study['demo_seed']}). The noise is the grating scale's 20 nm, but through the "
           "motor encoder's 1 um count it decides when counts fall, and a run's peaks move "
           "by up to a count with it. \"Held\": the demo's own functions judged on that seed "
           '(the judging\'s luck alone); "own": learned on that seed too (what a user of that '
           'machine would see).', '',
           f'| seed | learning: trials / machine time (s) | within floor + '
           f'{FLOOR_MARGIN_UM:g} um: held / own (of {n}) | largest peak above the floor: '
           'held / own (um) | reduced >= 85 %: held / own | after the friction step (own): '
           'relearning trials, peaks above the floor (um) |', '|---|---|---|---|---|---|',
           f"| {study['demo_seed']} (demo) | - | {demo['within_floor_count']} | "
           f"{demo['worst_peak_above_floor_um']:.2f} | {demo['reduced_85_count']} | "
           f"{_relearning(demo.get('relearning'))} |"]
    for r in study['rows']:
        h, o = r.get('held', {}), r['own']
        out.append(f"| {r['seed']} | {r['trials']} / {r['machine_time_s']:.1f} | "
                   f"{h.get('within_floor_count', '-')} / {o['within_floor_count']} | "
                   f"{h.get('worst_peak_above_floor_um', float('nan')):.2f} "
                   f"({h.get('worst_cell', '-')}) / {o['worst_peak_above_floor_um']:.2f} "
                   f"({o['worst_cell']}) | {h.get('reduced_85_count', '-')} / "
                   f"{o['reduced_85_count']} | {_relearning(o.get('relearning'))} |")
    all_in = sum(r['own']['within_floor_count'] == n for r in study['rows']) + int(
        demo['within_floor_count'] == n)
    out += ['', f'Every cell within the floor + {FLOOR_MARGIN_UM:g} um on {all_in} of '
            f"{len(study['rows']) + 1} seeds (each learned on its own seed, the demo's "
            "included): near the floor the verdict is the count's luck as much as the "
            "learning's (docs/method-beyond.md).", '']
    return out
