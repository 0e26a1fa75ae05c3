r"""Parameter values of the BCD subproblems from the current iterate of one UAV (numpy only).

Every function maps the current point ``q (N+1, 3)`` [m], ``tau, Pu, Ps (N,)`` to the values of the
``cp.Parameter`` objects of :mod:`bcd.subproblems` (same names). The Taylor expansions are those
of Lemmas 2-4 as used in docs/bcd.md:

- path-loss slacks ``a >= dsu^alpha``, ``b >= ddu^alpha``; the sink rate
  ``Rd = B/ln2 g(a, b)``, ``g(a, b) = ln(1 + c1/(a b) + c2/b)`` with ``c1 = theta eta w0 Ps``,
  ``c2 = theta cache_gain Pu`` is jointly convex in (a, b) (Lemma 2), so its tangent at
  (a0, b0) is a global lower bound; the uplink ``Ru = B/ln2 ln(1 + c3/a)``, ``c3 = theta Ps``, likewise (Lemma 3);
- ``dsu^alpha`` is convex in q: its tangent ``ta`` is a lower bound, used where Rd must be bounded above
  ((29b)): ``Rd <= B/ln2 [ln(1+x0) + (x - x0)/(1+x0)]`` (ln is concave) with ``x <= c1/(ta tb) + c2/tb``;
- ``1/a`` is convex: its tangent ``2/a0 - a/a0^2`` bounds the harvested energy (7) below ((29d));
- the induced-power term ``y`` of (9) with ``dt^4 / y^2 <= y^2 + 2 k2 D^2`` and the right side
  linearised at (y0, q0) (rotary-wing upper bound of E_fly);
- power step (Lemma 4): ``Rd = B/ln2 ln(1 + kP Ps + kU Pu)``, tangent (upper bound) in (29b).

Objective and rate constraints are in Mbit, powers of the power subproblem in mW, energies in J.
"""

from __future__ import annotations

import math

import numpy as np

from skycache.kernels.numpy_backend import (
    distances,
    flight_energy,
    harvested_energy,
    sink_rate,
    step_lengths,
    uplink_rate,
)
from skycache.scenario import Scenario

MBIT = 1e-6
"""bit -> Mbit factor of every rate expression in the subproblems."""
MW = 1e3
"""W -> mW factor of the power variables."""


def rate_weight(sc: Scenario, tau: np.ndarray) -> np.ndarray:
    """``tau dt B / ln 2`` in Mbit per nat, the weight of each slot's rate in F (29a)."""
    return tau * sc.dt * sc.B / math.log(2.0) * MBIT


def induced_term(sc: Scenario, D: np.ndarray) -> np.ndarray:
    """``y = sqrt(sqrt(dt^4 + k2^2 D^4) - k2 D^2)`` [s], the induced-power factor of eq. (9)."""
    D2 = D * D
    return sc.dt**2 / np.sqrt(np.sqrt(sc.dt**4 + (sc.k2 * D2) ** 2) + sc.k2 * D2)


