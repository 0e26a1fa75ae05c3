"""``solve`` / ``run_nlp`` / ``polish``: P1 solved directly by multi-start IPOPT, one UAV at a time.

UAVs are independent given their end points (MODEL.md section 1), so each UAV's P1 is solved
alone (:mod:`skycache.nlp.uav`) and the per-UAV incumbents are stacked. The NLP runs in CasADi on
the CPU; ``backend``/``device`` only name the evaluation backend recorded in the result; every
number in the result is the float64 reference's.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import numpy as np

from skycache.arguments import require
from skycache.errors import SolveInterrupted
from skycache.interrupt import INTERRUPTED, deferred_interrupt
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.kernels.registry import check_names
from skycache.nlp.config import NLPConfig
from skycache.nlp.starts import generated_paths, prolong, start_powers
from skycache.nlp.uav import Point, UAVOutcome, UAVProblem, solve_uav
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme
from skycache.solution import Solution
from skycache.workers import terminate_workers


def run_nlp(
    scenario: Scenario,
    config: NLPConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    scheme: str = "com",
    H: float = DEFAULT_ALTITUDE,
    progress: ProgressCallback | None = None,
    *,
    starts: Sequence[Solution] = (),
) -> SolveResult:
    """:func:`solve` on ``make_scheme(scenario, scheme, H)`` (MODEL.md section 8)."""
    return solve(make_scheme(scenario, scheme, H), config, backend, device, progress, starts=starts)


def solve(
    scheme: Scheme,
    config: NLPConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    *,
    starts: Sequence[Solution] = (),
) -> SolveResult:
    """Maximise P1 for ``scheme.scenario`` by IPOPT from many starts, then the exact LP for tau.

    Parameters
    ----------
    scheme : Scheme                 scenario and what the scheme fixes (altitude, powers)
    config : NLPConfig              options (default ``NLPConfig()``)
    backend, device : str           evaluation backend recorded in the result (the NLP itself is CasADi on the CPU)
    progress : callable             ``progress(done, total, best_bits)`` after every start of every UAV
    starts : sequence of Solution   extra starts for the scheme's scenario (e.g. another solver's best),
                                    solved after the generated ones; a scheme with fixed altitude or
                                    powers moves them onto those values

    Returns
    -------
    SolveResult (algorithm ``"nlp"``): the best point the reference admits among every start, IPOPT
    answer and LP polish; ``history`` [bit] the total incumbent after each start (and after the final
    LP), non-decreasing; ``info["uav"]`` per-UAV records of every start (kind, IPOPT status, iterations,
    objective, reference F and feasibility) and of the LP.

    Raises
    ------
    SolveInterrupted
        Ctrl-C: after the IPOPT solve in flight, carrying the result of the starts solved so far
        (status "interrupted"; :func:`run_starts`).
    """
    t0 = time.perf_counter()
    config = checked_config(scheme, config)
    check_names(backend, device)  # the pair only labels the result here
    sc = scheme.scenario
    user = [
        require(s, Solution, f"starts[{i}]").check_matches(sc, f"start {i}") for i, s in enumerate(starts)
    ]
    with deferred_interrupt() as interrupted:
        problems = [UAVProblem(scheme, m, config) for m in range(sc.M)]
        setup_s = time.perf_counter() - t0
        plan = [start_points(scheme, m, config, problems[m], user, lazy=True) for m in range(sc.M)]
        init_s = time.perf_counter() - t0 - setup_s
        outcomes = run_starts(
            problems, plan, config, progress, fixed_by_scheme(scheme, Solution.initial(sc)), interrupted
        )
    return finished(
        assemble(
            scheme,
            outcomes,
            config,
            backend,
            device,
            {"setup": setup_s, "init": init_s, "loop": time.perf_counter() - t0 - setup_s - init_s},
        )
    )


def polish(
    scheme: Scheme,
    solution: Solution,
    config: NLPConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """Refine ``solution`` of ``scheme.scenario``: the exact LP for tau, then IPOPT from that point.

    Per UAV IPOPT starts from the better of the given point and its tau-LP point; that start, IPOPT's
    answer (repaired as in :func:`solve`) and the final tau LP are the candidates, and the best one
    the reference admits is kept, so a feasible ``solution`` is never made worse.
    """
    t0 = time.perf_counter()
    config = checked_config(scheme, config)
    check_names(backend, device)  # the pair only labels the result here
    sc = scheme.scenario
    given = fixed_by_scheme(
        scheme, require(solution, Solution, "solution").check_matches(sc, "solution to polish")
    )
    with deferred_interrupt() as interrupted:
        problems = [UAVProblem(scheme, m, config) for m in range(sc.M)]
        plan = []
        for m, problem in enumerate(problems):
            point = Point(given.q[m], given.tau[m], given.Pu[m], given.Ps[m]).judged(problem.sc)
            lp = problem.lp_tau(point, problem.sc.S if point.feasible else 0.0)
            plan.append([("given", lp if lp is not None and lp.better_than(point) else point)])
        setup_s = time.perf_counter() - t0
        outcomes = run_starts(problems, plan, config, progress, given, interrupted)
    result = assemble(
        scheme,
        outcomes,
        config,
        backend,
        device,
        {"setup": setup_s, "init": 0.0, "loop": time.perf_counter() - t0 - setup_s},
    )
    result.info["polish"] = True
    result.info["given_mbit"] = (evaluate_solution(sc, given).throughput * 1e-6).tolist()
    return finished(result)


# ---------------------------------------------------------------------- pieces
def checked_config(scheme: Scheme, config: NLPConfig | None) -> NLPConfig:
    """``config`` (default ``NLPConfig()``) after checking that ``scheme`` is a :class:`Scheme` and
    ``config`` an :class:`NLPConfig`: an :class:`~skycache.errors.ArgumentTypeError` naming the parameter."""
    require(scheme, Scheme, "scheme")
    return NLPConfig() if config is None else require(config, NLPConfig, "config")


def fixed_by_scheme(scheme: Scheme, sol: Solution) -> Solution:
    """``sol`` moved onto the scheme's fixed altitude and powers (unchanged for a free scheme)."""
    q = sol.q.copy()
    if scheme.altitude is not None:
        q[:, :, 2] = scheme.altitude
    if not scheme.fixed_powers:
        return Solution(q=q, tau=sol.tau, Pu=sol.Pu, Ps=sol.Ps)
    return Solution(q=q, tau=sol.tau, Pu=np.full_like(sol.Pu, scheme.Pu), Ps=np.full_like(sol.Ps, scheme.Ps))


