"""The safety layer of the DRL environment: clips that keep (29b) and (29d) satisfiable, and the tau repair.

Equation numbers are the paper's (MODEL.md sections 4-5, docs/model.md). Per UAV, slot ``n`` flies
``q[n-1] -> q[n]`` (step ``D``) and changes the cumulative (29d) energy margin
``e[n] = E0 + sum_{i<=n} (E_h[i] - s E_fly[i] - E_tx[i])`` by

    ``d(q, tau) = h(q) - s E_fly(D) - tau (h(q) + dt (Pb + Pu))``,   ``h(q) = mu dt w0 P_WPT / dsu^alpha``

(eq. 7: ``E_h = (1 - tau) h``; ``E_tx = tau dt (Pb + Pu)``), and adds ``tau dt (Rd - Ru)`` (eqs. 21, 22)
to the (29b) excess ``X[n] = sum_{i<=n} tau dt (Rd - Ru)``, which (29b) bounds by ``c_r S``.

(29d): the backup and its reserve
    The *backup* from a point ``p`` with ``r`` slots left flies the straight line to ``qF`` in ``r``
    equal steps ``u = (qF - p) / r`` with ``tau = 0`` (harvest only). Its steps have length
    ``||qF - p|| / r <= Vmax dt`` whenever ``qF`` is reachable (the move's projection keeps
    ``||p - qF|| <= r Vmax dt``), so it meets (29f), (29g) and the box (the segment ``p -> qF`` lies in
    the convex box). Its *reserve* :meth:`SafetyLayer.reserve` ``R(p, r) = max(0, max_k -sum_{i<=k} d_i)``
    is the smallest margin with which the backup keeps every prefix of (29d) non-negative.
    Invariant: ``e >= R(p, r)`` at the start of every slot. One backup step ``p -> f = p + u`` leaves
    ``r - 1`` slots and the rest of the same backup, so ``R(p, r) = max(0, R(f, r - 1) - d(f, 0))``:
    if the invariant holds, the backup step keeps it. The layer therefore

    1. pulls the agent's (already projected) waypoint ``t`` back along the segment ``f -> t`` until
       ``e + d(q, 0) >= R(q, r - 1)`` (bisection that keeps a point where it holds; ``q = f`` holds
       by the invariant). ``f`` and ``t`` both lie in the box, in the ``Vmax dt`` ball around ``p``
       and in the ``(r - 1) Vmax dt`` ball around ``qF`` (``||f - qF|| = (r - 1) ||u||``), convex sets,
       so every point of the segment keeps (29f), the box and the reachability of ``qF``;
    2. clips ``tau <= (e + d(q, 0) - R(q, r - 1) - ENERGY_SLACK) / (h(q) + dt (Pb + Pu))``, so that
       ``e[n] = e + d(q, tau) >= R(q, r - 1) >= 0``: (29d) holds at slot ``n`` and the invariant at ``n + 1``.

    At the start ``e = E0``; if ``E0 < R(qI, N)`` the backup itself breaks (29d) (the ``paper``
    preset with ``E0 = 0``: flight costs more than the harvest), the layer cannot guarantee (29d)
    for that UAV (:attr:`SafetyLayer.guaranteed`) and it falls back to the least-energy choice it
    has (the backup step, ``tau = 0``); the shaped (29d) penalty stays for that case.

(29b): a prefix clip
    ``tau <= (c_r S - X) / (dt (Rd - Ru))`` where ``Rd > Ru`` keeps ``X[n] <= c_r S`` after every slot;
    ``X[0] = 0 <= c_r S`` and ``tau = 0`` adds nothing, so (29b) holds at the end of the episode.
    (The clip forgoes borrowing from later slots where ``Ru > Rd``; the tau repair recovers that.)

(29c): the tau repair
    ``F >= S`` depends on slots still to come and is not guaranteed slot by slot; the layer keeps
    the shaped (29c) penalty. At the end of an episode :func:`repair_tau` solves the exact LP of
    :func:`kernels.tau_lp.tau_lp` per UAV (maximise ``F`` over tau with (29b)-(29d), (29h) and ``F >= S``,
    trajectory and powers fixed) and keeps the LP's tau where the float64 reference finds it feasible
    and no worse; the LP optimum is at least the throughput of every feasible tau of that path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skycache.drl.slot import Point, SlotPhysics
from skycache.evaluation import Evaluation
from skycache.kernels.numpy_backend import DIST_FLOOR, evaluate
from skycache.kernels.tau_lp import tau_lp
from skycache.scenario import Scenario
from skycache.solution import Solution

ENERGY_SLACK = 1e-12
"""[J] kept above the reserve when the (29d) clip of tau binds, so rounding cannot take the margin below 0
(a thousandth of the reference's tolerance of 1e-9 J, MODEL.md section 5)."""
BISECTIONS = 12
"""Halvings of the pull-back of the move (the kept point is within ``2^-12`` of the segment's boundary point)."""


@dataclass
class SafetyLayer:
    """The (29d) reserve and the clips of one scenario (module docstring); per-UAV state lives in the env.

    Parameters
    ----------
    physics : SlotPhysics   the scenario's per-slot formulas
    sc : Scenario           for ``c_r S`` and the flight box (the bound of ``h`` over the box)
    """

    physics: SlotPhysics
    sc: Scenario

    def __post_init__(self) -> None:
        ph, sc = self.physics, self.sc
        self.cache = float(sc.c_r * sc.S)
        self._half_alpha = 0.5 * ph.alpha
        self._floor2 = DIST_FLOOR * DIST_FLOOR
        corners = [
            (x, y, z)
            for x in (sc.box_lo[0], sc.box_hi[0])
            for y in (sc.box_lo[1], sc.box_hi[1])
            for z in (sc.box_lo[2], sc.box_hi[2])
        ]
        # h is decreasing in dsu and dsu is convex, so its largest value over the box is at a corner.
        far = max(math.dist(c, ph.Ws) for c in corners)
        self.h_min = ph.harvest / max(far, DIST_FLOOR) ** ph.alpha
        """The smallest harvest ``h`` [J] of a slot anywhere in the flight box (eq. 7 with tau = 0)."""

    def harvest(self, q: Point) -> float:
        """``h(q) = mu dt w0 P_WPT / dsu^alpha`` [J], the energy harvested in a slot ending at ``q`` with ``tau = 0`` (7)."""
        ph = self.physics
        return ph.harvest / max(math.dist(q, ph.Ws), DIST_FLOOR) ** ph.alpha

    def reserve(self, p: Point, qF: Point, r: int) -> float:
        """``R(p, r)`` [J]: the (29d) margin the backup from ``p`` to ``qF`` in ``r`` slots needs (module docstring).

        0 when every backup step harvests at least its flight energy (checked first against the
        box-wide bound ``h_min``, which skips the loop for the short steps of most slots).
        """
        if r <= 0:
            return 0.0
        ph = self.physics
        u = [(e - x) / r for x, e in zip(p, qF)]
        cost = ph.flight_scale * ph.flight_energy(math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]))
        if cost <= self.h_min:
            return 0.0
        w = [x - s for x, s in zip(p, ph.Ws)]
        A = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        B2 = 2.0 * (w[0] * u[0] + w[1] * u[1] + w[2] * u[2])
        C = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
        harvest, floor2, half_alpha = ph.harvest, self._floor2, self._half_alpha
        total = worst = 0.0
        for i in range(1, r + 1):
            total += harvest / max(A + i * (B2 + i * C), floor2) ** half_alpha - cost  # d(p + i u, 0)
            if total < -worst:
                worst = -total
        return worst

    def gain(self, p: Point, q: Point) -> float:
        """``d(q, 0) = h(q) - s E_fly(||q - p||)`` [J]: the margin change of the step ``p -> q`` with ``tau = 0``."""
        ph = self.physics
        return self.harvest(q) - ph.flight_scale * ph.flight_energy(math.dist(p, q))

    def safe_move(self, p: Point, target: Point, qF: Point, e: float, r: int) -> tuple[Point, float, float]:
        """The waypoint of step 1 of the module docstring, with ``d(q, 0)`` and ``R(q, r)`` there.

        ``p`` current waypoint, ``target`` the projected proposal, ``e`` the margin before the slot,
        ``r`` the slots left *after* this one. Returns ``(q, gain, reserve)`` with
        ``e + gain >= reserve`` whenever the invariant ``e >= R(p, r + 1)`` held.
        """
        gain, res = self.gain(p, target), self.reserve(target, qF, r)
        if e + gain >= res:
            return target, gain, res
        f = tuple(x + (y - x) / (r + 1) for x, y in zip(p, qF))  # the backup step
        lo, lo_gain, lo_res = f, self.gain(p, f), self.reserve(f, qF, r)
        a, b = 0.0, 1.0
        for _ in range(BISECTIONS):
            t = 0.5 * (a + b)
            q = tuple(x + t * (y - x) for x, y in zip(f, target))
            gain, res = self.gain(p, q), self.reserve(q, qF, r)
            if e + gain >= res:
                a, lo, lo_gain, lo_res = t, q, gain, res
            else:
                b = t
        return lo, lo_gain, lo_res

    def tau_cap(
        self, e: float, gain: float, res: float, h: float, Pu: float, Rd: float, Ru: float, excess: float
    ) -> float:
        """The largest tau in [0, 1] that keeps ``e + d(q, tau) >= R`` (29d) and ``X + tau dt (Rd - Ru) <= c_r S`` (29b)."""
        dt = self.physics.dt
        cap = 1.0
        per_tau = h + dt * (self.physics.Pb + Pu)  # -d d / d tau
        if per_tau > 0.0:
            cap = min(cap, (e + gain - res - ENERGY_SLACK) / per_tau)
        gap = dt * (Rd - Ru)
        if gap > 0.0:
            cap = min(cap, (self.cache - excess) / gap)
        return max(cap, 0.0)


