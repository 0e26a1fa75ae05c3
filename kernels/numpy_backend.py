"""The float64 numpy reference backend — the truth every other backend is checked against.

One function per formula of MODEL.md section 4, composed by :func:`evaluate` (sections 5-6)
and :func:`dts_closed_form` (section 7). Every function broadcasts over any leading axes
(population ``P``, UAV ``M``), so a whole population is one vectorised call.

The per-slot formulas are written once for every array type that has the operations of a
:class:`Namespace`: numpy arrays (:data:`NUMPY`, the default), Python floats (:data:`SCALAR`: the
DRL environment's per-slot physics, ``drl/slot.py``) and CasADi symbols (``nlp.model.CASADI``: the
NLP's symbolic model). They read the scenario only by attribute, so they take a :class:`Scenario`
or any object with the same attributes: :func:`constants` (the scenario's numbers as plain floats)
or the NLP's object of CasADi parameter symbols (:data:`CONSTANTS` names them). The Warp and
Taichi backends mirror these functions name for name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from skycache.errors import BackendUnavailableError
from skycache.evaluation import CONSTRAINTS, GA_HARD, TOL, Evaluation, check_bounds, check_inputs, relaxed
from skycache.scenario import Scenario
from skycache.solution import Solution

DIST_FLOOR = 1e-3
"""Distances below this [m] are raised to it, so a waypoint on top of Ws or Wd gives a large
finite rate instead of 0/0 (such a point is outside every physical flight box)."""


# ---------------------------------------------------------------------- array types and scenario constants
@dataclass(frozen=True)
class Namespace:
    """The operations beyond ``+ - * / **`` that the per-slot formulas use, for one array type."""

    log2: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]
    maximum: Callable[[Any, Any], Any]
    """Elementwise larger of two values."""
    dist: Callable[[Any, Any], Any]
    """``dist(points, W)``: Euclidean distances [m] from points ``(..., 3)`` to one point ``W`` (a 3-tuple)."""


def _numpy_dist(points: np.ndarray, W: Any) -> np.ndarray:
    return np.linalg.norm(points - np.asarray(W), axis=-1)


NUMPY = Namespace(log2=np.log2, sqrt=np.sqrt, maximum=np.maximum, dist=_numpy_dist)
"""numpy arrays (float64, broadcasting over leading axes): the reference."""
SCALAR = Namespace(log2=math.log2, sqrt=math.sqrt, maximum=max, dist=math.dist)
"""Python floats and 3-tuples (``math``): one slot of one UAV, without numpy's per-call overhead."""


def _constant_names() -> tuple[tuple[str, int], ...]:
    """``(name, size)`` of every number of a :class:`Scenario` a formula may read: the float parameters
    (size 1), the 3-D points (size 3) and the float derived constants of MODEL.md section 3 (size 1)."""
    fields = [(f.name, {"float": 1, "Vec3": 3}.get(str(f.type), 0)) for f in dataclasses.fields(Scenario)]
    derived = [
        (name, 1)
        for name, attr in vars(Scenario).items()
        if isinstance(attr, property) and attr.fget.__annotations__.get("return") == "float"
    ]
    return tuple((name, size) for name, size in fields + derived if size)


CONSTANTS = _constant_names()
"""``(name, size)`` of the scenario attributes the per-slot formulas may read (:func:`constants`), in
the order of the Scenario's fields, then its derived constants: the NLP's parameter vector."""


class Constants:
    """An object with the attributes named in :data:`CONSTANTS`, which the per-slot formulas take
    in place of a :class:`Scenario`: its numbers as floats (:func:`constants`), or symbols."""

    __slots__ = tuple(name for name, _ in CONSTANTS)

    def __init__(self, values: Mapping[str, Any]) -> None:
        for name in self.__slots__:
            setattr(self, name, values[name])


def constants(sc: Scenario) -> Constants:
    """The numbers of ``sc`` named in :data:`CONSTANTS`, read once as Python floats (3-tuples for points).

    The per-slot formulas take it in place of the scenario where they run per slot: a derived
    constant such as ``theta`` is a property of the scenario, computed at every read.
    """
    return Constants({name: getattr(sc, name) for name, _ in CONSTANTS})


# ---------------------------------------------------------------------- section 4, per slot
def distances(sc: Scenario | Constants, q_end: Any, xp: Namespace = NUMPY) -> tuple[Any, Any]:
    """``dsu = ||q - Ws||`` and ``ddu = ||q - Wd||`` [m] at slot end points ``q_end (..., 3)``, floored at :data:`DIST_FLOOR`."""
    dsu = xp.maximum(xp.dist(q_end, sc.Ws), DIST_FLOOR)
    ddu = xp.maximum(xp.dist(q_end, sc.Wd), DIST_FLOOR)
    return dsu, ddu


