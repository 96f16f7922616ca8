"""Known-answer tests for the motion programs (core/trajectory.py and the modules it imports)."""
import math

from cnc_friction.core import trajectory as tr
from cnc_friction.core.record import AXES
from cnc_friction.core.resampling import from_points
from cnc_friction.core.reversal import find_reversals
import numpy as np
import pytest

TS = 1e-3
R_M = 0.025
PAPER_FEEDS_MM_MIN = (500.0, 1000.0, 2000.0, 3000.0)


# ----------------------------------------------------------------- units, program

def test_unit_helpers_round_trip():
    assert tr.mm_min_to_m_s(3000.0) == pytest.approx(0.05, rel=1e-15)
    assert tr.m_s_to_mm_min(0.05) == pytest.approx(3000.0, rel=1e-15)
    assert tr.m_s_to_mm_min(tr.mm_min_to_m_s(1234.5)) == pytest.approx(1234.5, rel=1e-15)


def _arrays(n=5):
    t = np.arange(n) * TS
    z = np.zeros((n, 2))
    return t, z


def test_program_helpers_and_read_only():
    t, z = _arrays()
    pos = z.copy()
    pos[:, 0] = np.arange(5) * 1e-3
    pos[:, 1] = 0.5
    prog = tr.MotionProgram('p', TS, t, pos, z, z, {'radius_m': 1.0})
    assert len(prog) == 5
    assert prog.duration_s == pytest.approx(4 * TS)
    np.testing.assert_array_equal(prog.start_position_m, [0.0, 0.5])
    ax = prog.axis('x')
    np.testing.assert_array_equal(ax.position_m, pos[:, 0])
    assert prog.axis('y').position_m[0] == 0.5
    with pytest.raises(ValueError):
        prog.axis('z')
    with pytest.raises(ValueError):
        prog.position_m[0, 0] = 1.0   # read-only
    pos[0, 0] = 99.0                  # the program holds its own copy
    assert prog.position_m[0, 0] == 0.0


@pytest.mark.parametrize('change, reason', [
    ({'time_s': np.array([0.0, 1e-3, 1e-3, 3e-3, 4e-3])}, 'strictly increasing'),
    ({'time_s': np.array([0.0, 1e-3, 2.5e-3, 3e-3, 4e-3])}, 'uniform'),
    ({'time_s': np.arange(5) * 2e-3}, 'uniform'),
    ({'time_s': np.zeros((5, 1))}, '1-D'),
    ({'position_m': np.zeros((5, 3))}, 'shape'),
    ({'velocity_m_s': np.zeros(5)}, 'shape'),
    ({'acceleration_m_s2': np.full((5, 2), np.nan)}, 'non-finite'),
    ({'position_m': np.array([[0.0, np.inf]] * 5)}, 'non-finite'),
    ({'sample_period_s': 0.0}, 'sample_period_s'),
    ({'sample_period_s': float('nan')}, 'sample_period_s'),
    ({'metadata': [1]}, 'metadata'),
])
def test_program_validation(change, reason):
    t, z = _arrays()
    kwargs = {'name': 'p', 'sample_period_s': TS, 'time_s': t, 'position_m': z, 'velocity_m_s': z,
              'acceleration_m_s2': z, 'metadata': {}}
    kwargs.update(change)
    with pytest.raises(ValueError, match=reason):
        tr.MotionProgram(**kwargs)


def test_program_needs_two_samples():
    with pytest.raises(ValueError, match='at least 2'):
        tr.MotionProgram('p', TS, np.zeros(1), np.zeros((1, 2)), np.zeros((1, 2)),
                         np.zeros((1, 2)), {})


def test_program_accepts_nanosecond_rounded_grid():
    # JointTrajectory times are integer nanoseconds; 1 ms steps are exact there, but the
    # float conversion differs from k * 1e-3 in the last bits.
    n = 2000
    t = (np.arange(n) * 1_000_000) * 1e-9
    z = np.zeros((n, 2))
    assert tr.MotionProgram('p', TS, t, z, z, z, {}).duration_s == pytest.approx(1.999)


# ----------------------------------------------------------------- circle

