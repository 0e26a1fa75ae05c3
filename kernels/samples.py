"""Random populations that mix feasible and infeasible individuals (parity tests and benchmarks).

Each individual of a ``(P, M)`` population is built from the authors' initial point (MODEL.md
section 8) and then, by a random *kind*, either kept plausible (waypoints jittered inside the box,
tau and powers inside their bounds) or pushed out of one constraint: a step longer than
``Vmax dt`` (29f), a moved end point (29g), a waypoint outside the box, a bound of (29e)/(29h), or a high tau that empties
the energy budget (29d), or a BS power near 0 so the sink gets more than the UAV received plus
its cache (29b). (29c) passes or fails as the numbers fall.
"""

from __future__ import annotations

import numpy as np

from skycache.scenario import Scenario
from skycache.solution import Solution

KINDS = ("plausible", "speed", "box", "bounds", "energy", "29b", "endpoints")


def random_population(sc: Scenario, P: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """``q (P, M, N+1, 3)``, ``tau, Pu, Ps (P, M, N)``, and the kind index ``(P, M)`` of each individual."""
    M, N = sc.M, sc.N
    init = Solution.initial(sc)
    lo, hi = np.asarray(sc.box_lo), np.asarray(sc.box_hi)
    kind = rng.integers(0, len(KINDS), size=(P, M))
    q = np.broadcast_to(init.q, (P, M, N + 1, 3)).copy()
    q[..., 1:-1, :] += rng.normal(0.0, 0.25, size=(P, M, N - 1, 3))
    q = np.clip(q, lo, hi)
    tau = rng.uniform(0.2, 0.9, size=(P, M, N))
    Pu = rng.uniform(0.0, sc.Pu_max, size=(P, M, N))
    Ps = rng.uniform(0.0, min(sc.Ps_max, sc.P_max - sc.Pu_max), size=(P, M, N))

    n = rng.integers(1, N, size=(P, M))  # a free waypoint per individual
    p_idx, m_idx = np.indices((P, M))
    speed = kind == 1
    q[p_idx[speed], m_idx[speed], n[speed], 0] += 2.0 * sc.step_max
    box = kind == 2
    q[p_idx[box], m_idx[box], n[box], 2] = lo[2] - rng.uniform(0.01, 1.0, size=box.sum())
    bounds = kind == 3
    tau[p_idx[bounds], m_idx[bounds], n[bounds] - 1] = rng.uniform(1.001, 1.5, size=bounds.sum())
    energy = kind == 4
    tau[energy] = rng.uniform(0.95, 1.0, size=(energy.sum(), N))
    Pu[energy] = sc.Pu_max
    relay = kind == 5
    Ps[relay] = rng.uniform(0.0, 1e-5, size=(relay.sum(), N))
    Pu[relay] = sc.Pu_max
    q[kind == 6, -1, 1] -= rng.uniform(0.01, 0.5, size=(kind == 6).sum())
    return q, tau, Pu, Ps, kind
