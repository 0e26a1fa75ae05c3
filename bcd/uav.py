r"""Algorithm 1 for ONE UAV from ONE start: the inner DTS + trajectory loop, then the power step, until converged.

The UAVs of P1 are independent (MODEL.md section 1), so :func:`solve_uav` is all of Algorithm 1
for one of them; :mod:`bcd.solver` runs it per UAV and start point, in worker processes when that helps.

Rules (docs/bcd.md):

- after every block update the TRUE model is evaluated (selected backend; the float64 reference
  too when the backend is float32); a candidate is *admissible* when every constraint but (29c)
  holds (speed, end points, box, bounds, (29b), (29d));
- acceptance ``"monotone"``: a candidate is accepted only if it is admissible and does not lower F
  (any admissible candidate while the current point is not admissible); ``"paper"``: any
  admissible candidate is accepted, even one that lowers F. A rejected update keeps the block's
  previous value;
- DTS block: under monotone acceptance both Theorem 1 and the exact LP P1^tau are offered, so the
  better admissible tau is kept; under paper acceptance the LP only repairs a Theorem 1 tau that
  breaks (29b)/(29d) (``dts_repairs``); ``dts="lp"``: the LP alone;
- (29c) enters each subproblem with right side S once the current point meets it, else 0
  (phase 1: maximise F until S is met; the objective is the left side of (29c), so this is the
  same optimum whenever the constrained problem is feasible);
- the incumbent is the admissible point with the largest F visited; as every point violating
  only (29c) has F < S <= F of any feasible point, it is feasible as soon as any visited point was;
- the loops stop when their reference stopped improving by more than ``epsilon`` (relative) over
  one iteration: the incumbent under monotone acceptance, the current point under paper acceptance;
- a solver failure (exception or status other than optimal/optimal_inaccurate) is logged with its
  status and ends this run; the incumbent is kept; so does Ctrl-C, between outer iterations.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skycache.bcd.coefficients import MW, power_values, trajectory_values
from skycache.bcd.config import BCDConfig
from skycache.bcd.dts import dts_closed_form, solve_tau_lp
from skycache.bcd.subproblems import BUILDS, RATE_MARGIN, ProblemSet, problem_key
from skycache.errors import SolverFailedError
from skycache.evaluation import GA_HARD
from skycache.interrupt import INTERRUPTED
from skycache.kernels import get_backend
from skycache.kernels.numpy_backend import evaluate as reference_evaluate
from skycache.scenario import Scenario
from skycache.schemes import Scheme

UpdateCallback = Callable[[int, float], None]
"""``callback(m, best_F)`` after each block update of UAV m; best_F [bit]."""
Point = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One UAV's ``(q (N+1, 3), tau (N,), Pu (N,), Ps (N,))``."""


@dataclass
class UAVOutcome:
    """What :func:`solve_uav` returns for UAV ``m`` from start ``start`` (picklable: it crosses process boundaries).

    ``q (N+1, 3)``, ``tau, Pu, Ps (N,)``: the incumbent (the start point if none was admissible);
    ``outer``, ``inner``: outer and inner iterations completed; ``updates``: accepted and rejected
    candidates per block; ``history``: incumbent F [bit] after every block update (0 while there is
    none); ``trace``: the start (block "start", accepted when admissible) and every candidate
    (block, outer, inner, F [bit], admissible, feasible, accepted).
    """

    m: int
    start: str
    q: np.ndarray
    tau: np.ndarray
    Pu: np.ndarray
    Ps: np.ndarray
    F: float
    feasible: bool
    status: str
    outer: int = 0
    inner: int = 0
    evaluations: int = 0
    dts_repairs: int = 0
    updates: dict[str, dict[str, int]] = field(default_factory=dict)
    history: list[float] = field(default_factory=list)
    trace: list[dict] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)
    builds: dict[str, int] = field(default_factory=dict)
    warnings: list[dict] = field(default_factory=list)


