"""
Friction compensation performance indicators, evaluation functions and circular tests.

Reconstructions of the paper's lost equations (Feng et al. 2015, Sections 2, 3 and 5); the
formulas and conventions are written out in docs/method-indicators.md.

- Monitoring window of a reversal: N = round(Tm / Ts) samples from the reversal's sample
  index, clipped at the record's end.
- Monitoring time Tm (Section 4.1, reconstructed): t3 - t0, from the reversal to the moment
  the uncompensated friction error has disappeared (last sample above a tenth of its peak),
  measured on the uncompensated motion; every method is then judged over that same Tm.
- Evaluation function J = sqrt(mean(e^2)) over the window (equal to the RMS indicator).
- Pulse duration learning evaluation function J_D = max|e| + mean|e| over the window.
- The eight indicators: per reversing axis, peak |contour error|, peak |e|, RMS e, mean |e|.

Everything is SI inside (metres, seconds); dictionaries meant for people report micrometres
in keys ending in ``_um``. No ROS imports here.
"""
from __future__ import annotations

import math

import numpy as np

from .contour import contour_error_circle_m, contour_error_path_m
from .record import AXES, ServoRecord

M_TO_UM = 1e6

# Keys of one window's indicators (and of the pooled per-axis values).
WINDOW_KEYS = (
    'contour_error_peak_um',
    'tracking_error_abs_peak_um',
    'tracking_error_rms_um',
    'tracking_error_abs_mean_um',
    'J_um',
    'JD_um',
)
# The four indicators per axis that other programs read from motion_indicators().
INDICATOR_KEYS = (
    'contour_error_peak_um',
    'tracking_error_abs_peak_um',
    'tracking_error_rms_um',
    'tracking_error_abs_mean_um',
)
PEAK_KEYS = INDICATOR_KEYS[:2]   # the two peaks among them
CONTOUR_MODES = ('circle', 'path', None)
# Where the reconstructed Tm is looked for (longer than any friction episode of the
# paper's motions) and the fraction of the peak below which the error has disappeared.
TM_SEARCH_WINDOW_S = 0.4
TM_DECAY_FRACTION = 0.1


# --------------------------------------------------------------------------------------------
# Monitoring window and evaluation functions
# --------------------------------------------------------------------------------------------

def monitoring_samples(monitoring_time_s: float, sample_period_s: float) -> int:
    """N = round(Tm / Ts), rounding halves up so the result does not depend on parity."""
    if not (monitoring_time_s > 0.0 and sample_period_s > 0.0):
        raise ValueError('monitoring time and sample period must be positive')
    n = int(math.floor(monitoring_time_s / sample_period_s + 0.5))
    if n < 1:
        raise ValueError(f'monitoring time {monitoring_time_s} s is shorter than half a sample')
    return n


def reconstructed_monitoring_time_s(record: ServoRecord, axis: str,
                                    search_window_s: float = TM_SEARCH_WINDOW_S,
                                    fraction: float = TM_DECAY_FRACTION) -> float:
    """
    Return Tm = t3 - t0 of the uncompensated ``record`` (docs/method-indicators.md).

    From a reversal of ``axis`` to the last sample where |e| exceeds ``fraction`` of its peak,
    the longest over the axis' reversals; NaN without reversals.
    """
    ts = record.sample_period_s
    n = monitoring_samples(search_window_s, ts)
    e_all = record.tracking_error_m(axis)
    times = [decay_time_s(e_all[r.index:r.index + n], ts, fraction)
             for r in record.reversals_of(axis)]
    # At least one sample: a window must hold the reversal itself.
    return max(max(times), ts) if times else math.nan


def monitoring_time_at_s(reverse_acceleration_m_s2: float, accelerations_m_s2,
                         anchors_s) -> float:
    """
    Return Tm(a), piecewise linear in a through the learning's anchors, held outside them.

    The anchors are the reconstructed Tm measured at the learning's anchor accelerations
    (LearnedFunctions.monitoring_times_s).
    """
    return float(np.interp(reverse_acceleration_m_s2, accelerations_m_s2, anchors_s))


def monitoring_anchors_problem(accelerations_m_s2, anchors_s) -> str | None:
    """Why (accelerations, Tm anchors) cannot define Tm(a); None when they can."""
    a, t = list(accelerations_m_s2), list(anchors_s)
    if len(a) != len(t) or not a:
        return f'{len(t)} Tm anchors for {len(a)} anchor accelerations'
    if any(not (math.isfinite(v) and v > 0.0) for v in a + t):
        return 'anchor accelerations and Tm anchors must be finite and > 0'
    if any(hi <= lo for lo, hi in zip(a, a[1:])):
        return 'anchor accelerations must rise'
    return None


