"""Known answers for the controller, the disturbance observer and its tuning rule."""
import math

from cnc_friction.core.controller import (AxisController, AxisGains, ControllerParams,
                                          PositionGains, velocity_crossover_rad_s,
                                          velocity_gains_for, VELOCITY_PHASE_MARGIN_DEG,
                                          VelocityGains)
from cnc_friction.core.observer import DisturbanceObserver
from cnc_friction.core.observer_tuning import (G_MIN_RAD_S, GRID_POINTS, LIMIT_NOISE,
                                               margin_failure, NOISE_FRACTION,
                                               quantisation_force_noise_N, robustly_stable,
                                               spectral_radius, tune_bandwidth)
from cnc_friction.core.plant import WorktableParams
import numpy as np
import pytest


def _gains(p=60.0, vp=50.0, vi=0.0, limit=15.0, strategy='back_calculation'):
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
    for strategy in ('back_calculation', 'conditional_integration'):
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


def _rule_cases():
    """(plant axis, gains, rule's g, its reason, the rule's grid) for X and Y."""
    w, c = WorktableParams(), ControllerParams()
    grid = np.geomspace(G_MIN_RAD_S, 2 * math.pi / (10 * 1e-3), GRID_POINTS)
    for a in ('x', 'y'):
        p, gains = w.axis(a), c.axis(a)
        yield (p, gains, *tune_bandwidth(p, gains, 1e-3), grid)


def test_tuning_rule_is_the_largest_grid_value_within_its_limits():
    for p, gains, g, why, grid in _rule_cases():
        assert g > 0.0
        assert robustly_stable(p, gains, 1e-3, g)
        noise_limit_N = NOISE_FRACTION * p.friction.coulomb_N
        assert quantisation_force_noise_N(p, gains, 1e-3, g) <= noise_limit_N
        nxt = grid[grid > g * (1 + 1e-9)]
        assert nxt.size   # on this drive a limit binds below the sampling-rate cap
        g1 = float(nxt[0])
        over_noise = quantisation_force_noise_N(p, gains, 1e-3, g1) > noise_limit_N
        assert over_noise or not robustly_stable(p, gains, 1e-3, g1)
        assert why == (LIMIT_NOISE if over_noise else margin_failure(p, gains, 1e-3, g1))


def test_noise_limit_is_the_stated_formula():
    # 10,000 counts on a 10 mm lead: q = 1 um; sigma_v = q / (Ts sqrt 6).
    w, c = WorktableParams(), ControllerParams()
    p, gains = w.x, c.x
    sigma_v = 1e-6 / (1e-3 * math.sqrt(6.0))
    assert quantisation_force_noise_N(p, gains, 1e-3, 50.0) == pytest.approx(
        gains.nominal_mass_kg * 50.0 * sigma_v)


def test_baseline_loop_is_robust_without_observer():
    w, c = WorktableParams(), ControllerParams()
    for a in ('x', 'y'):
        assert robustly_stable(w.axis(a), c.axis(a), 1e-3, 0.0)
        assert spectral_radius(w.axis(a), c.axis(a), 1e-3, 0.0) < 1.0


def _poles_by_transfer_functions(p, gains, ts, g, kappa, delay):
    """
    Compute closed-loop poles from scipy.signal transfer functions and polynomial algebra.

    They are built independently of observer_tuning's state matrix (derivation in
    docs/method.md).
    """
    from numpy.polynomial import polynomial as P
    from scipy import signal
    mm, mt = p.motor_mass_kg, p.table_mass_kg
    k, c = p.axial_stiffness_N_m, p.axial_damping_Ns_m
    bm = p.motor_viscous_Nms_rad * (2 * math.pi / p.screw_lead_m) ** 2
    bt = p.friction.sigma2_Ns_m
    wcl = 2 * math.pi * p.current_loop_bandwidth_hz
    a = [[0, 1, 0, 0, 0], [-k / mm, -(c + bm) / mm, k / mm, c / mm, p.force_constant_N_A / mm],
         [0, 0, 0, 1, 0], [k / mt, c / mt, -k / mt, -(c + bt) / mt, 0], [0, 0, 0, 0, -wcl]]
    b = [[0], [0], [0], [0], [wcl]]
    cm = [[1, 0, 0, 0, 0], [0, 0, 1, 0, 0]]
    ad, bd, cd, dd, _ = signal.cont2discrete((np.array(a), np.array(b), np.array(cm),
                                              np.zeros((2, 1))), ts, method='zoh')
    num, den = signal.ss2tf(ad, bd, cd, dd)
    # Polynomials in z, lowest power first.
    z = np.array([0.0, 1.0])
    zm1 = np.array([-1.0, 1.0])
    Den, Nm, Nt = den[::-1], num[0][::-1], num[1][::-1]
    alpha = g * ts / (1 + g * ts)
    cobs = gains.nominal_mass_kg * g / gains.force_constant_N_A
    beta = np.array([-(1 - alpha), 1.0])
    kp, kv, ki = gains.position.p, gains.velocity.p, gains.velocity.i
    pi = P.polyadd(kv * zm1, [ki * ts])
    err = P.polysub(-kp * ts * P.polymul(z, Nt), P.polymul(zm1, Nm))
    rhs = P.polysub(P.polymul(P.polymul(beta, pi), err),
                    cobs * (1 - alpha) * P.polymul(P.polypow(zm1, 3), Nm))
    lhs = P.polymul(P.polymul(P.polypow(z, delay + 1), P.polypow(zm1, 2)), ts * Den)
    return P.polyroots(P.polysub(lhs, kappa * rhs))


def test_rule_margins_agree_with_scipy_transfer_functions():
    for p, gains, g, why, grid in _rule_cases():
        for gg in (float(grid[0]), g, float(grid[-1])):
            for kap in (0.5, 1.0, 2.0):
                for extra in (0, 1):
                    poles = _poles_by_transfer_functions(p, gains, 1e-3, gg, kap,
                                                         p.command_delay_periods + extra)
                    rho = spectral_radius(p, gains, 1e-3, gg, kap, bool(extra))
                    assert np.max(np.abs(poles)) == pytest.approx(rho, rel=1e-5)
        # At the chosen g both margins hold by the independent computation too.
        for kap, extra in ((0.5, 0), (2.0, 0), (1.0, 1)):
            poles = _poles_by_transfer_functions(p, gains, 1e-3, g, kap,
                                                 p.command_delay_periods + extra)
            assert np.max(np.abs(poles)) < 1.0
