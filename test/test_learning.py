"""
Known-answer tests of the learners, driven by synthetic cost functions (no plant).

The synthetic machine: per channel a transition time T(a), an optimal duration Td*(a) and an
optimal amplitude A*(a, Td) (a longer pulse needs a smaller amplitude); J and J_D are
quadratic (or, for robustness, a rounded V) in the distance to the optimum plus a floor J0.
"""
from __future__ import annotations

import dataclasses
import json
import math

from cnc_friction.core.learning import (
    bracket_search, ChannelResult, LearnedFunctions, Learner, LearningError, LearningSettings,
    MonitoringSettings, OnlineMonitor, profile_search, PulseSetting, Trial, trial_count_estimate,
    TrialResult, window_sweep)
import numpy as np
import pytest

J0_M = 0.3e-6
UNCOMPENSATED_J_M = 5e-6
# Synthetic weights (not physical units): in J, 4 ms off the optimal duration costs as much as
# 0.7 mm/s off the optimal amplitude; J_D weighs the duration a little more.
W_DURATION_J = 0.03125
W_DURATION_JD = 0.05


class Synthetic:
    """J(a, A, Td) = (A - A*(a, Td))^2 + w (Td - Td*(a))^2 + J0 (or a rounded V of it)."""

    def __init__(self, settings, scale=1.0, shape='quadratic', coupled=True,
                 channels=('x', 'y')):
        self.s = settings
        self.scale = scale
        self.shape = shape
        self.coupled = coupled
        base = {'x': (0.04, 0.003, 0.007), 'y': (0.05, 0.004, 0.008)}
        self.p = {ch: base[ch if isinstance(ch, str) else ch[0]] for ch in channels}

    def transition_time_s(self, ch, a):
        return self.p[ch][0] * self.scale * (a / self.s.a_min_m_s2) ** -0.3

    def optimal_duration_s(self, ch, a):
        return 0.8 * self.transition_time_s(ch, a)

    def optimal_amplitude_m_s(self, ch, a, duration_s=None):
        lo, hi = self.p[ch][1:]
        u = math.log(a / self.s.a_min_m_s2) / math.log(self.s.a_max_m_s2 / self.s.a_min_m_s2)
        amplitude = (lo + (hi - lo) * u ** 0.8) * self.scale
        if self.coupled and duration_s is not None:
            amplitude *= (self.optimal_duration_s(ch, a) / duration_s) ** 0.5
        return amplitude

    def cost(self, ch, a, pulse, w_duration):
        if pulse is None:
            return UNCOMPENSATED_J_M
        q = ((pulse.amplitude_m_s - self.optimal_amplitude_m_s(ch, a, pulse.duration_s)) ** 2
             + w_duration * (pulse.duration_s - self.optimal_duration_s(ch, a)) ** 2)
        if self.shape == 'quadratic':
            return J0_M + q
        return J0_M + 1e-3 * (math.sqrt(q + 2e-4 ** 2) - 2e-4)  # rounded V, same minimum

    def J_array(self, ch, a, amplitudes_m_s, duration_s):
        """J for many amplitudes at one duration (the brute-force reference)."""
        q = ((amplitudes_m_s - self.optimal_amplitude_m_s(ch, a, duration_s)) ** 2
             + W_DURATION_J * (duration_s - self.optimal_duration_s(ch, a)) ** 2)
        if self.shape == 'quadratic':
            return J0_M + q
        return J0_M + 1e-3 * (np.sqrt(q + 2e-4 ** 2) - 2e-4)

    def J(self, ch, a, pulse):
        return self.cost(ch, a, pulse, W_DURATION_J)

    def J_D(self, ch, a, pulse):
        return self.cost(ch, a, pulse, W_DURATION_JD)

    def __call__(self, trial: Trial) -> TrialResult:
        a = trial.reverse_acceleration_m_s2
        per = {ch: ChannelResult(self.J(ch, a, p), self.J_D(ch, a, p), 1e-6,
                                 self.transition_time_s(ch, a), 0.05)
               for ch, p in trial.pulses.items()}
        return TrialResult(per, machine_time_s=2.5)


def run(learner: Learner, machine) -> Learner:
    while (trial := learner.ask()) is not None:
        learner.tell(machine(trial))
    return learner


# The synthetic machines below were written for this amplitude scale; pinned here so the
# hand-written expectations do not move with the plant-tuned defaults.
SYNTHETIC_SCALE = {'max_allowed_acceleration_m_s2': 5.0,
                   'friction_compensation_coefficient_k': 0.12,
                   'amplitude_increment_m_s': 0.001, 'coarse_iterations': 8,
                   'fine_iterations': 6}


def settings(**changes) -> LearningSettings:
    # The hand-written sequences are the paper learner's (the default is the efficient one).
    return dataclasses.replace(LearningSettings(),
                               **{'learner': 'paper', **SYNTHETIC_SCALE, **changes})


def pulse_at(s, amplitude_m_s, duration_s):
    return PulseSetting(float(amplitude_m_s), float(duration_s), s.rise_time_s)


def mean_indicator(functions: LearnedFunctions, machine, s) -> dict:
    """Mean J over a dense set of reverse accelerations with the learned functions."""
    accelerations = np.geomspace(s.a_min_m_s2, s.a_max_m_s2, 120)
    return {ch: float(np.mean([machine.J(ch, a, functions.pulse(ch, a)) for a in accelerations]))
            for ch in functions.channels}


