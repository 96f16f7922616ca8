"""
The stated tuning rule for the disturbance observer's Q-filter bandwidth g (``dob``).

Rule (docs/method.md): g is the largest value on a logarithmic grid up to one tenth of
the sampling rate (2 pi / (10 Ts)) for which

  * the linearised axis (two-mass plant with viscous friction, the drive's command delay
    and current-loop lag, full closed loop: P position loop on the table, PI velocity loop
    on the backward-difference encoder velocity, the DOB, zero-order hold) stays stable with
    the actuator gain halved or doubled (6 dB gain margin both ways), and
  * it stays stable with one more servo period of delay (delay margin one period), and
  * the force noise that encoder quantisation injects through the observer, m_n g times the
    velocity quantisation noise q / (Ts sqrt 6), is at most NOISE_FRACTION of the Coulomb
    friction (the noise must stay small against the thing the observer is there to cancel).

The rule looks only at stability and noise, never at friction errors, so it favours neither
the observer nor the pulse.
"""
from __future__ import annotations

import math

import numpy as np

from .controller import AxisGains
from .plant import AxisPlantParams

NOISE_FRACTION = 0.1
GRID_POINTS = 48
GAIN_CASES = (0.5, 1.0, 2.0)
EXTRA_DELAY_PERIODS = 1
G_MIN_RAD_S = 1.0
LIMIT_NOISE = 'encoder quantisation force noise <= 10 % of Coulomb friction'
LIMIT_MARGIN = "gain margin (x0.5 / x2) with the drive's delay and current loop"
LIMIT_DELAY = 'delay margin (one more servo period)'
LIMIT_CAP = 'one tenth of the sampling rate'


def _plant_matrices(p: AxisPlantParams, ts: float):
    """
    Discretise the two-mass axis with a zero-order hold.

    The current-loop lag is a fifth state when it has a bandwidth; input: the current command
    reaching the amplifier.
    """
    mm, mt = p.motor_mass_kg, p.table_mass_kg
    k, c = p.axial_stiffness_N_m, p.axial_damping_Ns_m
    bm = p.motor_viscous_Nms_rad * (2 * math.pi / p.screw_lead_m) ** 2
    bt = p.friction.sigma2_Ns_m
    kf = p.force_constant_N_A
    wcl = 2.0 * math.pi * p.current_loop_bandwidth_hz
    a = np.zeros((5, 5))
    a[:4, :4] = [[0, 1, 0, 0],
                 [-k / mm, -(c + bm) / mm, k / mm, c / mm],
                 [0, 0, 0, 1],
                 [k / mt, c / mt, -k / mt, -(c + bt) / mt]]
    b = np.zeros(5)
    if wcl > 0.0:
        a[1, 4] = kf / mm
        a[4, 4] = -wcl
        b[4] = wcl
        n = 5
    else:
        b[1] = kf / mm
        n = 4
    # Zero-order hold: expm of the augmented matrix gives Ad and Bd together.
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a[:n, :n] * ts
    m[:n, n] = b[:n] * ts
    from scipy.linalg import expm  # lazy: nodes start 0.3 s sooner
    e = expm(m)
    return e[:n, :n], e[:n, n]


