"""
The paper's experiments, run on a machine (core or graph), producing the report's data.

Order, as on the real machine (Figure 6): evaluate J on a test circle; J > J_r says learning
is necessary; learn (pulse duration learning, coarse and fine amplitude learning, GRNN);
enable compensation; then the comparison runs of Section 5 (circles R = 25 mm at four feeds,
Tables 3 and 4; S-curves S1-S4, Table 5) for every method; then the time-varying case:
a friction step, its detection by online monitoring of J, relearning, recovery.
"""
from __future__ import annotations

import dataclasses
import math
import time

from . import versions
from .beyond import beyond_summary
from .bound import BOUND_MODE, friction_model_bound
from .paper_results import (BEYOND_MODE, CircleRuns, COMBINED_MODE, FULL_ONLY_MODES, MODES,
                            OFF_GRID_CIRCLES, OFF_GRID_MODES, PaperResults, PULSE_OPTION_MODES,
                            SCurveRuns, TimeVarying)
from .paper_tables import FEEDS_MM_MIN, QUICK_FEEDS_MM_MIN, RADIUS_M
from ..client.machine import indicators_for, machine_changes
from ..core.indicators import INDICATOR_KEYS, reconstructed_monitoring_times_s
from ..core.learning import LearningSettings, OnlineMonitor
from ..core.learning.trials import learned_pulse_functions
from ..core.trajectory import circle, mm_min_to_m_s, paper_s_curve, PAPER_S_CURVES

RECONSTRUCTIONS = [
    'Reverse acceleration on a circle a = R omega^2 = F^2 / R; estimated online from the '
    "position command's second difference at the reversal.",
    'Reversal at the sample k where dP(k) dP(k-1) < 0 (last non-zero sign after a dwell); the '
    'pulse starts there in the new direction.',
    'Trapezoidal pulse V = s A min(1, t/Tr, (Td - t)/Tr) on the velocity command, Tr = 2 ms.',
    'Evaluation function J = RMS tracking error over the monitoring time Tm after a '
    'reversal; pulse duration learning evaluation J_D = peak + mean absolute error.',
    'Monitoring time Tm = t3 - t0: from the reversal to the disappearance (last sample above '
    '10 % of the peak) of the uncompensated friction error at the same motion; every method '
    'judged over that Tm; in learning, Tm(a) piecewise linear through the interval '
    "measurement's four anchors.",
    'A_max = a_allow Tr, A0 = k A_max; duration sweep from 2 Tr to 1.5 T(a) in dTd; coarse '
    'stage dA_c = (A_max - A0)/N_c; fine stage dA_f = 2 dA_c / N_f around interpolated A_e.',
    'Optimal pulse duration function piecewise linear through the four learned points; '
    'optimal pulse amplitude function a GRNN on log a with leave-one-out smoothing.',
    "Learning motion: a reversal under constant reverse acceleration (as on the paper's "
    'R = 50 mm learning circles near their reversals), 0.25 s before and after.',
    'Disturbance observer dob: bandwidth by a stated rule, the largest g <= 2 pi / (10 Ts) '
    "keeping 6 dB gain margin both ways and one extra period of delay with the drive's delay "
    'and current lag, and encoder-quantisation force noise <= 10 % of Coulomb friction.',
    "Disturbance observer dob_paper (the paper's WDOB): one bandwidth for both axes, "
    "calibrated so its X peak contour errors lie within +-35 % of Table 3's WDOB.",
    'Relearning after a friction change (efficient learner): duration and amplitude searched '
    'again at the four anchors only, the amplitude array rescaled.',
    'Table 3 headers inferred as peak contour, abs mean, abs peak, RMS (see NOTES.md).',
]


