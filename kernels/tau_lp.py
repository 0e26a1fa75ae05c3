"""The exact LP for tau (P1^tau) at a fixed trajectory and powers, and the repair by shrinking tau.

For one UAV with q, Pu, Ps fixed, P1 is linear in tau (MODEL.md section 5):

    maximise   sum_n tau_n dt Rd_n
    subject to sum_n tau_n dt (Rd_n - Ru_n) <= c_r S                                   (29b)
               sum_n tau_n dt Rd_n >= S_req                                            (29c)
               sum_{i<=n} tau_i (dt (Pb + Pu_i) + h_i) <= E0 + sum_{i<=n} (h_i - s E_fly_i)
                                                                       for every n   (29d)
               0 <= tau_n <= 1                                                         (29h)

with ``h_i = mu dt w0 P_WPT / dsu_i^alpha`` (eq. 7: ``E_h = (1 - tau) h``). Solved by HiGHS
(:func:`scipy.optimize.linprog`) in Mbit and mJ, with the right-hand sides tightened by a relative
``margin`` so the answer is feasible under the reference tolerance.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from skycache.kernels.numpy_backend import (
    distances,
    evaluate,
    flight_energy,
    sink_rate,
    step_lengths,
    uplink_rate,
)
from skycache.scenario import Scenario

SHRINK_STEPS = 40
"""Tries of :func:`shrink_tau` (the factor doubles each try, from ``1e-12``)."""


def tau_lp(
    sc: Scenario, q: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, S_req: float, margin: float = 1e-9
) -> np.ndarray | None:
    """Optimal tau (N,) of one-UAV scenario ``sc`` at ``q (N+1, 3)``, ``Pu, Ps (N,)`` [W]; None if infeasible.

    ``S_req`` [bit] is the right-hand side of (29c) (0 drops it).
    """
    dsu, ddu = distances(sc, q[1:])
    Rd = sink_rate(sc, Ps, Pu, dsu, ddu) * sc.dt * 1e-6  # Mbit per unit tau
    Ru = uplink_rate(sc, Ps, dsu) * sc.dt * 1e-6
    h = sc.mu * sc.dt * sc.w0 * sc.P_WPT / dsu**sc.alpha * 1e3  # mJ
    cost = sc.dt * (sc.Pb + Pu) * 1e3 + h
    budget = sc.E0 * 1e3 + np.cumsum(h - sc.flight_energy_scale * flight_energy(sc, step_lengths(q)) * 1e3)
    N = len(Rd)
    A = np.vstack([(Rd - Ru)[None], -Rd[None], np.tril(np.ones((N, N))) * cost[None, :]])
    b = np.concatenate(
        [
            [sc.c_r * sc.S * 1e-6 * (1 - margin) - margin, -(S_req * 1e-6 * (1 + margin) + margin)],
            budget - margin * np.maximum(1.0, np.abs(budget)),
        ]
    )
    res = linprog(
        -Rd,
        A_ub=A,
        b_ub=b,
        bounds=(0.0, 1.0),
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    return np.clip(res.x, 0.0, 1.0) if res.status == 0 else None


def shrink_tau(
    sc: Scenario, q: np.ndarray, tau: np.ndarray, Pu: np.ndarray, Ps: np.ndarray
) -> np.ndarray | None:
    """The largest ``tau (1 - f)`` (f = 1e-12, 2e-12, ...) feasible by the reference, or None.

    Shrinking tau lowers the energy spent and raises the energy harvested (29d), and lowers the
    left side of (29b) when it is positive; only (29c) can break, which the check rejects.
    """
    for k in range(SHRINK_STEPS):
        t = tau * (1.0 - 1e-12 * 2.0**k)
        if bool(evaluate(sc, q[None], t[None], Pu[None], Ps[None]).feasible[0]):
            return t
    return None
