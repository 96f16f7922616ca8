"""Known-answer tests of the friction compensation performance indicators (core/indicators.py)."""
import math

from cnc_friction.core.contour import contour_error_circle_m, contour_error_path_m
from cnc_friction.core.indicators import (
    axis_indicators,
    bidirectional_G_um,
    decay_time_s,
    duration_learning_evaluation_JD_m,
    evaluation_function_J_m,
    fit_circle_lsq,
    INDICATOR_KEYS,
    iso230_4_circular,
    monitoring_samples,
    motion_indicators,
    reversal_windows,
    transition_time_s,
    window_indicators,
)
from cnc_friction.core.record import Reversal, ServoRecord
import numpy as np
import pytest

TS_S = 1e-3
UM = 1e-6

# Hand-computable triangle after a reversal (um): rises over 2 samples, falls over 4.
TRIANGLE_UM = np.array([0.0, 5.0, 10.0, 7.5, 5.0, 2.5, 0.0, 0.0, 0.0, 0.0])
# sum |e| = 30 -> mean 3.0; sum e^2 = 25 + 100 + 56.25 + 25 + 6.25 = 212.5 -> RMS sqrt(21.25)
TRIANGLE_MEAN_UM = 3.0
TRIANGLE_RMS_UM = math.sqrt(21.25)


def make_record(n, e_x_m=None, e_y_m=None, reversals=()):
    """Record with a smooth command and feedback = command - e (so tracking error = e)."""
    rec = ServoRecord.empty(n, TS_S)
    t = rec.time_s
    for axis, e in (('x', e_x_m), ('y', e_y_m)):
        cmd = 0.01 * np.sin(2 * np.pi * 0.5 * t + (0.0 if axis == 'x' else 1.0))
        rec.columns[f'{axis}.position_command_m'] = cmd
        rec.columns[f'{axis}.position_feedback_m'] = cmd - (np.zeros(n) if e is None else e)
    rec.reversals = list(reversals)
    return rec


def rev(axis, index, direction=+1, acc=0.1):
    return Reversal(axis, index, index * TS_S, direction, acc)


# ------------------------------------------------------------------ window and J functions

def test_monitoring_samples_rounds_half_up():
    assert monitoring_samples(0.2, 1e-3) == 200
    assert monitoring_samples(0.0105, 1e-3) == 11
    assert monitoring_samples(0.0104, 1e-3) == 10
    with pytest.raises(ValueError):
        monitoring_samples(0.0004, 1e-3)


def test_triangle_window_known_values():
    e = TRIANGLE_UM * UM
    contour = np.zeros_like(e)
    contour[3] = -4.0 * UM                    # peak contour error is of the magnitude
    w = window_indicators(e, contour)
    assert w['tracking_error_abs_peak_um'] == pytest.approx(10.0, abs=1e-12)
    assert w['tracking_error_abs_mean_um'] == pytest.approx(TRIANGLE_MEAN_UM, abs=1e-12)
    assert w['tracking_error_rms_um'] == pytest.approx(TRIANGLE_RMS_UM, abs=1e-12)
    assert w['J_um'] == w['tracking_error_rms_um']
    assert w['JD_um'] == pytest.approx(13.0, abs=1e-12)
    assert w['contour_error_peak_um'] == pytest.approx(4.0, abs=1e-12)
    assert evaluation_function_J_m(e) == pytest.approx(TRIANGLE_RMS_UM * UM, rel=1e-14)
    assert duration_learning_evaluation_JD_m(-e) == pytest.approx(13.0 * UM, rel=1e-14)
    assert transition_time_s(e, TS_S) == pytest.approx(2 * TS_S)
    assert decay_time_s(e, TS_S) == pytest.approx(5 * TS_S)          # 2.5 > 1.0 um
    assert decay_time_s(e, TS_S, fraction=0.3) == pytest.approx(4 * TS_S)  # 5.0 > 3.0 um
    assert decay_time_s(np.zeros(5), TS_S) == 0.0
    assert math.isnan(window_indicators(e)['contour_error_peak_um'])


