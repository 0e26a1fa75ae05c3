"""Warm starts along a sweep: a grid point solved again from its neighbours' solutions.

After the cold cases of an experiment are stored, the harness (``bench/harness/runner.py``) runs *warm
passes*. In each, every successful stored case ``p`` of a solver that takes start points
(:attr:`skycache.solvers.SolverEntry.takes_starts`: BCD, NLP) in a panel with ``warm_start`` on is
compared with its grid neighbours ``q``: the cases one value away along one axis of the panel grid
(the axis's values in increasing order), every other axis equal, with the same panel, algorithm,
variant, scheme, seed, backend, device, settings and mode, and the same N = T/dt and M as ``p``
(a solution of another shape cannot start ``p``: a T, dt or M axis has no transferable neighbour).

``q``'s best stored solution (its cold case or its warm cases), with the scheme's fixed altitude and
powers applied (:func:`skycache.nlp.solver.fixed_by_scheme`), is evaluated on ``p``'s applied scheme by the float64
reference (:func:`skycache.kernels.numpy_backend.evaluate_solution`). When every UAV is feasible
there and the total throughput exceeds ``p``'s best stored result (cold or warm, feasible ones
first) by more than a relative :data:`RTOL`, ``p`` gets a :class:`WarmCase`: ``p`` solved with the
improving neighbours' solutions as ``starts``, variant ``"<variant>+warm"``. BCD (whose incumbent
is the best admissible point it visits, under either acceptance) and the NLP keep the best point
over their starts, so a warm case's result is never below the best neighbour's value at ``p``. One
warm case per point and pass takes every improving neighbour as a start.

A warm case's key is derived from ``p``'s key and the keys of the rows whose solutions start it, so
it is stored once and a re-run skips it; its solve identity adds the start solutions' digests, so
identical warm solves of other experiments are reused. Passes repeat (a warmed point may improve
its own neighbour) until one creates no case to run, at most as many passes as the longest axis has
values. A ``--quick`` run makes none unless ``warm_start`` is given explicitly (``--warm-start``).

The report's tables and figures show, per cold case, the harness's result along the sweep:
:func:`harness_rows` keeps the better of the cold case and its warm cases, as the cold case's run,
at the cost of both solves.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycache.bench.harness.experiments import Case
from skycache.bench.harness.solve_case import make_config
from skycache.bench.harness.store import ResultStore, Row
from skycache.bench.harness.sweep_file import Sweep
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import Scheme, make_scheme
from skycache.solution import Solution
from skycache.solvers import get_solver, solve

WARM_SUFFIX = "+warm"
"""Appended to the variant of a warm case (``default+warm``, ``paper+warm``)."""
RTOL = 1e-6
"""Relative gain over a point's best stored throughput that a neighbour's solution must exceed."""


@dataclass(frozen=True)
class WarmCase(Case):
    """A case solved again from the solutions of other stored cases (``starts``).

    ``warm_of`` is the key of the cold case it solves again, ``warm_from`` the keys of the stored
    cases whose solutions are its ``starts`` (in that order).
    """

    warm_of: str = ""
    warm_from: tuple[str, ...] = ()
    starts: tuple[Solution, ...] = field(default=(), compare=False, repr=False)

    def params(self) -> dict[str, Any]:
        return {**super().params(), "warm_of": self.warm_of, "warm_from": list(self.warm_from)}

    def info(self) -> dict[str, Any]:
        """What the stored case's ``info`` records of its starts."""
        return {"warm_of": self.warm_of, "warm_from": list(self.warm_from)}

    @functools.cached_property
    def key(self) -> str:
        text = json.dumps([self.warm_of, list(self.warm_from)])
        return hashlib.sha1(text.encode()).hexdigest()[:20]

    @functools.cached_property
    def solve_key(self) -> str:
        identity = {**self.solve_identity(), "starts": [solution_digest(s) for s in self.starts]}
        return hashlib.sha1(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()[:20]


def solve_warm(case: WarmCase, progress: ProgressCallback | None = None) -> SolveResult:
    """Solve ``case`` through the registry's :func:`~skycache.solvers.solve` with its ``starts``."""
    config = make_config(case.algorithm, case.config, case.seed)
    scheme = make_scheme(case.scenario(), case.scheme, case.H)
    return solve(case.algorithm, scheme, config, case.backend, case.device, progress, starts=case.starts)


def solution_digest(solution: Solution) -> str:
    """A digest of the solution's float64 arrays (exact: equal digests, equal starts)."""
    digest = hashlib.sha1()
    for name in ("q", "tau", "Pu", "Ps"):
        digest.update(np.ascontiguousarray(getattr(solution, name), dtype=np.float64).tobytes())
    return digest.hexdigest()[:16]


def warm_enabled(case: Case, sweep: Sweep, warm_start: bool | None) -> bool:
    """Whether ``case`` may get warm cases: its solver takes starts, its panel has a grid, and warm
    starts are on: ``warm_start`` (the command line's), else the panel's ``warm_start`` key, which
    a ``--quick`` case ignores (off: a smoke run keeps the case list of its sweep)."""
    if warm_start is None:
        warm_start = sweep.panel(case.panel).warm_start and case.mode != "quick"
    return warm_start and bool(case.point) and get_solver(case.algorithm).takes_starts


def max_passes(cases: Iterable[Case]) -> int:
    """The most warm passes a run makes: the number of values of its longest axis."""
    values: dict[tuple[str, str], set[float]] = defaultdict(set)
    for case in cases:
        for name, value in case.point:
            values[(case.panel, name)].add(value)
    return max((len(v) for v in values.values()), default=0)


def warm_cases(cases: list[Case], store: ResultStore, rows: list[Row]) -> list[WarmCase]:
    """The warm cases of one pass over ``cases`` (those :func:`warm_enabled`), given the successful
    stored ``rows`` of their experiment; see the module docstring."""
    from skycache.nlp.solver import fixed_by_scheme  # imports CasADi: only when a pass runs

    best = best_rows(rows)
    solutions: dict[int, Solution] = {}
    out = []
    for group in _groups(cases).values():
        for p in group:
            mine = best.get(p.key)
            if mine is None:
                continue
            scheme = make_scheme(p.scenario(), p.scheme, p.H)
            floor = _value(mine)
            sources, starts = [], []
            for q in _neighbours(p, group):
                theirs = best.get(q.key)
                if theirs is None or not _same_shape(scheme, q):
                    continue
                if theirs.id not in solutions:
                    solutions[theirs.id] = store.solution(theirs.id)
                start = fixed_by_scheme(scheme, solutions[theirs.id])
                judged = evaluate_solution(scheme.scenario, start)
                gain = float(judged.throughput.sum()) / 1e6
                if bool(np.all(judged.feasible)) and gain > floor + RTOL * abs(floor):
                    sources.append(theirs.case_key)
                    starts.append(start)
            if sources:
                same = {f.name: getattr(p, f.name) for f in dataclasses.fields(Case)}
                same["variant"] = p.variant + WARM_SUFFIX
                out.append(WarmCase(**same, warm_of=p.key, warm_from=tuple(sources), starts=tuple(starts)))
    return out


def run_warm_passes(
    cases: list[Case],
    store: ResultStore,
    rows: Callable[[], list[Row]],
    run: Callable[[list[WarmCase]], None],
    done: set[str],
) -> list[WarmCase]:
    """Warm passes over ``cases`` (those :func:`warm_enabled`) until one has no case to run.

    ``rows()`` gives the successful stored rows of the experiment, ``run(warm)`` solves and stores
    warm cases, ``done`` holds the case keys already stored (not run again). Returns the warm cases
    this run decided, stored before or run now.
    """
    decided: dict[str, WarmCase] = {}
    for _ in range(max_passes(cases)):
        todo = []
        for warm in warm_cases(cases, store, rows()):
            if warm.key not in decided and warm.key not in done:
                todo.append(warm)
            decided.setdefault(warm.key, warm)
        if not todo:
            break
        run(todo)
    return list(decided.values())


def best_rows(rows: list[Row]) -> dict[str, Row]:
    """Per cold case key, its best row of ``rows`` (successful ones), cold or warm: feasible first,
    then throughput. A point may have several warm rows (one per pass that improved it); this is the
    point's warm-started result."""
    best: dict[str, Row] = {}
    for row in rows:
        cold = row.params.get("warm_of") or row.case_key
        if cold not in best or _rank(row) > _rank(best[cold]):
            best[cold] = row
    return best


COSTS = ("time_total_s", "iterations", "evaluations")
"""What getting a row's number cost: the report adds a warm case's to its cold case's."""


def harness_rows(rows: Iterable[Row]) -> list[Row]:
    """The harness's result along the sweep: one row per cold case of ``rows``, in their order.

    A cold case keeps its own row unless a successful warm case of it ranks higher (feasible first,
    then throughput, as in :func:`best_rows`); then its row carries the cold case's identity
    (``case_key``, ``label``, ``variant``, ``params``: the same run) with the best warm case's
    solution, numbers and ``info`` (whose ``warm_of`` :func:`from_warm` reads), at the cost of both
    solves: ``time_total_s``, ``iterations``, ``evaluations`` and each ``timings`` phase are the
    cold case's plus the warm re-solve's. A failed warm case changes nothing; a warm row whose cold case is not in ``rows`` is
    left out (the result it improves, and its cost, are not known).
    """
    rows = list(rows)
    warm: dict[tuple[str | None, str], list[Row]] = defaultdict(list)
    for row in rows:
        if row.params.get("warm_of") and row.ok:
            warm[(row.experiment, row.params["warm_of"])].append(row)
    out = []
    for row in rows:
        if row.params.get("warm_of"):
            continue
        best = row
        for other in warm.get((row.experiment, row.case_key), ()):
            if not best.ok or _rank(other) > _rank(best):
                best = other
        out.append(row if best is row else _warm_result(row, best))
    return out


def orphan_warm_rows(rows: Iterable[Row]) -> list[Row]:
    """The warm rows of ``rows`` solved by other solver code than their cold case's row.

    A warm re-solve belongs to the run of its cold case (same experiment, ``warm_of``). When the cold
    case is re-solved by new code (``--rerun-stale``), that run's warm pass decides afresh which points
    a neighbour's solution improves; an earlier warm row it did not repeat belongs to no current run,
    and counting it would credit the new run with the old code's result. A report leaves such rows out.
    """
    rows = list(rows)
    cold = {(r.experiment, r.case_key): r.source for r in rows if not r.params.get("warm_of")}
    return [
        r
        for r in rows
        if r.params.get("warm_of") and cold.get((r.experiment, r.params["warm_of"]), r.source) != r.source
    ]


def cold_variant(row: Row) -> str:
    """The variant of the run a case belongs to: a warm case's (``<v>+warm``) is its cold case's ``<v>``."""
    return row.params["variant"].removesuffix(WARM_SUFFIX)


def from_warm(row: Row) -> bool:
    """Whether a row's numbers come from a warm case (a warm row, or a :func:`harness_rows` row it won)."""
    return bool((row.info or {}).get("warm_of"))


def _warm_result(cold: Row, warm: Row) -> Row:
    """``warm``'s result as ``cold``'s row, its costs the sum of both (see :func:`harness_rows`)."""
    cold_t, warm_t = cold.timings or {}, warm.timings or {}
    return dataclasses.replace(
        warm,
        **{k: getattr(cold, k) for k in ("case_key", "label", "variant", "params")},
        **{k: _total(getattr(cold, k), getattr(warm, k)) for k in COSTS},
        timings={k: _total(cold_t.get(k), warm_t.get(k)) for k in {**cold_t, **warm_t}},
    )


def _total(*costs: float | None) -> float | None:
    """The sum of the known costs (None when none is)."""
    known = [c for c in costs if c is not None]
    return sum(known) if known else None


def _rank(row: Row) -> tuple[bool, float]:
    return bool(row.feasible), float(row.throughput_mbit)


def _value(row: Row) -> float:
    """The throughput [Mbit] a start must beat: the row's, or -inf when it is infeasible."""
    return float(row.throughput_mbit) if row.feasible else -math.inf


def _groups(cases: list[Case]) -> dict[str, list[Case]]:
    """The cases by everything but their grid point (one group: one curve of one panel)."""
    groups: dict[str, list[Case]] = defaultdict(list)
    for c in cases:
        names = tuple(name for name, _ in c.point)
        ident = [c.experiment, c.mode, c.panel, names, c.algorithm, c.variant, c.scheme, c.H, c.seed]
        ident += [c.backend, c.device, c.config, c.preset, c.base]
        groups[json.dumps(ident, sort_keys=True, default=str)].append(c)
    return groups


def _neighbours(p: Case, group: list[Case]) -> list[Case]:
    """The cases of ``group`` one value away from ``p`` along one axis, every other axis equal."""
    out = []
    for axis in range(len(p.point)):
        line = [c for c in group if _others(c, axis) == _others(p, axis)]
        values = sorted({c.point[axis][1] for c in line})
        i = values.index(p.point[axis][1])
        near = {values[j] for j in (i - 1, i + 1) if 0 <= j < len(values)}
        out += [c for c in line if c.point[axis][1] in near]
    return out


def _others(case: Case, axis: int) -> tuple[tuple[str, float], ...]:
    return case.point[:axis] + case.point[axis + 1 :]


def _same_shape(scheme: Scheme, q: Case) -> bool:
    """Whether ``q``'s solutions have the shape (M, N) of ``scheme``'s scenario."""
    other = make_scheme(q.scenario(), q.scheme, q.H).scenario
    return (other.M, other.N) == (scheme.scenario.M, scheme.scenario.N)
