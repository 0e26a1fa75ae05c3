"""The solvers' worker process pools (BCD's runs, the NLP's UAVs): ending them at once."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor


def terminate_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes (what ``ProcessPoolExecutor.terminate_workers`` of Python
    3.14 does; the pool then marks its other futures broken: cancelling them first races with that on
    Python 3.11). A queue the workers write to is not to be read after this: a worker ended
    mid-message would leave it incomplete."""
    for process in list((pool._processes or {}).values()):
        process.terminate()
