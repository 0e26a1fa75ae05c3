r"""The convex subproblems of Algorithm 1, each built ONCE per UAV and re-solved with new Parameter values.

- :func:`build_trajectory`: P1.2^q, SCA of the trajectory for fixed tau and powers (Lemmas 2, 3,
  the rotary-wing bound of (9), (29b)-(29d), (29f), (29g), the flight box).
- :func:`build_power`: P1.1^P, SCA of the powers for fixed q and tau (Lemma 4; (29b)-(29e)).
- :func:`build_tau_lp`: P1^tau, the exact DTS linear program for fixed q and powers ((29b)-(29d), (29h)).

Every number that changes between iterations is a ``cp.Parameter`` (values from
:mod:`bcd.coefficients`, same names), so each problem is DPP (``problem.is_dpp()``) and cvxpy
compiles it once, on its first solve. Constraints are tightened by tiny margins (``*_MARGIN``)
so that a solution within the solver's tolerance still passes the float64 model check.
"""

from __future__ import annotations

import time
import warnings
from collections import Counter
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from skycache.bcd.coefficients import MW
from skycache.errors import SolverFailedError
from skycache.scenario import Scenario

ENERGY_MARGIN = 1e-6
"""[J] taken off the right side of every (29d) constraint."""
RATE_MARGIN = 1e-4
"""[Mbit] taken off the slack of (29b) and added to (29c)."""
LENGTH_MARGIN = 1e-6
"""[m] taken off the speed bound (29f) and off each side of the flight box."""
POWER_MARGIN = 1e-6
"""[mW] taken off each power bound of (29e)."""
GOOD_STATUS = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)

BUILDS: Counter[str] = Counter()
"""Problems built in this process, by kind ("trajectory", "power", "tau_lp"); read by the tests."""


@dataclass
class Subproblem:
    """A built cvxpy problem with its Parameters and Variables by name, and its timings [s].

    ``compile_s`` is the wall time of the first ``solve`` (cvxpy canonicalisation + solver),
    ``solve_s`` the total of the later ones, ``solves`` their count.
    """

    kind: str
    problem: cp.Problem
    params: dict[str, cp.Parameter]
    variables: dict[str, cp.Variable]
    build_s: float = 0.0
    compile_s: float = 0.0
    solve_s: float = 0.0
    solves: int = 0
    statuses: list[str] = field(default_factory=list)

    def set_values(self, values: dict) -> None:
        """Assign every Parameter from ``values`` (keys = parameter names; keys of other variants are ignored)."""
        missing = sorted(set(self.params) - set(values))
        if missing:
            raise KeyError(f"{self.kind} subproblem: no value for parameter(s) {', '.join(missing)}")
        for name, param in self.params.items():
            param.value = values[name]

    def solve(
        self, solver: str, options: dict, verbose: bool = False, canon_backend: str | None = None
    ) -> dict[str, np.ndarray]:
        """Solve with the current Parameter values; returns the variables' values.

        ``warm_start=False``: cvxpy would otherwise hand the data to the solver object of the previous
        solve (Clarabel's ``update``, which keeps that problem's equilibration), so a run's numbers
        would depend on what the process solved before it (the start order, the worker layout).
        A new solver object per solve makes every run's result a function of its own inputs only,
        and was measured faster (4.1-4.3 s against 4.5-4.7 s for the default at T = 20, one process,
        epsilon 1e-4).

        Raises
        ------
        SolverFailedError
            the solver raised, or the status is not optimal / optimal_inaccurate.
        """
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # alpha = 2.2 (11/5), 2.3 (23/10) are rational: cvxpy's SOC form of x^alpha is exact
                warnings.filterwarnings("ignore", message="Power atom with exponent", category=UserWarning)
                self.problem.solve(
                    solver=solver, verbose=verbose, canon_backend=canon_backend, warm_start=False, **options
                )
            status = self.problem.status
        except cp.error.SolverError as exc:
            status = f"solver_error ({exc})".splitlines()[0]
        finally:
            elapsed = time.perf_counter() - t0
            if self.solves == 0:
                self.compile_s = elapsed
            else:
                self.solve_s += elapsed
            self.solves += 1
        self.statuses.append(status)
        if status not in GOOD_STATUS:
            raise SolverFailedError(f"{self.kind} subproblem: status {status!r} from {solver}")
        return {k: np.asarray(v.value, dtype=float) for k, v in self.variables.items()}

    def timing(self) -> dict[str, float]:
        """``build_s``, ``compile_s`` (first solve), ``solve_s`` (others), ``solves``."""
        return {
            "build_s": self.build_s,
            "compile_s": self.compile_s,
            "solve_s": self.solve_s,
            "solves": self.solves,
        }


