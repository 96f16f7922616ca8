"""
The benchmark's graph figures (``cnc-friction benchmark``; needs ROS).

Lock-step rates in one process and in one process per node, and the real-time period
jitter.
"""
from __future__ import annotations

import math
import os
import statistics
import threading
import time

from .graph_link import start_node_processes, stop_node_processes

CIRCLE_RADIUS_M = 0.025
CIRCLE_FEED_MM_MIN = 1000.0


def circle_of_duration(duration_s: float):
    """R = 25 mm at F = 1000 mm/min, revolutions stretched so the program lasts duration_s."""
    from ..core import trajectory

    feed = trajectory.mm_min_to_m_s(CIRCLE_FEED_MM_MIN)
    rev_s = 2.0 * math.pi * CIRCLE_RADIUS_M / feed
    rev = 1.0
    for _ in range(3):   # the ramps and dwells are fixed, so two corrections suffice
        prog = trajectory.circle(CIRCLE_RADIUS_M, feed, revolutions=rev)
        rev = max(rev + (duration_s - prog.duration_s) / rev_s, 0.2)
    return trajectory.circle(CIRCLE_RADIUS_M, feed, revolutions=rev)


def _lockstep_rate(client, program) -> dict:
    client.run_motion(program, mode='none')        # warm-up: first-message costs
    t0 = time.perf_counter()
    record, _ = client.run_motion(program, mode='none')
    elapsed = time.perf_counter() - t0
    n = len(record)
    return {'samples_per_s': n / elapsed, 'samples': n, 'elapsed_s': elapsed,
            'real_time_factor': n * program.sample_period_s / elapsed}


def benchmark_graph(mod, what: dict, quick: bool, realtime_s: float, domain_id=None,
                    progress=None) -> dict:
    """Lock-step rates (one process, one process per node) and real-time jitter."""
    from ..core import trajectory
    from ..nodes import ros_context

    log = progress or (lambda s: None)
    radius_m = 0.005 if quick else 0.025
    program = trajectory.circle(radius_m, trajectory.mm_min_to_m_s(1000.0))
    desc = f'circle R = {radius_m * 1e3:g} mm, F = 1000 mm/min, {len(program)} samples'
    out = {}
    ns = f'/cnc_friction_benchmark_{os.getpid()}'

    # One process: the four nodes on the graph's executor thread, the client here.
    key = 'graph_lockstep_one_process'
    log(what[key])
    try:
        with ros_context(domain_id) as ctx, \
                mod.running_graph(ns + '_a', ctx, 20.0) as (_, client):
            out[key] = _rate_figure(_lockstep_rate(client, program), what[key], desc)
    except Exception as exc:
        out[key] = _failed(what[key], 'samples/s', exc)

    # One process per node (the console scripts); the client in this process.
    key = 'graph_lockstep_processes'
    log(what[key])
    from ..nodes.launch.processes import process_env
    env = process_env(domain_id)
    procs = []
    try:
        with ros_context(domain_id) as ctx:
            procs = start_node_processes(ns + '_b', env=env, quiet=True)
            client = mod.GraphClient(ns + '_b', context=ctx)
            try:
                if not client.wait_for_graph(30.0):
                    raise TimeoutError('graph processes not ready within 30 s')
                out[key] = _rate_figure(_lockstep_rate(client, program), what[key], desc)
            finally:
                client.close()
    except Exception as exc:
        out[key] = _failed(what[key], 'samples/s', exc)
    finally:
        stop_node_processes(procs)

    # Real time in one process: a circle lasting realtime_s, the plant's wall timer at Ts.
    key = 'graph_realtime'
    log(f'{what[key]} ({realtime_s:g} s)')
    try:
        with ros_context(domain_id) as ctx, \
                mod.running_graph(ns + '_c', ctx, 20.0,
                                  clock_mode='real_time') as (graph, client):
            out[key] = _realtime(graph, client, circle_of_duration(realtime_s), what[key])
    except Exception as exc:
        out[key] = _failed(what[key], 'us', exc)
    return out


def _rate_figure(r: dict, what: str, desc: str) -> dict:
    """Return a lock-step rate (``_lockstep_rate``) as a benchmark figure."""
    return {'value': r['samples_per_s'], 'unit': 'samples/s', 'what': what,
            'detail': dict(r, program=desc),
            'detail_text': f" ({r['real_time_factor']:.1f}x real time; {desc})"}


def _failed(what: str, unit: str, exc: BaseException) -> dict:
    return {'value': None, 'unit': unit, 'what': what, 'status': 'failed',
            'reason': f'{type(exc).__name__}: {exc}'}


def _realtime(graph, client, program, what: str) -> dict:
    """
    Period jitter at the plant: the wall time of every servo step it takes.

    The plant's timer callback steps through ``_step``; wrapping that instance method is
    the one place that sees each period as the plant does (no middleware in between).
    """
    plant = graph.plant
    ts = program.sample_period_s
    stamps = []
    lock = threading.Lock()
    original = plant._step

    def timed_step(ix, iy):
        t = time.perf_counter()
        with lock:
            stamps.append(t)
        original(ix, iy)

    plant._step = timed_step
    try:
        t0 = time.perf_counter()
        record, _ = client.run_motion(program, mode='none')
        elapsed = time.perf_counter() - t0
    finally:
        plant._step = original
    with lock:
        t = list(stamps)
    if len(t) < 3:
        raise RuntimeError('too few real-time periods recorded')
    dt = [b - a for a, b in zip(t, t[1:])]
    dev = sorted(abs(d - ts) for d in dt)
    span = t[-1] - t[0]
    expected = span / ts
    missed = max(0.0, 1.0 - (len(t) - 1) / expected)
    late = sum(1 for d in dt if d > 1.5 * ts) / len(dt)
    p99 = dev[min(len(dev) - 1, int(0.99 * len(dev)))]
    return {'value': p99 * 1e6, 'unit': 'us', 'what': what + ' (p99 |period - Ts|)',
            'detail': {'periods': len(dt), 'span_s': span, 'Ts_s': ts,
                       'jitter_p50_us': statistics.median(dev) * 1e6,
                       'jitter_p99_us': p99 * 1e6, 'jitter_max_us': dev[-1] * 1e6,
                       'mean_period_us': statistics.fmean(dt) * 1e6,
                       'missed_period_share': missed,
                       'late_period_share': late,
                       'motion_samples': len(record), 'motion_wall_s': elapsed},
            'detail_text': f', missed periods {missed:.2%}, late (> 1.5 Ts) {late:.2%}'}