def start_points(
    scheme: Scheme,
    m: int,
    config: NLPConfig,
    problem: UAVProblem,
    user: list[Solution],
    *,
    lazy: bool = False,
) -> list[tuple[str, Point]]:
    """UAV ``m``'s starts: every generated path with every power split (kind ``"<path>/<split>"``,
    tau from the LP at that path and powers without (29c)), path by path, then the user's. Where
    ``problem.coarse`` is set, the generated starts are those of the coarse grid, each prolonged to N
    slots and carrying its coarse start (solved there when it is taken, :meth:`UAVProblem.completed`).

    ``lazy``: a generated start's tau is left None and solved when the start is taken
    (:meth:`UAVProblem.completed`), so the starts the stall rule skips cost no LP, and with workers
    each UAV's LPs run in its worker.
    """
    if problem.coarse is not None:
        grid = problem.coarse.sc
        coarse = start_points(problem.coarse.scheme, m, config, problem.coarse, [], lazy=True)
        out = []
        for kind, c in coarse:
            q, Pu, Ps = prolong(c.q, c.Pu, c.Ps, grid.T, scheme.scenario.N)
            out.append((kind, Point(q, None, Pu, Ps, coarse=c)))
        if not lazy:
            out = [(kind, problem.completed(p)) for kind, p in out]
    else:
        powers = start_powers(scheme, scheme.scenario.N, config.powers)
        out = [
            (f"{kind}/{name}", Point(q, None if lazy else problem.start_tau(q, Pu, Ps), Pu.copy(), Ps.copy()))
            for kind, q in generated_paths(scheme, m, config)
            for name, Pu, Ps in powers
        ]
    for sol in user:
        s = fixed_by_scheme(scheme, sol)
        out.append(("user", Point(s.q[m], np.clip(s.tau[m], 0.0, 1.0), s.Pu[m], s.Ps[m])))
    return out


