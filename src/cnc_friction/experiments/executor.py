"""
One executor for every many-run job: local worker processes, or a Dask distributed cluster.

The calibration grid, the observer sweep, the noise-seed study and the fleet study submit
their independent, seeded runs here as ``executor.map(func, jobs, progress=...)`` and get the
results back in job order, so the numbers do not depend on which backend ran them, on how
many workers it had, or on the order the runs finished in.

- :class:`LocalExecutor` (the default): worker processes on this computer, ``processes`` of
  them (at most one per job; one, or a single job, runs in this process).
- :class:`DaskExecutor`: the workers of a running Dask scheduler (``dask scheduler`` and
  ``dask worker tcp://HOST:PORT`` on any number of computers), reached at ``tcp://HOST:PORT``
  or ``$DASK_SCHEDULER_ADDRESS``. A worker that dies mid-run has its run rerun by the
  scheduler on another (or its restarted) worker; nothing is lost.

A job that raises becomes a :class:`JobFailed` (its index and reason): raised by ``map``, or
with ``failures='return'`` put in that job's place so the caller can report it and go on.
``func`` and the jobs must pickle (a module-level function, plain data); Dask imports
``func``'s module on its workers, so they need this package installed at the same version.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import multiprocessing
import os
import sys
import threading
import traceback
import uuid

SCHEDULER_ENV = 'DASK_SCHEDULER_ADDRESS'
# Short: an address that does not answer is refused before any work, not waited on.
CONNECT_TIMEOUT_S = 5.0
# A scheduler that answers but has no worker would take jobs and never run them.
WORKER_WAIT_S = 30.0
DEFAULT_PROCESSES = 2
FAILURES = ('raise', 'return')


class ExecutorError(RuntimeError):
    """The executor cannot run the jobs at all (no scheduler, no worker, timed out)."""


class JobFailed(Exception):
    """One job raised (or its worker died too often): its index in ``jobs`` and the reason."""

    def __init__(self, index: int, reason: str, details: str = ''):
        super().__init__(f'job {index} failed: {reason}')
        self.index = index
        self.reason = reason
        self.details = details   # the worker's traceback, where there is one

    def __reduce__(self):
        return (JobFailed, (self.index, self.reason, self.details))


def _reason(exc: BaseException) -> str:
    text = str(exc)
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


def _failure(index: int, exc: BaseException, tb=None) -> JobFailed:
    if isinstance(exc, JobFailed):
        return exc
    if tb is None:
        tb = exc.__traceback__
    details = ''.join(traceback.format_exception(type(exc), exc, tb)) if tb is not None else ''
    # A local pool's worker traceback travels as the exception's cause (_RemoteTraceback).
    if exc.__cause__ is not None and 'Traceback' in str(exc.__cause__):
        details = str(exc.__cause__)
    return JobFailed(index, _reason(exc), details)


class Executor:
    """The interface: ``map`` (results in job order) on top of ``completed`` (arrival order)."""

    description = 'executor'

    def completed(self, func: Callable, jobs: Sequence,
                  timeout_s: float | None = None) -> Iterator[tuple[int, object]]:
        """Yield (index, result or JobFailed) for each job as it finishes, in any order."""
        raise NotImplementedError

    # The builtin's name on purpose: executor.map(func, jobs) reads as map(func, jobs).
    def map(self, func: Callable, jobs: Sequence,  # noqa: A003
            progress: Callable | None = None, failures: str = 'raise',
            timeout_s: float | None = None) -> list:
        """
        Return [func(job) for job in jobs], the runs spread over the backend's workers.

        progress(i, job, result) after each one, in job order (so progress lines are the same
        whichever backend runs them). failures: 'raise' raises the first failed job's
        JobFailed (in job order; the rest are cancelled); 'return' puts each JobFailed in its
        job's place and runs the rest. timeout_s bounds the whole map (ExecutorError).
        """
        if failures not in FAILURES:
            raise ValueError(f'failures must be one of {FAILURES}, got {failures!r}')
        jobs = list(jobs)
        results: list = [None] * len(jobs)
        done = [False] * len(jobs)
        nxt = 0
        runs = self.completed(func, jobs, timeout_s)
        try:
            for i, result in runs:
                results[i], done[i] = result, True
                # Hand results on in job order: a finished run waits for the ones before it.
                while nxt < len(jobs) and done[nxt]:
                    if failures == 'raise' and isinstance(results[nxt], JobFailed):
                        raise results[nxt]
                    if progress is not None:
                        progress(nxt, jobs[nxt], results[nxt])
                    nxt += 1
        finally:
            runs.close()   # cancels what is still queued when a failure or Ctrl-C ends it
        return results

    def close(self) -> None:
        """Release the backend's resources (a Dask client's connection)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _pool_context():
    # fork is quick and inherits the observer-rule cache, but a forked child can deadlock on
    # a lock another thread held at the fork: Python threads, or the C++ threads of a ROS
    # middleware (invisible to threading), so once rclpy is loaded use spawn.
    methods = multiprocessing.get_all_start_methods()
    if 'fork' in methods and threading.active_count() == 1 and 'rclpy' not in sys.modules:
        return multiprocessing.get_context('fork')
    return multiprocessing.get_context('spawn')


