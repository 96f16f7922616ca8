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
