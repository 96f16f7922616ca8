"""
Relearning after friction changed: rescale the current functions instead of learning them.

This is the efficient learner's warm start, settings.relearning = "rescale".

On the simulated worktable a change of the friction level moves mostly the optimal pulse
durations (A Td tracks the charge the velocity integral needs) and the amplitudes only by a
few per cent, smoothly in the reverse acceleration. So relearning searches, at the four
anchors a_min, a_1, a_2, a_max only:
  1. the duration, with the current amplitude, criterion J_D (as pulse duration learning),
     warm-started at the current duration function: the new optimal duration function;
  2. the amplitude at that duration, criterion J, warm-started at the current amplitude;
and scales the whole optimal pulse amplitude array by the anchors' amplitude ratios
(interpolated in log a) before the GRNN is fitted again. About 8-10 trials per anchor.

With settings.relearning_anchors = 3 (or 2) only a_min, the anchor nearest their geometric
middle and a_max (or the ends) are searched; the other anchors' durations move by the ratio
the searched ones moved by, interpolated in log a, as the amplitudes do. The friction level
moves the optimum smoothly in a, so fewer anchors cost fewer trials for little loss
(docs/method-beyond.md: the feed-forward relearns over three).
"""
from __future__ import annotations

import math

import numpy as np

from .search import bracket_search
from .types import PulseSetting


def _warm_setup(L) -> None:
    """Tm(a) and the transition times of the current functions; channels without any dropped."""
    s = L.settings
    anchors = s.anchor_accelerations_m_s2
    # No interval measurement here: the trials are judged over the Tm(a) the current
    # functions were learned with (their interval measurement's t3 - t0), so that J and
    # J_D mean what they meant then; functions without one fall back to the settings' Tm.
    tm = tuple(L.initial.monitoring_times_s)
    if len(tm) == len(anchors) and all(math.isfinite(t) and t > 0.0 for t in tm):
        # Within the settings' window, as the interval measurement keeps them.
        L.monitoring_anchors_s = [min(t, s.monitoring_time_s) for t in tm]
    else:
        L.note(f'relearning: the current functions carry no Tm(a); trials judged over the '
               f"settings' monitoring_time_s = {s.monitoring_time_s:g} s")
    for ch in list(L.active):
        old = L.initial_functions(ch)
        if old is None:
            L.drop(ch, 'no current functions to rescale')
            continue
        L.points[ch].transition_times_s = list(old.transition_times_s)


def rescale_procedure(L):
    s = L.settings
    rise_s = s.rise_time_s
    anchors = s.anchor_accelerations_m_s2
    fine_step = s.fine_amplitude_increment_m_s
    a_max_pulse = s.max_amplitude_m_s
    L.expected_total_trials = len(anchors) * 9
    _warm_setup(L)

    def current_amplitude(ch, a):
        old = L.initial_functions(ch)
        return float(np.interp(a, old.optimal_accelerations_m_s2, old.optimal_amplitudes_m_s))

    every_anchor = anchors
    anchors = searched_anchors(anchors, s.relearning_anchors)
    # 1. the optimal durations at the anchors, with the current amplitudes
    for i, a in enumerate(anchors):
        L.expected_total_trials = L.trial_count + (len(anchors) - i) * 5 + len(anchors) * 4
        searches = {}
        for ch in L.active:
            old = L.initial_functions(ch)
            amplitude = current_amplitude(ch, a)
            duration_s = float(old.duration_function(a))
            searches[ch] = bracket_search(
                lambda t, A=amplitude: PulseSetting(A, t, rise_s), duration_s,
                s.duration_increment_s, s.initial_duration_s,
                max(4.0 * duration_s, s.initial_duration_s + s.duration_increment_s),
                0.5 * s.duration_increment_s)
        outcomes = yield from L.lockstep(a, 'pulse_duration_learning', searches, 'J_D_m',
                                         'relearning: duration at the current amplitude')
        L.add_points('duration', a, outcomes)
    for ch in L.active:
        old = L.initial_functions(ch)
        pts = L.points[ch].duration
        if not pts:
            continue
        xs = np.array([math.log(p[0]) for p in pts])
        rs = np.array([p[1] / float(old.duration_function(p[0])) for p in pts])
        for a in every_anchor:
            if a not in anchors:   # not searched: moved as the searched neighbours moved
                moved = float(old.duration_function(a)) * float(np.interp(math.log(a), xs, rs))
                pts.append((a, moved, math.nan, current_amplitude(ch, a)))
        pts.sort()
    L.build_duration_functions()

    # 2. the amplitudes at the anchors, at the new durations
    ratios: dict = {ch: [] for ch in L.active}
    for i, a in enumerate(anchors):
        L.expected_total_trials = L.trial_count + (len(anchors) - i) * 4
        searches = {}
        for ch in L.active:
            d = L.duration_functions[ch](a)
            searches[ch] = bracket_search(lambda A, d=d: PulseSetting(A, d, rise_s),
                                          min(current_amplitude(ch, a), a_max_pulse),
                                          fine_step, 0.0, a_max_pulse, 0.5 * fine_step)
        outcomes = yield from L.lockstep(a, 'coarse_learning_stage', searches, 'J_m',
                                         'relearning: amplitude at the new duration')
        L.add_points('coarse', a, outcomes)
        for ch, outcome in outcomes.items():
            base = current_amplitude(ch, a)
            if outcome.best is not None and base > 0.0:
                ratios[ch].append((math.log(a), outcome.best.amplitude_m_s / base))
    L.require_points('coarse')

    # 3. the optimal pulse amplitude array, rescaled; the GRNN is fitted in finish()
    for ch in L.active:
        old = L.initial_functions(ch)
        xs = np.array([r[0] for r in ratios[ch]])
        rs = np.array([r[1] for r in ratios[ch]])
        for a, amplitude in zip(old.optimal_accelerations_m_s2, old.optimal_amplitudes_m_s):
            scale = float(np.interp(math.log(a), xs, rs)) if xs.size else 1.0
            L.points[ch].fine.append((a, min(amplitude * scale, a_max_pulse), math.nan))
    return L.finish('efficient')