class LocalExecutor(Executor):
    """Worker processes on this computer: ``processes`` at most, one per job at most."""

    def __init__(self, processes: int = DEFAULT_PROCESSES):
        if int(processes) < 1:
            raise ValueError(f'processes must be >= 1, got {processes!r}')
        self.processes = int(processes)
        self.description = f'{self.processes} local process' + ('es' if processes > 1 else '')

    def completed(self, func, jobs, timeout_s=None):
        """Yield (index, result or JobFailed) as each job finishes."""
        jobs = list(jobs)
        if self.processes <= 1 or len(jobs) <= 1:
            # In this process, in order (timeout_s cannot interrupt a run here).
            for i, job in enumerate(jobs):
                try:
                    result = func(job)
                except Exception as exc:   # noqa: B902 - any job error is that job's failure
                    result = _failure(i, exc)
                yield i, result
            return
        from concurrent import futures
        pool = futures.ProcessPoolExecutor(min(self.processes, len(jobs)),
                                           mp_context=_pool_context())
        try:
            index = {pool.submit(func, job): i for i, job in enumerate(jobs)}
            try:
                for fut in futures.as_completed(index, timeout=timeout_s):
                    exc = fut.exception()
                    yield index[fut], fut.result() if exc is None else _failure(index[fut], exc)
            except futures.TimeoutError:
                raise ExecutorError(f'the map did not finish within {timeout_s:g} s') from None
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _worker_version() -> str:
    # Run on each Dask worker: the package version it would run the jobs with.
    from .. import __version__
    return __version__


