"""
The soak: hours of simulated machine time of mixed motions through the one-process graph.

Circles at several feeds, the paper's S-curves, learning-style reversal motions and mode
switches, in lock step, with the process's memory (VmRSS) and the wall time per servo step
at the start and the end, and the records of the first and last cycle against the core's.
"""
from __future__ import annotations

from collections.abc import Callable
import gc
import math
import time

import numpy as np

from .harness import circle_mm, core_record, records_equal, TappedGraph
from ..core import modes, trajectory
from ..core.compensation import PulseFunctions
from ..core.trajectory import MotionProgram
from ..nodes import SLAVE

# The soak's memory bound: RSS growth from the end of the first cycle of motions (the
# imports, caches and the first programs of each kind are in by then) to the end.
MEMORY_BOUND_MB = 20.0
# The step latency bound: the last cycle's mean wall time per servo step at most this many
# times the first cycle's. A leak or a growing structure shows as a trend; a shared machine's
# load moves the mean by tens of percent from run to run, so the bound leaves room for that.
LATENCY_BOUND_RATIO = 2.0


def rss_mb() -> float:
    """Resident set size of this process (VmRSS of /proc/self/status), MB."""
    with open('/proc/self/status', encoding='ascii') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return math.nan


def soak_mix() -> list[tuple[str, MotionProgram, str, PulseFunctions | None]]:
    """
    Return one cycle of the soak.

    Circles at several feeds, the paper's S-curves, learning-style reversal motions, and
    the compensation mode switched from motion to motion.
    """
    velocity = PulseFunctions.constant(0.002, 0.02)
    position = PulseFunctions.constant(2e-6, 0.02)
    mix = [('circle R5 F1000', circle_mm(5.0, 1000.0), 'none', None),
           ('circle R10 F2000', circle_mm(10.0, 2000.0), 'pulse', velocity),
           ('circle R25 F1000', circle_mm(25.0, 1000.0), 'dob', None),
           ('circle R20 F4000', circle_mm(20.0, 4000.0), 'none', None),
           ('circle R5 F500', circle_mm(5.0, 500.0), 'position_pulse', position)]
    for name, axis, mode in (('S1', 'x', 'pulse'), ('S2', 'y', 'none'), ('S3', 'x', 'dob'),
                             ('S4', 'y', 'pulse')):
        mix.append((f'S-curve {name} {axis}', trajectory.paper_s_curve(name, axis), mode,
                    _functions_of(mode, velocity, position)))
    for a, mode in ((0.01, 'pulse'), (0.05, 'none'), (0.12, 'position_pulse')):
        mix.append((f'reversal a={a * 1e3:g} mm/s^2', trajectory.reversal_motion(a), mode,
                    _functions_of(mode, velocity, position)))
    return mix


def _functions_of(mode: str, velocity: PulseFunctions, position: PulseFunctions):
    """Return the soak's functions for ``mode``: by its kind (core/modes.py), or None."""
    m = modes.mode(mode)
    return velocity if m.velocity_pulse else position if m.position_pulse else None


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else math.nan