def test_JD_punishes_a_long_tail_that_J_peak_alone_misses():
    short = np.array([10.0, 2.0, 0.0, 0.0, 0.0, 0.0]) * UM
    tail = np.array([10.0, 2.0, -2.0, -2.0, -2.0, -2.0]) * UM   # over-driven pulse
    assert np.max(np.abs(short)) == np.max(np.abs(tail))
    assert duration_learning_evaluation_JD_m(tail) > duration_learning_evaluation_JD_m(short)


def test_empty_window_is_rejected():
    with pytest.raises(ValueError):
        evaluation_function_J_m([])


# ------------------------------------------------------------------ records and pooling

def test_axis_triangle_after_reversal_ignores_errors_outside_window():
    n, i0 = 100, 40
    e = np.full(n, 50.0 * UM)                 # large error outside the monitoring window
    e[i0:i0 + 10] = TRIANGLE_UM * UM
    rec = make_record(n, e_x_m=e, reversals=[rev('x', i0, -1, 0.25)])
    res = axis_indicators(rec, 'x', 10 * TS_S)
    assert res['reversal_count'] == 1
    assert res['tracking_error_abs_peak_um'] == pytest.approx(10.0, abs=1e-9)
    assert res['tracking_error_rms_um'] == pytest.approx(TRIANGLE_RMS_UM, abs=1e-9)
    assert res['tracking_error_abs_mean_um'] == pytest.approx(TRIANGLE_MEAN_UM, abs=1e-9)
    assert res['J_um'] == pytest.approx(TRIANGLE_RMS_UM, abs=1e-9)
    assert math.isnan(res['contour_error_peak_um'])
    row = res['per_reversal'][0]
    assert row['time_s'] == pytest.approx(i0 * TS_S)
    assert row['direction'] == -1
    assert row['reverse_acceleration_m_s2'] == 0.25
    assert row['window_samples'] == 10
    assert row['transition_time_s'] == pytest.approx(2 * TS_S)
    assert row['decay_time_s'] == pytest.approx(5 * TS_S)
    assert row['JD_um'] == pytest.approx(13.0, abs=1e-9)


def test_pooling_over_two_reversals():
    n = 200
    e = np.zeros(n)
    e[20:30] = TRIANGLE_UM * UM
    e[120:130] = 2.0 * TRIANGLE_UM * UM       # second reversal: twice the triangle
    contour = np.zeros(n)
    contour[22], contour[125] = 3.0 * UM, -7.0 * UM
    rec = make_record(n, e_x_m=e, reversals=[rev('x', 20), rev('x', 120, -1)])
    res = axis_indicators(rec, 'x', 10 * TS_S, contour)
    # sums: |e| 30 + 60 over 20 samples; e^2 212.5 + 850 over 20 samples
    assert res['tracking_error_abs_peak_um'] == pytest.approx(20.0, abs=1e-9)
    assert res['tracking_error_abs_mean_um'] == pytest.approx(90.0 / 20.0, abs=1e-9)
    assert res['tracking_error_rms_um'] == pytest.approx(math.sqrt(1062.5 / 20.0), abs=1e-9)
    assert res['J_um'] == res['tracking_error_rms_um']
    assert res['contour_error_peak_um'] == pytest.approx(7.0, abs=1e-9)
    per = res['per_reversal']
    assert [r['contour_error_peak_um'] for r in per] == pytest.approx([3.0, 7.0], abs=1e-9)
    assert [r['tracking_error_abs_peak_um'] for r in per] == pytest.approx([10.0, 20.0])
    assert per[1]['tracking_error_rms_um'] == pytest.approx(2.0 * TRIANGLE_RMS_UM, abs=1e-9)


