"""
Fitting a control's law to learned functions (issue 20, "fitted"; docs/method-controls.md).

The pulse laws (SINUMERIK, HEIDENHAIN, Fagor) are fitted by least squares of their velocity
pulse to the learned trapezoidal pulse A(a), T(a), sampled at the servo period, jointly
over a grid of reverse accelerations spanning the learning's range and over the axes' learned
functions (the control holds one set). Each law is linear in its amplitude parameters, so
those come from linear least squares on a grid of its time parameters. ISG's table comes from
the learned feed-forward: half the learned current swing at the velocity a circle of the test
radius has at that reverse acceleration, and the linear build-up closest to the learned
exponential one. Pure numpy; no machine runs here.
"""
from __future__ import annotations

from dataclasses import replace
import itertools
import math

import numpy as np
from scipy.optimize import nnls

from . import controls
from .compensation import trapezoid_value
from .controls import (FagorParams, HeidenhainParams, IsgParams, MM, MM_MIN,
                       SinumerikParams)

GRID_POINTS = 16          # reverse accelerations of the fit, log-spaced over the range
WINDOW_S = (-0.15, 0.35)  # the waveforms compared, around the reversal


def acceleration_grid(a_min_m_s2: float, a_max_m_s2: float, n: int = GRID_POINTS):
    return np.geomspace(a_min_m_s2, a_max_m_s2, n)


def _times(ts: float) -> np.ndarray:
    """Return t = (j - k + 1) Ts over the window: the law's own sampling of a pulse."""
    return np.arange(round(WINDOW_S[0] / ts), round(WINDOW_S[1] / ts) + 1) * ts


def target_pulses(pulses, grid, rise_time_s: float, ts: float) -> np.ndarray:
    """Return the learned pulses [function set, a, t] (m/s); ``pulses``: ((A(a), T(a)), ...)."""
    t = _times(ts)
    out = np.zeros((len(pulses), len(grid), t.size))
    for i, (amp, dur) in enumerate(pulses):
        for j, a in enumerate(grid):
            A, T = max(float(amp(a)), 0.0), max(float(dur(a)), 0.0)
            out[i, j] = [trapezoid_value(x, A, T, rise_time_s) for x in t]
    return out


def _unit_law(control, p, a, t):
    return controls.pulse_m_s(control, p, a, 1, t)


def residual(control: str, p, target: np.ndarray, grid, ts: float) -> float:
    """Return the relative squared residual of the law ``p`` against the target pulses."""
    t = _times(ts)
    law = np.array([_unit_law(control, p, a, t) for a in grid])
    return float(((target - law[None]) ** 2).sum() / max((target ** 2).sum(), 1e-30))


# -- SINUMERIK ---------------------------------------------------------------------------
def characteristic_basis(a, a1, a2, a3) -> np.ndarray:
    """Return the columns (of dn_max, of dn_min) of the characteristic at accelerations a."""
    a = np.asarray(a, dtype=float)
    g1 = np.where(a < a1, a / a1, np.where(a <= a2, 1.0, np.where(
        a < a3, 1.0 - (a - a2) / (a3 - a2), 0.0)))
    g2 = np.where((a > a2) & (a < a3), (a - a2) / (a3 - a2), np.where(a >= a3, 1.0, 0.0))
    return np.stack([g1, g2], axis=1)


def fit_characteristic(a_points, dn_points, lo: float, hi: float, candidates: int = 18):
    """
    Return (a1, a2, a3, dn_max, dn_min) closest to the points (a, dn) in least squares.

    The break points from log-spaced candidates over [lo, hi]; dn_max, dn_min >= 0 by
    non-negative least squares for each triple (the characteristic is linear in them).
    """
    a = np.asarray(a_points, dtype=float)
    dn = np.asarray(dn_points, dtype=float)
    cand = np.geomspace(lo, hi, candidates)
    best = (math.inf, None)
    for a1, a2, a3 in itertools.combinations(cand, 3):
        coef, r = nnls(characteristic_basis(a, a1, a2, a3), dn)
        if r < best[0] - 1e-15:
            best = (r, (float(a1), float(a2), float(a3), float(coef[0]), float(coef[1])))
    return best[1]


def fit_sinumerik(target, grid, ts: float, base: SinumerikParams | None = None):
    """Return the SINUMERIK parameters closest to the target pulses, and dn(a) per point."""
    t = _times(ts)
    best = (math.inf, None, None)
    for tau in np.geomspace(0.001, 0.15, 60):
        e = np.where((t > 0.0) & (t <= controls.DECAY_END_TIME_CONSTANTS * tau),
                     np.exp(-np.clip(t, 0.0, None) / tau), 0.0)
        ee = float(e @ e)
        dn = target @ e / ee                       # [set, a], m/s
        r = float((target ** 2).sum() - (dn ** 2).sum() * ee)
        if r < best[0]:
            best = (r, tau, dn)
    _, tau, dn = best
    a_pts = np.tile(grid, dn.shape[0])
    dn_pts = np.clip(dn.ravel(), 0.0, None) / MM_MIN
    a1, a2, a3, dmax, dmin = fit_characteristic(a_pts, dn_pts, grid[0] / 2.0, grid[-1] * 2.0)
    p = replace(base or SinumerikParams(), FRICT_COMP_ADAPT_ENABLE=True,
                FRICT_COMP_CONST_MAX_mm_min=dmax, FRICT_COMP_CONST_MIN_mm_min=dmin,
                FRICT_COMP_TIME_s=float(tau), FRICT_COMP_ACCEL1_m_s2=a1,
                FRICT_COMP_ACCEL2_m_s2=a2, FRICT_COMP_ACCEL3_m_s2=a3)
    return p, (a_pts, dn_pts)


