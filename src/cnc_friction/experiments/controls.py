"""
Carried to a control (issue 20): each control's values fitted and learned, then judged.

Fitted: core/controls_fit.py, least squares to the learned functions. Learned: the Figure 6
machinery's bracket search (core/learning/search.py, ask/tell) on the control's own
parameters, each trial the learning motion (core/learning/trials.py) at a learning anchor,
judged by J over the monitoring time after the reversal, summed over the axes (a control holds
one set for both here). The trials run on the machine (core or graph) with the control's
values as slave parameters. docs/method-controls.md says what each learning searches.
"""
from __future__ import annotations

from dataclasses import asdict, replace
import math

import numpy as np

from .paper_tables import RADIUS_M
from ..core import controls, controls_fit
from ..core.indicators import (evaluation_function_J_m, INDICATOR_KEYS, monitoring_samples,
                               PEAK_KEYS, reconstructed_monitoring_times_s)
from ..core.learning.search import bracket_search
from ..core.learning.trials import MATCH_SAMPLES, trial_program
from ..core.learning.types import PulseSetting, Trial
from ..core.modes import CONTROL_LAW, modes_of_kind

CONTROLS = modes_of_kind(CONTROL_LAW)
# Each bracket search stops after this many trials (criteria, not always unimodal).
MAX_EVALUATIONS = 10
# The controls' trials are judged from this long before the reversal (window_J_m).
PRE_WINDOW_S = 0.1


def anchors(settings) -> tuple[float, ...]:
    """Return the four learning anchors: a_min, a_1, a_2, a_max."""
    return (settings.a_min_m_s2, settings.a_1_m_s2, settings.a_2_m_s2, settings.a_max_m_s2)


def _pulse_sets(functions) -> list:
    """Return the (A(a), T(a)) pairs of every channel of learned PulseFunctions."""
    out = []
    for ch in functions.channels():
        out.append((functions.amplitude[ch], functions.duration[ch]))
    return out


def fitted(settings, pulse_functions, feedforward_functions, rise_time_s: float,
           ts: float) -> dict:
    """Return {control: parameters} fitted to the learned pulse (and ISG to the feed-forward)."""
    grid = controls_fit.acceleration_grid(settings.a_min_m_s2, settings.a_max_m_s2)
    out = {}
    if pulse_functions is not None:
        target = controls_fit.target_pulses(_pulse_sets(pulse_functions), grid, rise_time_s, ts)
        out['sinumerik'], _ = controls_fit.fit_sinumerik(target, grid, ts)
        out['heidenhain'] = controls_fit.fit_heidenhain(target, grid, ts, settings.a_1_m_s2)
        out['fagor'] = controls_fit.fit_fagor(target, grid, ts)
    if feedforward_functions is not None:
        out['isg'] = controls_fit.fit_isg(_pulse_sets(feedforward_functions), grid,
                                          RADIUS_M)   # ISG's table: the test circles'
    for control, p in out.items():
        controls.check(control, p)
    return out


class ControlTrials:
    """Trials of a control's law at the learning anchors on a machine; counts them."""

    def __init__(self, machine, control: str, settings):
        self.machine, self.control, self.settings = machine, control, settings
        self.trials = 0
        self.machine_time_s = 0.0
        self.tm: dict = {}
        self.none_J: dict = {}   # (a, axis) -> J uncompensated: the scale of each term

    def _run(self, a: float, mode: str, tm: float):
        trial = Trial(a, {'x': None, 'y': None}, tm, 'control')
        program = trial_program(trial, self.settings)
        record, _ = self.machine.run(program, mode)
        self.trials += 1
        self.machine_time_s += program.duration_s
        return record, trial, program

    def monitoring_time_s(self, a: float) -> float:
        """Return Tm at ``a``: t3 - t0 of an uncompensated trial (one trial, counted)."""
        if a not in self.tm:
            record, _, program = self._run(a, 'none', self.settings.monitoring_time_s)
            tm = reconstructed_monitoring_times_s(record)
            self.tm[a] = max(v for v in tm.values() if math.isfinite(v)) if any(
                math.isfinite(v) for v in tm.values()) else self.settings.monitoring_time_s
            for axis in ('x', 'y'):
                # over the same window length; the reversal is under the same acceleration
                self.none_J[(a, axis)] = window_J_m(record, program, axis, self.tm[a])
        return self.tm[a]

    def J_m(self, params, accelerations) -> float:
        """
        Return J relative to no compensation, summed over the axes and ``accelerations``.

        Relative, so that every anchor counts alike (as every cell's reduction does): in
        metres the high accelerations' larger errors would outweigh the low ones.
        """
        reason = controls.refusal(self.control, params)
        if reason:
            return math.inf
        self.machine.set_control_parameters(self.control, params)
        total = 0.0
        for a in accelerations:
            tm = self.monitoring_time_s(a)
            record, trial, program = self._run(a, self.control, tm)
            js = [window_J_m(record, program, axis, tm) / self.none_J[(a, axis)]
                  for axis in ('x', 'y')]
            if not all(math.isfinite(j) for j in js):
                return math.inf
            total += sum(js)
        return total


