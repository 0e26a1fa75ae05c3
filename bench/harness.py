"""Run an experiment's cases, storing each one in the results file the moment it finishes.

- Cases already in the file are skipped (resume); ``rerun_stale`` also re-solves those stored by
  other solver code, ``retry_failed`` those that failed.
- A case whose exact solve another experiment already stored is copied (``reused_from`` names
  the original row) instead of solved again.
- A case that raises is stored with status ``failed`` and its error, and the run goes on; the
  warnings a solver raises are kept with its case (``info["warnings"]``).
- Only an interrupt (Ctrl-C, a kill) stops a run, and then every case finished so far is on disk.
  A run that completes is logged (options, duration, counts) in the file's ``runs`` table.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import os
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from skycache.bench.common import device_name, machine_info, package_versions
from skycache.bench.experiments import Case, Options, build_cases
from skycache.bench.solvers import solve_case, source_fingerprint
from skycache.bench.store import OK, ResultStore
from skycache.progress import ProgressCallback
from skycache.result import SolveResult

CaseHook = Callable[[Case, dict[str, Any]], None]
"""``hook(case, stored_values)``: called after each case is stored (tests use it to interrupt a run)."""


@dataclass
class RunLog:
    """What one :func:`run_experiment` call did, by case key."""

    experiment: str
    total: int
    solved: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    seconds: float = 0.0


def run_experiment(
    experiment: str,
    options: Options,
    store: ResultStore,
    *,
    retry_failed: bool = False,
    rerun_stale: bool = False,
    reuse: bool = True,
    show_progress: bool = True,
    after_case: CaseHook | None = None,
) -> RunLog:
    """Run every case of ``experiment`` not yet in ``store``; returns what ran, was reused or skipped.

    ``retry_failed`` runs stored failures again; ``rerun_stale`` re-solves cases stored by solver
    code other than the current one (:func:`~bench.solvers.source_fingerprint`).
    """
    cases = build_cases(experiment, options)
    sources = {(c.algorithm, c.backend): source_fingerprint(c.algorithm, c.backend) for c in cases}
    done = store.finished_keys(experiment, not retry_failed, sources if rerun_stale else None)
    log = RunLog(experiment, len(cases))
    started, start = _now(), time.perf_counter()
    with _progress(experiment, len(cases), show_progress) as (advance, solver_progress):
        for case in cases:
            if case.key in done:
                log.skipped.append(case.key)
                advance(case, "skipped")
                continue
            values, solution = _reused(case, store) if reuse else (None, None)
            state = "reused"
            if values is not None:
                log.reused.append(case.key)
            else:
                advance(case, "running")
                values, solution = _solve(case, solver_progress)
                (log.solved if values["status"] == OK else log.failed).append(case.key)
                state = values["status"]
            store.record(values, solution)
            done.add(case.key)
            advance(case, state)
            if after_case is not None:
                after_case(case, values)
    log.seconds = time.perf_counter() - start
    store.record_run(
        experiment,
        dataclasses.asdict(options),
        started,
        _now(),
        log.seconds,
        {k: len(getattr(log, k)) for k in ("solved", "reused", "skipped", "failed")},
    )
    return log


def _solve(case: Case, progress: ProgressCallback) -> tuple[dict[str, Any], Any]:
    """Run one case; any exception becomes a stored failure (an interrupt is re-raised)."""
    started = _now()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = solve_case(case, progress)
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the run continues
            values = _base_values(case, started)
            values.update(
                status="failed",
                error=f"{type(exc).__name__}: {exc}",
                info={"traceback": traceback.format_exc(limit=8), "warnings": _distinct(caught)},
            )
            return values, None
    values = _base_values(case, started)
    values.update(_result_values(result))
    if caught:
        values["info"] = {**values["info"], "warnings": _distinct(caught)}
    return values, result.solution


def _distinct(caught: list[warnings.WarningMessage], limit: int = 10) -> list[str]:
    """The distinct warning messages a solve raised (kept with the case instead of flooding the bar)."""
    return list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))[:limit]


def _result_values(result: SolveResult) -> dict[str, Any]:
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


def _reused(case: Case, store: ResultStore) -> tuple[dict[str, Any] | None, Any]:
    """The stored values of an identical solve from another experiment, relabelled for ``case``."""
    source = store.find_solved(case.solve_key, source_fingerprint(case.algorithm, case.backend))
    if source is None:
        return None, None
    values = {k: v for k, v in source.values.items() if k != "solution"}
    values.update(_identity_values(case), reused_from=source.id)
    return values, store.solution(source.id)


def _identity_values(case: Case) -> dict[str, Any]:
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


def _base_values(case: Case, started: str) -> dict[str, Any]:
    return {
        **_identity_values(case),
        "backend": case.backend,
        "device": case.device,
        "device_name": device_name(case.backend, case.device),
        "scenario": case.scenario().to_dict(),
        "config": case.config,
        "versions": package_versions(),
        "machine": {**machine_info(), "load_avg_1min": _load()},
        "started_at": started,
        "finished_at": _now(),
        "source": source_fingerprint(case.algorithm, case.backend),
        "reused_from": None,
    }


def _load() -> float | None:
    """The 1-minute load average when the case finished (the machine may be shared), None if unknown."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


@contextmanager
def _progress(
    experiment: str, total: int, enabled: bool
) -> Iterator[tuple[Callable[[Case, str], None], ProgressCallback]]:
    """A rich bar of cases done / total with the current case, and a second bar for its solver."""
    if not enabled:
        yield (lambda case, state: None), (lambda done, total, best: None)
        return
    console = Console(stderr=True)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, TextColumn("{task.fields[note]}"), console=console) as bar:
        cases = bar.add_task(f"{experiment}", total=total, note="")
        solver = bar.add_task("  solver", total=None, note="", visible=False)
        finished = 0

        def advance(case: Case, state: str) -> None:
            nonlocal finished
            if state == "running":
                bar.update(cases, note=case.label)
                bar.reset(solver, total=None, visible=True, note="")
                return
            finished += 1
            bar.update(cases, completed=finished, note=f"{case.label}: {state}")
            bar.update(solver, visible=False)
            if state not in (OK, "skipped", "reused"):
                console.print(f"[red]case failed[/red] {case.label}")

        def solver_update(done: int, steps: int, best: float) -> None:
            bar.update(solver, completed=done, total=steps, note=f"best {best / 1e6:.3f} Mbit")

        yield advance, solver_update