@pytest.fixture(scope='module')
def default_runs():
    """
    Paper and efficient learning on the default settings, then relearning.

    The relearning follows the synthetic optimum moved by +40 % (amplitude, transition time
    and duration).
    """
    s = settings()
    machine = Synthetic(s)
    paper = run(Learner(s), machine)
    efficient_settings = dataclasses.replace(s, learner='efficient', relearning='full')
    efficient = run(Learner(efficient_settings), machine)
    moved = Synthetic(s, scale=1.4)
    relearn = run(Learner(efficient_settings, initial=efficient.result()), moved)
    rescale = run(Learner(dataclasses.replace(efficient_settings, relearning='rescale'),
                          initial=efficient.result()), moved)
    paper_relearn = run(Learner(s, initial=paper.result()), moved)
    paper_fresh_moved = run(Learner(s), moved)
    return {'s': s, 'machine': machine, 'paper': paper, 'efficient': efficient, 'moved': moved,
            'relearn': relearn, 'rescale': rescale, 'paper_relearn': paper_relearn,
            'paper_fresh_moved': paper_fresh_moved}


# -- (1) the paper learner's exact trial sequence on a small setting -----------------------

class SmallMachine:
    """One channel; T(a) gives 3 durations at a_min and 2 elsewhere; separable optimum."""

    T = {0.002: 0.008, 0.010: 0.006, 0.040: 0.006, 0.120: 0.006}
    TD_STAR = {0.002: 0.008, 0.010: 0.008, 0.040: 0.004, 0.120: 0.004}
    A_STAR = {0.002: 0.0015, 0.010: 0.006, 0.040: 0.0058, 0.120: 0.0095}

    def _star(self, table, a):
        xs = sorted(table)
        return float(np.interp(a, xs, [table[x] for x in xs]))

    def __call__(self, trial):
        a = trial.reverse_acceleration_m_s2
        p = trial.pulses['x']
        if p is None:
            j = UNCOMPENSATED_J_M
        else:
            j = (J0_M + (p.amplitude_m_s - self._star(self.A_STAR, a)) ** 2
                 + (p.duration_s - self._star(self.TD_STAR, a)) ** 2)
        return TrialResult({'x': ChannelResult(j, j, 1e-6, self._star(self.T, a), 0.05)}, 1.0)


def test_paper_trial_sequence_on_a_small_setting():
    s = settings(n1=1, n2=1, n3=1, coarse_iterations=2, fine_iterations=2,
                 amplitude_increment_m_s=0.004)
    # A_max = 5 * 0.002 = 0.01; A0 = 0.12 * A_max = 0.0012; dA_c = 0.0044 = dA_f
    assert s.max_amplitude_m_s == pytest.approx(0.01)
    assert s.initial_amplitude_m_s == pytest.approx(0.0012)
    learner = run(Learner(s, channels=['x']), SmallMachine())
    got = [(t.stage, t.reverse_acceleration_m_s2,
            None if t.pulses['x'] is None else round(t.pulses['x'].amplitude_m_s, 9),
            None if t.pulses['x'] is None else round(t.pulses['x'].duration_s, 9))
           for t, _ in learner.history]

    expected = [('interval_measurement', a, None, None) for a in (0.002, 0.010, 0.040, 0.120)]
    amplitudes = (0.0012, 0.0052, 0.0092)        # A0 + j * 0.004 <= A_max
    for a, durations in ((0.002, (0.004, 0.008, 0.012)), (0.010, (0.004, 0.008)),
                         (0.040, (0.004, 0.008)), (0.120, (0.004, 0.008))):
        # Td0 = 2 T_r = 0.004 up to 1.5 T(a); for each Td, A from A0 up to A_max
        expected += [('pulse_duration_learning', a, A, d) for d in durations for A in amplitudes]
    # optimal durations 0.008, 0.008, 0.004, 0.004 -> f_D at each coarse acceleration
    for a, d in ((0.002, 0.008), (0.010, 0.008), (0.040, 0.004), (0.120, 0.004)):
        expected += [('coarse_learning_stage', a, A, d) for A in (0.0012, 0.0056, 0.0100)]
    # coarse optima 0.0012, 0.0056, 0.0056, 0.0100; expanded array with the midpoints;
    # fine sweep A_e - dA_c, A_e, A_e + dA_c clipped to [0, A_max], duplicates dropped
    fine = [(0.002, 0.008, (0.0, 0.0012, 0.0056)),
            (0.006, 0.008, (0.0, 0.0034, 0.0078)),
            (0.010, 0.008, (0.0012, 0.0056, 0.0100)),
            (0.025, 0.006, (0.0012, 0.0056, 0.0100)),
            (0.040, 0.004, (0.0012, 0.0056, 0.0100)),
            (0.080, 0.004, (0.0034, 0.0078, 0.0100)),   # A* = 0.00765 here
            (0.120, 0.004, (0.0056, 0.0100))]
    for a, d, amps in fine:
        expected += [('fine_learning_stage', a, A, d) for A in amps]

    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        assert g[0] == e[0] and g[1] == pytest.approx(e[1])
        assert (g[2] is None) == (e[2] is None)
        if g[2] is not None:
            assert g[2] == pytest.approx(e[2], abs=1e-12) and g[3] == pytest.approx(e[3])
    assert trial_count_estimate(s, [0.008, 0.006, 0.006, 0.006]) >= len(got)

    result = learner.result().channels['x']
    assert result.optimal_durations_s == pytest.approx((0.008, 0.008, 0.004, 0.004))
    assert result.coarse_amplitudes_m_s == pytest.approx((0.0012, 0.0056, 0.0056, 0.0100))
    assert result.optimal_amplitudes_m_s == pytest.approx(
        (0.0012, 0.0034, 0.0056, 0.0056, 0.0056, 0.0078, 0.0100))
    assert learner.result().trial_count == len(expected)
    assert learner.result().machine_time_s == pytest.approx(len(expected) * 1.0)


