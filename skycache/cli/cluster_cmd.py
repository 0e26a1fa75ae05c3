"""``skycache cluster worker ADDRESS --gpus 0,1``: Dask workers for ``skycache bench --cluster``.

One ``distributed`` worker process per GPU, each seeing only its card (``CUDA_VISIBLE_DEVICES``)
and offering the resource ``GPU=1``, so every CUDA case of a sweep runs on a worker of its own
card, which keeps its JIT caches and CUDA context from case to case; ``--cpus N`` adds N workers
without a GPU. Workers run one task at a time and are started non-daemonic
(``distributed.worker.daemon: False``), so a solver's own process pool (BCD over UAVs) can run
inside them. The command runs until interrupted (Ctrl-C stops its workers) or until a worker exits.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time

from skycache.errors import BackendUnavailableError, ConfigError

WORKER_ENV = {"DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
"""Dask settings of every worker started here (environment form of ``distributed.worker.daemon``)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cluster", help="start Dask workers (one per GPU) for skycache bench --cluster")
    what = p.add_subparsers(dest="cluster_command", required=True)
    w = what.add_parser("worker", help="start workers attached to a running Dask scheduler")
    w.add_argument("address", metavar="ADDRESS", help="the scheduler, e.g. tcp://head-node:8786")
    w.add_argument(
        "--gpus",
        default="",
        metavar="IDS",
        help="GPU indices, comma-separated (e.g. 0,1): one worker per GPU with resource GPU=1",
    )
    w.add_argument(
        "--cpus", type=int, default=0, metavar="N", help="N more workers without a GPU (default 0)"
    )
    w.add_argument("--name", default=socket.gethostname(), help="worker name prefix (default: host name)")
    w.set_defaults(handler=run)


def worker_commands(
    address: str, gpus: list[str], cpus: int, name: str
) -> list[tuple[list[str], dict[str, str]]]:
    """(command line, environment) of every worker process to start."""
    base = [
        sys.executable,
        "-m",
        "distributed.cli.dask_worker",
        address,
        "--nthreads",
        "1",
        "--nworkers",
        "1",
        "--no-dashboard",
    ]
    env = {**os.environ, **WORKER_ENV}
    out = [
        ([*base, "--resources", "GPU=1", "--name", f"{name}-gpu{gpu}"], {**env, "CUDA_VISIBLE_DEVICES": gpu})
        for gpu in gpus
    ]
    out += [([*base, "--name", f"{name}-cpu{i}"], {**env, "CUDA_VISIBLE_DEVICES": ""}) for i in range(cpus)]
    return out


def run(args: argparse.Namespace) -> int:
    gpus = [g.strip() for g in args.gpus.split(",") if g.strip()]
    bad = [g for g in gpus if not g.isdigit()]
    if bad or len(set(gpus)) != len(gpus):
        raise ConfigError(
            f"--gpus must be distinct GPU indices separated by commas (e.g. 0,1), got {args.gpus!r}"
        )
    if args.cpus < 0:
        raise ConfigError(f"--cpus must be an integer >= 0, got {args.cpus}")
    if not gpus and not args.cpus:
        raise ConfigError("give --gpus IDS and/or --cpus N: no worker to start")
    try:
        import distributed  # noqa: F401 - only checks that the cluster extra is installed
    except ImportError as exc:
        raise BackendUnavailableError(
            f"skycache cluster needs distributed ({exc}): pip install 'skycache[cluster]'"
        ) from None
    procs = [
        subprocess.Popen(cmd, env=env)
        for cmd, env in worker_commands(args.address, gpus, args.cpus, args.name)
    ]
    signal.signal(signal.SIGTERM, _interrupt)
    print(
        f"skycache cluster: {len(gpus)} GPU and {args.cpus} CPU worker(s) for {args.address} "
        f"(pids {', '.join(str(p.pid) for p in procs)}); Ctrl-C stops them",
        file=sys.stderr,
    )
    exited = None
    try:
        while exited is None:
            exited = next((p for p in procs if p.poll() is not None), None)
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        _stop(procs)
    if exited is None:
        return 0
    print(
        f"skycache cluster: worker pid {exited.pid} exited with status {exited.returncode}; "
        "the others were stopped",
        file=sys.stderr,
    )
    return 1


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _stop(procs: list[subprocess.Popen]) -> None:
    """Terminate the workers still running (a nanny stops its worker), killing those that hang."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
