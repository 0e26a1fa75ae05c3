"""``skycache bench --dry-run``: the cases a run would cover, which are stored, and how long the rest
should take by the times already stored.

The estimate of a case is the mean solve time (``time_total_s``; a GA batch's time divided by its
cases) of the successful, solved (not copied) cases in the results file with the same algorithm,
N, backend and device. Warm cases (:mod:`skycache.bench.harness.warm_start`) are decided from the stored
cold results, so they cannot be listed beforehand: the summary says how many cases may get one.
Nothing is claimed, solved or written.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

from skycache.bench.harness.experiments import Case
from skycache.bench.harness.store import ResultStore, Row

TimingKey = tuple[str, int, str, str]
"""(algorithm, N, backend, device)."""


def stored_timings(store: ResultStore | None) -> dict[TimingKey, float]:
    """Mean solve time [s] per (algorithm, N, backend, device) over the stored successful solves."""
    if store is None:
        return {}
    times: dict[TimingKey, list[float]] = defaultdict(list)
    for row in store.rows():
        seconds = _seconds(row)
        if row.ok and row.reused_from is None and seconds is not None:
            times[_row_key(row)].append(seconds)
    return {k: sum(v) / len(v) for k, v in times.items()}


def case_key(case: Case) -> TimingKey:
    return (case.algorithm, case.scenario().N, case.backend, case.device)


def plan_lines(
    experiment: str,
    cases: list[Case],
    stored: set[str],
    timings: dict[TimingKey, float],
    workers: int | None,
    warm: int = 0,
) -> list[str]:
    """One line per case (stored or to run, with its estimate), then a summary line; ``warm`` cases
    may get warm cases (a line says so when there are any)."""
    lines = [f"{experiment}: {len(cases)} cases"]
    todo_s: list[float] = []
    unknown = 0
    for case in cases:
        if case.key in stored:
            lines.append(f"  stored  {case.label}")
            continue
        estimate = timings.get(case_key(case))
        if estimate is None:
            unknown += 1
        else:
            todo_s.append(estimate)
        lines.append(f"  to run  {case.label}  (~{_duration(estimate)})")
    n_todo = len(cases) - sum(c.key in stored for c in cases)
    summary = f"{experiment}: {len(cases) - n_todo} already stored, {n_todo} to run"
    if todo_s:
        total = sum(todo_s)
        summary += (
            f"; estimated {_duration(total)} for {len(todo_s)} of them from stored timings "
            "(mean per algorithm, N, backend and device)"
        )
        if workers and workers > 1:
            summary += f", about {_duration(total / workers)} on {workers} workers"
    if unknown:
        summary += f"; {unknown} without a stored timing to estimate from"
    lines.append(summary)
    if warm:
        lines.append(
            f"{experiment}: warm starts on for {warm} BCD/NLP cases: their warm cases are decided after "
            "the cold ones are stored and cannot be listed beforehand (--no-warm-start: none)"
        )
    return lines


def _row_key(row: Row) -> TimingKey:
    scenario: dict[str, Any] = row.scenario
    return (row.algorithm, round(scenario["T"] / scenario["dt"]), row.backend, row.device)


def _seconds(row: Row) -> float | None:
    seconds = row.time_total_s
    if seconds is None or not math.isfinite(seconds):
        return None
    batch = (row.info or {}).get("ga_batch")
    return seconds / batch["cases"] if isinstance(batch, dict) and batch.get("cases") else seconds


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "no estimate"
    if seconds < 60:
        return f"{seconds:.1f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"
