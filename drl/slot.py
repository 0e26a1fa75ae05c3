"""The physics of one UAV in one slot, in Python floats: what the environment adds up per step.

The formulas are those of :mod:`kernels.numpy_backend` (eqs. (7), (9), (21), (22)), written for one
scalar slot: the numpy functions broadcast over arrays, and on the two or three numbers of a
single step their per-call overhead (about 80 us a step for M = 2) outweighs the arithmetic.
The scenario's constants are read once into a :class:`SlotPhysics`. ``tests/test_drl_env.py``
checks these sums against :func:`kernels.numpy_backend.evaluate` to 1e-12, and the environment
reports only that reference evaluation of the finished episode, never these sums.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from skycache.kernels.numpy_backend import DIST_FLOOR
from skycache.scenario import Scenario

Point = tuple[float, float, float]


@dataclass(frozen=True)
class SlotPhysics:
    """The scenario constants the per-slot formulas read, as Python floats (MODEL.md sections 2-4)."""

    Ws: Point
    Wd: Point
    dt: float
    B: float
    theta: float
    alpha: float
    eta_w0: float  # eta w0, the relayed share in (22)
    cache_gain: float
    P0: float
    P1: float
    k1: float
    k2: float
    k3: float
    flight_scale: float  # flight_energy_scale s of (29d)
    Pb: float
    harvest: float  # mu dt w0 P_WPT [J m^alpha], eq. (7)

    @classmethod
    def of(cls, sc: Scenario) -> SlotPhysics:
        """The constants of ``sc``."""
        return cls(
            Ws=tuple(map(float, sc.Ws)),
            Wd=tuple(map(float, sc.Wd)),
            dt=float(sc.dt),
            B=float(sc.B),
            theta=sc.theta,
            alpha=float(sc.alpha),
            eta_w0=sc.eta * sc.w0,
            cache_gain=float(sc.cache_gain),
            P0=sc.P0,
            P1=sc.P1,
            k1=sc.k1,
            k2=sc.k2,
            k3=sc.k3,
            flight_scale=float(sc.flight_energy_scale),
            Pb=float(sc.Pb),
            harvest=sc.mu * sc.dt * sc.w0 * sc.P_WPT,
        )

    def flight_energy(self, D: float) -> float:
        """Flight energy [J] of a step of ``D`` [m], eq. (9) (unscaled; cancellation-free induced term)."""
        dt, D2 = self.dt, D * D
        induced = dt * dt / math.sqrt(math.sqrt(dt**4 + (self.k2 * D2) ** 2) + self.k2 * D2)
        return self.P0 * (dt + self.k1 * D2 / dt) + self.P1 * induced + self.k3 * D2 * D / (dt * dt)

    def channel(self, q: Point, Pu: float, Ps: float) -> tuple[float, float, float]:
        """At the slot end point ``q``: ``(Rd, Ru, h)``, the rates (22), (21) [bit/s] and the harvest
        ``h = mu dt w0 P_WPT / dsu^alpha`` [J] of a slot with ``tau = 0`` (eq. 7: ``E_h = (1 - tau) h``)."""
        dsu = max(math.dist(q, self.Ws), DIST_FLOOR)
        ddu = max(math.dist(q, self.Wd), DIST_FLOOR)
        dsu_a, ddu_a = dsu**self.alpha, ddu**self.alpha
        Ru = self.B * math.log2(1.0 + self.theta * Ps / dsu_a)
        Rd = self.B * math.log2(
            1.0 + self.theta * (self.eta_w0 * Ps / (dsu_a * ddu_a) + self.cache_gain * Pu / ddu_a)
        )
        return Rd, Ru, self.harvest / dsu_a

    def totals(
        self, q_prev: Point, q: Point, tau: float, Pu: float, Rd: float, Ru: float, h: float
    ) -> tuple[float, float, float]:
        """``(tau dt Rd, tau dt Ru, E_h - s E_fly - E_tx)`` of a slot whose :meth:`channel` is ``Rd, Ru, h``."""
        t_dt = tau * self.dt
        E_fly = self.flight_energy(math.dist(q, q_prev))
        return t_dt * Rd, t_dt * Ru, h * (1.0 - tau) - self.flight_scale * E_fly - t_dt * (self.Pb + Pu)

    def slot(self, q_prev: Point, q: Point, tau: float, Pu: float, Ps: float) -> tuple[float, float, float]:
        """One UAV's slot ending at ``q``: ``(tau dt Rd, tau dt Ru, E_h - s E_fly - E_tx)``.

        Delivered [bit] by (22), uplink [bit] by (21), and the change [J] of the (29d) energy
        margin by (7), (9) and ``E_tx = tau dt (Pb + Pu)``.
        """
        return self.totals(q_prev, q, tau, Pu, *self.channel(q, Pu, Ps))
