"""
Fit the emulated axis to a measured trace: the emulator's own traces, and the fit around them.

``trace_program`` and ``emulator_trace`` make a measured-style trace from the emulator (any
machine, the project's own slave in closed loop): back-and-forth strokes of 1 - cos shape at
several feeds, so the trace holds reversals in both directions under several accelerations.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from .executor import LocalExecutor
from ..core import identification, output_error, runner, trajectory
from ..core import trace as trace_mod
from ..core.plant import Worktable
from ..core.record import AXES

TRACE_FEEDS_MM_MIN = (500.0, 1000.0, 2000.0, 3000.0)
TRACE_AMPLITUDE_M = 5.0e-3
TRACE_PERIODS = 2
TRACE_DWELL_S = 0.1


def trace_program(feeds_mm_min=TRACE_FEEDS_MM_MIN, amplitude_m: float = TRACE_AMPLITUDE_M,
                  periods: int = TRACE_PERIODS, axis: str = 'x', dwell_s: float = TRACE_DWELL_S,
                  sample_period_s: float = trajectory.DEFAULT_SAMPLE_PERIOD_S,
                  start_m=(0.0, 0.0)) -> trajectory.MotionProgram:
    """
    Return back-and-forth strokes on ``axis``: ``periods`` of q = A (1 - cos w t) per feed.

    At feed F the peak velocity is F (w = F / A) and the acceleration swings +-F^2 / A, so
    every feed adds a reversal at each end of the stroke under its own acceleration; the
    strokes start and end at rest at the start point, with ``dwell_s`` at rest between feeds.
    """
    feeds = [float(f) for f in feeds_mm_min]
    if not feeds or any(not (math.isfinite(f) and f > 0.0) for f in feeds):
        raise ValueError(f'feeds must be finite and > 0 mm/min, got {feeds_mm_min!r}')
    if not (math.isfinite(amplitude_m) and amplitude_m > 0.0):
        raise ValueError(f'amplitude must be finite and > 0 m, got {amplitude_m!r}')
    if isinstance(periods, bool) or int(periods) != periods or periods < 1:
        raise ValueError(f'periods must be an integer >= 1, got {periods!r}')
    if axis not in AXES:
        raise ValueError(f'axis must be one of {AXES}, got {axis!r}')
    if not (math.isfinite(dwell_s) and dwell_s >= 0.0):
        raise ValueError(f'dwell must be finite and >= 0 s, got {dwell_s!r}')
    ts = float(sample_period_s)
    q, dq, ddq = [np.zeros(int(round(dwell_s / ts)))] * 3
    pieces = [(q, dq, ddq)]
    for f in feeds:
        v = trajectory.mm_min_to_m_s(f)
        w = v / amplitude_m
        n = int(round(2.0 * math.pi * periods / w / ts))
        phase = w * ts * np.arange(n)
        # 2 sin^2(x/2) = 1 - cos(x), free of cancellation near rest.
        pieces.append((2.0 * amplitude_m * np.sin(0.5 * phase) ** 2, v * np.sin(phase),
                       v * w * np.cos(phase)))
        rest = np.zeros(int(round(dwell_s / ts)))
        pieces.append((rest, rest, rest))
    q, dq, ddq = (np.concatenate([p[i] for p in pieces] + [np.zeros(1)]) for i in range(3))
    n = q.shape[0]
    position = np.tile(np.asarray(start_m, dtype=float), (n, 1))
    velocity = np.zeros((n, 2))
    acceleration = np.zeros((n, 2))
    j = AXES.index(axis)
    position[:, j] += q
    velocity[:, j] = dq
    acceleration[:, j] = ddq
    meta = {'motion': 'trace', 'axes': (axis,), 'feeds_mm_min': feeds,
            'amplitude_m': float(amplitude_m), 'periods': int(periods), 'dwell_s': dwell_s,
            'start_m': tuple(float(s) for s in start_m)}
    return trajectory.MotionProgram(f'trace_{axis}', ts, np.arange(n) * ts, position, velocity,
                                    acceleration, meta)


class _EncoderTap(Worktable):
    """The worktable that also keeps the motor encoder reading at every sensor sample."""

    def __init__(self, params, axis_index: int):
        super().__init__(params)
        self.tap_axis = self.axes[axis_index]
        self.motor_positions_m: list = []

    def measure(self):
        self.motor_positions_m.append(self.tap_axis.enc_now)
        return super().measure()


def emulator_trace(config: runner.MachineConfig | None = None,
                   program: trajectory.MotionProgram | None = None, axis: str = 'x') -> dict:
    """
    Run ``program`` uncompensated on the machine ``config`` and return its trace columns.

    The columns of a measured trace (core/trace.py): the commands, the grating scale as
    ``position_m``, the motor encoder as ``position_motor_m`` (table travel), and the force
    the slave commands, K_F times its current command, as ``force_N``.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    program = program or trace_program(axis=axis,
                                       sample_period_s=config.controller.sample_period_s)
    j = AXES.index(axis)
    loop = runner.ServoLoop(config)
    loop.plant = _EncoderTap(copy.deepcopy(config.plant), j)
    record = loop.run(program, 'none', reset_plant=True)
    kf = config.plant.axis(axis).force_constant_N_A
    return {
        't_s': record.time_s,
        'position_command_m': record.get(axis, 'position_command_m'),
        'velocity_command_m_s': record.get(axis, 'velocity_command_m_s'),
        'acceleration_command_m_s2': record.get(axis, 'acceleration_command_m_s2'),
        'position_m': record.get(axis, 'position_feedback_m'),
        'position_motor_m': np.asarray(loop.plant.motor_positions_m),
        'force_N': kf * record.get(axis, 'current_command_A'),
    }