class _State:
    """Current point, incumbent and bookkeeping of one UAV's run from one start."""

    def __init__(self, sc: Scenario, backend, monotone: bool, start: Point) -> None:
        self.sc, self.be, self.monotone = sc, backend, monotone
        self.evaluations, self.eval_s = 0, 0.0
        self.best: Point | None = None
        self.best_F = 0.0
        self.history: list[float] = []
        self.updates: dict[str, dict[str, int]] = {}
        self.cur = start
        self.F, self.cur_ok, feasible = self.check(*start)
        self.trace = [
            {
                "block": "start",
                "outer": 0,
                "inner": 0,
                "F": self.F,
                "admissible": self.cur_ok,
                "feasible": feasible,
                "accepted": self.cur_ok,
            }
        ]
        if self.cur_ok:
            self.best, self.best_F = self.cur, self.F

    def check(self, q, tau, Pu, Ps) -> tuple[float, bool, bool]:
        """True F [bit] of a point, whether it is admissible (every constraint but (29c): GA_HARD) and feasible.

        F comes from the selected backend. With a float32 backend the flags are also required of the
        float64 reference, whose tolerance is 1e-9 instead of 1e-5: otherwise a point inside the float32
        band (a (29d) overspend of 1.6e-6 J was seen) could be returned as the solution.
        """
        t0 = time.perf_counter()
        args = (self.sc, q[None], tau[None], Pu[None], Ps[None])
        evs = [self.be.evaluate(*args)]
        if self.be.dtype != "float64":
            evs.append(reference_evaluate(*args))
        self.eval_s += time.perf_counter() - t0
        self.evaluations += 1
        admissible = all(bool(ev.constraints[k][0]) for ev in evs for k in GA_HARD)
        return float(evs[0].throughput[0]), admissible, all(bool(ev.feasible[0]) for ev in evs)

    def update(self, block: str, outer: int, inner: int, q, tau, Pu, Ps) -> bool:
        """Evaluate a candidate; accept it by the acceptance rule; record incumbent, counts and trace."""
        F, ok, feasible = self.check(q, tau, Pu, Ps)
        accept = ok and (not self.monotone or not self.cur_ok or F >= self.F)
        if accept:
            self.cur, self.F, self.cur_ok = (q, tau, Pu, Ps), F, True
            if self.best is None or F > self.best_F:
                self.best, self.best_F = self.cur, F
        counts = self.updates.setdefault(block, {"accepted": 0, "rejected": 0})
        counts["accepted" if accept else "rejected"] += 1
        self.history.append(self.best_F if self.best is not None else 0.0)
        self.trace.append(
            {
                "block": block,
                "outer": outer,
                "inner": inner,
                "F": F,
                "admissible": ok,
                "feasible": feasible,
                "accepted": accept,
            }
        )
        return accept

    def level(self) -> float:
        """What the stopping tests watch [bit]: the incumbent (monotone) or the current point (paper)."""
        return self.best_F if self.monotone else self.F

    def S_req(self) -> float:
        """Right side of (29c) in the subproblems [bit]: S once the current point meets it, else 0.

        Under monotone acceptance the current point must also be admissible: a start that breaks (29d)
        may have F >= S while no tau on its path reaches S.
        """
        meets = self.F >= self.sc.S + 2 * RATE_MARGIN * 1e6 and (self.cur_ok or not self.monotone)
        return self.sc.S if meets else 0.0


def stalled(new: float, old: float, epsilon: float) -> bool:
    """True when ``new`` is not above ``old`` by more than ``epsilon`` relative: the stopping test of both loops."""
    return new - old < epsilon * abs(old) or new <= old


