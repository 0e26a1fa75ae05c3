"""``solve``: Algorithm 1 on an applied scheme, one independent run per UAV and start point, optionally in worker processes."""

from __future__ import annotations

import multiprocessing as mp
import queue
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np

from skycache.arguments import require
from skycache.bcd.config import BCDConfig
from skycache.bcd.starts import start_points
from skycache.bcd.subproblems import ProblemSet
from skycache.bcd.uav import UAVOutcome, UAVTask, solve_uav
from skycache.errors import SolveInterrupted
from skycache.interrupt import INTERRUPTED, deferred_interrupt
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme
from skycache.solution import Solution
from skycache.solver_warnings import captured_warnings, merge, summarise

SUMMED_TIMINGS = ("build_summed", "compile_summed", "solve_summed", "evaluate_summed")
"""Timing keys [s] summed over every run (UAV and start), each timed in the process that ran it: with
several worker processes their sum exceeds the wall-clock ``loop`` (``docs/files.md``)."""
_QUEUE = None  # progress queue of a worker process (set by _init_worker)
_PROBLEMS: dict[tuple, ProblemSet] = {}  # subproblems of a worker process (its pool lives for one run)


def run_bcd(
    scenario: Scenario,
    config: BCDConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    scheme: str = "com",
    H: float = DEFAULT_ALTITUDE,
    progress: ProgressCallback | None = None,
    *,
    initial: Solution | None = None,
    starts: Sequence[Solution] = (),
) -> SolveResult:
    """:func:`solve` on ``make_scheme(scenario, scheme, H)``: ``scenario`` is the one before the scheme.

    ``scheme`` is "com", "3d-op" or "2d-2uav" (MODEL.md section 8); ``H`` the altitude [m] of 2d-2uav.
    """
    return solve(
        make_scheme(scenario, scheme, H), config, backend, device, progress, initial=initial, starts=starts
    )


def solve(
    scheme: Scheme,
    config: BCDConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    *,
    initial: Solution | None = None,
    starts: Sequence[Solution] = (),
) -> SolveResult:
    """Maximise P1 by block coordinate descent (Algorithm 1) on the applied ``scheme``, from one or more starts.

    Parameters
    ----------
    scheme : Scheme                ``make_scheme(scenario, name, H)``: the scenario to solve and what it fixes
    config : BCDConfig             options (default ``BCDConfig()``); ``config.starts`` picks the structured starts
    backend, device : str          model backend of the true-objective evaluations (``kernels.get_backend``)
    progress : callable            ``progress(done, total, best_bits)`` after every block update
    initial : Solution             replaces the authors' initial point (a solution of the scheme's scenario)
    starts : sequence of Solution  further start points (e.g. another solver's result), repaired or discarded
                                   by :func:`bcd.starts.repair`

    Returns
    -------
    SolveResult with, per UAV, the best admissible point over all its starts, the total incumbent
    objective after each block update (``history`` [bit], non-decreasing), and timings [s]: wall-clock
    ``loop`` and ``total``, and :data:`SUMMED_TIMINGS`, the build, compile (first solve), solve and
    evaluate times summed over the runs (over the worker processes: more than ``loop`` with several).

    Raises
    ------
    SolveInterrupted
        Ctrl-C: the runs stop before their next outer iteration (worker processes are terminated,
        their unfinished runs keep the start point); carries the result of the incumbents so far
        (status "interrupted").
    """
    t_start = time.perf_counter()
    require(scheme, Scheme, "scheme")
    config = config or BCDConfig()
    sc = scheme.scenario
    points, discarded = start_points(scheme, config, initial, starts)
    tasks = [
        UAVTask(scheme, m, *point, config, backend, device, start=name)
        for m in range(sc.M)
        for name, point in points[m]
    ]
    workers = config.n_workers(len(tasks))
    per_run = config.max_outer * (2 * config.max_inner + 1)  # most block updates of one run
    total = len(tasks) * per_run
    best = np.zeros(sc.M)
    done = [0]

    def on_update(m: int, best_F: float) -> None:
        done[0] += 1
        best[m] = max(best[m], best_F)
        if progress is not None:
            progress(min(done[0], total - 1), total, float(best.sum()))

    t_loop = time.perf_counter()
    with deferred_interrupt() as interrupted:
        if workers == 1:
            problems = tasks[0].problem_set()
            outcomes = [_solve_uav(task, on_update, problems, interrupted) for task in tasks]
        else:
            outcomes = _parallel(tasks, workers, on_update, interrupted)
    loop_s = time.perf_counter() - t_loop
    result = _assemble(scheme, outcomes, config, backend, device, workers, discarded)
    result.timings.update(loop=loop_s, total=time.perf_counter() - t_start)
    if result.status == INTERRUPTED:
        raise SolveInterrupted(f"BCD interrupted after {result.iterations} outer iterations", [result])
    if progress is not None:
        progress(total, total, result.total_throughput)
    return result


