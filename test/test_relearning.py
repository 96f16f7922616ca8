"""
Relearning leaves the old basin of J_D: known answers on a stub criterion with two basins.

The stub machine's J_D along the pulse duration has a shallow basin at the duration the
functions in use were learned with and a deeper one at 0.7 times it (a friction drop); J is
the same. A search warm-started one increment around the old duration stays in the old
basin; relearning (rescale) probes the durations a friction change calls for and finds the
deep one, within its trial budget. The fresh learning is not touched by any of this.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math

from cnc_friction.core.learning import (ChannelResult, Learner, LearningSettings,
                                        PulseSetting, TrialResult)
from cnc_friction.core.learning.relearning import RELEARNING_DURATION_PROBES
from cnc_friction.core.learning.search import bracket_search, probe_search
import numpy as np
import pytest
from test_learning import run, settings as synthetic_settings, Synthetic

MOVE = 0.7            # the deep basin's duration over the old one
WELL_S = 0.010        # width of both wells
OLD_WELL_DEPTH = 1.0  # the old basin lies this much above the new one (in well units)


class TwoBasins:
    """
    J = J_D = amplitude term + the duration term of one well (``old`` None) or two.

    The single-well machine is the one the functions in use were learned on; the two-well
    one is that machine after the drift.
    """

    def __init__(self, s: LearningSettings, old=None):
        self.s, self.old = s, old

    def transition_time_s(self, a):
        return 0.1 * (a / self.s.a_min_m_s2) ** -0.3

    def old_duration_s(self, ch, a):
        return self.old.channels[ch].duration_function(a)

    def optimal_duration_s(self, ch, a):
        if self.old is None:
            return 0.8 * self.transition_time_s(a)
        return MOVE * float(self.old_duration_s(ch, a))

    def optimal_amplitude_m_s(self, a):
        return 0.0005 + 0.006 * a

    def criterion(self, ch, a, pulse):
        if pulse is None:
            return 5e-6
        amplitude = ((pulse.amplitude_m_s - self.optimal_amplitude_m_s(a)) / 2e-4) ** 2
        well = ((pulse.duration_s - self.optimal_duration_s(ch, a)) / WELL_S) ** 2
        if self.old is not None:
            old = float(self.old_duration_s(ch, a))
            well = min(well, ((pulse.duration_s - old) / WELL_S) ** 2 + OLD_WELL_DEPTH)
        return 1e-6 * (0.3 + amplitude + well)

    def __call__(self, trial):
        a = trial.reverse_acceleration_m_s2
        per = {ch: ChannelResult(self.criterion(ch, a, p), self.criterion(ch, a, p), 1e-6,
                                 self.transition_time_s(a), 0.1)
               for ch, p in trial.pulses.items()}
        return TrialResult(per, machine_time_s=1.0)


def _minimise(search, f):
    try:
        value = f(next(search))
        while True:
            value = f(search.send(value))
    except StopIteration as stop:
        return stop.value


def test_a_warm_start_stays_in_the_old_basin_the_probe_leaves_it():
    old_s, new_s = 0.088, MOVE * 0.088

    def f(p):
        return min(((p.duration_s - new_s) / WELL_S) ** 2,
                   ((p.duration_s - old_s) / WELL_S) ** 2 + OLD_WELL_DEPTH)

    def make(t):
        return PulseSetting(0.0005, t, 0.002)
    warm = _minimise(bracket_search(make, old_s, 0.004, 0.004, 0.352, 0.004), f)
    assert warm.best.duration_s == pytest.approx(old_s)          # trapped
    probed = _minimise(probe_search(make, [old_s * k for k in RELEARNING_DURATION_PROBES],
                                    0.004, 0.352, 0.004), f)
    assert abs(probed.best.duration_s - new_s) <= 0.004
    # the probes first, in their order, then the bracket from the best
    assert [p.duration_s for p, _ in probed.evaluations[:3]] == pytest.approx(
        [old_s * k for k in RELEARNING_DURATION_PROBES])
    assert len(probed.evaluations) <= 10


def test_probe_search_expands_past_the_outermost_probe_and_keeps_the_bounds():
    def make(t):
        return PulseSetting(0.0005, t, 0.002)
    # minimum below the lowest probe: expanded downward by the probes' spacing, doubling
    far = _minimise(probe_search(make, [0.05, 0.06, 0.07], 0.004, 0.2, 0.001),
                    lambda p: (p.duration_s - 0.012) ** 2)
    assert far.best.duration_s == pytest.approx(0.012, abs=0.001)
    # minimum at the lower bound: no trial outside it
    edge = _minimise(probe_search(make, [0.05, 0.06], 0.004, 0.2, 0.001),
                     lambda p: p.duration_s)
    assert edge.best.duration_s == pytest.approx(0.004)
    assert min(p.duration_s for p, _ in edge.evaluations) >= 0.004


def test_rescale_relearning_finds_the_deep_basin_at_every_anchor_within_its_budget():
    s = LearningSettings()
    first = run(Learner(s), TwoBasins(s)).result()
    drifted = TwoBasins(s, old=first)
    fresh = run(Learner(s), drifted)
    relearned = run(Learner(dataclasses.replace(s, relearning='rescale'), initial=first),
                    drifted)
    for ch in ('x', 'y'):
        for a, d in zip(s.anchor_accelerations_m_s2,
                        relearned.result().channels[ch].optimal_durations_s):
            assert abs(d - drifted.optimal_duration_s(ch, a)) <= s.duration_increment_s, (ch, a)
    # 3 probes and 3 refining trials at a_min, at most 4 trials at each other anchor, and 4
    # per amplitude search: 32 trials. The fresh learning of this noise-free quadratic stub
    # is at its cheapest (101 trials, 160-175 on the worktable, where relearning takes
    # 40-48: docs/method-learning.md), so here the share is a third.
    assert relearned.trial_count <= 32 and relearned.trial_count <= fresh.trial_count / 3
    durations_at_a_min = [t for t, _ in relearned.history if t.stage == 'pulse_duration_learning'
                          and t.reverse_acceleration_m_s2 == s.a_min_m_s2]
    assert len(durations_at_a_min) <= 6


def _sequence_digest(learner) -> str:
    text = repr([(t.reverse_acceleration_m_s2, t.stage,
                  sorted((str(k), None if p is None else (p.amplitude_m_s, p.duration_s))
                         for k, p in t.pulses.items())) for t, _ in learner.history])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_a_fresh_learning_is_trial_for_trial_what_it_was_before_the_probe():
    # Digests of the efficient learner's whole trial sequence (accelerations, stages, every
    # channel's amplitude and duration), taken at 9be1bac, before relearning probed: a first
    # learning must not move by a bit.
    s = dataclasses.replace(synthetic_settings(), learner='efficient')
    for scale, trials, digest in ((1.0, 117, '5ee0a051c40e9d66'),
                                  (1.4, 120, '4093ca65b36ddaa1')):
        fresh = run(Learner(s), Synthetic(s, scale=scale))
        assert (fresh.trial_count, _sequence_digest(fresh)) == (trials, digest)
    # The relearning that does not probe (full: every point warm-started) is unchanged too.
    first = run(Learner(s), Synthetic(s)).result()
    s2 = dataclasses.replace(s, relearning='full')
    again = run(Learner(s2, initial=first), Synthetic(s2, scale=1.4))
    assert (again.trial_count, _sequence_digest(again)) == (97, '6755f6b76d1905a6')


def test_factors_relearning_probes_its_first_anchor_then_warm_starts_the_others():
    s = dataclasses.replace(synthetic_settings(), learner='efficient', relearning='factors',
                            relearning_anchors=3)
    first = run(Learner(s), Synthetic(s)).result()
    again = run(Learner(s, initial=first), Synthetic(s, scale=1.4))
    by_stage = {}
    for t, _ in again.history:
        by_stage.setdefault((t.stage, t.reverse_acceleration_m_s2), []).append(t)
    # the amplitude factor at a_min: the probes x1, x1.5, x2/3 of the current amplitude first
    f = first.channels['x']
    old = float(np.interp(s.a_min_m_s2, f.optimal_accelerations_m_s2, f.optimal_amplitudes_m_s))
    at_a_min = by_stage[('coarse_learning_stage', s.a_min_m_s2)]
    assert [t.pulses['x'].amplitude_m_s for t in at_a_min[:3]] == pytest.approx(
        [old * k for k in RELEARNING_DURATION_PROBES], rel=1e-9)
    # the next anchor starts at the factor a_min found (its smallest J), not at a probe
    best = min((r.per_channel['x'].J_m, t.pulses['x'].amplitude_m_s) for t, r in again.history
               if t.stage == 'coarse_learning_stage' and t.reverse_acceleration_m_s2 ==
               s.a_min_m_s2 and t.pulses['x'] is not None)[1]
    a_next = sorted({a for stage, a in by_stage if a != s.a_min_m_s2})[0]
    old_next = float(np.interp(a_next, f.optimal_accelerations_m_s2, f.optimal_amplitudes_m_s))
    first_next = by_stage[('coarse_learning_stage', a_next)][0].pulses['x'].amplitude_m_s
    assert first_next == pytest.approx(min(best / old * old_next, s.max_amplitude_m_s),
                                       rel=1e-9)
    assert not math.isnan(first.channels['x'].optimal_durations_s[0])