def searched_anchors(anchors, count: int) -> tuple:
    """
    Return the anchors relearning searches: all, or the ends and the one nearest their middle.

    The middle is geometric (the anchors span decades of reverse acceleration).
    """
    anchors = tuple(anchors)
    if count >= len(anchors):
        return anchors
    ends = (anchors[0], anchors[-1])
    if count <= 2:
        return ends
    middle = math.sqrt(anchors[0] * anchors[-1])
    inner = min(anchors[1:-1], key=lambda a: abs(math.log(a / middle)))
    return (anchors[0], inner, anchors[-1])


def factors_procedure(L):
    """
    Relearning by two factors per searched anchor, criterion J (settings.relearning 'factors').

    1. the amplitude factor k_A at the current duration, 2. the duration factor k_D at the
    new amplitude; each anchor's search starts at the factor the previous anchor found. The
    whole amplitude array and duration function are then scaled by k_A(a) and k_D(a),
    interpolated in log a between the anchors. A friction level scales what the compensation
    must supply (the pulse's charge A Td, the feed-forward's swing and build-up) about
    uniformly in a, so a factor found at a few anchors carries to the rest.
    """
    s = L.settings
    rise_s = s.rise_time_s
    a_max_pulse = s.max_amplitude_m_s
    anchors = searched_anchors(s.anchor_accelerations_m_s2, s.relearning_anchors)
    L.expected_total_trials = len(anchors) * 12
    _warm_setup(L)
    factors = {ch: {'A': [], 'D': []} for ch in L.active}

    def base(ch, a):
        old = L.initial_functions(ch)
        amplitude = float(np.interp(a, old.optimal_accelerations_m_s2,
                                    old.optimal_amplitudes_m_s))
        return amplitude, float(old.duration_function(a))

    def search(ch, a, which):
        amplitude, duration_s = base(ch, a)
        done = factors[ch][which]
        start = done[-1][1] if done else 1.0
        # The factor searched second applies to the point the first one found.
        k_a = dict(factors[ch]['A']).get(math.log(a), 1.0)
        k_d = dict(factors[ch]['D']).get(math.log(a), 1.0)
        if which == 'A':
            make = (lambda k, A=amplitude, d=k_d * duration_s:
                    PulseSetting(min(k * A, a_max_pulse), d, rise_s))
        else:
            make = (lambda k, A=min(k_a * amplitude, a_max_pulse), d=duration_s:
                    PulseSetting(A, k * d, rise_s))
        return bracket_search(make, start, RELEARNING_FACTOR_STEP, RELEARNING_FACTOR_MIN,
                              RELEARNING_FACTOR_MAX, RELEARNING_FACTOR_TOLERANCE)

    order = (('A', 'coarse_learning_stage', 'relearning: amplitude factor'),
             ('D', 'pulse_duration_learning', 'relearning: duration factor'))
    if s.relearning_duration_first:
        order = order[::-1]
    for which, stage, note in order:
        for a in anchors:
            outcomes = yield from L.lockstep(a, stage, {ch: search(ch, a, which)
                                                        for ch in L.active}, 'J_m', note)
            for ch, outcome in outcomes.items():
                if outcome.best is None:
                    continue
                amplitude, duration_s = base(ch, a)
                k = (outcome.best.amplitude_m_s / amplitude if which == 'A' and amplitude > 0
                     else outcome.best.duration_s / duration_s if which == 'D' else 1.0)
                factors[ch][which].append((math.log(a), k))
            if which == order[-1][0]:
                L.add_points('coarse', a, outcomes)
    L.require_points('coarse')
    for ch in L.active:
        old = L.initial_functions(ch)

        def factor(a, which, ch=ch):
            pts = factors[ch][which]
            if not pts:
                return 1.0
            return float(np.interp(math.log(a), [p[0] for p in pts], [p[1] for p in pts]))
        for a, d in zip(old.duration_accelerations_m_s2, old.optimal_durations_s):
            L.points[ch].duration.append((a, d * factor(a, 'D'), math.nan,
                                          base(ch, a)[0] * factor(a, 'A')))
        for a, amplitude in zip(old.optimal_accelerations_m_s2, old.optimal_amplitudes_m_s):
            L.points[ch].fine.append((a, min(amplitude * factor(a, 'A'), a_max_pulse),
                                      math.nan))
    L.build_duration_functions()
    return L.finish('efficient')


# The factors' search: from the previous anchor's factor in steps of 10 %, to 2 %.
RELEARNING_FACTOR_STEP = 0.1
RELEARNING_FACTOR_TOLERANCE = 0.02
RELEARNING_FACTOR_MIN = 0.2
RELEARNING_FACTOR_MAX = 4.0
