"""
A learner with the paper's outputs and far fewer trials (docs/method-learning.md).

- Interval measurement: as in the paper (four trials); the transition times bound the
  duration search and predict how the optimal duration moves between anchors.
- Pulse duration learning: the paper takes the Td of the smallest J_D over its (Td, A) grid;
  here a search along J_D's valley on that same grid finds it (profile_search), at the first
  anchor after locating the valley at three amplitudes, later started where the neighbouring
  anchor's optimum predicts it (Td scaled with the transition time).
- Coarse learning stage: at every coarse acceleration a bracketed 1-D search on A (parabolic
  steps, golden-section fallback) to the fine stage's resolution, warm-started from the
  neighbouring acceleration's optimum moved along the trend of the anchors' amplitudes.
- Fine learning stage: an inserted acceleration is searched only where a quadratic through the
  neighbouring optima departs from the linear interpolation by more than half the fine
  amplitude increment; elsewhere the coarse optima already are the fine result.
- Relearning (initial functions given): every search starts at the current functions' value,
  scaled by how far the optimum moved at the neighbouring point already relearned, with the
  smallest steps.
"""
from __future__ import annotations

import math

import numpy as np

from .search import bracket_search, profile_search
from .types import PulseSetting

# Trials per search used for the progress estimate only.
_EXPECTED = {'anchor': 17, 'anchor_warm': 10, 'amplitude': 5, 'amplitude_warm': 4,
             'inserted': 1}


def _nearest(grid: np.ndarray, value: float) -> int:
    return int(np.argmin(np.abs(np.asarray(grid) - value)))