def run_starts(
    problems: list[UAVProblem],
    plan: list[list[tuple[str, Point]]],
    config: NLPConfig,
    progress: ProgressCallback | None,
    initial: Solution,
    interrupted: Callable[[], bool] = lambda: False,
) -> list[UAVOutcome]:
    """:func:`solve_uav` for every UAV in turn, each with an even share of the remaining time budget.

    Once ``interrupted()`` (Ctrl-C, recorded by :func:`~skycache.interrupt.deferred_interrupt`: IPOPT
    runs on, CasADi only lets Python's handler record the signal) is true, no further start is
    solved, and a UAV with no solved start keeps :func:`unstarted`'s point (``initial`` is its point
    of last resort). A second Ctrl-C within an IPOPT solve is caught by CasADi: that solve ends at
    its iterate (status "NonIpopt_Exception_Thrown"), which is repaired and judged like any answer.
    """
    t0 = time.perf_counter()
    M = len(problems)
    total = sum(len(p) for p in plan)
    best = np.zeros(M)
    done = [0]

    def on_start(m: int, k: int, best_F: float) -> None:
        done[0] += 1
        best[m] = best_F
        if progress is not None:
            progress(min(done[0], total), total, float(best.sum()))

    workers = config.n_workers(M)
    if workers > 1 and not interrupted():
        outcomes = _parallel(problems, plan, config, on_start, workers)
        for m, outcome in enumerate(outcomes):
            if outcome.best is None:
                outcome.best = unstarted(problems[m], plan[m], initial, m)
                outcome.history = [outcome.best.F if outcome.best.feasible else 0.0]
        return outcomes
    outcomes = []
    for m, problem in enumerate(problems):
        deadline = None
        if config.time_budget_s is not None:
            left = config.time_budget_s - (time.perf_counter() - t0)
            deadline = time.perf_counter() + left / (M - m)
        outcome = solve_uav(problem, m, plan[m], deadline, on_start, interrupted)
        if outcome.best is None:
            outcome.best = unstarted(problem, plan[m], initial, m)
            outcome.history = [outcome.best.F if outcome.best.feasible else 0.0]
        outcomes.append(outcome)
        done[0] = sum(len(p) for p in plan[: m + 1])
    return outcomes


_JOB: dict = {}
"""What a forked worker of :func:`_parallel` solves: the parent's problems, plans and deadlines (set
before the fork, inherited by the workers: CasADi's solvers cannot be pickled)."""
_QUEUE: mp.Queue | None = None
"""A worker's queue of progress reports ``(m, starts done, best F)`` to the parent (:func:`_init_worker`)."""
_SLOT = 0
"""A worker's index into the parent's slots of pids and handled SIGINTs (:func:`_init_worker`)."""


