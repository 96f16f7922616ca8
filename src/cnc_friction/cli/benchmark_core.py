"""
Benchmark figure (a): the wall time of a servo period in the core, without ROS.

Plant + servo controller for both axes over a circle, timed the way the runner runs it
(with the recording of every sample), without the recording, and per step split into plant
and controller. The CLI is cli.benchmark.
"""
from __future__ import annotations

import math
import statistics
import time

from .benchmark_graph import CIRCLE_FEED_MM_MIN, circle_of_duration, CIRCLE_RADIUS_M
from .common import MM


def _mode_parts(config, mode: str):
    """
    Return (compensation parameters, hand-set functions or None, designed observer bandwidth).

    The mode's hand-set functions (core/modes.py), and the design rule's bandwidth only for a
    mode that runs that observer (the rule's cost is not the servo's).
    """
    from ..core import modes
    from ..core.compensation import PulseFunctions
    from ..core.observer_tuning import observer_bandwidth_rad_s
    import copy

    m = modes.mode(mode)
    comp = copy.deepcopy(config.compensation)
    comp.mode = mode
    # A mode without hand-set values (position_pulse's amplitude) runs without functions.
    functions = (PulseFunctions.constant(*m.hand_set) if m.learned and None not in m.hand_set
                 else None)
    g = (observer_bandwidth_rad_s(config) if m.observer == modes.OBSERVER_DESIGNED
         else (0.0, 0.0))
    return comp, functions, g


def _servo_parts(config, mode: str):
    """Return a fresh plant and servo controller for ``mode`` (construction is not timed)."""
    from ..core.plant import Worktable
    from ..core.servo import ServoController
    import copy

    comp, functions, g = _mode_parts(config, mode)
    return Worktable(copy.deepcopy(config.plant)), ServoController(config.controller, comp,
                                                                   functions, g)


def _time_runner(config, program, mode: str) -> float:
    """Seconds for one motion the way the runner runs it: load, loop with recording, record."""
    plant, servo = _servo_parts(config, mode)
    plant.reset(program.start_position_m)
    t0 = time.perf_counter()
    servo.load(program)
    measure, step, sstep = plant.measure, plant.step, servo.step
    for _ in range(len(program)):
        px, vx, py, vy = measure()
        ix, iy = sstep(px, vx, py, vy)
        step(ix, iy)
    servo.record()
    return time.perf_counter() - t0


def _time_bare(config, program, mode: str) -> float:
    """
    Return the seconds for the same loop without the servo record.

    Plant, pulse generator and cascade controller per axis only (what a servo period costs
    at the least).
    """
    from ..core.compensation import AxisCompensator
    from ..core.controller import AxisController
    from ..core.plant import Worktable
    from ..core.servo import observer_bandwidths_rad_s
    import copy

    comp, functions, designed = _mode_parts(config, mode)
    # The bandwidths the servo itself would run this mode with.
    g = observer_bandwidths_rad_s(mode, config.controller, designed)
    ts = config.controller.sample_period_s
    cx, cy = (AxisController(config.controller.axis(a), ts, gi) for a, gi in zip('xy', g))
    kx, ky = (AxisCompensator(a, comp, ts, functions) for a in 'xy')
    plant = Worktable(copy.deepcopy(config.plant))
    plant.reset(program.start_position_m)
    pos, vel, acc = (program.position_m.tolist(), program.velocity_m_s.tolist(),
                     program.acceleration_m_s2.tolist())
    kx.reset(pos[0][0])
    ky.reset(pos[0][1])
    measure, step = plant.measure, plant.step
    sx, sy, ux, uy = cx.step, cy.step, kx.update, ky.update
    t0 = time.perf_counter()
    for k in range(len(pos)):
        px, vx, py, vy = measure()
        p, v, a = pos[k], vel[k], acc[k]
        vpx, ppx = ux(k, p[0])
        vpy, ppy = uy(k, p[1])
        step(sx(p[0], v[0], a[0], px, vx, vpx, ppx), sy(p[1], v[1], a[1], py, vy, vpy, ppy))
    return time.perf_counter() - t0


def _per_step(config, program, mode: str) -> dict:
    """Per-step times (runner loop with recording), split into plant and controller, in us."""
    plant, servo = _servo_parts(config, mode)
    plant.reset(program.start_position_m)
    servo.load(program)
    clock = time.perf_counter_ns
    measure, step, sstep = plant.measure, plant.step, servo.step
    n = len(program)
    total, ctrl = [0] * n, [0] * n
    for k in range(n):
        t0 = clock()
        px, vx, py, vy = measure()
        t1 = clock()
        ix, iy = sstep(px, vx, py, vy)
        t2 = clock()
        step(ix, iy)
        t3 = clock()
        total[k] = t3 - t0
        ctrl[k] = t2 - t1
    # Cost of one clock() call: the split adds two of them to every step.
    probe = [0] * 10000
    for i in range(len(probe)):
        a = clock()
        probe[i] = clock() - a
    total.sort()
    overhead_ns = statistics.median(probe)
    return {
        'mean_us': statistics.fmean(total) / 1e3,
        'p50_us': total[n // 2] / 1e3,
        'p99_us': total[min(n - 1, int(math.ceil(0.99 * n)) - 1)] / 1e3,
        'max_us': total[-1] / 1e3,
        'controller_mean_us': statistics.fmean(ctrl) / 1e3,
        'plant_mean_us': (statistics.fmean(total) - statistics.fmean(ctrl)) / 1e3,
        'timer_overhead_us_per_call': overhead_ns / 1e3,
    }


def servo_period_cost(duration_s: float = 10.0, repeats: int = 5, modes=('none', 'dob', 'pulse'),
                      progress=None) -> dict:
    """Figure (a): microseconds per servo period, both axes, best of ``repeats``."""
    from ..core.runner import MachineConfig

    config = MachineConfig()
    program = circle_of_duration(duration_s)
    n = len(program)
    out = {'program': {'name': program.name, 'samples': n, 'duration_s': program.duration_s,
                       'radius_mm': CIRCLE_RADIUS_M / MM, 'feed_mm_min': CIRCLE_FEED_MM_MIN},
           'repeats': repeats, 'modes': {}}
    for mode in modes:
        if progress:
            progress(f'servo period cost, mode {mode}')
        # Interleaved, and the best of the repeats: on a shared machine other processes
        # only ever add time, so the minimum is the closest to the loop's own cost.
        with_rec, bare = [], []
        for _ in range(repeats):
            with_rec.append(_time_runner(config, program, mode))
            bare.append(_time_bare(config, program, mode))
        steps = _per_step(config, program, mode)
        out['modes'][mode] = {
            'with_recording_mean_us': min(with_rec) / n * 1e6,
            'without_recording_mean_us': min(bare) / n * 1e6,
            'recording_overhead_mean_us': (min(with_rec) - min(bare)) / n * 1e6,
            'with_recording_mean_us_median_of_repeats': statistics.median(with_rec) / n * 1e6,
            'without_recording_mean_us_median_of_repeats': statistics.median(bare) / n * 1e6,
            'per_step': steps,
        }
    return out