class DaskExecutor(Executor):
    """
    The workers of a running Dask distributed scheduler at ``address`` (tcp://HOST:PORT).

    Connecting is checked here, before any work: an address that does not answer within
    ``connect_timeout_s``, a scheduler without workers after ``worker_wait_s``, or a worker
    with another version of this package is refused with ExecutorError.
    """

    def __init__(self, address: str, connect_timeout_s: float = CONNECT_TIMEOUT_S,
                 worker_wait_s: float = WORKER_WAIT_S):
        address = check_address(address)
        try:
            from distributed import Client
        except ImportError as exc:   # pragma: no cover - pinned in requirements.txt
            raise ExecutorError(f'--scheduler needs the distributed package ({exc})') from None
        self.address = address
        try:
            self.client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f'Dask scheduler {address} cannot be reached within '
                                f'{connect_timeout_s:g} s ({_reason(exc)})') from None
        try:
            self._check_workers(worker_wait_s)
        except BaseException:
            self.client.close()
            raise
        n = len(self.client.scheduler_info(n_workers=-1)['workers'])
        self.description = f'Dask scheduler {address} ({n} worker' + ('s)' if n != 1 else ')')

    def _check_workers(self, wait_s: float) -> None:
        try:
            self.client.wait_for_workers(1, timeout=wait_s)
        except (OSError, TimeoutError):
            raise ExecutorError(f'Dask scheduler {self.address} has no worker after '
                                f'{wait_s:g} s (start one: dask worker {self.address})') from None
        from .. import __version__
        try:
            versions = self.client.run(_worker_version)
        except Exception as exc:   # noqa: B902 - e.g. a worker without this package
            raise ExecutorError(f"a worker of {self.address} cannot run this package's jobs "
                                f'({_reason(exc)})') from None
        # Bit-for-bit results need the same code everywhere.
        other = {w: v for w, v in versions.items() if v != __version__}
        if other:
            raise ExecutorError(f'workers of {self.address} run another cnc_friction version '
                                f'than {__version__}: {other}')

    def completed(self, func, jobs, timeout_s=None):
        """Yield (index, result or JobFailed) as each job finishes on the cluster."""
        from distributed import as_completed
        jobs = list(jobs)
        if not jobs:
            return
        # Unique keys: the same job twice in one map, or in two maps, is run each time.
        tag = f'{getattr(func, "__name__", "job")}-{uuid.uuid4().hex[:12]}'
        futures = [self.client.submit(func, job, key=f'{tag}-{i}', pure=False)
                   for i, job in enumerate(jobs)]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            try:
                running = as_completed(futures, loop=self.client.loop, timeout=timeout_s)
                for fut in running:
                    i = index[fut.key]
                    if fut.status in ('lost', 'pending'):
                        # Its result died with a killed worker after it finished: the
                        # scheduler computes it again elsewhere; wait for that run.
                        running.add(fut)
                        continue
                    if fut.status == 'finished':
                        yield i, fut.result()
                    elif fut.status == 'error':
                        yield i, _failure(i, fut.exception(), fut.traceback())
                    else:   # cancelled: the scheduler or another client dropped it
                        yield i, JobFailed(i, f'cancelled ({fut.status})')
            except TimeoutError:   # asyncio's, the builtin since Python 3.11
                raise ExecutorError(f'the map did not finish within {timeout_s:g} s') from None
        finally:
            self.client.cancel([f for f in futures if not f.done()])
            del futures

    def close(self) -> None:
        """Close the connection to the scheduler (the cluster itself keeps running)."""
        self.client.close()


def check_address(address: str) -> str:
    """Return ``address`` if it names a Dask scheduler (tcp://HOST:PORT), else ValueError."""
    address = str(address).strip()
    scheme, sep, rest = address.partition('://')
    host, colon, port = rest.rpartition(':')
    if not (sep and scheme in ('tcp', 'tls') and colon and host and port.isdigit()
            and 0 < int(port) < 65536):
        raise ValueError(f'scheduler address must be tcp://HOST:PORT, got {address!r}')
    return address


def or_default(executor: Executor | None) -> Executor:
    """Return ``executor``, or (None) the default: two local worker processes."""
    return LocalExecutor() if executor is None else executor


def make_executor(processes: int = DEFAULT_PROCESSES, scheduler: str | None = None,
                  environ=os.environ) -> Executor:
    """
    Return the executor a command asked for: Dask at ``scheduler`` (or $DASK_SCHEDULER_ADDRESS).

    Else ``processes`` local worker processes. Refusals (ValueError for a bad address,
    ExecutorError for an unreachable scheduler) come here, before any job.
    """
    address = scheduler or environ.get(SCHEDULER_ENV) or None
    if address:
        # The module's constant read now, not at definition, so a test can shorten it.
        return DaskExecutor(address, connect_timeout_s=CONNECT_TIMEOUT_S)
    return LocalExecutor(processes)