def uplink_rate(sc: Scenario | Constants, Ps: Any, dsu: Any, xp: Namespace = NUMPY) -> Any:
    """BS -> UAV rate ``Ru = B log2(1 + theta Ps / dsu^alpha)`` [bit/s], eq. (21) (Lemma 1)."""
    return sc.B * xp.log2(1.0 + sc.theta * Ps / dsu**sc.alpha)


def sink_rate(sc: Scenario | Constants, Ps: Any, Pu: Any, dsu: Any, ddu: Any, xp: Namespace = NUMPY) -> Any:
    """UAV -> sink rate ``Rd = B log2(1 + theta (eta w0 Ps + g Pu dsu^a) / (dsu^a ddu^a))`` [bit/s], eq. (22).

    ``g`` is the scenario's ``cache_gain`` (MODEL.md section 9).
    """
    ddu_a = ddu**sc.alpha
    snr = sc.theta * (sc.eta * sc.w0 * Ps / (dsu**sc.alpha * ddu_a) + sc.cache_gain * Pu / ddu_a)
    return sc.B * xp.log2(1.0 + snr)


def flight_energy(sc: Scenario | Constants, D: Any, xp: Namespace = NUMPY, D2: Any = None) -> Any:
    """Rotary-wing flight energy of a slot with step ``D`` [m], eq. (9) [J] (unscaled).

    ``P0 (dt + k1 D^2/dt) + P1 sqrt(sqrt(dt^4 + k2^2 D^4) - k2 D^2) + k3 D^3/dt^2``; the induced
    term is computed as ``dt^2 / sqrt(sqrt(dt^4 + k2^2 D^4) + k2 D^2)``, the same value without
    cancellation. ``D2`` is ``D^2`` (default ``D * D``), and ``D^3`` is ``D2 * D``: the NLP passes
    its squared step as ``D2`` and ``D = sqrt(D2 + eps^2)``, which gives the parasitic term a second
    derivative at a hover (``nlp.model.HOVER_EPS``).
    """
    dt = sc.dt
    dt2 = dt * dt
    if D2 is None:
        D2 = D * D
    k2D2 = sc.k2 * D2
    induced = dt2 / xp.sqrt(xp.sqrt(dt**4 + k2D2**2) + k2D2)
    return sc.P0 * (dt + sc.k1 * D2 / dt) + sc.P1 * induced + sc.k3 * D2 * D / dt2


def radio_energy(sc: Scenario | Constants, tau: Any, Pu: Any) -> Any:
    """Energy spent transmitting, ``E_tx = tau dt (Pb + Pu)`` [J]."""
    return tau * sc.dt * (sc.Pb + Pu)


def harvested_energy(sc: Scenario | Constants, tau: Any, dsu: Any) -> Any:
    """Energy harvested, ``E_h = mu (1 - tau) dt w0 P_WPT / dsu^alpha`` [J], eq. (7)."""
    return sc.mu * (1.0 - tau) * sc.dt * sc.w0 * sc.P_WPT / dsu**sc.alpha


def step_lengths(q: np.ndarray) -> np.ndarray:
    """``D[n] = ||q[n] - q[n-1]||`` [m], shape ``(..., N)`` from ``q (..., N+1, 3)``."""
    return np.linalg.norm(np.diff(q, axis=-2), axis=-1)


