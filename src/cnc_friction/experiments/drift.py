"""
The drift study: does online monitoring see every friction drift, does relearning recover.

For each drift (friction steps both ways, a warm-up ramp, a change on one axis only, one in one
reversal direction only) and each learned mode, on the machine the demo runs (the node graph by
default), from the learned functions:

1. the monitored circle (R = 25 mm, F = 1000 mm/min) runs until online monitoring has its
   references (core OnlineMonitor, the supervisor's own rule);
2. the drift, and circles until monitoring says learning is necessary (or a cap): after how
   many reversals of the axis;
3. relearning warm-started from the functions in use, and a fresh learning on the drifted
   machine for comparison: peaks, trials, machine time.

Then the false alarms: compensated circles of several feeds and radii with no drift, the plant's
noise seed changed at every circle, and the reversals at which learning was called necessary.
docs/method-learning.md ("Online monitoring", "The drift study") says what is judged and why.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import contextmanager
import dataclasses
from dataclasses import dataclass
import math

from .paper import monitor_reversal, Progress, reversals_in_time_order
from .paper_tables import FEEDS_MM_MIN, RADIUS_M
from ..client.machine import indicators_for
from ..core.indicators import reconstructed_monitoring_times_s
from ..core.learning import LearnedFunctions, LearningSettings, MonitoringSettings, OnlineMonitor
from ..core.learning.trials import learned_pulse_functions
from ..core.trajectory import circle, mm_min_to_m_s

MONITORED_FEED_MM_MIN = 1000.0
DETECTION_LIMIT_REVERSALS = 10      # of the axis: the goal a drift of 15 % or more must meet
MAX_CIRCLES = 8                     # after a step: 16 reversals of each axis
RAMP_CIRCLE_CAP = 80                # a 10 min ramp is about 64 circles of 9.4 s
RECOVERY_FRACTION = 0.10            # relearned within 10 % of a fresh learning ...
RECOVERY_FLOOR_UM = 0.3             # ... or 0.3 um, whichever is larger
RELEARNING_TRIAL_FRACTION = 0.30    # with at most 30 % of the fresh learning's trials
# The false-alarm circles: (radius m, feed mm/min), the demo's cells and the off-grid ones.
FALSE_ALARM_CELLS = ((0.025, 1000.0), (0.025, 2000.0), (0.025, 3000.0), (0.010, 1500.0),
                     (0.025, 4000.0), (0.025, 500.0), (0.040, 700.0))
SUMMARY_KEYS = tuple(f'{a}_tracking_error_abs_peak_um' for a in 'xy') + ('J_x_um', 'J_y_um')


@dataclass(frozen=True)
class Drift:
    """
    One change of friction.

    kind 'step': Fc and Fs times ``scale`` on both axes; 'ramp': the same falling linearly to
    ``scale`` over ``ramp_s`` of machining; 'axis': Fc and Fs of ``axis`` only; 'direction':
    Fc and Fs of ``axis`` in its negative direction only (the plant's per-direction friction).
    """

    name: str
    kind: str
    scale: float
    axis: str = ''
    ramp_s: float = 0.0

    def plant_values(self, nominal: dict, scale: float | None = None) -> dict:
        """Return the plant parameters (core dotted names) of this drift at ``scale``."""
        s = self.scale if scale is None else scale
        if self.kind in ('step', 'ramp'):
            return {'drift.step_coulomb_scale': s}
        f = f'{self.axis}.friction.'
        if self.kind == 'axis':
            return {f + 'coulomb_N': nominal[f + 'coulomb_N'] * s,
                    f + 'static_N': nominal[f + 'static_N'] * s}
        return {f + 'negative_direction_scale': s}

    def at(self, machining_s: float) -> float:
        """Return the scale after ``machining_s`` of machining since the drift began."""
        if self.kind != 'ramp':
            return self.scale
        return 1.0 + (self.scale - 1.0) * min(max(machining_s / self.ramp_s, 0.0), 1.0)


STEP_SCALES = (0.5, 0.7, 0.85, 1.2, 1.4, 2.0)
DRIFTS = tuple(Drift(f'step x{s:g}', 'step', s) for s in STEP_SCALES) + (
    Drift('warm-up: -30 % over 10 min', 'ramp', 0.7, ramp_s=600.0),
    Drift('x axis only x0.7', 'axis', 0.7, axis='x'),
    Drift('x axis, negative direction only x0.7', 'direction', 0.7, axis='x'))


def nominal_values(config) -> dict:
    """Return the plant values every drift starts from (and is restored to)."""
    out = {'drift.step_coulomb_scale': 1.0}
    for a in ('x', 'y'):
        fr = getattr(config.plant, a).friction
        out.update({f'{a}.friction.coulomb_N': fr.coulomb_N, f'{a}.friction.static_N': fr.static_N,
                    f'{a}.friction.negative_direction_scale': fr.negative_direction_scale})
    return out


def _summary(ind: dict) -> dict:
    return {k: ind[k] for k in SUMMARY_KEYS}


class _Monitored:
    """The monitored circle, run again and again, every reversal fed to the monitor."""

    def __init__(self, machine, monitor: OnlineMonitor, functions, mode: str, tm):
        self.machine, self.monitor, self.functions, self.mode = machine, monitor, functions, mode
        self.program = circle(RADIUS_M, mm_min_to_m_s(MONITORED_FEED_MM_MIN))
        self.tm = tm
        self.reversals = {'x': 0, 'y': 0}
        self.detected: dict | None = None

    def indicators(self, functions) -> dict:
        """Run the monitored circle once with ``functions``, unmonitored."""
        rec, _ = self.machine.run(self.program, self.mode, functions)
        return indicators_for(rec, self.program, self.tm)

    def circle(self) -> dict:
        ind = self.indicators(self.functions)
        for axis, row in reversals_in_time_order(ind):
            self.reversals[axis] += 1
            if monitor_reversal(self.monitor, axis, row) and self.detected is None:
                self.detected = dict(self.reversals)
                self.detected['reasons'] = self.monitor.reasons()
        return ind


def drift_case(machine, settings: LearningSettings, learned: LearnedFunctions, mode: str,
               drift: Drift, nominal: dict, tm, monitoring: MonitoringSettings | None = None,
               fresh: bool = True, say: Callable[[str], None] = lambda text: None,
               judged: 'JudgedCircles | None' = None) -> dict:
    """One drift on one mode: detection, relearning and (``fresh``) a fresh learning."""
    monitoring = monitoring or MonitoringSettings()
    monitor = OnlineMonitor(settings.required_J_m, monitoring)
    functions = learned_pulse_functions(learned, mode)
    run = _Monitored(machine, monitor, functions, mode, tm)
    machine.set_plant_parameters(nominal)
    for _ in range(monitoring.reference_reversals):   # one reversal per stream and circle
        before = run.circle()
    run.reversals = {'x': 0, 'y': 0}
    after, machining_s, scale = None, 0.0, drift.at(0.0)
    cap = RAMP_CIRCLE_CAP if drift.kind == 'ramp' else MAX_CIRCLES
    reached_15 = None   # reversals of each axis before the drift reached 15 %
    for _ in range(cap):
        scale = drift.at(machining_s)
        if reached_15 is None and abs(scale - 1.0) >= 0.15 - 1e-9:
            reached_15 = dict(run.reversals)
        machine.set_plant_parameters(drift.plant_values(nominal, scale))
        ind = run.circle()
        machining_s += run.program.duration_s
        after = after if drift.kind != 'ramp' and after is not None else ind
        if run.detected is not None:
            break
    detected = run.detected
    # Relearning and the fresh learning on the machine as it is now (a ramp held where it was
    # detected: both learn the same machine).
    relearned, stats = machine.learn(settings, initial=learned, mode=mode)
    recovered = run.indicators(learned_pulse_functions(relearned, mode))
    say(f'{mode}, {drift.name}: detected after '
        f"{'-' if detected is None else max(detected['x'], detected['y'])} reversals, "
        f"relearned in {stats['trials']} trials")
    out = {'mode': mode, 'drift': drift.name, 'kind': drift.kind, 'scale': drift.scale,
           'scale_at_detection': scale, 'machining_s': machining_s,
           'detected_after_reversals': None if detected is None else
           {a: detected[a] for a in 'xy'},
           'detection_reasons': [] if detected is None else detected['reasons'],
           'reversals_before_15_percent': reached_15,
           'before': _summary(before), 'after_drift': _summary(after),
           'after_relearning': _summary(recovered),
           'relearning_trials': stats['trials'],
           'relearning_machine_time_s': stats['machine_time_s']}
    if judged is not None:
        out['after_relearning_cells'] = judged.peaks(machine, mode, relearned)
    if fresh:
        learned_fresh, stats_fresh = machine.learn(settings, mode=mode)
        out['fresh'] = _summary(run.indicators(learned_pulse_functions(learned_fresh, mode)))
        if judged is not None:
            out['fresh_cells'] = judged.peaks(machine, mode, learned_fresh)
        out['fresh_trials'] = stats_fresh['trials']
        out['fresh_machine_time_s'] = stats_fresh['machine_time_s']
        out.update(recovery_verdict(out))
        say(f'{mode}, {drift.name}: fresh learning {stats_fresh["trials"]} trials')
    machine.set_plant_parameters(nominal)
    return out


class JudgedCircles:
    """The paper's circles (R = 25 mm at four feeds), each over its own reconstructed Tm."""

    def __init__(self, machine, feeds=FEEDS_MM_MIN):
        self.programs = {f'F{f:g}': circle(RADIUS_M, mm_min_to_m_s(f)) for f in feeds}
        self.tms = {}
        for name, program in self.programs.items():
            rec, _ = machine.run(program, 'none')
            self.tms[name] = reconstructed_monitoring_times_s(rec)

    def peaks(self, machine, mode: str, functions) -> dict:
        """Cell name -> the peaks and J of ``functions`` (learned functions) there."""
        out = {}
        pulse_functions = learned_pulse_functions(functions, mode)
        for name, program in self.programs.items():
            rec, _ = machine.run(program, mode, pulse_functions)
            out[name] = _summary(indicators_for(rec, program, self.tms[name]))
        return out


def recovery_verdict(row: dict) -> dict:
    """
    Relearned peaks against the fresh learning's: the issue's 10 % or 0.3 um, 30 % trials.

    Over the paper's circles when the row has them (``*_cells``), else the monitored circle.
    """
    if 'fresh_cells' in row:
        pairs = [(row['fresh_cells'][c], row['after_relearning_cells'][c])
                 for c in row['fresh_cells']]
    else:
        pairs = [(row['fresh'], row['after_relearning'])]
    excess = []
    for fresh_row, relearned_row in pairs:
        for a in 'xy':
            key = f'{a}_tracking_error_abs_peak_um'
            fresh, relearned = fresh_row[key], relearned_row[key]
            allowed = max(fresh * (1.0 + RECOVERY_FRACTION), fresh + RECOVERY_FLOOR_UM)
            excess.append(relearned - allowed)
    fraction = row['relearning_trials'] / row['fresh_trials'] if row['fresh_trials'] else math.nan
    return {'recovery_excess_um': max(excess), 'recovered': max(excess) <= 0.0,
            'relearning_trial_fraction': fraction,
            'within_trial_budget': fraction <= RELEARNING_TRIAL_FRACTION}


def detection_verdict(row: dict) -> bool | None:
    """Say whether a drift of 15 % or more was detected within the limit (None: smaller)."""
    if abs(row['scale'] - 1.0) < 0.15 - 1e-9:
        return None
    d = row['detected_after_reversals']
    if d is None:
        return False
    # Counted from where the drift reached 15 % (a step: at once; a ramp: later); a ramp
    # detected before it got there (no such count) is in time too.
    start = row['reversals_before_15_percent']
    if start is None:
        return True
    return min(d[a] - start[a] for a in 'xy') <= DETECTION_LIMIT_REVERSALS


@contextmanager
def seed_restored(machine, restore_seed: int | None):
    """
    Within the block, ``set_seed(seed)`` (yielded) sets the plant's noise seed of ``machine``.

    Afterwards, however the block ends, the seed is ``restore_seed`` again (None: left as the
    block set it).
    """
    try:
        yield lambda seed: machine.set_plant_parameters({'seed': int(seed)})
    finally:
        if restore_seed is not None:
            machine.set_plant_parameters({'seed': int(restore_seed)})


def false_alarm_study(machine, settings: LearningSettings, learned: LearnedFunctions,
                      mode: str, reversals: int, base_seed: int = 1000,
                      monitoring: MonitoringSettings | None = None,
                      cells=FALSE_ALARM_CELLS, say: Callable[[str], None] = lambda text: None,
                      restore_seed: int | None = None) -> dict:
    """
    Count the reversals at which learning was called necessary on circles with no drift.

    The plant's noise seed changes at every circle (base_seed + circle number), so each
    reversal sees other noise than the references did. A false alarm is counted at every
    reversal after which learning is necessary; the monitor then forgets its last reversals
    (as after a relearning that found nothing to change) and goes on.
    """
    monitor = OnlineMonitor(settings.required_J_m, monitoring)
    functions = learned_pulse_functions(learned, mode)
    programs = [circle(r, mm_min_to_m_s(f)) for r, f in cells]
    tms = {}
    count = alarms = circles = 0
    per_cell = {f'R{r * 1e3:g}_F{f:g}': 0 for r, f in cells}
    alarm_reasons: list = []
    with seed_restored(machine, restore_seed) as set_seed:
        while count < reversals:
            k = circles % len(cells)
            program, name = programs[k], f'R{cells[k][0] * 1e3:g}_F{cells[k][1]:g}'
            set_seed(base_seed + circles)
            if k not in tms:
                rec, _ = machine.run(program, 'none')
                tms[k] = reconstructed_monitoring_times_s(rec)
            rec, _ = machine.run(program, mode, functions)
            ind = indicators_for(rec, program, tms[k])
            for axis, row in reversals_in_time_order(ind):
                count += 1
                if monitor_reversal(monitor, axis, row):
                    alarms += 1
                    per_cell[name] += 1
                    alarm_reasons.extend(monitor.reasons())
                    monitor.clear_recent()
            circles += 1
            if circles % len(cells) == 0:
                say(f'{mode}: {count} reversals without drift, {alarms} false alarms')
    return {'mode': mode, 'reversals': count, 'circles': circles, 'false_alarms': alarms,
            'false_alarms_per_cell': per_cell, 'reasons': alarm_reasons[:10]}


def run_drift_study(machine, settings: LearningSettings, learned: dict, config,
                    drifts: Sequence[Drift] = DRIFTS, false_alarm_reversals: int = 1000,
                    fresh: bool = True, monitoring: MonitoringSettings | None = None,
                    progress_sink=None) -> dict:
    """
    Run the whole study for each mode in ``learned`` (mode -> nominal machine's functions).

    ``config``: the machine's MachineConfig, for the nominal friction and seed it is restored to.
    """
    modes = tuple(learned)
    prog = Progress(len(modes) * (len(drifts) + 1), progress_sink)
    nominal = nominal_values(config)
    program = circle(RADIUS_M, mm_min_to_m_s(MONITORED_FEED_MM_MIN))
    machine.set_plant_parameters(nominal)
    rec, _ = machine.run(program, 'none')
    tm = reconstructed_monitoring_times_s(rec)
    judged = JudgedCircles(machine)
    rows = []
    for mode in modes:
        for drift in drifts:
            rows.append(drift_case(machine, settings, learned[mode], mode, drift, nominal, tm,
                                   monitoring, fresh, prog.say, judged))
            prog.step(f'{mode}, {drift.name} done')
    alarms = []
    for mode in modes:
        alarms.append(false_alarm_study(machine, settings, learned[mode], mode,
                                        false_alarm_reversals, monitoring=monitoring,
                                        say=prog.say, restore_seed=config.plant.seed))
        prog.step(f'{mode}: false alarms counted')
    for row in rows:
        row['detected_in_time'] = detection_verdict(row)
    return {'monitoring': dataclasses.asdict(monitoring or MonitoringSettings()),
            'required_J_um': settings.required_J_m * 1e6,
            'monitored_circle': {'radius_mm': RADIUS_M * 1e3,
                                 'feed_mm_min': MONITORED_FEED_MM_MIN},
            'drifts': rows, 'false_alarms': alarms,
            'goals': {'detection_limit_reversals': DETECTION_LIMIT_REVERSALS,
                      'recovery_fraction': RECOVERY_FRACTION,
                      'recovery_floor_um': RECOVERY_FLOOR_UM,
                      'relearning_trial_fraction': RELEARNING_TRIAL_FRACTION}}


def _pair(row: dict, key: str) -> str:
    if key not in row:
        return '-'
    return ' / '.join(f"{row[key][f'{a}_tracking_error_abs_peak_um']:.2f}" for a in 'xy')


def markdown(study) -> list:
    """Return the report's section on the drift study as Markdown lines."""
    if not study or not study.get('drifts'):
        return []
    g, m = study['goals'], study['monitoring']
    c = study['monitored_circle']
    out = ['## Online monitoring and relearning under drift (the drift study)', '',
           f"On the {study.get('machine', 'demo')} machine, from the functions learned on the "
           f"nominal machine: the monitored circle (R = {c['radius_mm']:g} mm, "
           f"{c['feed_mm_min']:g} mm/min) until online monitoring has its references, the "
           'drift, circles until it says learning is necessary, then relearning (warm-started) '
           'and, for comparison, a fresh learning on the drifted machine. Monitoring: per axis '
           f"and direction, J_r = {study['required_J_um']:g} um where the learned functions "
           f"met it, and a degradation of J by +{100 * m['J_margin']:.0f} % + "
           f"{m['J_floor_m'] * 1e6:g} um or of the peak by +{100 * m['peak_margin']:.0f} % + "
           f"{m['peak_floor_m'] * 1e6:g} um over the reference, at "
           f"{m['window_reversals'] // 2 + 1} of the last {m['window_reversals']} reversals "
           '(docs/method-learning.md). Goals: a '
           f"drift of 15 % or more detected within {g['detection_limit_reversals']} reversals of "
           f"the axis; relearned peaks within {100 * g['recovery_fraction']:.0f} % or "
           f"{g['recovery_floor_um']:g} um of the fresh learning's with at most "
           f"{100 * g['relearning_trial_fraction']:.0f} % of its trials.", '',
           '| mode | drift | detected after (reversals of x / y) | in time | peaks before (x / y, '
           'um) | after the drift | relearned | fresh learning | relearning trials (of fresh) '
           '| machine time (s) | recovered |', '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in study['drifts']:
        d = r['detected_after_reversals']
        verdict = r.get('detected_in_time')
        fraction = r.get('relearning_trial_fraction')
        detected = 'not detected' if d is None else f"{d['x']} / {d['y']}"
        out.append(
            f"| {r['mode']} | {r['drift']} | {detected}"
            f" | {'-' if verdict is None else ('yes' if verdict else 'no')} | {_pair(r, 'before')}"
            f" | {_pair(r, 'after_drift')} | {_pair(r, 'after_relearning')} | {_pair(r, 'fresh')}"
            f" | {r['relearning_trials']}"
            + (f' ({100 * fraction:.0f} %)' if fraction is not None else '')
            + f" | {r['relearning_machine_time_s']:.1f} | "
            + ('-' if 'recovered' not in r else
               ('yes' if r['recovered'] else f"no (+{r['recovery_excess_um']:.2f} um)")) + ' |')
    judged = [r for r in study['drifts'] if r.get('detected_in_time') is not None]
    in_time = sum(bool(r['detected_in_time']) for r in judged)
    out += ['', f'Detected in time: {in_time} of {len(judged)} drifts of 15 % or more.']
    recovered = [r for r in study['drifts'] if 'recovered' in r]
    if recovered:
        out.append(f"Recovered as the goal asks: {sum(r['recovered'] for r in recovered)} of "
                   f'{len(recovered)}; within the trial budget: '
                   f"{sum(r['within_trial_budget'] for r in recovered)} of {len(recovered)}.")
    for f in study['false_alarms']:
        out.append(f"False alarms, {f['mode']}: {f['false_alarms']} of {f['reversals']} "
                   f"compensated reversals without drift ({f['circles']} circles over "
                   f"{len(f['false_alarms_per_cell'])} feeds and radii, the noise seed changed "
                   'at every circle).')
    return out + ['']


# Relearning variants of the trade-off: (name, settings changes), cheapest first.
RELEARNING_VARIANTS = (
    ('rescale, 3 anchors', {'relearning': 'rescale', 'relearning_anchors': 3}),
    ('rescale, 4 anchors', {'relearning': 'rescale', 'relearning_anchors': 4}),
    ('factors, 3 anchors', {'relearning': 'factors', 'relearning_anchors': 3}),
    ('factors, 3 anchors, duration first', {'relearning': 'factors', 'relearning_anchors': 3,
                                            'relearning_duration_first': True}),
    ('factors, 4 anchors', {'relearning': 'factors', 'relearning_anchors': 4}),
    ('full (every point, warm-started)', {'relearning': 'full'}))


def relearning_tradeoff(make_machine: Callable, settings: LearningSettings,
                        learned: LearnedFunctions, mode: str, scales=STEP_SCALES,
                        variants=RELEARNING_VARIANTS,
                        say: Callable[[str], None] = lambda text: None) -> dict:
    """
    Trials against recovery: each relearning variant after each friction step, on fresh machines.

    ``make_machine()`` gives a machine at the nominal friction (the core runner: this is many
    learnings). Judged on the paper's circles against a fresh learning on the same drifted
    machine, as the drift study judges.
    """
    judged = JudgedCircles(make_machine())
    fresh = {}
    for s in scales:
        m = make_machine()
        m.set_friction_scale(s)
        f, stats = m.learn(settings, mode=mode)
        fresh[s] = {'peaks': judged.peaks(m, mode, f), 'trials': stats['trials']}
        say(f'{mode}: fresh learning at x{s:g}, {stats["trials"]} trials')
    rows = []
    for name, changes in variants:
        cases = []
        for s in scales:
            m = make_machine()
            m.set_friction_scale(s)
            f, stats = m.learn(dataclasses.replace(settings, **changes), initial=learned,
                               mode=mode)
            row = {'scale': s, 'relearning_trials': stats['trials'],
                   'fresh_trials': fresh[s]['trials'],
                   'after_relearning_cells': judged.peaks(m, mode, f),
                   'fresh_cells': fresh[s]['peaks']}
            row.update(recovery_verdict(row))
            ratios = [row['after_relearning_cells'][c][k] / row['fresh_cells'][c][k]
                      for c in row['fresh_cells'] for k in SUMMARY_KEYS[:2]]
            row['peak_ratio'] = sum(ratios) / len(ratios)
            cases.append(row)
        say(f'{mode}: {name} done')
        rows.append({'variant': name, 'settings': changes, 'cases': cases,
                     'mean_trial_fraction': sum(c['relearning_trial_fraction']
                                                for c in cases) / len(cases),
                     'max_trial_fraction': max(c['relearning_trial_fraction'] for c in cases),
                     'recovered_count': sum(c['recovered'] for c in cases),
                     'mean_peak_ratio': sum(c['peak_ratio'] for c in cases) / len(cases),
                     'worst_excess_um': max(c['recovery_excess_um'] for c in cases)})
    return {'mode': mode, 'scales': list(scales), 'variants': rows,
            'fresh': {str(s): v for s, v in fresh.items()}}
