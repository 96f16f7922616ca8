"""
Carried to a control (issue 20): each control's values fitted and learned.

Fitted: core/controls_fit.py, least squares to the learned functions. Learned: the Figure 6
machinery's bracket search (core/learning/search.py, ask/tell) on the control's own
parameters, each trial the learning motion (core/learning/trials.py) at a learning anchor,
judged by J as the cells judge (after the reversal over Tm; from where the law starts acting
when it acts before the reversal). A control whose machine data are per axis
(controls.PER_AXIS_CONTROLS) gets a set per axis, each searched on its own axis's J in the
same trials (the learning motion reverses both axes); the others hold one set, judged by J
summed over the axes. The trials run on the machine (core or graph) with the control's values
as slave parameters. docs/method-controls.md says what each learning searches; every cell
judged with both: experiments/controls_carried.py.
"""
from __future__ import annotations

from dataclasses import asdict, replace
import math

import numpy as np

from .paper_tables import RADIUS_M
from ..core import controls, controls_fit
from ..core.indicators import (evaluation_function_J_m, monitoring_samples,
                               reconstructed_monitoring_times_s)
from ..core.learning.search import bracket_search
from ..core.learning.trials import MATCH_SAMPLES, trial_program
from ..core.learning.types import PulseSetting, Trial
from ..core.modes import CONTROL_LAW, modes_of_kind

CONTROLS = modes_of_kind(CONTROL_LAW)
# Each bracket search stops after this many trials (criteria, not always unimodal).
MAX_EVALUATIONS = 10


def anchors(settings) -> tuple[float, ...]:
    """Return the four learning anchors: a_min, a_1, a_2, a_max."""
    return (settings.a_min_m_s2, settings.a_1_m_s2, settings.a_2_m_s2, settings.a_max_m_s2)


def _pulse_sets(functions, axis: str | None = None) -> list:
    """Return the (A(a), T(a)) pairs of the channels of learned PulseFunctions (of ``axis``)."""
    chs = [ch for ch in functions.channels() if axis is None or ch[0] == axis]
    return [(functions.amplitude[ch], functions.duration[ch]) for ch in chs]


def fitted(settings, pulse_functions, feedforward_functions, rise_time_s: float,
           ts: float) -> dict:
    """Return {control: parameters} fitted to the learned pulse (and ISG to the feed-forward)."""
    grid = controls_fit.acceleration_grid(settings.a_min_m_s2, settings.a_max_m_s2)
    out = {}
    if pulse_functions is not None:
        def target(axis=None):
            return controls_fit.target_pulses(_pulse_sets(pulse_functions, axis), grid,
                                              rise_time_s, ts)
        both = target()
        # per axis where the control keeps machine data per axis: each axis's own functions
        by_axis = {a: target(a) if _pulse_sets(pulse_functions, a) else both
                   for a in controls.AXES}
        out['sinumerik'] = {a: controls_fit.fit_sinumerik(t, grid, ts)[0]
                            for a, t in by_axis.items()}
        out['heidenhain'] = controls_fit.fit_heidenhain(both, grid, ts, settings.a_1_m_s2)
        out['fagor'] = {a: controls_fit.fit_fagor(t, grid, ts) for a, t in by_axis.items()}
    if feedforward_functions is not None:
        out['isg'] = controls_fit.fit_isg(_pulse_sets(feedforward_functions), grid,
                                          RADIUS_M)   # ISG's table: the test circles'
    for control, p in out.items():
        for q in controls.axis_sets(control, p).values():
            controls.check(control, q)
    return out


def refusal(control: str, params) -> str | None:
    """Return why one set or a per-axis {'x', 'y'} of ``control`` is refused, or None."""
    try:
        sets = controls.axis_sets(control, params)
    except ValueError as exc:
        return str(exc)
    for q in sets.values():
        reason = controls.refusal(control, q)
        if reason:
            return reason
    return None