def closed_loop_matrix(p: AxisPlantParams, gains: AxisGains, ts: float, g: float,
                       kappa: float = 1.0, extra_delay_periods: int = 0) -> np.ndarray:
    """One-period state transition of the linearised closed loop with the DOB."""
    ad, bd = _plant_matrices(p, ts)
    n_p = len(bd)
    kp, kv, ki = gains.position.p, gains.velocity.p, gains.velocity.i
    gt = g * ts
    alpha = gt / (1.0 + gt)
    cobs = gains.nominal_mass_kg * g / gains.force_constant_N_A
    use_dob = g > 0.0
    delay = p.command_delay_periods + extra_delay_periods
    # State: plant, previous encoder position, integral, DOB filter, previous command,
    # then the commands waiting in the delay line (oldest first).
    i0 = n_p
    n = n_p + 4 + delay

    def step(s):
        x = s[:n_p]
        xm_prev, integ, y, u_prev = s[i0], s[i0 + 1], s[i0 + 2], s[i0 + 3]
        line = s[i0 + 4:]
        v = (x[0] - xm_prev) / ts
        e_v = -kp * x[2] - v
        u = kv * e_v + integ
        y_new = y + alpha * (u_prev + cobs * v - y) if use_dob else 0.0
        if use_dob:
            u += y_new - cobs * v
        applied = line[0] if delay else u
        out = np.empty(n)
        out[:n_p] = ad @ x + bd * (kappa * applied)
        out[i0] = x[0]
        out[i0 + 1] = integ + ki * ts * e_v
        out[i0 + 2] = y_new
        out[i0 + 3] = u   # the observer uses the slave's own last command
        if delay:
            out[i0 + 4:i0 + 3 + delay] = line[1:]
            out[i0 + 3 + delay] = u
        return out

    return np.column_stack([step(col) for col in np.eye(n)])


def spectral_radius(p: AxisPlantParams, gains: AxisGains, ts: float, g: float,
                    kappa: float = 1.0, extra_delay: bool = False) -> float:
    """Largest closed-loop eigenvalue magnitude of the linearised axis with the DOB."""
    m = closed_loop_matrix(p, gains, ts, g, kappa, EXTRA_DELAY_PERIODS if extra_delay else 0)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def margin_failure(p: AxisPlantParams, gains: AxisGains, ts: float, g: float) -> str | None:
    """Return the margin the loop with bandwidth g fails, or None when it keeps both."""
    if not all(spectral_radius(p, gains, ts, g, kap) < 1.0 - 1e-9 for kap in GAIN_CASES):
        return LIMIT_MARGIN
    if not spectral_radius(p, gains, ts, g, 1.0, True) < 1.0 - 1e-9:
        return LIMIT_DELAY
    return None


def robustly_stable(p: AxisPlantParams, gains: AxisGains, ts: float, g: float) -> bool:
    return margin_failure(p, gains, ts, g) is None


def quantisation_force_noise_N(p: AxisPlantParams, gains: AxisGains, ts: float,
                               g: float) -> float:
    """
    Return the RMS force the observer adds from encoder quantisation: m_n g q / (Ts sqrt 6).

    The backward difference of two uniform quantisation errors has variance q^2 / 6.
    """
    q = p.screw_lead_m / p.encoder_counts_per_rev
    return gains.nominal_mass_kg * g * q / (ts * math.sqrt(6.0))


def noise_limit_N(p: AxisPlantParams) -> float:
    return NOISE_FRACTION * p.friction.coulomb_N


def tune_bandwidth(p: AxisPlantParams, gains: AxisGains, ts: float) -> tuple[float, str]:
    """(g in rad/s, the limit that bounded it) by the rule above."""
    g_max = 2.0 * math.pi / (10.0 * ts)
    best, why = 0.0, 'no bandwidth passed the stability test'
    for g in np.geomspace(G_MIN_RAD_S, g_max, GRID_POINTS):
        g = float(g)
        if quantisation_force_noise_N(p, gains, ts, g) > noise_limit_N(p):
            why = LIMIT_NOISE
            break
        failed = margin_failure(p, gains, ts, g)
        if failed:
            why = failed
            break
        best = g
        why = LIMIT_CAP
    return best, why


def observer_bandwidth_rad_s(config) -> tuple[float, float]:
    """Per-axis g: the configured value, or the rule's choice when it is 0."""
    fixed = config.controller.observer.bandwidth_rad_s
    if fixed > 0.0:
        return fixed, fixed
    ts = config.controller.sample_period_s
    out = []
    for a in ('x', 'y'):
        p, gains = config.plant.axis(a), config.controller.axis(a)
        key = (repr(p), repr(gains), ts)
        if key not in _RULE_CACHE:
            _RULE_CACHE[key] = tune_bandwidth(p, gains, ts)
        out.append(_RULE_CACHE[key][0])
    return out[0], out[1]


_RULE_CACHE: dict = {}