def efficient_procedure(L):
    s = L.settings
    rise_s = s.rise_time_s
    anchors = s.anchor_accelerations_m_s2
    amplitudes = s.duration_amplitudes_m_s()
    a_max_pulse = s.max_amplitude_m_s
    fine_step = s.fine_amplitude_increment_m_s
    tolerance = 0.5 * fine_step  # the best point within half a fine step of the optimum
    coarse_a = s.coarse_accelerations_m_s2()
    warm = L.initial is not None

    def pulse(duration_s, amplitude_m_s):
        return PulseSetting(float(amplitude_m_s), float(duration_s), rise_s)

    def expect(remaining_anchors, remaining_amplitude, remaining_inserted):
        suffix = '_warm' if warm else ''
        L.expected_total_trials = L.trial_count + (
            remaining_anchors * _EXPECTED['anchor' + suffix]
            + remaining_amplitude * _EXPECTED['amplitude' + suffix]
            + remaining_inserted * _EXPECTED['inserted'])

    n_inserted = s.expanded_accelerations_m_s2().size - coarse_a.size
    L.expected_total_trials = 4 + len(anchors) * _EXPECTED['anchor' + ('_warm' if warm else '')]
    times = yield from L.interval_measurement()

    # -- pulse duration learning: valley search on the paper's (Td, A) grid, criterion J_D
    previous: dict = {}   # ch -> (Td*, A at the J_D optimum, T) at the previous anchor
    for i, a in enumerate(anchors):
        expect(len(anchors) - i, coarse_a.size, n_inserted)
        searches = {}
        for ch in L.active:
            t_s = float(times[ch][i])
            durations = s.durations_s(t_s)
            old = L.initial_functions(ch)
            columns = ()
            if old is not None:
                # current functions, moved as the transition time moved (when both known)
                ratio = _ratio(t_s, _old_transition(old, a))
                duration_s = float(old.duration_function(a)) * ratio
                amplitude = _old_duration_amplitude(old, a) * _amplitude_ratio(ch, L, old)
            elif ch in previous:
                d_prev, a_prev, t_prev = previous[ch]
                duration_s, amplitude = d_prev * _ratio(t_s, t_prev), a_prev
            else:
                # first anchor: find where the lowest, middle and highest amplitude cross the
                # J_D valley (it has more than one basin), then search from the best crossing
                columns = tuple(sorted({0, (len(amplitudes) - 1) // 2, len(amplitudes) - 1}))
                duration_s, amplitude = t_s, amplitudes[columns[0]]
            start = (_nearest(durations, duration_s), _nearest(amplitudes, amplitude))
            searches[ch] = profile_search([durations, amplitudes], start, pulse, columns)
        outcomes = yield from L.lockstep(a, 'pulse_duration_learning', searches, 'J_D_m')
        L.add_points('duration', a, outcomes)
        for ch, outcome in outcomes.items():
            if outcome.best is not None:
                previous[ch] = (outcome.best.duration_s, outcome.best.amplitude_m_s,
                                float(times[ch][i]))
    L.build_duration_functions()

    # -- coarse learning stage: bracketed 1-D search on A at Td = f_D(a), criterion J
    anchor_amplitude = {ch: ([p[0] for p in sorted(L.points[ch].duration)],
                             [p[3] for p in sorted(L.points[ch].duration)]) for ch in L.active}
    last: dict = {}   # ch -> (a, A*) of the previous coarse acceleration
    for j, a in enumerate(coarse_a):
        a = float(a)
        expect(0, coarse_a.size - j, n_inserted)
        searches = {}
        for ch in L.active:
            old = L.initial_functions(ch)
            trend_a, trend_amplitude = anchor_amplitude[ch]
            if old is not None:
                centre = _old_amplitude(old, a) * _moved(ch, L, old, a, last.get(ch))
                step = fine_step
            elif ch in last:
                a_prev, amplitude_prev = last[ch]
                centre = amplitude_prev + (np.interp(a, trend_a, trend_amplitude)
                                           - np.interp(a_prev, trend_a, trend_amplitude))
                step = s.coarse_amplitude_increment_m_s
            else:
                centre = float(np.interp(a, trend_a, trend_amplitude))
                step = s.coarse_amplitude_increment_m_s
            duration_s = L.duration_functions[ch](a)
            searches[ch] = bracket_search(lambda A, d=duration_s: pulse(d, A),
                                          min(max(centre, 0.0), a_max_pulse), step, 0.0,
                                          a_max_pulse, tolerance)
        outcomes = yield from L.lockstep(a, 'coarse_learning_stage', searches, 'J_m')
        L.add_points('coarse', a, outcomes)
        for ch, outcome in outcomes.items():
            if outcome.best is not None:
                last[ch] = (a, outcome.best.amplitude_m_s)
    L.require_points('coarse')
    for ch in L.active:
        L.points[ch].fine.extend(L.points[ch].coarse)

    # -- fine learning stage: only where linear interpolation is not good enough
    expanded = s.expanded_accelerations_m_s2()
    inserted = [float(a) for a in expanded if not np.any(np.isclose(a, coarse_a, rtol=1e-12,
                                                                    atol=0.0))]
    for k, a in enumerate(inserted):
        expect(0, 0, len(inserted) - k)
        searches = {}
        for ch in L.active:
            pts = sorted(L.points[ch].coarse)
            linear, curved = _interpolations(a, pts)
            if abs(curved - linear) <= tolerance:
                # the fine stage would not move the expanded amplitude A_e by more than its
                # resolution: A_e is the fine result here (J not measured: nan)
                L.points[ch].fine.append((a, linear, math.nan))
                continue
            duration_s = L.duration_functions[ch](a)
            searches[ch] = bracket_search(lambda A, d=duration_s: pulse(d, A),
                                          min(max(curved, 0.0), a_max_pulse),
                                          max(abs(curved - linear), fine_step), 0.0,
                                          a_max_pulse, tolerance)
        if searches:
            outcomes = yield from L.lockstep(a, 'fine_learning_stage', searches, 'J_m')
            L.add_points('fine', a, outcomes)
    return L.finish('efficient')


def _ratio(new: float, old: float | None) -> float:
    if old is None or not (math.isfinite(new) and math.isfinite(old)) or old <= 0.0:
        return 1.0
    return new / old


def _old_transition(old, a: float) -> float | None:
    """Return the transition time the current functions were learned with, at a (if recorded)."""
    xs = np.asarray(old.interval_accelerations_m_s2, dtype=float)
    ts = np.asarray(old.transition_times_s, dtype=float)
    keep = np.isfinite(ts)
    if xs.size != ts.size or not np.any(keep):
        return None
    return float(np.interp(a, xs[keep], ts[keep]))


def _old_duration_amplitude(old, a: float) -> float:
    """
    Return the amplitude of the smallest J_D the current functions were learned with.

    The GRNN value where that was not recorded.
    """
    if len(old.duration_amplitudes_m_s) == len(old.duration_accelerations_m_s2) > 0:
        return _interp(a, old.duration_accelerations_m_s2, old.duration_amplitudes_m_s)
    return float(old.amplitude_function(a))


def _amplitude_ratio(ch, L, old) -> float:
    """
    Return how far the amplitude of the smallest J_D moved at the last anchor relearned.

    1 before the first, or when the current functions do not record it.
    """
    pts = L.points[ch].duration
    if not pts or len(old.duration_amplitudes_m_s) != len(old.duration_accelerations_m_s2):
        return 1.0
    a, _, _, amplitude = pts[-1]
    return _ratio(amplitude, _interp(a, old.duration_accelerations_m_s2,
                                     old.duration_amplitudes_m_s))


def _moved(ch, L, old, a, last) -> float:
    """
    Return the factor by which the optimal amplitude is expected to have moved at a.

    As at the previous coarse acceleration (relearned on J itself), or for the first one as at
    the nearest relearned anchor (on J_D, a coarser grid, hence only the first guess).
    """
    if last is not None:
        a_prev, amplitude_prev = last
        return _ratio(amplitude_prev, _old_amplitude(old, a_prev))
    pts = L.points[ch].duration
    if not pts or len(old.duration_amplitudes_m_s) != len(old.duration_accelerations_m_s2):
        return 1.0
    a_near, _, _, amplitude = min(pts, key=lambda p: abs(p[0] - a))
    return _ratio(amplitude, _interp(a_near, old.duration_accelerations_m_s2,
                                     old.duration_amplitudes_m_s))


def _old_amplitude(old, a: float) -> float:
    """
    Return the current optimal amplitude at a.

    The learned points themselves (interpolated), not the GRNN, whose smoothing departs from
    them by up to a fine step.
    """
    return _interp(a, old.optimal_accelerations_m_s2, old.optimal_amplitudes_m_s)


def _interp(a, xs, ys) -> float:
    return float(np.interp(a, np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)))


def _interpolations(a: float, pts) -> tuple[float, float]:
    """
    Return the linear interpolation of the coarse optima at a, and a curvature check.

    The check: the mean of the quadratics through the three-point neighbourhoods on either side.
    """
    xs = np.array([p[0] for p in pts])
    ys = np.array([p[1] for p in pts])
    linear = float(np.interp(a, xs, ys))
    if xs.size < 3:
        return linear, linear
    j = int(np.searchsorted(xs, a)) - 1          # xs[j] < a < xs[j + 1]
    j = min(max(j, 0), xs.size - 2)
    fits = []
    for lo in (j - 1, j):
        if 0 <= lo and lo + 3 <= xs.size:
            coefficients = np.polyfit(xs[lo:lo + 3], ys[lo:lo + 3], 2)
            fits.append(float(np.polyval(coefficients, a)))
    return linear, (float(np.mean(fits)) if fits else linear)
