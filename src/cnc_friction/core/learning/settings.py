"""
Settings of the pulse characteristic parameter learning (the paper's Table 2 quantities).

The paper's Table 2 was lost in extraction; the defaults here are chosen for the simulated
worktable (SI units) and the reconstruction in docs/method-learning.md.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from .. import modes
from ..params import check_value, param, specs

LEARNERS = ('paper', 'efficient')

# Relative slack when a sweep is "up to" a limit: A0 + m*dA must not miss A_max by rounding.
_GRID_EPS = 1e-9


@dataclass
class LearningSettings:
    """Parameters of the friction compensation module's learning (Figure 6, Table 2)."""

    a_min_m_s2: float = param(0.002, 'minimum reverse acceleration a_min', 1e-6, 100.0)
    a_1_m_s2: float = param(0.010, 'reverse acceleration 1 (end of interval 1)', 1e-6, 100.0)
    a_2_m_s2: float = param(0.040, 'reverse acceleration 2 (end of interval 2)', 1e-6, 100.0)
    a_max_m_s2: float = param(0.120, 'maximum reverse acceleration a_max', 1e-6, 100.0)
    n1: int = param(4, 'number of steps in reverse acceleration interval 1 [a_min, a_1]', 1, 50)
    n2: int = param(3, 'number of steps in reverse acceleration interval 2 [a_1, a_2]', 1, 50)
    n3: int = param(2, 'number of steps in reverse acceleration interval 3 [a_2, a_max]', 1, 50)
    rise_time_s: float = param(0.002, 'pulse rise time T_r of the trapezoidal pulse',
                               1e-4, 0.05)
    max_allowed_acceleration_m_s2: float = param(
        2.2, 'maximum allowed acceleration a_allow; sets A_max = a_allow * T_r', 0.01, 100.0)
    friction_compensation_coefficient_k: float = param(
        0.10, 'friction compensation coefficient k; initial amplitude A0 = k * A_max',
        0.1, 0.15)
    duration_increment_s: float = param(0.004, 'pulse duration increment dTd of pulse '
                                        'duration learning', 1e-4, 0.1)
    amplitude_increment_m_s: float = param(0.00025, 'pulse amplitude increment dA of pulse '
                                           'duration learning', 1e-6, 0.1)
    coarse_iterations: int = param(16, 'iteration number of coarse learning N_c '
                                   '(dA_c = (A_max - A0) / N_c)', 1, 100)
    fine_iterations: int = param(8, 'iteration number of fine learning N_f '
                                 '(dA_f = 2 dA_c / N_f)', 1, 100)
    fine_subdivisions: int = param(2, 'fine acceleration steps per coarse step '
                                   '(da_f = da_c / fine_subdivisions)', 1, 10)
    monitoring_time_s: float = param(0.2, 'monitoring time T_m after each reversal over '
                                     'which J and J_D are evaluated', 0.01, 5.0)
    # 2 um: about the paper's own compensated RMS tracking errors (Table 3 WFC, 0.97-2.46
    # um), which the learned pulse meets on the modelled drive (J 1.3-1.4 um at 1000
    # mm/min); at 1 um it would call for learning again right after learning.
    required_J_m: float = param(2.0e-6, 'required friction compensation performance J_r',
                                1e-9, 1e-3)
    duration_search_factor: float = param(
        1.5, 'pulse duration learning sweeps Td up to this factor times the measured '
        'transition time', 1.0, 5.0)
    warm_start_bracket_steps: int = param(
        2, 'relearning: initial half-width, in increments, of the sweeps around the current '
        "functions' values (widened while the optimum sits on the edge)", 1, 20)
    learner: str = param('efficient', "paper: the paper's grid sweeps; efficient: bracketed "
                         'searches with the same outputs and far fewer trials',
                         choices=LEARNERS)
    relearning: str = param(
        'by_mode', "efficient learner with current functions: 'by_mode' as the mode table "
        "says for the learned mode (its choice from the relearning trade-off; 'rescale' where "
        "it says nothing); 'rescale' searches duration and amplitude at the anchors and "
        "rescales the functions; 'factors' searches an amplitude and a duration factor at the "
        "anchors and scales the functions by them; 'full' relearns every point warm-started",
        choices=('by_mode', 'rescale', 'factors', 'full'))
    relearning_duration_first: bool = param(
        False, "relearning 'factors': search the duration factor before the amplitude factor")
    relearning_anchors: int = param(
        4, "relearning 'rescale': anchors searched; 3 = a_min, the one nearest their "
        'geometric middle, a_max; 2 = the ends; the others move with them', 2, 4)
    per_direction: bool = param(False, 'learn separate functions for each new direction '
                                'of motion after the reversal')
    learning_motion: str = param(
        'reversal', "learning motion: 'reversal' (constant reverse acceleration across the "
        "reversal, as on the paper's R = 50 mm learning circles) or 'sinusoid' (one period, "
        'amplitude a T_h^2 / pi^2)', choices=('reversal', 'sinusoid'))
    learning_approach_s: float = param(
        0.25, 'reversal motion: time at constant acceleration before and after the reversal '
        "at the settings' monitoring time (must cover it); a trial with a shorter Tm runs "
        'shorter by as much (approach_s)', 0.02, 10.0)
    learning_half_period_s: float = param(
        0.6, 'sinusoid motion: half period T_h (one reversal at T_h)', 0.1, 10.0)

    # -- derived quantities (names follow the paper) ------------------------------------
    @property
    def anchor_accelerations_m_s2(self) -> tuple[float, float, float, float]:
        """a_min, a_1, a_2, a_max: where interval measurement and duration learning run."""
        return (self.a_min_m_s2, self.a_1_m_s2, self.a_2_m_s2, self.a_max_m_s2)

    @property
    def max_amplitude_m_s(self) -> float:
        """A_max = a_allow * T_r: the pulse's rise may not demand more than a_allow."""
        return self.max_allowed_acceleration_m_s2 * self.rise_time_s

    @property
    def initial_amplitude_m_s(self) -> float:
        """A0 = k * A_max."""
        return self.friction_compensation_coefficient_k * self.max_amplitude_m_s

    @property
    def initial_duration_s(self) -> float:
        """Td0 = 2 T_r: the shortest pulse that still rises and falls (a triangle)."""
        return 2.0 * self.rise_time_s

    def approach_s(self, monitoring_time_s: float) -> float:
        """
        Reversal motion: the approach time t1 of a trial judged over ``monitoring_time_s``.

        The constant reverse acceleration must hold across the whole monitoring window, so
        t1 covers the window plus the margin the settings give at their own window
        (learning_approach_s - monitoring_time_s, 50 ms by default), and never more than
        learning_approach_s. With the reconstructed Tm(a) (83-168 ms on the calibrated
        table, below the settings' 0.2 s) the motion is shorter: the samples it no longer
        runs lay after the window and were never evaluated, and t1 >= 83 ms still spans
        five time constants of the 16 ms velocity and position loops, so the approach
        transient has settled by the reversal (docs/method-learning.md).
        """
        margin_s = self.learning_approach_s - self.monitoring_time_s
        return min(self.learning_approach_s, float(monitoring_time_s) + margin_s)

    @property
    def coarse_amplitude_increment_m_s(self) -> float:
        """dA_c = (A_max - A0) / N_c."""
        return (self.max_amplitude_m_s - self.initial_amplitude_m_s) / self.coarse_iterations

    @property
    def fine_amplitude_increment_m_s(self) -> float:
        """dA_f = 2 dA_c / N_f: the fine sweep spans A_e +- dA_c in N_f steps."""
        return 2.0 * self.coarse_amplitude_increment_m_s / self.fine_iterations

    def duration_amplitudes_m_s(self) -> np.ndarray:
        """Amplitudes of pulse duration learning: A0, A0 + dA, ... <= A_max."""
        return _up_to(self.initial_amplitude_m_s, self.amplitude_increment_m_s,
                      self.max_amplitude_m_s)

    def durations_s(self, transition_time_s: float) -> np.ndarray:
        """
        Durations of pulse duration learning: Td0, Td0 + dTd, ... <= factor * T(a_i).

        At least Td0 itself, so a very short transition time still gets one duration.
        """
        end_s = self.duration_search_factor * float(transition_time_s)
        return _up_to(self.initial_duration_s, self.duration_increment_s,
                      max(end_s, self.initial_duration_s))

    def coarse_amplitudes_m_s(self) -> np.ndarray:
        """Amplitudes of the coarse learning stage: A0 + j dA_c, j = 0..N_c."""
        return (self.initial_amplitude_m_s
                + self.coarse_amplitude_increment_m_s * np.arange(self.coarse_iterations + 1))

    def fine_amplitudes_m_s(self, expanded_amplitude_m_s: float) -> np.ndarray:
        """
        Fine stage sweep A_e - dA_c ... A_e + dA_c in steps dA_f, kept inside [0, A_max].

        Values outside are clipped to the bound and duplicates dropped: the bound itself is
        still tried, a repeated trial would add nothing.
        """
        steps = np.arange(self.fine_iterations + 1)
        values = (expanded_amplitude_m_s - self.coarse_amplitude_increment_m_s
                  + self.fine_amplitude_increment_m_s * steps)
        values = np.clip(values, 0.0, self.max_amplitude_m_s)
        keep = np.concatenate(([True], np.diff(values) > 0.0))
        return values[keep]

    def coarse_accelerations_m_s2(self) -> np.ndarray:
        """
        a_min, a_min + da_1, ..., a_1, a_1 + da_2, ..., a_max (n1 + n2 + n3 + 1 points).

        da_j = (a_j - a_{j-1}) / n_j within each of the three intervals.
        """
        a = self.anchor_accelerations_m_s2
        steps = (self.n1, self.n2, self.n3)
        out = [a[0]]
        for j in range(3):
            da = (a[j + 1] - a[j]) / steps[j]
            out.extend(a[j] + da * np.arange(1, steps[j]))
            out.append(a[j + 1])  # exact end point, not a[j] + n*da with its rounding
        return np.array(out, dtype=float)

    def expanded_accelerations_m_s2(self) -> np.ndarray:
        """Coarse array with fine_subdivisions - 1 points inserted per coarse step."""
        return expand_accelerations(self.coarse_accelerations_m_s2(), self.fine_subdivisions)

    # -- consistency --------------------------------------------------------------------
    def validate(self) -> list[str]:
        """Reasons this set cannot be used; empty when it is consistent."""
        reasons = []
        for spec in specs(LearningSettings):  # the class: its defaults tell each field's type
            value = getattr(self, spec.name)
            reason = check_value(spec, value)
            if reason:
                reasons.append(reason)
            elif isinstance(spec.default, int) and not isinstance(spec.default, bool) \
                    and not float(value).is_integer():
                reasons.append(f'{spec.name}: must be a whole number, got {value!r}')
        if reasons:
            return reasons  # the checks below assume numbers in range
        a = self.anchor_accelerations_m_s2
        if not (a[0] < a[1] < a[2] < a[3]):
            reasons.append(f'reverse accelerations must satisfy a_min < a_1 < a_2 < a_max, '
                           f'got {a[0]}, {a[1]}, {a[2]}, {a[3]}')
        a_max_pulse, a0 = self.max_amplitude_m_s, self.initial_amplitude_m_s
        if not a0 < a_max_pulse:
            reasons.append(f'initial amplitude A0 = {a0} m/s must be below A_max = '
                           f'{a_max_pulse} m/s')
        if self.amplitude_increment_m_s > a_max_pulse - a0:
            reasons.append(f'amplitude_increment_m_s = {self.amplitude_increment_m_s} m/s '
                           f'leaves a single amplitude in [A0, A_max] = [{a0:.6g}, '
                           f'{a_max_pulse:.6g}] m/s; pulse duration learning needs two or more')
        if self.monitoring_time_s <= self.initial_duration_s:
            reasons.append(f'monitoring_time_s = {self.monitoring_time_s} s does not cover '
                           f'even the shortest pulse (Td0 = 2 T_r = {self.initial_duration_s} s)')
        after = (self.learning_approach_s if self.learning_motion == 'reversal'
                 else self.learning_half_period_s)
        if self.monitoring_time_s > after:
            reasons.append(f'monitoring_time_s = {self.monitoring_time_s} s is longer than the '
                           f'learning motion lasts after its reversal ({after} s)')
        return reasons


