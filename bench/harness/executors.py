"""Where the harness's tasks run: in this process, in a local process pool, or on a Dask cluster.

:func:`make_executor` (``skycache bench --jobs N`` / ``--cluster SPEC`` / ``$SKYCACHE_CLUSTER``)
yields a ``concurrent.futures.Executor``, or None for the serial loop:

- ``jobs = N``: a :class:`ProcessPool` of N spawned processes (stdlib only) that replaces itself
  after a worker died (``BrokenProcessPool``);
- ``cluster = "local:N"``: a ``distributed.LocalCluster`` of N one-thread worker processes, started
  non-daemonic (``distributed.worker.daemon: False``) so that BCD's own process pool can run
  inside a worker, and with ``distributed.scheduler.allowed-failures: 0`` so that the harness,
  not the scheduler, decides how often a case that lost its worker is retried;
- ``cluster = "tcp://HOST:PORT"``: a running scheduler (e.g. with workers started by
  ``skycache cluster worker``, or by dask-jobqueue on Slurm/PBS).

A Dask cluster is used through :class:`DaskExecutor`, an adapter over ``Client.get_executor``
that gives a task of CUDA cases the worker resource ``GPU = 1``: each GPU has one long-lived
worker, which keeps its JIT caches and CUDA context from case to case.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError, Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack, contextmanager
from typing import Any

from skycache.errors import BackendUnavailableError, SkycacheError

CLUSTER_ENV = "SKYCACHE_CLUSTER"
"""Environment variable naming the cluster when ``--cluster`` is not given."""
GPU_RESOURCE = "GPU"
"""The Dask worker resource a task of CUDA cases asks for (one unit per task)."""
CONNECT_TIMEOUT_S = 20
LOCAL_CONFIG = {"distributed.worker.daemon": False, "distributed.scheduler.allowed-failures": 0}
"""Dask settings while skycache's own LocalCluster runs (see the module docstring)."""


class ExecutorError(SkycacheError, ValueError):
    """Bad ``--jobs``/``--cluster`` value, an unreachable scheduler, or a cluster that cannot run a task."""


def lost_worker(exc: BaseException) -> bool:
    """True when ``exc`` says that the task's worker died or the task was dropped (not that it failed):
    ``BrokenProcessPool``, ``CancelledError`` (Dask's ``FutureCancelledError`` too) or Dask's ``KilledWorker``."""
    if isinstance(exc, BrokenProcessPool | CancelledError):
        return True
    return type(exc).__name__ == "KilledWorker" and type(exc).__module__.startswith("distributed")


def slots(executor: Executor | None) -> int:
    """How many tasks ``executor`` runs at once (1 for the serial loop)."""
    if executor is None:
        return 1
    if hasattr(executor, "workers"):
        return max(1, int(executor.workers))
    return max(1, int(getattr(executor, "_max_workers", None) or os.cpu_count() or 1))


def describe(executor: Executor | None) -> str:
    """One line naming where tasks run, for the ``runs`` log."""
    if executor is None:
        return "serial"
    return getattr(executor, "description", type(executor).__name__)


class ProcessPool(Executor):
    """A pool of ``jobs`` spawned processes that starts a new pool when a worker has died.

    Spawned, not forked: a forked child of a process holding a CUDA context cannot use CUDA.
    The processes live as long as the pool, so each keeps its imports and JIT caches.
    """

    def __init__(self, jobs: int) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ExecutorError(f"--jobs must be an integer >= 1 (worker processes), got {jobs!r}")
        self.workers = jobs
        self.description = f"process pool: {jobs} spawned processes"
        self._pool = self._new()

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        try:
            return self._pool.submit(fn, *args, **kwargs)
        except BrokenProcessPool:  # a worker died: its tasks failed with BrokenProcessPool; start afresh
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new()
            return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