def reconstructed_monitoring_times_s(record: ServoRecord) -> dict:
    """{axis: Tm} of an uncompensated record, for the indicators of every method on it."""
    return {a: reconstructed_monitoring_time_s(record, a) for a in AXES}


def _as_window(e_m) -> np.ndarray:
    e = np.asarray(e_m, dtype=float).ravel()
    if e.size == 0:
        raise ValueError('empty monitoring window')
    return e


def evaluation_function_J_m(e_m) -> float:
    """Friction compensation performance evaluation function J = sqrt((1/N) sum e_k^2), m."""
    e = _as_window(e_m)
    return float(np.sqrt(np.mean(e * e)))


def duration_learning_evaluation_JD_m(e_m) -> float:
    """
    Pulse duration learning evaluation function J_D = max|e_k| + (1/N) sum |e_k|, m.

    The peak term punishes a pulse that is too short (the friction peak survives), the mean
    term a pulse that is too long (over-drive leaves a long tail of the opposite sign).
    """
    a = np.abs(_as_window(e_m))
    return float(a.max() + a.mean())


def transition_time_s(e_m, sample_period_s: float) -> float:
    """Time from the reversal sample (window start) to the first sample of max |e|."""
    a = np.abs(_as_window(e_m))
    return float(int(np.argmax(a)) * sample_period_s)


