"""
The executor's figures (``scripts/benchmark --executor``): what Dask costs and what it buys.

- ``executor_task_overhead_{local,dask}``: wall time per task of a map of trivial tasks, on
  two local worker processes (the pool started by the map, as every map does) and on a
  running two-worker Dask LocalCluster on 127.0.0.1 (started before, as a cluster is);
- ``executor_study_{1,2}_workers``: the same small fleet study (experiments/study.py, the
  cheapest learning, feed-forward on F1000 and S1) on a LocalCluster of one and of two
  workers, its wall time, the speed-up, and whether the rows are the same bit for bit.

Every address is loopback. On a shared machine other processes take cores too: the figures
say what this run saw, not what the machine can do.
"""
from __future__ import annotations

import dataclasses
import os
import tempfile
import time

OVERHEAD_TASKS = 200
STUDY_VARY = ('plant.x.friction.coulomb_N=x0.5:x2', 'plant.seed=1:1000')


def _noop(x):
    # Module-level: workers import it by name.
    return x


def _map_s_per_task(executor, n: int, repeats: int) -> float:
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = executor.map(_noop, list(range(n)))
        best = min(best, time.perf_counter() - t0)
        assert out == list(range(n))
    return best / n


def _cluster(n_workers: int):
    from distributed import LocalCluster
    return LocalCluster(n_workers=n_workers, processes=True, threads_per_worker=1,
                        host='127.0.0.1', dashboard_address=None)


def _small_study(machines: int) -> dict:
    from ..core.runner import MachineConfig
    from ..experiments import study as st
    from ..reliability.harness import SMALL_LEARNING

    base = MachineConfig()
    varies = [st.parse_vary(v, base) for v in STUDY_VARY]
    settings = dataclasses.replace(SMALL_LEARNING, coarse_iterations=2, fine_iterations=1)
    return st.plan(st.draw_machines(base, varies, machines, seed=1), {}, settings,
                   ('feedforward',), (1000.0,), ('S1',), varies, 1)


def executor_figures(quick: bool, log, machines: int | None = None) -> dict:
    """Return the executor's figures (see the module docstring)."""
    from ..experiments import study as st
    from ..experiments.executor import DaskExecutor, LocalExecutor

    repeats = 2 if quick else 3
    figures = {}
    log(f'executor: {OVERHEAD_TASKS} trivial tasks on two local processes')
    local = _map_s_per_task(LocalExecutor(2), OVERHEAD_TASKS, repeats)
    figures['executor_task_overhead_local'] = {
        'value': local * 1e3, 'unit': 'ms/task',
        'what': f'{OVERHEAD_TASKS} trivial tasks on 2 local processes (pool start included), '
                f'best of {repeats}'}
    with _cluster(2) as cluster, DaskExecutor(cluster.scheduler_address) as dask:
        log(f'executor: {OVERHEAD_TASKS} trivial tasks on a 2-worker Dask LocalCluster')
        remote = _map_s_per_task(dask, OVERHEAD_TASKS, repeats)
    figures['executor_task_overhead_dask'] = {
        'value': remote * 1e3, 'unit': 'ms/task',
        'what': f'{OVERHEAD_TASKS} trivial tasks on a running 2-worker Dask LocalCluster '
                f'(127.0.0.1), best of {repeats}'}
    n = machines or (4 if quick else 20)
    study = _small_study(n)
    walls, rows = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as out, _cluster(workers) as cluster, \
                DaskExecutor(cluster.scheduler_address) as dask:
            log(f'executor: a {n}-machine study on {workers} Dask worker(s)')
            t0 = time.perf_counter()
            rows[workers] = st.run_study(out, study, dask)['rows']
            walls[workers] = time.perf_counter() - t0
        figures[f'executor_study_{workers}_workers'] = {
            'value': walls[workers], 'unit': 's',
            'what': f'{n}-machine study (feed-forward, cheapest learning, F1000 + S1) on a '
                    f'{workers}-worker Dask LocalCluster'}
    figures['executor_study_speedup'] = {
        'value': walls[1] / walls[2], 'unit': 'x',
        'what': 'the study on 1 worker over the study on 2',
        'rows_identical': rows[1] == rows[2], 'cpu_count': os.cpu_count(),
        'load_average': list(os.getloadavg()),
        'detail_text': f' (rows bit for bit the same: {rows[1] == rows[2]}; load average '
                       f"{', '.join(f'{x:.1f}' for x in os.getloadavg())})"}
    return figures
