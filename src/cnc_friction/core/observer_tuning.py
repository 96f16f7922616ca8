"""The stated tuning rule for the disturbance observer's Q-filter bandwidth g.

Rule (docs/method.md): g is the largest value on a logarithmic grid up to one tenth of
the sampling rate (2 pi / (10 Ts)) for which the linearised axis (two-mass plant with
viscous friction, full closed loop: P position loop on the table, PI velocity loop on the
backward-difference encoder velocity, DOB, zero-order hold) stays stable

  * with the actuator gain halved or doubled (6 dB gain margin both ways), and
  * with one more servo period of delay in the loop,

and the current ripple that encoder quantisation injects through the observer
(m_n g / K_F times the velocity quantisation noise, q / (Ts sqrt 6)) stays below 1 % of
the current limit. The rule looks only at stability and noise, never at friction errors,
so it favours neither the observer nor the pulse.
"""
from __future__ import annotations

import math


import numpy as np
from scipy.linalg import expm

from .controller import AxisGains
from .plant import AxisPlantParams

RIPPLE_FRACTION = 0.01
GRID_POINTS = 48
GAIN_CASES = (0.5, 1.0, 2.0)


def _plant_matrices(p: AxisPlantParams, ts: float):
    mm, mt = p.motor_mass_kg, p.table_mass_kg
    k, c = p.axial_stiffness_N_m, p.axial_damping_Ns_m
    bm = p.motor_viscous_Nms_rad * (2 * math.pi / p.screw_lead_m) ** 2
    bt = p.friction.sigma2_Ns_m
    a = np.array([[0, 1, 0, 0],
                  [-k / mm, -(c + bm) / mm, k / mm, c / mm],
                  [0, 0, 0, 1],
                  [k / mt, c / mt, -k / mt, -(c + bt) / mt]], dtype=float)
    b = np.array([0, p.force_constant_N_A / mm, 0, 0], dtype=float)
    # Zero-order hold: expm of the augmented matrix gives Ad and Bd together.
    m = np.zeros((5, 5))
    m[:4, :4] = a * ts
    m[:4, 4] = b * ts
    e = expm(m)
    return e[:4, :4], e[:4, 4]


def spectral_radius(p: AxisPlantParams, gains: AxisGains, ts: float, g: float,
                    kappa: float = 1.0, extra_delay: bool = False) -> float:
    """Largest closed-loop eigenvalue magnitude of the linearised axis with the DOB."""
    ad, bd = _plant_matrices(p, ts)
    kp, kv, ki = gains.position.p, gains.velocity.p, gains.velocity.i
    gt = g * ts
    alpha = gt / (1.0 + gt)
    cobs = gains.nominal_mass_kg * g / gains.force_constant_N_A
    use_dob = g > 0.0
    # State: plant(4), previous encoder position, integral, DOB filter, previous current,
    # and (with extra delay) the current waiting one more period.
    n = 9 if extra_delay else 8

    def step(s):
        x = s[:4]
        xm_prev, integ, y, u_prev = s[4], s[5], s[6], s[7]
        v = (x[0] - xm_prev) / ts
        e_v = -kp * x[2] - v
        u = kv * e_v + integ
        y_new = y + alpha * (u_prev + cobs * v - y) if use_dob else 0.0
        if use_dob:
            u += y_new - cobs * v
        applied = s[8] if extra_delay else u
        out = np.empty(n)
        out[:4] = ad @ x + bd * (kappa * applied)
        out[4] = x[0]
        out[5] = integ + ki * ts * e_v
        out[6] = y_new
        out[7] = applied  # the observer sees the current that reached the amplifier
        if extra_delay:
            out[8] = u
        return out

    m = np.column_stack([step(col) for col in np.eye(n)])
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def robustly_stable(p: AxisPlantParams, gains: AxisGains, ts: float, g: float) -> bool:
    cases = [(kap, False) for kap in GAIN_CASES] + [(1.0, True)]
    return all(spectral_radius(p, gains, ts, g, kap, d) < 1.0 - 1e-9 for kap, d in cases)


def quantisation_ripple_A(p: AxisPlantParams, gains: AxisGains, ts: float, g: float) -> float:
    q = p.screw_lead_m / p.encoder_counts_per_rev
    return gains.nominal_mass_kg * g / gains.force_constant_N_A * q / (ts * math.sqrt(6.0))


def tune_bandwidth(p: AxisPlantParams, gains: AxisGains, ts: float) -> tuple[float, str]:
    """(g in rad/s, the reason that bounded it) by the rule above."""
    g_max = 2.0 * math.pi / (10.0 * ts)
    best, why = 0.0, "no bandwidth passed the stability test"
    for g in np.geomspace(10.0, g_max, GRID_POINTS):
        g = float(g)
        if quantisation_ripple_A(p, gains, ts, g) > RIPPLE_FRACTION * gains.current_limit_A:
            why = "current ripple from encoder quantisation"
            break
        if not robustly_stable(p, gains, ts, g):
            why = "stability margin (gain x0.5/x2 or one more period of delay)"
            break
        best = g
        why = "one tenth of the sampling rate"
    return best, why




def observer_bandwidth_rad_s(config) -> tuple[float, float]:
    """Per-axis g: the configured value, or the rule's choice when it is 0."""
    fixed = config.controller.observer.bandwidth_rad_s
    if fixed > 0.0:
        return fixed, fixed
    ts = config.controller.sample_period_s
    out = []
    for a in ("x", "y"):
        p, gains = config.plant.axis(a), config.controller.axis(a)
        key = (repr(p), repr(gains), ts)
        if key not in _RULE_CACHE:
            _RULE_CACHE[key] = tune_bandwidth(p, gains, ts)
        out.append(_RULE_CACHE[key][0])
    return out[0], out[1]


_RULE_CACHE: dict = {}
