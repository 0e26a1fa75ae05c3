r"""An upper bound on P1's optimum (a certificate): the Lagrangian relaxation of (29b).

Derivation, per UAV (MODEL.md section 5). Drop (29c) (a lower bound on F), the energy causality
(29d), the speed limit (29f), the end points (29g) and the coupling ``Pu + Ps <= P_max`` of (29e):
a relaxation, so its optimum bounds P1's from above. What is left is

    max  sum_n tau_n dt Rd_n   s.t.  sum_n tau_n dt (Rd_n - Ru_n) <= c_r S,
         q_n in the flight box, 0 <= Pu_n <= Pu_max, 0 <= Ps_n <= Ps_max, 0 <= tau_n <= 1.

For a multiplier ``lambda >= 0`` weak duality gives, for every point of the relaxation,

    F <= L = lambda c_r S + sum_n tau_n dt [(1 - lambda) Rd_n + lambda Ru_n]
      <= g(lambda) = lambda c_r S + dt sum_n max_{q, Pu, Ps} max(0, (1 - lambda) Rd + lambda Ru).

Without speed and end points the slots are decoupled and identical, so the sum is
``N dt max_q phi(q)``. For ``0 <= lambda <= 1`` both weights are >= 0 and Rd (22), Ru (21) grow
with Pu and Ps, so the inner max takes full powers and ``tau = 1`` (the ``max(0, .)`` is then
inactive); restricting lambda to [0, 1] keeps every g(lambda) a valid bound. The bound is
``min_{lambda in [0,1]} g(lambda)``; g is convex (a supremum of affine functions of lambda), found
by golden-section search, and every evaluated g is a valid bound, so the smallest one is reported.

The inner max over the box is certified, not sampled: with full powers,
``phi(q) = Phi(dsu(q), ddu(q))`` and Phi is non-increasing in both distances (each rate is
``B log2(1 + c / d^alpha ...)`` with positive coefficients; the distance floor keeps it monotone).
So on any axis-aligned cell C, ``phi <= Phi(dist(Ws, C), dist(Wd, C))`` exactly, where
``dist(W, C) = ||clip(W, C) - W||`` (no Lipschitz constant, no grid). A branch and bound
(:func:`max_rate_mix`) evaluates phi at two points of each cell (its centre, and its point nearest
the line through Ws and Wd, where both distances are smallest for that position along the line),
discards cells whose upper bound is within ``rtol`` of the best value found, and halves the others
across the axis whose extent loosens their upper bound most. The max it reports is the largest
upper bound of a discarded cell: above the true max, and within ``rtol`` of a value attained.

Tolerance: the reference admits a point that breaks (29b), (29h) or the box by about 1e-9
(relative, MODEL.md section 5); :data:`ADMITTED_SLACK` multiplies the bound to cover such points
and the float64 rounding of the search.

Optional tightening (``reach=True``): keep the reachability that (29f) and (29g) imply per slot,
``||q_n - qI|| <= n Vmax dt`` and ``||q_n - qF|| <= (N - n) Vmax dt``. For the slots whose
reachable region is not the whole box (the first and last few), the inner max over the region is
bounded by ``min(box max, (1 - lambda) max Rd + lambda max Ru)``, the two maxima over the region
computed once by the same branch and bound (cell distances also bounded below by the distance to
each ball). g is then no longer convex in lambda, but each value is still a valid bound and the
smallest one evaluated is reported. The per-UAV bounds then differ (they depend on qI, qF).

Schemes fixing the altitude or the powers (2d-2uav) are bounded with those values: a flat box at
z = H and the fixed Pu, Ps in place of the maxima (still monotone, so the same argument holds).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skycache.errors import ConfigError
from skycache.kernels.jit_cache import kernel_cache_root
from skycache.kernels.numpy_backend import DIST_FLOOR, sink_rate, uplink_rate
from skycache.scenario import Scenario
from skycache.schemes import Scheme

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
LAMBDA_TOL = 1e-7
"""Golden-section search stops when the lambda bracket is this narrow."""
MAX_CELLS = 400_000
"""Cells a branch-and-bound round may hold; past it the search stops with its (valid, looser) bound."""
REACH_CELLS = 50_000
"""The cell cap of the reachable-region searches (``reach=True``): their curved regions converge slowly."""
ADMITTED_SLACK = 1.0 + 1e-8
"""Factor on the reported bound covering the reference's feasibility tolerance (module docstring)."""
REACH_SLACK = 1.0 + 1e-9
"""Reachability radii are widened by this factor, matching the reference's speed tolerance (MODEL.md section 5)."""


