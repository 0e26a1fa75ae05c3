"""Scenario parameters packed as a numeric table: the kernel-side view of a :class:`Scenario`.

Device kernels (Warp, Taichi) do not see Python objects; they read one row of a float table per
*parameter row*. A parameter row is one UAV of one scenario: the scenario's scalars plus that
UAV's start and end point. Every evaluated individual (a "row" of a device batch) carries the
index of its parameter row, so one launch can mix scenarios (a sweep over P_WPT or c_r) and UAVs.

Columns are named by :data:`PARAM_NAMES`; :data:`COL` maps a name to its column index.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycache.errors import ShapeError
from skycache.evaluation import TOL
from skycache.scenario import Scenario

PARAM_NAMES: tuple[str, ...] = (
    # radio, eqs. (21)-(22), (7)
    "B",
    "theta",
    "alpha",
    "w0",
    "eta",
    "cache_gain",
    "mu",
    "P_WPT",
    "Pb",
    # bounds (29e), (29f), demand (29b)-(29c)
    "Pu_max",
    "Ps_max",
    "P_max",
    "S",
    "c_r",
    "step_max",
    # time and flight energy, eq. (9), (29d)
    "dt",
    "P0",
    "P1",
    "k1",
    "k2",
    "k3",
    "flight_energy_scale",
    "E0",
    "penalty",
    "tol",
    # geometry [m]
    "Ws_x",
    "Ws_y",
    "Ws_z",
    "Wd_x",
    "Wd_y",
    "Wd_z",
    "lo_x",
    "lo_y",
    "lo_z",
    "hi_x",
    "hi_y",
    "hi_z",
    "qI_x",
    "qI_y",
    "qI_z",
    "qF_x",
    "qF_y",
    "qF_z",
)
COL: dict[str, int] = {name: i for i, name in enumerate(PARAM_NAMES)}
K = len(PARAM_NAMES)


def param_row(sc: Scenario, m: int, dtype: str = "float32") -> np.ndarray:
    """The parameter row (K,) float64 of UAV ``m`` of ``sc``; ``tol`` is that of ``dtype``."""
    values = {
        "B": sc.B,
        "theta": sc.theta,
        "alpha": sc.alpha,
        "w0": sc.w0,
        "eta": sc.eta,
        "cache_gain": sc.cache_gain,
        "mu": sc.mu,
        "P_WPT": sc.P_WPT,
        "Pb": sc.Pb,
        "Pu_max": sc.Pu_max,
        "Ps_max": sc.Ps_max,
        "P_max": sc.P_max,
        "S": sc.S,
        "c_r": sc.c_r,
        "step_max": sc.step_max,
        "dt": sc.dt,
        "P0": sc.P0,
        "P1": sc.P1,
        "k1": sc.k1,
        "k2": sc.k2,
        "k3": sc.k3,
        "flight_energy_scale": sc.flight_energy_scale,
        "E0": sc.E0,
        "penalty": sc.penalty,
        "tol": TOL[dtype],
    }
    for prefix, point in (
        ("Ws", sc.Ws),
        ("Wd", sc.Wd),
        ("lo", sc.box_lo),
        ("hi", sc.box_hi),
        ("qI", sc.qI[m]),
        ("qF", sc.qF[m]),
    ):
        values.update({f"{prefix}_{axis}": v for axis, v in zip("xyz", point)})
    return np.array([values[name] for name in PARAM_NAMES], dtype=np.float64)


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