def window_J_m(record, program, axis: str, tm_s: float) -> float:
    """
    Return J over the reversal's window, from PRE_WINDOW_S before it to Tm after.

    A control's law may act before its reversal (HEIDENHAIN's parabola, ISG's look-ahead):
    the paper's window (after the reversal only) would not see what that early part does,
    and a search would push the pulse early. Every control is judged over the same window.
    """
    ts = record.sample_period_s
    t_expected = program.metadata['reversal_times_s'][0][0]
    match = [r for r in record.reversals_of(axis)
             if abs(r.time_s - t_expected) <= MATCH_SAMPLES * ts]
    if not match:
        return math.inf
    k = match[0].index
    e = record.tracking_error_m(axis)[max(k - int(round(PRE_WINDOW_S / ts)), 0):
                                      k + monitoring_samples(tm_s, ts)]
    if not e.size or not np.all(np.isfinite(e)):
        return math.inf
    return evaluation_function_J_m(e)


def minimise(criterion, center: float, step: float, lower: float, upper: float,
             tolerance: float) -> tuple[float, float]:
    """Drive the learner's bracket search on one parameter: (best value, criterion there)."""
    gen = bracket_search(lambda x: PulseSetting(x, 0.0, 0.0), center, step, lower, upper,
                         tolerance, MAX_EVALUATIONS)
    try:
        candidate = next(gen)
        while True:
            candidate = gen.send(criterion(candidate.amplitude_m_s))
    except StopIteration as stop:
        outcome = stop.value
    if outcome.best is None:
        return center, math.inf
    return outcome.best.amplitude_m_s, outcome.best_value


def _search(trials, make, field_value, accelerations, lo, hi, rel_step=0.3, rel_tol=0.05):
    x0 = field_value
    step = max(abs(x0) * rel_step, (hi - lo) * 0.01)
    tol = max(abs(x0) * rel_tol, (hi - lo) * 1e-3)
    return minimise(lambda x: trials.J_m(make(x), accelerations), min(max(x0, lo), hi), step,
                    lo, hi, tol)


def learn_sinumerik(trials: ControlTrials, start):
    """Learn dn and a time constant at each anchor, then the characteristic and one constant."""
    s = trials.settings
    points = []
    for a in anchors(s):
        dn0 = controls.sinumerik_amplitude_mm_min(start, a) or 30.0

        def at(dn, tau):
            return replace(start, FRICT_COMP_ADAPT_ENABLE=False, FRICT_COMP_CONST_MAX_mm_min=dn,
                           FRICT_COMP_TIME_s=tau)
        tau = start.FRICT_COMP_TIME_s
        dn, _ = _search(trials, lambda x: at(x, tau), dn0, (a,), 0.0, 600.0)
        tau, _ = _search(trials, lambda x: at(dn, x), tau, (a,), 0.0005, 0.15)
        dn, _ = _search(trials, lambda x: at(x, tau), dn, (a,), 0.0, 600.0)
        points.append((a, dn, tau))
    a_pts = np.array([p[0] for p in points])
    lo, hi = a_pts[0] / 2.0, a_pts[-1] * 2.0

    def law(tau):
        # the learned points' areas (dn tau) kept under the one time constant
        dn = [p[1] * p[2] / tau for p in points]
        a1, a2, a3, dmax, dmin = controls_fit.fit_characteristic(a_pts, dn, lo, hi)
        return replace(start, FRICT_COMP_ADAPT_ENABLE=True, FRICT_COMP_TIME_s=tau,
                       FRICT_COMP_CONST_MAX_mm_min=min(dmax, 6000.0),
                       FRICT_COMP_CONST_MIN_mm_min=min(dmin, 6000.0),
                       FRICT_COMP_ACCEL1_m_s2=a1, FRICT_COMP_ACCEL2_m_s2=a2,
                       FRICT_COMP_ACCEL3_m_s2=a3)
    tau0 = float(np.median([p[2] for p in points]))
    tau, _ = _search(trials, law, tau0, anchors(s), 0.0005, 0.15)
    return law(tau), {'anchor_points': [{'a_m_s2': a, 'dn_mm_min': d, 'time_s': t}
                                        for a, d, t in points]}