def running_balance(
    spend: cp.Expression, gain: cp.Expression, E0: float, N: int, name: str
) -> list[cp.Constraint]:
    """(29d) ``sum_{i<=n} spend_i <= E0 + sum_{i<=n} gain_i`` for every n, in O(N) form.

    A state ``c[n] <= c[n-1] + gain_n - spend_n`` (``c[-1] = E0``) with ``c >= ENERGY_MARGIN`` holds
    exactly when every cumulative balance is >= the margin; unlike ``cp.cumsum`` of a
    Parameter product it keeps the compiled parameter tensor sparse (compile time linear in N).
    """
    c = cp.Variable(N, name=name)
    prev = cp.hstack([np.array([E0]), c[:-1]]) if N > 1 else np.array([E0])
    return [c <= prev + gain - spend, c >= ENERGY_MARGIN]


def _finish(kind: str, t0: float, problem: cp.Problem, variables: dict[str, cp.Variable]) -> Subproblem:
    if not problem.is_dcp(dpp=True):
        raise cp.error.DPPError(f"{kind} subproblem is not DPP; each BCD iteration would recompile it")
    BUILDS[kind] += 1
    params = {p.name(): p for p in problem.parameters()}
    return Subproblem(kind, problem, params, variables, build_s=time.perf_counter() - t0)


def build_trajectory(sc: Scenario, altitude: float | None = None) -> Subproblem:
    r"""P1.2^q for one UAV: maximise the Lemma-2 lower bound of F over q, a, b, y (second-order cones only).

    The end points ``qI``, ``qF`` (29g) are Parameters too, so one built problem serves every UAV
    of a scenario (UAVs differ only in them); :mod:`bcd.uav` re-solves it UAV after UAV.

    Variables (hats are scaled by the current point's value, so they are ~1 near it): waypoints
    ``q (N+1, 3)`` [m]; path-loss slacks ``a = a0 a_hat >= dsu^alpha``, ``b = b0 b_hat >= ddu^alpha``;
    ``y >= `` the induced-power factor of (9); ``u_hat >= a0 b0 / (ta tb)``, ``v_hat >= b0 / tb`` with
    ``ta, tb`` the tangents (lower bounds) of dsu^alpha, ddu^alpha in q, and ``z`` their geometric-mean bound.

    - objective: ``sum tau dt Rd`` with Rd replaced by its tangent in (a, b) (Lemma 2) [Mbit];
    - (29b): tangent (lower bound) of Ru in a (Lemma 3) + c_r S >= an upper bound of the Rd sum:
      ``ln(1+x) <= ln(1+x0) + (x-x0)/(1+x0)`` with ``x = c1/(ab) + c2/b <= c1 u + c2 v``;
    - (29c): the objective >= ``S_req``;
    - (29d): cumulative ``s E_fly_up + E_tx <= E0 + E_h`` with ``E_fly_up = P0 (dt + k1 D^2/dt) + P1 y +
      k3 D^3/dt^2``, ``dt^4/y^2 <= y0^2 + 2 y0 (y-y0) + 2 k2 (2 dq0.dq - |dq0|^2)`` and
      ``1/a >= 2/a0 - a/a0^2`` in E_h (7);
    - (29f) ``D <= Vmax dt``; (29g) fixed end points; the flight box; ``altitude`` fixes z (2d-2uav).
    """
    t0 = time.perf_counter()
    N = sc.N
    P = lambda name, shape=(), **kw: cp.Parameter(shape, name=name, **kw)
    q = cp.Variable((N + 1, 3), name="q")  # end points pinned by (29g) constraints to Parameters
    a_hat, b_hat = cp.Variable(N, name="a_hat"), cp.Variable(N, name="b_hat")
    y = cp.Variable(N, name="y")
    u_hat, v_hat, z = cp.Variable(N, name="u_hat"), cp.Variable(N, name="v_hat"), cp.Variable(N, name="z")
    q_end = q[1:]
    dq = q[1:] - q[:-1]
    D = cp.norm(dq, 2, axis=1)

    obj = P("obj_const") + P("obj_a", N) @ a_hat + P("obj_b", N) @ b_hat
    ta = P("ta_const", N) + cp.sum(cp.multiply(P("ta_grad", (N, 3)), q_end), axis=1)  # / a0
    tb = P("tb_const", N) + cp.sum(cp.multiply(P("tb_grad", (N, 3)), q_end), axis=1)  # / b0
    Ru_low = P("ru_const") + P("ru_a", N) @ a_hat
    Rd_up = P("rd_const") + P("rd_u", N, nonneg=True) @ u_hat + P("rd_v", N, nonneg=True) @ v_hat
    E_fly_up = (
        sc.P0 * sc.dt
        + sc.P0 * sc.k1 / sc.dt * cp.sum(cp.square(dq), axis=1)
        + sc.P1 * y
        + sc.k3 / sc.dt**2 * cp.power(D, 3)
    )
    y0 = P("y0", N, nonneg=True)
    E_h_low = P("h1", N, nonneg=True) - cp.multiply(P("h2", N, nonneg=True), a_hat)
    cons = [
        cp.power(cp.norm(q_end - np.asarray(sc.Ws), 2, axis=1), sc.alpha)
        <= cp.multiply(P("a0", N, pos=True), a_hat),
        cp.power(cp.norm(q_end - np.asarray(sc.Wd), 2, axis=1), sc.alpha)
        <= cp.multiply(P("b0", N, pos=True), b_hat),
        cp.SOC(ta + tb, cp.vstack([2 * z, ta - tb]), axis=0),  # z^2 <= ta tb
        u_hat >= cp.power(z, -2),
        v_hat >= cp.inv_pos(tb),
        Ru_low + P("cS", nonneg=True) - RATE_MARGIN >= Rd_up,  # (29b)
        obj >= P("S_req", nonneg=True) + RATE_MARGIN,  # (29c)
        sc.dt**4 * cp.power(y, -2)
        <= P("y_const", N)
        + 2 * cp.multiply(y0, y)
        + 4 * sc.k2 * cp.sum(cp.multiply(P("dq0", (N, 3)), dq), axis=1),  # (9) bound
        *running_balance(
            sc.flight_energy_scale * E_fly_up + P("e_tx", N, nonneg=True), E_h_low, sc.E0, N, "balance"
        ),  # (29d)
        D <= sc.step_max - LENGTH_MARGIN,  # (29f)
    ]
    free = (
        3 if altitude is None else 2
    )  # a fixed altitude (in the box, possibly on its face) replaces z's box
    cons += [q[0] == P("qI", 3), q[N] == P("qF", 3)]  # (29g)
    if N > 1:
        cons += [
            q[1:N, :free] >= np.asarray(sc.box_lo[:free]) + LENGTH_MARGIN,
            q[1:N, :free] <= np.asarray(sc.box_hi[:free]) - LENGTH_MARGIN,
        ]
        if altitude is not None:
            cons.append(q[1:N, 2] == altitude)
    variables = {"a_hat": a_hat, "b_hat": b_hat, "y": y, "q": q}
    return _finish("trajectory", t0, cp.Problem(cp.Maximize(obj), cons), variables)


