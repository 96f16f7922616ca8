"""The trapezoidal pulse sample by sample, and the compensator at a reversal."""
from cnc_friction.core.compensation import (AxisCompensator, CompensationParams,
                                            decaying_value, PulseFunctions, rectangle_value,
                                            trapezoid_value)
import numpy as np
import pytest


def test_trapezoid_sample_by_sample():
    ts, a, td, tr = 1e-3, 2.0, 0.008, 0.002
    values = [trapezoid_value(k * ts, a, td, tr) for k in range(0, 10)]
    assert values == pytest.approx([0.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 1.0, 0.0, 0.0])


def test_trapezoid_triangle_when_shorter_than_two_rises():
    ts, a, td, tr = 1e-3, 3.0, 0.003, 0.002
    values = [trapezoid_value(k * ts, a, td, tr) for k in range(0, 5)]
    assert values == pytest.approx([0.0, 1.5, 1.5, 0.0, 0.0])
    assert max(values) <= a * td / (2 * tr) + 1e-12


def test_rectangle():
    assert [rectangle_value(k * 1e-3, 1e-6, 0.003) for k in range(5)] == [0, 1e-6, 1e-6, 1e-6, 0]


def _reversal_commands(n=30, k_rev=10, ts=1e-3, a=0.1):
    # x = -a/2 (t - t_r)^2 + c: moving +, reversing at t_r (between samples 9 and 10).
    tr = (k_rev - 0.7) * ts   # apex between samples 9 and 10, nearer 9
    return [-0.5 * a * (k * ts - tr) ** 2 for k in range(n)]


def test_compensator_starts_pulse_at_reversal_in_new_direction():
    ts = 1e-3
    p = CompensationParams(mode='pulse', rise_time_s=0.002)
    f = PulseFunctions.constant(0.003, 0.006)
    c = AxisCompensator('x', p, ts, f)
    cmds = _reversal_commands()
    c.reset(cmds[0])
    out = [c.update(k, x)[0] for k, x in enumerate(cmds)]
    k0 = c.last_reversal[0]
    assert k0 == 10 and c.last_reversal[1] == -1
    assert c.last_reversal[2] == pytest.approx(0.1, rel=1e-9)
    expected = [-0.003 * min(1, j / 2, (6 - j) / 2) for j in range(1, 7)]
    assert out[k0:k0 + 6] == pytest.approx(expected)
    assert all(v == 0.0 for v in out[:k0]) and all(v == 0.0 for v in out[k0 + 6:])


def test_compensator_per_direction_and_none_mode():
    ts = 1e-3
    f = PulseFunctions.constant(0.003, 0.006)
    f.amplitude[('x', -1)] = PulseFunctions.constant(0.001, 0.006).amplitude[('x', 0)]
    f.duration[('x', -1)] = PulseFunctions.constant(0.001, 0.004).duration[('x', 0)]
    c = AxisCompensator('x', CompensationParams(mode='pulse'), ts, f)
    cmds = _reversal_commands()
    c.reset(cmds[0])
    out = [c.update(k, x)[0] for k, x in enumerate(cmds)]
    assert min(out) == pytest.approx(-0.001)
    assert c.last_reversal[4] == pytest.approx(0.004)
    off = AxisCompensator('x', CompensationParams(mode='none'), ts, f)
    off.reset(cmds[0])
    assert all(off.update(k, x) == (0.0, 0.0) for k, x in enumerate(cmds))


def test_position_pulse_mode():
    f = PulseFunctions.constant(2e-6, 0.003)
    c = AxisCompensator('x', CompensationParams(mode='position_pulse'), 1e-3, f)
    cmds = _reversal_commands()
    c.reset(cmds[0])
    out = [c.update(k, x) for k, x in enumerate(cmds)]
    assert [o[1] for o in out[10:14]] == pytest.approx([-2e-6, -2e-6, -2e-6, 0.0])
    assert all(o[0] == 0.0 for o in out)


