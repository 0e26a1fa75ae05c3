r"""Algorithm 1 for ONE UAV: the inner DTS + trajectory loop, then the power step, until converged.

The UAVs of P1 are independent (MODEL.md section 1), so :func:`solve_uav` is all of Algorithm 1
for one of them; :mod:`bcd.solver` runs it per UAV, in worker processes when that helps.

Safety rules (docs/bcd.md):

- after every block update the TRUE model is evaluated (selected backend); an update is accepted
  only if the new point is *admissible* — every constraint but (29c) holds (speed, end points,
  box, bounds, (29b), (29d)), by the float64 reference too when the backend is float32; otherwise
  the block keeps its previous value;
- Theorem 1's tau that breaks (29b)/(29d) is repaired by the exact LP P1^tau (``dts_repairs``);
- (29c) enters each subproblem with right side S once the current point meets it, else 0
  (phase 1: maximise F until S is met; the objective is the left side of (29c), so this is the
  same optimum whenever the constrained problem is feasible);
- the incumbent is the admissible iterate with the largest F; as every point violating only
  (29c) has F < S <= F of any feasible point, it is feasible as soon as any iterate was;
- a solver failure (exception or status other than optimal/optimal_inaccurate) is logged with its
  status and ends this UAV's loop; the incumbent is kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skycache.bcd.coefficients import MW, power_values, trajectory_values
from skycache.bcd.config import BCDConfig
from skycache.bcd.dts import dts_closed_form, solve_tau_lp
from skycache.bcd.subproblems import BUILDS, RATE_MARGIN, ProblemSet
from skycache.kernels import get_backend
from skycache.evaluation import GA_HARD
from skycache.kernels.numpy_backend import evaluate as reference_evaluate
from skycache.errors import SolverFailedError
from skycache.scenario import Scenario

UpdateCallback = Callable[[int, float], None]
"""``callback(m, best_F)`` after each block update of UAV m; best_F [bit]."""


@dataclass
class UAVOutcome:
    """What :func:`solve_uav` returns for UAV ``m`` (picklable: it crosses process boundaries).

    ``q (N+1, 3)``, ``tau, Pu, Ps (N,)``: the incumbent (the initial point if none was admissible);
    ``history``: incumbent F [bit] after every block update (0 while there is none); ``trace``: one
    dict per block update (block, outer, inner, F of the current point, accepted).
    """

    m: int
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
    history: list[float] = field(default_factory=list)
    trace: list[dict] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)
    builds: dict[str, int] = field(default_factory=dict)


class _State:
    """Current point, incumbent and bookkeeping of one UAV's run."""

    def __init__(self, sc: Scenario, backend, q, tau, Pu, Ps) -> None:
        self.sc, self.be = sc, backend
        self.evaluations, self.eval_s = 0, 0.0
        self.best: tuple | None = None
        self.best_F = 0.0
        self.history: list[float] = []
        self.trace: list[dict] = []
        self.cur = (q, tau, Pu, Ps)
        self.F, ok, _ = self.check(q, tau, Pu, Ps)
        if ok:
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
        """Evaluate a candidate; accept it if admissible; record incumbent and trace."""
        F, ok, _ = self.check(q, tau, Pu, Ps)
        if ok:
            self.cur, self.F = (q, tau, Pu, Ps), F
            if self.best is None or F > self.best_F:
                self.best, self.best_F = self.cur, F
        self.history.append(self.best_F if self.best is not None else 0.0)
        self.trace.append({"block": block, "outer": outer, "inner": inner, "F": F, "accepted": ok})
        return ok

    def S_req(self) -> float:
        """Right side of (29c) in the subproblems [bit]: S once the current point meets it, else 0."""
        return self.sc.S if self.F >= self.sc.S + 2 * RATE_MARGIN * 1e6 else 0.0


