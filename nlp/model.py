"""P1 of one UAV as a CasADi NLP with exact derivatives, built once per slot count N.

Every scenario value enters as a CasADi parameter (:data:`PARAMS`) or as a bound, so the same
built solver is re-solved from many starts and for every scenario and scheme with the same N.
Units inside the NLP are scaled to O(1): powers in mW, energies in mJ, data in Mbit.

Two formulations (:data:`FORMULATIONS`) with the same feasible set and optimum:

- ``banded`` (the default): decision vector ``x = [q (N+1, 3) row by row [Q_UNIT], tau (N), Pu (N)
  [mW], Ps (N) [mW], e (N) [E_UNIT]]`` (:data:`Q_UNIT`, :data:`E_UNIT`) with the battery state ``e_n = e_{n-1} + E_h,n - E_tx,n - s E_fly,n``
  (``e_0 = E0``) and (29d) as the bound ``e_n >= 0``; every energy row touches slot n and the
  state before it only, so the constraint Jacobian and IPOPT's KKT matrix are banded (plus the
  two dense rows (29b), (29c)) and a sparse factorisation costs O(N);
- ``cumulative``: ``x`` without ``e``, (29d) as the N prefix sums ``sum_{i<=n} (s E_fly + E_tx - E_h)
  <= E0``, so energy row n depends on every slot before it (a dense lower-triangular Jacobian,
  O(N^2) non-zeros, whose factorisation fills in). Kept to check the banded one against.

The end points (29g), the flight box, (29e) and (29h) are variable bounds, and a scheme that fixes
the altitude or the powers sets lower = upper bound (IPOPT removes fixed variables).
Constraint vector ``g`` (:data:`G_BLOCKS`), in this order:

- ``speed`` (N): ``D[n]^2 <= (Vmax dt)^2``, (29f);
- ``energy`` (N): banded ``e_n - e_{n-1} - (E_h - E_tx - s E_fly)_n = 0`` (29d with the bound on
  ``e``), cumulative ``sum_{i<=n} (s E_fly + E_tx - E_h) <= E0`` [mJ];
- ``29b`` (1): ``sum tau dt (Rd - Ru) <= c_r S`` [Mbit];
- ``29c`` (1): ``sum tau dt Rd >= S`` [Mbit];
- ``power`` (N): ``Pu + Ps <= P_max``, (29e) [mW].

The formulas are the reference's own functions (:mod:`skycache.kernels.numpy_backend`, MODEL.md
section 4: ``distances``, ``uplink_rate`` (21), ``sink_rate`` (22), ``flight_energy`` (9),
``radio_energy``, ``harvested_energy`` (7)) called on CasADi SX symbols (:data:`CASADI`), with a
scenario object whose attributes are the entries of ``p`` (:func:`parameter_symbols`). The values
are converted at this boundary: the decision vector's units into m, W and J before the formulas,
their results into mJ and Mbit after. The one change is the parasitic term ``k3 D^3/dt^2``,
computed as ``k3 D^2 sqrt(D^2 + eps^2)/dt^2`` with ``eps =`` :data:`HOVER_EPS`: ``D^3`` written
through ``sqrt(D^2)`` has no second derivative at a hover (D = 0); the smooth form is never below
``D^3`` (so a point feasible here is feasible for (29d) of the reference) and exceeds it by at most
``k3 D eps^2 / (2 dt^2)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from skycache.kernels.numpy_backend import (
    CONSTANTS,
    Constants,
    Namespace,
    distances,
    flight_energy,
    harvested_energy,
    radio_energy,
    sink_rate,
    uplink_rate,
)
from skycache.nlp.config import FORMULATIONS
from skycache.scenario import Scenario

HOVER_EPS = 1e-4
"""Smoothing length [m] of the parasitic flight term at a hover (module docstring)."""
MW, MJ, MBIT = 1e3, 1e3, 1e-6
"""Scale factors into the NLP's units: W -> mW, J -> mJ, bit -> Mbit."""
Q_UNIT, E_UNIT = 0.125, 16.0
"""Units of the decision vector's waypoints [m] and battery states [mJ]: ``x`` holds ``q / Q_UNIT`` and
``e / E_UNIT`` (powers of two, so packing and unpacking are exact). IPOPT regularises an indefinite
Hessian by adding a multiple of the identity in ``x``'s units; in these units it damps the waypoint
steps less and IPOPT takes 35-65 % fewer iterations per start at N = 100-400 than in metres and mJ
(docs/nlp.md, "Units of the decision vector")."""
PARAMS = tuple(name if size == 1 else f"{name}_{axis}" for name, size in CONSTANTS for axis in "xyz"[:size])
"""Names of the NLP parameter vector, in order: every number of the scenario the formulas may read
(:data:`kernels.numpy_backend.CONSTANTS`, SI units; a point ``Ws`` as ``Ws_x, Ws_y, Ws_z``)."""
G_BLOCKS = ("speed", "energy", "29b", "29c", "power")
"""Constraint blocks of ``g``, in order (module docstring)."""


