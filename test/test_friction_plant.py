"""Known answers for the friction model and the worktable plant."""
import math

from cnc_friction.core.friction import (FrictionDriftParams, lugre_substep, LuGreParams,
                                        stribeck_force_N)
from cnc_friction.core.plant import AxisPlant, Worktable, WorktableParams
import numpy as np
import pytest


@pytest.mark.parametrize('v', [-0.05, -3e-3, -1e-3, -2e-4, 2e-4, 1e-3, 3e-3, 0.05])
def test_lugre_steady_state_is_the_stribeck_curve(v):
    p = LuGreParams()
    z, f = 0.0, 0.0
    for _ in range(20000):
        z, f = lugre_substep(z, v, 2.5e-4, p.coulomb_N, p.static_N, p.stribeck_velocity_m_s,
                             p.sigma0_N_m, p.sigma1_Ns_m, p.sigma2_Ns_m)
    assert f == pytest.approx(stribeck_force_N(v, p), rel=1e-9)


def test_stribeck_curve_endpoints():
    p = LuGreParams()
    assert stribeck_force_N(1e-9, p) == pytest.approx(p.static_N, rel=1e-6)
    fast = 1.0
    assert stribeck_force_N(fast, p) == pytest.approx(p.coulomb_N + p.sigma2_Ns_m * fast)


def test_presliding_stiffness_is_sigma0():
    # Far inside the presliding range the bristle is a spring: F = sigma0 x.
    p = LuGreParams()
    z, v, h = 0.0, 1e-6, 1e-4   # 1 um/s for 10 ms: 10 nm, far below Fs / sigma0 = 4 um
    x = 0.0
    for _ in range(100):
        z, _ = lugre_substep(z, v, h, p.coulomb_N, p.static_N, p.stribeck_velocity_m_s,
                             p.sigma0_N_m, 0.0, 0.0, )
        x += v * h
    # Deviation from the spring is of order x / (2 z_ss) = 0.1 %.
    assert p.sigma0_N_m * z / x == pytest.approx(p.sigma0_N_m, rel=3e-3)


def test_exact_bristle_update_stable_at_any_step():
    p = LuGreParams()
    for h in (1e-4, 1e-3, 1e-2):
        z = 0.0
        for _ in range(100):
            z, f = lugre_substep(z, 0.5, h, p.coulomb_N, p.static_N, p.stribeck_velocity_m_s,
                                 p.sigma0_N_m, p.sigma1_Ns_m, 0.0)
        assert abs(z) <= p.static_N / p.sigma0_N_m * (1 + 1e-12)


def test_drift_multipliers():
    d = FrictionDriftParams(warmup_coulomb_reduction=0.2, warmup_time_constant_s=100.0,
                            wear_per_m=0.1, step_coulomb_scale=1.4)
    assert d.coulomb_multiplier(0.0, 0.0) == pytest.approx(1.4)
    assert d.coulomb_multiplier(1e9, 0.0) == pytest.approx(1.4 * 0.8)
    assert d.coulomb_multiplier(100.0, 2.0) == pytest.approx(
        1.4 * (1 - 0.2 * (1 - math.exp(-1))) * 1.2)


def _free_axis(**over):
    wp = WorktableParams(friction_free=True)
    for k, v in over.items():
        setattr(wp.x, k, v)
    return wp


def test_frictionless_axis_accelerates_as_one_rigid_mass():
    # The mechanics alone: an ideal drive (no delay, current lag or DAC steps).
    wp = _free_axis(backlash_m=0.0, command_delay_periods=0, current_loop_bandwidth_hz=0.0,
                    dac_bits=0)
    ax = AxisPlant(wp.x, 1e-3, wp.substeps, True, np.random.default_rng(0))
    ax.reset(0.0)
    i = 0.5
    n = 500
    for _ in range(n):
        ax.step(i)
    t = n * 1e-3
    a = wp.x.force_constant_N_A * i / wp.x.total_mass_kg
    assert ax.xt == pytest.approx(0.5 * a * t * t, rel=1e-3)