def _fd_tolerances(prog):
    """
    Tolerances for central differences of position, derived from Ts.

    Central difference error <= Ts^2/6 max|jerk| (velocity) and Ts^2/12 max|snap|
    (acceleration); jerk and snap bounded from the analytic acceleration's own
    differences, doubled; plus the rounding of the differenced positions.
    """
    ts = prog.sample_period_s
    acc = prog.acceleration_m_s2
    jerk = np.max(np.abs(np.diff(acc, axis=0))) / ts
    snap = np.max(np.abs(np.diff(acc, 2, axis=0))) / ts ** 2
    scale = np.max(np.abs(prog.position_m)) + 1e-300
    eps = np.finfo(float).eps
    tol_v = 2.0 * ts ** 2 / 6.0 * jerk + 4.0 * eps * scale / ts
    tol_a = 2.0 * ts ** 2 / 12.0 * snap + 8.0 * eps * scale / ts ** 2
    return tol_v, tol_a


@pytest.mark.parametrize('feed_mm_min', PAPER_FEEDS_MM_MIN)
def test_circle_position_on_circle(feed_mm_min):
    prog = tr.circle(R_M, tr.mm_min_to_m_s(feed_mm_min), center_m=(0.1, -0.05))
    r = np.hypot(prog.position_m[:, 0] - 0.1, prog.position_m[:, 1] + 0.05)
    assert np.max(np.abs(r - R_M)) < 1e-12
    assert prog.time_s[0] == 0.0 and np.all(prog.time_s == np.arange(len(prog)) * TS)


@pytest.mark.parametrize('feed_mm_min', PAPER_FEEDS_MM_MIN)
@pytest.mark.parametrize('ccw', (True, False))
def test_circle_derivatives_match_finite_differences(feed_mm_min, ccw):
    prog = tr.circle(R_M, tr.mm_min_to_m_s(feed_mm_min), ccw=ccw)
    p, v, a = prog.position_m, prog.velocity_m_s, prog.acceleration_m_s2
    tol_v, tol_a = _fd_tolerances(prog)
    v_fd = (p[2:] - p[:-2]) / (2 * TS)
    a_fd = (p[2:] - 2 * p[1:-1] + p[:-2]) / TS ** 2
    assert np.max(np.abs(v_fd - v[1:-1])) <= tol_v
    assert np.max(np.abs(a_fd - a[1:-1])) <= tol_a
    # The tolerances are meaningful: far below the signals themselves.
    assert tol_v < 1e-2 * np.max(np.abs(v)) and tol_a < 1e-2 * np.max(np.abs(a))


@pytest.mark.parametrize('feed_mm_min', PAPER_FEEDS_MM_MIN)
def test_circle_speed_profile(feed_mm_min):
    feed = tr.mm_min_to_m_s(feed_mm_min)
    prog = tr.circle(R_M, feed)
    m = prog.metadata
    speed = np.hypot(prog.velocity_m_s[:, 0], prog.velocity_m_s[:, 1])
    at_feed = (prog.time_s >= m['feed_start_time_s']) & (prog.time_s < m['feed_end_time_s'])
    assert at_feed.sum() > 0.9 * (m['feed_end_time_s'] - m['feed_start_time_s']) / TS
    np.testing.assert_allclose(speed[at_feed], feed, rtol=1e-12)
    assert np.max(speed) <= feed * (1 + 1e-12)
    # Rest at both ends, through the dwells.
    assert speed[0] == 0.0 and speed[-1] == 0.0
    dwell_n = int(0.1 / TS)
    assert np.all(speed[:dwell_n] == 0.0) and np.all(speed[-dwell_n:] == 0.0)
    # Tangential acceleration bounded by the given peak (plus centripetal at the feed).
    acc = np.hypot(prog.acceleration_m_s2[:, 0], prog.acceleration_m_s2[:, 1])
    assert np.max(acc) <= math.hypot(0.5, feed ** 2 / R_M) * (1 + 1e-12)
    # Jerk-limited: no acceleration step beyond Ts times the jerk bound (tangential
    # A pi / T_ramp, plus the rotation of the acceleration vector 3 v A / R + v^3 / R^2).
    peak, ramp_s = 0.5, 2 * feed / 0.5
    jerk_bound = peak * math.pi / ramp_s + 3 * feed * peak / R_M + feed ** 3 / R_M ** 2
    assert np.max(np.abs(np.diff(prog.acceleration_m_s2, axis=0))) <= jerk_bound * TS


