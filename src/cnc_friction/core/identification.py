"""
Stage 1 of the fit: inverse dynamics, linear least squares (IDIM-LS), on one axis's traces.

The rigid axis F = m a + Fv v + Fc sign(v) + F0 is linear in its parameters: the
equivalent mass m, the viscous coefficient Fv, the Coulomb level Fc and an offset F0 (the
direction asymmetry: the Coulomb level is Fc + F0 moving positive, Fc - F0 moving negative).
As the standard practice does (Gautier's IDIM-LS), the position is low-pass filtered
forwards and backwards (no phase), differentiated by central differences, the force filtered
by the same filter (parallel filtering), and both decimated; samples near a reversal, where
the filter smears the sign change and where presliding and Stribeck act, are left out.
docs/method-fit.md gives the equations.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy import signal

CUTOFF_HZ = 50.0
FILTER_ORDER = 4
# Decimated to about this many samples per filter cutoff period (Nyquist with margin).
SAMPLES_PER_CUTOFF = 5.0
# Samples slower than this fraction of the peak speed are left out (presliding, Stribeck).
MIN_SPEED_FRACTION = 0.05
# ... and those within this many cutoff periods of a reversal (the filter's settling).
REVERSAL_GUARD_PERIODS = 4.0
NAMES = ('mass_kg', 'viscous_Ns_m', 'coulomb_N', 'offset_N')


@dataclass
class IdimResult:
    """The IDIM-LS estimate with its standard deviations and fit measures."""

    mass_kg: float
    viscous_Ns_m: float
    coulomb_N: float
    offset_N: float
    std: dict                          # name -> one standard deviation
    relative_force_error: float        # ||F - W theta|| / ||F|| on the samples used
    condition_number: float            # of the column-scaled regressor
    samples: int
    cutoff_hz: float
    decimation: int
    covariance: np.ndarray = field(repr=False, default=None)
    delay_s: float = 0.0

    @property
    def coulomb_positive_N(self) -> float:
        """Return the Coulomb level moving in the positive direction, Fc + F0."""
        return self.coulomb_N + self.offset_N

    @property
    def coulomb_negative_N(self) -> float:
        """Return the Coulomb level moving in the negative direction, Fc - F0 (a magnitude)."""
        return self.coulomb_N - self.offset_N

    def direction_std(self) -> tuple[float, float]:
        """Return one standard deviation of (Fc + F0, Fc - F0), from the covariance."""
        c = self.covariance
        return (math.sqrt(max(0.0, c[2, 2] + c[3, 3] + 2.0 * c[2, 3])),
                math.sqrt(max(0.0, c[2, 2] + c[3, 3] - 2.0 * c[2, 3])))

    @property
    def theta(self) -> np.ndarray:
        return np.array([self.mass_kg, self.viscous_Ns_m, self.coulomb_N, self.offset_N])

    def as_dict(self) -> dict:
        pos_std, neg_std = self.direction_std()
        return {**{n: float(v) for n, v in zip(NAMES, self.theta)},
                'coulomb_positive_N': self.coulomb_positive_N,
                'coulomb_negative_N': self.coulomb_negative_N,
                'std': {**self.std, 'coulomb_positive_N': pos_std,
                        'coulomb_negative_N': neg_std},
                'relative_force_error': self.relative_force_error,
                'condition_number': self.condition_number, 'samples': self.samples,
                'cutoff_hz': self.cutoff_hz, 'decimation': self.decimation,
                'delay_s': self.delay_s}


def _lowpass(x: np.ndarray, cutoff_hz: float, sample_period_s: float) -> np.ndarray:
    nyquist_hz = 0.5 / sample_period_s
    if cutoff_hz >= nyquist_hz:
        return np.asarray(x, dtype=float)
    sos = signal.butter(FILTER_ORDER, cutoff_hz / nyquist_hz, output='sos')
    return signal.sosfiltfilt(sos, x)


def filtered_motion(trace, cutoff_hz: float = CUTOFF_HZ, delay_s: float = 0.0):
    """
    Return (velocity, acceleration, force) of ``trace``: filtered, differentiated, full rate.

    ``delay_s``: how long the recorded force takes to act (a commanded current reaches the
    motor through the drive's delay and current loop); the force is taken that much later,
    else the delay shows as a viscous term of -m tau w^2 at a motion of frequency w.
    """
    ts = trace.sample_period_s
    x = _lowpass(trace.position_m, cutoff_hz, ts)
    v = np.gradient(x, ts)
    a = np.gradient(v, ts)
    f = trace.force_N
    if delay_s:
        t = np.arange(len(f)) * ts
        f = np.interp(t - delay_s, t, f)
    return v, a, _lowpass(f, cutoff_hz, ts)


def drive_delay_s(axis, sample_period_s: float) -> float:
    """
    Return the delay of the force behind a commanded current in the emulated drive.

    ``command_delay_periods`` plus half a period of hold, plus the current loop's lag
    1 / (2 pi f) at low frequency; ``axis`` is an AxisPlantParams.
    """
    lag = (1.0 / (2.0 * math.pi * axis.current_loop_bandwidth_hz)
           if axis.current_loop_bandwidth_hz > 0.0 else 0.0)
    return (axis.command_delay_periods + 0.5) * sample_period_s + lag


def regressor(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Return W with F = W theta, theta = (m, Fv, Fc, F0)."""
    return np.column_stack([a, v, np.sign(v), np.ones_like(v)])


def _kept_samples(v: np.ndarray, sample_period_s: float, cutoff_hz: float) -> np.ndarray:
    """Mask of the samples IDIM uses: fast enough, away from every reversal and the ends."""
    peak = float(np.max(np.abs(v)))
    fast = np.abs(v) > MIN_SPEED_FRACTION * peak
    moving = np.flatnonzero(fast)
    keep = fast.copy()
    guard = int(math.ceil(REVERSAL_GUARD_PERIODS / cutoff_hz / sample_period_s))
    # The filter's start and end transients, and the one-sided differences there.
    keep[:guard] = False
    keep[-guard:] = False
    if moving.size < 2:
        return keep
    # A reversal: the sign differs between successive fast samples.
    flips = moving[1:][np.sign(v[moving[1:]]) != np.sign(v[moving[:-1]])]
    for k in flips:
        keep[max(0, k - guard):k + guard] = False
    return keep


def idim_ls(traces, cutoff_hz: float = CUTOFF_HZ, delay_s: float = 0.0) -> IdimResult:
    """
    Return the IDIM-LS estimate over ``traces`` (core.trace.Trace), stacked.

    ``delay_s``: the drive's delay of the force behind the trace's (commanded) force.

    Raises ValueError when too few samples remain or the regressor is rank deficient.
    """
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
        raise ValueError(f'cutoff must be finite and > 0 Hz, got {cutoff_hz!r}')
    rows, ys = [], []
    decimation = 1
    for tr in traces:
        ts = tr.sample_period_s
        v, a, f = filtered_motion(tr, cutoff_hz, delay_s)
        decimation = max(1, int(1.0 / (SAMPLES_PER_CUTOFF * cutoff_hz * ts)))
        keep = _kept_samples(v, ts, cutoff_hz)
        idx = np.arange(0, len(v), decimation)
        idx = idx[keep[idx]]
        rows.append(regressor(v[idx], a[idx]))
        ys.append(f[idx])
    w = np.vstack(rows)
    y = np.concatenate(ys)
    p = w.shape[1]
    if w.shape[0] < 4 * p:
        raise ValueError(f'only {w.shape[0]} samples left after the speed and reversal '
                         'guards: the trace moves too little for IDIM-LS')
    scale = np.linalg.norm(w, axis=0)
    if np.any(scale == 0.0):
        raise ValueError('a regressor column is zero: the trace does not excite '
                         + ', '.join(n for n, s in zip(NAMES, scale) if s == 0.0))
    ws = w / scale
    cond = float(np.linalg.cond(ws))
    theta_s, *_ = np.linalg.lstsq(ws, y, rcond=None)
    theta = theta_s / scale
    r = y - w @ theta
    dof = max(1, w.shape[0] - p)
    sigma2 = float(r @ r) / dof
    cov = sigma2 * np.linalg.inv(w.T @ w)
    std = {n: float(math.sqrt(max(0.0, cov[i, i]))) for i, n in enumerate(NAMES)}
    return IdimResult(*[float(t) for t in theta], std,
                      float(np.linalg.norm(r) / np.linalg.norm(y)), cond, int(w.shape[0]),
                      float(cutoff_hz), decimation, cov, float(delay_s))


def idim_force_N(result: IdimResult, trace) -> np.ndarray:
    """
    Return the linear model's force along ``trace`` at its full rate (filtered motion).

    Below the speed IDIM leaves out the model knows no direction: its Coulomb term is zero
    there, the fairest a rigid model can do at rest, rather than the sign of the noise.
    """
    v, a, _ = filtered_motion(trace, result.cutoff_hz)
    w = regressor(v, a)
    # The model gives the force that acts; the trace records it a drive's delay earlier.
    if result.delay_s:
        t = np.arange(len(v)) * trace.sample_period_s
        w = np.column_stack([np.interp(t + result.delay_s, t, c) for c in w.T])
    w[np.abs(v) <= MIN_SPEED_FRACTION * float(np.max(np.abs(v))), 2] = 0.0
    return w @ result.theta


def relative_error(estimate, measured) -> float:
    """Return ||estimate - measured|| / ||measured||."""
    measured = np.asarray(measured, dtype=float)
    norm = float(np.linalg.norm(measured))
    return float(np.linalg.norm(np.asarray(estimate) - measured) / norm) if norm else math.inf


def filtered_relative_error(estimate, measured, sample_period_s: float,
                            cutoff_hz: float = CUTOFF_HZ) -> float:
    """
    Return the relative error of ``estimate`` against ``measured``, both low-passed.

    A drive's force trace carries the servo's answer to the quantised feedback, well above
    the friction's frequencies; neither a rigid model nor a twin without the same noise
    sample can follow it, so forces are compared below the IDIM cutoff.
    """
    return relative_error(_lowpass(np.asarray(estimate, dtype=float), cutoff_hz,
                                   sample_period_s),
                          _lowpass(np.asarray(measured, dtype=float), cutoff_hz,
                                   sample_period_s))