def test_screw_mode_frequency_and_no_numerical_growth_at_default_step():
    wp = _free_axis(backlash_m=0.0, axial_damping_Ns_m=0.0, motor_viscous_Nms_rad=0.0)
    ax = AxisPlant(wp.x, 1e-3, wp.substeps, True, np.random.default_rng(0))
    ax.reset(0.0)
    ax.xm = 1e-6   # pre-deflect the screw by 1 um, both masses at rest
    d = []
    for _ in range(400):
        ax.step(0.0)
        d.append(ax.xm - ax.xt)
    d = np.array(d)
    # Symplectic Euler keeps the undamped mode bounded (no growth) at the default step.
    assert np.max(np.abs(d[-100:])) <= 1.05e-6
    # Zero crossings give the frequency; with 4 substeps it is within 3 % of the analytic one.
    # Sampled at 1 kHz the 357 Hz mode aliases, so count on a fine substep instead.
    ax2 = AxisPlant(wp.x, 1e-3, 100, True, np.random.default_rng(0))
    ax2.reset(0.0)
    ax2.xm = 1e-6
    sign_changes = 0
    prev = 1.0
    for _ in range(1000):
        ax2.step(0.0)
        cur = ax2.xm - ax2.xt
        sign_changes += (cur > 0) != (prev > 0)
        prev = cur
    f = sign_changes / 2 / 1.0
    assert f == pytest.approx(wp.x.axial_resonance_hz, rel=0.02)


def test_static_friction_holds_below_breakaway_and_slides_above():
    wp = WorktableParams(friction_free=False)
    wp.x.scale_noise_m = 0.0
    kf = wp.x.force_constant_N_A
    motor_n = wp.x.motor_coulomb_torque_Nm * 2 * math.pi / wp.x.screw_lead_m
    below = 0.8 * wp.x.friction.coulomb_N / kf
    above = 1.3 * (wp.x.friction.static_N + motor_n) / kf
    for i, moves in ((below, False), (above, True)):
        ax = AxisPlant(wp.x, 1e-3, wp.substeps, False, np.random.default_rng(0))
        ax.reset(0.0)
        for _ in range(300):
            ax.step(i)
        if moves:
            assert ax.xt > 1e-4
        else:
            # Presliding plus screw windup only: a few micrometres at most.
            assert 0.0 < ax.xt < 1.5 * wp.x.friction.static_N / wp.x.friction.sigma0_N_m


def test_sensors_quantised_and_deterministic():
    wt = Worktable(WorktableParams(seed=7))
    wt.reset((0.0123, -0.004))
    out1 = []
    for _ in range(200):
        out1.append(wt.measure())
        wt.step(0.3, -0.2)
    res = wt.params.x.scale_resolution_m
    pos = np.array([o[0] for o in out1])
    assert np.allclose(pos / res, np.round(pos / res), atol=1e-6)
    enc = wt.params.x.screw_lead_m / wt.params.x.encoder_counts_per_rev
    vel = np.array([o[1] for o in out1]) * 1e-3
    assert np.allclose(vel / enc, np.round(vel / enc), atol=1e-6)
    # The same seed after reset repeats sample for sample; another seed does not.
    wt.reset((0.0123, -0.004))
    out2 = []
    for _ in range(200):
        out2.append(wt.measure())
        wt.step(0.3, -0.2)
    assert out1 == out2
    wt3 = Worktable(WorktableParams(seed=8))
    wt3.reset((0.0123, -0.004))
    assert [wt3.measure() for _ in range(5)] != out1[:5]


def test_y_is_heavier_than_x():
    wp = WorktableParams()
    assert wp.y.table_mass_kg > wp.x.table_mass_kg
    assert wp.y.friction.coulomb_N > wp.x.friction.coulomb_N