def test_circle_starts_and_ends_at_start_angle():
    prog = tr.circle(R_M, tr.mm_min_to_m_s(1000.0), center_m=(0.01, 0.02))
    expected = [0.01 + R_M * math.cos(-math.pi / 4), 0.02 + R_M * math.sin(-math.pi / 4)]
    np.testing.assert_allclose(prog.position_m[0], expected, atol=1e-15)
    np.testing.assert_allclose(prog.position_m[-1], expected, atol=1e-12)


def test_circle_metadata():
    prog = tr.circle(R_M, tr.mm_min_to_m_s(2000.0))
    m = prog.metadata
    assert m['radius_m'] == R_M
    assert m['feed_mm_min'] == pytest.approx(2000.0)
    assert m['center_m'] == (0.0, 0.0) and m['ccw'] is True
    assert m['start_angle_rad'] == -math.pi / 4
    assert m['reverse_acceleration_m_s2'] == pytest.approx(0.044444444444444446, rel=1e-12)
    assert m['angular_velocity_rad_s'] == pytest.approx(tr.mm_min_to_m_s(2000.0) / R_M)


@pytest.mark.parametrize('feed_mm_min', PAPER_FEEDS_MM_MIN)
@pytest.mark.parametrize('ccw', (True, False))
def test_circle_reversals_at_the_right_angles(feed_mm_min, ccw):
    feed = tr.mm_min_to_m_s(feed_mm_min)
    prog = tr.circle(R_M, feed, ccw=ccw)
    reversals = find_reversals(prog)
    expected = prog.metadata['expected_reversals']
    # X at theta = 0 and pi, Y at pi/2 and 3 pi/2 (cw: visited in the opposite order).
    angles = [0.0, math.pi / 2, math.pi, 3 * math.pi / 2] if ccw else \
             [-math.pi / 2, -math.pi, -3 * math.pi / 2]
    assert [e['angle_rad'] for e in expected][:len(angles)] == pytest.approx(angles)
    assert len(reversals) == len(expected)
    a_expected = feed ** 2 / R_M
    for rev, exp in zip(reversals, expected):
        assert rev.axis == exp['axis'] and rev.direction == exp['direction']
        assert exp['at_feed']   # all reversals in the constant-feed part
        # The detector fires at the first sample after the extreme position: the sample
        # before it is the one nearest the true reversal instant.
        assert abs(prog.time_s[rev.index - 1] - exp['time_s']) <= 0.5 * TS + 1e-12
        assert rev.time_s == prog.time_s[rev.index]
        assert prog.metadata['feed_start_time_s'] < rev.time_s < prog.metadata['feed_end_time_s']
        # Reverse acceleration = R omega^2 = F^2 / R; the second difference is off by
        # less than (omega Ts)^2 relative.
        assert rev.reverse_acceleration_m_s2 == pytest.approx(a_expected, rel=1e-5)
        # The angle at the sample before detection is within half a sample of the target.
        x, y = prog.position_m[rev.index - 1]
        angle = math.atan2(y, x)
        err = (angle - exp['angle_rad'] + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) <= 0.5 * (feed / R_M) * TS + 1e-12


def test_circle_default_reversals_in_constant_feed_for_paper_feeds():
    for feed_mm_min in np.linspace(500.0, 3000.0, 11):
        prog = tr.circle(R_M, tr.mm_min_to_m_s(feed_mm_min))
        exp = prog.metadata['expected_reversals']
        assert [e['axis'] for e in exp] == ['x', 'y', 'x', 'y']
        assert all(e['at_feed'] for e in exp)


def test_circle_refuses_too_short_arc_and_bad_values():
    with pytest.raises(ValueError, match='shorter than the two speed ramps'):
        tr.circle(R_M, 0.05, revolutions=0.01)
    for kwargs in ({'radius_m': 0.0, 'feed_m_s': 0.01}, {'radius_m': R_M, 'feed_m_s': -1.0},
                   {'radius_m': R_M, 'feed_m_s': 0.01, 'dwell_s': -1.0},
                   {'radius_m': R_M, 'feed_m_s': 0.01, 'center_m': (0.0,)},
                   {'radius_m': R_M, 'feed_m_s': 0.01,
                    'tangential_acceleration_m_s2': float('inf')}):
        with pytest.raises(ValueError):
            tr.circle(**kwargs)


# ----------------------------------------------------------------- S-curve

