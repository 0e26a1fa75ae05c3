"""Scenario parameters packed as a numeric table: the kernel-side view of a :class:`Scenario`.

Device kernels (Warp, Taichi) do not see Python objects; they read one row of a float table per
*parameter row*. A parameter row is one UAV of one scenario: the scenario's scalars plus that
UAV's start and end point. Every evaluated individual (a "row" of a device batch) carries the
index of its parameter row, so one launch can mix scenarios (a sweep over P_WPT or c_r) and UAVs.

Columns are named by :data:`PARAM_NAMES`; :data:`COL` maps a name to its column index.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from skycache.errors import ScenarioError, ShapeError
from skycache.evaluation import TOL
from skycache.scenario import Scenario, Vec3

DERIVED: tuple[str, ...] = ("theta", "cache_gain", "P0", "P1", "k1", "k2", "k3", "step_max")
"""Derived constants of :class:`Scenario` (MODEL.md section 3, its properties) that the kernels read."""
SCALARS: tuple[str, ...] = (
    *(f.name for f in dataclasses.fields(Scenario) if f.type in ("float", float)),
    *DERIVED,
    "tol",
)
"""Scalar columns: every float parameter of :class:`Scenario` in declaration order (so a new one is a column
without an edit here), the :data:`DERIVED` constants, and the feasibility tolerance of the batch's dtype."""
POINTS: tuple[str, ...] = (
    *(f.name for f in dataclasses.fields(Scenario) if f.type in ("Vec3", Vec3)),
    "qI",
    "qF",
)
"""3-vector columns (``<name>_x``, ``_y``, ``_z``) [m]: every point of :class:`Scenario`, then the UAV's
start and end point ``qI[m]``, ``qF[m]``."""
PARAM_NAMES: tuple[str, ...] = (*SCALARS, *(f"{name}_{axis}" for name in POINTS for axis in "xyz"))
COL: dict[str, int] = {name: i for i, name in enumerate(PARAM_NAMES)}
K = len(PARAM_NAMES)


def param_row(sc: Scenario, m: int, dtype: str = "float32") -> np.ndarray:
    """The parameter row (K,) float64 of UAV ``m`` of ``sc``; ``tol`` is that of ``dtype``."""
    values = {name: getattr(sc, name) for name in SCALARS[:-1]}
    values["tol"] = TOL[dtype]
    for name in POINTS:
        point = sc.qI[m] if name == "qI" else sc.qF[m] if name == "qF" else getattr(sc, name)
        values.update({f"{name}_{axis}": v for axis, v in zip("xyz", point)})
    return np.array([values[name] for name in PARAM_NAMES], dtype=np.float64)


def struct_fields(names: Sequence[str], scalar: Any, point: Any) -> dict[str, Any]:
    """``{name: type}`` of a parameter struct holding the columns ``names`` (:data:`SCALARS` as ``scalar``,
    :data:`POINTS` as ``point``: the DSL's float32 and vec3 types), as :func:`reader_source` reads them.

    Raises
    ------
    ScenarioError
        a name that is no column of the table.
    """
    unknown = [n for n in names if n not in SCALARS and n not in POINTS]
    if unknown:
        raise ScenarioError(
            f"parameter {unknown[0]!r} is no column of kernels.params (a float or 3-D Scenario parameter, or "
            f"one of DERIVED: {', '.join(DERIVED)})"
        )
    return {name: point if name in POINTS else scalar for name in names}


def reader_source(func: str, struct: str, names: Sequence[str]) -> str:
    """Source of the device function ``func(params, p) -> struct`` that reads the columns ``names`` of parameter
    row ``p`` into the fields of the same names (a point's three columns as one vec3; the struct's other
    fields zero), in the DSL-neutral Python of :mod:`kernels.device_model` (built by :func:`kernels.dsl.generated`)."""
    lines = [
        "@dsl.func",
        f"def {func}(params: dsl.table, p: dsl.i32) -> {struct}:",
        f'    """Parameter row ``p`` as a ``{struct}`` (generated from kernels.params)."""',
        f"    m = {struct}()",
    ]
    for name, kind in struct_fields(names, "scalar", "point").items():
        if kind == "scalar":
            lines.append(f"    m.{name} = params[p, {COL[name]}]")
        else:
            c = COL[f"{name}_x"]
            lines.append(f"    m.{name} = dsl.vec3(params[p, {c}], params[p, {c + 1}], params[p, {c + 2}])")
    lines.append("    return m")
    return "\n".join(lines) + "\n"


def pack_params(rows: Sequence[tuple[Scenario, int]], dtype: str = "float32") -> np.ndarray:
    """Stack parameter rows for ``(scenario, uav_index)`` pairs into an (R_params, K) float64 table.

    All scenarios must share N (one batch has one slot count).
    """
    if not rows:
        raise ShapeError("pack_params needs at least one (scenario, uav) row")
    N = rows[0][0].N
    for sc, m in rows:
        if sc.N != N:
            raise ShapeError(f"every scenario in one batch must have the same N; got {N} and {sc.N}")
        if not 0 <= m < sc.M:
            raise ShapeError(f"UAV index {m} out of range for M = {sc.M}")
    return np.stack([param_row(sc, m, dtype) for sc, m in rows])


def scenario_rows(sc: Scenario) -> list[tuple[Scenario, int]]:
    """``[(sc, 0), ..., (sc, M-1)]``: the parameter rows of every UAV of one scenario."""
    return [(sc, m) for m in range(sc.M)]
