"""``run_bcd``: Algorithm 1 on a scenario and scheme, one independent run per UAV, optionally in parallel."""

from __future__ import annotations

import multiprocessing as mp
import queue
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from skycache.bcd.config import BCDConfig
from skycache.bcd.subproblems import ProblemSet
from skycache.bcd.uav import UAVOutcome, solve_uav
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.solution import Solution

_QUEUE = None  # progress queue of a worker process (set by _init_worker)
_PROBLEMS: dict[tuple, ProblemSet] = {}  # subproblems of a worker process (its pool lives for one run)


def run_bcd(scenario: Scenario, config: BCDConfig | None = None, backend: str = "numpy", device: str = "cpu",
            scheme: str = "com", H: float = DEFAULT_ALTITUDE, initial: Solution | None = None,
            progress: ProgressCallback | None = None) -> SolveResult:
    """Maximise P1 by block coordinate descent (Algorithm 1) under ``scheme`` (MODEL.md section 8).

    Parameters
    ----------
    scenario : Scenario            the scenario before the scheme is applied
    config : BCDConfig             options (default ``BCDConfig()``)
    backend, device : str          model backend of the true-objective evaluations (``kernels.get_backend``)
    scheme : "com" | "3d-op" | "2d-2uav";  H : float  altitude [m] of ``2d-2uav``
    initial : Solution             starting point for the scheme's scenario (default: the authors' initial point)
    progress : callable            ``progress(done, total, best_bits)`` after every block update

    Returns
    -------
    SolveResult with the best admissible iterate per UAV, the total incumbent objective after
    each block update (``history`` [bit], non-decreasing), and timings split into build, compile
    (first solve), solve and evaluate [s] (summed over UAVs) plus wall ``loop`` and ``total``.
    """
    return solve_scheme(make_scheme(scenario, scheme, H), config, backend, device, initial, progress)


def solve_scheme(scheme: Scheme, config: BCDConfig | None = None, backend: str = "numpy", device: str = "cpu",
                 initial: Solution | None = None, progress: ProgressCallback | None = None) -> SolveResult:
    """:func:`run_bcd` for an already applied :class:`~skycache.schemes.Scheme`."""
    t_start = time.perf_counter()
    config = config or BCDConfig()
    sc = scheme.scenario
    x0 = _initial_point(scheme, initial)
    workers = config.n_workers(sc.M)
    per_uav = config.max_outer * (2 * config.max_inner + 1)    # most block updates of one UAV
    total = sc.M * per_uav
    best = np.zeros(sc.M)
    done = [0]

    def on_update(m: int, best_F: float) -> None:
        done[0] += 1
        best[m] = best_F
        if progress is not None:
            progress(min(done[0], total - 1), total, float(best.sum()))

    args = [(sc, m, x0.q[m], x0.tau[m], x0.Pu[m], x0.Ps[m], config, backend, device, scheme.altitude,
             scheme.fixed_powers) for m in range(sc.M)]
    t_loop = time.perf_counter()
    if workers == 1:
        problems = ProblemSet(sc, scheme.altitude, config.power_surrogate)
        outcomes = [solve_uav(*a, on_update=on_update, problems=problems) for a in args]
    else:
        outcomes = _parallel(args, workers, on_update)
    loop_s = time.perf_counter() - t_loop
    outcomes.sort(key=lambda o: o.m)
    result = _assemble(scheme, outcomes, config, backend, device, workers)
    result.timings.update(loop=loop_s, total=time.perf_counter() - t_start)
    if progress is not None:
        progress(total, total, float(sum(o.F for o in outcomes)))
    return result


def _initial_point(scheme: Scheme, initial: Solution | None) -> Solution:
    """The start: ``initial`` or the authors' point; 2d-2uav moves it to z = H and fixes the powers."""
    sc = scheme.scenario
    x0 = (initial or Solution.initial(sc)).check_matches(sc, "initial solution")
    if scheme.altitude is None:
        return x0
    q = x0.q.copy()
    q[:, :, 2] = scheme.altitude
    return Solution(q=q, tau=x0.tau, Pu=np.full_like(x0.Pu, scheme.Pu), Ps=np.full_like(x0.Ps, scheme.Ps))


