"""
Learning on the simulated worktable through the core runner.

It uses the same trial functions the learning supervisor uses through the graph.
"""

from cnc_friction.core.indicators import evaluation_function_J_m, monitoring_samples
from cnc_friction.core.learning import LearningSettings, PulseSetting, Trial
from cnc_friction.core.learning.session import learn_offline
from cnc_friction.core.learning.trials import (evaluate_trial, learned_pulse_functions,
                                               trial_functions, trial_program)
from cnc_friction.core.runner import MachineConfig, ServoLoop
import numpy as np
import pytest


def _trial(a, pulse=None, per_direction=False):
    channels = [('x', 1), ('x', -1), ('y', 1), ('y', -1)] if per_direction else ['x', 'y']
    return Trial(a, dict.fromkeys(channels, pulse), 0.2, 'test')


def test_trial_program_and_evaluation():
    s = LearningSettings()
    trial = _trial(0.02, PulseSetting(0.001, 0.03, s.rise_time_s))
    prog = trial_program(trial, s)
    # dwell 0.05 s, then +a for t1 = 0.25 s and -a across the reversal at 2 t1
    assert prog.metadata['reversal_times_s'] == [(pytest.approx(0.55), -1)]
    f = trial_functions(trial)
    assert f.lookup('x', -1)[0](0.02) == pytest.approx(0.001)
    rec = ServoLoop(MachineConfig()).run(prog, mode='pulse', functions=f)
    result = evaluate_trial(rec, trial, prog)
    assert result.valid and set(result.per_channel) == {'x', 'y'}
    k = [r for r in rec.reversals_of('x') if r.direction == -1][0].index
    e = rec.tracking_error_m('x')[k:k + monitoring_samples(0.2, 1e-3)]
    assert result.per_channel['x'].J_m == pytest.approx(evaluation_function_J_m(e))
    assert result.per_channel['x'].peak_error_m == pytest.approx(np.max(np.abs(e)))
    assert result.machine_time_s == pytest.approx(prog.duration_s)
    bad = evaluate_trial(rec, trial, prog, valid=False, reason='fault')
    assert not bad.valid and bad.per_channel == {}


def test_the_learning_motion_follows_the_trials_monitoring_time():
    # t1 = Tm + (learning_approach_s - monitoring_time_s), at most learning_approach_s.
    s = LearningSettings()
    assert s.approach_s(0.2) == pytest.approx(0.25)
    assert s.approach_s(0.083) == pytest.approx(0.133)
    assert s.approach_s(0.3) == pytest.approx(0.25)
    prog = trial_program(Trial(0.02, {'x': None, 'y': None}, 0.083, 'test'), s)
    # dwell 0.05 s, reversal at 0.05 + 2 t1, at rest after 4 t1, dwell 0.05 s
    assert prog.metadata['reversal_times_s'] == [(pytest.approx(0.316), -1)]
    assert prog.duration_s == pytest.approx(0.632, abs=1.5e-3)


def test_per_direction_trial_sees_both_directions():
    s = LearningSettings(per_direction=True)
    trial = _trial(0.02, None, per_direction=True)
    prog = trial_program(trial, s)
    assert [d for _, d in prog.metadata['reversal_times_s']] == [-1, 1, -1]
    rec = ServoLoop(MachineConfig()).run(prog, mode='pulse', functions=trial_functions(trial))
    result = evaluate_trial(rec, trial, prog)
    assert set(result.per_channel) == {('x', 1), ('x', -1), ('y', 1), ('y', -1)}


@pytest.fixture(scope='module')
def learned_and_relearned():
    s = LearningSettings(learner='efficient')
    loop = ServoLoop(MachineConfig())
    first, _ = learn_offline(s, loop)
    cfg = MachineConfig()
    cfg.plant.drift.step_coulomb_scale = 1.4
    loop.plant.set_drift(cfg.plant.drift)
    second, _ = learn_offline(s, loop, initial=first)
    return s, first, second, loop


def _J(loop, s, a, functions):
    trial = _trial(a)
    prog = trial_program(trial, s)
    rec = loop.run(prog, mode='pulse' if functions else 'none', functions=functions)
    return {ch: r.J_m for ch, r in evaluate_trial(rec, trial, prog).per_channel.items()}


def test_efficient_learning_reduces_J_and_fits_the_machine_time_budget(learned_and_relearned):
    s, first, _, _ = learned_and_relearned
    loop = ServoLoop(MachineConfig())
    assert first.machine_time_s <= 180.0
    for a in (0.003, 0.011, 0.044, 0.1):
        j0 = _J(loop, s, a, None)
        j1 = _J(loop, s, a, learned_pulse_functions(first))
        for ch in ('x', 'y'):
            assert j1[ch] < 0.3 * j0[ch], (a, ch, j0[ch], j1[ch])
    for ch, f in first.channels.items():
        # The paper's Figure 7: optimal durations fall with the reverse acceleration,
        # optimal amplitudes rise with it.
        assert all(b <= a for a, b in zip(f.optimal_durations_s, f.optimal_durations_s[1:]))
        assert f.optimal_amplitudes_m_s[-1] > f.optimal_amplitudes_m_s[0]
        # The GRNN passes close to the optimal amplitude array.
        fitted = f.amplitude_function(np.array(f.optimal_accelerations_m_s2))
        assert np.max(np.abs(fitted - np.array(f.optimal_amplitudes_m_s))) < 0.1e-3


def test_relearning_after_a_friction_step_uses_few_trials_and_restores_J(learned_and_relearned):
    s, first, second, loop = learned_and_relearned
    assert second.trial_count <= 0.3 * first.trial_count
    for a in (0.003, 0.044):
        j_old = _J(loop, s, a, learned_pulse_functions(first))
        j_new = _J(loop, s, a, learned_pulse_functions(second))
        j_none = _J(loop, s, a, None)
        for ch in ('x', 'y'):
            assert j_new[ch] < j_old[ch]
            assert j_new[ch] < 0.3 * j_none[ch]
