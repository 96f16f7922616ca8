"""GRNN as the optimal pulse amplitude function: known answers, properties, refusals."""
from __future__ import annotations

import json
import math

from cnc_friction.core.grnn import GRNN, SMOOTHING_BOUNDS, TWO_POINT_SMOOTHING
from generated_cases import examples
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest


def smooth_amplitude_m_s(accelerations_m_s2):
    """Return a smooth 'true' optimal pulse amplitude function for the LOO tests."""
    return 0.002 + 0.001 * np.log10(accelerations_m_s2)


def noisy_samples(seed, n_points=40, noise_m_s=1e-4):
    accelerations_m_s2 = np.logspace(-2.0, 0.0, n_points)
    rng = np.random.default_rng(seed)
    amplitudes_m_s = smooth_amplitude_m_s(accelerations_m_s2) + rng.normal(0.0, noise_m_s,
                                                                           n_points)
    return accelerations_m_s2, amplitudes_m_s


def sigmoid(z):
    return 1.0 / (1.0 + math.exp(-z))


# -- the equation itself --------------------------------------------------------------------

def test_reproduces_training_points_at_small_smoothing():
    accelerations_m_s2 = np.array([0.003, 0.008, 0.02, 0.05, 0.11, 0.3])
    amplitudes_m_s = np.array([0.0011, 0.0016, 0.0013, 0.0021, 0.0024, 0.0022])
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=1e-3)
    for a, y in zip(accelerations_m_s2, amplitudes_m_s):
        assert abs(grnn(float(a)) - y) <= 1e-9 * abs(y)
    np.testing.assert_allclose(grnn(accelerations_m_s2), amplitudes_m_s, rtol=1e-9, atol=0)


def test_two_points_follow_the_closed_form_logistic_blend():
    # Points at u = 0 and 1: y(u) = y1 + (y2 - y1) * sigmoid((2u - 1) / (2 s^2)).
    s = 0.3
    y1, y2 = 0.001, 0.003
    grnn = GRNN([0.01, 1.0], [y1, y2], smoothing=s)
    for a in (0.003, 0.01, 0.02, 0.1, 0.5, 1.0, 4.0):
        u = (math.log10(a) + 2.0) / 2.0
        expected = y1 + (y2 - y1) * sigmoid((2.0 * u - 1.0) / (2.0 * s * s))
        assert grnn(a) == pytest.approx(expected, rel=1e-12)
    # The geometric mean of the two accelerations is the midpoint on the log scale.
    assert grnn(0.1) == pytest.approx(0.5 * (y1 + y2), rel=1e-14)


def test_three_points_hand_computed():
    s = 0.5
    grnn = GRNN([1.0, 2.0, 5.0], [1.0, 3.0, 2.0], smoothing=s, input_scale='linear')
    # Query a = 3 -> u = 0.5; training u = 0, 0.25, 1.
    w = [math.exp(-(0.5 - ui) ** 2 / (2 * s * s)) for ui in (0.0, 0.25, 1.0)]
    expected = (w[0] * 1.0 + w[1] * 3.0 + w[2] * 2.0) / sum(w)
    assert grnn(3.0) == pytest.approx(expected, rel=1e-14)


def test_single_point_is_constant():
    grnn = GRNN([0.05], [0.0012])
    queries_m_s2 = [1e-9, 0.01, 0.05, 3.0, 1e9, 0.0, math.inf]
    for a in queries_m_s2:
        assert grnn(a) == 0.0012
    np.testing.assert_array_equal(grnn(np.array(queries_m_s2)), 0.0012)
    assert GRNN([0.05], [0.0012], smoothing=1e-3)(7.0) == 0.0012


def test_duplicate_accelerations_average():
    grnn = GRNN([0.01, 0.01, 0.1, 1.0], [0.001, 0.003, 0.005, 0.004], smoothing=1e-3)
    assert grnn(0.01) == pytest.approx(0.002, rel=1e-12)
    assert grnn(1e-9) == pytest.approx(0.002, rel=1e-12)  # far-away limit averages too
    assert len(grnn) == 4


def test_all_duplicates_is_the_mean():
    grnn = GRNN([0.02, 0.02, 0.02], [0.001, 0.002, 0.006])
    assert grnn(0.5) == pytest.approx(0.003, rel=1e-14)
    assert grnn.smoothing == TWO_POINT_SMOOTHING