def test_window_clipped_at_record_end():
    n = 50
    e = np.zeros(n)
    e[46:] = np.array([1.0, 4.0, 2.0, 2.0]) * UM
    rec = make_record(n, e_x_m=e, reversals=[rev('x', 46)])
    (r, sl), = reversal_windows(rec, 'x', 10 * TS_S)
    assert (sl.start, sl.stop) == (46, 50)
    res = axis_indicators(rec, 'x', 10 * TS_S)
    row = res['per_reversal'][0]
    assert row['window_samples'] == 4
    assert row['tracking_error_abs_mean_um'] == pytest.approx(9.0 / 4.0, abs=1e-9)
    assert row['tracking_error_rms_um'] == pytest.approx(math.sqrt(25.0 / 4.0), abs=1e-9)
    assert row['transition_time_s'] == pytest.approx(TS_S)


def test_reversal_outside_record_is_rejected():
    rec = make_record(10, reversals=[rev('x', 10)])
    with pytest.raises(ValueError):
        reversal_windows(rec, 'x', 5 * TS_S)


def test_axis_without_reversals_gives_nan_and_zero_count():
    rec = make_record(100, reversals=[rev('x', 10)])
    res = axis_indicators(rec, 'y', 10 * TS_S)
    assert res['reversal_count'] == 0 and res['per_reversal'] == []
    for key in INDICATOR_KEYS + ('J_um', 'JD_um'):
        assert math.isnan(res[key])
    flat = motion_indicators(rec, 10 * TS_S, contour=None)
    assert flat['y_reversal_count'] == 0 and math.isnan(flat['J_y_um'])
    assert flat['x_reversal_count'] == 1


# ------------------------------------------------------------------ contour error

def test_circle_contour_equals_radial_bump():
    theta = np.linspace(0.0, 2 * np.pi, 1000)
    bump = 3.0 * UM * np.exp(-((theta - 1.0) / 0.05) ** 2)
    center, radius = (0.012, -0.007), 0.025
    x = center[0] + (radius + bump) * np.cos(theta)
    y = center[1] + (radius + bump) * np.sin(theta)
    np.testing.assert_allclose(contour_error_circle_m(x, y, center, radius), bump, atol=1e-15)


def _circle_traces(n, direction):
    """Fine CCW/CW reference circle and an actual trace lagging by a fraction of a step."""
    center, radius = (0.003, -0.002), 0.025
    k = np.arange(n)
    theta_ref = direction * 2 * np.pi * k / (n - 1)
    theta_act = theta_ref - direction * 0.37 * (2 * np.pi / (n - 1))  # between vertices
    radial = 4.0 * UM * np.sin(3 * theta_act) + 1.5 * UM
    xr = center[0] + radius * np.cos(theta_ref)
    yr = center[1] + radius * np.sin(theta_ref)
    xa = center[0] + (radius + radial) * np.cos(theta_act)
    ya = center[1] + (radius + radial) * np.sin(theta_act)
    return center, radius, xr, yr, xa, ya, radial


def test_path_contour_equals_radial_error_on_ccw_circle():
    center, radius, xr, yr, xa, ya, radial = _circle_traces(20001, +1)
    path = contour_error_path_m(xr, yr, xa, ya)
    # skip the first sample: it lags behind the start of the polyline (nearest is the end)
    np.testing.assert_allclose(path[1:], radial[1:], atol=1e-9)
    np.testing.assert_allclose(contour_error_circle_m(xa, ya, center, radius), radial,
                               atol=1e-15)


def test_path_contour_on_cw_circle_is_minus_radial_error():
    _, _, xr, yr, xa, ya, radial = _circle_traces(20001, -1)
    path = contour_error_path_m(xr, yr, xa, ya)
    np.testing.assert_allclose(path[1:], -radial[1:], atol=1e-9)


def test_path_contour_sign_right_of_travel_positive():
    n = 101
    s = np.linspace(0.0, 0.01, n)
    zero = np.zeros(n)
    off = np.full(n, 2.0 * UM)
    # travelling +x: left is +y, so y = +2 um gives -2 um
    np.testing.assert_allclose(contour_error_path_m(s, zero, s, off), -off, atol=1e-15)
    np.testing.assert_allclose(contour_error_path_m(s, zero, s, -off), off, atol=1e-15)
    # travelling -x: right is +y
    np.testing.assert_allclose(contour_error_path_m(-s, zero, -s, off), off, atol=1e-15)


