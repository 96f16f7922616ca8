"""The learning-spread study's arithmetic, on a stub machine with known peaks."""
from cnc_friction.experiments import learning_spread as ls
import pytest


class _Judged:
    """Peaks of a cell: 1 um per learning seed, plus 0.1 um per judging seed (x), 2x on y."""

    def __init__(self, machine):
        pass

    def peaks(self, machine, mode, functions):
        base = functions['learning_seed'] + 0.1 * machine.seed
        return {'F1000': {'x_tracking_error_abs_peak_um': base,
                          'y_tracking_error_abs_peak_um': 2.0 * base}}


class _Machine:
    def __init__(self, seed):
        self.seed = seed
        self.scale = 1.0

    def set_friction_scale(self, k):
        self.scale = k

    def set_plant_parameters(self, values):
        self.seed = values['seed']

    def learn(self, settings, mode):
        return {'learning_seed': self.seed}, {'trials': 100 + self.seed}


def test_spread_is_the_ratio_of_the_learnings_mean_peaks(monkeypatch):
    monkeypatch.setattr(ls, 'JudgedCircles', _Judged)
    r = ls.learning_spread(_Machine, None, 'pulse', 0.7, learning_seeds=(1, 2),
                           judging_seeds=(10, 20))
    first = r['learnings'][0]['cells']['F1000']['x_tracking_error_abs_peak_um']
    # seed 1: peaks 1 + 1.0 and 1 + 2.0 -> mean 2.5, sd 0.707
    assert first['mean_um'] == pytest.approx(2.5)
    assert first['sd_um'] == pytest.approx(0.5 ** 0.5)
    assert (first['min_um'], first['max_um']) == (pytest.approx(2.0), pytest.approx(3.0))
    spread = r['spread']['F1000']['y_tracking_error_abs_peak_um']
    assert spread['ratio'] == pytest.approx((2 * 3.5) / (2 * 2.5))
    assert r['largest_learning_ratio'] == pytest.approx(3.5 / 2.5)
    assert [ln['trials'] for ln in r['learnings']] == [101, 102]


def test_the_judging_machine_gets_its_seed_back(monkeypatch):
    monkeypatch.setattr(ls, 'JudgedCircles', _Judged)
    m = _Machine(7)
    ls.judged_peaks_over_seeds(m, _Judged(m), 'pulse', {'learning_seed': 1}, (3, 4),
                               restore_seed=7)
    assert m.seed == 7


def test_one_seed_rule_for_both_studies_and_it_restores_after_a_failure():
    # judged_peaks_over_seeds and drift.false_alarm_study set and restore the seed through
    # drift.seed_restored: the seed comes back however the block ends.
    from cnc_friction.experiments import drift
    assert ls.seed_restored is drift.seed_restored
    m = _Machine(7)
    with pytest.raises(RuntimeError):
        with drift.seed_restored(m, 7) as set_seed:
            set_seed(3)
            assert m.seed == 3
            raise RuntimeError('a judging failed')
    assert m.seed == 7
    with drift.seed_restored(m, None) as set_seed:
        set_seed(5)
    assert m.seed == 5   # None: left as the block set it


def test_drift_spread_command_writes_each_mode_and_refuses_a_bad_scale(monkeypatch, tmp_path,
                                                                       capsys):
    import json

    from cnc_friction.cli.main import main
    seen = []

    def fake(make_machine, settings, mode, scale, say):
        seen.append((mode, scale, make_machine(4).config.plant.seed))
        say(f'{mode} done')
        return {'mode': mode, 'friction_scale': scale, 'judging_seeds': [11],
                'learnings': [{'learning_seed': 1, 'trials': 9, 'cells': {'F1000': {
                    k: {'mean_um': 1.0, 'sd_um': 0.0} for k in ls.PEAK_KEYS}}}],
                'spread': {'F1000': {k: {'ratio': 1.0} for k in ls.PEAK_KEYS}}}
    monkeypatch.setattr(ls, 'learning_spread', fake)
    out = tmp_path / 'out'
    assert main(['drift', '--spread', '--friction-scale', '0', '-q', '--out', str(out)]) == 2
    assert not out.exists() and seen == []
    assert main(['drift', '--spread', '--friction-scale', '0.5', '-q', '--out', str(out)]) == 0
    assert seen == [('pulse', 0.5, 4), ('feedforward', 0.5, 4)]
    written = json.loads((out / 'drift_spread.json').read_text())
    assert list(written['modes']) == ['pulse', 'feedforward']
    assert '| 1 | 9 | 1.00 +- 0.00 | 1.00 +- 0.00 |' in capsys.readouterr().out