# -- (2) each stage's optimum is the brute-force argmin over the same grid -----------------

def test_paper_stage_optima_are_brute_force_argmins(default_runs):
    s, machine, learned = default_runs['s'], default_runs['machine'], \
        default_runs['paper'].result()
    amplitudes = s.duration_amplitudes_m_s()
    for ch, f in learned.channels.items():
        for a, duration_s in zip(f.duration_accelerations_m_s2, f.optimal_durations_s):
            grid = [(machine.J_D(ch, a, pulse_at(s, A, d)), d)
                    for d in s.durations_s(machine.transition_time_s(ch, a)) for A in amplitudes]
            assert duration_s == pytest.approx(min(grid)[1])
        for a, amplitude in zip(f.coarse_accelerations_m_s2, f.coarse_amplitudes_m_s):
            d = f.duration_function(a)
            grid = [(machine.J(ch, a, pulse_at(s, A, d)), A) for A in s.coarse_amplitudes_m_s()]
            assert amplitude == pytest.approx(min(grid)[1])
        for a, amplitude in zip(f.optimal_accelerations_m_s2, f.optimal_amplitudes_m_s):
            expanded = np.interp(a, f.coarse_accelerations_m_s2, f.coarse_amplitudes_m_s)
            d = f.duration_function(a)
            grid = [(machine.J(ch, a, pulse_at(s, A, d)), A)
                    for A in s.fine_amplitudes_m_s(expanded)]
            assert amplitude == pytest.approx(min(grid)[1])
        assert len(f.coarse_accelerations_m_s2) == s.n1 + s.n2 + s.n3 + 1
        assert len(f.optimal_accelerations_m_s2) == 2 * (s.n1 + s.n2 + s.n3) + 1


def test_trial_count_estimate_is_the_paper_count(default_runs):
    s, machine = default_runs['s'], default_runs['machine']
    times = {ch: [machine.transition_time_s(ch, a) for a in s.anchor_accelerations_m_s2]
             for ch in ('x', 'y')}
    assert trial_count_estimate(s, times) == default_runs['paper'].trial_count


# -- (3) the GRNN passes through the optimal amplitude array and interpolates between -------

def test_grnn_passes_through_the_optimal_amplitude_array(default_runs):
    s = default_runs['s']
    for key in ('paper', 'efficient'):
        for f in default_runs[key].result().channels.values():
            a = np.array(f.optimal_accelerations_m_s2)
            amplitude = np.array(f.optimal_amplitudes_m_s)
            assert f.amplitude_function(a) == pytest.approx(amplitude,
                                                            abs=s.fine_amplitude_increment_m_s)
            # between the points: close to the straight line between them
            between = np.sqrt(a[:-1] * a[1:])
            line = np.interp(between, a, amplitude)
            assert f.amplitude_function(between) == pytest.approx(
                line, abs=s.fine_amplitude_increment_m_s)
            # a GRNN with a small smoothing goes through the points themselves and stays
            # between neighbouring amplitudes
            sharp = type(f.amplitude_function)(a, amplitude, smoothing=0.002)
            assert sharp(a) == pytest.approx(amplitude, abs=1e-9)
            values = sharp(between)
            lo = np.minimum(amplitude[:-1], amplitude[1:]) - 1e-12
            hi = np.maximum(amplitude[:-1], amplitude[1:]) + 1e-12
            assert np.all((values >= lo) & (values <= hi))


# -- (4) the efficient learner: the optimum with <= 25 % of the paper learner's trials ------

def test_efficient_learner_reaches_the_optimum_with_a_quarter_of_the_trials(default_runs):
    s, machine = default_runs['s'], default_runs['machine']
    paper, efficient = default_runs['paper'], default_runs['efficient']
    assert efficient.trial_count <= 0.25 * paper.trial_count
    _check_optimum(s, machine, efficient.result())
    # the same durations as the paper learner's exhaustive sweep
    for ch, f in efficient.result().channels.items():
        assert f.optimal_durations_s == pytest.approx(
            paper.result().channels[ch].optimal_durations_s)
    # indicators no worse (the mean J with the learned functions over the acceleration range)
    got = mean_indicator(efficient.result(), machine, s)
    reference = mean_indicator(paper.result(), machine, s)
    for ch in got:
        assert got[ch] <= reference[ch] * 1.001