def _parallel(
    problems: list[UAVProblem],
    plan: list[list[tuple[str, Point]]],
    config: NLPConfig,
    on_start: Callable[[int, int, float], None],
    workers: int,
) -> list[UAVOutcome]:
    """:func:`solve_uav` of every UAV in ``workers`` forked processes, each UAV's starts in order in one
    of them (the same outcome as in this process), progress relayed through a queue.

    Time budget: the UAVs run in rounds of ``workers``; a round-``r`` UAV takes no new start after
    ``(r + 1) / rounds`` of the budget. Ctrl-C: the workers run in their own process group (a
    terminal's Ctrl-C reaches this process only) and this process forwards each SIGINT to every
    worker once the worker has handled the one before (two signals pending at once would arrive as
    one), so a worker stops after its IPOPT solve in flight and a second SIGINT ends that solve at its
    iterate, as in one process; a UAV not yet begun is not begun. The first SIGINT is also handed to
    the handler in place (the solve's deferral, which writes its notice), a later one is not (it would
    unwind this process while the workers finish).
    """
    t0 = time.perf_counter()
    M, rounds = len(problems), -(-len(problems) // workers)
    deadlines = [
        None if config.time_budget_s is None else t0 + config.time_budget_s * (m // workers + 1) / rounds
        for m in range(M)
    ]
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    slots = ctx.RawArray("l", 2 * workers)  # per worker: its pid, the SIGINTs it has handled
    taken = ctx.Value("i", 0)
    stop = ctx.Event()
    _JOB.update(problems=problems, plan=plan, deadlines=deadlines, slots=slots, stop=stop)
    received: list[int] = []
    sent = [0] * workers
    previous = signal.getsignal(signal.SIGINT)
    in_main = threading.current_thread() is threading.main_thread()
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q, slots, taken)
    )

    def send() -> None:
        for w in range(workers):
            pid = slots[2 * w]
            if pid and sent[w] < len(received) and slots[2 * w + 1] >= sent[w]:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGINT)
                sent[w] += 1

    def forward(signum: int, frame: object) -> None:
        received.append(signum)
        stop.set()
        send()
        if len(received) == 1 and callable(previous):
            previous(signum, frame)

    def relay() -> None:
        while True:
            try:
                on_start(*q.get_nowait())
            except queue.Empty:
                return

    forwarding = in_main and callable(previous) and previous is not signal.default_int_handler
    try:
        if forwarding:
            signal.signal(signal.SIGINT, forward)
        futures = [pool.submit(_uav_worker, m) for m in range(M)]
        while not all(f.done() for f in futures):
            wait(futures, timeout=0.05, return_when=FIRST_COMPLETED)
            relay()
            send()
        outcomes = [f.result() for f in futures]
        pool.shutdown()
    except BaseException:
        terminate_workers(pool)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        if forwarding:
            signal.signal(signal.SIGINT, previous)
        _JOB.clear()
    relay()
    return outcomes


def _init_worker(q: mp.Queue, slots, taken) -> None:
    """A worker of :func:`_parallel`: out of the terminal's process group, SIGINT ignored while idle,
    its pid in a free slot of ``slots``."""
    global _QUEUE, _SLOT
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with taken.get_lock():
        _SLOT = taken.value
        taken.value += 1
    slots[2 * _SLOT] = os.getpid()
    _QUEUE = q


def _uav_worker(m: int) -> UAVOutcome:
    """UAV ``m``'s :func:`solve_uav` in a worker: the first SIGINT (or the parent's stop, for a UAV that
    had not begun) stops it after the start in flight, a later one raises in IPOPT's callback (CasADi
    ends that solve at its iterate) and, outside IPOPT, only waits for the loop's next check (the
    outcome is still handed back). Each handled SIGINT is counted in the worker's slot."""
    received: list[int] = []
    slots, stop = _JOB["slots"], _JOB["stop"]
    problem = _JOB["problems"][m]
    problem.solver = ipopt = _Flagged(problem.solver)  # this process's copy only

    def record(signum: int, frame: object) -> None:
        received.append(signum)
        slots[2 * _SLOT + 1] += 1
        if len(received) > 1 and ipopt.inside:  # elsewhere the loop stops at its next check
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, record)
    try:
        return solve_uav(
            problem,
            m,
            _JOB["plan"][m],
            _JOB["deadlines"][m],
            lambda m, k, best_F: _QUEUE.put((m, k, best_F)),
            lambda: bool(received) or stop.is_set(),
        )
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Flagged:
    """A built solver that records whether IPOPT is running (:func:`_uav_worker`: a second SIGINT
    raises only there, where CasADi catches it and ends the solve at its iterate)."""

    def __init__(self, solver: Callable) -> None:
        self.solver, self.inside = solver, False

    def __call__(self, **kwargs):
        self.inside = True
        try:
            return self.solver(**kwargs)
        finally:
            self.inside = False

    def stats(self) -> dict:
        return self.solver.stats()