@dataclass(frozen=True)
class Layout:
    """Index slices of the decision vector and of the constraint vector for N slots and a formulation."""

    N: int
    form: str = "banded"

    def __post_init__(self) -> None:
        if self.form not in FORMULATIONS:
            raise ValueError(f"NLP formulation {self.form!r}: must be one of {', '.join(FORMULATIONS)}")

    @property
    def n_core(self) -> int:
        """Length of ``[q, tau, Pu, Ps]``, the part of ``x`` shared by both formulations."""
        return 3 * (self.N + 1) + 3 * self.N

    @property
    def n_x(self) -> int:
        """Length of the decision vector."""
        return self.n_core + (self.N if self.form == "banded" else 0)

    @property
    def q(self) -> slice:
        return slice(0, 3 * (self.N + 1))

    @property
    def tau(self) -> slice:
        start = 3 * (self.N + 1)
        return slice(start, start + self.N)

    @property
    def Pu(self) -> slice:
        start = 3 * (self.N + 1) + self.N
        return slice(start, start + self.N)

    @property
    def Ps(self) -> slice:
        start = 3 * (self.N + 1) + 2 * self.N
        return slice(start, start + self.N)

    @property
    def e(self) -> slice:
        """The battery states ``e_1..e_N`` [mJ] (``banded`` only; empty for ``cumulative``)."""
        return slice(self.n_core, self.n_x)

    def g_slices(self) -> dict[str, slice]:
        """Slices of ``g`` by block name (:data:`G_BLOCKS`)."""
        sizes = {"speed": self.N, "energy": self.N, "29b": 1, "29c": 1, "power": self.N}
        out, start = {}, 0
        for name in G_BLOCKS:
            out[name] = slice(start, start + sizes[name])
            start += sizes[name]
        return out

    @property
    def scale(self) -> np.ndarray:
        """Per entry of ``x``, the physical value of one unit: ``Q_UNIT`` for q, ``E_UNIT`` for e, else 1."""
        s = np.ones(self.n_x)
        s[self.q], s[self.e] = Q_UNIT, E_UNIT
        return s

    @property
    def n_g(self) -> int:
        """Length of the constraint vector."""
        return 3 * self.N + 2

    def pack(
        self, q: np.ndarray, tau: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, p: np.ndarray | None = None
    ) -> np.ndarray:
        """One UAV's ``q (N+1, 3)`` [m], ``tau, Pu, Ps (N,)`` ([W]) -> decision vector.

        ``banded`` needs the parameter vector ``p`` (:func:`parameter_values`): the battery states
        are those the point implies (:func:`battery_function`), so the energy rows hold exactly.
        """
        core = np.concatenate([np.ravel(q), tau, np.asarray(Pu) * MW, np.asarray(Ps) * MW])
        if self.form == "banded":
            if p is None:
                raise ValueError("Layout.pack of the banded formulation needs the parameter vector p")
            core = np.concatenate([core, np.asarray(battery_function(self.N)(core, p)).ravel()])
        return core / self.scale

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Decision vector -> ``q (N+1, 3)`` [m], ``tau, Pu, Ps (N,)`` ([W])."""
        x = np.asarray(x, dtype=float).ravel() * self.scale
        return (x[self.q].reshape(self.N + 1, 3), x[self.tau], x[self.Pu] / MW, x[self.Ps] / MW)


def parameter_values(sc: Scenario) -> np.ndarray:
    """The NLP parameter vector (:data:`PARAMS`) of a scenario."""
    return np.concatenate([np.ravel(getattr(sc, name)) for name, _ in CONSTANTS]).astype(float)


def parameter_symbols(p: ca.SX) -> Constants:
    """The scenario object the formulas read in the NLP: each attribute its entry of ``p`` (a point a 1x3 row)."""
    values, start = {}, 0
    for name, size in CONSTANTS:
        values[name] = p[start] if size == 1 else ca.horzcat(*(p[start + k] for k in range(size)))
        start += size
    return Constants(values)


class SquaredDistance:
    """A distance [m] that the NLP holds by its square ``sq`` [m^2]. The formulas raise a distance only
    to the power ``alpha``: ``(d^2)^(alpha/2)`` is one ``pow`` where ``sqrt(d^2)^alpha`` is two (about
    5 % more Hessian work per IPOPT iteration at N = 200), and the power is built once per exponent
    symbol, so (21), (22) and (7) share one ``dsu^alpha`` node."""

    __slots__ = ("_powers", "sq")

    def __init__(self, sq: ca.SX) -> None:
        self.sq = sq
        self._powers: list[tuple[ca.SX, ca.SX]] = []

    def __pow__(self, a: ca.SX) -> ca.SX:
        for exponent, power in self._powers:
            if exponent is a:
                return power
        power = self.sq ** (a / 2)
        self._powers.append((a, power))
        return power


def _log2(x: ca.SX) -> ca.SX:
    """``log2(x)`` as ``log1p(x - 1) / ln 2``: CasADi folds the rates' ``(1 + snr) - 1`` back to ``snr``."""
    return ca.log1p(x - 1.0) / np.log(2.0)