def learn_heidenhain(trials: ControlTrials, start):
    """
    Strength, width, time offset at the reference acceleration, then the correction.

    The time offset is a velocity, so its time tc = offset / a changes with a: what is best
    at the reference acceleration can be poor at the others. So the reference stage's result
    is kept only if it does better over every anchor than the start (the fitted values), and
    from the better of the two the correction, the width and the offset are searched over
    every anchor (what one width and one offset can do for all).
    """
    s = trials.settings
    ref = s.a_1_m_s2
    p0 = replace(start, compRefAcc_m_s2=ref)
    p = replace(p0, compFFAdjust_mm=0.0)
    for name, lo, hi in (('compStrength_mm', 0.0, 1.0), ('compWidth_s', 0.001, 0.3),
                         ('compTimeOffset_mm_min', -200.0, 200.0)):
        p = _searched(trials, p, name, (ref,), lo, hi)
    kept = trials.J_m(p, anchors(s)) <= trials.J_m(p0, anchors(s))
    p = p if kept else p0
    for name, lo, hi in (('compFFAdjust_mm', -0.05, 0.05), ('compWidth_s', 0.001, 0.3),
                         ('compTimeOffset_mm_min', -200.0, 200.0)):
        p = _searched(trials, p, name, anchors(s), lo, hi)
    return p, {'reference_stage_kept': kept}


def _searched(trials, p, name, accelerations, lo, hi):
    """Return ``p`` with the field ``name`` searched by the bracket search."""
    x, _ = _search(trials, lambda v: replace(p, **{name: v}), getattr(p, name), accelerations,
                   lo, hi)
    return replace(p, **{name: x})


def learn_fagor(trials: ControlTrials, start):
    """One amplitude and one duration over every anchor (the shape the fit chose)."""
    p = start
    for name, lo, hi in (('BAKANOUT_mm_min', 0.0, 600.0), ('BAKTIME_ms', 1.0, 100.0),
                         ('BAKANOUT_mm_min', 0.0, 600.0)):
        p = _searched(trials, p, name, anchors(trials.settings), lo, hi)
    return p, {}


def learn_isg(trials: ControlTrials, start):
    """Learn the table's level (one factor on its currents), then its build-up travel."""
    base = list(start.table_currents_A)

    def scaled(f):
        return replace(start, table_currents_A=[f * c for c in base])
    f, _ = _search(trials, scaled, 1.0, anchors(trials.settings), 0.0, 4.0)
    p = scaled(f)
    travel, _ = _search(trials, lambda v: replace(p, P_COMP_00043_build_up_travel_0_1um=int(
        round(v))), float(p.P_COMP_00043_build_up_travel_0_1um), anchors(trials.settings),
        0.0, 2000.0, rel_tol=0.1)
    return replace(p, P_COMP_00043_build_up_travel_0_1um=int(round(travel))), {
        'current_factor': f}


LEARNERS = {'sinumerik': learn_sinumerik, 'heidenhain': learn_heidenhain,
            'fagor': learn_fagor, 'isg': learn_isg}


def learn(machine, control: str, settings, start) -> tuple:
    """Return (learned parameters, stats: trials, machine time) of ``control`` on ``machine``."""
    trials = ControlTrials(machine, control, settings)
    params, extra = LEARNERS[control](trials, start)
    controls.check(control, params)
    return params, {'trials': trials.trials, 'machine_time_s': trials.machine_time_s, **extra}


def values(params) -> dict:
    """Return the parameters as a plain dict (lists stay lists)."""
    return asdict(params)


# -- judged in every cell ----------------------------------------------------------------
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
