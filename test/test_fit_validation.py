"""The fit's validation on emulated machines (experiments/fit_validation.py): one small case."""
from cnc_friction.experiments import fit_validation as fv
import pytest


def test_the_validation_has_twenty_distinct_machines_of_the_issue():
    ms = fv.machines()
    assert len(ms) == 20 and len({n for n, _ in ms}) == 20
    names = ' '.join(n for n, _ in ms)
    for word in ('no Stribeck', 'mass x0.5', 'mass x2', 'backlash 5 um', 'encoder 1048576',
                 'seed'):
        assert word in names


def test_one_machine_is_traced_fitted_and_judged():
    name, updates = fv.machines()[8]   # friction x2 with Stribeck
    assert name == 'friction x2'
    row = fv.validate_machine((name, updates, (2e-3, 1, 2)))
    assert row['true']['friction.coulomb_N'] == updates['plant.x.friction.coulomb_N']
    assert row['fitted']['friction.coulomb_N'] == pytest.approx(33.0, rel=0.10)
    assert row['twin_below_idim']
    assert row['unseen_feed_peak_true_um'] > 0.0
    assert row['peak_within_10_pct'] == (
        abs(row['unseen_feed_peak_twin_um'] / row['unseen_feed_peak_true_um'] - 1) <= 0.10)