def test_scalar_and_array_paths_agree():
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=3)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s)
    queries_m_s2 = np.logspace(-4, 2, 997)
    scalar = np.array([grnn(float(a)) for a in queries_m_s2])
    np.testing.assert_allclose(grnn(queries_m_s2), scalar, rtol=1e-12, atol=1e-18)
    # Shapes are kept; 0-d inputs and numpy scalars take the float path.
    assert grnn(queries_m_s2.reshape(997, 1)).shape == (997, 1)
    assert isinstance(grnn(np.float32(0.05)), float)
    assert isinstance(grnn(np.array(0.05)), float)
    assert isinstance(grnn(1), float)
    assert grnn([0.05, 0.1]).shape == (2,)


def test_far_away_queries_return_the_nearest_point_and_never_nan():
    accelerations_m_s2 = np.array([0.01, 0.03, 0.1, 0.4])
    amplitudes_m_s = np.array([0.0010, 0.0018, 0.0023, 0.0027])
    # "Far" is relative to the smoothing: only the small ones reach the limit at 1e-12 m/s^2.
    for smoothing, extra_left in ((1e-3, [1e-12, 1e-30]), (0.05, [1e-12, 1e-30]),
                                  (0.3, [1e-30]), (1.0, []), (None, [])):
        grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=smoothing)
        left = extra_left + [1e-300, 5e-324, 0.0, -5.0, -math.inf]
        right = [1e300, 1.7e308, math.inf]
        for a in left:
            assert grnn(a) == pytest.approx(0.0010, rel=1e-12)
        for a in right:
            assert grnn(a) == pytest.approx(0.0027, rel=1e-12)
        out = grnn(np.array(left + right))
        assert not np.any(np.isnan(out))
        np.testing.assert_allclose(out, [0.0010] * len(left) + [0.0027] * len(right),
                                   rtol=1e-12)


def test_far_away_on_linear_scale():
    grnn = GRNN([-1.0, 0.0, 2.0], [3.0, 1.0, 2.0], smoothing=0.01, input_scale='linear')
    cases = ((-1e300, 3.0), (-math.inf, 3.0), (1e300, 2.0), (1.7e308, 2.0), (-1.7e308, 3.0),
             (math.inf, 2.0), (-50.0, 3.0), (50.0, 2.0))
    for a, expected in cases:
        assert grnn(a) == pytest.approx(expected, rel=1e-12)
    out = grnn(np.array([a for a, _ in cases]))
    np.testing.assert_allclose(out, [e for _, e in cases], rtol=1e-12)
    # A tiny input span makes the normalised query overflow: still the end point, no NaN.
    narrow = GRNN([1.0, 1.0 + 1e-9], [1.0, 2.0], smoothing=0.1, input_scale='linear')
    assert narrow(1e308) == 2.0 and narrow(-1e308) == 1.0
    np.testing.assert_array_equal(narrow(np.array([-1e308, 1e308])), [1.0, 2.0])


def test_nan_query_is_refused():
    grnn = GRNN([0.01, 0.1], [0.001, 0.002])
    with pytest.raises(ValueError, match='NaN'):
        grnn(math.nan)
    with pytest.raises(ValueError, match='NaN'):
        grnn(np.array([0.05, np.nan]))


# -- properties -----------------------------------------------------------------------------

acceleration_st = st.floats(min_value=1e-4, max_value=1e2, allow_nan=False)
amplitude_st = st.floats(min_value=-0.01, max_value=0.01, allow_nan=False)
query_st = st.one_of(st.floats(min_value=0.0, max_value=1e300, allow_nan=False),
                     st.sampled_from([0.0, -1.0, math.inf, 5e-324, 1e-300]))


@settings(max_examples=examples(200))
@given(points=st.lists(st.tuples(acceleration_st, amplitude_st), min_size=1, max_size=15),
       smoothing=st.one_of(st.none(), st.floats(min_value=1e-4, max_value=10.0)),
       queries=st.lists(query_st, min_size=1, max_size=10))
def test_output_lies_within_the_training_amplitudes(points, smoothing, queries):
    accelerations_m_s2 = [p[0] for p in points]
    amplitudes_m_s = [p[1] for p in points]
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=smoothing)
    lo, hi = min(amplitudes_m_s), max(amplitudes_m_s)
    for a in queries:
        y = grnn(a)
        assert lo <= y <= hi
    out = grnn(np.array(queries))
    assert np.all((out >= lo) & (out <= hi))


