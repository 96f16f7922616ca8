"""
Learned on the twin: the compensation learned on a fitted machine, and what it predicts.

After ``cnc-friction fit`` the twin (the machine file) is a machine like any other: the
core runner learns its compensation (``learn_on``, the same learning session as the graph's
supervisor) and the functions are kept as the graph keeps them, with the machine they were
learned on (``save``), so that ``check_functions`` can refuse functions of another machine.
``predicted_peaks`` runs circles R = 25 mm at the user's feeds on the twin without and with
each learned compensation; ``drive_settings`` lists what of the drive the twin took from the
base machine rather than from the trace, with the value used.
"""
from __future__ import annotations

import math

import numpy as np

from .calibration import circle_program, RADIUS_M
from .executor import LocalExecutor
from ..client.machine import CoreMachine, indicators_for, machine_changes
from ..core import identification, params
from ..core.learning import LearningSettings
from ..core.learning.trials import channel_axis_direction, learned_pulse_functions
from ..core.learning.types import LearnedFunctions
from ..core.persistence import KeptFunctions, save_learned
from ..core.runner import MachineConfig, run_motion

TWIN_MODES = ('pulse', 'feedforward')
# Strokes whose peak speeds lie within this fraction of each other are one feed.
FEED_MERGE = 0.01
# A stroke is the samples faster than this fraction of the trace's peak commanded speed.
MOVING_FRACTION = 0.05
MATCH_REL = 1e-9


def config_of(changes: dict) -> MachineConfig:
    """Return the machine given by its differences from the default machine."""
    return params.replace(MachineConfig(), dict(changes))


def friction_state(config: MachineConfig) -> dict:
    """Return the plant's friction parameters, as the graph's learning keeps them."""
    return {k: v for k, v in params.flatten(config.plant).items()
            if k.startswith(('x.friction.', 'y.friction.', 'drift.'))}


def learn_on(config: MachineConfig, mode: str = 'pulse',
             settings: LearningSettings | None = None, progress=None):
    """Learn ``mode`` on the core runner of ``config``; return (LearnedFunctions, stats)."""
    return CoreMachine(config).learn(settings or LearningSettings(), mode=mode,
                                     progress=progress)


def _learn_job(job):
    # Module-level for the worker processes: plain data in, plain data out.
    changes, mode, settings = job
    learned, stats = learn_on(config_of(changes), mode, LearningSettings(**settings))
    return learned.to_dict(), stats


def learn_modes(config: MachineConfig, modes=TWIN_MODES, settings: LearningSettings | None = None,
                processes: int = 2) -> dict:
    """Learn each of ``modes`` on ``config`` (in parallel); {mode: (LearnedFunctions, stats)}."""
    import dataclasses

    settings = settings or LearningSettings()
    jobs = [(machine_changes(config), m, dataclasses.asdict(settings)) for m in modes]
    if processes > 1 and len(jobs) > 1:
        with LocalExecutor(min(processes, len(jobs))) as executor:
            done = executor.map(_learn_job, jobs)
    else:
        done = [_learn_job(j) for j in jobs]
    return {m: (LearnedFunctions.from_dict(d), stats) for m, (d, stats) in zip(modes, done)}


def save(path: str, learned: LearnedFunctions, settings: LearningSettings,
         config: MachineConfig, mode: str) -> str:
    """Keep functions learned on ``config`` as the graph keeps them, with the machine."""
    return save_learned(path, learned, settings, friction_state(config), mode,
                        machine=machine_changes(config))