def _dist(points: ca.SX, W: ca.SX) -> SquaredDistance:
    return SquaredDistance(ca.sum2((points - ca.repmat(W, points.size1(), 1)) ** 2))


def _maximum(a: ca.SX | SquaredDistance, b: float) -> ca.SX | SquaredDistance:
    if isinstance(a, SquaredDistance):
        return SquaredDistance(ca.fmax(a.sq, b * b))
    return ca.fmax(a, b)


CASADI = Namespace(log2=_log2, sqrt=ca.sqrt, maximum=_maximum, dist=_dist)
"""CasADi SX symbols (points ``(n, 3)``, values ``(n, 1)``; distances as :class:`SquaredDistance`):
the array namespace of the NLP's formulas."""


def _slot_terms(N: int, core: ca.SX, p: ca.SX) -> dict[str, ca.SX]:
    """Per-slot pieces of P1 at ``core = [q, tau, Pu, Ps]``: ``D2`` (29f) [m^2], ``net`` = E_h - E_tx
    - s E_fly [mJ] (29d), ``Rd``, ``Ru`` = tau dt Rd, tau dt Ru [Mbit] (22), (21), ``power`` [mW] (29e),
    each by the reference's formulas on symbols."""
    lay = Layout(N, "cumulative")
    sc = parameter_symbols(p)
    q = ca.reshape(core[lay.q], 3, N + 1).T  # (N+1, 3) [m]
    tau, Pu, Ps = core[lay.tau], core[lay.Pu] / MW, core[lay.Ps] / MW  # [-], [W], [W]
    dsu, ddu = distances(sc, q[1:, :], CASADI)
    D2 = ca.sum2((q[1:, :] - q[:-1, :]) ** 2)
    E_fly = flight_energy(sc, ca.sqrt(D2 + HOVER_EPS**2), CASADI, D2=D2)  # (9), smooth at a hover
    net = harvested_energy(sc, tau, dsu) - radio_energy(sc, tau, Pu) - sc.flight_energy_scale * E_fly
    return {
        "D2": D2,
        "net": net * MJ,
        "Rd": tau * sc.dt * sink_rate(sc, Ps, Pu, dsu, ddu, CASADI) * MBIT,
        "Ru": tau * sc.dt * uplink_rate(sc, Ps, dsu, CASADI) * MBIT,
        "power": (Pu + Ps) * MW,
        "E0": sc.E0 * MJ,
    }


