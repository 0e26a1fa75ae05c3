"""``solve``: Algorithm 1 on an applied scheme, one independent run per UAV and start point, optionally in worker processes."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import queue
import signal
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

import numpy as np

from skycache.arguments import require
from skycache.bcd.config import BCDConfig
from skycache.bcd.starts import start_points
from skycache.bcd.subproblems import BUILDS, ProblemSet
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
from skycache.workers import terminate_workers

SUMMED_TIMINGS = ("build_summed", "compile_summed", "solve_summed", "evaluate_summed")
"""Timing keys [s] summed over every run (UAV and start), each timed in the process that ran it: with
several worker processes their sum exceeds the wall-clock ``loop`` (``docs/files.md``)."""
STALL_RTOL = 1e-6
"""The relative gain in F by which a run raises its UAV's best (``BCDConfig.stall_starts``)."""
CACHE_SIZE = 4
"""Built problem sets a process keeps (:func:`problem_set`; the least recently used is dropped)."""
_QUEUE = None  # progress queue of a worker process (set by _init_worker)
_PROBLEMS: OrderedDict[tuple, ProblemSet] = OrderedDict()
"""This process's built and compiled subproblems by :meth:`UAVTask.problem_key`, kept across solves
(starts, UAVs, sweep points); worker processes forked from this one inherit them."""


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
    runs = [
        [
            UAVTask(scheme, m, *point, config, backend, device, start=name)
            for name, point in _ordered(config, mine)
        ]
        for m, mine in enumerate(points)
    ]
    n_runs = sum(len(r) for r in runs)
    workers = config.n_workers(n_runs)
    per_run = config.max_outer * (2 * config.max_inner + 1)  # most block updates of one run
    total = n_runs * per_run
    best = np.zeros(sc.M)
    done = [0]

    def on_update(m: int, best_F: float) -> None:
        done[0] += 1
        best[m] = max(best[m], best_F)
        if progress is not None:
            progress(min(done[0], total - 1), total, float(best.sum()))

    t_loop = time.perf_counter()
    with deferred_interrupt() as interrupted:
        problems = problem_set(runs[0][0])
        if workers == 1:
            warm: dict = {}
            outcomes = _sequential(runs, config.stall(), on_update, problems, interrupted)
        else:
            warm = _warm_up(runs[0][0], problems) if start_method(device) == "fork" else {}
            outcomes = _parallel(runs, workers, config.stall(), on_update, interrupted)
    loop_s = time.perf_counter() - t_loop
    skipped = [
        {"uav": task.m, "start": task.start}
        for r in runs
        for task in r
        if not any(o.m == task.m and o.start == task.start for o in outcomes)
    ]
    result = _assemble(scheme, outcomes, config, backend, device, workers, discarded, warm, skipped)
    result.timings.update(loop=loop_s, total=time.perf_counter() - t_start)
    if result.status == INTERRUPTED:
        raise SolveInterrupted(f"BCD interrupted after {result.iterations} outer iterations", [result])
    if progress is not None:
        progress(total, total, result.total_throughput)
    return result


def problem_set(task: UAVTask) -> ProblemSet:
    """This process's :class:`ProblemSet` for ``task``'s key (:meth:`UAVTask.problem_key`): built and
    compiled once, re-used by every later run with that key (other starts, UAVs, scenarios that differ
    only in Parameter values); the :data:`CACHE_SIZE` most recently used are kept."""
    key = task.problem_key()
    if key in _PROBLEMS:
        _PROBLEMS.move_to_end(key)
    else:
        _PROBLEMS[key] = task.problem_set()
        while len(_PROBLEMS) > CACHE_SIZE:
            _PROBLEMS.popitem(last=False)
    return _PROBLEMS[key]


def _ordered(config: BCDConfig, points: list[tuple[str, tuple]]) -> list[tuple[str, tuple]]:
    """One UAV's named starts in the order they run (:meth:`BCDConfig.run_order`)."""
    by_name = dict(points)
    return [(name, by_name[name]) for name in config.run_order([n for n, _ in points])]


