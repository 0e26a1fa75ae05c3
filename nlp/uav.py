"""One UAV's multi-start IPOPT solve of P1, with every candidate checked by the float64 reference.

The incumbent is the best point the reference admits among everything visited: each start itself,
IPOPT's answer (projected onto the variable bounds, repaired by the tau LP or by shrinking tau
when it breaks a constraint by a hair), and finally the exact LP for tau at the incumbent's
trajectory and powers, kept only if it raises F and stays feasible.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skycache.interrupt import INTERRUPTED
from skycache.kernels.numpy_backend import evaluate
from skycache.kernels.tau_lp import shrink_tau, tau_lp
from skycache.nlp.config import NLPConfig
from skycache.nlp.model import Layout, bounds, build_solver, parameter_values
from skycache.nlp.starts import coarse_scheme, prolong
from skycache.scenario import Scenario
from skycache.schemes import Scheme

INFEASIBLE_STATUSES = ("Infeasible_Problem_Detected", "Restoration_Failed")
"""IPOPT statuses after which the start is solved again without (29c) (S may be out of reach)."""


@dataclass
class Point:
    """One UAV's ``q (N+1, 3)``, ``tau, Pu, Ps (N,)`` and its reference verdict (``tau`` None: a generated
    start whose tau is the LP's, solved when the start is taken, :meth:`UAVProblem.completed`).

    ``coarse``: a generated start of the coarse grid (``NLPConfig.coarse_slots``) that this start is
    the prolongation of until it is taken; :meth:`UAVProblem.completed` then solves it there and
    prolongs the answer instead, and records that solve in ``coarse_info``.
    """

    q: np.ndarray
    tau: np.ndarray | None
    Pu: np.ndarray
    Ps: np.ndarray
    F: float = 0.0
    feasible: bool = False
    fitness: float = 0.0
    coarse: Point | None = None
    coarse_info: dict | None = None

    def judged(self, sc: Scenario) -> Point:
        """Fill F, feasibility and GA fitness from the float64 reference; returns self."""
        ev = evaluate(sc, self.q[None], self.tau[None], self.Pu[None], self.Ps[None])
        self.F, self.feasible, self.fitness = (
            float(ev.throughput[0]),
            bool(ev.feasible[0]),
            float(ev.fitness[0]),
        )
        return self

    def better_than(self, other: Point | None) -> bool:
        """Feasible beats infeasible; then the larger F (feasible) or GA fitness (infeasible)."""
        if other is None:
            return True
        if self.feasible != other.feasible:
            return self.feasible
        return self.F > other.F if self.feasible else self.fitness > other.fitness


@dataclass
class UAVOutcome:
    """The result of :func:`solve_uav`: incumbent (None if Ctrl-C came before any start), per-start records
    and timings (``cpu_s``: CPU seconds of the process that solved it, during the solve)."""

    m: int
    best: Point | None
    history: list[float] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)
    lp: dict = field(default_factory=dict)
    stopped: str = "completed"
    nlp_s: float = 0.0
    iterations: int = 0
    cpu_s: float = 0.0


class UAVProblem:
    """P1 of one UAV under a scheme: the built IPOPT solver with this scenario's parameters and bounds.

    :attr:`coarse`: the same UAV's problem on ``config.coarse_for(N)`` slots over the same horizon, where
    generated starts are solved first (None where coarse to fine does not apply); built when first asked
    for, so a polish, which has no generated starts, builds no coarse solver.
    """

    def __init__(self, scheme: Scheme, m: int, config: NLPConfig) -> None:
        self.scheme, self.m = scheme, m
        self.sc = scheme.scenario.uav(m)
        self.layout = Layout(self.sc.N, config.formulation)
        self.config = config
        self.solver = build_solver(
            self.sc.N, config.max_iter, config.tol, config.print_level, config.formulation, config.mu_init
        )
        self.p = parameter_values(self.sc)
        self.bounds = bounds(
            self.sc, scheme.altitude, scheme.Pu, scheme.Ps, config.margin, config.formulation
        )
        self.no_29c = dict(self.bounds, lbg=self.bounds["lbg"].copy())
        self.no_29c["lbg"][self.layout.g_slices()["29c"]] = -np.inf

    @functools.cached_property
    def coarse(self) -> UAVProblem | None:
        """This UAV's problem on the coarse grid (class docstring), or None."""
        slots = self.config.coarse_for(self.sc.N)
        return None if slots is None else UAVProblem(coarse_scheme(self.scheme, slots), self.m, self.config)

    def project(self, x: np.ndarray) -> Point:
        """The point of decision vector ``x`` projected onto the variable bounds."""
        x = np.clip(x, self.bounds["lbx"], self.bounds["ubx"])
        return Point(*self.layout.unpack(x))

    def nlp(self, start: Point, drop_29c: bool = False) -> tuple[Point, dict]:
        """IPOPT from ``start``; returns the projected answer and ``{status, iterations, objective, seconds}``."""
        t0 = time.perf_counter()
        x0 = np.clip(
            self.layout.pack(start.q, start.tau, start.Pu, start.Ps, self.p),
            self.bounds["lbx"],
            self.bounds["ubx"],
        )
        out = self.solver(x0=x0, p=self.p, **(self.no_29c if drop_29c else self.bounds))
        stats = self.solver.stats()
        info = {
            "status": stats["return_status"],
            "iterations": int(stats["iter_count"]),
            "objective_mbit": -float(out["f"]),
            "seconds": time.perf_counter() - t0,
        }
        return self.project(np.asarray(out["x"]).ravel()), info

    def lp_tau(self, point: Point, S_req: float) -> Point | None:
        """``point`` with tau from the exact LP (:func:`tau_lp`), judged; None if the LP is infeasible."""
        tau = tau_lp(self.sc, point.q, point.Pu, point.Ps, S_req, self.config.margin)
        return None if tau is None else Point(point.q, tau, point.Pu, point.Ps).judged(self.sc)

    def repaired(self, point: Point) -> tuple[Point, str]:
        """``point`` judged and, if infeasible, the better of its tau-LP and tau-shrink repairs.

        Returns the point and how it was obtained: ``"none"`` (feasible as is), ``"lp"``,
        ``"shrink"`` or ``"failed"`` (still infeasible: the start is effectively discarded, as any
        feasible candidate beats it).
        """
        point.judged(self.sc)
        if point.feasible:
            return point, "none"
        best, how = point, "failed"
        for tag, cand in (("lp", self.lp_tau(point, self.sc.S)), ("shrink", self._shrunk(point))):
            if cand is not None and cand.feasible and cand.better_than(best):
                best, how = cand, tag
        return best, how

    def _shrunk(self, point: Point) -> Point | None:
        tau = shrink_tau(self.sc, point.q, point.tau, point.Pu, point.Ps)
        return None if tau is None else Point(point.q, tau, point.Pu, point.Ps).judged(self.sc)

    def start_tau(self, q: np.ndarray, Pu: np.ndarray, Ps: np.ndarray) -> np.ndarray:
        """tau of a generated start: the LP's at that path without (29c), else 0.5 everywhere."""
        tau = tau_lp(self.sc, q, Pu, Ps, 0.0, self.config.margin)
        return np.full(self.sc.N, 0.5) if tau is None else tau

    def completed(self, start: Point, refine: bool = True) -> Point:
        """``start`` ready to solve, in place (returns it): a coarse start (``start.coarse``) solved on the
        coarse grid and prolonged (:meth:`refined`; ``refine=False`` keeps the prolonged coarse start
        unsolved), then tau filled in by :meth:`start_tau` if it has none yet."""
        if start.coarse is not None and refine:
            start.q, start.Pu, start.Ps, start.coarse_info = self.refined(start.coarse)
            start.tau = None
        start.coarse = None
        if start.tau is None:
            start.tau = self.start_tau(start.q, start.Pu, start.Ps)
        return start

    def refined(self, start: Point) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """IPOPT from the coarse grid's ``start`` (:attr:`coarse`); the better of the start and the repaired
        answer prolonged to N slots: ``q, Pu, Ps`` and ``{N, iterations, seconds, status, F_mbit}``."""
        coarse = self.coarse
        point, info = coarse.nlp(coarse.completed(start).judged(coarse.sc))
        point, _ = coarse.repaired(point)
        best = start if start.better_than(point) else point
        info = {"N": coarse.sc.N, "F_mbit": best.F * 1e-6, **info}
        return (*prolong(best.q, best.Pu, best.Ps, self.sc.T, self.sc.N), info)