def path_loss_tangent(sc: Scenario, q_end: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent of ``||q - W||^alpha`` at ``q_end (N, 3)``: returns (const (N,), grad (N, 3)).

    ``||q - W||^alpha >= const + grad . q`` for every q (convexity), equality at ``q_end``.
    """
    diff = q_end - W
    d = np.linalg.norm(diff, axis=1)
    grad = sc.alpha * d[:, None] ** (sc.alpha - 2.0) * diff
    return d**sc.alpha - np.sum(grad * q_end, axis=1), grad


def trajectory_values(
    sc: Scenario, q: np.ndarray, tau: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, S_req: float
) -> dict[str, np.ndarray | float]:
    """Parameter values of the trajectory subproblem P1.2^q at the current point (Lemmas 2, 3).

    ``S_req`` [bit] is the right side used for (29c) (see :mod:`bcd.solver`).
    """
    Ws, Wd = np.asarray(sc.Ws), np.asarray(sc.Wd)
    dsu, ddu = distances(sc, q[1:])
    a0, b0 = dsu**sc.alpha, ddu**sc.alpha
    c1 = sc.theta * sc.eta * sc.w0 * Ps
    c2 = sc.theta * sc.cache_gain * Pu
    c3 = sc.theta * Ps
    w = rate_weight(sc, tau)
    # Lemma 2: g(a, b) = ln(phi) - ln a - ln b, phi = a b + c2 a + c1
    phi = a0 * b0 + c2 * a0 + c1
    g0 = np.log(phi / (a0 * b0))
    ga = -c1 / (a0 * phi)
    gb = -(c2 * a0 + c1) / (b0 * phi)
    # Lemma 3: ln(1 + c3/a), tangent in a
    r0 = np.log1p(c3 / a0)
    ra = -c3 / (a0 * (a0 + c3))
    ta_const, ta_grad = path_loss_tangent(sc, q[1:], Ws)
    tb_const, tb_grad = path_loss_tangent(sc, q[1:], Wd)
    # (29b): ln(1+x) <= ln(1+x0) + (x - x0)/(1+x0), x = c1/(a b) + c2/b <= c1 u + c2 v
    x0 = c1 / (a0 * b0) + c2 / b0
    dq0 = np.diff(q, axis=0)
    y0 = induced_term(sc, step_lengths(q))
    h = sc.mu * (1.0 - tau) * sc.dt * sc.w0 * sc.P_WPT
    return {
        "obj_const": float(np.sum(w * (g0 - ga * a0 - gb * b0))),
        "obj_a": w * ga * a0,
        "obj_b": w * gb * b0,
        "a0": a0,
        "b0": b0,
        "ru_const": float(np.sum(w * (r0 - ra * a0))),
        "ru_a": w * ra * a0,
        "rd_const": float(np.sum(w * (np.log1p(x0) - x0 / (1.0 + x0)))),
        "rd_u": w * c1 / ((1.0 + x0) * a0 * b0),
        "rd_v": w * c2 / ((1.0 + x0) * b0),
        "ta_const": ta_const / a0,
        "ta_grad": ta_grad / a0[:, None],
        "tb_const": tb_const / b0,
        "tb_grad": tb_grad / b0[:, None],
        "y0": y0,
        "dq0": dq0,
        "y_const": -(y0**2) - 2.0 * sc.k2 * np.sum(dq0**2, axis=1),
        "e_tx": tau * sc.dt * (sc.Pb + Pu),
        "h1": 2.0 * h / a0,
        "h2": h / a0,
        "S_req": S_req * MBIT,
        "cS": sc.c_r * sc.S * MBIT,
        "qI": q[0],
        "qF": q[-1],
    }


def power_gains(sc: Scenario, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SNR per mW: ``kP`` (Ps in Rd), ``kU`` (Pu in Rd), ``kS`` (Ps in Ru), each (N,), eqs. (21)-(22)."""
    dsu, ddu = distances(sc, q[1:])
    kP = sc.theta * sc.eta * sc.w0 / (dsu**sc.alpha * ddu**sc.alpha) / MW
    kU = sc.theta * sc.cache_gain / ddu**sc.alpha / MW
    kS = sc.theta / dsu**sc.alpha / MW
    return kP, kU, kS


def power_values(
    sc: Scenario, q: np.ndarray, tau: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, S_req: float
) -> dict[str, np.ndarray | float]:
    """Parameter values of the power subproblem P1.1^P at the current powers (Lemma 4)."""
    kP, kU, kS = power_gains(sc, q)
    w = rate_weight(sc, tau)
    z0 = kP * Ps * MW + kU * Pu * MW
    dsu, _ = distances(sc, q[1:])
    E_h = harvested_energy(sc, tau, dsu)
    E_fly = sc.flight_energy_scale * flight_energy(sc, step_lengths(q))
    tx = tau * sc.dt / MW  # J per mW of Pu
    gain = E_h - E_fly - tau * sc.dt * sc.Pb  # per-slot energy left for Pu [J]
    return {
        "w": w,
        "kP": kP,
        "kU": kU,
        "kS": kS,
        # tangent of ln(1+z) at z0 (upper bound, (29b))
        "tan_const": float(np.sum(w * (np.log1p(z0) - z0 / (1.0 + z0)))),
        "tan_P": w * kP / (1.0 + z0),
        "tan_U": w * kU / (1.0 + z0),
        # minoriser ln(1+z) >= ln(1+z0) + z0/(1+z0) - z0^2/((1+z0) z)  (paper surrogate)
        "min_const": float(np.sum(w * (np.log1p(z0) + z0 / (1.0 + z0)))),
        "min_w": w * z0**2 / (1.0 + z0),
        "tx": tx,
        "gain": gain,
        "S_req": S_req * MBIT,
        "cS": sc.c_r * sc.S * MBIT,
    }


def lp_values(
    sc: Scenario, q: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, S_req: float
) -> dict[str, np.ndarray | float]:
    """Parameter values of the DTS linear program P1^tau for fixed q and powers."""
    dsu, ddu = distances(sc, q[1:])
    Rd = sink_rate(sc, Ps, Pu, dsu, ddu)
    Ru = uplink_rate(sc, Ps, dsu)
    h = sc.mu * sc.dt * sc.w0 * sc.P_WPT / dsu**sc.alpha
    return {
        "Rd_dt": sc.dt * Rd * MBIT,
        "Ru_dt": sc.dt * Ru * MBIT,
        "tx_cost": sc.dt * (sc.Pb + Pu),
        "h_gain": h,
        "E_fly": sc.flight_energy_scale * flight_energy(sc, step_lengths(q)),
        "S_req": S_req * MBIT,
        "cS": sc.c_r * sc.S * MBIT,
    }