def _init_worker(q: mp.Queue) -> None:
    global _QUEUE
    _QUEUE = q
    _PROBLEMS.clear()


def _worker(args: tuple) -> UAVOutcome:
    sc, config, altitude = args[0], args[6], args[9]
    key = (sc, config.power_surrogate, altitude)
    problems = _PROBLEMS.setdefault(key, ProblemSet(sc, altitude, config.power_surrogate))
    return solve_uav(*args, on_update=lambda m, F: _QUEUE.put((m, F)), problems=problems)


def start_method(device: str) -> str:
    """How worker processes start: forked for the CPU; spawned for CUDA, because a child forked from a
    process that already holds a CUDA context cannot use it (CUDA error 3, seen on an H100)."""
    return "fork" if device == "cpu" else "spawn"


def _parallel(args: list[tuple], workers: int, on_update: Callable[[int, float], None]) -> list[UAVOutcome]:
    """Run :func:`solve_uav` per UAV in ``workers`` processes, relaying progress through a queue."""
    ctx = mp.get_context(start_method(args[0][8]))
    q: mp.Queue = ctx.Queue()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q,)) as pool:
        futures = [pool.submit(_worker, a) for a in args]
        while not all(f.done() for f in futures):
            try:
                on_update(*q.get(timeout=0.05))
            except queue.Empty:
                pass
        outcomes = [f.result() for f in futures]
    while True:
        try:
            on_update(*q.get_nowait())
        except queue.Empty:
            break
    return outcomes


def _assemble(scheme: Scheme, outcomes: list[UAVOutcome], config: BCDConfig, backend: str, device: str,
              workers: int) -> SolveResult:
    """Stack the per-UAV incumbents into one :class:`SolveResult`."""
    sol = Solution(q=np.stack([o.q for o in outcomes]), tau=np.stack([o.tau for o in outcomes]),
                   Pu=np.stack([o.Pu for o in outcomes]), Ps=np.stack([o.Ps for o in outcomes]))
    K = max(len(o.history) for o in outcomes)
    history = np.zeros(K)
    for o in outcomes:
        h = np.asarray(o.history or [o.F])
        history += np.concatenate([h, np.full(K - len(h), h[-1])]) if len(h) else 0.0
    timings: dict[str, float] = {"build": 0.0, "compile": 0.0, "solve": 0.0, "evaluate": 0.0}
    subproblems: dict[str, dict[str, float]] = {}
    for o in outcomes:
        for kind, t in o.timings.items():
            agg = subproblems.setdefault(kind, {"build_s": 0.0, "compile_s": 0.0, "solve_s": 0.0, "solves": 0})
            for k, v in t.items():
                agg[k] += v
            if kind == "evaluate":
                timings["evaluate"] += t["solve_s"]
            else:
                timings["build"] += t["build_s"]
                timings["compile"] += t["compile_s"]
                timings["solve"] += t["solve_s"]
    statuses = [o.status for o in outcomes]
    status = next((s for s in ("solver_failed", "infeasible", "max_iterations") if s in statuses), "converged")
    builds: dict[str, int] = {}
    for o in outcomes:
        for k, v in o.builds.items():
            builds[k] = builds.get(k, 0) + v
    info = {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(config).items()},
        "workers": workers, "uav_status": statuses, "outer_iterations": [o.outer for o in outcomes],
        "inner_iterations": [o.inner for o in outcomes], "dts_repairs": [o.dts_repairs for o in outcomes],
        "failures": [f for o in outcomes for f in o.failures], "builds": builds, "subproblems": subproblems,
        "uav_history_mbit": [(np.asarray(o.history) / 1e6).tolist() for o in outcomes],
        "trace": [o.trace for o in outcomes], "fixed_altitude": scheme.altitude,
    }
    return SolveResult(algorithm="bcd", scheme=scheme.name, scenario=scheme.scenario, solution=sol,
                       evaluation=evaluate_solution(scheme.scenario, sol),
                       history=history, iterations=max(o.outer for o in outcomes),
                       evaluations=sum(o.evaluations for o in outcomes), timings=timings, status=status,
                       backend=backend, device=device, seed=None, info=info)