def _pays(run: UAVOutcome, best: UAVOutcome | None) -> bool:
    """Whether ``run`` raises its UAV's best so far: the first run, feasible over infeasible, else F
    above ``(1 + STALL_RTOL)`` times the best's."""
    if best is None:
        return True
    if run.feasible != best.feasible:
        return run.feasible
    return run.F > best.F * (1.0 + STALL_RTOL) if best.F > 0 else run.F > best.F


def counted(done: list[UAVOutcome | None], stall: int | None, always: int = 0) -> int | None:
    """How many of one UAV's runs (in run order; None: not finished) count under the stall rule: the
    position after which ``stall`` runs in a row did not pay (:func:`_pays`), never before the first
    ``always`` (the user starts), every run without the rule; None while that depends on a run not
    finished. A run past that position is not part of the result, so the result is the same
    whatever the process layout."""
    best, idle = None, 0
    for k, run in enumerate(done):
        if stall is not None and idle >= stall and k >= always:
            return k
        if run is None:
            return None
        if _pays(run, best):
            best, idle = run, 0
        else:
            idle += 1
    return len(done)


def _sequential(
    runs: list[list[UAVTask]],
    stall: int | None,
    on_update: Callable[[int, float], None],
    problems: ProblemSet,
    interrupted: Callable[[], bool],
) -> list[UAVOutcome]:
    """Each UAV's runs one after the other in this process until the stall rule stops them (after
    Ctrl-C only a UAV's first run, which then returns its start point)."""
    outcomes = []
    for tasks in runs:
        done: list[UAVOutcome | None] = [None] * len(tasks)
        for k, task in enumerate(tasks):
            if counted(done, stall, _users(tasks)) is not None or (k and interrupted()):
                break
            done[k] = _solve_uav(task, on_update, problems, interrupted)
        outcomes += [o for o in done if o is not None][: counted(done, stall, _users(tasks)) or None]
    return outcomes


def _users(tasks: list[UAVTask]) -> int:
    """The user starts among one UAV's runs (they come first under the stall rule and always run)."""
    return sum(task.start.startswith("user-") for task in tasks)


def _warm_up(task: UAVTask, problems: ProblemSet) -> dict:
    """Build and compile ``task``'s subproblems in this process before the worker processes fork from
    it (they inherit them, so none compiles its own): one outer iteration of one inner iteration from
    the task's start, whose result is not used. Returns the builds and the build and compile seconds
    it took, ``{}`` when the set was compiled already (by an earlier solve in this process)."""
    trajectory = problems.built.get("trajectory")
    if trajectory is not None and trajectory.solves:
        return {}
    builds0, timing0 = dict(BUILDS), problems.timing()
    once = dataclasses.replace(
        task, config=dataclasses.replace(task.config, max_outer=1, max_inner=1, verbose=0)
    )
    solve_uav(once, None, problems)
    timing = {
        kind: {k: t[k] - timing0.get(kind, {}).get(k, 0.0) for k in ("build_s", "compile_s")}
        for kind, t in problems.timing().items()
    }
    return {"builds": {k: BUILDS[k] - builds0.get(k, 0) for k in BUILDS}, "timings": timing}


def _init_worker(q: mp.Queue) -> None:
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's: it ends the workers
    _QUEUE = q


