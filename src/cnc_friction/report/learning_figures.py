"""
The report's figures of what was learned and tuned (PNG, experiments/figure_style.py).

The learned pulse functions (the paper's Figure 7), J through the friction step of the
time-varying case, and the observer's glitch reduction against its bandwidth.
"""
from __future__ import annotations

from collections.abc import Mapping
import math

import numpy as np

from .figure_style import new_figure, number, save_png
from ..core.duration_function import DurationFunction
from ..core.grnn import GRNN
from ..experiments.paper_results import TimeVarying

CHANNEL_COLORS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b')


def _finite_points(xs, ys) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([number(v) for v in (xs or [])], dtype=float)
    y = np.array([number(v) for v in (ys or [])], dtype=float)
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0.0)
    return x[keep], y[keep]


# ---------------------------------------------------------------------------- functions

def learned_functions(path: str, functions: Mapping, relearned: Mapping | None = None) -> str:
    """
    Draw the paper's Figure 7: (a) optimal pulse duration function, (b) amplitude array + GRNN.

    relearned: functions after the time-varying case's relearning, drawn dashed (curves
    only) so the change the friction step caused can be seen against the first learning.
    """
    channels = functions.get('channels') or {}
    again = (relearned or {}).get('channels') or {}
    fig = new_figure(10.0, 5.6)
    ax_d, ax_a = fig.subplots(1, 2)
    all_a = []
    for ch in sorted(channels):
        c = channels[ch]
        for key in ('duration_accelerations_m_s2', 'optimal_accelerations_m_s2',
                    'coarse_accelerations_m_s2'):
            all_a.extend(v for v in (number(x) for x in c.get(key) or []) if v > 0.0)
        for fn in ('duration_function', 'amplitude_function'):
            all_a.extend(v for v in (number(x) for x in
                                     (c.get(fn) or {}).get('points_acceleration_m_s2') or [])
                         if v > 0.0)
    lo, hi = (min(all_a), max(all_a)) if all_a else (1e-3, 1e-1)
    grid = np.geomspace(lo / 1.5, hi * 1.5, 300)   # a little beyond the learned range

    for i, ch in enumerate(sorted(channels)):
        c = channels[ch]
        color = CHANNEL_COLORS[i % len(CHANNEL_COLORS)]
        name = f'{ch[0].upper()}{ch[1:]}' if ch else '?'
        params = c.get('duration_function')
        if params:
            df = DurationFunction.from_parameters(dict(params))
            ax_d.plot(grid * 1e3, np.asarray(df(grid)) * 1e3, color=color,
                      label=f'{name}: optimal pulse duration function')
        a, t = _finite_points(c.get('duration_accelerations_m_s2'), c.get('optimal_durations_s'))
        ax_d.plot(a * 1e3, t * 1e3, 'o', color=color, markerfacecolor='white',
                  label=f'{name}: duration learning points')
        params = c.get('amplitude_function')
        if params:
            g = GRNN.from_parameters(dict(params))
            ax_a.plot(grid * 1e3, np.asarray(g(grid)) * 1e3, color=color,
                      label=f'{name}: GRNN (optimal pulse amplitude function)')
        a, amp = _finite_points(c.get('optimal_accelerations_m_s2'),
                                c.get('optimal_amplitudes_m_s'))
        ax_a.plot(a * 1e3, amp * 1e3, 'o', color=color,
                  label=f'{name}: optimal pulse amplitude array')
        a, amp = _finite_points(c.get('coarse_accelerations_m_s2'), c.get('coarse_amplitudes_m_s'))
        if a.size:
            ax_a.plot(a * 1e3, amp * 1e3, 'x', color=color, alpha=0.7,
                      label=f'{name}: coarse amplitude array')
        r = again.get(ch) or {}
        if r.get('duration_function'):
            df = DurationFunction.from_parameters(dict(r['duration_function']))
            ax_d.plot(grid * 1e3, np.asarray(df(grid)) * 1e3, color=color, linestyle='--',
                      label=f'{name}: after relearning')
        if r.get('amplitude_function'):
            g = GRNN.from_parameters(dict(r['amplitude_function']))
            ax_a.plot(grid * 1e3, np.asarray(g(grid)) * 1e3, color=color, linestyle='--',
                      label=f'{name}: after relearning')
    for ax in (ax_d, ax_a):
        ax.set_xscale('log')
        ax.set_xlabel('reverse acceleration (mm/s², log scale)')
        # Below the axes: the curves span the whole panel, any inside spot hides some.
        ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=7,
                  frameon=False)
    ax_d.set_ylabel('pulse duration (ms)')
    ax_a.set_ylabel('pulse amplitude (mm/s)')
    ax_d.set_title('(a) optimal pulse duration function')
    ax_a.set_title('(b) optimal pulse amplitude array and function')
    learner = functions.get('learner', '?')
    fig.suptitle(f'Learned pulse characteristic functions (learner: {learner}, '
                 f"{functions.get('trial_count', '?')} trials)")
    fig.tight_layout()
    return save_png(fig, path)


