"""
The paper's learning procedure (Sections 3 and 4): exhaustive sweeps on the paper's grids.

Reconstruction in docs/method-learning.md.

Relearning (initial functions given): the same grids, but each sweep starts as a window of
warm_start_bracket_steps increments either side of the current functions' value and grows
only while the optimum sits on its edge. The fine stage is already a bracket and is unchanged.
"""
from __future__ import annotations

import numpy as np

from .search import window_sweep
from .settings import trial_count_estimate
from .types import PulseSetting


def _nearest(grid: np.ndarray, value: float) -> int:
    return int(np.argmin(np.abs(np.asarray(grid) - value)))


def _window(grid: np.ndarray, value: float | None, half_width: int) -> tuple[int, int]:
    if value is None:
        return (0, len(grid) - 1)
    centre = _nearest(grid, value)
    return (max(centre - half_width, 0), min(centre + half_width, len(grid) - 1))


def paper_procedure(L):
    s = L.settings
    rise_s = s.rise_time_s
    w = s.warm_start_bracket_steps
    anchors = s.anchor_accelerations_m_s2
    amplitudes = s.duration_amplitudes_m_s()
    coarse_amplitudes = s.coarse_amplitudes_m_s()
    coarse_a = s.coarse_accelerations_m_s2()
    expanded_a = s.expanded_accelerations_m_s2()

    def pulse(duration_s, amplitude_m_s):
        return PulseSetting(float(amplitude_m_s), float(duration_s), rise_s)

    def old(ch, kind, a):
        """
        Return the current functions' value at a.

        The duration, the amplitude (J), or the amplitude of the smallest J_D (recorded by duration
        learning; the GRNN value if missing).
        """
        f = L.initial_functions(ch)
        if f is None:
            return None
        if kind == 'duration':
            return float(f.duration_function(a))
        if kind == 'duration_amplitude' and \
                len(f.duration_amplitudes_m_s) == len(f.duration_accelerations_m_s2) > 0:
            return float(np.interp(a, f.duration_accelerations_m_s2, f.duration_amplitudes_m_s))
        return float(f.amplitude_function(a))

    # (b) interval measurement, no compensation: T(a_i)
    L.expected_total_trials = _estimate(L, None)
    times = yield from L.interval_measurement()
    L.expected_total_trials = _estimate(L, times)

    # (c) pulse duration learning at a_min, a_1, a_2, a_max
    for i, a in enumerate(anchors):
        searches = {}
        for ch in L.active:
            durations = s.durations_s(times[ch][i])
            window = [_window(durations, old(ch, 'duration', a), w),
                      _window(amplitudes, old(ch, 'duration_amplitude', a), w)]
            searches[ch] = window_sweep([durations, amplitudes], window, pulse)
        outcomes = yield from L.lockstep(a, 'pulse_duration_learning', searches, 'J_D_m')
        L.add_points('duration', a, outcomes)
    L.build_duration_functions()

    # (d) coarse learning stage: A0 .. A_max in steps dA_c at Td = f_D(a)
    for a in coarse_a:
        searches = {}
        for ch in L.active:
            duration_s = L.duration_functions[ch](float(a))
            window = [_window(coarse_amplitudes, old(ch, 'amplitude', a), w)]
            searches[ch] = window_sweep([coarse_amplitudes], window,
                                        lambda A, d=duration_s: pulse(d, A))
        outcomes = yield from L.lockstep(a, 'coarse_learning_stage', searches, 'J_m')
        L.add_points('coarse', float(a), outcomes)
    L.require_points('coarse')

    # (e) fine learning stage on the expanded acceleration array
    for a in expanded_a:
        searches = {}
        for ch in L.active:
            pts = sorted(L.points[ch].coarse)
            expanded_amplitude = float(np.interp(a, [p[0] for p in pts], [p[1] for p in pts]))
            grid = s.fine_amplitudes_m_s(expanded_amplitude)
            duration_s = L.duration_functions[ch](float(a))
            searches[ch] = window_sweep([grid], [(0, len(grid) - 1)],
                                        lambda A, d=duration_s: pulse(d, A))
        outcomes = yield from L.lockstep(a, 'fine_learning_stage', searches, 'J_m')
        L.add_points('fine', float(a), outcomes)
    L.require_points('fine')

    # (f) GRNN through the optimal pulse amplitude array
    return L.finish('paper')


def _estimate(L, times) -> int:
    """Trials of the whole run (progress), exact once the transition times are known."""
    s = L.settings
    if L.initial is None:
        if times is None:
            return trial_count_estimate(s)
        return trial_count_estimate(s, dict(times.items()))
    window = 2 * s.warm_start_bracket_steps + 1
    n_coarse = s.coarse_accelerations_m_s2().size
    n_fine = s.expanded_accelerations_m_s2().size
    return int(4 + 4 * window * window + n_coarse * window
               + n_fine * (s.fine_iterations + 1))