class _Relearning(_Machine):
    """A relearning's peaks: the functions in use plus 0.5 um per relearning noise seed."""

    def learn(self, settings, mode, initial=None):
        if initial is None:
            return super().learn(settings, mode)
        return {'learning_seed': initial['learning_seed'] + 0.5 * self.seed}, {'trials': 30}


def test_recovery_compares_the_relearnings_mean_with_the_fresh_learnings_mean(monkeypatch):
    from cnc_friction.core.learning import LearningSettings
    monkeypatch.setattr(ls, 'JudgedCircles', _Judged)
    r = ls.relearning_recovery(_Relearning, LearningSettings(), {'learning_seed': 1.0},
                               'pulse', 0.7, relearning_seeds=(1, 2), learning_seeds=(1, 2),
                               judging_seeds=(10, 20))
    x = r['cells']['F1000']['x_tracking_error_abs_peak_um']
    # fresh: seeds 1, 2 -> means 2.5, 3.5 (mean 3.0); relearned: 1 + 0.5 s + 1.5 -> 3.0, 3.5
    assert x['fresh_mean_um'] == pytest.approx(3.0)
    assert x['fresh_largest_mean_um'] == pytest.approx(3.5)
    assert x['relearned_mean_um'] == pytest.approx(3.25)
    assert x['ratio'] == pytest.approx(3.25 / 3.0)
    assert x['recovered'] and x['excess_um'] == pytest.approx(3.25 - 3.3)
    y = r['cells']['F1000']['y_tracking_error_abs_peak_um']   # 6.5 against 6.0 * 1.1 = 6.6
    assert y['recovered']
    assert r['relearning_trials'] == [30, 30]
    assert r['largest_trial_fraction'] == pytest.approx(30 / 101.5)
    assert (r['recovered_cells'], r['cell_count']) == (2, 2)
    assert r['relearning']['relearning'] == 'rescale'      # the mode table's, for the pulse
    assert any('| F1000 x | 3.25 | 3.00 | 3.50 | 1.08 | yes |' == line
               for line in ls.recovery_markdown(r))


def test_drift_recovery_command_runs_each_mode_and_step(monkeypatch, tmp_path, capsys):
    import json

    from cnc_friction.cli.main import main
    from cnc_friction.client import machine as machine_mod
    seen = []

    class _Core:
        def __init__(self, config):
            self.config = config

        def learn(self, settings, mode):
            return {'nominal': mode}, {'trials': 1}

    def fake(make_machine, settings, learned, mode, scale, say):
        seen.append((mode, scale, learned, make_machine(5).config.plant.seed))
        return {'mode': mode, 'friction_scale': scale, 'relearning': {}, 'cells': {},
                'relearning_trials': [1], 'fresh_mean_trials': 4.0,
                'largest_trial_fraction': 0.25, 'recovered_cells': 0, 'cell_count': 0,
                'mean_ratio': 1.0, 'worst_excess_um': 0.0}
    monkeypatch.setattr(machine_mod, 'CoreMachine', _Core)
    monkeypatch.setattr(ls, 'relearning_recovery', fake)
    out = tmp_path / 'out'
    assert main(['drift', '--recovery', '--friction-scales', '0.7', '30', '-q',
                 '--out', str(out)]) == 2
    assert seen == []
    assert main(['drift', '--recovery', '--modes', 'pulse', '--friction-scales', '0.7', '1.4',
                 '-q', '--out', str(out)]) == 0
    assert seen == [('pulse', 0.7, {'nominal': 'pulse'}, 5),
                    ('pulse', 1.4, {'nominal': 'pulse'}, 5)]
    written = json.loads((out / 'drift_recovery.json').read_text())
    assert [s['friction_scale'] for s in written['modes']['pulse']['steps']] == [0.7, 1.4]
    assert 'pulse, friction x1.4' in capsys.readouterr().out
