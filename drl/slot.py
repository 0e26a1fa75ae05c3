"""The physics of one UAV in one slot, in Python floats: what the environment adds up per step.

The formulas are the reference's own functions (:mod:`kernels.numpy_backend`: ``distances``,
``uplink_rate`` (21), ``sink_rate`` (22), ``flight_energy_sq`` (9), ``radio_energy``,
``harvested_energy`` (7)), called on Python floats with the scalar namespace
:data:`~kernels.numpy_backend.SCALAR` (``math``): on the two or three numbers of a single step,
numpy's per-call overhead (about 80 us a step for M = 2) would outweigh the arithmetic. The
scenario's constants are read once as floats (:func:`~kernels.numpy_backend.constants`) into a
:class:`SlotPhysics`. ``tests/test_model_pins.py`` and ``tests/test_drl_env.py`` check these sums
against :func:`kernels.numpy_backend.evaluate` to 1e-12, and the environment reports only that
reference evaluation of the finished episode, never these sums.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from skycache.kernels.numpy_backend import (
    SCALAR,
    Constants,
    constants,
    distances,
    flight_energy,
    harvested_energy,
    radio_energy,
    sink_rate,
    uplink_rate,
)
from skycache.scenario import Scenario

Point = tuple[float, float, float]


@dataclass(frozen=True)
class SlotPhysics:
    """One scenario's per-slot formulas on Python floats, and the constants the safety layer reads."""

    c: Constants
    """The scenario's constants as floats (:func:`~kernels.numpy_backend.constants`): what the formulas read."""
    Ws: Point
    dt: float
    alpha: float
    Pb: float
    flight_scale: float  # flight_energy_scale s of (29d)
    harvest: float  # E_h of a slot with tau = 0 at 1 m from Ws, mu dt w0 P_WPT [J m^alpha], eq. (7)

    @classmethod
    def of(cls, sc: Scenario) -> SlotPhysics:
        """The formulas and constants of ``sc``."""
        c = constants(sc)
        return cls(
            c=c,
            Ws=c.Ws,
            dt=c.dt,
            alpha=c.alpha,
            Pb=c.Pb,
            flight_scale=c.flight_energy_scale,
            harvest=harvested_energy(c, 0.0, 1.0),
        )

    def flight_energy(self, D: float) -> float:
        """Flight energy [J] of a step of ``D`` [m], eq. (9) (unscaled; cancellation-free induced term)."""
        return flight_energy(self.c, D, SCALAR)

    def channel(self, q: Point, Pu: float, Ps: float) -> tuple[float, float, float]:
        """At the slot end point ``q``: ``(Rd, Ru, h)``, the rates (22), (21) [bit/s] and the harvest
        ``h`` [J] of a slot with ``tau = 0`` (eq. 7, linear in tau: ``E_h = (1 - tau) h``)."""
        c = self.c
        dsu, ddu = distances(c, q, SCALAR)
        return (
            sink_rate(c, Ps, Pu, dsu, ddu, SCALAR),
            uplink_rate(c, Ps, dsu, SCALAR),
            harvested_energy(c, 0.0, dsu),
        )

    def totals(
        self, q_prev: Point, q: Point, tau: float, Pu: float, Rd: float, Ru: float, h: float
    ) -> tuple[float, float, float]:
        """``(tau dt Rd, tau dt Ru, E_h - s E_fly - E_tx)`` of a slot whose :meth:`channel` is ``Rd, Ru, h``."""
        t_dt = tau * self.dt
        E_fly = self.flight_energy(math.dist(q, q_prev))
        return (
            t_dt * Rd,
            t_dt * Ru,
            h * (1.0 - tau) - self.flight_scale * E_fly - radio_energy(self.c, tau, Pu),
        )

    def slot(self, q_prev: Point, q: Point, tau: float, Pu: float, Ps: float) -> tuple[float, float, float]:
        """One UAV's slot ending at ``q``: ``(tau dt Rd, tau dt Ru, E_h - s E_fly - E_tx)``.

        Delivered [bit] by (22), uplink [bit] by (21), and the change [J] of the (29d) energy
        margin by (7), (9) and ``E_tx = tau dt (Pb + Pu)``.
        """
        return self.totals(q_prev, q, tau, Pu, *self.channel(q, Pu, Ps))