def build_power(sc: Scenario, surrogate: str = "exact") -> Subproblem:
    r"""P1.1^P for one UAV: maximise F over Pu, Ps [mW] for fixed q and tau (Lemma 4).

    - objective and (29c): ``sum tau dt B/ln2 ln(1 + kP Ps + kU Pu)``, exactly (``surrogate="exact"``,
      concave) or by the minoriser ``ln(1+z0) + z0/(1+z0) - z0^2/((1+z0) z)`` (``"paper"``);
    - (29b): ``sum tau dt B/ln2 ln(1 + kS Ps) + c_r S >=`` the tangent of the Rd sum at the current powers;
    - (29d): ``cumsum(tau dt Pu) <= E0 + cumsum(E_h - s E_fly - tau dt Pb)`` (linear in Pu, as a running balance);
    - (29e): ``0 <= Pu <= Pu_max``, ``0 <= Ps <= Ps_max``, ``Pu + Ps <= P_max``.
    """
    t0 = time.perf_counter()
    N = sc.N
    P = lambda name, shape=(), **kw: cp.Parameter(shape, name=name, **kw)
    Pu = cp.Variable(N, name="Pu")
    Ps = cp.Variable(N, name="Ps")
    w = P("w", N, nonneg=True)
    z = cp.multiply(P("kP", N, nonneg=True), Ps) + cp.multiply(P("kU", N, nonneg=True), Pu)
    # hypograph/epigraph variables keep each Parameter product with a Variable only (DPP)
    t = cp.Variable(N, name="t")  # per-slot ln(1+z) (or its minoriser's 1/z) [-]
    u = cp.Variable(N, name="u")  # per-slot ln(1 + kS Ps) [-]
    if surrogate == "exact":
        F = w @ t
        epi = [t <= cp.log(1 + z)]
    else:
        F = P("min_const") - P("min_w", N, nonneg=True) @ t
        epi = [t >= cp.inv_pos(z)]
    epi.append(u <= cp.log(1 + cp.multiply(P("kS", N, nonneg=True), Ps)))
    Ru = w @ u
    Rd_up = P("tan_const") + P("tan_P", N, nonneg=True) @ Ps + P("tan_U", N, nonneg=True) @ Pu
    cons = epi + [
        Ru + P("cS", nonneg=True) - RATE_MARGIN >= Rd_up,  # (29b)
        F >= P("S_req", nonneg=True) + RATE_MARGIN,  # (29c)
        *running_balance(
            cp.multiply(P("tx", N, nonneg=True), Pu), P("gain", N), sc.E0, N, "balance"
        ),  # (29d)
        Pu >= 0,
        Ps >= 0,  # (29e)
        Pu <= sc.Pu_max * MW - POWER_MARGIN,
        Ps <= sc.Ps_max * MW - POWER_MARGIN,
        Pu + Ps <= sc.P_max * MW - POWER_MARGIN,
    ]
    return _finish("power", t0, cp.Problem(cp.Maximize(F), cons), {"Pu": Pu, "Ps": Ps})