def rate_mix(sc: Scenario, lam: float, dsu: np.ndarray, ddu: np.ndarray, Pu: float, Ps: float) -> np.ndarray:
    """``(1 - lam) Rd + lam Ru`` [bit/s] at distances ``dsu, ddu`` [m] (floored as the reference), eqs. (21)-(22):
    the reference's own :func:`~skycache.kernels.numpy_backend.sink_rate` and
    :func:`~skycache.kernels.numpy_backend.uplink_rate`, so a model change reaches the bound too."""
    dsu, ddu = np.maximum(dsu, DIST_FLOOR), np.maximum(ddu, DIST_FLOOR)
    return (1.0 - lam) * sink_rate(sc, Ps, Pu, dsu, ddu) + lam * uplink_rate(sc, Ps, dsu)


def _cell_distance(W: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from point ``W`` to each axis-aligned cell ``[lo, hi]`` ((K, 3) arrays)."""
    return np.linalg.norm(np.clip(W, lo, hi) - W, axis=-1)


def max_rate_mix(
    sc: Scenario,
    lam: float,
    lo: np.ndarray,
    hi: np.ndarray,
    Pu: float,
    Ps: float,
    balls: Sequence[tuple[np.ndarray, float]] = (),
    seed_point: np.ndarray | None = None,
    rtol: float = 1e-7,
    max_cells: int = MAX_CELLS,
) -> tuple[float, float, np.ndarray | None]:
    """Certified ``(upper, lower, argmax)`` of ``max rate_mix`` over the box ``[lo, hi]`` cut by ``balls``.

    ``lower`` is the value at ``argmax``, a point of the region (``seed_point``, if given, must lie
    in it); ``upper >=`` the true max (module docstring) and ``upper <= lower + rtol |lower|``
    unless the cell cap ``max_cells`` was hit. A cell's upper bound uses lower bounds on the
    distances from Ws and Wd to the cell cut by the balls (to the cell, and to each ball). Its
    candidate points are its centre and its point nearest the line through Ws and Wd at the centre's
    position along it (where, for a given position along the line, both distances are smallest),
    pulled into the balls; it is split in half across the axis whose extent costs its upper bound the most.
    """
    Ws, Wd = np.asarray(sc.Ws, dtype=float), np.asarray(sc.Wd, dtype=float)
    axis_dir = Wd - Ws
    axis_dir = axis_dir / max(np.linalg.norm(axis_dir), DIST_FLOOR)

    def value(p: np.ndarray) -> np.ndarray:
        return rate_mix(sc, lam, np.linalg.norm(p - Ws, axis=-1), np.linalg.norm(p - Wd, axis=-1), Pu, Ps)

    def region_distance(W: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray) -> np.ndarray:
        """A lower bound on the distance from W to cell ∩ balls: to the cell, and to each ball."""
        d = _cell_distance(W, c_lo, c_hi)
        for c, r in balls:
            d = np.maximum(d, np.linalg.norm(W - c) - r)
        return d

    def cell_upper(c_lo: np.ndarray, c_hi: np.ndarray) -> np.ndarray:
        return rate_mix(sc, lam, region_distance(Ws, c_lo, c_hi), region_distance(Wd, c_lo, c_hi), Pu, Ps)

    def into_region(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate points pulled radially into each ball in turn (and back into the box; the
        balls' centres lie in the box, so that keeps them in the ball); which ones end inside all."""
        for c, r in balls:
            d = np.linalg.norm(p - c, axis=-1, keepdims=True)
            p = np.clip(np.where(d > r, c + (p - c) * (r / np.maximum(d, DIST_FLOOR)), p), lo, hi)
        ok = np.ones(len(p), dtype=bool)
        for c, r in balls:
            ok &= np.linalg.norm(p - c, axis=-1) <= r
        return p, ok

    cells_lo, cells_hi = np.asarray(lo, dtype=float)[None], np.asarray(hi, dtype=float)[None]
    best, best_at = -np.inf, None
    if seed_point is not None:
        best_at = np.asarray(seed_point, dtype=float)
        best = float(value(best_at[None])[0])
    settled = -np.inf  # largest upper bound of cells no longer split
    while len(cells_lo):
        keep = np.ones(len(cells_lo), dtype=bool)
        for c, r in balls:
            keep &= _cell_distance(c, cells_lo, cells_hi) <= r
        cells_lo, cells_hi = cells_lo[keep], cells_hi[keep]
        upper = cell_upper(cells_lo, cells_hi)
        mid = 0.5 * (cells_lo + cells_hi)
        near = np.clip(Ws + ((mid - Ws) @ axis_dir)[:, None] * axis_dir, cells_lo, cells_hi)
        for cand in (mid, near):
            cand, ok = into_region(cand)
            if ok.any():
                vals = value(cand[ok])
                k = int(np.argmax(vals))
                if vals[k] > best:
                    best, best_at = float(vals[k]), cand[ok][k].copy()
        fine = upper <= best + rtol * abs(best)
        if fine.any():
            settled = max(settled, float(upper[fine].max()))
        cells_lo, cells_hi, upper, near = cells_lo[~fine], cells_hi[~fine], upper[~fine], near[~fine]
        if 2 * len(cells_lo) > max_cells:
            return max(settled, float(upper.max()), best), best, best_at
        gain = np.empty_like(cells_lo)
        for i in range(3):  # upper bound with axis i collapsed onto `near`
            c_lo, c_hi = cells_lo.copy(), cells_hi.copy()
            c_lo[:, i] = c_hi[:, i] = near[:, i]
            gain[:, i] = upper - cell_upper(c_lo, c_hi)
        extent = cells_hi - cells_lo
        gain[extent <= 0] = -np.inf
        axis = np.where(np.max(gain, axis=1) > 0, np.argmax(gain, axis=1), np.argmax(extent, axis=1))
        rows = np.arange(len(cells_lo))
        cut = 0.5 * (cells_lo[rows, axis] + cells_hi[rows, axis])
        left_hi, right_lo = cells_hi.copy(), cells_lo.copy()
        left_hi[rows, axis] = cut
        right_lo[rows, axis] = cut
        cells_lo, cells_hi = np.concatenate([cells_lo, right_lo]), np.concatenate([left_hi, cells_hi])
    return max(settled, best), best, best_at


def _powers_and_box(sc: Scenario, altitude: float | None, Pu: float | None, Ps: float | None):
    lo, hi = np.asarray(sc.box_lo, dtype=float), np.asarray(sc.box_hi, dtype=float)
    if altitude is not None:
        lo, hi = lo.copy(), hi.copy()
        lo[2] = hi[2] = altitude
    return lo, hi, (sc.Pu_max if Pu is None else Pu), (sc.Ps_max if Ps is None else Ps)


def reach_balls(sc: Scenario, m: int, n: int, altitude: float | None) -> list[tuple[np.ndarray, float]]:
    """The balls slot n's end point must lie in under (29f)+(29g): around qI (radius n Vmax dt) and qF."""
    qI, qF = sc.qI_array[m].copy(), sc.qF_array[m].copy()
    if altitude is not None:
        qI[2] = qF[2] = altitude
    return [(qI, n * sc.step_max * REACH_SLACK), (qF, (sc.N - n) * sc.step_max * REACH_SLACK)]


def reach_rates(
    sc: Scenario,
    m: int,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    rtol: float = 1e-6,
) -> dict[int, tuple[float, float]]:
    """``{n: (max Rd, max Ru)}`` [bit/s] over slot n's reachable region, for the slots whose region
    is not the whole box (certified upper bounds; independent of lambda, so computed once)."""
    lo, hi, Pu_v, Ps_v = _powers_and_box(sc, altitude, Pu, Ps)
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    out = {}
    for n in range(1, sc.N + 1):
        balls = reach_balls(sc, m, n, altitude)
        if all(np.linalg.norm(corners - c, axis=1).max() <= r for c, r in balls):
            continue
        seed = balls[0][0] + n / sc.N * (balls[1][0] - balls[0][0])  # on the straight path
        out[n] = tuple(
            max_rate_mix(sc, lam, lo, hi, Pu_v, Ps_v, balls, seed, rtol, REACH_CELLS)[0] for lam in (0.0, 1.0)
        )
    return out


def dual_function(
    sc: Scenario,
    lam: float,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    rtol: float = 1e-7,
    reach: dict[int, tuple[float, float]] | None = None,
) -> float:
    """``g(lambda)`` [bit] (module docstring), with the inner max certified from above.

    ``reach`` (from :func:`reach_rates`) tightens the listed slots to
    ``min(box max, (1 - lambda) max Rd + lambda max Ru)`` over their reachable region.
    """
    lo, hi, Pu_v, Ps_v = _powers_and_box(sc, altitude, Pu, Ps)
    box_upper = max_rate_mix(sc, lam, lo, hi, Pu_v, Ps_v, rtol=rtol)[0]
    slots = sc.N * box_upper
    for Rd_max, Ru_max in (reach or {}).values():
        slots -= box_upper - min(box_upper, (1.0 - lam) * Rd_max + lam * Ru_max)
    return lam * sc.c_r * sc.S + sc.dt * slots


def uav_bound(
    sc: Scenario,
    m: int = 0,
    reach: bool = False,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    rtol: float = 1e-7,
    lambda_tol: float = LAMBDA_TOL,
) -> dict:
    """The relaxation bound of UAV ``m``: ``{"bound": min g [bit], "lambda": its multiplier, "g0", "g1"}``.

    Golden-section search of g over [0, 1] until the bracket is ``lambda_tol`` wide; the smallest g
    evaluated is returned (each is a valid bound).
    """
    tight = reach_rates(sc, m, altitude, Pu, Ps) if reach else None

    def g(lam: float) -> float:
        return dual_function(sc, lam, altitude, Pu, Ps, rtol, tight)

    a, b = 0.0, 1.0
    evaluated = {0.0: g(0.0), 1.0: g(1.0)}
    x1, x2 = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    f1, f2 = g(x1), g(x2)
    evaluated.update({x1: f1, x2: f2})
    while b - a > lambda_tol:
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - GOLDEN * (b - a)
            f1 = evaluated[x1] = g(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + GOLDEN * (b - a)
            f2 = evaluated[x2] = g(x2)
    lam = min(evaluated, key=evaluated.get)
    return {
        "bound": evaluated[lam] * ADMITTED_SLACK,
        "lambda": lam,
        "g0": evaluated[0.0],
        "g1": evaluated[1.0],
    }


def uav_bounds(
    sc: Scenario,
    reach: bool = False,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    rtol: float = 1e-7,
    lambda_tol: float = LAMBDA_TOL,
) -> np.ndarray:
    """Per-UAV relaxation bounds [bit], shape (M,). Without ``reach`` they are equal (end points are dropped)."""
    if not reach:
        return np.full(sc.M, uav_bound(sc, 0, False, altitude, Pu, Ps, rtol, lambda_tol)["bound"])
    return np.array(
        [uav_bound(sc, m, True, altitude, Pu, Ps, rtol, lambda_tol)["bound"] for m in range(sc.M)]
    )


def relaxation_bound(scenario: Scenario, reach: bool = False, rtol: float = 1e-7) -> float:
    """Upper bound [bit] on P1's total throughput over all UAVs (module docstring)."""
    return float(uav_bounds(scenario, reach, rtol=rtol).sum())


FALLBACK_RTOL = 1e-5
"""``rtol`` of the box bound :func:`scheme_bound` takes the minimum with in ``method="dp"`` (a looser
search is still a bound; the DP bound lies 1-3 % below it, so its last digits do not matter)."""
FALLBACK_LAMBDA_TOL = 1e-3
"""Golden-section bracket of that box bound."""

METHODS = ("dp", "box")
"""``dp``: :mod:`skycache.kernels.bound_dp` (speed, end points and flight energy kept; the default);
``box``: this module's relaxation (every slot at the box's best point, or ``reach``)."""


CACHE_DIR = "bounds"
"""Sub-directory of the kernel cache (:func:`skycache.kernels.jit_cache.kernel_cache_root`) holding computed bounds."""
CODE_MODULES = (
    "skycache.kernels.bound",
    "skycache.kernels.bound_dp",
    "skycache.scenario",
    "skycache.evaluation",
)
"""Modules whose source text is part of a cached bound's key (any edit recomputes it)."""


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 of the sources the bound is computed by (:data:`CODE_MODULES`): part of the cache key."""
    digest = hashlib.sha256()
    for name in CODE_MODULES:
        digest.update(
            name.encode() + b"\0" + Path(importlib.import_module(name).__file__).read_bytes() + b"\0"
        )
    return digest.hexdigest()


def bound_cache_key(scheme: Scheme, reach: bool, rtol: float, method: str, dp_options: dict | None) -> str:
    """The hex SHA-256 of (scenario, scheme, bound options, :func:`code_version`): a cached bound's name."""
    payload = {
        "scenario": scheme.scenario.to_dict(),
        "scheme": [scheme.name, scheme.altitude, scheme.Pu, scheme.Ps],
        "options": {"reach": reach, "rtol": rtol, "method": method, "dp": dp_options or {}},
        "code": code_version(),
    }
    text = json.dumps(
        payload, sort_keys=True, default=lambda v: v.tolist() if hasattr(v, "tolist") else repr(v)
    )
    return hashlib.sha256(text.encode()).hexdigest()


def cache_path(key: str) -> Path:
    """Where the bound with cache key ``key`` is stored: ``<kernel cache>/bounds/<key>.json``."""
    return kernel_cache_root() / CACHE_DIR / f"{key}.json"


def load_cached(key: str, M: int) -> np.ndarray | None:
    """The cached per-UAV bounds [bit] of ``key``, or None when absent, unreadable or damaged (a file
    that is not the JSON :func:`store_cached` writes, names another key, or holds other than M
    finite positive numbers is ignored: the bound is computed again and the file replaced)."""
    try:
        record = json.loads(cache_path(key).read_text())
        values = np.array(record["uav_bound_bit"], dtype=float)
        ok = (
            record["key"] == key and values.shape == (M,) and bool(np.all(np.isfinite(values) & (values > 0)))
        )
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return values if ok else None


def store_cached(key: str, values: np.ndarray) -> bool:
    """Write ``values`` under ``key`` atomically (a temporary file in the same folder, then renamed
    over the target: a reader sees the old file or the new one, never a part). Returns False,
    writing nothing, where the cache folder cannot be created or written (the bound is still valid)."""
    path = cache_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{key[:16]}-", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump({"key": key, "uav_bound_bit": [float(v) for v in values]}, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        return False
    return True


def scheme_bound(
    scheme: Scheme,
    reach: bool = False,
    rtol: float = 1e-7,
    method: str = "dp",
    dp_options: dict | None = None,
    cache: bool = True,
) -> np.ndarray:
    """Per-UAV bounds [bit] (M,) of a scheme's scenario with its fixed altitude and powers.

    ``method="dp"`` (default) returns, per UAV, the smaller of :func:`skycache.kernels.bound_dp.uav_bound_dp`
    and this module's plain bound (both are upper bounds, so their minimum is one); UAVs with the same
    start and end points share one computation. ``reach`` applies to ``method="box"`` only;
    ``dp_options`` are passed to ``uav_bound_dp`` (``rounds``, ``max_cells``, ...). With ``cache``
    the result is kept on disk under :func:`bound_cache_key` (:func:`cache_path`) and read back
    on the next call with the same scenario, scheme, options and code (:func:`load_cached`).
    """
    if method not in METHODS:
        raise ConfigError(f"bound method {method!r} is unknown; available: {', '.join(METHODS)}")
    if cache:
        key = bound_cache_key(scheme, reach, rtol, method, dp_options)
        cached = load_cached(key, scheme.scenario.M)
        if cached is None:
            cached = scheme_bound(scheme, reach, rtol, method, dp_options, cache=False)
            store_cached(key, cached)
        return cached
    if method == "box":
        return uav_bounds(scheme.scenario, reach, scheme.altitude, scheme.Pu, scheme.Ps, rtol)
    box = uav_bounds(
        scheme.scenario, False, scheme.altitude, scheme.Pu, scheme.Ps, FALLBACK_RTOL, FALLBACK_LAMBDA_TOL
    )
    from skycache.kernels.bound_dp import uav_bound_dp

    sc, done = scheme.scenario, {}
    out = np.empty(sc.M)
    for m in range(sc.M):
        key = (tuple(sc.qI[m]), tuple(sc.qF[m]))
        if key not in done:
            done[key] = uav_bound_dp(sc, m, scheme.altitude, scheme.Pu, scheme.Ps, **(dp_options or {}))[
                "bound"
            ]
        out[m] = min(done[key], box[m])
    return out
