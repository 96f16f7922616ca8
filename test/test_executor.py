"""
The one executor (experiments/executor.py): local processes and a Dask cluster agree.

The cluster is a dask.distributed LocalCluster of two worker processes on 127.0.0.1. Known
answers: the results of a map in job order whatever the finishing order, a failed job's
index and reason, the calibration grid and the observer sweep bit for bit against the local
run, and a map and a fleet study whose worker is killed mid-run completing with every
result, the killed worker's job rerun.
"""
import dataclasses
import json
import os
import signal
import socket
import sys
import time

from cnc_friction.cli.main import main
from cnc_friction.core.runner import MachineConfig
from cnc_friction.experiments import calibration as cal
from cnc_friction.experiments import executor as ex
from cnc_friction.experiments import study as st
from cnc_friction.reliability.harness import SMALL_LEARNING
import pytest

# A generous bound on each cluster map, against a hang only (never a timing check).
HANG_S = 120.0


def _square_after(args):
    # Later jobs sleep less, so on two workers they finish before the earlier ones.
    i, sleep_s = args
    time.sleep(sleep_s)
    return i * i


def _odd_fails(i):
    if i % 2:
        raise ValueError(f'odd job {i}')
    return i


def _die_once(args):
    # The victim's first attempt kills its own worker process mid-run (SIGKILL: no cleanup);
    # the marker file tells the rerun that it is the rerun.
    marker, i, victim, sleep_s = args
    if i == victim and not os.path.exists(marker):
        with open(marker, 'w') as f:
            f.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(sleep_s)
    return i, i * i, os.getpid()


def _free_port() -> int:
    # A loopback port nothing listens on (bound, then released).
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def cluster():
    distributed = pytest.importorskip('distributed')
    import cloudpickle
    # The workers cannot import this test file: its job functions travel by value.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  host='127.0.0.1', dashboard_address=None) as c:
        yield c
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope='module')
def dask_executor(cluster):
    with ex.DaskExecutor(cluster.scheduler_address) as e:
        yield e


@pytest.mark.parametrize('processes', [1, 2])
def test_local_map_keeps_job_order(processes):
    jobs = [(i, 0.2 - 0.05 * i) for i in range(4)]
    seen = []
    out = ex.LocalExecutor(processes).map(_square_after, jobs,
                                          progress=lambda i, job, r: seen.append((i, job, r)))
    assert out == [0, 1, 4, 9]
    assert seen == [(i, jobs[i], i * i) for i in range(4)]


@pytest.mark.parametrize('processes', [1, 2])
def test_local_failures_are_per_job(processes):
    out = ex.LocalExecutor(processes).map(_odd_fails, range(4), failures='return')
    assert out[0] == 0 and out[2] == 2
    assert [f.index for f in out[1::2]] == [1, 3]
    assert out[1].reason == 'ValueError: odd job 1' and 'odd job 1' in out[1].details
    # The first failure in job order is raised (map's own code, whatever the backend).
    with pytest.raises(ex.JobFailed) as info:
        ex.LocalExecutor(1).map(_odd_fails, range(4))
    assert info.value.index == 1 and info.value.reason == 'ValueError: odd job 1'


def test_refusals_before_any_work(monkeypatch, tmp_path):
    for bad in ('localhost:8786', 'tcp://127.0.0.1', 'http://127.0.0.1:8786', 'tcp://:1'):
        with pytest.raises(ValueError, match='tcp://HOST:PORT'):
            ex.make_executor(scheduler=bad)
    with pytest.raises(ValueError, match='processes'):
        ex.LocalExecutor(0)
    address = f'tcp://127.0.0.1:{_free_port()}'
    with pytest.raises(ex.ExecutorError, match='cannot be reached within 1 s'):
        ex.DaskExecutor(address, connect_timeout_s=1.0)
    # The commands: the same refusal from --scheduler and from the environment, nothing run.
    monkeypatch.setattr(ex, 'CONNECT_TIMEOUT_S', 1.0)
    out = tmp_path / 'out'
    assert main(['calibrate', '--quick', '-q', '--out', str(out), '--scheduler', address]) == 1
    monkeypatch.setenv(ex.SCHEDULER_ENV, address)
    assert main(['calibrate', '--quick', '-q', '--out', str(out)]) == 1
    assert main(['demo', '--quick', '-q', '--out', str(out)]) == 1
    assert main(['calibrate', '-q', '--out', str(out), '--scheduler', 'nowhere']) == 2
    assert not out.exists()