def _check_optimum(s, machine, learned, duration_slack=0):
    """
    Check the learned optimum against brute force.

    Durations: the brute-force J_D argmin on the grid; amplitudes: within the fine resolution
    of the brute-force J argmin (dense grid) at the learned duration.
    """
    amplitudes = s.duration_amplitudes_m_s()
    for ch, f in learned.channels.items():
        for a, duration_s in zip(f.duration_accelerations_m_s2, f.optimal_durations_s):
            grid = [(machine.J_D(ch, a, pulse_at(s, A, d)), d)
                    for d in s.durations_s(machine.transition_time_s(ch, a)) for A in amplitudes]
            assert abs(duration_s - min(grid)[1]) <= duration_slack * s.duration_increment_s \
                + 1e-12
        for a, amplitude, j in zip(f.optimal_accelerations_m_s2, f.optimal_amplitudes_m_s,
                                   f.optimal_J_m):
            d = f.duration_function(a)
            dense = np.linspace(0.0, s.max_amplitude_m_s, 20001)
            best = dense[np.argmin(machine.J_array(ch, a, dense, d))]
            assert abs(amplitude - best) <= s.fine_amplitude_increment_m_s, (ch, a)
            if math.isfinite(j):
                assert j == pytest.approx(machine.J(ch, a, pulse_at(s, amplitude, d)))


def test_efficient_learner_on_a_v_shaped_criterion():
    s = settings(learner='efficient')
    machine = Synthetic(s, shape='v')
    learned = run(Learner(s), machine).result()
    _check_optimum(s, machine, learned)
    assert learned.trial_count <= 0.25 * trial_count_estimate(
        s, {ch: [machine.transition_time_s(ch, a) for a in s.anchor_accelerations_m_s2]
            for ch in ('x', 'y')})


# -- (5) warm-started relearning after the optimum moved by +40 % --------------------------

def test_warm_started_relearning_finds_the_moved_optimum(default_runs):
    s, moved = default_runs['s'], default_runs['moved']
    relearn = default_runs['relearn']
    first = default_runs['paper'].trial_count
    assert relearn.trial_count <= 0.30 * first
    assert relearn.trial_count < default_runs['efficient'].trial_count
    _check_optimum(s, moved, relearn.result())
    got = mean_indicator(relearn.result(), moved, s)
    stale = mean_indicator(default_runs['efficient'].result(), moved, s)
    for ch in got:
        assert got[ch] < stale[ch]


def test_factors_relearning_follows_a_uniform_move_with_a_quarter_of_the_trials(default_runs):
    # The synthetic optimum moved by 40 % at every reverse acceleration: what relearning by
    # factors assumes. Over three anchors it follows it closer than the rescale does, with a
    # third of the first learning's trials.
    s, moved, first = default_runs['s'], default_runs['moved'], default_runs['efficient']
    factors = run(Learner(dataclasses.replace(s, learner='efficient', relearning='factors',
                                              relearning_anchors=3),
                          initial=first.result()), moved)
    assert factors.trial_count <= 0.33 * first.trial_count
    anchors = s.anchor_accelerations_m_s2
    assert {t.reverse_acceleration_m_s2 for t, _ in factors.history} == {
        anchors[0], anchors[1], anchors[3]}   # a_min, the one nearest the middle, a_max
    assert [t.stage for t, _ in factors.history][0] == 'coarse_learning_stage'   # A first
    got = mean_indicator(factors.result(), moved, s)
    rescale = mean_indicator(default_runs['rescale'].result(), moved, s)
    stale = mean_indicator(first.result(), moved, s)
    for ch in got:
        assert got[ch] < rescale[ch] and got[ch] < 0.1 * stale[ch]
    # Duration first is the other order of the same two searches.
    d_first = run(Learner(dataclasses.replace(s, learner='efficient', relearning='factors',
                                              relearning_duration_first=True),
                          initial=first.result()), moved)
    assert [t.stage for t, _ in d_first.history][0] == 'pulse_duration_learning'


def test_rescale_relearning_is_cheap_and_beats_the_stale_functions(default_runs):
    s, moved = default_runs['s'], default_runs['moved']
    rescale, first = default_runs['rescale'], default_runs['efficient']
    # Here the synthetic optimum moves by 40 % in amplitude and duration alike, the hardest
    # case for a rescale; on the worktable it is about a quarter (test_learning_plant.py).
    assert rescale.trial_count <= 0.40 * first.trial_count
    assert rescale.trial_count <= 0.10 * default_runs['paper'].trial_count
    assert {t.stage for t, _ in rescale.history} == {'pulse_duration_learning',
                                                     'coarse_learning_stage'}
    assert {t.reverse_acceleration_m_s2 for t, _ in rescale.history} == set(
        s.anchor_accelerations_m_s2)
    got = mean_indicator(rescale.result(), moved, s)
    stale = mean_indicator(first.result(), moved, s)
    for ch in got:
        assert got[ch] < stale[ch]
    # No interval measurement: the trials are judged over the Tm(a) the functions were
    # learned with (the synthetic decay time, 0.05 s, at every anchor), which they keep.
    assert first.result().monitoring_times_s == (0.05,) * 4
    assert {t.monitoring_time_s for t, _ in rescale.history} == {0.05}
    assert rescale.result().monitoring_times_s == (0.05,) * 4
    # Functions saved before they carried Tm(a): the settings' Tm, with a note.
    old = dataclasses.replace(first.result(), monitoring_times_s=())
    again = Learner(dataclasses.replace(s, learner='efficient', relearning='rescale'),
                    initial=old)
    assert again.ask().monitoring_time_s == s.monitoring_time_s
    assert any('carry no Tm(a)' in n for n in again.notes)
    kept = LearnedFunctions.from_dict(json.loads(json.dumps(first.result().to_dict())))
    assert kept.monitoring_times_s == (0.05,) * 4