def test_path_contour_vertex_side_from_bisector():
    # Left-turning corner (+x then +y); the actual point sits outside the corner diagonally.
    xr = np.array([0.0, 1.0, 1.0]) * 1e-3
    yr = np.array([0.0, 0.0, 1.0]) * 1e-3
    xa = np.array([0.5e-3, 1e-3 + 1 * UM, 1e-3])
    ya = np.array([0.0, -1 * UM, 0.5e-3])
    c = contour_error_path_m(xr, yr, xa, ya)
    assert c[1] == pytest.approx(math.sqrt(2.0) * UM, rel=1e-9)   # outside = right
    assert c[0] == pytest.approx(0.0, abs=1e-18)


def test_path_contour_window_cannot_jump_to_other_leg():
    # Hairpin: out along y = 0, back along y = 100 um. The actual trace of the first leg
    # deviates 60 um towards the return leg, which is then only 40 um away.
    n_leg = 400
    s = np.linspace(0.0, 0.004, n_leg)
    xr = np.concatenate([s, s[::-1]])
    yr = np.concatenate([np.zeros(n_leg), np.full(n_leg, 100 * UM)])
    xa = xr.copy()
    ya = yr.copy()
    ya[:n_leg] = 60 * UM
    c = contour_error_path_m(xr, yr, xa, ya, window_samples=50)
    np.testing.assert_allclose(c[60:n_leg - 60], -60 * UM, atol=1e-15)
    # an unlimited window finds the wrong (closer) leg: the reason for the window
    c_all = contour_error_path_m(xr, yr, xa, ya, window_samples=2 * n_leg)
    np.testing.assert_allclose(np.abs(c_all[60:n_leg - 60]), 40 * UM, atol=1e-15)


def test_path_contour_standstill_segments():
    # Reference dwells (repeated points) between moves: moving segments inside the window
    # still give the distance; a window of pure standstill gives NaN.
    xr = np.concatenate([np.linspace(0, 1e-3, 50), np.full(300, 1e-3),
                         np.linspace(1e-3, 2e-3, 50)])
    yr = np.zeros_like(xr)
    ya = np.full_like(xr, -1 * UM)
    c = contour_error_path_m(xr, yr, xr, ya, window_samples=20)
    np.testing.assert_allclose(c[:60], 1 * UM, atol=1e-15)
    assert np.all(np.isnan(c[100:300]))
    np.testing.assert_allclose(c[345:], 1 * UM, atol=1e-15)


def _path_contour_brute_m(xr, yr, xa, ya, w):
    """Every segment of every window measured: the reference the search must equal exactly."""
    ref, act = np.column_stack([xr, yr]), np.column_stack([xa, ya])
    n = len(ref)
    d = ref[1:] - ref[:-1]
    l2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    length = np.sqrt(l2)
    unit = np.where(length[:, None] > 0.0, d / np.where(length > 0.0, length, 1.0)[:, None], 0.0)
    padded = np.vstack([np.zeros((1, 2)), unit, np.zeros((1, 2))])
    vertex_tangent = padded[:-1] + padded[1:]
    out = np.full(n, np.nan)
    for k in range(n):
        j = np.arange(max(0, min(k - w, n - 2)), min(k + w, n - 2) + 1)
        pa = act[k] - ref[j]
        valid = l2[j] > 0.0
        t = np.clip((pa[:, 0] * d[j, 0] + pa[:, 1] * d[j, 1]) / np.where(valid, l2[j], 1.0),
                    0.0, 1.0)
        diff = act[k] - (ref[j] + t[:, None] * d[j])
        dist2 = np.where(valid, diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1], np.inf)
        b = int(np.argmin(dist2))   # the lowest segment on a tie
        if not np.isfinite(dist2[b]):
            continue
        tangent = d[j[b]]
        if t[b] <= 0.0 or t[b] >= 1.0:
            vt = vertex_tangent[j[b] + 1 if t[b] >= 1.0 else j[b]]
            if math.hypot(vt[0], vt[1]) > 1e-12:
                tangent = vt
        cross = tangent[0] * diff[b, 1] - tangent[1] * diff[b, 0]
        dist = math.sqrt(dist2[b])
        out[k] = -dist if cross > 0.0 else dist
    return out


