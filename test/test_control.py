"""Known answers for the controller, the disturbance observer and its tuning rule."""
import math

import numpy as np
import pytest

from cnc_friction.core.controller import (AxisController, AxisGains, ControllerParams,
                                          PositionGains, VelocityGains, velocity_gains_for,
                                          velocity_crossover_rad_s, VELOCITY_PHASE_MARGIN_DEG)
from cnc_friction.core.observer import DisturbanceObserver
from cnc_friction.core.observer_tuning import (GRID_POINTS, quantisation_ripple_A,
                                               robustly_stable, spectral_radius,
                                               tune_bandwidth)
from cnc_friction.core.plant import WorktableParams

import numpy as np


def _gains(p=60.0, vp=50.0, vi=0.0, limit=15.0, strategy="back_calculation"):
    return AxisGains(position=PositionGains(p=p),
                     velocity=VelocityGains(p=vp, i=vi, antiwindup_strategy=strategy),
                     current_limit_A=limit, nominal_mass_kg=90.0, force_constant_N_A=300.0)


def test_cascade_proportional_path():
    c = AxisController(_gains(), 1e-3)
    # e_p = 1 um, Kp 60 -> 60 um/s velocity command; times 50 A/(m/s) -> 3 mA.
    i = c.step(1e-6, 0.0, 0.0, 0.0, 0.0)
    assert i == pytest.approx(60.0 * 1e-6 * 50.0)


def test_feedforward_terms():
    c = AxisController(_gains(vp=50.0), 1e-3)
    i = c.step(0.0, 0.01, 2.0, 0.0, 0.0)
    # Velocity feedforward taken at t - Ts/2 (v - a Ts/2), acceleration feedforward m a / Kf.
    assert i == pytest.approx(50.0 * (0.01 - 0.5e-3 * 2.0) + 90.0 * 2.0 / 300.0)
    g = _gains(vp=50.0)
    g.ff_velocity_half_sample_delay = False
    assert AxisController(g, 1e-3).step(0.0, 0.01, 2.0, 0.0, 0.0) == pytest.approx(
        50.0 * 0.01 + 90.0 * 2.0 / 300.0)


def test_velocity_pulse_adds_to_the_velocity_command():
    c = AxisController(_gains(vp=50.0), 1e-3)
    assert c.step(0.0, 0.0, 0.0, 0.0, 0.0, velocity_pulse_m_s=0.002) == pytest.approx(0.1)


def test_integral_and_antiwindup():
    for strategy in ("back_calculation", "conditional_integration"):
        c = AxisController(_gains(vp=10.0, vi=1000.0, limit=1.0, strategy=strategy), 1e-3)
        for _ in range(5000):
            i = c.step(0.0, 0.0, 0.0, 0.0, -0.05)   # large velocity error: saturates
        assert i == pytest.approx(1.0)
        # The integral term stays near what holds the limit instead of running away.
        assert c.integral_A < 1.0 + 1e-9


def test_integral_clamp():
    g = _gains(vp=0.0, vi=1000.0, limit=100.0)
    g.velocity.i_clamp_max = 0.5
    c = AxisController(g, 1e-3)
    for _ in range(2000):
        c.step(0.0, 0.0, 0.0, 0.0, -0.01)
    assert c.integral_A == pytest.approx(0.5)


def test_default_gains_follow_the_phase_margin_rule():
    # Independent check of the rule: the rigid-axis velocity loop with its dead time and
    # current lag has unit gain and the stated phase margin at the crossover; Kp = wc / 4.
    w = WorktableParams()
    ax = w.x
    wc = velocity_crossover_rad_s(ax)
    p, i = velocity_gains_for(ax)
    s = 1j * wc
    tau = (ax.command_delay_periods + 1.0) * w.sample_period_s
    loop = ((p + i / s) * ax.force_constant_N_A / (ax.total_mass_kg * s) * np.exp(-s * tau)
            / (1.0 + s / (2 * math.pi * ax.current_loop_bandwidth_hz)))
    assert abs(loop) == pytest.approx(1.0, rel=1e-9)
    assert 180.0 + math.degrees(np.angle(loop)) == pytest.approx(VELOCITY_PHASE_MARGIN_DEG,
                                                                  abs=1e-6)
    assert i / p == pytest.approx(wc / 4.0)
    assert ControllerParams().x.velocity.p == pytest.approx(p)
    assert ControllerParams().x.position.p == pytest.approx(wc / 4.0)


def test_observer_estimates_a_constant_disturbance():
    # Nominal model exact: m dv/dt = Kf (i - d) with d = 0.2 A; the estimate converges to d.
    m, kf, ts, g = 90.0, 300.0, 1e-3, 200.0
    obs = DisturbanceObserver(g, m, kf, ts)
    v, i = 0.0, 0.5
    for _ in range(200):
        v += ts * kf * (i - 0.2) / m
        d = obs.update(i, v)
    assert d == pytest.approx(0.2, rel=1e-6)


def test_observer_first_order_response():
    # The estimate follows a disturbance step like Q(s) = g / (s + g) (backward Euler).
    m, kf, ts, g = 90.0, 300.0, 1e-3, 100.0
    obs = DisturbanceObserver(g, m, kf, ts)
    v = 0.0
    alpha = g * ts / (1 + g * ts)
    for k in range(1, 20):
        v += ts * kf * (0.0 - 0.3) / m
        d = obs.update(0.0, v)
        assert d == pytest.approx(0.3 * (1 - (1 - alpha) ** k), rel=1e-9)


def test_tuning_rule_is_the_largest_robust_grid_value():
    w, c = WorktableParams(), ControllerParams()
    for a in ("x", "y"):
        g, why = tune_bandwidth(w.axis(a), c.axis(a), 1e-3)
        grid = np.geomspace(10.0, 2 * math.pi / (10 * 1e-3), GRID_POINTS)
        assert g > 0.0
        assert robustly_stable(w.axis(a), c.axis(a), 1e-3, g)
        assert quantisation_ripple_A(w.axis(a), c.axis(a), 1e-3, g) < 0.01 * c.axis(a).current_limit_A
        nxt = grid[grid > g * (1 + 1e-9)]
        if nxt.size:
            assert not robustly_stable(w.axis(a), c.axis(a), 1e-3, float(nxt[0]))
        else:
            assert "sampling rate" in why


def test_baseline_loop_is_robust_without_observer():
    w, c = WorktableParams(), ControllerParams()
    for a in ("x", "y"):
        assert robustly_stable(w.axis(a), c.axis(a), 1e-3, 0.0)
        assert spectral_radius(w.axis(a), c.axis(a), 1e-3, 0.0) < 1.0