# ---------------------------------------------------------------------- sections 5-6
def evaluate(sc: Scenario, q, tau, Pu, Ps) -> Evaluation:
    """Evaluate P1 (objective, every constraint, GA fitness) for a batch of solutions.

    Parameters
    ----------
    sc : Scenario
    q : array (..., M, N+1, 3)       waypoints [m]
    tau, Pu, Ps : array (..., M, N)  DTS ratio [-], UAV and BS power [W]

    Returns
    -------
    Evaluation with leading axes ``(..., M)``; see :class:`skycache.evaluation.Evaluation`.
    """
    q, tau, Pu, Ps = check_inputs(sc, q, tau, Pu, Ps)
    tol = TOL["float64"]
    dsu, ddu = distances(sc, q[..., 1:, :])
    D = step_lengths(q)
    Ru = uplink_rate(sc, Ps, dsu)
    Rd = sink_rate(sc, Ps, Pu, dsu, ddu)
    E_fly = flight_energy(sc, D)
    E_tx = radio_energy(sc, tau, Pu)
    E_h = harvested_energy(sc, tau, dsu)
    F = np.sum(tau * sc.dt * Rd, axis=-1)
    uplink = np.sum(tau * sc.dt * Ru, axis=-1)

    margins = {
        "speed": relaxed(D, sc.step_max).min(axis=-1),
        "endpoints": 0.0
        - np.maximum(
            np.linalg.norm(q[..., 0, :] - sc.qI_array, axis=-1),
            np.linalg.norm(q[..., -1, :] - sc.qF_array, axis=-1),
        ),
        "box": np.minimum(relaxed(q, np.asarray(sc.box_hi)), relaxed(-q, -np.asarray(sc.box_lo))).min(
            axis=(-2, -1)
        ),
        "bounds": np.minimum.reduce(
            [
                relaxed(tau, 1.0),
                relaxed(-tau, 0.0),
                relaxed(Pu, sc.Pu_max),
                relaxed(-Pu, 0.0),
                relaxed(Ps, sc.Ps_max),
                relaxed(-Ps, 0.0),
                relaxed(Pu + Ps, sc.P_max),
            ]
        ).min(axis=-1),
        "29b": relaxed(F, uplink + sc.c_r * sc.S),
        "29c": relaxed(sc.S, F),
    }
    energy_slack = relaxed(
        np.cumsum(sc.flight_energy_scale * E_fly + E_tx, axis=-1), sc.E0 + np.cumsum(E_h, axis=-1)
    )
    margins["energy"] = energy_slack.min(axis=-1)
    violated = energy_slack < -tol
    first = np.where(violated.any(axis=-1), violated.argmax(axis=-1) + 1, -1)

    ok = {k: margins[k] >= -tol for k in CONSTRAINTS}
    hard = np.logical_and.reduce([ok[k] for k in GA_HARD])
    fitness = np.where(hard, np.where(ok["29c"], F, sc.penalty * F), 0.0)
    feasible = hard & ok["29c"]
    return Evaluation(
        Ru=Ru,
        Rd=Rd,
        E_fly=E_fly,
        E_tx=E_tx,
        E_h=E_h,
        D=D,
        throughput=F,
        uplink=uplink,
        fitness=fitness,
        feasible=feasible,
        constraints={k: ok[k] for k in CONSTRAINTS},
        margins={k: margins[k] for k in CONSTRAINTS},
        first_violation_29d=first,
        tol=tol,
    )


# ---------------------------------------------------------------------- section 7
def evaluate_solution(sc: Scenario, sol: Solution) -> Evaluation:
    """The reference evaluation of one solution (shape ``(M,)``): what every solver stores in its result."""
    return evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)


def dts_closed_form(sc: Scenario, q, Pu, Ps, bounds: tuple[float, float] = (0.1, 0.9)) -> np.ndarray:
    """Per-slot DTS ratio by Theorem 1 with the authors' safeguard (MODEL.md section 7).

    ``tau = c_r S / (N dt (Rd - Ru))`` where ``Rd > Ru``, else
    ``tau = (X1 - s E_fly) / (X1 + dt (Pb + Pu))`` with ``X1 = mu dt w0 P_WPT / dsu^alpha`` and
    ``s = flight_energy_scale``. A value ``>= 1`` becomes ``bounds[1]``, one ``<= 0`` becomes
    ``bounds[0]``; values inside (0, 1) are kept.

    Parameters
    ----------
    q : array (..., M, N+1, 3) [m];  Pu, Ps : array (..., M, N) [W]
    bounds : (low, high) replacement values for the safeguard

    Returns
    -------
    tau : array (..., M, N)
    """
    q, _, Pu, Ps = check_inputs(sc, q, np.zeros(np.shape(Pu)), Pu, Ps)
    bounds = check_bounds(bounds)
    dsu, ddu = distances(sc, q[..., 1:, :])
    Ru = uplink_rate(sc, Ps, dsu)
    Rd = sink_rate(sc, Ps, Pu, dsu, ddu)
    X1 = sc.mu * sc.dt * sc.w0 * sc.P_WPT / dsu**sc.alpha
    E_fly = sc.flight_energy_scale * flight_energy(sc, step_lengths(q))
    gap = Rd - Ru
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(
            gap > 0,
            sc.c_r * sc.S / (sc.N * sc.dt * np.where(gap > 0, gap, 1.0)),
            (X1 - E_fly) / (X1 + sc.dt * (sc.Pb + Pu)),
        )
    return safeguard(tau, bounds)


def safeguard(tau: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Replace ``tau >= 1`` by ``bounds[1]`` and ``tau <= 0`` by ``bounds[0]`` (MODEL.md section 7)."""
    return np.where(tau >= 1.0, bounds[1], np.where(tau <= 0.0, bounds[0], tau))


class NumpyBackend:
    """The reference backend object returned by ``get_backend("numpy")`` (float64, host memory); it meets
    :class:`kernels.protocol.Backend` with the module functions :func:`evaluate` and :func:`dts_closed_form`."""

    name = "numpy"
    dtype = "float64"
    evaluate = staticmethod(evaluate)
    dts_closed_form = staticmethod(dts_closed_form)

    def __init__(self, device: str = "cpu") -> None:
        if device != "cpu":
            raise BackendUnavailableError(
                f"backend 'numpy' runs on the CPU only (device 'cpu'), got device "
                f"{device!r}; use --backend warp or taichi for cuda"
            )
        self.device = device

    def __repr__(self) -> str:
        return f"NumpyBackend(device={self.device!r}, dtype={self.dtype!r})"