def lead_s(control: str, params, a: float, ts: float) -> float:
    """
    Return how long before the reversal ``control``'s law starts acting at ``a`` (>= 0).

    HEIDENHAIN's parabola may start before it, ISG's current decays over its look-ahead
    cycles before it; the pulses of SINUMERIK and Fagor start at it.
    """
    if control == 'heidenhain':
        return max(-controls.pulse_window_s(control, params, a)[0], 0.0)
    if control == 'isg':
        return params.P_COMP_00044_lookahead_cycles * ts
    return 0.0


class ControlTrials:
    """Trials of a control's law at the learning anchors on a machine; counts them."""

    def __init__(self, machine, control: str, settings):
        self.machine, self.control, self.settings = machine, control, settings
        self.trials = 0
        self.machine_time_s = 0.0
        self.tm: dict = {}
        self.none: dict = {}      # a -> (record, program) uncompensated: each term's scale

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
            self.none[a] = (record, program)
        return self.tm[a]

    def J_axes(self, params, accelerations) -> dict:
        """
        Return {axis: J relative to no compensation, summed over ``accelerations``}.

        Relative, so that every anchor counts alike (as every cell's reduction does): in
        metres the high accelerations' larger errors would outweigh the low ones. The
        uncompensated J is taken over the same window. ``params``: one set, or {'x', 'y'}.
        """
        if refusal(self.control, params):
            return {axis: math.inf for axis in controls.AXES}
        self.machine.set_control_parameters(self.control, params)
        total = dict.fromkeys(controls.AXES, 0.0)
        for a in accelerations:
            tm = self.monitoring_time_s(a)
            record, trial, program = self._run(a, self.control, tm)
            none_record, none_program = self.none[a]
            for axis, q in _per_axis(self.control, params).items():
                lead = lead_s(self.control, q, a, record.sample_period_s)
                score = SCORES.get(self.control, evaluation_function_J_m)
                j = (window_score(record, program, axis, tm, lead, score)
                     / window_score(none_record, none_program, axis, tm, lead, score))
                total[axis] += j if math.isfinite(j) else math.inf
        return total

    def J_m(self, params, accelerations) -> float:
        """Return J relative to no compensation, summed over the axes and ``accelerations``."""
        return sum(self.J_axes(params, accelerations).values())


def _per_axis(control: str, params) -> dict:
    """Return {axis: the set that axis uses} of one set or a per-axis {'x', 'y'}."""
    sets = controls.axis_sets(control, params)
    return {axis: sets.get(axis, sets.get('both')) for axis in controls.AXES}


def peak_m(e_m) -> float:
    """Return the peak |e|: what the cells' verdict compares (core/indicators.py)."""
    return float(np.abs(e_m).max())


# How a control's trial is scored over its window (default J, the RMS). HEIDENHAIN's by the
# peak, as the cells are judged: its parabola spreads its area over ~100 ms, so the RMS over
# Tm rewards area the peak does not (at the anchors, J preferred a correction whose peaks
# were worse; docs/method-controls.md).
SCORES = {'heidenhain': peak_m}


def window_J_m(record, program, axis: str, tm_s: float, lead_s: float = 0.0) -> float:
    """Return J over the reversal's window (window_score)."""
    return window_score(record, program, axis, tm_s, lead_s, evaluation_function_J_m)


def window_score(record, program, axis: str, tm_s: float, lead_s: float = 0.0,
                 score=evaluation_function_J_m) -> float:
    """
    Return ``score`` (J unless told) over the reversal's window: ``lead_s`` before it to Tm after.

    With lead 0 it is the window the cells are judged over (core/indicators.py). A law that
    acts before its reversal (HEIDENHAIN's parabola, ISG's look-ahead) is judged from where
    it starts, so that what its early part does is seen, and no earlier: the error before
    that no law changes, and the cells do not see it.
    """
    ts = record.sample_period_s
    t_expected = program.metadata['reversal_times_s'][0][0]
    match = [r for r in record.reversals_of(axis)
             if abs(r.time_s - t_expected) <= MATCH_SAMPLES * ts]
    if not match:
        return math.inf
    k = match[0].index
    e = record.tracking_error_m(axis)[max(k - int(round(lead_s / ts)), 0):
                                      k + monitoring_samples(tm_s, ts)]
    if not e.size or not np.all(np.isfinite(e)):
        return math.inf
    return score(e)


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