@settings(max_examples=examples(100))
@given(points=st.lists(st.tuples(acceleration_st, amplitude_st), min_size=2, max_size=12,
                       unique_by=lambda p: p[0]),
       smoothing=st.floats(min_value=1e-3, max_value=2.0))
def test_monotone_training_set_gives_monotone_output_property(points, smoothing):
    # Sorting both coordinates independently makes the training set monotone.
    accelerations_m_s2 = sorted(p[0] for p in points)
    amplitudes_m_s = sorted(p[1] for p in points)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=smoothing)
    queries_m_s2 = np.logspace(-5, 3, 2001)
    out = grnn(queries_m_s2)
    assert np.all(np.diff(out) >= -1e-15 * max(1e-3, np.max(np.abs(amplitudes_m_s))))


def test_monotone_between_points_at_small_smoothing():
    accelerations_m_s2 = np.array([0.002, 0.005, 0.011, 0.03, 0.09, 0.2])
    amplitudes_m_s = np.array([0.0005, 0.0009, 0.0012, 0.0018, 0.0019, 0.0030])
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=0.01)
    queries_m_s2 = np.logspace(np.log10(0.002), np.log10(0.2), 5001)
    out = grnn(queries_m_s2)
    assert np.all(np.diff(out) >= -1e-15 * 0.003)  # monotone up to rounding
    assert out[0] == pytest.approx(0.0005, rel=1e-9)
    assert out[-1] == pytest.approx(0.0030, rel=1e-9)


def test_mirror_symmetry_linear_scale():
    # Training set symmetric about a = 4: the GRNN is symmetric about 4 as well.
    accelerations_m_s2 = [1.0, 2.0, 4.0, 6.0, 7.0]
    amplitudes_m_s = [0.5, 0.2, 0.9, 0.2, 0.5]
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=0.15, input_scale='linear')
    for t in (0.1, 0.7, 1.5, 2.9, 3.0, 10.0):
        assert grnn(4.0 + t) == pytest.approx(grnn(4.0 - t), rel=1e-12)
    # Antisymmetric amplitudes around their mean give the mean at the centre.
    grnn = GRNN(accelerations_m_s2, [0.1, 0.2, 0.3, 0.4, 0.5], smoothing=0.15,
                input_scale='linear')
    assert grnn(4.0) == pytest.approx(0.3, rel=1e-12)


def test_invariant_to_acceleration_units_and_affine_in_amplitude():
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=5, n_points=12)
    queries_m_s2 = np.logspace(-3, 1, 101)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=0.07)
    # The log normalisation removes the unit of the acceleration (e.g. mm/s^2 vs m/s^2).
    scaled = GRNN(1000.0 * accelerations_m_s2, amplitudes_m_s, smoothing=0.07)
    np.testing.assert_allclose(scaled(1000.0 * queries_m_s2), grnn(queries_m_s2), rtol=1e-11)
    # A GRNN is a weighted mean: affine changes of the amplitudes pass straight through.
    affine = GRNN(accelerations_m_s2, 0.5 + 3.0 * amplitudes_m_s, smoothing=0.07)
    np.testing.assert_allclose(affine(queries_m_s2), 0.5 + 3.0 * grnn(queries_m_s2),
                               rtol=1e-12)


# -- leave-one-out smoothing ----------------------------------------------------------------

@pytest.mark.parametrize('seed', [0, 2, 7, 11, 12345])
def test_loo_smoothing_beats_tiny_and_huge_on_held_out_points(seed):
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s)
    assert SMOOTHING_BOUNDS[0] < grnn.smoothing < SMOOTHING_BOUNDS[1]
    held_out_m_s2 = np.logspace(-2.0, 0.0, 401)[1::2]  # between the training accelerations

    def rms_error_m_s(model):
        return float(np.sqrt(np.mean((model(held_out_m_s2)
                                      - smooth_amplitude_m_s(held_out_m_s2)) ** 2)))

    chosen = rms_error_m_s(grnn)
    tiny = rms_error_m_s(GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=1e-3))
    huge = rms_error_m_s(GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=1.0))
    assert chosen < 0.9 * tiny
    assert chosen < 0.5 * huge
    # The chosen smoothing is the minimum of CV over the bounds (checked on a fine grid).
    fine_grid = np.logspace(-3, 0, 301)
    assert grnn.loo_error(grnn.smoothing) <= min(grnn.loo_error(s) for s in fine_grid) * (
        1 + 1e-9)