def test_paper_relearning_follows_the_optimum_outside_its_window(default_runs):
    """
    The narrowed sweeps grow while the optimum is on their edge.

    Same result as a fresh paper learning, in fewer trials.
    """
    warm, fresh = default_runs['paper_relearn'], default_runs['paper_fresh_moved']
    assert warm.trial_count < fresh.trial_count
    for ch, f in warm.result().channels.items():
        g = fresh.result().channels[ch]
        assert f.optimal_durations_s == pytest.approx(g.optimal_durations_s)
        assert f.coarse_amplitudes_m_s == pytest.approx(g.coarse_amplitudes_m_s)
        assert f.optimal_amplitudes_m_s == pytest.approx(g.optimal_amplitudes_m_s)


# -- (6) invalid results: retried once, then skipped, never the optimum ---------------------

class Faulty:
    """Marks chosen trials invalid (with a tempting J = 0) a given number of times."""

    def __init__(self, machine, is_target, failures):
        self.machine, self.is_target, self.failures = machine, is_target, failures
        self.count = 0

    def __call__(self, trial):
        if self.is_target(trial) and self.count < self.failures:
            self.count += 1
            return TrialResult({ch: ChannelResult(0.0, 0.0, 0.0, 1e-3, 0.0)
                                for ch in trial.pulses}, 2.5, valid=False,
                               reason='following error fault')
        return self.machine(trial)


def _target(a_m_s2, amplitude_m_s):
    def is_target(trial):
        p = trial.pulses.get('x')
        return (trial.stage == 'coarse_learning_stage'
                and trial.reverse_acceleration_m_s2 == pytest.approx(a_m_s2)
                and p is not None and p.amplitude_m_s == pytest.approx(amplitude_m_s))
    return is_target


@pytest.mark.parametrize('failures', [1, 2])
def test_invalid_result_is_retried_once_then_skipped(failures):
    s = LearningSettings(learner='paper')
    machine = Synthetic(s)
    a = float(s.coarse_accelerations_m_s2()[3])
    bad = float(s.coarse_amplitudes_m_s()[0])       # far from the optimum
    faulty = Faulty(machine, _target(a, bad), failures)
    learner = run(Learner(s), faulty)
    clean = run(Learner(s), machine)
    hits = [i for i, (t, _) in enumerate(learner.history) if _target(a, bad)(t)]
    assert len(hits) == 2                           # the trial and its one retry
    first, retry = learner.history[hits[0]][0], learner.history[hits[1]][0]
    assert hits[1] == hits[0] + 1 and retry.note.startswith('retry')
    assert retry.pulses == first.pulses
    assert learner.trial_count == clean.trial_count + 1
    f = learner.result().channels['x']
    g = clean.result().channels['x']
    assert f.coarse_amplitudes_m_s == g.coarse_amplitudes_m_s
    assert min(f.coarse_J_m) > 0.0                 # the invalid J = 0 never counted
    skipped = [n for n in learner.notes if 'skipped' in n]
    assert len(skipped) == (1 if failures == 2 else 0)


def test_invalid_result_never_becomes_the_optimum():
    """The faulty candidate is the optimum's own trial: skipped, so the next best wins."""
    s = settings(learner='efficient')
    machine = Synthetic(s)
    clean = run(Learner(s), machine)
    f = clean.result().channels['x']
    a, best = f.coarse_accelerations_m_s2[2], f.coarse_amplitudes_m_s[2]
    learner = run(Learner(s), Faulty(machine, _target(a, best), 2))
    got = learner.result().channels['x']
    assert got.coarse_amplitudes_m_s[2] != pytest.approx(best, abs=1e-12)
    assert abs(got.coarse_amplitudes_m_s[2] - best) <= 2 * s.fine_amplitude_increment_m_s
    assert any('skipped' in n for n in learner.notes)


def test_missing_channel_value_is_retried_for_that_channel_only():
    s = settings(learner='efficient')
    machine = Synthetic(s)
    state = {'dropped': 0}

    def lossy(trial):
        result = machine(trial)
        if trial.stage == 'pulse_duration_learning' and state['dropped'] < 1:
            state['dropped'] += 1
            return TrialResult({'x': result.per_channel['x']}, result.machine_time_s)
        return result

    learner = run(Learner(s), lossy)
    retries = [t for t, _ in learner.history if t.note.startswith('retry')]
    assert len(retries) == 1 and 'no usable value for y' in retries[0].note
    assert learner.result().channels['y'].optimal_durations_s == pytest.approx(
        run(Learner(s), machine).result().channels['y'].optimal_durations_s)