def decay_time_s(e_m, sample_period_s: float, fraction: float = TM_DECAY_FRACTION) -> float:
    """
    Time from the reversal sample to the last sample where |e| > fraction * max|e|.

    Zero when the window holds no error at all (nothing to decay).
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError('fraction must lie in [0, 1)')
    a = np.abs(_as_window(e_m))
    peak = a.max()
    if peak == 0.0:
        return 0.0
    above = np.nonzero(a > fraction * peak)[0]
    return float(int(above[-1]) * sample_period_s)


def _abs_peak(values: np.ndarray) -> float:
    """Max |v| ignoring NaN (samples where the contour error is undefined); NaN if none."""
    a = np.abs(values)
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else math.nan


def window_indicators(e_m, contour_m=None) -> dict:
    """
    Return the indicators of one monitoring window, in micrometres.

    e_m: tracking error of the reversing axis over the window (command - feedback).
    contour_m: contour error over the same samples, or None (peak reported as NaN).
    """
    e = _as_window(e_m)
    a = np.abs(e)
    if contour_m is None:
        contour_peak_m = math.nan
    else:
        c = np.asarray(contour_m, dtype=float).ravel()
        if c.shape != e.shape:
            raise ValueError('contour and tracking error windows differ in length')
        contour_peak_m = _abs_peak(c)
    rms_m = evaluation_function_J_m(e)
    return {
        'contour_error_peak_um': contour_peak_m * M_TO_UM,
        'tracking_error_abs_peak_um': float(a.max()) * M_TO_UM,
        'tracking_error_rms_um': rms_m * M_TO_UM,
        'tracking_error_abs_mean_um': float(a.mean()) * M_TO_UM,
        'J_um': rms_m * M_TO_UM,  # J is the RMS by construction; kept under its own name
        'JD_um': duration_learning_evaluation_JD_m(e) * M_TO_UM,
    }


def reversal_windows(record: ServoRecord, axis: str, monitoring_time_s: float) -> list:
    """(Reversal, slice) for each reversal of `axis`, in time order; slices clipped at the end."""
    n_window = monitoring_samples(monitoring_time_s, record.sample_period_s)
    n_record = len(record)
    out = []
    for rev in record.reversals_of(axis):
        if not 0 <= rev.index < n_record:
            raise ValueError(f'reversal index {rev.index} outside the record (0..{n_record - 1})')
        out.append((rev, slice(rev.index, min(rev.index + n_window, n_record))))
    return out


def _nan_axis_result() -> dict:
    out = dict.fromkeys(WINDOW_KEYS, math.nan)
    out['reversal_count'] = 0
    out['per_reversal'] = []
    return out


def axis_indicators(record: ServoRecord, axis: str, monitoring_time_s: float,
                    contour_error_m=None, decay_fraction: float = TM_DECAY_FRACTION) -> dict:
    """
    Return the indicators of the reversals of one axis, pooled and per reversal, in micrometres.

    contour_error_m: contour error of the whole record (one value per sample) or None.
    Pooling over reversals: peaks are the max over the windows; RMS, mean |e| and J use all
    windows' samples together (overlapping windows count their shared samples once per
    window); J_D = pooled peak + pooled mean. An axis without reversals gives NaN values,
    reversal_count 0 and an empty per_reversal list.
    """
    windows = reversal_windows(record, axis, monitoring_time_s)
    if not windows:
        return _nan_axis_result()
    e_all = record.tracking_error_m(axis)
    if contour_error_m is not None:
        contour_all = np.asarray(contour_error_m, dtype=float)
        if contour_all.shape != e_all.shape:
            raise ValueError('contour error must have one value per record sample')
    else:
        contour_all = None
    ts = record.sample_period_s

    per_reversal = []
    e_pooled, c_pooled = [], []
    for rev, sl in windows:
        e = e_all[sl]
        c = None if contour_all is None else contour_all[sl]
        row = {
            'time_s': float(rev.time_s),
            'index': int(rev.index),
            'direction': int(rev.direction),
            'reverse_acceleration_m_s2': float(rev.reverse_acceleration_m_s2),
            'window_samples': int(e.size),
        }
        row.update(window_indicators(e, c))
        row['transition_time_s'] = transition_time_s(e, ts)
        row['decay_time_s'] = decay_time_s(e, ts, decay_fraction)
        per_reversal.append(row)
        e_pooled.append(e)
        if c is not None:
            c_pooled.append(c)

    out = window_indicators(np.concatenate(e_pooled),
                            np.concatenate(c_pooled) if c_pooled else None)
    out['reversal_count'] = len(per_reversal)
    out['per_reversal'] = per_reversal
    return out


# --------------------------------------------------------------------------------------------
# Contour error
# --------------------------------------------------------------------------------------------

def _single_axis_contour_m(record: ServoRecord, axis: str) -> np.ndarray:
    """
    Contour error for reversals of `axis` in a single-axis move: the other axis' deviation.

    A one-axis move runs along a straight line, so the contour error is the deviation
    perpendicular to it: feedback - command of the other axis. Only its magnitude is used.
    """
    other = AXES[1 - AXES.index(axis)]
    return -record.tracking_error_m(other)


def motion_indicators(record: ServoRecord, monitoring_time_s, contour='circle',
                      center_m=None, radius_m=None, window_samples: int = 200,
                      decay_fraction: float = TM_DECAY_FRACTION) -> dict:
    """
    Return the eight friction compensation performance indicators of one motion, in micrometres.

    monitoring_time_s: Tm in s, one for both axes or {axis: Tm}; None: the reconstructed Tm
    measured on ``record`` itself (meaningful for an uncompensated record only). The Tm used
    is reported as x_monitoring_time_s, y_monitoring_time_s.
    contour: "circle" (radial error of the grating feedback against the nominal circle
    center_m, radius_m), "path" (signed distance of the feedback to the position-command
    polyline) or None (single-axis move: the other axis' deviation, see
    _single_axis_contour_m). Flat result keys: x_/y_ + INDICATOR_KEYS, J_x_um, J_y_um,
    x_reversal_count, y_reversal_count, x_per_reversal, y_per_reversal.
    """
    if contour not in CONTOUR_MODES:
        raise ValueError(f'contour must be one of {CONTOUR_MODES}, not {contour!r}')
    if contour == 'circle':
        if center_m is None or radius_m is None:
            raise ValueError("contour='circle' needs center_m and radius_m")
        c = contour_error_circle_m(record.get('x', 'position_feedback_m'),
                                   record.get('y', 'position_feedback_m'), center_m, radius_m)
        contour_by_axis = {'x': c, 'y': c}
    elif contour == 'path':
        c = contour_error_path_m(record.get('x', 'position_command_m'),
                                 record.get('y', 'position_command_m'),
                                 record.get('x', 'position_feedback_m'),
                                 record.get('y', 'position_feedback_m'), window_samples)
        contour_by_axis = {'x': c, 'y': c}
    else:
        contour_by_axis = {a: _single_axis_contour_m(record, a) for a in AXES}

    if monitoring_time_s is None:
        monitoring_time_s = reconstructed_monitoring_times_s(record)
    out = {}
    for axis in AXES:
        tm = (monitoring_time_s[axis] if isinstance(monitoring_time_s, dict)
              else monitoring_time_s)
        if not math.isfinite(tm):
            # An axis that never reversed in the reference motion: any window, no reversal.
            tm = TM_SEARCH_WINDOW_S
        res = axis_indicators(record, axis, tm, contour_by_axis[axis], decay_fraction)
        out[f'{axis}_monitoring_time_s'] = tm
        for key in INDICATOR_KEYS:
            out[f'{axis}_{key}'] = res[key]
        out[f'J_{axis}_um'] = res['J_um']
        out[f'{axis}_reversal_count'] = res['reversal_count']
        out[f'{axis}_per_reversal'] = res['per_reversal']
    return out


# --------------------------------------------------------------------------------------------
# ISO 230-4 circular tests
# --------------------------------------------------------------------------------------------

def _xy(x_m, y_m, skip_fraction: float) -> tuple:
    x = np.asarray(x_m, dtype=float).ravel()
    y = np.asarray(y_m, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError('x and y differ in length')
    if not 0.0 <= skip_fraction < 1.0:
        raise ValueError('skip_fraction must lie in [0, 1)')
    start = int(math.floor(skip_fraction * x.size))   # drop the start-up transient
    x, y = x[start:], y[start:]
    if x.size < 3:
        raise ValueError('a circle fit needs at least three points')
    return x, y


def fit_circle_lsq(x_m, y_m, refine: bool = True, max_iterations: int = 50) -> tuple:
    """
    Least-squares circle: ((xc, yc), R) in metres.

    Algebraic Kasa fit (linear, on mean-centred data for conditioning), then, if refine,
    Gauss-Newton on the geometric residuals r_i - R (the ISO 230-4 least-squares circle).
    """
    x = np.asarray(x_m, dtype=float).ravel()
    y = np.asarray(y_m, dtype=float).ravel()
    x0, y0 = float(np.mean(x)), float(np.mean(y))
    u, v = x - x0, y - y0
    a = np.column_stack([u, v, np.ones_like(u)])
    (dd, ee, ff), *_ = np.linalg.lstsq(a, -(u * u + v * v), rcond=None)
    cu, cv = -dd / 2.0, -ee / 2.0
    r2 = cu * cu + cv * cv - ff
    if not r2 > 0.0:
        raise ValueError('points do not determine a circle')
    params = np.array([cu, cv, math.sqrt(r2)])
    if refine:
        for _ in range(max_iterations):
            du, dv = u - params[0], v - params[1]
            dist = np.maximum(np.hypot(du, dv), 1e-300)
            res = dist - params[2]
            jac = np.column_stack([-du / dist, -dv / dist, -np.ones_like(dist)])
            step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
            params = params + step
            if np.linalg.norm(step) <= 1e-15 * (1.0 + abs(params[2])):
                break
    return (float(params[0] + x0), float(params[1] + y0)), float(params[2])


def iso230_4_circular(x_m, y_m, nominal_radius_m: float, skip_fraction: float = 0.0,
                      refine: bool = True) -> dict:
    """
    ISO 230-4 circular test values of one trace, about the least-squares circle centre.

    G_um: circular deviation, max r - min r (radial band); F_max_um / F_min_um: max / min of
    r - nominal radius (so G = F_max - F_min). skip_fraction of the samples at the start are
    dropped (start-up transient); the program should then run more than one revolution so
    that the rest still covers 360 degrees.
    """
    x, y = _xy(x_m, y_m, skip_fraction)
    center, radius = fit_circle_lsq(x, y, refine)
    r = np.hypot(x - center[0], y - center[1])
    return {
        'G_um': float(r.max() - r.min()) * M_TO_UM,
        'F_max_um': float(r.max() - nominal_radius_m) * M_TO_UM,
        'F_min_um': float(r.min() - nominal_radius_m) * M_TO_UM,
        'center_m': center,
        'radius_lsq_m': radius,
        'sample_count': int(x.size),
    }


def bidirectional_G_um(ccw_xy, cw_xy, skip_fraction: float = 0.0, refine: bool = True) -> float:
    """
    Bidirectional circular deviation G(b), um: radial band of both traces about one centre.

    ccw_xy, cw_xy: (x_m, y_m) pairs of arrays. The common centre is the least-squares circle
    of both traces together; skip_fraction applies to each trace.
    """
    x1, y1 = _xy(ccw_xy[0], ccw_xy[1], skip_fraction)
    x2, y2 = _xy(cw_xy[0], cw_xy[1], skip_fraction)
    x, y = np.concatenate([x1, x2]), np.concatenate([y1, y2])
    center, _ = fit_circle_lsq(x, y, refine)
    r = np.hypot(x - center[0], y - center[1])
    return float(r.max() - r.min()) * M_TO_UM