def test_paper_s_curve_values():
    assert tr.PAPER_S_CURVES == {
        'S1': {'acceleration_mm_s2': 10.0, 'velocity_mm_s': 10.0, 'distance_mm': 30.0},
        'S2': {'acceleration_mm_s2': 20.0, 'velocity_mm_s': 20.0, 'distance_mm': 30.0},
        'S3': {'acceleration_mm_s2': 20.0, 'velocity_mm_s': 30.0, 'distance_mm': 50.0},
        'S4': {'acceleration_mm_s2': 30.0, 'velocity_mm_s': 30.0, 'distance_mm': 80.0},
    }
    prog = tr.paper_s_curve('S3')
    assert prog.name == 'S3'
    m = prog.metadata
    assert m['acceleration_m_s2'] == pytest.approx(0.02)
    assert m['velocity_m_s'] == pytest.approx(0.03)
    assert m['distance_m'] == pytest.approx(0.05)
    with pytest.raises(ValueError):
        tr.paper_s_curve('S5')


@pytest.mark.parametrize('name', sorted(tr.PAPER_S_CURVES))
@pytest.mark.parametrize('axis', AXES)
def test_paper_s_curve_kinematics(name, axis):
    p = tr.PAPER_S_CURVES[name]
    a, v, d = (p['acceleration_mm_s2'] * 1e-3, p['velocity_mm_s'] * 1e-3,
               p['distance_mm'] * 1e-3)
    prog = tr.paper_s_curve(name, axis=axis, start_m=(0.01, -0.02))
    j = AXES.index(axis)
    other = 1 - j
    q = prog.position_m[:, j]
    start = (0.01, -0.02)[j]
    # Distance: the sampled maximum misses the apex by at most half a sample.
    assert 0.0 <= d - (np.max(q) - start) <= a * (0.5 * TS) ** 2 / 2 + 1e-15
    assert prog.metadata['distance_m'] == d
    assert q[0] == start and q[-1] == start                          # back to the start
    assert np.max(np.abs(prog.velocity_m_s[:, j])) == pytest.approx(v, rel=1e-12)
    acc = np.abs(prog.acceleration_m_s2[:, j])
    assert np.max(acc) == pytest.approx(a, rel=1e-15)
    assert np.all((acc == 0.0) | (np.abs(acc - a) <= 1e-15 * a))    # trapezoidal: 0 or a
    assert prog.metadata['profile'] == 'trapezoidal'
    # The other axis stands still.
    assert np.all(prog.position_m[:, other] == (0.01, -0.02)[other])
    assert np.all(prog.velocity_m_s[:, other] == 0.0)
    assert np.all(prog.acceleration_m_s2[:, other] == 0.0)
    # One reversal (at +d), with reverse acceleration a.
    revs = find_reversals(prog)
    assert len(revs) == 1 and revs[0].axis == axis and revs[0].direction == -1
    assert revs[0].reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-8)
    t_turn = prog.metadata['turnaround_times_s'][0]
    assert abs(prog.time_s[revs[0].index - 1] - t_turn) <= 0.5 * TS + 1e-9


@pytest.mark.parametrize('cycles', (1, 2, 3))
def test_s_curve_cycles_one_reversal_per_turnaround(cycles):
    prog = tr.s_curve(acceleration_m_s2=0.02, velocity_m_s=0.02, distance_m=0.03, cycles=cycles)
    revs = find_reversals(prog)
    assert len(revs) == 2 * cycles - 1 == len(prog.metadata['turnaround_times_s'])
    assert [r.direction for r in revs] == [(-1) ** (i + 1) for i in range(2 * cycles - 1)]
    for r, t_turn in zip(revs, prog.metadata['turnaround_times_s']):
        assert r.reverse_acceleration_m_s2 == pytest.approx(0.02, rel=1e-8)
        assert abs(prog.time_s[r.index - 1] - t_turn) <= 0.5 * TS + 1e-9
    assert prog.position_m[-1, 0] == 0.0