# -- HEIDENHAIN --------------------------------------------------------------------------
def fit_heidenhain(target, grid, ts: float, reference_acceleration_m_s2: float,
                   base: HeidenhainParams | None = None) -> HeidenhainParams:
    """Return the HEIDENHAIN parameters closest to the target pulses (compRefAcc given)."""
    t = _times(ts)
    y = target.reshape(-1)
    best = (math.inf, None)
    unit = HeidenhainParams(compStrength_mm=1.0)
    for w in np.geomspace(0.005, 0.3, 30):
        for off in np.linspace(-60.0, 60.0, 25):
            p = replace(unit, compWidth_s=float(w), compTimeOffset_mm_min=float(off))
            q = np.array([_unit_law('heidenhain', p, a, t) for a in grid])   # area 1 mm
            cols = np.stack([np.tile(q, (target.shape[0], 1, 1)).reshape(-1),
                             np.tile(q * grid[:, None], (target.shape[0], 1, 1)).reshape(-1)],
                            axis=1)
            coef, *_ = np.linalg.lstsq(cols, y, rcond=None)
            r = float(((cols @ coef - y) ** 2).sum())
            if r < best[0]:
                best = (r, (float(w), float(off), float(coef[0]), float(coef[1])))
    w, off, c0, c1 = best[1]
    ref = float(reference_acceleration_m_s2)
    # S(a) = c0 + c1 a = Strength + FFAdjust (1 - a / RefAcc)
    ff = -c1 * ref
    strength = c0 + c1 * ref
    return replace(base or HeidenhainParams(), compStrength_mm=float(np.clip(strength, 0, 1)),
                   compWidth_s=w, compTimeOffset_mm_min=off, compRefAcc_m_s2=ref,
                   compFFAdjust_mm=float(np.clip(ff, -1.0, 1.0)))


# -- Fagor -------------------------------------------------------------------------------
def fit_fagor(target, grid, ts: float, base: FagorParams | None = None) -> FagorParams:
    """Return Fagor's amplitude, duration and shape closest to the target pulses."""
    t = _times(ts)
    best = (math.inf, None)
    for exponential in (True, False):
        for ms in np.arange(1.0, 100.5, 1.0):
            p = FagorParams(BAKANOUT_mm_min=1.0, BAKTIME_ms=float(ms),
                            ACTBAKAN_exponential=exponential)
            q = _unit_law('fagor', p, 0.0, t)        # the same at every acceleration
            qq = float(q @ q)
            amp = float((target @ q).sum() / (qq * target.shape[0] * target.shape[1]))
            r = float(((target - amp * q) ** 2).sum())
            if r < best[0]:
                best = (r, (max(amp, 0.0), float(ms), exponential))
    amp, ms, exponential = best[1]
    return replace(base or FagorParams(), BAKANOUT_mm_min=min(amp, 6000.0), BAKTIME_ms=ms,
                   ACTBAKAN_exponential=exponential)


# -- ISG ---------------------------------------------------------------------------------
def ramp_for_exponential(build_up_m: float) -> float:
    """Return the linear build-up travel closest to 1 - exp(-s / D) in least squares."""
    if build_up_m <= 0.0:
        return 0.0
    s = np.linspace(0.0, 10.0 * build_up_m, 2001)
    target = 1.0 - np.exp(-s / build_up_m)
    ratios = np.linspace(0.2, 6.0, 581)
    errs = [((np.minimum(s / (r * build_up_m), 1.0) - target) ** 2).sum() for r in ratios]
    return float(ratios[int(np.argmin(errs))] * build_up_m)


def fit_isg(feedforward, grid, radius_m: float, base: IsgParams | None = None,
            points: int = 8) -> IsgParams:
    """
    Return ISG's table from the learned feed-forward ((swing(a), build-up(a)), ...).

    The current at a velocity is half the learned swing (the friction current the
    feed-forward settles to) at the reverse acceleration a circle of ``radius_m`` has at that
    velocity (a = v^2 / R), averaged over the function sets; the build-up travel is the ramp
    closest to the learned exponential build-up at the grid's geometric middle.
    """
    a = np.geomspace(grid[0], grid[-1], points)
    v_mm_min = np.sqrt(a * radius_m) / MM_MIN
    current = np.mean([[0.5 * max(float(s(x)), 0.0) for x in a] for s, _ in feedforward],
                      axis=0)
    mid = math.sqrt(grid[0] * grid[-1])
    d = float(np.mean([max(float(b(mid)), 0.0) for _, b in feedforward]))
    travel = int(round(ramp_for_exponential(d) / 1.0e-7))
    return replace(base or IsgParams(), table_velocities_mm_min=[float(v) for v in v_mm_min],
                   table_currents_A=[float(c) for c in current],
                   P_COMP_00043_build_up_travel_0_1um=min(travel, 100000))


def area_mm(pulse_m_s: np.ndarray, ts: float) -> float:
    return float(np.sum(pulse_m_s) * ts / MM)