# ---------------------------------------------------------------------------- J trace

EVENT_STYLE = {'friction step': ('#d62728', '--'), 'learning necessary': ('#ff7f0e', '-.'),
               'relearned': ('#2ca02c', ':')}


def j_trace(path: str, time_varying: TimeVarying, jr_um: float, jr_given: bool) -> str:
    """J per reversal through the time-varying case, with J_r and the events marked."""
    rows = list(time_varying.j_trace)
    idx = np.array([number(r.get('index', i)) for i, r in enumerate(rows)], dtype=float)
    fig = new_figure(8.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    for key, color, label in (('J_x_um', '#1f77b4', 'J at X reversals'),
                              ('J_y_um', '#ff7f0e', 'J at Y reversals')):
        vals = np.array([number(r.get(key)) for r in rows], dtype=float)
        # Each row carries J of one axis only (null for the other): join an axis' own points.
        keep = np.isfinite(vals) & np.isfinite(idx)
        if np.any(keep):
            ax.plot(idx[keep], vals[keep], marker='.', color=color, label=label)
    ax.axhline(jr_um, color='black', linewidth=1.0,
               label=f'J_r = {jr_um:g} µm' + ('' if jr_given else ' (core default)'))
    seen = set()
    for i, r in zip(idx, rows):
        event = str(r.get('event') or '')
        if not event:
            continue
        color, style = EVENT_STYLE.get(event, ('#555555', '--'))
        ax.axvline(i, color=color, linestyle=style, linewidth=1.2,
                   label=event if event not in seen else None)
        seen.add(event)
    step = time_varying.step
    scale = number(step.get('step_coulomb_scale'))
    ax.set_xlabel('reversal number')
    ax.set_ylabel('evaluation function J (µm)')
    ax.set_ylim(bottom=0.0)
    ax.set_title('Online monitoring through a friction step'
                 + (f' (Coulomb friction x {scale:g})' if math.isfinite(scale) else ''))
    ax.legend(loc='best')
    fig.tight_layout()
    return save_png(fig, path)


def dob_bandwidth_sweep(path: str, sweep: Mapping) -> str:
    """Glitch reduction against the observer's bandwidth at each feed, dob and dob_paper marked."""
    g = [number(v) for v in sweep.get('g_rad_s') or []]
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for label, row in (sweep.get('by_feed') or {}).items():
        ax.semilogx(g, [number(v) for v in row['reduction_pct']], marker='o', markersize=3,
                    label=f'F = {label} mm/min')
    for key, name, style in (('dob_g_rad_s', 'dob (stated rule)', '-'),
                             ('dob_paper_g_rad_s', 'dob_paper (calibrated to WDOB)', '--')):
        v = number(sweep.get(key))
        if math.isfinite(v):
            ax.axvline(v, color='#333333', linestyle=style, linewidth=1.0,
                       label=f'{name}: {v:.0f} rad/s')
    ax.set_xlabel('observer bandwidth g (rad/s)')
    ax.set_ylabel('X peak contour error reduction vs none (%)')
    ax.set_title('Disturbance observer: glitch reduction against bandwidth (R = 25 mm)')
    ax.legend(loc='upper left')
    return save_png(fig, path)