def build_tau_lp(sc: Scenario) -> Subproblem:
    """P1^tau for one UAV: the DTS linear program for fixed q and powers ((29b)-(29d), (29h))."""
    t0 = time.perf_counter()
    N = sc.N
    P = lambda name, shape=(), **kw: cp.Parameter(shape, name=name, **kw)
    tau = cp.Variable(N, name="tau")
    Rd_dt, Ru_dt = P("Rd_dt", N, nonneg=True), P("Ru_dt", N, nonneg=True)  # dt Rd, dt Ru [Mbit]
    tx_cost, h_gain = (
        P("tx_cost", N, nonneg=True),
        P("h_gain", N, nonneg=True),
    )  # dt (Pb+Pu), E_h at tau=0 [J]
    cons = [
        Ru_dt @ tau + P("cS", nonneg=True) - RATE_MARGIN >= Rd_dt @ tau,  # (29b)
        Rd_dt @ tau >= P("S_req", nonneg=True) + RATE_MARGIN,  # (29c)
        *running_balance(
            P("E_fly", N, nonneg=True) + cp.multiply(tx_cost, tau),
            cp.multiply(h_gain, 1 - tau),
            sc.E0,
            N,
            "balance",
        ),  # (29d)
        tau >= 0,
        tau <= 1,  # (29h)
    ]
    return _finish("tau_lp", t0, cp.Problem(cp.Maximize(Rd_dt @ tau), cons), {"tau": tau})


BUILT_FROM = (
    "N",
    "dt",
    "Vmax",
    "E0",
    "P0",
    "P1",
    "k1",
    "k2",
    "k3",
    "flight_energy_scale",
    "alpha",
    "Ws",
    "Wd",
    "box_lo",
    "box_hi",
    "P_max",
    "Pu_max",
    "Ps_max",
)
"""The scenario values the three builders write into the problems as constants (everything else, S,
c_r, P_WPT, the channel and the end points among them, enters as Parameter values): scenarios equal
in these share one built and compiled :class:`ProblemSet` (tested against the builders' source)."""


def problem_key(sc: Scenario, altitude: float | None, surrogate: str) -> tuple:
    """What the built subproblems of scenario ``sc`` depend on: its :data:`BUILT_FROM` values, the
    scheme's fixed altitude and the power surrogate."""
    return (tuple((name, getattr(sc, name)) for name in BUILT_FROM), altitude, surrogate)


class ProblemSet:
    """The subproblems of one run, each built on first use and then shared by every UAV solved in this process.

    UAVs differ only in Parameter values (end points included), so a process builds each kind
    once per run: ``run_bcd`` makes one set for a sequential run, each worker process one for its UAVs.
    """

    def __init__(self, sc: Scenario, altitude: float | None, surrogate: str) -> None:
        self.sc, self.altitude, self.surrogate = sc, altitude, surrogate
        self.built: dict[str, Subproblem] = {}

    def get(self, kind: str) -> Subproblem:
        """The subproblem ``kind`` ("trajectory", "power", "tau_lp"), built now if it is not yet."""
        if kind not in self.built:
            if kind == "trajectory":
                self.built[kind] = build_trajectory(self.sc, self.altitude)
            elif kind == "power":
                self.built[kind] = build_power(self.sc, self.surrogate)
            else:
                self.built[kind] = build_tau_lp(self.sc)
        return self.built[kind]

    def timing(self) -> dict[str, dict[str, float]]:
        """``Subproblem.timing()`` of every built kind."""
        return {kind: sp.timing() for kind, sp in self.built.items()}