@dataclass(frozen=True, eq=False)
class UAVTask:
    """One UAV's run from one start: everything :func:`solve_uav` needs (picklable: it crosses process boundaries).

    Attributes
    ----------
    scheme : Scheme                the applied scheme (its scenario holds all M UAVs; altitude, fixed powers)
    m : int                        the UAV, 0-based
    q0 : ndarray (N+1, 3) [m]      start waypoints
    tau0, Pu0, Ps0 : ndarray (N,)  start DTS ratios [-] and powers [W]
    config : BCDConfig             the run's options
    backend, device : str          model backend of the true-objective evaluations
    start : str                    name of the start point (:mod:`bcd.starts`)
    """

    scheme: Scheme
    m: int
    q0: np.ndarray
    tau0: np.ndarray
    Pu0: np.ndarray
    Ps0: np.ndarray
    config: BCDConfig
    backend: str = "numpy"
    device: str = "cpu"
    start: str = "initial"

    @property
    def altitude(self) -> float | None:
        """The fixed altitude z [m] of the scheme (2d-2uav), or None."""
        return self.scheme.altitude

    def problem_key(self) -> tuple:
        """What the subproblems depend on (:func:`~skycache.bcd.subproblems.problem_key`): tasks with
        equal keys share one :class:`ProblemSet`, across UAVs, starts and scenarios (sweep points)."""
        return problem_key(self.scheme.scenario, self.altitude, self.config.power_surrogate)

    def problem_set(self) -> ProblemSet:
        """A new, empty :class:`ProblemSet` for this task's subproblems."""
        return ProblemSet(self.scheme.scenario, self.altitude, self.config.power_surrogate)