def _init_worker(q: mp.Queue) -> None:
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's: it ends the workers
    _QUEUE = q
    _PROBLEMS.clear()


def _worker(task: UAVTask) -> UAVOutcome:
    key = task.problem_key()
    if key not in _PROBLEMS:
        _PROBLEMS[key] = task.problem_set()
    return _solve_uav(task, lambda m, F: _QUEUE.put((m, F)), _PROBLEMS[key])


def _solve_uav(
    task: UAVTask,
    on_update: Callable[[int, float], None],
    problems: ProblemSet,
    interrupted: Callable[[], bool] = lambda: False,
) -> UAVOutcome:
    """:func:`solve_uav` with the warnings it raises (cvxpy's "Solution may be inaccurate" of an
    ``optimal_inaccurate`` subproblem) captured into the outcome, in whichever process it runs."""
    with captured_warnings() as caught:
        outcome = solve_uav(task, on_update, problems, interrupted)
    outcome.warnings = summarise(caught)
    return outcome


def start_method(device: str) -> str:
    """How worker processes start: forked for the CPU; spawned for CUDA, because a child forked from a
    process that already holds a CUDA context cannot use it (CUDA error 3, seen on an H100)."""
    return "fork" if device == "cpu" else "spawn"


def _parallel(
    tasks: list[UAVTask],
    workers: int,
    on_update: Callable[[int, float], None],
    interrupted: Callable[[], bool],
) -> list[UAVOutcome]:
    """Run :func:`solve_uav` per UAV in ``workers`` processes, relaying progress through a queue.

    After Ctrl-C (``interrupted()``) the workers are terminated; the finished tasks keep their
    outcomes, the others their start point (:func:`solve_uav` stopped before its first iteration).
    """
    ctx = mp.get_context(start_method(tasks[0].device))
    q: mp.Queue = ctx.Queue()
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q,)
    ) as pool:
        futures = [pool.submit(_worker, task) for task in tasks]
        while not all(f.done() for f in futures) and not interrupted():
            try:
                on_update(*q.get(timeout=0.05))
            except queue.Empty:
                pass
        if interrupted():
            return _cut(pool, tasks, futures)
        outcomes = [f.result() for f in futures]
    while True:
        try:
            on_update(*q.get_nowait())
        except queue.Empty:
            break
    return outcomes


def _cut(pool: ProcessPoolExecutor, tasks: list[UAVTask], futures: list[Future]) -> list[UAVOutcome]:
    """The outcomes after Ctrl-C: the finished futures' and, for the others, the start point; the
    workers are terminated (what ``ProcessPoolExecutor.terminate_workers`` of Python 3.14 does; the
    pool then marks the other futures broken: cancelling them first races with that on Python 3.11)."""
    outcomes = [f.result() if f.done() else None for f in futures]
    for process in list(pool._processes.values()):
        process.terminate()
    problems = tasks[0].problem_set()
    return [
        o if o is not None else solve_uav(task, None, problems, lambda: True)
        for o, task in zip(outcomes, tasks)
    ]


def best_run(runs: list[UAVOutcome]) -> UAVOutcome:
    """The run of one UAV to keep: feasible before infeasible, then the largest F, then the earlier start."""
    return max(runs, key=lambda o: (o.feasible, o.F))


def uav_history(runs: list[UAVOutcome]) -> np.ndarray:
    """Incumbent F [bit] of one UAV over its runs, in run order, after every block update (non-decreasing)."""
    h = np.concatenate([np.asarray(o.history or [o.F], dtype=float) for o in runs])
    return np.maximum.accumulate(h)