def _up_to(start: float, step: float, end: float) -> np.ndarray:
    """start, start + step, ... while <= end (with rounding slack); at least start."""
    count = int(math.floor((end - start) / step * (1.0 + _GRID_EPS) + _GRID_EPS)) + 1
    return start + step * np.arange(max(count, 1))


def expand_accelerations(coarse_m_s2: Sequence[float], subdivisions: int) -> np.ndarray:
    """Insert subdivisions - 1 equally spaced points in every gap of a coarse array."""
    coarse = np.asarray(coarse_m_s2, dtype=float)
    if subdivisions <= 1 or coarse.size < 2:
        return coarse.copy()
    out = [coarse[0]]
    for lo, hi in zip(coarse[:-1], coarse[1:]):
        step = (hi - lo) / subdivisions
        out.extend(lo + step * np.arange(1, subdivisions))
        out.append(hi)
    return np.array(out, dtype=float)


def trial_count_estimate(settings: LearningSettings,
                         transition_time_s: float | Sequence[float]
                         | Mapping[object, Sequence[float]] = 0.03) -> int:
    """
    Trials of the paper learner's first learning, for progress bars.

    The duration sweeps depend on the transition times T(a_i) that only the interval
    measurement finds; give them (one value, one per anchor, or per channel one per anchor,
    where the longest sweep of a trial counts), else 30 ms is assumed. Retries after faults are
    not counted; the fine sweeps are counted in full (clipping at 0 or A_max can only shorten
    them), so this is an upper bound otherwise.
    """
    if isinstance(transition_time_s, Mapping):
        per_anchor = np.max(np.array([np.broadcast_to(np.asarray(v, dtype=float), (4,))
                                      for v in transition_time_s.values()]), axis=0)
    else:
        per_anchor = np.broadcast_to(np.asarray(transition_time_s, dtype=float), (4,))
    n_amplitudes = settings.duration_amplitudes_m_s().size
    interval = 4
    duration = sum(settings.durations_s(t).size * n_amplitudes for t in per_anchor)
    coarse = settings.coarse_accelerations_m_s2().size * (settings.coarse_iterations + 1)
    fine = settings.expanded_accelerations_m_s2().size * (settings.fine_iterations + 1)
    return int(interval + duration + coarse + fine)


def relearning_for_mode(settings: LearningSettings, mode: str) -> LearningSettings:
    """
    Return ``settings`` with relearning 'by_mode' made the mode table's choice for ``mode``.

    The mode table (core/modes.py, ``Mode.relearning``) holds what the relearning trade-off
    chose for each mode; a mode without a choice, or one the table does not know, relearns by
    'rescale'. Other relearning settings are the user's own and pass unchanged.
    """
    if settings.relearning != 'by_mode':
        return settings
    choice = dict(modes.mode(mode).relearning) if modes.is_valid(mode) else {}
    return dataclasses.replace(settings, **{'relearning': 'rescale', **choice})
