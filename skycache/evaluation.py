"""What every backend returns: :class:`Evaluation`, plus the input checks all backends share.

Constraint names (MODEL.md section 5/6): ``speed`` (29f), ``endpoints`` (29g), ``box``,
``bounds`` (29e, 29h), ``energy`` (29d, cumulative), ``29b``, ``29c``.

Margins are normalised slacks: a constraint ``g <= h`` has margin ``(h - g) / max(1, |h|)``
(the worst element for a vector constraint), so it holds exactly when ``margin >= -tol``
(``tol = 1e-9`` in float64, ``1e-5`` in float32; MODEL.md section 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycache.arguments import require
from skycache.errors import ParameterValueError, ShapeError
from skycache.scenario import Scenario

CONSTRAINTS = ("speed", "endpoints", "box", "bounds", "energy", "29b", "29c")
"""Names of the constraint checks, in the order they are reported."""
GA_HARD = ("speed", "endpoints", "box", "bounds", "energy", "29b")
"""Constraints whose failure makes the GA fitness 0 (MODEL.md section 6)."""

TOL = {"float64": 1e-9, "float32": 1e-5}
"""Feasibility tolerance by floating-point precision (MODEL.md section 5)."""


@dataclass(frozen=True)
class Evaluation:
    """The model evaluated for a batch of solutions; leading axes ``(P, M)`` (``P`` may be absent).

    Per slot ``(P, M, N)``: ``Ru``, ``Rd`` [bit/s], ``E_fly`` (unscaled, eq. 9), ``E_tx``, ``E_h`` [J],
    ``D`` step lengths [m]. Per UAV ``(P, M)``: ``throughput`` = F = sum tau dt Rd [bit] (maximised),
    ``uplink`` = sum tau dt Ru [bit], ``fitness`` [bit] (section 6), ``feasible`` (every constraint),
    ``constraints`` name -> bool, ``margins`` name -> float, ``first_violation_29d`` (1-based slot of
    the first (29d) violation, -1 if none).
    """

    Ru: np.ndarray
    Rd: np.ndarray
    E_fly: np.ndarray
    E_tx: np.ndarray
    E_h: np.ndarray
    D: np.ndarray
    throughput: np.ndarray
    uplink: np.ndarray
    fitness: np.ndarray
    feasible: np.ndarray
    constraints: dict[str, np.ndarray]
    margins: dict[str, np.ndarray]
    first_violation_29d: np.ndarray
    tol: float
    backend: str = "numpy"
    dtype: str = "float64"
    meta: dict = field(default_factory=dict)

    @property
    def total_throughput(self) -> np.ndarray:
        """Throughput summed over the UAVs [bit], shape ``(P,)`` or scalar."""
        return self.throughput.sum(axis=-1)

    def summary(self) -> dict:
        """Per-UAV throughput [Mbit], every constraint with its margin, and the total (JSON-ready)."""
        return {
            "backend": self.backend,
            "dtype": self.dtype,
            "throughput_mbit": (self.throughput / 1e6).tolist(),
            "total_throughput_mbit": float(np.sum(self.throughput) / 1e6),
            "fitness_mbit": (self.fitness / 1e6).tolist(),
            "feasible": self.feasible.tolist(),
            "constraints": {
                k: {"ok": self.constraints[k].tolist(), "margin": self.margins[k].tolist()}
                for k in CONSTRAINTS
            },
            "first_violation_29d": self.first_violation_29d.tolist(),
        }


def check_inputs(sc: Scenario, q, tau, Pu, Ps) -> tuple[np.ndarray, ...]:
    """Validate shapes against the scenario and finiteness; returns float64 arrays.

    ``q`` must be ``(*P, M, N+1, 3)`` and ``tau, Pu, Ps`` ``(*P, M, N)`` with the same leading ``P``
    (any number of leading axes, including none).
    """
    M, N = require(sc, Scenario, "scenario").M, sc.N
    arrays = {}
    for name, value in (("q", q), ("tau", tau), ("Pu", Pu), ("Ps", Ps)):
        try:
            arrays[name] = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError(f"{name} must be a numeric array, got {type(value).__name__}") from None
    qa = arrays["q"]
    if qa.ndim < 3 or qa.shape[-3:] != (M, N + 1, 3):
        raise ShapeError(
            f"q has shape {qa.shape}; expected (..., M, N+1, 3) = (..., {M}, {N + 1}, 3) for M={M}, "
            f"T={sc.T} s, dt={sc.dt} s"
        )
    lead = qa.shape[:-3]
    for name in ("tau", "Pu", "Ps"):
        if arrays[name].shape != (*lead, M, N):
            raise ShapeError(
                f"{name} has shape {arrays[name].shape}; expected {(*lead, M, N)} (leading axes of q, then "
                f"(M, N) = ({M}, {N}) for T={sc.T} s, dt={sc.dt} s)"
            )
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0].tolist()
            raise ShapeError(f"{name} holds NaN or inf (first at index {bad}); every entry must be finite")
    if qa.size == 0:
        raise ShapeError(f"q has shape {qa.shape}: an empty leading axis leaves nothing to evaluate")
    for name in ("Pu", "Ps"):
        low = arrays[name] < -NEGATIVE_POWER_TOL
        if np.any(low):
            at = tuple(int(i) for i in np.argwhere(low)[0])
            raise ParameterValueError(
                f"{name}{list(at)} = {arrays[name][at]:g} W is negative; powers must be >= 0 (29e; the "
                "rates (21), (22) are undefined below 0)"
            )
    return arrays["q"], arrays["tau"], arrays["Pu"], arrays["Ps"]


NEGATIVE_POWER_TOL = 1e-6
"""[W] How far below 0 a power may lie (an interior-point solver's bound relaxation) before the
model refuses it: well below that, ``log2(1 + SNR)`` of (21), (22) is NaN."""


def check_bounds(bounds: Any, name: str = "bounds") -> tuple[float, float]:
    """``bounds`` as ``(low, high)`` with ``0 <= low <= high <= 1`` (the safeguard of Theorem 1's tau)."""
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ParameterValueError(f"{name} must be two numbers (low, high), got {bounds!r}") from None
    if not (0.0 <= low <= high <= 1.0):
        raise ParameterValueError(f"{name} must satisfy 0 <= low <= high <= 1, got {tuple(bounds)!r}")
    return low, high


def relaxed(g: np.ndarray, h: np.ndarray | float) -> np.ndarray:
    """Normalised slack ``(h - g) / max(1, |h|)`` of ``g <= h`` (MODEL.md section 5)."""
    return (h - g) / np.maximum(1.0, np.abs(h))
