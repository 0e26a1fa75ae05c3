"""Dynamic time splitting: Theorem 1's closed form (from the numpy reference) and the exact LP P1^tau.

``dts_closed_form`` lives in :mod:`kernels.numpy_backend` (the one copy of the formula, MODEL.md
section 7) and is re-exported here. :func:`dts_lp` solves P1^tau exactly, per UAV, with
:func:`bcd.subproblems.build_tau_lp`; :func:`compare_dts` puts the two side by side (Theorem 1 check).
"""

from __future__ import annotations

import numpy as np

from skycache.bcd.coefficients import lp_values
from skycache.bcd.subproblems import Subproblem, build_tau_lp
from skycache.errors import SolverFailedError
from skycache.kernels.numpy_backend import dts_closed_form, evaluate
from skycache.scenario import Scenario
from skycache.solution import Solution

__all__ = ["compare_dts", "dts_closed_form", "dts_lp", "solve_tau_lp"]


def solve_tau_lp(
    sc: Scenario,
    lp: Subproblem,
    q: np.ndarray,
    Pu: np.ndarray,
    Ps: np.ndarray,
    S_req: float,
    solver: str = "HIGHS",
    options: dict | None = None,
    verbose: bool = False,
    canon_backend: str | None = "COO",
) -> np.ndarray:
    """Optimal tau (N,) of P1^tau for one UAV (``q (N+1, 3)``, ``Pu, Ps (N,)``); (29c) asks ``F >= S_req`` [bit].

    Raises :class:`~skycache.errors.SolverFailedError` when the LP is infeasible or the solver fails.
    """
    lp.set_values(lp_values(sc, q, Pu, Ps, S_req))
    return np.clip(lp.solve(solver, options or {}, verbose, canon_backend)["tau"], 0.0, 1.0)


def dts_lp(
    sc: Scenario,
    q: np.ndarray,
    Pu: np.ndarray,
    Ps: np.ndarray,
    require_S: bool = False,
    solver: str = "HIGHS",
) -> np.ndarray:
    """P1^tau solved exactly for every UAV: tau (M, N) maximising F under (29b), (29d), (29h).

    With ``require_S`` also (29c) ``F >= S`` (raises SolverFailedError where it cannot hold).
    """
    q, Pu, Ps = np.asarray(q, dtype=float), np.asarray(Pu, dtype=float), np.asarray(Ps, dtype=float)
    lp = build_tau_lp(sc)
    return np.stack(
        [solve_tau_lp(sc, lp, q[m], Pu[m], Ps[m], sc.S if require_S else 0.0, solver) for m in range(sc.M)]
    )


def compare_dts(sc: Scenario, solution: Solution, bounds: tuple[float, float] = (0.1, 0.9)) -> dict:
    """Theorem 1 against the exact LP at ``solution``'s q and powers.

    Returns per-UAV throughput [bit] of both, the gap of the closed form, and which constraints
    the closed form breaks (``feasible_*`` by the numpy reference).
    """
    tau_cf = dts_closed_form(sc, solution.q, solution.Pu, solution.Ps, bounds)
    ev_cf = evaluate(sc, solution.q, tau_cf, solution.Pu, solution.Ps)
    out = {
        "tau_closed_form": tau_cf,
        "F_closed_form": ev_cf.throughput,
        "constraints_closed_form": {k: v.copy() for k, v in ev_cf.constraints.items()},
    }
    try:
        tau_lp = dts_lp(sc, solution.q, solution.Pu, solution.Ps)
    except SolverFailedError as exc:  # an infeasible LP is a finding, not an error
        out.update(tau_lp=None, F_lp=None, lp_status=str(exc))
        return out
    ev_lp = evaluate(sc, solution.q, tau_lp, solution.Pu, solution.Ps)
    out.update(
        tau_lp=tau_lp,
        F_lp=ev_lp.throughput,
        lp_status="optimal",
        constraints_lp={k: v.copy() for k, v in ev_lp.constraints.items()},
        relative_gap=(ev_lp.throughput - ev_cf.throughput) / ev_lp.throughput,
    )
    return out