def solve_uav(sc: Scenario, m: int, q0: np.ndarray, tau0: np.ndarray, Pu0: np.ndarray, Ps0: np.ndarray,
              config: BCDConfig, backend: str = "numpy", device: str = "cpu", altitude: float | None = None,
              fixed_powers: bool = False, on_update: UpdateCallback | None = None,
              problems: ProblemSet | None = None) -> UAVOutcome:
    """Algorithm 1 for UAV ``m`` of ``sc`` from ``q0 (N+1, 3)``, ``tau0, Pu0, Ps0 (N,)``.

    ``altitude`` fixes z (2d-2uav); ``fixed_powers`` skips the power step; ``problems`` are the
    subproblems already built in this process for this run (a new set if None). Never raises for
    a solver failure: it is recorded in ``failures`` and ends the loop.
    """
    sc1 = sc.uav(m)
    problems = problems or ProblemSet(sc, altitude, config.power_surrogate)
    builds0, timing0 = dict(BUILDS), problems.timing()
    st = _State(sc1, get_backend(backend, device), q0, tau0, Pu0, Ps0)
    traj = problems.get("trajectory")
    power = None if fixed_powers else problems.get("power")
    say = (lambda msg: print(f"bcd uav {m}: {msg}")) if config.verbose else (lambda msg: None)
    opts, solver_log = config.solver_options, config.verbose >= 2
    failures: list[dict] = []
    repairs = 0
    status = "max_iterations"
    outer = inner_total = 0
    stage = ["start"]                 # the subproblem being solved, for the failure record

    def notify() -> None:
        if on_update is not None:
            on_update(m, st.best_F if st.best is not None else 0.0)

    def tau_lp(q, Pu, Ps) -> np.ndarray:
        stage[0] = "tau_lp"
        return solve_tau_lp(sc1, problems.get("tau_lp"), q, Pu, Ps, st.S_req(), config.lp_solver, {}, solver_log,
                            config.canon_backend)

    try:
        for outer in range(1, config.max_outer + 1):
            F_outer = st.F
            for inner in range(1, config.max_inner + 1):
                inner_total += 1
                F_inner = st.F
                q, tau, Pu, Ps = st.cur
                # --- DTS block: Theorem 1 (repaired by the LP when it breaks (29b)/(29d)) or the LP
                if config.dts == "lp":
                    st.update("dts_lp", outer, inner, q, tau_lp(q, Pu, Ps), Pu, Ps)
                else:
                    tau_cf = dts_closed_form(sc1, q[None], Pu[None], Ps[None], config.tau_bounds)[0]
                    if not st.update("dts", outer, inner, q, tau_cf, Pu, Ps):
                        repairs += 1
                        st.update("dts_repair", outer, inner, q, tau_lp(q, Pu, Ps), Pu, Ps)
                notify()
                # --- trajectory block: SCA P1.2^q around the current point
                q, tau, Pu, Ps = st.cur
                stage[0] = "trajectory"
                traj.set_values(trajectory_values(sc1, q, tau, Pu, Ps, st.S_req()))
                sol = traj.solve(config.solver, opts, solver_log, config.canon_backend)
                q_new = _assemble_q(sc1, sol["q"], altitude)
                st.update("trajectory", outer, inner, q_new, tau, Pu, Ps)
                notify()
                say(f"outer {outer} inner {inner}: F = {st.F / 1e6:.4f} Mbit, best {st.best_F / 1e6:.4f} Mbit")
                if st.F - F_inner < config.epsilon * abs(F_inner):
                    break
            if power is not None:
                q, tau, Pu, Ps = st.cur
                stage[0] = "power"
                power.set_values(power_values(sc1, q, tau, Pu, Ps, st.S_req()))
                sol = power.solve(config.solver, opts, solver_log, config.canon_backend)
                Pu_new, Ps_new = _clip_powers(sc1, sol["Pu"] / MW, sol["Ps"] / MW)
                st.update("power", outer, 0, q, tau, Pu_new, Ps_new)
                notify()
                say(f"outer {outer} power: F = {st.F / 1e6:.4f} Mbit, best {st.best_F / 1e6:.4f} Mbit")
            if st.F - F_outer < config.epsilon * abs(F_outer):
                status = "converged"
                break
    except SolverFailedError as exc:
        failures.append({"uav": m, "outer": outer, "inner": inner_total, "subproblem": stage[0],
                         "after_block": st.trace[-1]["block"] if st.trace else "start", "status": str(exc)})
        say(f"solver failure, loop ended: {exc}")
        status = "solver_failed"
    best = st.best if st.best is not None else (q0, tau0, Pu0, Ps0)
    F_best, feasible = st.best_F, False
    if st.best is not None:
        F_best, _, feasible = st.check(*best)
    if not feasible:
        status = "infeasible"      # no admissible point, or (29c) never met; a failure stays in `failures`
    timings = {kind: {k: v - timing0.get(kind, {}).get(k, 0) for k, v in t.items()}
               for kind, t in problems.timing().items()}        # this UAV's share only
    timings["evaluate"] = {"solve_s": st.eval_s, "solves": st.evaluations}
    return UAVOutcome(m=m, q=best[0], tau=best[1], Pu=best[2], Ps=best[3], F=F_best, feasible=feasible,
                      status=status, outer=outer, inner=inner_total, evaluations=st.evaluations,
                      dts_repairs=repairs, history=st.history, trace=st.trace, failures=failures,
                      timings=timings, builds={k: BUILDS[k] - builds0.get(k, 0) for k in BUILDS})


def _assemble_q(sc1: Scenario, q: np.ndarray, altitude: float | None) -> np.ndarray:
    """Solver waypoints ``(N+1, 3)`` clipped into the box, with the exact end points (29g) and altitude."""
    q = np.clip(q, sc1.box_lo, sc1.box_hi)
    if altitude is not None:
        q[:, 2] = altitude
    q[0], q[-1] = sc1.qI_array[0], sc1.qF_array[0]
    return q


def _clip_powers(sc1: Scenario, Pu: np.ndarray, Ps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solver powers [W] clipped to (29e): ``0 <= Pu <= Pu_max``, ``0 <= Ps <= min(Ps_max, P_max - Pu)``."""
    Pu = np.clip(Pu, 0.0, sc1.Pu_max)
    return Pu, np.clip(Ps, 0.0, np.minimum(sc1.Ps_max, sc1.P_max - Pu))