def test_amplitude_limited():
    f = PulseFunctions.constant(1.0, 0.006)
    c = AxisCompensator('x', CompensationParams(mode='pulse', max_amplitude_m_s=0.01), 1e-3, f)
    cmds = _reversal_commands()
    c.reset(cmds[0])
    assert min(c.update(k, x)[0] for k, x in enumerate(cmds)) == pytest.approx(-0.01)


def test_a_slow_fall_is_its_own_ramp():
    # Rise over Tr = 2 ms, hold, fall over Tf = 10 ms to zero at Td = 20 ms.
    a, td, tr, tf = 1.0, 0.020, 0.002, 0.010
    assert trapezoid_value(0.001, a, td, tr, tf) == pytest.approx(0.5)
    assert trapezoid_value(0.005, a, td, tr, tf) == pytest.approx(1.0)
    assert trapezoid_value(0.010, a, td, tr, tf) == pytest.approx(1.0)
    assert trapezoid_value(0.015, a, td, tr, tf) == pytest.approx(0.5)
    assert trapezoid_value(0.019, a, td, tr, tf) == pytest.approx(0.1)
    assert trapezoid_value(0.020, a, td, tr, tf) == 0.0
    # Shorter than rise and fall: a triangle whose sides keep their slopes.
    assert trapezoid_value(0.002, a, 0.006, tr, tf) == pytest.approx(0.4)
    # Without a fall time of its own it is the paper's symmetric trapezoid.
    for k in range(25):
        t = k * 0.001
        assert trapezoid_value(t, a, td, tr) == trapezoid_value(t, a, td, tr, tr)


def test_a_decaying_pulse_decays_exponentially_to_zero_at_its_duration():
    # Rise over Tr = 2 ms to A, then an exponential with tau = (Td - Tr) / n, shifted to end
    # at zero at Td: V = A (exp(-(t - Tr) / tau) - exp(-n)) / (1 - exp(-n)).
    a, td, tr, n = 2.0, 0.022, 0.002, 2.0
    tau = (td - tr) / n                                   # 10 ms
    tail = np.exp(-n)
    assert decaying_value(0.001, a, td, tr, n) == pytest.approx(1.0)
    assert decaying_value(0.002, a, td, tr, n) == pytest.approx(2.0)
    for t in (0.005, 0.012, 0.020):
        assert decaying_value(t, a, td, tr, n) == pytest.approx(
            a * (np.exp(-(t - tr) / tau) - tail) / (1.0 - tail))
    assert decaying_value(0.0219, a, td, tr, n) == pytest.approx(0.0, abs=0.02)   # no step
    assert decaying_value(0.022, a, td, tr, n) == 0.0
    assert decaying_value(0.0, a, td, tr, n) == 0.0
    # Shorter than its rise: a triangle whose sides have the rise's slope (A / Tr).
    assert decaying_value(0.001, a, 0.0015, tr, n) == pytest.approx(0.5)   # min(1.0, 0.5)


def test_the_compensator_issues_the_decaying_pulse_and_ends_it():
    # The learned duration ends it, as every pulse: 20 ms after the reversal, in the new
    # direction (-1).
    ts, td = 1e-3, 0.020
    p = CompensationParams(mode='decaying_pulse', rise_time_s=0.002, decay_time_constants=1.0)
    c = AxisCompensator('x', p, ts, PulseFunctions.constant(0.003, td))
    cmds = _reversal_commands(n=60)
    c.reset(cmds[0])
    out = [c.update(k, x)[0] for k, x in enumerate(cmds)]
    k0 = c.last_reversal[0]
    expected = [-decaying_value((k - k0 + 1) * ts, 0.003, td, 0.002, 1.0) if k >= k0 else 0.0
                for k in range(60)]
    assert out == pytest.approx(expected, abs=1e-15)
    assert out[k0 + 1] == pytest.approx(-0.003)                    # the top after the rise
    # sample k0 + j carries t = (j + 1) Ts: the last non-zero one is t = 19 ms
    assert out[k0 + 18] != 0.0 and out[k0 + 19:] == [0.0] * (60 - k0 - 19)
    assert not c.active