@pytest.mark.parametrize('smoothing', [1e-3, 0.02, 0.08, 0.4, 1.0])
def test_loo_error_equals_brute_force_refits(smoothing):
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=1, n_points=15)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=0.1)
    log_a = np.log10(accelerations_m_s2)
    full_span = log_a.max() - log_a.min()
    squared_errors = []
    for i in range(accelerations_m_s2.size):
        keep = np.arange(accelerations_m_s2.size) != i
        sub_log_a = log_a[keep]
        # Smoothing is in units of the normalised range: convert so that the refit uses the
        # same kernel width in log10(a) as the full set (dropping an end point shrinks it).
        sub_smoothing = smoothing * full_span / (sub_log_a.max() - sub_log_a.min())
        refit = GRNN(accelerations_m_s2[keep], amplitudes_m_s[keep], smoothing=sub_smoothing)
        squared_errors.append((amplitudes_m_s[i] - refit(float(accelerations_m_s2[i]))) ** 2)
    assert grnn.loo_error(smoothing) == pytest.approx(float(np.mean(squared_errors)),
                                                      rel=1e-10)


def test_two_points_use_the_documented_fallback():
    accelerations_m_s2, amplitudes_m_s = [0.01, 0.2], [0.001, 0.003]
    assert GRNN.choose_smoothing(accelerations_m_s2, amplitudes_m_s) == TWO_POINT_SMOOTHING
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s)
    assert grnn.smoothing == TWO_POINT_SMOOTHING
    # Fallback contract: both training amplitudes reproduced to 1 % of their difference.
    assert grnn(0.01) == pytest.approx(0.001 + 0.01 * 0.002, rel=1e-12)
    assert grnn(0.2) == pytest.approx(0.003 - 0.01 * 0.002, rel=1e-12)
    # LOO is degenerate: every point is predicted by the other one for every smoothing.
    for s in (1e-3, 0.1, 1.0, 100.0):
        assert grnn.loo_error(s) == pytest.approx(0.002 ** 2, rel=1e-12)


def test_choose_smoothing_matches_the_constructor_and_is_deterministic():
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=4)
    s1 = GRNN.choose_smoothing(accelerations_m_s2, amplitudes_m_s)
    s2 = GRNN.choose_smoothing(list(accelerations_m_s2), list(amplitudes_m_s))
    assert s1 == s2 == GRNN(accelerations_m_s2, amplitudes_m_s).smoothing
    narrow = GRNN.choose_smoothing(accelerations_m_s2, amplitudes_m_s, bounds=(0.2, 0.5))
    assert 0.2 <= narrow <= 0.5


def test_loo_error_refusals():
    with pytest.raises(ValueError, match='at least 2'):
        GRNN([0.1], [0.001]).loo_error(0.1)
    grnn = GRNN([0.1, 0.2, 0.3], [0.001, 0.002, 0.001])
    for bad in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='smoothing'):
            grnn.loo_error(bad)
    with pytest.raises(ValueError, match='bounds'):
        GRNN.choose_smoothing([0.1, 0.2, 0.3], [1, 2, 3], bounds=(1.0, 0.1))


# -- parameters, immutability, refusals -----------------------------------------------------

def test_parameters_round_trip():
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=9, n_points=20)
    for input_scale in ('log', 'linear'):
        grnn = GRNN(accelerations_m_s2, amplitudes_m_s, input_scale=input_scale)
        parameters = grnn.to_parameters()
        assert set(parameters) == {'points_acceleration_m_s2', 'points_amplitude_m_s',
                                   'smoothing', 'input_scale'}
        assert all(type(v) is float for v in parameters['points_acceleration_m_s2'])
        assert type(parameters['smoothing']) is float
        assert parameters['input_scale'] == input_scale
        rebuilt = GRNN.from_parameters(json.loads(json.dumps(parameters)))
        assert rebuilt.smoothing == grnn.smoothing
        queries_m_s2 = np.logspace(-3, 1, 77)
        np.testing.assert_array_equal(rebuilt(queries_m_s2), grnn(queries_m_s2))
        assert rebuilt(0.123) == grnn(0.123)
        assert rebuilt.to_parameters() == parameters