def _p1_expressions(N: int, form: str = "banded") -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Symbolic ``x, p, f, g`` of P1 for one UAV, N slots and a formulation (module docstring)."""
    lay = Layout(N, form)
    x = ca.SX.sym("x", lay.n_x)
    p = ca.SX.sym("p", len(PARAMS))
    physical = x * ca.DM(lay.scale)  # [q (m), tau, Pu, Ps (mW), e (mJ)]
    t = _slot_terms(N, physical[: lay.n_core], p)
    F, U = ca.sum1(t["Rd"]), ca.sum1(t["Ru"])
    if form == "banded":
        e = physical[lay.e]
        energy = e - ca.vertcat(t["E0"], e[:-1]) - t["net"]  # (29d): e_n = e_{n-1} + net_n
    else:
        energy = -ca.cumsum(t["net"])
    g = ca.vertcat(t["D2"], energy, F - U, F, t["power"])
    return x, p, -F, g


@lru_cache(maxsize=16)
def battery_function(N: int) -> ca.Function:
    """``(core, p) -> e (N)`` [mJ]: the battery states ``e_n = E0 + sum_{i<=n} (E_h - E_tx - s E_fly)`` of a point."""
    core = ca.SX.sym("core", Layout(N).n_core)
    p = ca.SX.sym("p", len(PARAMS))
    t = _slot_terms(N, core, p)
    return ca.Function("battery", [core, p], [t["E0"] + ca.cumsum(t["net"])], ["core", "p"], ["e"])


@lru_cache(maxsize=16)
def p1_function(N: int, form: str = "banded") -> ca.Function:
    """``(x, p) -> (f, g)`` of P1 for N slots as a plain CasADi function (to check the formulation)."""
    x, p, f, g = _p1_expressions(N, form)
    return ca.Function("p1_fg", [x, p], [f, g], ["x", "p"], ["f", "g"])


@lru_cache(maxsize=16)
def build_solver(
    N: int, max_iter: int, tol: float, print_level: int, form: str = "banded", mu_init: float = 1e-3
) -> ca.Function:
    """IPOPT solver of P1 for N slots (cached: built once per N, option set and formulation in a process).

    Exact first and second derivatives by CasADi's algorithmic differentiation; the returned
    :class:`casadi.Function` takes ``x0, p, lbx, ubx, lbg, ubg`` (see :func:`bounds`). IPOPT keeps
    the variable bounds exact (``bound_relax_factor = 0``), so its answer needs no projection beyond
    rounding; the monotone barrier update was measured about twice as fast here as the adaptive one.
    The barrier starts at ``mu_init`` (IPOPT's default 0.1 moves an informed start towards the
    analytic centre and loses it: docs/nlp.md, "The barrier's start").
    """
    x, p, f, g = _p1_expressions(N, form)
    opts = {
        "print_time": False,
        "error_on_fail": False,
        "ipopt": {
            "max_iter": int(max_iter),
            "tol": float(tol),
            "constr_viol_tol": float(tol),
            "acceptable_tol": 1e3 * float(tol),
            "print_level": int(print_level),
            "sb": "yes",
            "bound_relax_factor": 0.0,
            "mu_init": float(mu_init),
        },
    }
    return ca.nlpsol("p1_uav", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)


def bounds(
    sc: Scenario,
    altitude: float | None,
    Pu_fixed: float | None,
    Ps_fixed: float | None,
    margin: float,
    form: str = "banded",
) -> dict[str, np.ndarray]:
    """``lbx, ubx, lbg, ubg`` of one-UAV scenario ``sc`` under a scheme's fixed altitude/powers.

    ``margin`` (relative, >= 0) tightens (29b), (29c), (29d) and (29f) so that IPOPT's small
    constraint violations stay inside the reference's feasibility tolerance (MODEL.md section 5).
    """
    N = sc.N
    lay = Layout(N, form)
    lo_q = np.tile(np.asarray(sc.box_lo, dtype=float), (N + 1, 1))
    hi_q = np.tile(np.asarray(sc.box_hi, dtype=float), (N + 1, 1))
    if altitude is not None:
        lo_q[:, 2] = hi_q[:, 2] = altitude
    lo_q[0] = hi_q[0] = sc.qI_array[0]
    lo_q[-1] = hi_q[-1] = sc.qF_array[0]
    lbx, ubx = np.empty(lay.n_x), np.empty(lay.n_x)
    lbx[lay.q], ubx[lay.q] = lo_q.ravel(), hi_q.ravel()
    lbx[lay.tau], ubx[lay.tau] = 0.0, 1.0
    for sl, fixed, top in ((lay.Pu, Pu_fixed, sc.Pu_max), (lay.Ps, Ps_fixed, sc.Ps_max)):
        lbx[sl], ubx[sl] = (0.0, top * MW) if fixed is None else (fixed * MW, fixed * MW)
    energy_margin = margin * max(1.0, sc.E0) * MJ
    lbx[lay.e], ubx[lay.e] = energy_margin, np.inf  # (29d): e_n >= 0, tightened
    G = lay.g_slices()
    lbg, ubg = np.full(lay.n_g, -np.inf), np.full(lay.n_g, np.inf)
    ubg[G["speed"]] = (sc.step_max * (1.0 - margin)) ** 2
    if form == "banded":
        lbg[G["energy"]] = ubg[G["energy"]] = 0.0
    else:
        ubg[G["energy"]] = sc.E0 * MJ - energy_margin
    ubg[G["29b"]] = sc.c_r * sc.S * MBIT * (1.0 - margin) - margin
    lbg[G["29c"]] = sc.S * MBIT * (1.0 + margin) + margin
    ubg[G["power"]] = sc.P_max * MW * (1.0 - margin)
    return {"lbx": lbx / lay.scale, "ubx": ubx / lay.scale, "lbg": lbg, "ubg": ubg}