def test_learning_fails_cleanly_when_every_trial_faults():
    learner = Learner(LearningSettings(learner='paper'))
    run(learner, lambda trial: TrialResult({}, 1.0, valid=False, reason='estop'))
    assert learner.finished and learner.progress.stage == 'failed'
    assert learner.trial_count == 8                 # four interval trials, each retried once
    with pytest.raises(LearningError):
        learner.result()


# -- (7) settings validation ---------------------------------------------------------------

def test_default_settings_are_consistent():
    s = LearningSettings()
    assert s.validate() == []
    assert s.max_amplitude_m_s == pytest.approx(2.2 * 0.002)
    assert s.initial_amplitude_m_s == pytest.approx(0.10 * 0.0044)
    assert s.coarse_accelerations_m_s2().size == 4 + 3 + 2 + 1
    assert s.coarse_accelerations_m_s2()[[0, 4, 7, 9]] == pytest.approx([0.002, 0.01, 0.04,
                                                                         0.12])
    assert s.expanded_accelerations_m_s2().size == 19
    assert s.fine_amplitude_increment_m_s == pytest.approx(2 * s.coarse_amplitude_increment_m_s
                                                           / 8)


@pytest.mark.parametrize('changes, words', [
    ({'a_1_m_s2': 0.001}, 'a_min < a_1 < a_2 < a_max'),
    ({'a_2_m_s2': 0.2}, 'a_min < a_1 < a_2 < a_max'),
    ({'friction_compensation_coefficient_k': 0.2}, 'above the maximum 0.15'),
    ({'friction_compensation_coefficient_k': 0.05}, 'below the minimum 0.1'),
    ({'amplitude_increment_m_s': 0.009}, 'single amplitude'),
    ({'n1': 2.5}, 'whole number'),
    ({'learner': 'genetic'}, 'not one of'),
    ({'per_direction': 1}, 'expected a bool'),
    ({'rise_time_s': 0.01, 'monitoring_time_s': 0.015}, 'does not cover'),
    ({'rise_time_s': float('nan')}, 'finite'),
])
def test_inconsistent_settings_are_refused_with_reasons(changes, words):
    s = settings(**changes)
    reasons = s.validate()
    assert reasons and any(words in r for r in reasons), reasons
    with pytest.raises(ValueError, match='inconsistent learning settings'):
        Learner(s)


# -- (8) online monitor ---------------------------------------------------------------------
# Hand-made reversal sequences (um): references 1.0 um J and 2.0 um peak; the default window
# (5, majority 3) and references (3 reversals), margins 15 % + 0.1 um and 25 % + 0.5 um.
MON_FLOORS = {'J_floor_m': 0.1e-6, 'peak_floor_m': 0.5e-6}
A_MON = 0.011     # m/s^2, the R = 25 mm circle at 1000 mm/min


def _fed(monitor, axis, direction, J_um, peak_um, a=A_MON):
    return monitor.update(axis, direction, a, J_um * 1e-6, peak_um * 1e-6)


def _referenced(required_J_um=2.0, **settings):
    monitor = OnlineMonitor(required_J_um * 1e-6, MonitoringSettings(**{**MON_FLOORS,
                                                                        **settings}))
    for _ in range(3):
        for axis in 'xy':
            for direction in (+1, -1):
                assert not _fed(monitor, axis, direction, 1.0, 2.0)
    return monitor


def test_online_monitor_one_outlier_does_not_trigger_a_majority_does():
    monitor = _referenced()
    assert not _fed(monitor, 'x', +1, 1.0, 9.0)       # one outlier (a chip, a bump)
    assert not _fed(monitor, 'x', +1, 1.0, 2.0)
    assert not _fed(monitor, 'x', +1, 1.0, 2.1)
    assert not _fed(monitor, 'x', +1, 1.0, 9.0)       # two of the last five: not a majority
    assert _fed(monitor, 'x', +1, 1.0, 3.2)           # 3.2 > 2.0 * 1.25 + 0.5: three of five
    # By how much: the median of the degraded reversals (9.0, 9.0, 3.2 um) over 2.0 um.
    (reason,) = monitor.reasons()
    assert reason.startswith('x+: degraded at 3 of the last 5 reversals')
    assert 'peak 4.50x' in reason
    assert monitor.summary()['x+']['learning_necessary']
    assert not monitor.summary()['x-']['learning_necessary']


def test_online_monitor_margins_are_relative_plus_a_floor():
    monitor = _referenced()
    # J: 1.0 * 1.15 + 0.1 = 1.25 um; peak: 2.0 * 1.25 + 0.5 = 3.0 um; just below is not above.
    for _ in range(5):
        assert not _fed(monitor, 'y', -1, 1.249, 2.999)
    for _ in range(2):
        assert not _fed(monitor, 'y', -1, 1.26, 2.0)
    assert _fed(monitor, 'y', -1, 1.26, 2.0)          # J alone degraded, three of five
    assert monitor.reasons()[0].startswith('y-: degraded')


def test_online_monitor_alternating_directions_cannot_hide_one_direction():
    # Only x- is off; its reversals alternate with good x+ ones. A rule over consecutive
    # reversals of the axis would never see three bad ones in a row.
    monitor = _referenced()
    flags = []
    for _ in range(3):
        flags.append(_fed(monitor, 'x', +1, 1.0, 2.0))
        flags.append(_fed(monitor, 'x', -1, 1.8, 5.0))
    assert flags == [False] * 5 + [True]
    assert [r[:3] for r in monitor.reasons()] == ['x-:']


