"""The closed-loop runner: calibration to the paper's Table 3, the friction-free floor,
determinism."""
import numpy as np
import pytest

from cnc_friction.core.indicators import motion_indicators
from cnc_friction.core.runner import MachineConfig, ServoLoop, run_motion
from cnc_friction.core.trajectory import circle, mm_min_to_m_s, sinusoid

# Table 3, WTFC, peak contour error at the X reversal (um), R = 25 mm.
TABLE3_WTFC_PEAK_UM = {500: 6.89, 1000: 13.37, 2000: 18.99, 3000: 20.09}


def _peak(feed, friction_free=False):
    prog = circle(0.025, mm_min_to_m_s(feed))
    rec = run_motion(prog, MachineConfig(), "none", friction_free=friction_free)
    ind = motion_indicators(rec, 0.2, contour="circle", center_m=(0.0, 0.0), radius_m=0.025)
    return ind["x_contour_error_peak_um"], ind


def test_uncompensated_glitch_within_35_percent_of_table3_and_rising():
    peaks = []
    for feed, paper in TABLE3_WTFC_PEAK_UM.items():
        peak, ind = _peak(feed)
        assert ind["x_reversal_count"] == 2
        assert 0.65 * paper <= peak <= 1.35 * paper, (feed, peak, paper)
        peaks.append(peak)
    assert all(b > a for a, b in zip(peaks, peaks[1:]))


def test_friction_free_floor_is_far_below():
    for feed in (500, 3000):
        floor, _ = _peak(feed, friction_free=True)
        peak, _ = _peak(feed)
        assert floor < 1.0 and floor < 0.1 * peak


def test_deterministic_and_seed_dependent():
    prog = sinusoid(0.02, half_period_s=0.3)
    a = run_motion(prog, MachineConfig(), "none")
    b = run_motion(prog, MachineConfig(), "none")
    for name in a.columns:
        assert np.array_equal(a.columns[name], b.columns[name])
    cfg = MachineConfig()
    cfg.plant.seed = 99
    c = run_motion(prog, cfg, "none")
    assert not np.array_equal(a.columns["x.position_feedback_m"], c.columns["x.position_feedback_m"])


def test_servo_loop_continues_from_where_the_machine_is():
    prog = sinusoid(0.02, half_period_s=0.3)
    loop = ServoLoop(MachineConfig())
    first = loop.run(prog)
    second = loop.run(prog)
    # On a fresh machine the first motion from rest is no reversal; on the persisting
    # machine the second program starts against the last direction: a reversal at its start.
    assert [r.direction for r in first.reversals_of("x")] == [-1]
    assert [r.direction for r in second.reversals_of("x")] == [1, -1]
    start = second.reversals_of("x")[0]
    assert start.index == 101   # after the 0.1 s dwell
    assert start.reverse_acceleration_m_s2 == pytest.approx(0.02, rel=1e-3)
    # The reversal in the middle looks the same on both runs.
    k = first.reversals_of("x")[0].index
    e1, e2 = first.tracking_error_m("x")[k:k + 200], second.tracking_error_m("x")[k:k + 200]
    assert np.max(np.abs(e1 - e2)) < 1e-6