@pytest.mark.parametrize('case', range(12))
def test_path_contour_search_equals_measuring_every_segment(case):
    # Bit for bit: rough random paths (long segments, so many candidates), repeated points and
    # ties (rounded), NaN samples, standstill, windows from 0 to beyond the path.
    rng = np.random.default_rng(case)
    n = int(rng.integers(2, 400))
    step = rng.normal(size=(n, 2)) * (rng.random((n, 1)) < 0.7) * 1e-4
    ref = np.cumsum(step, axis=0)
    if case % 3 == 0:
        ref = np.round(ref, 4)
    if case == 5:
        ref[:] = 0.0
    act = ref + rng.normal(size=(n, 2)) * 1e-5 * (case % 4)
    if case % 4 == 1:
        act[rng.integers(0, n, 3)] = np.nan
    w = [0, 3, 16, 17, 40, 200, 1000][case % 7]
    expected = _path_contour_brute_m(ref[:, 0], ref[:, 1], act[:, 0], act[:, 1], w)
    got = contour_error_path_m(ref[:, 0], ref[:, 1], act[:, 0], act[:, 1], w)
    np.testing.assert_array_equal(got, expected)


def test_path_contour_search_equals_measuring_every_segment_on_a_circle():
    _, _, xr, yr, xa, ya, _ = _circle_traces(1501, +1)
    lag = np.roll(np.column_stack([xa, ya]), 3, axis=0)   # the feedback a few samples behind
    expected = _path_contour_brute_m(xr, yr, lag[:, 0], lag[:, 1], 200)
    np.testing.assert_array_equal(contour_error_path_m(xr, yr, lag[:, 0], lag[:, 1], 200),
                                  expected)


# ------------------------------------------------------------------ motion indicators

def _circle_record(bump_um=5.0):
    """CCW circle, radial bumps of known height right after the four quadrant reversals."""
    radius, feed_m_s = 0.025, 1000.0 / 60.0 / 1000.0
    omega = feed_m_s / radius
    n = int(round(2 * np.pi / omega / TS_S)) + 1
    rec = ServoRecord.empty(n, TS_S)
    theta = omega * rec.time_s
    radial = np.zeros(n)
    revs = []
    # dx/dt = -R w sin(theta), dy/dt = R w cos(theta): y reverses at pi/2 (new direction -1)
    # and 3pi/2 (+1), x at pi (+1); x's reversal at 0 / 2pi lies at the record's ends.
    for angle, axis, direction in ((np.pi / 2, 'y', -1), (np.pi, 'x', +1),
                                   (3 * np.pi / 2, 'y', +1)):
        i = int(np.ceil(angle / omega / TS_S))
        revs.append(Reversal(axis, i, i * TS_S, direction, radius * omega ** 2))
        width = 61                            # odd: the sine peak falls on a sample
        radial[i:i + width] += bump_um * UM * np.sin(np.pi * np.arange(width) / (width - 1))
    rec.columns['x.position_command_m'] = radius * np.cos(theta)
    rec.columns['y.position_command_m'] = radius * np.sin(theta)
    rec.columns['x.position_feedback_m'] = (radius + radial) * np.cos(theta)
    rec.columns['y.position_feedback_m'] = (radius + radial) * np.sin(theta)
    rec.reversals = sorted(revs, key=lambda r: r.index)
    return rec, radius


