"""The calibration experiment (experiments/calibration.py): layout, known answers, JSON."""
import json
import math

from cnc_friction.core.indicators import (INDICATOR_KEYS, motion_indicators,
                                          reconstructed_monitoring_times_s)
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.core.trajectory import circle, mm_min_to_m_s
from cnc_friction.experiments import calibration as cal
from cnc_friction.experiments.executor import LocalExecutor
import pytest

EIGHT = [f'{a}_{k}' for a in ('x', 'y') for k in INDICATOR_KEYS]


@pytest.fixture(scope='module')
def one_feed():
    # F = 3000 mm/min is the shortest Table 3 circle (3.5 s of motion).
    return cal.run_calibration(feeds_mm_min=(3000,), executor=LocalExecutor(1))


def test_layout_and_paper_values(one_feed):
    r = one_feed
    assert r['schema'] == cal.SCHEMA
    assert set(r) >= {'paper', 'settings', 'versions', 'feeds', 'summary'}
    assert 'inference' in r['paper']['header_inference']
    (row,) = r['feeds']
    assert row['feed_mm_min'] == 3000.0
    assert row['reverse_acceleration_mm_s2'] == pytest.approx(100.0)
    assert set(row['runs']) == set(cal.MODES)
    for mode, values in row['runs'].items():
        for key in EIGHT + ['J_x_um', 'J_y_um']:
            assert isinstance(values[key], float) and values[key] >= 0.0, (mode, key)
        assert values['x_reversal_count'] == 2 and values['y_reversal_count'] == 2
    # Table 3 at 3000 mm/min, all four numbers, in the inferred order.
    assert row['paper']['WTFC'] == dict(zip(cal.PAPER_TABLE3_ORDER, (20.09, 7.46, 20.21, 9.66)))
    assert row['paper']['WDOB']['contour_error_peak_um'] == 18.95
    assert row['paper_wtfc_peak_contour_error_um'] == 20.09
    none_peak = row['runs']['none']['x_contour_error_peak_um']
    ratio = row['ratio_to_paper_wtfc']['contour_error_peak_um']
    assert ratio == pytest.approx(none_peak / 20.09)
    assert row['within_band'] == (abs(ratio - 1.0) <= 0.35)
    # One feed cannot rise.
    assert r['summary']['rising_with_feed'] is None


def test_friction_free_floor_below_uncompensated(one_feed):
    runs = one_feed['feeds'][0]['runs']
    for key in EIGHT:
        assert runs['friction_free'][key] < runs['none'][key], key
    floor = one_feed['feeds'][0]['friction_free_floor_x_contour_error_peak_um']
    assert floor == runs['friction_free']['x_contour_error_peak_um']


def test_observer_bandwidth_reported(one_feed):
    obs = one_feed['settings']['observer']
    for a in ('x', 'y'):
        assert obs[a]['g_rad_s'] > 0.0
        assert obs[a]['g_hz'] == pytest.approx(obs[a]['g_rad_s'] / (2 * math.pi))
        assert obs[a]['bounded_by']


def test_strict_json_serialisable(one_feed):
    text = json.dumps(one_feed, allow_nan=False)
    assert json.loads(text) == one_feed


def test_runs_equal_the_core_runner(one_feed):
    prog = circle(0.025, mm_min_to_m_s(3000))
    rec = run_motion(prog, MachineConfig(), 'none')
    # The reconstructed Tm: t3 - t0 of this uncompensated circle, per axis.
    tm = reconstructed_monitoring_times_s(rec)
    ind = motion_indicators(rec, tm, contour='circle', center_m=(0.0, 0.0), radius_m=0.025)
    none = one_feed['feeds'][0]['runs']['none']
    for key in EIGHT + ['J_x_um', 'J_y_um', 'x_monitoring_time_s', 'y_monitoring_time_s']:
        assert none[key] == ind[key], key
    # Every mode at that feed is judged over the same Tm.
    for mode, values in one_feed['feeds'][0]['runs'].items():
        assert values['x_monitoring_time_s'] == tm['x'], mode


def test_deterministic_across_process_counts():
    kwargs = {'feeds_mm_min': (2000, 3000), 'radius_m': 0.01, 'modes': ('none', 'hand_pulse')}
    seen = []
    a = cal.run_calibration(executor=LocalExecutor(1), progress=seen.append, **kwargs)
    b = cal.run_calibration(executor=LocalExecutor(2), **kwargs)
    assert a == b
    assert [(p['feed_mm_min'], p['mode']) for p in seen] == [
        (2000.0, 'none'), (2000.0, 'hand_pulse'), (3000.0, 'none'), (3000.0, 'hand_pulse')]
    assert [p['index'] for p in seen] == [1, 2, 3, 4] and seen[0]['total'] == 4
    # Not a Table 3 radius: nothing compared, but rising-with-feed still checked.
    assert all(row['within_band'] is None for row in a['feeds'])
    assert a['summary']['all_within_band'] is None and a['summary']['passed'] is False
    assert isinstance(a['summary']['rising_with_feed'], bool)


def test_hand_pulse_reduces_the_glitch(one_feed):
    runs = one_feed['feeds'][0]['runs']
    assert runs['hand_pulse']['x_contour_error_peak_um'] < runs['none']['x_contour_error_peak_um']
    hp = one_feed['settings']['hand_pulse']
    assert (hp['amplitude_m_s'], hp['duration_s']) == cal.HAND_PULSE


@pytest.mark.parametrize('kwargs', [
    {'feeds_mm_min': ()},
    {'feeds_mm_min': (-1000,)},
    {'radius_m': 0.0},
    {'hand_pulse': (-1e-3, 0.04)},
    {'modes': ('none', 'magic')},
    {'modes': ('dob',)},
    {'feeds_mm_min': (30000,), 'radius_m': 0.001},   # circle shorter than its ramps
])
def test_bad_arguments_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        cal.run_calibration(executor=LocalExecutor(1), **kwargs)


def test_scan_picks_the_smallest_peak():
    scan = cal.scan_hand_pulse(feed_mm_min=3000, radius_m=0.01, amplitudes_m_s=(1e-3, 3e-3),
                               durations_s=(0.01, 0.04), executor=LocalExecutor(1))
    assert len(scan['grid']) == 4
    worst = [max(g['x_contour_error_peak_um'], g['y_contour_error_peak_um'])
             for g in scan['grid']]
    best = max(scan['best']['x_contour_error_peak_um'], scan['best']['y_contour_error_peak_um'])
    assert best == min(worst)
