r"""The device-batch layout shared by the Warp and Taichi backends, and its host-side conversions.

Rows
----
A *row* is one single-UAV individual: one UAV's waypoints and radio variables. A ``(P, M)``
population becomes ``R = P*M`` rows, row ``r = p*M + m``. Row ``r`` reads parameter row
``row_param[r]`` of the table ``params`` (:mod:`kernels.params`), so one launch may mix scenarios
and UAVs.

Memory layout (structure of arrays, slot-major)
-----------------------------------------------
=====================  ===========  =======  ====================================================
field                  shape        dtype    meaning
=====================  ===========  =======  ====================================================
``x``, ``y``, ``z``    (N+1, R)     float32  waypoint coordinates, element ``[n, r]`` [m]
``tau``, ``Pu``, ``Ps``  (N, R)     float32  DTS ratio [-], UAV and BS power [W] of slot n+1
``params``             (n_par, K)   float32  parameter rows, columns :data:`kernels.params.PARAM_NAMES`
``row_param``          (R,)         int32    parameter row of each row
``fitness``            (R,)         float32  GA fitness [bit] (MODEL.md section 6), maximised
``throughput``         (R,)         float32  F = sum tau dt Rd [bit]
``uplink``             (R,)         float32  sum tau dt Ru [bit]
``margins``            (7, R)       float32  normalised slacks in the order of ``CONSTRAINTS``
``first_violation``    (R,)         int32    1-based first slot violating (29d), -1 if none
=====================  ===========  =======  ====================================================

One thread handles one row and walks its slots serially ((29d) is a running sum). At slot ``n``
thread ``r`` reads ``x[n, r]``: consecutive threads read consecutive addresses, so a GPU warp
loads 32 neighbouring floats in one coalesced transaction per field and slot (24 bytes per
slot-evaluation: x, y, z, tau, Pu, Ps). A row-major ``(R, N)`` layout would make each thread of a
warp touch a different cache line.

``evaluate`` also fills the per-slot fields ``D, Ru, Rd, E_fly, E_tx, E_h`` (N, R) float32 that
:class:`skycache.evaluation.Evaluation` carries; a GA batch does not allocate them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skycache.errors import ShapeError
from skycache.evaluation import CONSTRAINTS, Evaluation
from skycache.kernels.params import K, pack_params, scenario_rows
from skycache.scenario import Scenario

FITNESS_INPUTS = ("params", "row_param", "x", "y", "z", "tau", "Pu", "Ps")
"""Inputs of ``fitness_kernel`` and ``slots_kernel`` in argument order; ``dts_kernel`` reads :data:`DTS_INPUTS`."""
DTS_INPUTS = ("params", "row_param", "x", "y", "z", "Pu", "Ps")
OUTPUT_FIELDS = ("fitness", "throughput", "uplink", "margins", "first_violation")
SLOT_FIELDS = ("D", "Ru", "Rd", "E_fly", "E_tx", "E_h")
"""Per-slot outputs (N, R), allocated only for ``per_slot=True`` batches."""


class Batch:
    """Device buffers of one batch, allocated once by ``new_batch``; each field is an attribute.

    ``R`` rows, ``N`` slots; ``fields`` maps the names above to the backend's arrays (``wp.array`` or
    ``ti.ndarray``), which are also attributes (``batch.fitness``, ``batch.x``, ...).
    """

    def __init__(self, R: int, N: int, fields: dict[str, Any]) -> None:
        self.R, self.N, self.fields = R, N, fields
        for name, arr in fields.items():
            setattr(self, name, arr)

    def __repr__(self) -> str:
        return f"Batch(R={self.R}, N={self.N}, fields={list(self.fields)})"


def field_shapes(R: int, N: int, n_param_rows: int, per_slot: bool) -> dict[str, tuple[tuple[int, ...], str]]:
    """Field name -> (shape, dtype) of a batch of ``R`` rows and ``N`` slots."""
    shapes = {
        "x": ((N + 1, R), "float32"),
        "y": ((N + 1, R), "float32"),
        "z": ((N + 1, R), "float32"),
        "tau": ((N, R), "float32"),
        "Pu": ((N, R), "float32"),
        "Ps": ((N, R), "float32"),
        "params": ((n_param_rows, K), "float32"),
        "row_param": ((R,), "int32"),
        "fitness": ((R,), "float32"),
        "throughput": ((R,), "float32"),
        "uplink": ((R,), "float32"),
        "margins": ((len(CONSTRAINTS), R), "float32"),
        "first_violation": ((R,), "int32"),
    }
    if per_slot:
        shapes.update({name: ((N, R), "float32") for name in SLOT_FIELDS})
    return shapes


def check_batch_spec(params: np.ndarray, row_param: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``new_batch`` arguments; returns ``params`` float32 (n, K) and ``row_param`` int32 (R,)."""
    params = np.asarray(params, dtype=np.float64)
    if params.ndim != 2 or params.shape[1] != K or params.shape[0] < 1:
        raise ShapeError(
            f"params has shape {params.shape}; expected (n_param_rows >= 1, K = {K}) from pack_params"
        )
    if not np.all(np.isfinite(params)):
        raise ShapeError("params holds NaN or inf; build it with kernels.params.pack_params")
    row_param = np.asarray(row_param)
    if row_param.ndim != 1 or row_param.size < 1 or not np.issubdtype(row_param.dtype, np.integer):
        raise ShapeError(
            f"row_param must be a 1-D integer array with R >= 1 entries, got shape {row_param.shape} "
            f"dtype {row_param.dtype}"
        )
    if row_param.min() < 0 or row_param.max() >= params.shape[0]:
        raise ShapeError(
            f"row_param entries must lie in [0, {params.shape[0] - 1}] (rows of params), "
            f"got [{row_param.min()}, {row_param.max()}]"
        )
    if int(N) != N or N < 1:
        raise ShapeError(f"N must be a positive integer, got {N!r}")
    return params.astype(np.float32), row_param.astype(np.int32)