def paid(best: Point, before: Point | None, rtol: float) -> bool:
    """Whether a start paid: it gave the first feasible point, or raised F above ``(1 + rtol)`` x the
    incumbent's before it (an infeasible incumbent: any better GA fitness)."""
    if before is None or best is before:
        return before is None
    if best.feasible != before.feasible:
        return best.feasible
    if best.feasible:
        return best.F > before.F * (1.0 + rtol)
    return best.fitness > before.fitness


def solve_uav(
    problem: UAVProblem,
    m: int,
    starts: list[tuple[str, Point]],
    deadline: float | None,
    on_start: Callable[[int, int, float], None] | None = None,
    interrupted: Callable[[], bool] = lambda: False,
) -> UAVOutcome:
    """Solve P1 of UAV ``m`` from every start (until ``deadline``, a ``perf_counter`` time), then the tau LP.

    ``on_start(m, done, best_F)`` is called after each start. At least one start is solved unless
    ``interrupted()`` (Ctrl-C) is true before a start: then the loop stops there (``stopped`` =
    "interrupted") and, when no start was solved, ``best`` is None. A Ctrl-C during a start's coarse
    solve (coarse to fine) leaves out its solve at N: the prolonged coarse answer is that start's
    answer (record status "interrupted").
    """
    cpu0 = time.process_time()
    cfg, sc = problem.config, problem.sc
    best: Point | None = None
    records: list[dict] = []
    history: list[float] = []
    stopped, nlp_s, iterations = "completed", 0.0, 0
    idle = 0  # starts in a row that did not raise the incumbent by more than stall_rtol
    for k, (kind, start) in enumerate(starts):
        if interrupted():
            stopped = INTERRUPTED
            break
        if k and deadline is not None and time.perf_counter() > deadline:
            stopped = "time_budget"
            break
        if cfg.max_starts is not None and k >= cfg.max_starts:
            stopped = "max_starts"
            break
        if cfg.stall_starts is not None and idle >= cfg.stall_starts:
            stopped = "stalled"
            break
        before = best
        problem.completed(start).judged(sc)
        if start.coarse_info is not None and interrupted():  # Ctrl-C in the coarse solve: no fine one
            point, info = (
                start,
                {"status": INTERRUPTED, "iterations": 0, "objective_mbit": None, "seconds": 0.0},
            )
        else:
            point, info = problem.nlp(start)
        if info["status"] in INFEASIBLE_STATUSES:
            relaxed_point, relaxed_info = problem.nlp(start, drop_29c=True)
            info["without_29c"] = relaxed_info
            info["iterations"] += relaxed_info["iterations"]
            info["seconds"] += relaxed_info["seconds"]
            if relaxed_point.judged(sc).fitness > point.judged(sc).fitness:
                point = relaxed_point
        point, info["repair"] = problem.repaired(point)
        nlp_s += info["seconds"]
        iterations += info["iterations"]
        if start.coarse_info is not None:
            info["coarse"] = start.coarse_info
            nlp_s += start.coarse_info["seconds"]
            iterations += start.coarse_info["iterations"]
        for cand in (start, point):
            if cand.better_than(best):
                best = cand
        idle = 0 if paid(best, before, cfg.stall_rtol) else idle + 1
        info.update(
            kind=kind,
            start_mbit=start.F * 1e-6,
            start_feasible=start.feasible,
            F_mbit=point.F * 1e-6,
            feasible=point.feasible,
        )
        records.append(info)
        history.append(best.F if best.feasible else 0.0)
        if on_start is not None:
            on_start(m, k + 1, history[-1])
    lp: dict = {}
    if cfg.lp_tau and best is not None:
        cand = problem.lp_tau(best, sc.S if best.feasible else 0.0)
        if best.feasible:
            accepted = cand is not None and cand.feasible and cand.F > best.F
        else:
            accepted = cand is not None and cand.better_than(best)
        lp = {
            "F_before_mbit": best.F * 1e-6,
            "F_lp_mbit": None if cand is None else cand.F * 1e-6,
            "accepted": bool(accepted),
        }
        if accepted:
            best = cand
        history.append(best.F if best.feasible else 0.0)
    return UAVOutcome(
        m=m,
        best=best,
        history=history,
        starts=records,
        lp=lp,
        stopped=stopped,
        nlp_s=nlp_s,
        iterations=iterations,
        cpu_s=time.process_time() - cpu0,
    )