def test_motion_indicators_circle_keys_and_bump():
    rec, radius = _circle_record(5.0)
    out = motion_indicators(rec, 0.1, contour='circle', center_m=(0.0, 0.0), radius_m=radius)
    names = [f'{a}_{k}' for a in 'xy' for k in INDICATOR_KEYS] + ['J_x_um', 'J_y_um']
    for name in names:
        assert isinstance(out[name], float) and math.isfinite(out[name])
    assert out['x_reversal_count'] == 1 and out['y_reversal_count'] == 2
    assert len(out['x_per_reversal']) == 1 and len(out['y_per_reversal']) == 2
    assert [r['direction'] for r in out['y_per_reversal']] == [-1, +1]
    assert out['x_contour_error_peak_um'] == pytest.approx(5.0, abs=1e-9)
    assert out['y_contour_error_peak_um'] == pytest.approx(5.0, abs=1e-9)
    # at an X reversal the X direction is radial, so |e_x| peaks close to the bump too
    assert out['x_tracking_error_abs_peak_um'] == pytest.approx(5.0, abs=0.05)
    assert out['J_x_um'] == out['x_tracking_error_rms_um']
    path = motion_indicators(rec, 0.1, contour='path')
    assert path['x_contour_error_peak_um'] == pytest.approx(out['x_contour_error_peak_um'],
                                                            abs=2e-3)


def test_motion_indicators_single_axis_contour_is_other_axis_deviation():
    n = 300
    e_x = np.zeros(n)
    e_x[100:110] = TRIANGLE_UM * UM
    e_y = np.zeros(n)
    e_y[103] = -0.7 * UM                      # small deviation perpendicular to the move
    rec = make_record(n, e_x_m=e_x, e_y_m=e_y, reversals=[rev('x', 100)])
    out = motion_indicators(rec, 10 * TS_S, contour=None)
    assert out['x_contour_error_peak_um'] == pytest.approx(0.7, abs=1e-9)
    assert out['x_tracking_error_abs_peak_um'] == pytest.approx(10.0, abs=1e-9)
    with pytest.raises(ValueError):
        motion_indicators(rec, 10 * TS_S, contour='circle')
    with pytest.raises(ValueError):
        motion_indicators(rec, 10 * TS_S, contour='ellipse')


# ------------------------------------------------------------------ ISO 230-4

def test_iso230_4_shifted_ellipse_analytic():
    n = 3600                                  # multiple of 4: samples at both semi-axes
    t = 2 * np.pi * np.arange(n) / n
    a_m, b_m, nominal_m = 25.003e-3, 24.998e-3, 25.0e-3
    cx, cy = 0.0123, -0.0345
    x, y = cx + a_m * np.cos(t), cy + b_m * np.sin(t)
    for refine in (True, False):
        res = iso230_4_circular(x, y, nominal_m, refine=refine)
        assert res['center_m'][0] == pytest.approx(cx, abs=1e-9)
        assert res['center_m'][1] == pytest.approx(cy, abs=1e-9)
        assert res['G_um'] == pytest.approx(5.0, abs=1e-6)
        assert res['F_max_um'] == pytest.approx(3.0, abs=1e-6)
        assert res['F_min_um'] == pytest.approx(-2.0, abs=1e-6)
        assert res['sample_count'] == n


def test_iso230_4_two_lobe_radius_recovered():
    n = 2000
    t = 2 * np.pi * np.arange(n) / n
    r0, amp = 25.001e-3, 2.0 * UM
    r = r0 + amp * np.cos(2 * t)
    res = iso230_4_circular(0.05 + r * np.cos(t), 0.02 + r * np.sin(t), 25e-3)
    assert res['radius_lsq_m'] == pytest.approx(r0, abs=1e-12)
    assert res['center_m'] == pytest.approx((0.05, 0.02), abs=1e-12)
    assert res['G_um'] == pytest.approx(4.0, abs=1e-6)
    assert res['F_max_um'] == pytest.approx(3.0, abs=1e-6)
    assert res['F_min_um'] == pytest.approx(-1.0, abs=1e-6)


