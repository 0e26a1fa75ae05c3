"""Host-side tables the Warp and Taichi engines upload once: decoding constants, stream seeds, and the
parameter table they evaluate with (float32 tolerance plus guard bands).

The GA pushes points against (29f), (29d), (29b) and (29c). A float32 kernel accepts a margin down to
``-tol max(1, |h|)`` (MODEL.md section 5), which the float64 reference may reject, so the engines evaluate
with ``tol = GA_TOL32`` and those constraints moved inward by guard bands larger than that tolerance plus
float32 rounding (:func:`guard_bands`): every point they call feasible is feasible for the reference, at a
cost of about ``GUARD`` (relative) of the objective.
"""

from __future__ import annotations

import numpy as np

from skycache.ga.batch import GABatch
from skycache.kernels.numpy_backend import DIST_FLOOR, harvested_energy, uplink_rate
from skycache.kernels.params import COL, pack_params
from skycache.scenario import Scenario

GA_TOL32 = 1e-6
"""Feasibility tolerance of the float32 engines (above float32 rounding of the margins, ~1e-7)."""
GUARD = 4 * GA_TOL32
"""Guard band, relative to a bound of each constraint's right-hand side."""


def closest_bs_distance(sc: Scenario) -> float:
    """Smallest possible UAV-BS distance dsu [m]: from Ws to the nearest point of the flight box."""
    nearest = np.clip(np.asarray(sc.Ws), sc.box_lo, sc.box_hi)
    return max(float(np.linalg.norm(nearest - np.asarray(sc.Ws))), DIST_FLOOR)


def guard_bands(sc: Scenario) -> dict[str, float]:
    """Guard bands: GUARD times a bound of each right-hand side the GA can push a point against.

    ``step`` [m] on (29f) ``Vmax dt``; ``energy`` [J] on (29d), bound ``|E0| + N E_h(tau = 0, dsu_min)``
    eq. (7); ``data`` [bit] on (29b), bound ``c_r S + N dt Ru(Ps_max, dsu_min)`` eq. (21); ``demand``
    [bit] on (29c), bound ``S``. The box, the end points and the power/tau bounds need none: the
    decoding meets them exactly.
    """
    d = np.array(closest_bs_distance(sc))
    energy = abs(sc.E0) + sc.N * float(harvested_energy(sc, np.array(0.0), d))
    data = sc.c_r * sc.S + sc.N * sc.dt * float(uplink_rate(sc, np.array(sc.Ps_max), d))
    return {
        "step": GUARD * sc.step_max,
        "energy": GUARD * max(1.0, energy),
        "data": GUARD * max(1.0, data),
        "demand": GUARD * max(1.0, sc.S),
    }


def device_params(batch: GABatch) -> np.ndarray:
    """``pack_params`` of the batch's (scenario, UAV) rows with GA_TOL32 and every guard band applied:
    ``step_max - step``, ``E0 - energy``, ``S + demand`` in (29c) and ``c_r S - data`` in (29b)."""
    params = pack_params(list(batch.param_entries), dtype="float32")
    for row, (sc, _) in enumerate(batch.param_entries):
        g = guard_bands(sc)
        S = sc.S + g["demand"]
        params[row, COL["tol"]] = GA_TOL32
        params[row, COL["step_max"]] = sc.step_max - g["step"]
        params[row, COL["E0"]] = sc.E0 - g["energy"]
        params[row, COL["S"]] = S
        params[row, COL["c_r"]] = (sc.c_r * sc.S - g["data"]) / S
    return params


# columns of the per-population decoding table (see decode_table)
T_LO, T_SPAN, T_QI, T_QF = 0, 3, 6, 9
T_PUMAX, T_PSMAX, T_PMAX, T_PUFIX, T_PSFIX, T_FIXED = 12, 13, 14, 15, 16, 17


def decode_table(batch: GABatch) -> np.ndarray:
    """``(B, 18)`` float32: box lo, span, qI, qF, Pu_max, Ps_max, P_max, fixed Pu, Ps, flag."""
    b = batch.bounds
    fixed = np.isfinite(b.Pu_fixed)
    return np.column_stack(
        [
            b.lo,
            b.span,
            b.qI,
            b.qF,
            b.Pu_max,
            b.Ps_max,
            b.P_max,
            np.where(fixed, b.Pu_fixed, 0.0),
            np.where(fixed, b.Ps_fixed, 0.0),
            fixed.astype(float),
        ]
    ).astype(np.float32)


def population_seeds(batch: GABatch) -> np.ndarray:
    """``(B,)`` int32 seed of each population's device stream, a hash of ``(seed, uav)`` only."""
    h = (
        batch.seed.astype(np.uint64) * np.uint64(0x9E3779B1)
        + batch.uav.astype(np.uint64) * np.uint64(0x85EBCA77)
        + np.uint64(0x165667B1)
    ) & np.uint64(0x7FFFFFFF)
    return h.astype(np.int32)