def _worker(task: UAVTask) -> UAVOutcome:
    return _solve_uav(task, lambda m, F: _QUEUE.put((m, F)), problem_set(task))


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
    runs: list[list[UAVTask]],
    workers: int,
    stall: int | None,
    on_update: Callable[[int, float], None],
    interrupted: Callable[[], bool],
) -> list[UAVOutcome]:
    """Run :func:`solve_uav` over ``workers`` processes, relaying progress through a queue.

    A free worker takes the next start of the UAV with the fewest runs in flight whose stall rule
    (:func:`counted`) is still open, so the workers stay busy while every UAV's runs are decided in
    run order; a run submitted past its UAV's stop is cancelled, or its result left out. Once every
    run in flight is past its UAV's stop and nothing is left to submit, the workers are terminated
    instead of waited for (at T = 20 s UAV 2's `initial` run, started ahead of the rule, was waited
    for 0.2-1.0 s; docs/bcd.md). After Ctrl-C (``interrupted()``) the workers are terminated; the
    finished runs keep their outcomes, those in flight (and a UAV's first run) their start point.
    """
    ctx = mp.get_context(start_method(runs[0][0].device))
    q: mp.Queue = ctx.Queue()
    done: list[list[UAVOutcome | None]] = [[None] * len(tasks) for tasks in runs]
    nxt = [0] * len(runs)
    futures: dict[Future, tuple[int, int]] = {}

    def relay() -> None:
        while True:
            try:
                on_update(*q.get_nowait())
            except queue.Empty:
                return

    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q,)
    ) as pool:

        def submit() -> None:
            while len(futures) < workers:
                open_ = [
                    m
                    for m, tasks in enumerate(runs)
                    if nxt[m] < len(tasks) and counted(done[m], stall, _users(tasks)) is None
                ]
                if not open_:
                    return
                flying = [m for m, _ in futures.values()]
                m = min(open_, key=lambda m: (flying.count(m), nxt[m], m))
                futures[pool.submit(_worker, runs[m][nxt[m]])] = (m, nxt[m])
                nxt[m] += 1

        submit()
        ended = False  # the workers were terminated: their progress queue is not read again
        while futures and not interrupted():
            finished, _ = wait(list(futures), timeout=0.05, return_when=FIRST_COMPLETED)
            relay()
            for f in finished:
                m, k = futures.pop(f)
                done[m][k] = f.result()
            moot = 0
            for f, (m, k) in list(futures.items()):
                stop = counted(done[m], stall, _users(runs[m]))
                if stop is not None and k >= stop:
                    if f.cancel():
                        del futures[f]
                    else:
                        moot += 1
            submit()
            if futures and moot == len(futures):  # only runs that cannot count are left
                terminate_workers(pool)
                ended = True
                break
        if interrupted() and not ended:
            return _cut(pool, runs, done, futures)
    if not ended:
        relay()
    return [o for m, d in enumerate(done) for o in d[: counted(d, stall, _users(runs[m]))]]


def _cut(
    pool: ProcessPoolExecutor,
    runs: list[list[UAVTask]],
    done: list[list[UAVOutcome | None]],
    futures: dict[Future, tuple[int, int]],
) -> list[UAVOutcome]:
    """The outcomes after Ctrl-C: the finished runs' and, for the runs in flight and a UAV's first run,
    the start point; the workers are terminated (:func:`skycache.workers.terminate_workers`)."""
    for f, (m, k) in futures.items():
        if f.done() and not f.cancelled() and f.exception() is None:
            done[m][k] = f.result()
    terminate_workers(pool)
    problems = problem_set(runs[0][0])
    pending = set(futures.values())
    return [
        o if o is not None else solve_uav(task, None, problems, lambda: True)
        for m, tasks in enumerate(runs)
        for k, (task, o) in enumerate(zip(tasks, done[m]))
        if o is not None or (m, k) in pending or k == 0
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
    warm: dict | None = None,
    skipped: list[dict] | None = None,
) -> SolveResult:
    """Keep the best run per UAV and stack the UAVs' incumbents into one :class:`SolveResult`.

    ``warm`` (:func:`_warm_up`) adds the builds and the build and compile seconds of the warm-up;
    ``skipped`` lists the starts the stall rule left out (``info["starts_skipped"]``)."""
    warm = warm or {}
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
    for kind, t in warm.get("timings", {}).items():
        agg = subproblems.setdefault(kind, {"build_s": 0.0, "compile_s": 0.0, "solve_s": 0.0, "solves": 0})
        for k, v in t.items():
            agg[k] += v
            timings[f"{k.removesuffix('_s')}_summed"] += v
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
    builds: dict[str, int] = dict(warm.get("builds", {}))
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
        "starts_skipped": skipped or [],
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