# ------------------------------------------------------------------------------ the fit

def parallel_map(func, jobs: list, processes: int = 2) -> list:
    """Return [func(job) for job in jobs] in worker processes: the fit's one use of a pool."""
    with LocalExecutor(processes) as executor:
        return executor.map(func, jobs)


def fit_axis(traces, config: runner.MachineConfig | None = None, axis: str = 'x',
             processes: int = 2, max_iterations: int = 15, progress=None) -> dict:
    """
    Fit ``axis`` of the machine ``config`` (the base: what is not fitted) to ``traces``.

    Stage 1, IDIM-LS, then stage 2, the output-error refinement (simulations in
    ``processes`` worker processes). Returns {'config': the fitted MachineConfig,
    'stage1': IdimResult, 'stage2': Refinement}.
    """
    config = copy.deepcopy(config or runner.MachineConfig())
    ts = traces[0].sample_period_s
    if abs(ts - config.controller.sample_period_s) > 1e-9 * ts:
        raise ValueError(f"the trace is sampled at {ts:g} s, the machine's servo period is "
                         f'{config.controller.sample_period_s:g} s: give the machine the '
                         "trace's period (plant.sample_period_s, controller.sample_period_s)")
    delay = identification.drive_delay_s(config.plant.axis(axis), ts)
    if progress:
        progress('stage 1: IDIM-LS', 0, 1)
    stage1 = identification.idim_ls(traces, delay_s=delay)

    def mapper(func, jobs):
        return parallel_map(func, jobs, processes) if processes > 1 else \
            output_error.serial_map(func, jobs)

    def report(evaluations, cost):
        if progress:
            progress(f'stage 2: output error, cost {cost:.4g}', evaluations, None)

    stage2 = output_error.refine(config, axis, traces, stage1, mapper, max_iterations, report)
    fitted = output_error.with_values(config, axis, stage2.values)
    return {'config': fitted, 'stage1': stage1, 'stage2': stage2}


def closed_loop_errors(config: runner.MachineConfig, axis: str, trace,
                       stage1: identification.IdimResult | None = None) -> dict:
    """
    Return the closed-loop check of ``config`` against one trace: relative errors.

    The axis, with its real sensors, under the trace's position command and the machine's
    controller (the project's slave, or the gains the user gave as controller.*): the relative
    error of the force and of the position error against the trace, both low-passed at the
    IDIM cutoff; and, with ``stage1``, the linear IDIM-LS model's force error on the same file.
    """
    data = output_error.TraceData.of(trace)
    force, position = output_error.simulate(config, axis, data)
    ts = trace.sample_period_s
    out = {'file': trace.path,
           'force_relative_error': identification.filtered_relative_error(
               force, trace.force_N, ts),
           'position_error_relative_error': identification.filtered_relative_error(
               trace.position_command_m - position, trace.position_error_m, ts)}
    if stage1 is not None:
        out['idim_force_relative_error'] = identification.filtered_relative_error(
            identification.idim_force_N(stage1, trace), trace.force_N, ts)
    return out


def as_trace(columns: dict, name: str = 'emulated') -> trace_mod.Trace:
    """Return emulator trace columns as a Trace without a file (what read_trace would give)."""
    t = trace_mod.Trace(name, columns['t_s'], columns['position_command_m'],
                        columns['position_m'], columns['force_N'],
                        float(columns['t_s'][1] - columns['t_s'][0]),
                        trace_mod.quantisation_step(columns['position_m']), 'force_N',
                        columns.get('velocity_command_m_s'),
                        columns.get('acceleration_command_m_s2'),
                        columns.get('position_motor_m'))
    t.reversal_count = trace_mod.count_reversals(t.commanded_velocity_m_s())
    return t