def _assemble(
    scheme: Scheme,
    outcomes: list[UAVOutcome],
    config: BCDConfig,
    backend: str,
    device: str,
    workers: int,
    discarded: list[dict],
) -> SolveResult:
    """Keep the best run per UAV and stack the UAVs' incumbents into one :class:`SolveResult`."""
    M = scheme.scenario.M
    runs = [[o for o in outcomes if o.m == m] for m in range(M)]
    chosen = [best_run(r) for r in runs]
    sol = Solution(
        q=np.stack([o.q for o in chosen]),
        tau=np.stack([o.tau for o in chosen]),
        Pu=np.stack([o.Pu for o in chosen]),
        Ps=np.stack([o.Ps for o in chosen]),
    )
    histories = [uav_history(r) for r in runs]
    K = max(len(h) for h in histories)
    history = np.sum([np.concatenate([h, np.full(K - len(h), h[-1])]) for h in histories], axis=0)
    timings: dict[str, float] = dict.fromkeys(SUMMED_TIMINGS, 0.0)
    subproblems: dict[str, dict[str, float]] = {}
    for o in outcomes:
        for kind, t in o.timings.items():
            agg = subproblems.setdefault(
                kind, {"build_s": 0.0, "compile_s": 0.0, "solve_s": 0.0, "solves": 0}
            )
            for k, v in t.items():
                agg[k] += v
            if kind == "evaluate":
                timings["evaluate_summed"] += t["solve_s"]
            else:
                timings["build_summed"] += t["build_s"]
                timings["compile_summed"] += t["compile_s"]
                timings["solve_summed"] += t["solve_s"]
    statuses = [o.status for o in chosen]
    status = (
        INTERRUPTED
        if any(o.status == INTERRUPTED for o in outcomes)
        else next(
            (s for s in ("solver_failed", "infeasible", "max_iterations") if s in statuses), "converged"
        )
    )
    builds: dict[str, int] = {}
    for o in outcomes:
        for k, v in o.builds.items():
            builds[k] = builds.get(k, 0) + v
    info = {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(config).items()},
        "workers": workers,
        "uav_status": statuses,
        "uav_start": [o.start for o in chosen],
        "outer_iterations": [sum(o.outer for o in r) for r in runs],
        "inner_iterations": [sum(o.inner for o in r) for r in runs],
        "dts_repairs": [sum(o.dts_repairs for o in r) for r in runs],
        "updates": [_add_updates(r) for r in runs],
        "starts": [
            [
                {
                    "start": o.start,
                    "F_mbit": o.F / 1e6,
                    "feasible": o.feasible,
                    "status": o.status,
                    "outer": o.outer,
                    "inner": o.inner,
                    "updates": o.updates,
                }
                for o in r
            ]
            for r in runs
        ],
        "starts_discarded": discarded,
        "failures": [f for o in outcomes for f in o.failures],
        "builds": builds,
        "subproblems": subproblems,
        "uav_history_mbit": [(h / 1e6).tolist() for h in histories],
        "trace": [[{"start": o.start, **t} for o in r for t in o.trace] for r in runs],
        "fixed_altitude": scheme.altitude,
    }
    return SolveResult(
        algorithm="bcd",
        scheme=scheme.name,
        scenario=scheme.scenario,
        solution=sol,
        evaluation=evaluate_solution(scheme.scenario, sol),
        history=history,
        iterations=max(info["outer_iterations"]),
        evaluations=sum(o.evaluations for o in outcomes),
        timings=timings,
        status=status,
        backend=backend,
        device=device,
        seed=None,
        info=info,
        warnings=merge(o.warnings for o in outcomes),
    )


def _add_updates(runs: list[UAVOutcome]) -> dict[str, dict[str, int]]:
    """Accepted and rejected candidates per block, summed over one UAV's runs."""
    total: dict[str, dict[str, int]] = {}
    for o in runs:
        for block, counts in o.updates.items():
            agg = total.setdefault(block, {"accepted": 0, "rejected": 0})
            for k, v in counts.items():
                agg[k] += v
    return total