def test_iso230_4_skip_fraction_drops_startup_transient():
    n = 4000
    t = 2 * np.pi * 1.25 * np.arange(n) / n    # 1.25 revolutions
    r = np.full(n, 25e-3)
    r[:200] += 30 * UM                          # start-up transient
    x, y = r * np.cos(t), r * np.sin(t)
    assert iso230_4_circular(x, y, 25e-3)['G_um'] > 25.0
    res = iso230_4_circular(x, y, 25e-3, skip_fraction=0.1)
    assert res['G_um'] == pytest.approx(0.0, abs=1e-6)
    assert res['sample_count'] == 3600


def test_gauss_newton_beats_kasa_on_partial_noisy_arc():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 0.6 * np.pi, 500)
    r = 25e-3 + 20 * UM * rng.standard_normal(t.size)
    x, y = r * np.cos(t), r * np.sin(t)

    def geometric_ss(center, radius):
        return np.sum((np.hypot(x - center[0], y - center[1]) - radius) ** 2)

    kasa = fit_circle_lsq(x, y, refine=False)
    gn = fit_circle_lsq(x, y, refine=True)
    assert geometric_ss(*gn) <= geometric_ss(*kasa)


def test_iso230_4_noisy_reproducible_with_seed():
    def trace(seed):
        rng = np.random.default_rng(seed)
        t = 2 * np.pi * np.arange(3600) / 3600
        r = 25e-3 + 0.5 * UM * rng.standard_normal(t.size)
        return 0.01 + r * np.cos(t), -0.02 + r * np.sin(t)

    first = iso230_4_circular(*trace(1234), 25e-3)
    second = iso230_4_circular(*trace(1234), 25e-3)
    assert first == second                     # bit-for-bit deterministic
    assert first['center_m'] == pytest.approx((0.01, -0.02), abs=0.1 * UM)
    assert 2.0 < first['G_um'] < 6.0          # about 7 sigma for 3600 samples
    assert first['G_um'] == pytest.approx(first['F_max_um'] - first['F_min_um'], abs=1e-9)


def test_bidirectional_G_about_common_centre():
    n = 1200
    t = 2 * np.pi * np.arange(n) / n
    c = (0.004, 0.006)
    r_ccw, r_cw = 25e-3 + 1.5 * UM, 25e-3 - 2.5 * UM
    ccw = (c[0] + r_ccw * np.cos(t), c[1] + r_ccw * np.sin(t))
    cw = (c[0] + r_cw * np.cos(-t), c[1] + r_cw * np.sin(-t))
    assert iso230_4_circular(*ccw, 25e-3)['G_um'] == pytest.approx(0.0, abs=1e-6)
    assert bidirectional_G_um(ccw, cw) == pytest.approx(4.0, abs=1e-6)


def test_reconstructed_monitoring_time_is_t3_minus_t0():
    # A synthetic record: one X reversal at sample 10, error peaking at 5 um and last above
    # 10 % of the peak (0.5 um) 37 samples after the reversal, then below it.
    from cnc_friction.core.indicators import reconstructed_monitoring_time_s
    from cnc_friction.core.record import AXIS_COLUMNS, Reversal, ServoRecord
    n, ts = 600, 1e-3
    e = np.zeros(n)
    e[10:48] = np.linspace(5e-6, 0.6e-6, 38)
    e[48:60] = 0.4e-6
    cols = {f'{a}.{c}': np.zeros(n) for a in ('x', 'y') for c in AXIS_COLUMNS}
    cols['x.position_command_m'] = e.copy()
    rec = ServoRecord(ts, np.arange(n) * ts, cols, [Reversal('x', 10, 10 * ts, 1, 0.01)])
    assert reconstructed_monitoring_time_s(rec, 'x') == pytest.approx(37 * ts)
    assert math.isnan(reconstructed_monitoring_time_s(rec, 'y'))