class DaskExecutor(Executor):
    """``concurrent.futures`` face of a Dask client: ``submit(fn, task, gpu=...)``.

    ``gpu=True`` runs the task on a worker offering the resource :data:`GPU_RESOURCE` (one unit
    per task); a cluster without such a worker is a one-line :class:`ExecutorError`, not a wait
    that never ends.
    """

    def __init__(self, client: Any, description: str) -> None:
        self.client = client
        self.description = description
        self._cpu = client.get_executor(pure=False)
        self._gpu = client.get_executor(pure=False, resources={GPU_RESOURCE: 1})

    @property
    def workers(self) -> int:
        """Worker threads of the cluster now."""
        return sum(self.client.nthreads().values())

    def submit(self, fn: Callable[..., Any], /, *args: Any, gpu: bool = False, **kwargs: Any) -> Future:
        if gpu and not self.gpu_workers():
            raise ExecutorError(
                f"a CUDA case needs a Dask worker with the resource {GPU_RESOURCE}=1, and the cluster "
                f"({self.description}) has none; start them with `skycache cluster worker ADDRESS --gpus 0,1`"
            )
        return (self._gpu if gpu else self._cpu).submit(fn, *args, **kwargs)

    def gpu_workers(self) -> list[str]:
        """Addresses of the workers offering :data:`GPU_RESOURCE`."""
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        return [addr for addr, w in info.items() if w.get("resources", {}).get(GPU_RESOURCE, 0) >= 1]

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        for ex in (self._cpu, self._gpu):
            ex.shutdown(wait=wait)


def takes_gpu_flag(executor: Executor | None) -> bool:
    """Whether ``executor.submit`` accepts ``gpu=`` (the Dask adapter)."""
    return isinstance(executor, DaskExecutor)


@contextmanager
def make_executor(jobs: int | None = None, cluster: str | None = None) -> Iterator[Executor | None]:
    """The executor for ``--jobs``/``--cluster`` (``$SKYCACHE_CLUSTER`` when neither is given), shut
    down (and a LocalCluster stopped) on exit; None means the serial loop.

    Raises
    ------
    ExecutorError
        both given, a bad value, or a scheduler that cannot be reached.
    BackendUnavailableError
        ``cluster`` without dask/distributed installed (``pip install 'skycache[cluster]'``).
    """
    if jobs is not None and cluster is not None:
        raise ExecutorError("give --jobs N (local processes) or --cluster SPEC (Dask), not both")
    if jobs is None and cluster is None:
        cluster = os.environ.get(CLUSTER_ENV) or None
    with ExitStack() as stack:
        if jobs is not None:
            executor: Executor | None = ProcessPool(jobs)
        elif cluster is not None:
            executor = _dask_executor(stack, cluster)
        else:
            executor = None
        if executor is not None:
            stack.callback(executor.shutdown, wait=False, cancel_futures=True)
        yield executor


def _dask_executor(stack: ExitStack, spec: str) -> DaskExecutor:
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise BackendUnavailableError(
            f"--cluster needs dask and distributed ({exc}): pip install 'skycache[cluster]'"
        ) from None
    if spec.startswith("local"):
        n = _local_workers(spec)
        stack.enter_context(
            dask.config.set(LOCAL_CONFIG)
        )  # for the cluster's whole life: nannies restart workers
        cluster = stack.enter_context(
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
        )
        client = stack.enter_context(Client(cluster))
        return DaskExecutor(client, f"Dask LocalCluster: {n} worker processes")
    if "://" not in spec:
        raise ExecutorError(f"--cluster must be local:N or a scheduler address tcp://HOST:PORT, got {spec!r}")
    try:
        client = Client(spec, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(
            f"cannot reach the Dask scheduler at {spec} within {CONNECT_TIMEOUT_S} s ({exc})"
        ) from None
    stack.callback(client.close)
    return DaskExecutor(client, f"Dask scheduler {spec}")


def _local_workers(spec: str) -> int:
    count = spec.partition(":")[2] if spec != "local" else str(os.cpu_count() or 1)
    if not count.isdigit() or int(count) < 1:
        raise ExecutorError(f"--cluster local:N needs a worker count N >= 1, got {spec!r}")
    return int(count)