def minimise_axes(criterion, centers: dict, steps: dict, lower: float, upper: float,
                  tolerances: dict) -> dict:
    """
    Drive one bracket search per axis in the same trials: {axis: (best value, criterion)}.

    ``criterion({axis: value})`` returns {axis: its criterion}; each search is told its own
    axis's value (the axes are separate drives, one trial judges both). An axis whose search
    has ended keeps its best value while the other goes on.
    """
    gens = {a: bracket_search(lambda x: PulseSetting(x, 0.0, 0.0), centers[a], steps[a], lower,
                              upper, tolerances[a], MAX_EVALUATIONS) for a in centers}
    asked = {a: next(g).amplitude_m_s for a, g in gens.items()}
    done: dict = {}
    while asked:
        told = criterion({**{a: v[0] for a, v in done.items()}, **asked})
        for a in list(asked):
            try:
                asked[a] = gens[a].send(told[a]).amplitude_m_s
            except StopIteration as stop:
                out = stop.value
                done[a] = ((out.best.amplitude_m_s, out.best_value) if out.best is not None
                           else (centers[a], math.inf))
                del asked[a]
    return done


def _step_tol(x0, lo, hi, rel_step=0.3, rel_tol=0.05):
    return (max(abs(x0) * rel_step, (hi - lo) * 0.01), max(abs(x0) * rel_tol, (hi - lo) * 1e-3))


def _search(trials, make, field_value, accelerations, lo, hi, rel_step=0.3, rel_tol=0.05):
    x0 = field_value
    step, tol = _step_tol(x0, lo, hi, rel_step, rel_tol)
    return minimise(lambda x: trials.J_m(make(x), accelerations), min(max(x0, lo), hi), step,
                    lo, hi, tol)


def _search_axes(criterion, x0: dict, lo, hi, rel_step=0.3, rel_tol=0.05) -> dict:
    """Return {axis: best value} of per-axis searches of ``criterion`` warm-started at x0."""
    st = {a: _step_tol(x, lo, hi, rel_step, rel_tol) for a, x in x0.items()}
    got = minimise_axes(criterion, {a: min(max(x, lo), hi) for a, x in x0.items()},
                        {a: v[0] for a, v in st.items()}, lo, hi, {a: v[1] for a, v in st.items()})
    return {a: v[0] for a, v in got.items()}


def _sum_axes(parts) -> dict:
    out = dict.fromkeys(controls.AXES, 0.0)
    for part in parts:
        for a, v in part.items():
            out[a] += v
    return out