def test_s_curve_velocity_and_position_consistent():
    prog = tr.paper_s_curve('S4', cycles=2)
    q, dq, ddq = prog.axis('x')
    # Constant acceleration between samples: exact trapezoid-rule relations hold on every
    # interval that does not contain a switch of acceleration.
    same = ddq[1:] == ddq[:-1]
    dq_pred = dq[:-1] + ddq[:-1] * TS
    q_pred = q[:-1] + dq[:-1] * TS + 0.5 * ddq[:-1] * TS ** 2
    assert np.max(np.abs((dq_pred - dq[1:])[same])) < 1e-15
    assert np.max(np.abs((q_pred - q[1:])[same])) < 1e-15
    # Velocity is continuous everywhere (no step larger than a Ts).
    assert np.max(np.abs(np.diff(dq))) <= 0.03 * TS * (1 + 1e-9)


def test_s_curve_triangular_profile():
    a, v, d = 0.02, 0.05, 0.03   # v^2 / a = 0.125 m > d: v is never reached
    prog = tr.s_curve('y', acceleration_m_s2=a, velocity_m_s=v, distance_m=d)
    m = prog.metadata
    assert m['profile'] == 'triangular'
    peak = math.sqrt(a * d)
    assert m['peak_velocity_m_s'] == pytest.approx(peak)
    q, dq, ddq = prog.axis('y')
    assert 0.0 <= peak - np.max(np.abs(dq)) <= a * 0.5 * TS * (1 + 1e-9)
    assert 0.0 <= d - np.max(q) <= a * (0.5 * TS) ** 2 / 2 + 1e-15
    # No cruise: the acceleration is never 0 while moving.
    moving = (prog.time_s > 0.1) & (prog.time_s < m['motion_end_time_s'])
    assert np.all(np.abs(ddq[moving]) == a)
    revs = find_reversals(prog)
    assert len(revs) == 1 and revs[0].reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-8)


def test_s_curve_negative_distance_and_dwell():
    prog = tr.s_curve(acceleration_m_s2=0.01, velocity_m_s=0.01, distance_m=-0.02,
                      dwell_s=0.05)
    q = prog.axis('x').position_m
    assert np.min(q) == pytest.approx(-0.02, abs=1e-15)
    revs = find_reversals(prog)
    assert len(revs) == 1 and revs[0].direction == +1
    # After the dwell the estimate reads the new motion (not half of it).
    assert revs[0].reverse_acceleration_m_s2 == pytest.approx(0.01, rel=1e-6)
    # The dwell holds the turnaround position exactly.
    assert np.sum(q == np.min(q)) >= 50


def test_s_curve_refusals():
    base = {'acceleration_m_s2': 0.01, 'velocity_m_s': 0.01, 'distance_m': 0.03}
    for change in ({'distance_m': 0.0}, {'acceleration_m_s2': 0.0}, {'cycles': 0},
                   {'cycles': 1.5}, {'dwell_s': -0.1}, {'velocity_m_s': float('nan')}):
        with pytest.raises(ValueError):
            tr.s_curve(**dict(base, **change))
    with pytest.raises(ValueError):
        tr.s_curve('z', **base)


# ----------------------------------------------------------------- sinusoid

@pytest.mark.parametrize('a', (0.00278, 0.0111, 0.0444, 0.1))
@pytest.mark.parametrize('direction', (1, -1))
def test_sinusoid_learning_motion(a, direction):
    prog = tr.sinusoid(a, half_period_s=0.6, start_m=(0.002, -0.003), direction=direction)
    m = prog.metadata
    amp = a * 0.6 ** 2 / math.pi ** 2
    assert m['amplitude_m'] == pytest.approx(amp)
    p, v, acc = prog.position_m, prog.velocity_m_s, prog.acceleration_m_s2
    # Starts and ends at rest at the start position.
    np.testing.assert_array_equal(p[0], [0.002, -0.003])
    np.testing.assert_allclose(p[-1], [0.002, -0.003], atol=1e-18)
    assert np.all(v[0] == 0.0) and np.all(v[-1] == 0.0)
    # Excursion 2 A in the given direction.
    assert np.max(direction * (p[:, 0] - 0.002)) == pytest.approx(2 * amp, rel=1e-5)
    revs = find_reversals(prog)
    assert [r.axis for r in revs] == ['x', 'y']
    for r in revs:
        assert r.direction == -direction
        assert abs(prog.time_s[r.index - 1] - m['reversal_time_s']) <= 0.5 * TS + 1e-12
        assert r.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-4)   # brief: 1 %
        # The analytic acceleration at the reversal is exactly a in magnitude.
    k = int(round(m['reversal_time_s'] / TS))
    np.testing.assert_allclose(np.abs(acc[k]), a, rtol=1e-12)
    tol_v, tol_a = _fd_tolerances(prog)
    moving = slice(int(0.1 / TS) + 1, int(1.3 / TS) - 1)
    v_fd = (p[2:] - p[:-2]) / (2 * TS)
    assert np.max(np.abs(v_fd - v[1:-1])[moving]) <= tol_v