def test_dask_map_order_and_failures(dask_executor):
    jobs = [(i, 0.2 - 0.05 * i) for i in range(4)]
    seen = []
    out = dask_executor.map(_square_after, jobs, timeout_s=HANG_S,
                            progress=lambda i, job, r: seen.append((i, r)))
    assert out == [0, 1, 4, 9] and seen == [(i, i * i) for i in range(4)]
    out = dask_executor.map(_odd_fails, range(4), failures='return', timeout_s=HANG_S)
    assert out[0] == 0 and out[2] == 2
    assert [(f.index, f.reason) for f in out[1::2]] == [(1, 'ValueError: odd job 1'),
                                                        (3, 'ValueError: odd job 3')]
    with pytest.raises(ex.JobFailed, match='odd job 1'):
        dask_executor.map(_odd_fails, range(4), timeout_s=HANG_S)


def test_calibration_grid_on_the_cluster_bit_for_bit(dask_executor):
    # The shortest Table 3 circle in every mode: five runs spread over the two workers.
    kwargs = {'feeds_mm_min': (3000,)}
    local = cal.run_calibration(executor=ex.LocalExecutor(1), **kwargs)
    seen = []
    remote = cal.run_calibration(executor=dask_executor, progress=seen.append, **kwargs)
    assert json.dumps(remote, sort_keys=True) == json.dumps(local, sort_keys=True)
    assert [p['index'] for p in seen] == [1, 2, 3, 4, 5]
    # The observer sweep too (another caller of the executor).
    sweep = {'grid_rad_s': (10.0, 45.0), 'feeds_mm_min': (3000,)}
    assert (cal.dob_bandwidth_sweep(executor=dask_executor, **sweep)
            == cal.dob_bandwidth_sweep(executor=ex.LocalExecutor(1), **sweep))


def test_killed_worker_task_is_rerun(dask_executor, tmp_path):
    marker = str(tmp_path / 'killed')
    jobs = [(marker, i, 2, 0.3) for i in range(6)]
    out = dask_executor.map(_die_once, jobs, timeout_s=HANG_S)
    # Every result, in job order, the victim's included: rerun in another process.
    assert [r[:2] for r in out] == [(i, i * i) for i in range(6)]
    with open(marker) as f:
        killed_pid = int(f.read())
    assert out[2][2] != killed_pid
    assert killed_pid not in {r[2] for r in out}


def test_a_study_machine_on_the_cluster_bit_for_bit(dask_executor, tmp_path):
    # One machine of a fleet study, the cheapest learning: the row the cluster kept on disk
    # is the row this process computes.
    base = MachineConfig()
    varies = [st.parse_vary('plant.x.friction.coulomb_N=x0.5:x2', base)]
    settings = dataclasses.replace(SMALL_LEARNING, coarse_iterations=2, fine_iterations=1)
    study = st.plan(st.draw_machines(base, varies, 1, seed=5), {}, settings,
                    ('feedforward',), (3000.0,), ('S1',), varies, 5)
    out = st.run_study(str(tmp_path), study, dask_executor)
    assert out['rows'] == [json.loads(json.dumps(st.machine_row((0, study))))]


def _study_row_dies_once(job):
    # Machine 1's first attempt kills its worker mid-study (SIGKILL), after a little work.
    i, study = job
    marker = study['test_kill_marker']
    if i == 1 and not os.path.exists(marker):
        with open(marker, 'w') as f:
            f.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    plain = {k: v for k, v in study.items() if k != 'test_kill_marker'}
    return st.machine_row((i, plain))


def test_a_study_whose_worker_is_killed_completes_with_every_machine(dask_executor, tmp_path):
    base = MachineConfig()
    varies = [st.parse_vary('plant.x.friction.coulomb_N=x0.5:x2', base)]
    settings = dataclasses.replace(SMALL_LEARNING, coarse_iterations=2, fine_iterations=1)
    study = st.plan(st.draw_machines(base, varies, 2, seed=5), {}, settings,
                    ('feedforward',), (3000.0,), ('S1',), varies, 5)
    marker = str(tmp_path / 'killed')
    seen = []
    out = st.run_study(str(tmp_path / 'study'), {**study, 'test_kill_marker': marker},
                       dask_executor, progress=seen.append, row=_study_row_dies_once)
    assert os.path.exists(marker)   # the worker did die
    # Every machine's row, none failed, the killed one's rerun: the row this process computes.
    assert [r['index'] for r in out['rows']] == [0, 1]
    assert not any('failed' in r for r in out['rows'])
    assert out['rows'][1] == json.loads(json.dumps(st.machine_row((1, study))))
    assert len(seen) == 2 and all('FAILED' not in t for t in seen)
