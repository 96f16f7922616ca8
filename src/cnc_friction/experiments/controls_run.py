"""
The controls' comparison alone, on the core runner (issue 20).

What the demo's "Carried to a control" measures, without the rest of the demo:

    python -m cnc_friction.cli.controls_run --out controls.json
    python -m cnc_friction.cli.controls_run --from-report out/report.json --out c.json

It learns the pulse and the feed-forward as the demo does (the same first learnings, the same
numbers), runs every cell with none, pulse and feedforward, then carry_to_controls
(``--set NAME=VALUE``: another machine, as the demo's --set). With
--from-report it takes the learned functions and those cells from a demo's report.json and
only carries; the JSON this module writes serves as such a report too (it keeps the learned
functions and the cells), so a second run skips to the controls. The JSON has the report's
'controls' and 'settings' keys, so ``cnc-friction export --control C --machine-file FILE``
reads it.
"""
from __future__ import annotations

import json
import time

from .paper import _clean
from .paper_results import BEYOND_MODE, CircleRuns, OFF_GRID_CIRCLES, PaperResults, SCurveRuns
from .paper_tables import FEEDS_MM_MIN, RADIUS_M

CELL_MODES = ('none', 'pulse', BEYOND_MODE)   # what the controls are compared with


def paper_cells(machine, functions: dict, say) -> PaperResults:
    """Return the demo's cells (circles, S1-S4, off-grid) run with CELL_MODES."""
    from ..client.machine import indicators_for
    from ..core.indicators import reconstructed_monitoring_times_s
    from ..core.trajectory import circle, mm_min_to_m_s, paper_s_curve, PAPER_S_CURVES

    def run_modes(program, name):
        out, tm = {}, None
        for mode in CELL_MODES:   # none first: its record gives every mode's Tm
            rec, _ = machine.run(program, mode, functions.get(mode))
            tm = tm if tm is not None else reconstructed_monitoring_times_s(rec)
            out[mode] = _clean(indicators_for(rec, program, tm))
        say(f'{name}: none, pulse, feedforward')
        return out
    results = PaperResults()
    results.circle = [CircleRuns.of(RADIUS_M, f, run_modes(circle(RADIUS_M, mm_min_to_m_s(f)),
                                                           f'F{f:g}')) for f in FEEDS_MM_MIN]
    results.s_curve = [SCurveRuns.of(n, run_modes(paper_s_curve(n, axis='x'), n))
                       for n in PAPER_S_CURVES]
    results.off_grid_circle = [
        CircleRuns.of(r, f, run_modes(circle(r, mm_min_to_m_s(f)), f'R{r * 1e3:g} F{f:g}'))
        for r, f in OFF_GRID_CIRCLES]
    return results


def run(from_report: str | None = None, say=lambda text: None, only=None,
        config=None) -> dict:
    """
    Return the paper results' layout with 'controls' carried on the core (``only``: those).

    ``config``: the machine (MachineConfig; default the default machine).
    """
    from .controls_carried import carry_to_controls
    from ..client.machine import CoreMachine
    from ..core.learning import LearningSettings
    from ..core.learning.trials import learned_pulse_functions
    from ..core.learning.types import LearnedFunctions
    t0 = time.perf_counter()
    machine = CoreMachine(config)
    settings = LearningSettings(learner='efficient')
    if from_report:
        with open(from_report) as f:
            results = PaperResults.from_dict(json.load(f))
        pulse = LearnedFunctions.from_dict(results.learning['functions'])
        ff = LearnedFunctions.from_dict(results.learning[BEYOND_MODE]['functions'])
    else:
        pulse, st = machine.learn(settings)
        say(f"pulse learned ({st['trials']} trials)")
        ff, st_ff = machine.learn(settings, mode=BEYOND_MODE)
        say(f"feedforward learned ({st_ff['trials']} trials)")
    functions = {'pulse': learned_pulse_functions(pulse),
                 BEYOND_MODE: learned_pulse_functions(ff, BEYOND_MODE)}
    if not from_report:
        results = paper_cells(machine, functions, say)
        results.learning = {**st, 'functions': pulse.to_dict(),
                            BEYOND_MODE: {**st_ff, 'functions': ff.to_dict()}}
    carried = carry_to_controls(machine, settings, functions['pulse'], functions[BEYOND_MODE],
                                results, pulse.rise_time_s,
                                machine.config.controller.sample_period_s, say, only)
    carried['settings'] = {'a_min_m_s2': settings.a_min_m_s2,
                           'a_max_m_s2': settings.a_max_m_s2}
    results.controls = carried
    from ..client.machine import machine_changes
    results.settings = {'machine': 'core', 'from_report': from_report,
                        'machine_changes': machine_changes(machine.config),
                        'wall_time_s': time.perf_counter() - t0}
    return results.to_dict()


def summary_lines(carried: dict) -> list:
    """Return one line per control: learning cost, cells learned >= fitted, reductions."""
    from .controls_carried import RIVAL
    out = []
    for c, s in carried['summary'].items():
        st, w = carried['learning'][c], s['worst_reduction']
        out.append(f"{c}: {st['trials']} trials, {st['machine_time_s']:.1f} s machine time; "
                   f"learned >= fitted in {s['learned_at_least_as_good_cells']} of "
                   f"{s['cells']} cells; smallest reduction fitted {100 * w['fitted']:.1f} %, "
                   f"learned {100 * w['learned']:.1f} %, {RIVAL[c]} "
                   f'{100 * w[RIVAL[c]]:.1f} %')
        for b in s['not_as_good']:
            out.append(f"    learned < fitted: {b['cell']} {b['axis']} "
                       f"{b['learned_peak_um']:.2f} um against {b['fitted_peak_um']:.2f} um")
    return out