def test_sinusoid_single_axis():
    prog = tr.sinusoid(0.01, axes=('y',))
    assert np.all(prog.position_m[:, 0] == 0.0) and np.all(prog.velocity_m_s[:, 0] == 0.0)
    revs = find_reversals(prog)
    assert len(revs) == 1 and revs[0].axis == 'y'


def test_sinusoid_refusals():
    for kwargs in ({'reverse_acceleration_m_s2': 0.0}, {'reverse_acceleration_m_s2': 0.01,
                   'axes': ('z',)}, {'reverse_acceleration_m_s2': 0.01, 'axes': ()},
                   {'reverse_acceleration_m_s2': 0.01, 'direction': 0},
                   {'reverse_acceleration_m_s2': 0.01, 'half_period_s': -1}):
        with pytest.raises(ValueError):
            tr.sinusoid(**kwargs)


# ----------------------------------------------------------------- from_points

def test_from_points_exact_on_servo_grid():
    src = tr.circle(R_M, tr.mm_min_to_m_s(1000.0))
    out = from_points(src.time_s, src.position_m, src.velocity_m_s, src.acceleration_m_s2)
    for name in ('time_s', 'position_m', 'velocity_m_s', 'acceleration_m_s2'):
        assert getattr(out, name).tobytes() == getattr(src, name).tobytes(), name
    # Lists (as unpacked from a message) work the same.
    out2 = from_points(src.time_s.tolist(), src.position_m.tolist(),
                       src.velocity_m_s.tolist(), src.acceleration_m_s2.tolist())
    assert out2.position_m.tobytes() == src.position_m.tobytes()


def test_from_points_positions_only_on_grid_central_differences():
    src = tr.circle(R_M, tr.mm_min_to_m_s(2000.0))
    out = from_points(src.time_s, src.position_m)
    assert out.position_m.tobytes() == src.position_m.tobytes()
    p = src.position_m
    np.testing.assert_array_equal(out.velocity_m_s[1:-1], (p[2:] - p[:-2]) / (2 * TS))
    np.testing.assert_array_equal(out.acceleration_m_s2[1:-1],
                                  (p[2:] - 2 * p[1:-1] + p[:-2]) / TS ** 2)
    tol_v, tol_a = _fd_tolerances(src)
    assert np.max(np.abs(out.velocity_m_s - src.velocity_m_s)) <= 10 * tol_v
    assert out.metadata['interpolation'] == 'servo_grid'


def test_from_points_nanosecond_times_on_grid_are_exact():
    src = tr.sinusoid(0.02)
    t_ns = np.arange(len(src)) * 1_000_000
    out = from_points(t_ns * 1e-9, src.position_m, src.velocity_m_s, src.acceleration_m_s2)
    assert out.position_m.tobytes() == src.position_m.tobytes()
    assert out.velocity_m_s.tobytes() == src.velocity_m_s.tobytes()


def _poly(coeffs, t):
    p = np.polynomial.polynomial
    c = np.asarray(coeffs, dtype=float)
    return p.polyval(t, c), p.polyval(t, p.polyder(c)), p.polyval(t, p.polyder(c, 2))


def test_from_points_quintic_hermite_exact_on_a_quintic():
    cx = [0.01, -0.02, 0.3, -0.5, 0.4, -0.1]
    cy = [-0.02, 0.05, -0.1, 0.2, 0.1, -0.3]
    t_pts = np.array([0.0, 0.1373, 0.4, 0.7777, 1.0005])
    px, vx, ax = _poly(cx, t_pts)
    py, vy, ay = _poly(cy, t_pts)
    out = from_points(t_pts, np.column_stack((px, py)), np.column_stack((vx, vy)),
                      np.column_stack((ax, ay)))
    assert out.metadata['interpolation'] == 'quintic_hermite'
    assert out.time_s[-1] >= t_pts[-1] and out.time_s[-1] - t_pts[-1] < TS
    inside = out.time_s <= t_pts[-1]
    t = out.time_s[inside]
    for j, c in enumerate((cx, cy)):
        p, v, a = _poly(c, t)
        np.testing.assert_allclose(out.position_m[inside, j], p, rtol=0, atol=1e-13)
        np.testing.assert_allclose(out.velocity_m_s[inside, j], v, rtol=0, atol=1e-11)
        np.testing.assert_allclose(out.acceleration_m_s2[inside, j], a, rtol=0, atol=1e-9)