def test_online_monitor_slow_ramp_is_detected_where_it_crosses_the_margin():
    # J rises 2 % per reversal of x+ from its reference of 1.0 um: the threshold 1.25 um is
    # crossed at reversal 13 (1.26 um); the third reversal above it (15) makes the majority.
    monitor = _referenced()
    first = None
    for k in range(1, 30):
        if _fed(monitor, 'x', +1, 1.0 + 0.02 * k, 2.0) and first is None:
            first = k
    assert first == 15


def test_online_monitor_references_are_per_reverse_acceleration_band():
    monitor = _referenced()
    # At 3x the reverse acceleration the first three reversals set a reference of their own
    # (4 um peaks there are what the functions reach), judged against it afterwards.
    for _ in range(5):
        assert not _fed(monitor, 'x', +1, 2.0, 4.0, a=3 * A_MON)
    assert monitor.summary()['x+']['references'] == 2
    for _ in range(2):
        assert not _fed(monitor, 'x', +1, 2.0, 5.6, a=3 * A_MON)
    assert _fed(monitor, 'x', +1, 2.0, 5.6, a=3 * A_MON)   # > 4.0 * 1.25 + 0.5


def test_online_monitor_J_r_counts_only_where_the_learned_functions_met_it():
    monitor = OnlineMonitor(1.5e-6, MonitoringSettings(J_margin=1.0, **MON_FLOORS))
    for _ in range(3):                   # references: J 2.0 um > J_r where the learning left it
        assert not _fed(monitor, 'x', +1, 2.0, 2.0)
        assert not _fed(monitor, 'x', -1, 1.0, 2.0)
    for _ in range(5):                   # above J_r, but as learned: learning cannot help
        assert not _fed(monitor, 'x', +1, 2.05, 2.0)
    flags = [_fed(monitor, 'x', -1, 1.6, 2.0) for _ in range(3)]   # met it, now above it
    assert flags == [False, False, True]
    assert monitor.reasons()[0].startswith('x-: J > J_r = 1.5 um at 3 of the last')


def test_online_monitor_reset_and_clear_recent():
    monitor = _referenced()
    for _ in range(3):
        _fed(monitor, 'x', +1, 3.0, 9.0)
    assert monitor.learning_necessary
    monitor.clear_recent()               # same functions: references kept
    assert not monitor.learning_necessary
    for _ in range(2):
        assert not _fed(monitor, 'x', +1, 3.0, 9.0)
    assert _fed(monitor, 'x', +1, 3.0, 9.0)
    monitor.reset()                      # other functions: references set anew
    for _ in range(3):
        assert not _fed(monitor, 'x', +1, 3.0, 9.0)
    assert monitor.summary()['x+']['J_ratio'] is None


def test_online_monitor_ignores_invalid_values_and_refuses_bad_settings():
    monitor = _referenced()
    for bad in (float('nan'), float('inf'), None, -1.0):
        assert not monitor.update('x', +1, A_MON, bad, 9e-6)
        assert not monitor.update('x', 0, A_MON, 9e-6, 9e-6)       # no direction
        assert not monitor.update('z', +1, A_MON, 9e-6, 9e-6)      # no such axis
    assert monitor.summary()['x+']['reversals'] == 3
    with pytest.raises(ValueError, match='required_J_m'):
        OnlineMonitor(0.0)
    with pytest.raises(ValueError, match='window_reversals'):
        OnlineMonitor(1e-6, MonitoringSettings(window_reversals=0))
    with pytest.raises(ValueError, match='band_ratio'):
        OnlineMonitor(1e-6, MonitoringSettings(band_ratio=1.0))
    with pytest.raises(ValueError, match='peak_margin'):
        OnlineMonitor(1e-6, MonitoringSettings(peak_margin=float('nan')))


# -- protocol, channels, persistence ---------------------------------------------------------

def test_ask_tell_protocol_and_progress():
    s = settings(learner='efficient')
    machine = Synthetic(s)
    learner = Learner(s)
    with pytest.raises(RuntimeError):
        learner.result()
    assert learner.ask() is learner.ask()           # same trial until told
    fractions = []
    while (trial := learner.ask()) is not None:
        assert set(trial.pulses) == {'x', 'y'}
        if trial.stage == 'interval_measurement':
            # The measurement window; Tm itself comes from these uncompensated trials.
            assert trial.monitoring_time_s == s.monitoring_time_s
        else:
            assert trial.monitoring_time_s == learner.monitoring_time_at(
                trial.reverse_acceleration_m_s2)
        learner.tell(machine(trial))
        p = learner.progress
        fractions.append(p.fraction_done)
        assert 0.0 <= p.fraction_done <= 1.0 and p.trial_count == len(fractions)
    assert fractions[-1] == 1.0 and learner.progress.stage == 'finished'
    with pytest.raises(RuntimeError):
        learner.tell(TrialResult({}, 0.0))
    # Tm at the anchors: t3 - t0 of the interval trials (the longest over the channels).
    measured = [max(r.decay_time_s for r in res.per_channel.values())
                for t, res in learner.history if t.stage == 'interval_measurement'
                and not t.note]
    expected = [min(max(t, 2 * s.initial_duration_s), s.monitoring_time_s) for t in measured]
    assert learner.monitoring_anchors_s == pytest.approx(expected)


