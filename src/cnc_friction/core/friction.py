"""
LuGre friction with an exact bristle update, and its slow drift with time.

The bristle equation dz/dt = v - sigma0 |v| z / g(v) is stiffest at high speed, where
explicit Euler at a millisecond step diverges. Holding v over a substep it is linear in z
with the exact solution z(h) = z_ss + (z0 - z_ss) exp(-sigma0 |v| h / g(v)), which is
stable for any step and is what the plant integrates.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from .params import param


@dataclass
class LuGreParams:
    """Table-side (guideway) friction, LuGre model (Canudas de Wit et al., 1995)."""

    coulomb_N: float = param(16.5, 'Coulomb friction force Fc', 0.0, 1000.0)
    static_N: float = param(21.5, 'static (break-away) friction force Fs, >= Fc', 0.0, 1500.0)
    stribeck_velocity_m_s: float = param(1.0e-3, 'Stribeck velocity vs', 1.0e-5, 0.1)
    stribeck_exponent: float = param(2.0, 'Stribeck curve exponent delta', 0.5, 4.0)
    sigma0_N_m: float = param(5.0e6, 'bristle (presliding) stiffness sigma0', 1.0e4, 1.0e9)
    sigma1_Ns_m: float = param(2.4e4, 'bristle damping sigma1 at rest; fades as '
                               'exp(-(v/vs)^2) with speed to keep the model passive',
                               0.0, 1.0e6)
    sigma2_Ns_m: float = param(100.0, 'viscous friction coefficient sigma2', 0.0, 1.0e4)
    negative_direction_scale: float = param(
        1.0, 'multiplier on Fc and Fs while the table moves in the negative direction '
        '(friction that differs by direction: a preload, a load or wear on one side)',
        0.0, 5.0)


@dataclass
class FrictionDriftParams:
    """
    Slow, deterministic change of friction with time: warm-up, wear, explicit steps.

    Multipliers act on (Fc, Fs) and on sigma2; a user changes ``step_*`` on the running
    plant to make the friction jump, which is the case the paper's relearning is for.
    """

    warmup_coulomb_reduction: float = param(
        0.0, 'fraction by which Fc and Fs fall from cold to warm (0 = no warm-up)', 0.0, 0.9)
    warmup_viscous_reduction: float = param(
        0.0, 'fraction by which sigma2 falls from cold to warm', 0.0, 0.9)
    warmup_time_constant_s: float = param(1800.0, 'warm-up time constant', 1.0, 1.0e6)
    wear_per_m: float = param(
        0.0, 'relative change of Fc and Fs per metre travelled (negative: wear-in)',
        -0.5, 0.5)
    step_coulomb_scale: float = param(1.0, 'explicit multiplier on Fc and Fs', 0.0, 5.0)
    step_viscous_scale: float = param(1.0, 'explicit multiplier on sigma2', 0.0, 5.0)

    def coulomb_multiplier(self, time_s: float, travel_m: float) -> float:
        warm = 1.0 - self.warmup_coulomb_reduction * (
            1.0 - math.exp(-time_s / self.warmup_time_constant_s))
        return max(0.0, self.step_coulomb_scale * warm * (1.0 + self.wear_per_m * travel_m))

    def viscous_multiplier(self, time_s: float) -> float:
        warm = 1.0 - self.warmup_viscous_reduction * (
            1.0 - math.exp(-time_s / self.warmup_time_constant_s))
        return max(0.0, self.step_viscous_scale * warm)


def stribeck_force_N(v_m_s: float, p: LuGreParams, coulomb_scale: float = 1.0,
                     viscous_scale: float = 1.0) -> float:
    """Steady-state LuGre friction: sign(v) g(v) + sigma2 v (the Stribeck curve)."""
    g = coulomb_scale * (p.coulomb_N + (p.static_N - p.coulomb_N) * math.exp(
        -abs(v_m_s / p.stribeck_velocity_m_s) ** p.stribeck_exponent))
    return math.copysign(g, v_m_s) * (v_m_s != 0.0) + viscous_scale * p.sigma2_Ns_m * v_m_s


def lugre_substep(z: float, v: float, h: float, fc: float, fs: float, vs: float,
                  sigma0: float, sigma1: float, sigma2: float) -> tuple[float, float]:
    """
    One exact bristle update with v held over h (Stribeck exponent 2).

    Returns (z_new, friction force). Used by the tests as the reference; the plant
    inlines the same arithmetic for speed.
    """
    r = v / vs
    s = math.exp(-r * r)
    g = fc + (fs - fc) * s
    av = abs(v)
    ah = sigma0 * av * h / g if g > 0.0 else 0.0
    if ah < 1e-12:
        z_new = z + v * h
    else:
        z_ss = g / sigma0 if v > 0.0 else -g / sigma0
        z_new = z_ss + (z - z_ss) * math.exp(-ah)
    force = sigma0 * z_new + sigma1 * s * (z_new - z) / h + sigma2 * v
    return z_new, force


def dahl_substep(z: float, v: float, h: float, fc: float, sigma0: float) -> float:
    """
    One exact bristle update of the motor-side Dahl friction (LuGre with Fs = Fc) over h.

    Returns the new bristle state z (force sigma0 z). The plant inlines the same arithmetic
    for speed.
    """
    ah = sigma0 * abs(v) * h / fc
    if ah < 1e-12:
        return z + v * h
    z_ss = fc / sigma0 if v > 0.0 else -fc / sigma0
    return z_ss + (z - z_ss) * math.exp(-ah)


def model_friction_along_N(velocity_m_s, axis, sample_period_s: float, substeps: int = 4,
                           coulomb_scale: float = 1.0, viscous_scale: float = 1.0):
    """
    Return the plant's own friction (table LuGre plus motor Dahl) driven by a velocity command.

    Per servo sample, the mean over ``substeps`` of the force the friction models would exert
    if the axis moved exactly as commanded, starting relaxed. ``axis`` is an
    AxisPlantParams. The current feed-forward K_F^-1 times this is what no learned
    feed-forward can improve on by knowing the friction better: the bound of the report's
    residual table (docs/method-beyond.md).
    """
    f = axis.friction
    fc, fs = f.coulomb_N * coulomb_scale, f.static_N * coulomb_scale
    s2 = f.sigma2_Ns_m * viscous_scale
    two_pi_lead = 2.0 * math.pi / axis.screw_lead_m
    m_fc = axis.motor_coulomb_torque_Nm * two_pi_lead
    m_s0 = m_fc / axis.motor_presliding_m if m_fc > 0.0 else 0.0
    m_b = axis.motor_viscous_Nms_rad * two_pi_lead ** 2
    v = [float(x) for x in velocity_m_s]
    h = sample_period_s / substeps
    z = zm = 0.0
    out = []
    for k, v0 in enumerate(v):
        v1 = v[k + 1] if k + 1 < len(v) else v0
        total = 0.0
        for j in range(substeps):
            vj = v0 + (v1 - v0) * (j + 0.5) / substeps
            d = f.negative_direction_scale if vj < 0.0 else 1.0
            z, ft = lugre_substep(z, vj, h, fc * d, fs * d, f.stribeck_velocity_m_s,
                                  f.sigma0_N_m, f.sigma1_Ns_m, s2)
            if m_fc > 0.0:
                zm = dahl_substep(zm, vj, h, m_fc, m_s0)
            total += ft + m_s0 * zm + m_b * vj
        out.append(total / substeps)
    return out
