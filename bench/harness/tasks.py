"""What a worker runs: one case, or GA cases solved as one batch, returned as plain records.

A *task* is a tuple of :class:`~skycache.bench.harness.experiments.Case` s: one case, or GA cases that
share N, settings, backend, device and scheme (:func:`plan_tasks`) and are solved by one
:func:`skycache.ga.run_ga_batch` call. :func:`run_task` is top-level and takes and returns plain
data (dataclasses of numbers, strings and numpy arrays), so any ``concurrent.futures`` executor,
a process pool or a Dask cluster, can ship it; the driver (``bench/harness/runner.py``) alone writes the
returned :class:`CaseOutcome` s into the results file. A case that raises becomes a failed outcome
with its error; the warnings a solve raises are kept with its case (``info["warnings"]``). A warm
case (:class:`~skycache.bench.harness.warm_start.WarmCase`) carries its start solutions and is solved from
them; its ``info`` records the cases they came from (``warm_of``, ``warm_from``).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import sys
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from skycache.bench.harness.experiments import Case
from skycache.bench.harness.fingerprint import source_fingerprint
from skycache.bench.harness.measured_on import device_name, package_versions
from skycache.bench.harness.peak_memory import PeakMemory
from skycache.bench.harness.solve_case import make_config, solve_case
from skycache.bench.harness.store import OK
from skycache.bench.harness.warm_start import WarmCase, solve_warm
from skycache.progress import ProgressCallback
from skycache.provenance import machine_info, utc_now
from skycache.result import SolveResult
from skycache.schemes import make_scheme
from skycache.solution import Solution
from skycache.solvers import attach_bound

Task = tuple[Case, ...]
"""One case, or GA cases solved together by :func:`skycache.ga.run_ga_batch`."""
GA_BATCH_MAX = 64
"""Most cases in one GA batch task."""


@dataclass(frozen=True)
class CaseOutcome:
    """What the driver stores for one case: the results-file columns and the solution (None on failure)."""

    key: str
    values: dict[str, Any]
    solution: Solution | None


TaskRunner = Callable[[Task, ProgressCallback | None], list[CaseOutcome]]


def run_task(task: Task, progress: ProgressCallback | None = None) -> list[CaseOutcome]:
    """Solve every case of ``task`` (one case, or a GA batch), one outcome per case in task order."""
    if len(task) == 1:
        return [solve_one(task[0], progress)]
    return solve_ga_batch(task, progress)


def solve_one(case: Case, progress: ProgressCallback | None = None) -> CaseOutcome:
    """Run one case; any exception becomes a failed outcome (an interrupt is re-raised)."""
    started = utc_now()
    refused = _pool_in_a_daemon(case)
    if refused is not None:
        return failed(case, started, refused, {"warnings": []})
    with warnings.catch_warnings(record=True) as caught, PeakMemory() as peak:
        warnings.simplefilter("always")
        try:
            result = solve_warm(case, progress) if isinstance(case, WarmCase) else solve_case(case, progress)
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the run continues
            return failed(
                case,
                started,
                f"{type(exc).__name__}: {exc}",
                {"traceback": traceback.format_exc(limit=8), "warnings": _distinct(caught)},
            )
    outcome = _outcome(case, started, result, caught)
    outcome.values["info"] = {
        **outcome.values["info"],
        "resources": peak.record(),
    }  # bench/harness/peak_memory.py
    return outcome


def solve_ga_batch(task: Task, progress: ProgressCallback | None = None) -> list[CaseOutcome]:
    """GA cases sharing N and settings in :func:`skycache.ga.run_ga_batch` calls (one per set of
    seeds); if a batch raises, its cases are solved one by one, so each error lands on its case."""
    from skycache.ga import run_ga_batch

    first = task[0]
    by_point: dict[str, list[Case]] = {}
    for case in task:
        by_point.setdefault(_scenario_key(case), []).append(case)
    groups: dict[tuple[int, ...], list[list[Case]]] = {}
    for cases in by_point.values():
        groups.setdefault(tuple(c.seed for c in cases), []).append(cases)
    outcomes: dict[str, CaseOutcome] = {}
    for seeds, points in groups.items():
        started = utc_now()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                results = run_ga_batch(
                    [p[0].scenario() for p in points],
                    make_config("ga", first.config, seeds[0]),
                    list(seeds),
                    first.backend,
                    first.device,
                    first.scheme,
                    first.H,
                    progress,
                )
            except Exception:  # noqa: BLE001 - solved one by one below, each error with its case
                results = None
        cases = [c for p in points for c in p]
        if results is None:
            outcomes.update((c.key, solve_one(c, progress)) for c in cases)
            continue
        for i, (case, result) in enumerate(zip(cases, results, strict=True)):
            result = attach_bound(result, make_scheme(case.scenario(), case.scheme, case.H))
            outcome = _outcome(case, started, result, caught)
            outcome.values["info"] = {**outcome.values["info"], "ga_batch": {"cases": len(cases), "index": i}}
            outcomes[case.key] = outcome
    return [outcomes[c.key] for c in task]


def failed(case: Case, started: str, error: str, info: dict[str, Any]) -> CaseOutcome:
    """The outcome of a case that did not finish: status ``failed`` with its error."""
    values = base_values(case, started)
    values.update(status="failed", error=error, info={**info, **_warm_info(case)})
    return CaseOutcome(case.key, values, None)


def _outcome(
    case: Case, started: str, result: SolveResult, caught: list[warnings.WarningMessage]
) -> CaseOutcome:
    values = base_values(case, started)
    values.update(result_values(result))
    values["info"] = {**values["info"], **_warm_info(case)}
    if caught:
        values["info"] = {**values["info"], "warnings": _distinct(caught)}
    return CaseOutcome(case.key, values, result.solution)


def _warm_info(case: Case) -> dict[str, Any]:
    return case.info() if isinstance(case, WarmCase) else {}


def _pool_in_a_daemon(case: Case) -> str | None:
    """Why ``case`` cannot run here, if this process is daemonic and its solver may start a pool.

    A daemonic process (e.g. a Dask worker started with ``distributed.worker.daemon`` left on, the
    default of plain ``dask worker``) cannot have child processes, so a solver with a process pool
    of its own (BCD over UAVs, option ``workers``) would fail inside it. Running it with fewer
    processes instead is no way out: BCD's results depend on ``workers``."""
    if not multiprocessing.current_process().daemon:
        return None
    config = make_config(case.algorithm, case.config, case.seed)
    pool = getattr(config, "n_workers", None)  # processes for a number of runs; sys.maxsize: the most
    if pool is None or pool(sys.maxsize) <= 1:
        return None
    return (
        f"ExecutorError: this worker process is daemonic and cannot start the {case.algorithm.upper()} "
        f"process pool (option workers = {config.workers}); start the Dask workers non-daemonic "
        "(`skycache cluster worker`, or distributed.worker.daemon: False) or set workers = 1"
    )