def slot_major(R: int, N: int, q, tau, Pu, Ps) -> dict[str, np.ndarray]:
    """Host arrays ``q (R, N+1, 3)``, ``tau, Pu, Ps (R, N)`` -> contiguous float32 slot-major fields."""
    arrays = {}
    for name, value, shape in (
        ("q", q, (R, N + 1, 3)),
        ("tau", tau, (R, N)),
        ("Pu", Pu, (R, N)),
        ("Ps", Ps, (R, N)),
    ):
        arr = np.asarray(value, dtype=np.float32)
        if arr.shape != shape:
            raise ShapeError(
                f"{name} has shape {arr.shape}; expected {shape} (R rows of the batch, N = {N} slots)"
            )
        if not np.all(np.isfinite(arr)):
            raise ShapeError(
                f"{name} holds NaN or inf (or a value beyond float32 range); every entry must be finite"
            )
        arrays[name] = arr
    q32 = arrays["q"]
    out = {axis: np.ascontiguousarray(q32[:, :, i].T) for i, axis in enumerate("xyz")}
    out.update({name: np.ascontiguousarray(arrays[name].T) for name in ("tau", "Pu", "Ps")})
    return out


def population_rows(sc: Scenario, q: np.ndarray, tau: np.ndarray, Pu: np.ndarray, Ps: np.ndarray):
    """Checked float64 ``(*lead, M, ...)`` arrays -> ``(lead, params, row_param, q_rows, tau, Pu, Ps)``.

    ``q_rows`` is ``(R, N+1, 3)`` and the others ``(R, N)`` with ``R = prod(lead) * M``, row ``p*M + m``.
    """
    M, N = sc.M, sc.N
    lead = q.shape[:-3]
    P = int(np.prod(lead, dtype=np.int64))
    R = P * M
    row_param = np.tile(np.arange(M, dtype=np.int32), P)
    return (
        lead,
        pack_params(scenario_rows(sc)),
        row_param,
        q.reshape(R, N + 1, 3),
        tau.reshape(R, N),
        Pu.reshape(R, N),
        Ps.reshape(R, N),
    )


def assemble_evaluation(
    sc: Scenario, lead: tuple[int, ...], out: dict[str, np.ndarray], tol: float, backend: str, device: str
) -> Evaluation:
    """Build an :class:`Evaluation` with axes ``(*lead, M)`` from host copies of the batch outputs.

    The flags are ``margin >= -tol`` compared in float32, exactly as the kernels decide the fitness.
    """
    shape = (*lead, sc.M)
    neg_tol = np.float32(-tol)
    margins = {k: out["margins"][i].reshape(shape) for i, k in enumerate(CONSTRAINTS)}
    ok = {k: margins[k] >= neg_tol for k in CONSTRAINTS}
    per_slot = {k: np.ascontiguousarray(out[k].T).reshape(*shape, sc.N) for k in SLOT_FIELDS}
    return Evaluation(
        **per_slot,
        throughput=out["throughput"].reshape(shape),
        uplink=out["uplink"].reshape(shape),
        fitness=out["fitness"].reshape(shape),
        feasible=np.logical_and.reduce([ok[k] for k in CONSTRAINTS]),
        constraints=ok,
        margins=margins,
        first_violation_29d=out["first_violation"].reshape(shape),
        tol=tol,
        backend=backend,
        dtype="float32",
        meta={"device": device},
    )