def _clean(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if k.endswith('per_reversal'):
            continue
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        out[k] = v
    return out


class Progress:
    """Stage counter and a one-line status for people watching a long run."""

    def __init__(self, total: int, sink=None):
        self.total, self.done, self.sink = total, 0, sink
        self.t0 = time.perf_counter()

    def step(self, text: str) -> None:
        self.done += 1
        self.say(text)

    def say(self, text: str) -> None:
        if self.sink is not None:
            self.sink(self.done, self.total, text, time.perf_counter() - self.t0)


def run_paper_experiments(machine, quick: bool = False, learner: str = 'efficient',
                          learning_settings: LearningSettings | None = None,
                          friction_step: float = 1.4, progress_sink=None,
                          keep_records: bool = True, compare_paper_learner: bool = False):
    """Everything the report needs: (PaperResults, records dict)."""
    settings = learning_settings or LearningSettings(learner=learner)
    feeds = QUICK_FEEDS_MM_MIN if quick else FEEDS_MM_MIN
    curves = ('S2',) if quick else tuple(PAPER_S_CURVES)
    off_grid = () if quick else OFF_GRID_CIRCLES
    modes = tuple(m for m in MODES if not (quick and m in FULL_ONLY_MODES))
    total = (4 + 2 * (not quick) + len(feeds) * len(modes) + len(curves) * len(modes) + 8
             + len(off_grid) * len(OFF_GRID_MODES))
    if compare_paper_learner:
        total += 1
    if not quick:
        # the controls' laws carried (experiments/controls.py): 4 learnings, every cell
        total += 4 + len(feeds) + len(curves) + len(off_grid)
    prog = Progress(total, progress_sink)
    records: dict = {}
    results = PaperResults(settings={'learning': dataclasses.asdict(settings),
                                     'monitoring_time':
                                         'reconstructed: t3 - t0 of the uncompensated motion',
                                     'machine': machine.name, 'quick': quick,
                                     'friction_step_coulomb_scale': friction_step},
                           versions=versions(), reconstructions=list(RECONSTRUCTIONS))
    changed = machine_changes(getattr(machine, 'config', None))
    if changed:
        # A run on a changed machine says so (cnc-friction demo --set NAME=VALUE).
        results.settings['machine_changes'] = changed

    # Figure 6: evaluate J, learning is necessary when J > J_r.
    test = circle(RADIUS_M, mm_min_to_m_s(1000.0))
    _, ind0 = machine.run(test, 'none')
    j_r_um = settings.required_J_m * 1e6
    j0 = max(ind0['J_x_um'], ind0['J_y_um'])
    results.flow = {'J_before_um': j0, 'J_r_um': j_r_um, 'learning_necessary': j0 > j_r_um}
    prog.step(f'evaluated J = {j0:.2f} um against J_r = {j_r_um:.2f} um')

    def learning_progress(p):
        prog.say(f'learning: {p.stage} a={p.reverse_acceleration_m_s2 * 1e3:.3g} mm/s^2 '
                 f'trial {p.trial_count} ({100 * p.fraction_done:.0f} %)')

    learned, stats = machine.learn(settings, progress=learning_progress)
    stats['functions'] = learned.to_dict()
    results.learning = stats
    prog.step(f"learned ({stats['trials']} trials, {stats['machine_time_s']:.0f} s machine time)")
    learned_pos, stats_pos = machine.learn(settings, mode='position_pulse',
                                           progress=learning_progress)
    results.learning['position_pulse'] = dict(stats_pos.items())
    prog.step(f"position pulse learned ({stats_pos['trials']} trials)")
    beyond: dict = {}   # mode -> learned functions, beyond the paper
    for mode in (*PULSE_OPTION_MODES, BEYOND_MODE, COMBINED_MODE):
        # The combined mode is learned with the observer on: an observer added after
        # learning spoils the result.
        if mode in modes:
            beyond[mode], stats_m = machine.learn(settings, mode=mode,
                                                  progress=learning_progress)
            stats_m['functions'] = beyond[mode].to_dict()
            results.learning[mode] = dict(stats_m.items())
            prog.step(f"{mode} learned ({stats_m['trials']} trials, "
                      f"{stats_m['machine_time_s']:.0f} s machine time)")
    learned_ff = beyond[BEYOND_MODE]
    if compare_paper_learner:
        paper_settings = dataclasses.replace(settings, learner='paper')
        learned_paper, stats_paper = machine.learn(paper_settings, progress=learning_progress)
        results.learning['comparison'] = {'paper': stats_paper}
        prog.step(f"paper learner: {stats_paper['trials']} trials")
    functions = {'pulse': learned_pulse_functions(learned),
                 'position_pulse': learned_pulse_functions(learned_pos, 'position_pulse')}
    functions.update({m: learned_pulse_functions(f, m) for m, f in beyond.items()})

    def run_modes(program, name, modes_run=modes):
        modes = {}
        tm = None
        for mode in modes_run:   # "none" first: its record gives every mode's Tm
            if mode == 'friction_free':
                rec, _ = machine.run(program, 'none', friction_free=True)
            else:
                rec, _ = machine.run(program, mode, functions.get(mode))
            if tm is None:
                tm = reconstructed_monitoring_times_s(rec)
            modes[mode] = _clean(indicators_for(rec, program, tm))
            if keep_records:
                records[f'{name}_{mode}'] = rec
            prog.step(f'{name} {mode}')
        if BEYOND_MODE in modes_run:
            # The limit of any current feed-forward, on the core (experiments/bound.py).
            rec = friction_model_bound(program, getattr(machine, 'config', None))
            modes[BOUND_MODE] = _clean(indicators_for(rec, program, tm))
        return modes

    results.circle = [CircleRuns.of(RADIUS_M, f, run_modes(circle(RADIUS_M, mm_min_to_m_s(f)),
                                                           f'circle_F{f:g}'))
                      for f in feeds]
    results.s_curve = [SCurveRuns.of(name, run_modes(paper_s_curve(name, axis='x'),
                                                     f's_curve_{name}'))
                       for name in curves]
    results.off_grid_circle = [
        CircleRuns.of(radius_m, f, run_modes(circle(radius_m, mm_min_to_m_s(f)),
                                             f'off_grid_R{radius_m * 1e3:g}_F{f:g}',
                                             OFF_GRID_MODES))
        for radius_m, f in off_grid]

    if not quick:
        # Carried to a control (issue 20): fitted and learned, judged in every cell.
        from .controls_carried import carry_to_controls
        results.controls = carry_to_controls(
            machine, settings, functions['pulse'], functions[BEYOND_MODE], results,
            learned.rise_time_s, machine.config.controller.sample_period_s, prog.step)
        results.controls['settings'] = {'a_min_m_s2': settings.a_min_m_s2,
                                        'a_max_m_s2': settings.a_max_m_s2}
    results.time_varying = time_varying_case(machine, settings, learned, functions['pulse'],
                                             friction_step, prog)
    results.learning['relearn_trials'] = results.time_varying.relearn_trials
    results.time_varying_of[BEYOND_MODE] = time_varying_case(
        machine, settings, learned_ff, functions[BEYOND_MODE], friction_step, prog, BEYOND_MODE)
    results.beyond[BEYOND_MODE] = beyond_summary(results)
    for mode in PULSE_OPTION_MODES:
        if mode in modes:
            results.beyond[mode] = beyond_summary(results, mode)
    return results, records


def reversals_in_time_order(ind: dict) -> list:
    """Return (axis, per-reversal row) of a motion's indicators, both axes, in time order."""
    return sorted(((a, r) for a in 'xy' for r in ind[f'{a}_per_reversal']),
                  key=lambda e: (e[1]['time_s'], e[0]))


def monitor_reversal(monitor: OnlineMonitor, axis: str, row: dict) -> bool:
    """Feed one per-reversal indicator row (um) to the monitor; return learning_necessary."""
    return monitor.update(axis, row['direction'], row['reverse_acceleration_m_s2'],
                          row['J_um'] * 1e-6, row['tracking_error_abs_peak_um'] * 1e-6)


def time_varying_case(machine, settings, learned, functions, friction_step, prog,
                      mode='pulse') -> TimeVarying:
    """
    Run compensated circles while the friction steps up.

    J monitored after every reversal (the Figure 6 box "evaluate and monitor online"),
    relearning when it says so.
    """
    program = circle(RADIUS_M, mm_min_to_m_s(1000.0))
    rec, _ = machine.run(program, 'none')
    tm = reconstructed_monitoring_times_s(rec)
    monitor = OnlineMonitor(settings.required_J_m)
    trace: list = []
    clock = {'t': 0.0}

    def circles(fns, n):
        """
        Run n circles.

        Returns (last indicators, trace index where learning became necessary or None).
        """
        last, necessary_at = None, None
        for _ in range(n):
            rec, _ = machine.run(program, mode, fns)
            ind = indicators_for(rec, program, tm)
            last = ind
            for axis, r in reversals_in_time_order(ind):
                t, j = r['time_s'], r['J_um']
                flagged = monitor_reversal(monitor, axis, r)
                if flagged and necessary_at is None:
                    necessary_at = len(trace)
                trace.append({'index': len(trace), 'machine_time_s': clock['t'] + t,
                              'J_x_um': j if axis == 'x' else None,
                              'J_y_um': j if axis == 'y' else None, 'event': ''})
            clock['t'] += program.duration_s
        return last, necessary_at

    # Online monitoring's references first (one reversal per axis and direction a circle),
    # then the step, and circles enough for a majority of its window to see it.
    before, _ = circles(functions, monitor.settings.reference_reversals)
    machine.set_friction_scale(friction_step)
    step_index = len(trace)
    after, necessary_at = circles(functions, monitor.settings.window_reversals // 2 + 1)
    rec, _ = machine.run(program, 'none')   # the reference the reductions need
    after_none = indicators_for(rec, program, tm)
    detected = None if necessary_at is None else necessary_at - step_index + 1
    trace[step_index]['event'] = 'friction step'
    if necessary_at is not None and necessary_at != step_index:
        trace[necessary_at]['event'] = 'learning necessary'
    prog.step(f'{mode}, friction x{friction_step}: learning necessary after {detected} '
              'reversals')
    # Relearned as the mode table chooses (learning.relearning 'by_mode').
    relearned, stats = machine.learn(settings, initial=learned, mode=mode)
    prog.step(f"relearned in {stats['trials']} trials")
    monitor.reset()
    relearned_index = len(trace)
    recovered, _ = circles(learned_pulse_functions(relearned, mode), 1)
    trace[relearned_index]['event'] = 'relearned'
    prog.step('recovered')
    machine.set_friction_scale(1.0)
    prog.step('friction restored')
    keys = [f'{a}_{k}' for a in 'xy' for k in INDICATOR_KEYS] + ['J_x_um', 'J_y_um']
    return TimeVarying(before={k: before[k] for k in keys},
                       after_step={k: after[k] for k in keys},
                       after_step_none={k: after_none[k] for k in keys},
                       after_relearning={k: recovered[k] for k in keys},
                       mode=mode, relearn_trials=stats['trials'],
                       first_trials=learned.trial_count,
                       relearn_machine_time_s=stats['machine_time_s'],
                       relearn_wall_time_s=stats['wall_time_s'],
                       detected_after_reversals=detected,
                       step={'step_coulomb_scale': friction_step},
                       functions_after_relearning=relearned.to_dict(), j_trace=trace)