def _scenario_key(case: Case) -> str:
    return json.dumps([case.preset, case.base, case.overrides], sort_keys=True, default=str)


def _distinct(caught: list[warnings.WarningMessage], limit: int = 10) -> list[str]:
    """The distinct warning messages a solve raised (kept with the case instead of flooding the bar)."""
    return list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))[:limit]


def result_values(result: SolveResult) -> dict[str, Any]:
    """The stored numbers of a finished solve; throughput is the numpy float64 reference's."""
    summary = result.summary()
    return {
        "status": OK,
        "solver_status": result.status,
        "throughput_mbit": summary["total_throughput_mbit"],
        "throughput_per_uav_mbit": summary["throughput_mbit"],
        "feasible": int(all(summary["feasible"])),
        "iterations": int(result.iterations),
        "evaluations": int(result.evaluations),
        "time_total_s": float(result.timings.get("total", float("nan"))),
        "timings": {k: float(v) for k, v in result.timings.items()},
        "history_mbit": [round(h, 4) for h in summary["history_mbit"]],  # 0.1 kbit: plenty for a curve
        "info": result.info,
        "scenario": result.scenario.to_dict(),
        "backend": result.backend,
        "device": result.device,
    }


def identity_values(case: Case) -> dict[str, Any]:
    """The columns that say which case a row is."""
    return {
        "experiment": case.experiment,
        "case_key": case.key,
        "solve_key": case.solve_key,
        "mode": case.mode,
        "label": case.label,
        "params": case.params(),
        "algorithm": case.algorithm,
        "variant": case.variant,
        "scheme": case.scheme,
        "seed": case.seed,
    }


def base_values(case: Case, started: str) -> dict[str, Any]:
    """Identity, scenario, settings and where it ran (this process's machine, versions, load)."""
    return {
        **identity_values(case),
        "backend": case.backend,
        "device": case.device,
        "device_name": device_name(case.backend, case.device),
        "scenario": case.scenario().to_dict(),
        "config": case.config,
        "versions": package_versions(),
        "machine": {**machine_info(), "load_avg_1min": _load()},
        "started_at": started,
        "finished_at": utc_now(),
        "source": source_fingerprint(case.algorithm, case.backend),
        "reused_from": None,
    }


# ---------------------------------------------------------------------- planning (driver side)
def plan_tasks(cases: list[Case], ga_batch: bool | None, slots: int = 1) -> list[Task]:
    """The cases as tasks, in the order of their first case.

    With ``ga_batch`` (None: on for CUDA cases, off for CPU ones) GA cases that are not timing
    measurements (``case.timed``) and share N, settings, backend, device, scheme and H form batches
    of at most :data:`GA_BATCH_MAX` cases, split so that there are at least ``slots`` tasks where
    the cases allow (every worker gets one).
    """
    groups: dict[str, list[Case]] = {}
    order: list[str] = []
    for case in cases:
        batch = (
            case.algorithm == "ga"
            and not case.timed
            and (case.device == "cuda" if ga_batch is None else ga_batch)
        )
        key = _batch_key(case) if batch else f"case {case.key}"
        if key not in groups:
            order.append(key)
        groups.setdefault(key, []).append(case)
    chunks = max(1, math.ceil(slots / max(len(order), 1)))  # pieces per group: at least `slots` tasks
    tasks: list[Task] = []
    for key in order:
        group = groups[key]
        size = min(GA_BATCH_MAX, max(1, math.ceil(len(group) / chunks)))
        tasks += [tuple(group[i : i + size]) for i in range(0, len(group), size)]
    return tasks


def _batch_key(case: Case) -> str:
    return json.dumps(
        ["ga", case.scenario().N, case.config, case.backend, case.device, case.scheme, case.H], sort_keys=True
    )


def _load() -> float | None:
    """The 1-minute load average when the case finished (the machine may be shared), None if unknown."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None
