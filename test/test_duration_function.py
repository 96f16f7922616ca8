"""The optimal pulse duration function: piecewise linear through the learned points, clamped."""
from __future__ import annotations

import json
import math

from cnc_friction.core.duration_function import DurationFunction
from generated_cases import examples
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

# Four learned points (a_min, a_1, a_2, a_max); durations fall with acceleration as in Fig. 7(a).
POINTS_ACCELERATION_M_S2 = [0.002, 0.01, 0.04, 0.1]
POINTS_DURATION_S = [0.030, 0.020, 0.012, 0.008]


@pytest.fixture
def duration_function():
    return DurationFunction(POINTS_ACCELERATION_M_S2, POINTS_DURATION_S)


def test_passes_through_its_points(duration_function):
    for a, t in zip(POINTS_ACCELERATION_M_S2, POINTS_DURATION_S):
        assert duration_function(a) == t
    np.testing.assert_array_equal(duration_function(np.array(POINTS_ACCELERATION_M_S2)),
                                  POINTS_DURATION_S)


def test_linear_between_points(duration_function):
    assert duration_function(0.006) == pytest.approx(0.025, rel=1e-14)  # midpoint of 1st
    assert duration_function(0.025) == pytest.approx(0.016, rel=1e-14)  # midpoint of 2nd
    assert duration_function(0.07) == pytest.approx(0.010, rel=1e-14)   # midpoint of 3rd
    # A quarter of the way along the second segment.
    assert duration_function(0.0175) == pytest.approx(0.018, rel=1e-14)


def test_clamps_outside(duration_function):
    for a in (0.0, -1.0, 1e-9, 0.001, -math.inf):
        assert duration_function(a) == 0.030
    for a in (0.1000001, 1.0, 1e9, math.inf):
        assert duration_function(a) == 0.008
    out = duration_function(np.array([-math.inf, 0.0, 0.5, math.inf]))
    np.testing.assert_array_equal(out, [0.030, 0.030, 0.008, 0.008])


def test_single_point_is_constant():
    duration_function = DurationFunction([0.05], [0.015])
    for a in (0.0, 0.05, 3.0, math.inf):
        assert duration_function(a) == 0.015
    np.testing.assert_array_equal(duration_function(np.array([0.0, 1.0])), 0.015)


def test_scalar_and_array_paths_agree(duration_function):
    queries_m_s2 = np.linspace(-0.01, 0.2, 1001)
    scalar = np.array([duration_function(float(a)) for a in queries_m_s2])
    np.testing.assert_allclose(duration_function(queries_m_s2), scalar, rtol=1e-14, atol=0)
    assert duration_function(queries_m_s2.reshape(7, 11, 13)[..., 0]).shape == (7, 11)
    assert isinstance(duration_function(np.float32(0.02)), float)
    assert isinstance(duration_function(np.array(0.02)), float)
    assert isinstance(duration_function(1), float)


@settings(max_examples=examples(200))
@given(points=st.lists(st.tuples(st.floats(min_value=0.0, max_value=1.0),
                                 st.floats(min_value=1e-4, max_value=0.1)),
                       min_size=2, max_size=8, unique_by=lambda p: p[0]),
       fraction=st.floats(min_value=0.0, max_value=1.0))
def test_linear_interpolation_property(points, fraction):
    points = sorted(points)
    accelerations_m_s2 = [p[0] for p in points]
    durations_s = [p[1] for p in points]
    duration_function = DurationFunction(accelerations_m_s2, durations_s)
    for k in range(len(points) - 1):
        a0, a1 = accelerations_m_s2[k], accelerations_m_s2[k + 1]
        t0, t1 = durations_s[k], durations_s[k + 1]
        a = a0 + fraction * (a1 - a0)
        if not a0 <= a <= a1:
            continue  # rounding can push a past the segment end
        expected = t0 + (t1 - t0) * ((a - a0) / (a1 - a0))
        assert duration_function(a) == pytest.approx(expected, rel=1e-9, abs=1e-15)
        assert min(t0, t1) - 1e-15 <= duration_function(a) <= max(t0, t1) + 1e-15


def test_parameters_round_trip(duration_function):
    parameters = duration_function.to_parameters()
    assert parameters == {'points_acceleration_m_s2': POINTS_ACCELERATION_M_S2,
                          'points_duration_s': POINTS_DURATION_S}
    assert all(type(v) is float for v in parameters['points_duration_s'])
    rebuilt = DurationFunction.from_parameters(json.loads(json.dumps(parameters)))
    queries_m_s2 = np.linspace(0.0, 0.2, 101)
    np.testing.assert_array_equal(rebuilt(queries_m_s2), duration_function(queries_m_s2))
    assert rebuilt.to_parameters() == parameters


def test_inputs_are_copied_and_views_are_read_only():
    accelerations_m_s2 = np.array(POINTS_ACCELERATION_M_S2)
    durations_s = np.array(POINTS_DURATION_S)
    duration_function = DurationFunction(accelerations_m_s2, durations_s)
    durations_s[:] = 1.0
    assert duration_function(0.006) == pytest.approx(0.025)
    with pytest.raises(ValueError):
        duration_function.points_duration_s[0] = 1.0


@pytest.mark.parametrize('accelerations, durations, reason', [
    ([0.01, 0.02], [0.01], '2 points but durations_s has 1'),
    ([], [], 'at least 1 point'),
    ([0.02, 0.01], [0.01, 0.02], 'strictly increasing'),
    ([0.01, 0.01], [0.01, 0.02], 'strictly increasing'),
    ([0.01, 0.02], [0.01, 0.0], '> 0'),
    ([0.01, 0.02], [-0.01, 0.02], '> 0'),
    ([0.01, math.nan], [0.01, 0.02], 'NaN or inf'),
    ([0.01, 0.02], [0.01, math.inf], 'NaN or inf'),
    ([[0.01, 0.02]], [[0.01, 0.02]], '1-D'),
    (['slow'], [0.01], 'sequence of numbers'),
])
def test_constructor_refusals(accelerations, durations, reason):
    with pytest.raises(ValueError, match=reason):
        DurationFunction(accelerations, durations)


def test_from_parameters_refusals(duration_function):
    good = duration_function.to_parameters()
    cases = [
        ('not a dict', 'must be a dict'),
        ({'points_acceleration_m_s2': good['points_acceleration_m_s2']}, 'miss keys'),
        ({**good, 'extra': 1}, 'unknown keys'),
        ({**good, 'points_duration_s': [0.03, 0.02, 0.01]}, '4 points but'),
        ({**good, 'points_duration_s': [0.03, 0.0, 0.01, 0.01]}, '> 0'),
        ({**good, 'points_acceleration_m_s2': [0.002, 0.04, 0.01, 0.1]}, 'strictly'),
    ]
    for parameters, reason in cases:
        with pytest.raises(ValueError, match=reason):
            DurationFunction.from_parameters(parameters)


def test_nan_query_is_refused(duration_function):
    with pytest.raises(ValueError, match='NaN'):
        duration_function(math.nan)
    with pytest.raises(ValueError, match='NaN'):
        duration_function(np.array([0.01, math.nan]))