def unstarted(problem: UAVProblem, starts: list[tuple[str, Point]], initial: Solution, m: int) -> Point:
    """The point of UAV ``m`` when Ctrl-C came before any of its starts was solved: its best start that
    the reference finds feasible (a coarse start prolonged, not solved), else UAV ``m`` of ``initial``;
    judged by the reference either way."""
    feasible = [p for _, p in starts if problem.completed(p, refine=False).judged(problem.sc).feasible]
    if feasible:
        return max(feasible, key=lambda p: p.F)
    return Point(initial.q[m], initial.tau[m], initial.Pu[m], initial.Ps[m]).judged(problem.sc)


def finished(result: SolveResult) -> SolveResult:
    """``result``, or :class:`SolveInterrupted` carrying it when Ctrl-C stopped the starts."""
    if result.status == INTERRUPTED:
        raise SolveInterrupted(f"NLP interrupted after {result.evaluations} starts", [result])
    return result


def assemble(
    scheme: Scheme,
    outcomes: list[UAVOutcome],
    config: NLPConfig,
    backend: str,
    device: str,
    timings: dict[str, float],
) -> SolveResult:
    """Stack the per-UAV incumbents into one :class:`SolveResult` evaluated by the reference."""
    sc = scheme.scenario
    sol = Solution(
        q=np.stack([o.best.q for o in outcomes]),
        tau=np.stack([o.best.tau for o in outcomes]),
        Pu=np.stack([o.best.Pu for o in outcomes]),
        Ps=np.stack([o.best.Ps for o in outcomes]),
    )
    K = max(len(o.history) for o in outcomes)
    history = np.zeros(K)
    for o in outcomes:
        h = np.asarray(o.history, dtype=float)
        history += np.concatenate([h, np.full(K - len(h), h[-1])])
    t_eval = time.perf_counter()
    evaluation = evaluate_solution(sc, sol)
    timings = dict(timings, nlp=sum(o.nlp_s for o in outcomes), evaluate=time.perf_counter() - t_eval)
    timings["total"] = timings["setup"] + timings["init"] + timings["loop"] + timings["evaluate"]
    stops = [o.stopped for o in outcomes]
    status = (
        INTERRUPTED
        if INTERRUPTED in stops
        else "infeasible"
        if not bool(np.all(evaluation.feasible))
        else next((s for s in ("time_budget", "max_starts", "stalled") if s in stops), "completed")
    )
    info = {
        "config": config.to_dict(),
        "fixed_altitude": scheme.altitude,
        "fixed_powers": scheme.fixed_powers,
        "uav": [
            {
                "starts": o.starts,
                "lp": o.lp,
                "stopped": o.stopped,
                "best_mbit": o.best.F * 1e-6,
                "feasible": o.best.feasible,
                "cpu_s": o.cpu_s,
            }
            for o in outcomes
        ],
        "starts_solved": [len(o.starts) for o in outcomes],
        "workers": config.n_workers(sc.M),
    }
    return SolveResult(
        algorithm="nlp",
        scheme=scheme.name,
        scenario=sc,
        solution=sol,
        evaluation=evaluation,
        history=history,
        iterations=sum(o.iterations for o in outcomes),
        evaluations=sum(len(o.starts) for o in outcomes),
        timings=timings,
        status=status,
        backend=backend,
        device=device,
        seed=config.seed,
        info=info,
    )