def solve_uav(
    task: UAVTask,
    on_update: UpdateCallback | None = None,
    problems: ProblemSet | None = None,
    interrupted: Callable[[], bool] = lambda: False,
) -> UAVOutcome:
    """Algorithm 1 for UAV ``task.m`` of ``task.scheme`` from the task's start point.

    The scheme's altitude fixes z (2d-2uav) and its fixed powers skip the power step; ``problems``
    are the subproblems already built in this process for this run (a new set if None), each built
    on first use. Never raises for a solver failure: it is recorded in ``failures`` and ends the loop.
    When ``interrupted()`` (Ctrl-C) is true before an outer iteration, the loop ends there with
    status "interrupted" and the incumbent (before the first one: the start point, judged as always).
    """
    m, config, altitude = task.m, task.config, task.altitude
    start = (task.q0, task.tau0, task.Pu0, task.Ps0)
    monotone = config.acceptance == "monotone"
    sc1 = task.scheme.scenario.uav(m)
    problems = problems or task.problem_set()
    builds0, timing0 = dict(BUILDS), problems.timing()
    st = _State(sc1, get_backend(task.backend, task.device), monotone, start)
    say = (lambda msg: print(f"bcd uav {m} ({task.start}): {msg}")) if config.verbose else (lambda msg: None)
    opts, solver_log = config.solver_options, config.verbose >= 2
    failures: list[dict] = []
    repairs = 0
    status = "max_iterations"
    outer = inner = outer_done = inner_done = 0
    stage = ["start"]  # the subproblem being solved, for the failure record

    def notify() -> None:
        if on_update is not None:
            on_update(m, st.best_F if st.best is not None else 0.0)

    def tau_lp(q, Pu, Ps, S_req: float) -> np.ndarray:
        stage[0] = "tau_lp"
        return solve_tau_lp(
            sc1,
            problems.get("tau_lp"),
            q,
            Pu,
            Ps,
            S_req,
            config.lp_solver,
            {},
            solver_log,
            config.canon_backend,
        )

    def dts_block() -> None:
        nonlocal repairs
        q, _, Pu, Ps = st.cur
        S_req = st.S_req()
        if config.dts == "lp":
            st.update("dts_lp", outer, inner, q, tau_lp(q, Pu, Ps, S_req), Pu, Ps)
            return
        tau_cf = dts_closed_form(sc1, q[None], Pu[None], Ps[None], config.tau_bounds)[0]
        accepted = st.update("dts", outer, inner, q, tau_cf, Pu, Ps)
        if monotone:  # offered after Theorem 1 and accepted only if not worse: the better of the two
            st.update("dts_lp", outer, inner, q, tau_lp(q, Pu, Ps, S_req), Pu, Ps)
        elif not accepted:  # paper acceptance: the LP repairs a Theorem 1 tau that breaks (29b)/(29d)
            repairs += 1
            st.update("dts_repair", outer, inner, q, tau_lp(q, Pu, Ps, st.S_req()), Pu, Ps)

    try:
        for outer in range(1, config.max_outer + 1):
            if interrupted():
                status = INTERRUPTED
                break
            ref_outer = st.level()
            for inner in range(1, config.max_inner + 1):
                ref_inner = st.level()
                dts_block()
                notify()
                # --- trajectory block: SCA P1.2^q around the current point
                q, tau, Pu, Ps = st.cur
                stage[0] = "trajectory"
                traj = problems.get("trajectory")
                traj.set_values(trajectory_values(sc1, q, tau, Pu, Ps, st.S_req()))
                sol = traj.solve(config.solver, opts, solver_log, config.canon_backend)
                st.update("trajectory", outer, inner, assemble_q(sc1, sol["q"], altitude), tau, Pu, Ps)
                notify()
                inner_done += 1
                say(
                    f"outer {outer} inner {inner}: F = {st.F / 1e6:.4f} Mbit, best {st.best_F / 1e6:.4f} Mbit"
                )
                if stalled(st.level(), ref_inner, config.stop_epsilon()):
                    break
            if not task.scheme.fixed_powers:
                power = problems.get("power")
                q, tau, Pu, Ps = st.cur
                stage[0] = "power"
                power.set_values(power_values(sc1, q, tau, Pu, Ps, st.S_req()))
                sol = power.solve(config.solver, opts, solver_log, config.canon_backend)
                Pu_new, Ps_new = clip_powers(sc1, sol["Pu"] / MW, sol["Ps"] / MW)
                st.update("power", outer, 0, q, tau, Pu_new, Ps_new)
                notify()
                say(f"outer {outer} power: F = {st.F / 1e6:.4f} Mbit, best {st.best_F / 1e6:.4f} Mbit")
            outer_done += 1
            if stalled(st.level(), ref_outer, config.stop_epsilon()):
                status = "converged"
                break
    except SolverFailedError as exc:
        failures.append(
            {
                "uav": m,
                "start": task.start,
                "outer": outer,
                "inner": inner,
                "subproblem": stage[0],
                "after_block": st.trace[-1]["block"],
                "status": str(exc),
            }
        )
        say(f"solver failure, loop ended: {exc}")
        status = "solver_failed"
    best = st.best if st.best is not None else start
    F_best, feasible = st.best_F, False
    if st.best is not None:
        F_best, _, feasible = st.check(*best)
    if not feasible and status != INTERRUPTED:
        status = "infeasible"  # no admissible point, or (29c) never met; a failure stays in `failures`
    timings = {
        kind: {k: v - timing0.get(kind, {}).get(k, 0) for k, v in t.items()}
        for kind, t in problems.timing().items()
    }  # this run's share only
    timings["evaluate"] = {"solve_s": st.eval_s, "solves": st.evaluations}
    return UAVOutcome(
        m=m,
        start=task.start,
        q=best[0],
        tau=best[1],
        Pu=best[2],
        Ps=best[3],
        F=F_best,
        feasible=feasible,
        status=status,
        outer=outer_done,
        inner=inner_done,
        evaluations=st.evaluations,
        dts_repairs=repairs,
        updates=st.updates,
        history=st.history,
        trace=st.trace,
        failures=failures,
        timings=timings,
        builds={k: BUILDS[k] - builds0.get(k, 0) for k in BUILDS},
    )


def assemble_q(sc1: Scenario, q: np.ndarray, altitude: float | None) -> np.ndarray:
    """Solver waypoints ``(N+1, 3)`` clipped into the box, with the exact end points (29g) and altitude."""
    q = np.clip(q, sc1.box_lo, sc1.box_hi)
    if altitude is not None:
        q[:, 2] = altitude
    q[0], q[-1] = sc1.qI_array[0], sc1.qF_array[0]
    return q


def clip_powers(sc1: Scenario, Pu: np.ndarray, Ps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solver powers [W] clipped to (29e): ``0 <= Pu <= Pu_max``, ``0 <= Ps <= min(Ps_max, P_max - Pu)``."""
    Pu = np.clip(Pu, 0.0, sc1.Pu_max)
    return Pu, np.clip(Ps, 0.0, np.minimum(sc1.Ps_max, sc1.P_max - Pu))