def run_soak(hours: float, progress: Callable[[str], None] | None = None) -> dict:
    """
    Run mixed motions for ``hours`` of simulated machine time through the one-process graph.

    In lock step; memory and servo-step timing at the start and the end.
    """
    say = progress or (lambda text: None)
    mix = soak_mix()
    cycle_s = sum(len(p) * p.sample_period_s for _, p, _, _ in mix)   # machine time
    target_s = hours * 3600.0
    m = TappedGraph()
    steps: list[float] = []
    plant = m.graph.plant
    step = getattr(plant, '_step', None)
    if step is not None:
        def timed(ix, iy, _step=step, _now=time.perf_counter, _log=steps.append):
            _log(_now())
            _step(ix, iy)
        plant._step = timed   # one timestamp per servo period: the wall time of each step
    out = {'hours_requested': hours, 'motions': 0, 'errors': [], 'identical': [],
           'rss_mb': [], 'by_kind': {}, 'modes': [(label, mode) for label, _, mode, _ in mix]}
    gc.collect()
    out['rss_start_mb'] = rss_mb()
    out['objects_start'] = len(gc.get_objects())
    start_intervals, end_intervals, start_rates, end_rates = [], [], [], []
    simulated = 0.0
    t0 = time.monotonic()
    cycle = 0
    last_report = 0.0
    try:
        while simulated < target_s:
            last_cycle = simulated + cycle_s >= target_s
            cycle_intervals, cycle_rates = [], []
            for label, program, mode, functions in mix:
                steps.clear()
                try:
                    record, _ = m.client.run_motion(program, mode=mode, functions=functions)
                except Exception as exc:   # noqa: BLE001 - counted; the soak goes on
                    out['errors'].append(f'{label}: {type(exc).__name__}: {exc}'[:300])
                    m.reset_fault(2.0)
                    continue
                out['motions'] += 1
                out['by_kind'][label] = out['by_kind'].get(label, 0) + 1
                simulated += len(program) * program.sample_period_s
                state = m.client.state(0.0).get(SLAVE, {})
                if state.get('samples_per_s'):
                    cycle_rates.append((len(program), float(state['samples_per_s'])))
                if len(steps) > 1:
                    cycle_intervals.append(np.diff(np.asarray(steps)))
                if cycle == 0 or last_cycle:
                    same, why = records_equal(record, core_record(program, mode, functions))
                    out['identical'].append((cycle, label, same, why))
            if cycle == 0:
                gc.collect()
                out['rss_warm_mb'] = rss_mb()
                out['objects_warm'] = len(gc.get_objects())
                start_intervals, start_rates = cycle_intervals, cycle_rates
            end_intervals, end_rates = cycle_intervals, cycle_rates
            cycle += 1
            wall = time.monotonic() - t0
            out['rss_mb'].append((simulated, wall, rss_mb()))
            if wall - last_report > 30.0 or simulated >= target_s:
                last_report = wall
                say(f'soak: {simulated / 60:.1f} of {target_s / 60:.1f} min simulated in '
                    f'{wall:.0f} s ({simulated / max(wall, 1e-9):.1f}x real time), '
                    f"{out['motions']} motions, RSS {rss_mb():.1f} MB")
    finally:
        out['graph_alive'] = m.graph.alive and m.graph.error is None
        m.close()
    gc.collect()
    out['rss_end_mb'] = rss_mb()
    out['objects_end'] = len(gc.get_objects())
    out['simulated_s'] = simulated
    out['wall_s'] = time.monotonic() - t0
    out['cycles'] = cycle
    out['cycle_s'] = cycle_s

    def timing(intervals, rate_list):
        x = np.concatenate(intervals) if intervals else np.array([])
        samples = sum(n for n, _ in rate_list)
        slave_mean = (sum(n / r for n, r in rate_list) / samples * 1e6) if samples else math.nan
        return {'steps': int(x.size), 'mean_us': float(x.mean() * 1e6) if x.size else math.nan,
                'p99_us': _percentile(x, 99.0) * 1e6, 'max_us': float(x.max() * 1e6)
                if x.size else math.nan, 'slave_mean_us': slave_mean}

    out['timing_start'] = timing(start_intervals, start_rates)
    out['timing_end'] = timing(end_intervals, end_rates)
    base = out.get('rss_warm_mb', out['rss_start_mb'])
    out['rss_growth_mb'] = out['rss_end_mb'] - base
    out['memory_bound_mb'] = MEMORY_BOUND_MB
    out['memory_ok'] = out['rss_growth_mb'] < out['memory_bound_mb']
    out['identical_ok'] = all(s for _, _, s, _ in out['identical'])
    out['latency_bound_ratio'] = LATENCY_BOUND_RATIO
    out['latency_ratio'] = (out['timing_end']['mean_us']
                            / max(out['timing_start']['mean_us'], 1e-9))
    out['latency_ok'] = out['latency_ratio'] <= LATENCY_BOUND_RATIO
    out['passed'] = (out['memory_ok'] and out['latency_ok'] and out['identical_ok']
                     and not out['errors'] and out['graph_alive'])
    return out