def _close(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and \
            not isinstance(a, bool) and not isinstance(b, bool):
        return math.isclose(float(a), float(b), rel_tol=MATCH_REL, abs_tol=1e-15)
    return a == b


def check_axis(kept: KeptFunctions, axis: str) -> str | None:
    """Return why ``kept`` holds no functions for ``axis`` (None: it does)."""
    axes = sorted({channel_axis_direction(ch)[0] for ch in kept.learned.channels})
    if axis not in axes:
        return f'{kept.path}: learned for axes {axes}, not for the fitted axis {axis}'
    return None


def check_functions(kept: KeptFunctions, config: MachineConfig, axis: str) -> str | None:
    """
    Return why ``kept`` must not be taken as learned on ``config`` (None: it may).

    Its channels must include ``axis``; the machine it records (or, in a file that records
    none, its friction state) must be ``config``'s: functions learned on another machine
    predict nothing about this one.
    """
    reason = check_axis(kept, axis)
    if reason:
        return reason
    if kept.machine is not None:
        mine = machine_changes(config)
        keys = sorted(set(mine) | set(kept.machine))
        bad = [k for k in keys if not _close(mine.get(k, _default(k)),
                                             kept.machine.get(k, _default(k)))]
        if bad:
            shown = ', '.join(f'{k} {kept.machine.get(k, _default(k))!r} (this machine '
                              f'{mine.get(k, _default(k))!r})' for k in bad[:3])
            return (f'{kept.path}: learned on another machine: {shown}'
                    + (f' and {len(bad) - 3} more' if len(bad) > 3 else ''))
        return None
    if not kept.friction_state:
        return (f'{kept.path}: the file records neither the machine nor the friction it was '
                'learned on')
    mine = friction_state(config)
    bad = [k for k in sorted(kept.friction_state) if k in mine
           and not _close(mine[k], kept.friction_state[k])]
    if bad:
        return (f'{kept.path}: learned on another friction: ' + ', '.join(
            f'{k} {kept.friction_state[k]!r} (this machine {mine[k]!r})' for k in bad[:3]))
    return None


_DEFAULTS = params.flatten(MachineConfig())


def _default(key: str):
    return _DEFAULTS.get(key)


# ------------------------------------------------------------------------------ predictions

def stroke_feeds_mm_min(traces) -> list:
    """
    Return the feeds of the traces' strokes (mm/min): each stroke's peak commanded speed.

    A stroke is a run of samples of one sign of the commanded velocity faster than 5 % of
    the trace's peak; peak speeds within 1 % of each other are one feed (their median).
    """
    speeds = []
    for t in traces:
        v = np.asarray(t.commanded_velocity_m_s(), dtype=float)
        peak = float(np.max(np.abs(v))) if v.size else 0.0
        if peak <= 0.0:
            continue
        s = np.where(np.abs(v) > MOVING_FRACTION * peak, np.sign(v), 0.0)
        edges = np.flatnonzero(np.diff(s) != 0) + 1
        for seg_v, seg_s in zip(np.split(v, edges), np.split(s, edges)):
            if seg_s[0] != 0.0:
                speeds.append(float(np.max(np.abs(seg_v))) * 60e3)
    feeds, group = [], []
    for f in sorted(speeds):
        if group and f > group[0] * (1.0 + FEED_MERGE):
            feeds.append(float(np.median(group)))
            group = []
        group.append(f)
    if group:
        feeds.append(float(np.median(group)))
    return [float(round(f)) for f in feeds]   # a control's feeds are whole mm/min


def peak_job(job) -> float:
    """
    Return the peak ``axis`` contour error (um) of one circle; for the worker processes.

    ``job`` = (machine changes, feed mm/min, mode, LearnedFunctions as dict or None, axis,
    radius m).
    """
    changes, feed, mode, functions, axis, radius = job
    config = config_of(changes)
    program = circle_program(feed, radius, config.controller.sample_period_s)
    if functions is None:
        record = run_motion(program, config, 'none')
    else:
        learned = LearnedFunctions.from_dict(functions)
        # The pulse's rise time is the learning's (the slave takes it with the functions).
        config.compensation.rise_time_s = learned.rise_time_s
        record = run_motion(program, config, mode, learned_pulse_functions(learned, mode))
    return indicators_for(record, program)[f'{axis}_contour_error_peak_um']


def predicted_peaks(config: MachineConfig, axis: str, feeds_mm_min, learned: dict,
                    settings: LearningSettings | None = None, radius_m: float = RADIUS_M,
                    processes: int = 2) -> list:
    """
    Return per feed the peak ``axis`` contour error (um) of a circle on ``config``.

    Without compensation ('none_um') and with each of ``learned`` ({mode:
    LearnedFunctions}) as '<mode>_um'; with the circle's reverse acceleration v^2 / R and
    whether it lies in the learning's range [a_min, a_max] (outside, the functions are
    extrapolated).
    """
    settings = settings or LearningSettings()
    changes = machine_changes(config)
    columns = [('none', None)] + [(m, f.to_dict()) for m, f in learned.items()]
    jobs = [(changes, float(f), m, fn, axis, radius_m) for f in feeds_mm_min
            for m, fn in columns]
    if processes > 1 and len(jobs) > 1:
        with LocalExecutor(min(processes, len(jobs))) as executor:
            peaks = executor.map(peak_job, jobs)
    else:
        peaks = [peak_job(j) for j in jobs]
    rows = []
    for i, f in enumerate(feeds_mm_min):
        a = (float(f) / 60e3) ** 2 / radius_m
        row = {'feed_mm_min': float(f), 'reverse_acceleration_m_s2': a,
               'within_learned_range': bool(settings.a_min_m_s2 <= a <= settings.a_max_m_s2)}
        for j, (m, _) in enumerate(columns):
            row[f'{m}_um'] = peaks[i * len(columns) + j]
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------ the drive

def _source(name: str, base: MachineConfig) -> str:
    given = machine_changes(base)
    return ('given (base machine: --set/--machine-file)' if name in given
            else 'assumed (emulator default)')


def drive_settings(base: MachineConfig, axis: str, traces) -> list:
    """
    Return the emulated drive's settings the twin took from ``base``, not from the trace.

    Each: the --set name (its unit in the name), the value used, where it came from, and
    what it does to the fit and to the learned compensation. The encoder's and the scale's
    resolutions are set against what the trace's quantisation step says.
    """
    p = base.plant.axis(axis)
    c = base.controller.axis(axis)
    ts = base.controller.sample_period_s
    rows = []

    def add(name, value, why, source=None, trace_says=None):
        rows.append({'name': name, 'value': value,
                     'source': source or _source(name, base), 'trace_says': trace_says,
                     'why': why})

    motor_steps = [t.motor_position_step_m for t in traces if t.motor_position_step_m]
    counts = f'plant.{axis}.encoder_counts_per_rev'
    if motor_steps:
        inferred = p.screw_lead_m / min(motor_steps)
        agree = abs(inferred / p.encoder_counts_per_rev - 1.0) <= 0.02
        add(counts, p.encoder_counts_per_rev,
            'the motor encoder closes the velocity loop: its count sets the loop noise at '
            'rest and the error at the reversal',
            'agrees with the trace' if agree else _source(counts, base) + '; DIFFERS from '
            'the trace', f'{inferred:.0f} counts per rev (position_motor_m step '
            f'{min(motor_steps) * 1e6:.3g} um at lead {p.screw_lead_m * 1e3:g} mm)')
    else:
        add(counts, p.encoder_counts_per_rev,
            'the motor encoder closes the velocity loop (no position_motor_m column: '
            'not seen in the trace)')
    steps = [t.position_step_m for t in traces if t.position_step_m]
    scale = f'plant.{axis}.scale_resolution_m'
    if steps:
        agree = abs(min(steps) / p.scale_resolution_m - 1.0) <= 0.02
        add(scale, p.scale_resolution_m, 'the grating scale closes the position loop',
            'agrees with the trace' if agree else _source(scale, base) + '; DIFFERS from '
            'the trace', f'position_m step {min(steps) * 1e6:.3g} um')
    else:
        add(scale, p.scale_resolution_m, 'the grating scale closes the position loop '
            '(position_m not quantised in the trace)')
    delay = identification.drive_delay_s(p, ts)
    add(f'plant.{axis}.command_delay_periods', p.command_delay_periods,
        f'with the current loop, the force delay stage 1 assumed ({delay * 1e3:.3g} ms): a '
        'wrong delay biases the viscous coefficient; it delays every pulse')
    add(f'plant.{axis}.current_loop_bandwidth_hz', p.current_loop_bandwidth_hz,
        "the current loop's lag, in the same delay; it shapes the pulse's and the "
        "feed-forward's force")
    add(f'plant.{axis}.dac_bits', p.dac_bits, "the current command's quantisation")
    add(f'plant.{axis}.torque_constant_Nm_A', p.torque_constant_Nm_A,
        'turns a current or torque column into force; every fitted force scales with it')
    add(f'plant.{axis}.screw_lead_m', p.screw_lead_m,
        'turns torque into force and motor counts into travel')
    add(f'controller.{axis}.current_limit_A', c.current_limit_A,
        'the saturation the trace was checked against')
    for name in ('position.p', 'velocity.p', 'velocity.i'):
        add(f'controller.{axis}.{name}', params.flatten(c)[name],
            'the controller that recorded the trace, in the closed-loop simulation')
    rows.append({'name': 'velocity estimate', 'value': 'backward difference of the motor '
                 'encoder over one servo period', 'source': "assumed (the project's slave)",
                 'trace_says': None, 'why': "the velocity loop's feedback: a drive that "
                 'filters it or uses an observer answers a reversal later or smoother'})
    add('controller.sample_period_s', ts, 'the servo period', 'agrees with the trace',
        f'{traces[0].sample_period_s * 1e3:g} ms' if traces else None)
    return rows


def twin_section(config: MachineConfig, base: MachineConfig, axis: str, traces,
                 learned: dict, files: dict, feeds_mm_min=None,
                 settings: LearningSettings | None = None, processes: int = 2) -> dict:
    """
    Return the report's 'learned on the twin' section (JSON-ready).

    ``learned``: {mode: (LearnedFunctions, stats or None)}; ``files``: {mode: path}.
    ``feeds_mm_min`` None: the feeds of the traces' strokes.
    """
    feeds_from = 'traces' if feeds_mm_min is None else '--feeds-mm-min'
    feeds = stroke_feeds_mm_min(traces) if feeds_mm_min is None else \
        [float(f) for f in feeds_mm_min]
    functions = {m: f for m, (f, _) in learned.items()}
    rows = predicted_peaks(config, axis, feeds, functions, settings, processes=processes)
    return {
        'radius_m': RADIUS_M, 'feeds_from': feeds_from,
        'peak': f'{axis}_contour_error_peak_um of a circle R = {RADIUS_M * 1e3:g} mm centred '
                'on the origin, 0.2 s after each reversal, on the twin',
        'functions': {m: {'file': files.get(m), 'learner': f.learner,
                          'trials': f.trial_count, 'machine_time_s': f.machine_time_s,
                          'learned_here': stats is not None}
                      for m, (f, stats) in learned.items()},
        'rows': rows,
        'drive_settings': drive_settings(base, axis, traces),
    }