def test_inputs_are_copied_and_views_are_read_only():
    accelerations_m_s2 = np.array([0.01, 0.05, 0.2])
    amplitudes_m_s = np.array([0.001, 0.002, 0.0015])
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s, smoothing=0.05)
    before = grnn(0.03)
    accelerations_m_s2[:] = 1.0
    amplitudes_m_s[:] = 9.0
    assert grnn(0.03) == before
    with pytest.raises(ValueError):
        grnn.points_amplitude_m_s[0] = 1.0
    parameters = grnn.to_parameters()
    parameters['points_amplitude_m_s'][0] = 5.0
    assert grnn.points_amplitude_m_s[0] == 0.001
    with pytest.raises(AttributeError):
        grnn.smoothing = 0.2


@pytest.mark.parametrize('accelerations, amplitudes, kwargs, reason', [
    ([0.1, 0.2], [0.001], {}, '2 points but amplitudes_m_s has 1'),
    ([], [], {}, 'at least 1 point'),
    ([[0.1, 0.2]], [[0.001, 0.002]], {}, '1-D'),
    ([0.1, math.nan], [0.001, 0.002], {}, 'NaN or inf'),
    ([0.1, 0.2], [0.001, math.inf], {}, 'NaN or inf'),
    ([0.0, 0.2], [0.001, 0.002], {}, "> 0 for input_scale='log'"),
    ([-0.1, 0.2], [0.001, 0.002], {}, "> 0 for input_scale='log'"),
    ([0.1, 0.2], [0.001, 0.002], {'smoothing': 0.0}, 'smoothing'),
    ([0.1, 0.2], [0.001, 0.002], {'smoothing': -1.0}, 'smoothing'),
    ([0.1, 0.2], [0.001, 0.002], {'smoothing': math.nan}, 'smoothing'),
    ([0.1, 0.2], [0.001, 0.002], {'smoothing': True}, 'smoothing'),
    ([0.1, 0.2], [0.001, 0.002], {'smoothing': '0.1'}, 'smoothing'),
    ([0.1, 0.2], [0.001, 0.002], {'input_scale': 'ln'}, 'input_scale'),
    (['fast', 0.2], [0.001, 0.002], {}, 'sequence of numbers'),
])
def test_constructor_refusals(accelerations, amplitudes, kwargs, reason):
    with pytest.raises(ValueError, match=reason.replace('(', r'\(').replace(')', r'\)')):
        GRNN(accelerations, amplitudes, **kwargs)


def test_linear_scale_accepts_zero_and_negative_accelerations():
    grnn = GRNN([-1.0, 0.0, 1.0], [0.0, 1.0, 2.0], smoothing=1e-3, input_scale='linear')
    assert grnn(0.0) == pytest.approx(1.0, rel=1e-12)


def test_from_parameters_refusals():
    good = GRNN([0.01, 0.1, 1.0], [0.001, 0.002, 0.003], smoothing=0.1).to_parameters()
    cases = [
        ([1, 2], 'must be a dict'),
        ({k: v for k, v in good.items() if k != 'smoothing'}, 'miss keys'),
        ({**good, 'smoothnig': 0.1}, 'unknown keys'),
        ({**good, 'points_amplitude_m_s': [0.001, 0.002]}, '3 points but'),
        ({**good, 'points_acceleration_m_s2': [0.01, math.nan, 1.0]}, 'NaN or inf'),
        ({**good, 'points_amplitude_m_s': [0.001, math.inf, 0.003]}, 'NaN or inf'),
        ({**good, 'points_acceleration_m_s2': [0.0, 0.1, 1.0]}, '> 0'),
        ({**good, 'smoothing': 0.0}, 'smoothing'),
        ({**good, 'smoothing': -0.5}, 'smoothing'),
        ({**good, 'smoothing': 'wide'}, 'smoothing'),
        ({**good, 'input_scale': 'LOG'}, 'input_scale'),
        ({**good, 'points_acceleration_m_s2': '0.01, 0.1'}, '1-D'),
    ]
    for parameters, reason in cases:
        with pytest.raises(ValueError, match=reason):
            GRNN.from_parameters(parameters)
    # smoothing None means: choose it again by LOO.
    assert GRNN.from_parameters({**good, 'smoothing': None}).smoothing > 0.0


def test_scalar_path_equals_array_path():
    # The servo loop uses the scalar path (its speed is a benchmark figure, not a test).
    accelerations_m_s2, amplitudes_m_s = noisy_samples(seed=0, n_points=50)
    grnn = GRNN(accelerations_m_s2, amplitudes_m_s)
    queries = np.geomspace(0.001, 0.2, 17)
    assert [grnn(float(q)) for q in queries] == pytest.approx(list(grnn(queries)), rel=1e-12)