def learn_sinumerik(trials: ControlTrials, start):
    """
    Per axis: the one time constant jointly over the anchors, dn at each, the characteristic.

    MD32540 is one value for every acceleration, so it is searched over all anchors at once
    (J summed), each anchor at its own dn (the characteristic off): at each candidate the
    anchors' areas dn tau from the first dn stage are kept, since the area is what mostly
    sets the error, so the search sees the time constant's shape alone. dn is then learned
    again at each anchor under that time constant (not derived from the area: a longer
    constant's area carried to a shorter one overcompensates), and the characteristic is
    fitted through the four points (characteristic_through). The machine data are per axis:
    each axis's values are searched on its own J, both in the same trials.
    """
    s = trials.settings
    start = _per_axis('sinumerik', start)
    tau0 = {a: p.FRICT_COMP_TIME_s for a, p in start.items()}

    def at(dn, tau):
        return {a: replace(start[a], FRICT_COMP_ADAPT_ENABLE=False,
                           FRICT_COMP_CONST_MAX_mm_min=dn[a], FRICT_COMP_TIME_s=tau[a])
                for a in controls.AXES}

    def dn_at_each(tau, dns):
        # dns: {axis: [dn at each anchor]} -> the learned ones
        out = {a: [] for a in controls.AXES}
        for i, acc in enumerate(anchors(s)):
            got = _search_axes(lambda v: trials.J_axes(at(v, tau), (acc,)),
                               {a: dns[a][i] for a in controls.AXES}, 0.0, 600.0)
            for a in controls.AXES:
                out[a].append(got[a])
        return out
    dn_first = dn_at_each(tau0, {a: [controls.sinumerik_amplitude_mm_min(start[a], acc) or 30.0
                                     for acc in anchors(s)] for a in controls.AXES})

    def kept_area(tau, i):
        return {a: dn_first[a][i] * tau0[a] / tau[a] for a in controls.AXES}

    def joint_J(tau):
        return _sum_axes(trials.J_axes(at(kept_area(tau, i), tau), (acc,))
                         for i, acc in enumerate(anchors(s)))
    got = minimise_axes(joint_J, tau0, {a: max(t * 0.3, 0.0015) for a, t in tau0.items()},
                        0.0005, 0.15, {a: max(t * 0.05, 0.00015) for a, t in tau0.items()})
    tau = {a: got[a][0] for a in controls.AXES}
    dn = dn_at_each(tau, {a: [kept_area(tau, i)[a] for i in range(len(anchors(s)))]
                          for a in controls.AXES})
    a_pts = np.array(anchors(s))
    out = {}
    for a in controls.AXES:
        a1, a2, a3, dmax, dmin = characteristic_through(a_pts, dn[a])
        out[a] = replace(start[a], FRICT_COMP_ADAPT_ENABLE=True, FRICT_COMP_TIME_s=tau[a],
                         FRICT_COMP_CONST_MAX_mm_min=min(dmax, 6000.0),
                         FRICT_COMP_CONST_MIN_mm_min=min(dmin, 6000.0),
                         FRICT_COMP_ACCEL1_m_s2=a1, FRICT_COMP_ACCEL2_m_s2=a2,
                         FRICT_COMP_ACCEL3_m_s2=a3)
    return out, {'time_constant_s': tau,
                 'anchor_points': {a: [{'a_m_s2': float(acc), 'dn_mm_min': d}
                                       for acc, d in zip(a_pts, dn[a])] for a in controls.AXES}}


def characteristic_through(a_points, dn_points):
    """
    Return (a1, a2, a3, dn_max, dn_min): the characteristic closest to the line through points.

    Four points do not determine the five values: fitted to the points alone, the break
    points can put a spike of dn_max between two anchors, where no trial looked (a cell
    there is overcompensated). So it is fitted to the points joined by straight lines in
    log a, sampled on the fit's grid over the anchors' range (what commissioning does: plot
    dn_opt(a) and read the characteristic off the curve).
    """
    a = np.asarray(a_points, dtype=float)
    grid = controls_fit.acceleration_grid(a[0], a[-1])
    dn = np.interp(np.log(grid), np.log(a), np.asarray(dn_points, dtype=float))
    return controls_fit.fit_characteristic(grid, dn, a[0] / 2.0, a[-1] * 2.0)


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
    """
    Per axis: one amplitude and one duration over every anchor (the shape the fit chose).

    Fagor's parameters are per axis: each axis's searched on its own J, in the same trials.
    """
    p = _per_axis('fagor', start)
    for name, lo, hi in (('BAKANOUT_mm_min', 0.0, 600.0), ('BAKTIME_ms', 1.0, 100.0),
                         ('BAKANOUT_mm_min', 0.0, 600.0)):
        def make(v, p=p, name=name):
            return {a: replace(p[a], **{name: v[a]}) for a in controls.AXES}
        got = _search_axes(lambda v, make=make: trials.J_axes(make(v), anchors(trials.settings)),
                           {a: getattr(p[a], name) for a in controls.AXES}, lo, hi)
        p = make(got)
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
    reason = refusal(control, params)
    if reason:
        raise ValueError(reason)
    return params, {'trials': trials.trials, 'machine_time_s': trials.machine_time_s, **extra}


def params_from_values(control: str, values):
    """Return the parameters of plain ``values`` (as values() writes): one set or per axis."""
    cls = controls.CONTROL_PARAMS[control]
    if isinstance(values, dict) and set(values) == set(controls.AXES):
        return {a: cls(**v) for a, v in values.items()}
    return cls(**values)


def values(params) -> dict:
    """Return the parameters as a plain dict (lists stay lists), per axis where per axis."""
    if isinstance(params, dict):
        return {a: asdict(p) for a, p in params.items()}
    return asdict(params)
