"""The closed-loop runner: calibration to the paper's Table 3, friction-free floor, determinism."""
from cnc_friction.core.indicators import motion_indicators
from cnc_friction.core.runner import MachineConfig, run_motion, ServoLoop
from cnc_friction.core.trajectory import circle, mm_min_to_m_s, sinusoid
from cnc_friction.experiments.paper_tables import TABLE3, TABLE3_ORDER
import numpy as np
import pytest


def _run(feed, friction_free=False, mode='none', tm=None):
    prog = circle(0.025, mm_min_to_m_s(feed))
    rec = run_motion(prog, MachineConfig(), mode, friction_free=friction_free)
    # tm None: the reconstructed Tm of this (uncompensated) record.
    return motion_indicators(rec, tm, contour='circle', center_m=(0.0, 0.0), radius_m=0.025)


def _tm(ind):
    return {a: ind[f'{a}_monitoring_time_s'] for a in ('x', 'y')}


def _peak(feed, friction_free=False):
    # Every run judged over the Tm of the uncompensated circle at that feed.
    tm = _tm(_run(feed))
    ind = _run(feed, friction_free, tm=tm)
    return ind['x_contour_error_peak_um'], ind


def test_all_16_uncompensated_numbers_within_35_percent_of_table3_and_rising():
    seen = {k: [] for k in TABLE3_ORDER}
    for feed in (500.0, 1000.0, 2000.0, 3000.0):
        ind = _run(feed)
        assert ind['x_reversal_count'] == 2
        for key, paper in zip(TABLE3_ORDER, TABLE3[feed]['WTFC']):
            value = ind[f'x_{key}']
            assert 0.65 * paper <= value <= 1.35 * paper, (feed, key, value, paper)
            seen[key].append(value)
    for key, values in seen.items():
        assert all(b > a for a, b in zip(values, values[1:])), key


def test_dob_paper_x_peaks_within_35_percent_of_wdob():
    for feed in (500.0, 1000.0, 2000.0, 3000.0):
        ind = _run(feed, mode='dob_paper', tm=_tm(_run(feed)))
        paper = dict(zip(TABLE3_ORDER, TABLE3[feed]['WDOB']))['contour_error_peak_um']
        assert 0.65 * paper <= ind['x_contour_error_peak_um'] <= 1.35 * paper, (feed, paper)


def test_friction_free_floor_is_far_below():
    for feed in (500, 3000):
        floor, _ = _peak(feed, friction_free=True)
        peak, _ = _peak(feed)
        # The 10,000-count encoder's velocity noise sets a floor of about 0.8 um.
        assert floor < 1.0 and floor < 0.15 * peak


def test_deterministic_and_seed_dependent():
    prog = sinusoid(0.02, half_period_s=0.3)
    a = run_motion(prog, MachineConfig(), 'none')
    b = run_motion(prog, MachineConfig(), 'none')
    for name in a.columns:
        assert np.array_equal(a.columns[name], b.columns[name])
    cfg = MachineConfig()
    cfg.plant.seed = 99
    c = run_motion(prog, cfg, 'none')
    assert not np.array_equal(a.columns['x.position_feedback_m'],
                              c.columns['x.position_feedback_m'])


def test_servo_loop_continues_from_where_the_machine_is():
    prog = sinusoid(0.02, half_period_s=0.3)
    loop = ServoLoop(MachineConfig())
    first = loop.run(prog)
    second = loop.run(prog)
    # On a fresh machine the first motion from rest is no reversal; on the persisting
    # machine the second program starts against the last direction: a reversal at its start.
    assert [r.direction for r in first.reversals_of('x')] == [-1]
    assert [r.direction for r in second.reversals_of('x')] == [1, -1]
    start = second.reversals_of('x')[0]
    assert start.index == 101   # after the 0.1 s dwell
    assert start.reverse_acceleration_m_s2 == pytest.approx(0.02, rel=1e-3)
    # The reversal in the middle looks the same on both runs.
    k = first.reversals_of('x')[0].index
    e1, e2 = first.tracking_error_m('x')[k:k + 200], second.tracking_error_m('x')[k:k + 200]
    assert np.max(np.abs(e1 - e2)) < 1e-6