def repair_tau(sc: Scenario, sol: Solution) -> tuple[Solution, Evaluation, list[bool]]:
    """Per UAV, the exact tau LP of :func:`kernels.tau_lp.tau_lp` on ``sol``'s path and powers, kept where it is better.

    For UAV ``m`` the LP's tau (with ``F >= S``) replaces ``sol.tau[m]`` when the float64 reference finds
    it feasible and either the old tau was infeasible or the LP's throughput is at least the old one.
    Returns the repaired solution, its reference evaluation, and which UAVs took the LP's tau.
    """
    tau = sol.tau.copy()
    before = evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    taken = []
    for m in range(sc.M):
        one = sc.uav(m)
        t = tau_lp(one, sol.q[m], sol.Pu[m], sol.Ps[m], float(sc.S))
        ok = False
        if t is not None:
            ev = evaluate(one, sol.q[m][None], t[None], sol.Pu[m][None], sol.Ps[m][None])
            ok = bool(ev.feasible[0]) and (
                not bool(before.feasible[m]) or float(ev.throughput[0]) >= float(before.throughput[m])
            )
        if ok:
            tau[m] = t
        taken.append(ok)
    repaired = Solution(q=sol.q.copy(), tau=tau, Pu=sol.Pu.copy(), Ps=sol.Ps.copy())
    return repaired, evaluate(sc, repaired.q, repaired.tau, repaired.Pu, repaired.Ps), taken


def feasible_without_29c(ev: Evaluation) -> np.ndarray:
    """Per UAV: every constraint of the reference evaluation but (29c) holds (what the layer guarantees)."""
    return np.logical_and.reduce([ok for name, ok in ev.constraints.items() if name != "29c"])