def test_from_points_cubic_hermite_exact_on_a_cubic():
    c = [0.003, 0.01, -0.04, 0.02]
    t_pts = np.array([0.0, 0.25, 0.3101, 0.9])
    p, v, _ = _poly(c, t_pts)
    out = from_points(t_pts, np.column_stack((p, -p)), np.column_stack((v, -v)))
    assert out.metadata['interpolation'] == 'cubic_hermite'
    inside = out.time_s <= t_pts[-1]
    pe, ve, ae = _poly(c, out.time_s[inside])
    np.testing.assert_allclose(out.position_m[inside, 0], pe, atol=1e-15)
    np.testing.assert_allclose(out.position_m[inside, 1], -pe, atol=1e-15)
    np.testing.assert_allclose(out.velocity_m_s[inside, 0], ve, atol=1e-14)
    np.testing.assert_allclose(out.acceleration_m_s2[inside, 0], ae, atol=1e-12)


def test_from_points_spline_through_sparse_points():
    t_pts = np.arange(0, 11) * 0.01          # every 10th servo sample
    pos = np.column_stack((np.sin(t_pts * 20) * 1e-3, t_pts ** 2))
    out = from_points(t_pts, pos)
    assert out.metadata['interpolation'] == 'cubic_spline'
    assert len(out) == 101
    # Samples on the points take the points' positions exactly.
    np.testing.assert_array_equal(out.position_m[::10], pos)
    # Starts and ends at rest (clamped spline), C2: acceleration has no jumps.
    np.testing.assert_allclose(out.velocity_m_s[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(out.velocity_m_s[-1], 0.0, atol=1e-15)
    # C2: the acceleration is linear within each interval and continuous at the points
    # (the value on a point equals the left interval's linear extrapolation).
    acc = out.acceleration_m_s2
    for i in range(1, 10):
        k = 10 * i
        slope_left = acc[k - 1] - acc[k - 2]
        np.testing.assert_allclose(acc[k], acc[k - 1] + slope_left, rtol=0, atol=1e-9)


def test_from_points_two_points():
    out = from_points([0.0, 0.0105], [[0.0, 0.0], [1e-3, -1e-3]])
    assert len(out) == 12 and out.time_s[-1] == pytest.approx(0.011)
    np.testing.assert_array_equal(out.position_m[-1], [1e-3, -1e-3])   # held past the end


@pytest.mark.parametrize('args, reason', [
    (([], np.zeros((0, 2))), 'no points'),
    (([0.0], [[0.0, 0.0]]), 'at least 2'),
    (([0.0, 0.1, 0.2], np.zeros((2, 2))), 'shape'),
    (([0.0, 0.1], np.zeros((2, 3))), 'shape'),
    (([0.0, 0.1], np.zeros((2, 2)), np.zeros((3, 2))), 'shape'),
    (([0.0, 0.1], [[0.0, np.nan], [0.0, 0.0]]), 'non-finite'),
    (([0.0, float('inf')], np.zeros((2, 2))), 'non-finite'),
    (([0.0, 0.2, 0.1], np.zeros((3, 2))), 'strictly increasing'),
    (([0.0, 0.1, 0.1], np.zeros((3, 2))), 'strictly increasing'),
    (([0.001, 0.1], np.zeros((2, 2))), 'time 0'),
    (([0.0, 0.1], np.zeros((2, 2)), None, np.zeros((2, 2))), 'without velocities'),
])
def test_from_points_refusals(args, reason):
    with pytest.raises(ValueError, match=reason):
        from_points(*args)


def test_generators_are_deterministic():
    a = tr.circle(R_M, 0.02)
    b = tr.circle(R_M, 0.02)
    assert a.position_m.tobytes() == b.position_m.tobytes()
    assert a.acceleration_m_s2.tobytes() == b.acceleration_m_s2.tobytes()