def test_channels_are_generic_and_learned_side_by_side():
    """
    Per-direction channels; each channel its own sweep in the same trials.

    A channel whose duration sweep is shorter rests (no pulse) while the other goes on.
    """
    s = settings(per_direction=True)
    channels = [('x', +1), ('x', -1), ('y', +1), ('y', -1)]
    machine = Synthetic(s, channels=channels)
    learner = run(Learner(s), machine)
    assert list(learner.result().channels) == channels
    idle = [t for t, _ in learner.history if t.stage == 'pulse_duration_learning'
            and t.pulses[('x', 1)] is None and t.pulses[('y', 1)] is not None]
    assert idle                                     # y's transition time is longer than x's
    text = json.dumps(learner.result().to_dict(), allow_nan=False)  # strict JSON
    restored = LearnedFunctions.from_dict(json.loads(text))
    for ch in channels:
        for a in (0.002, 0.007, 0.05, 0.2):
            assert restored.pulse(ch, a) == learner.result().pulse(ch, a)
    amplitude, duration = restored.pulse_function_maps()
    assert sorted(amplitude) == sorted(duration) == [('x', -1), ('x', 1), ('y', -1), ('y', 1)]
    per_axis = run(Learner(settings(learner='efficient')), Synthetic(s)).result()
    amplitude, _ = per_axis.pulse_function_maps()
    assert sorted(amplitude) == [('x', 0), ('y', 0)]
    assert amplitude[('x', 0)](0.01) == per_axis.pulse('x', 0.01).amplitude_m_s
    # the efficient learner's unmeasured fine points (J = nan) survive strict JSON as nan
    back = LearnedFunctions.from_dict(json.loads(json.dumps(per_axis.to_dict(),
                                                            allow_nan=False)))
    assert np.isnan(per_axis.channels['x'].optimal_J_m).any()
    np.testing.assert_array_equal(back.channels['x'].optimal_J_m,
                                  per_axis.channels['x'].optimal_J_m)


# -- the search strategies on their own ------------------------------------------------------

def _drive(search, f):
    try:
        candidate = next(search)
        while True:
            candidate = search.send(f(candidate))
    except StopIteration as stop:
        return stop.value


def test_bracket_search_finds_minima_at_the_bounds_and_inside():
    make = lambda A: PulseSetting(A, 0.01, 0.002)  # noqa: E731
    tolerance = 1e-5
    cases = ((0.0042, 0.003), (0.0, 0.003), (0.01, 0.003), (0.0069, 0.0095), (0.0031, 0.0031))
    for power, slack in ((2.0, 1.0), (1.5, 2.0)):
        for optimum, centre in cases:
            out = _drive(bracket_search(make, centre, 0.001, 0.0, 0.01, tolerance),
                         lambda p: abs(p.amplitude_m_s - optimum) ** power)
            # smooth criterion: within the tolerance; a cusp (power 1.5) can end the
            # parabolic model's agreement a little further off
            assert abs(out.best.amplitude_m_s - optimum) <= slack * tolerance, (power, optimum)
            assert len(out.evaluations) <= 16


def test_profile_search_follows_the_valley_and_avoids_the_edge_minimum():
    """
    A J_D like the simulated plant's: a narrow valley and a poorer minimum at the edge.

    The valley runs along A * Td = const; the second, poorer minimum is at the shortest pulse
    with the largest amplitude.
    """
    durations = 0.004 + 0.004 * np.arange(38)
    amplitudes = 0.0012 + 0.001 * np.arange(9)
    make = lambda d, A: PulseSetting(A, d, 0.002)  # noqa: E731

    def j_d(p):
        if p.duration_s < 0.006:
            return 8.0 - 100.0 * p.amplitude_m_s
        return (20.0 * math.log(p.amplitude_m_s * p.duration_s / 3.2e-5) ** 2
                + ((p.amplitude_m_s - 0.0025) / 0.001) ** 2)

    brute = min((j_d(make(d, A)), d, A) for d in durations for A in amplitudes)
    for start, columns in (((0, 0), (0, 4, 8)), ((5, 2), ())):
        out = _drive(profile_search([durations, amplitudes], start, make, columns), j_d)
        assert (out.best.duration_s, out.best.amplitude_m_s) == pytest.approx(brute[1:])
        assert len(out.evaluations) < 0.15 * durations.size * amplitudes.size
    # started in the edge minimum's basin, a local search stays there: which is why the
    # first anchor surveys three columns over the whole duration range
    out = _drive(profile_search([durations, amplitudes], (3, 6), make), j_d)
    assert out.best.duration_s == pytest.approx(0.004)


def test_window_sweep_grows_while_the_optimum_is_on_its_edge():
    grid = np.arange(20.0)
    out = _drive(window_sweep([grid], [(2, 4)], lambda A: PulseSetting(A, 0.0, 0.0)),
                 lambda p: (p.amplitude_m_s - 11.2) ** 2)
    assert out.best.amplitude_m_s == 11.0
    assert sorted(p.amplitude_m_s for p, _ in out.evaluations) == list(range(2, 13))
