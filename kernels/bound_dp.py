r"""A tighter upper bound on P1's optimum: speed limit and end points kept by a dynamic programme
over cells of the flight box, (29b) and (29d) dualised.

Derivation, per UAV (MODEL.md section 5; docs/bound.md). Keep the speed limit (29f), the end
points (29g), the box and the bounds (29e), (29h); drop (29c) (a lower bound on F: it removes only
points with F < S, so it cannot change the maximum of F unless P1 is infeasible) and the coupling
``Pu + Ps <= P_max`` of (29e) (a relaxation). Dualise (29b) with ``lambda >= 0`` and the running
sums of (29d) at checkpoints ``n_1 < ... < n_K = N``, ``sum_{n <= n_k} (s E_fly[n] + E_tx[n] -
E_h[n]) <= E0`` (``s`` the scenario's ``flight_energy_scale``; the other n are dropped) with
``nu_k >= 0``; slot n then carries ``nu = sum_{k: n_k >= n} nu_k`` (by default slots 1, 2, 4 and
N: with ``E0 = 0`` causality binds at the start, docs/bound.md). Weak duality: for every feasible
point and every ``lambda, nu_k >= 0`` (written below for K = 1; with more, nu is the slot's),

    F <= F + lambda (c_r S + U - F) + nu (E0 - sum_n (s E_fly + E_tx - E_h))
      =  lambda c_r S + nu E0 + sum_n [ tau_n A_n + (1 - tau_n) H_n - nu s E_fly(D_n) ],
    A_n = dt [ (1 - lambda) Rd_n + lambda Ru_n - nu (Pb + Pu_n) ],   H_n = nu E_h1(dsu_n),

with ``E_h1 = mu dt w0 P_WPT / dsu^alpha`` the harvest of a slot at ``tau = 0``, eq. (7), and
``E_tx = tau dt (Pb + Pu)``. The term in brackets is linear in ``tau``, so it is at most
``max(A_n, H_n)``; with ``lambda <= 1`` both rate weights are >= 0, so the best ``Ps`` is
``Ps_max`` and the best ``Pu`` maximises the concave ``(1 - lambda) Rd(Pu) - nu Pu``:
``1 + a + b Pu* = (1 - lambda) B b / (nu ln 2)`` with ``Rd = B log2(1 + a + b Pu)`` (22),
clipped to ``[0, Pu_max]``. Hence

    F <= g(lambda, nu) = lambda c_r S + nu E0
                         + max over paths sum_n [ phi(q_n) - nu s E_fly(||q_n - q_{n-1}||) ],
    phi(q) = max( max_Pu A(q, Pu), nu E_h1(q) ),

where the max runs over the waypoint sequences with ``q_0 = qI``, ``q_N = qF`` (29g) and steps
``<= Vmax dt`` (29f) inside the box. ``phi`` is a function of ``(dsu, ddu)``, non-increasing in
both (each rate falls with both distances and E_h1 with dsu; a maximum of non-increasing functions
is non-increasing). So on an axis-aligned cell C, ``phi <= phi(dist(Ws, C), dist(Wd, C))``
exactly, as in :mod:`skycache.kernels.bound`. Partition the box into cells; a path of waypoints
visits a path of cells whose consecutive members are at most ``Vmax dt`` apart (the minimum
distance of two boxes is the norm of their per-axis gaps), and a step between cells C' and C has a
length in ``[dmin(C', C), min(dmax(C', C), Vmax dt)]``, over which E_fly (9) is bounded below by
its growing part (``P0`` and ``k3`` terms) at the short end plus its falling induced part at the
long end, piece by piece over a fixed cut of ``[0, Vmax dt]`` (:func:`flight_energy_lower`). So the
path maximum is at most the maximum over cell paths with that transition rule, each slot scoring
its cell's upper bound less ``nu s`` times the step's energy lower bound: a longest-path dynamic
programme over ``N`` slots (:func:`cell_path`); past the first steps the best paths settle (hover
or a short cycle) and the remaining steps are replaced by a certified extrapolation from above
(:func:`_propagate`). Every ``(lambda, nu)`` in ``[0, 1] x [0, inf)`` gives a valid bound; g is
convex in ``(lambda, nu)`` for a fixed partition (a maximum of affine functions), and a
cutting-plane search (Kelley's method, :func:`kelley`) looks for its minimum. Splitting a cell can
only raise its children's distances, narrow their step-length ranges and remove transitions, so
refining the partition never raises g at any multipliers; the cells with the best paths through
them (forward plus backward DP) are split, each across the axis that lowers its children's bound
most, until a round lowers it by less than ``1e-4`` (relative) or the partition is full
(:func:`uav_bound_dp`). The reported bound is the smallest g evaluated.

Tolerance: the reference admits points that break constraints by its float64 tolerance
(``g <= h + tol max(1, |h|)``, ``tol = 1e-9``, MODEL.md section 5). The bound covers them: the box
is widened by ``tol max(1, |bound|)``, the step by ``tol max(1, Vmax dt)``, the end points become
cells of half-width ``tol``, powers may exceed their bounds by ``tol`` W (``Pu < 0`` saves at most
``nu dt tol`` per slot, which is added), ``tau`` lies in ``[-tol, 1 + tol]`` (adds
``tol |A - H|``), and the right-hand sides of (29b) and (29d) grow by ``tol`` times a bound of
their size. :data:`~skycache.kernels.bound.ADMITTED_SLACK` multiplies the result for the float64
rounding of the computation, and the cell-distance test keeps a transition when the computed gap
is within ``1e-12`` (relative) of the step, so rounding can only keep more transitions.

Schemes fixing the altitude or the powers (2d-2uav) are bounded with those values: a flat box at
z = H and the fixed Pu, Ps (no power choice; the same argument holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from skycache.evaluation import TOL
from skycache.kernels.bound import ADMITTED_SLACK
from skycache.kernels.numpy_backend import DIST_FLOOR
from skycache.scenario import Scenario

FTOL = TOL["float64"]
"""The reference's float64 feasibility tolerance (MODEL.md section 5), admitted by the bound."""
ROUND = 1e-12
"""Relative allowance for rounding in the cell-distance (transition) test: keeps more transitions."""
INITIAL_CELL = 0.25
"""Initial cells are at most this share of ``Vmax dt`` wide along each axis."""
MAX_CELLS = 500
"""Cells a partition may hold; past it refinement stops (the bound stays valid, only looser)."""
EXTEND_CELLS = 900
"""... unless the last round still lowered the bound by :data:`EXTEND_RTOL`: then up to this many."""
EXTEND_RTOL = 5e-3
"""A round that lowers the bound by at least this (relative) at :data:`MAX_CELLS` extends the partition."""
BATCH = 32
"""Cells split per refinement: those with the best paths through them."""
ROUND_SPLITS = 6
"""Refinements between two multiplier searches."""
ROUNDS = 6
"""Rounds of refinement and multiplier search at most."""
MIN_WIDTH = 1e-6
"""Cells no wider than this [m] along every axis are not split further."""
STOP_RTOL = 1e-4
"""Refinement stops when a round lowers the bound by less than this (relative)."""
KELLEY_RTOL = 1e-5
"""A multiplier search stops when its cutting-plane model proves g within this (relative) of its minimum."""
STATIONARY = 1e-12
"""The DP's stationary shortcut applies when one step's differences agree to this (relative; :func:`_propagate`)."""
ENERGY_PIECES = 256
"""Pieces of ``[0, Vmax dt]`` the flight-energy lower bound of a step range is taken over (:func:`flight_energy_lower`)."""
PERIODS = 4
"""Cycle lengths the stationary shortcut looks for (:func:`_propagate`)."""
WIDE = 0.2
"""Every other refinement halves the chosen cells wider than this share of ``Vmax dt`` across their
longest axis (compact cells: narrower step ranges; measured tighter at 65 of the 76 ``figures``
points than always splitting where the score falls most; :func:`uav_bound_dp`)."""
ITERATIONS = (40, 20)
"""Evaluations of Kelley's search at most: on the initial grid, and after each round of refinement."""
CHECKPOINTS = (1, 2, 4)
"""Slots whose running sum of (29d) is dualised besides the total (slot N): with ``E0 = 0`` energy
causality binds at the start, where the UAV must harvest before it can spend (docs/bound.md)."""


@dataclass(frozen=True)
class SlotProblem:
    """One UAV's relaxed problem: geometry widened by the tolerance, powers, constants (module docstring)."""

    sc: Scenario
    lo: np.ndarray
    hi: np.ndarray
    qI: np.ndarray
    qF: np.ndarray
    step: float
    Ps: float
    Pu_hi: float
    Pu_fixed: bool
    rhs_29b: float
    rhs_29d: float
    nu_scale: float
    checkpoints: tuple[int, ...] = ()


def _grow(sc: Scenario, x: np.ndarray) -> np.ndarray:
    """The growing part of E_fly (9) at step length x [m]: ``P0 (dt + k1 x^2/dt) + k3 x^3/dt^2``."""
    return sc.P0 * (sc.dt + sc.k1 * x * x / sc.dt) + sc.k3 * x * x * x / (sc.dt * sc.dt)


def _fall(sc: Scenario, y: np.ndarray) -> np.ndarray:
    """The falling (induced) part of E_fly (9): ``P1 dt^2 / sqrt(sqrt(dt^4 + k2^2 y^4) + k2 y^2)``."""
    y2 = y * y
    return sc.P1 * sc.dt * sc.dt / np.sqrt(np.sqrt(sc.dt**4 + (sc.k2 * y2) ** 2) + sc.k2 * y2)


def flight_energy_lower(
    sc: Scenario, a: np.ndarray, b: np.ndarray, pieces: int = ENERGY_PIECES
) -> np.ndarray:
    """A certified lower bound [J] on E_fly(D) (9) (unscaled) over each interval ``D in [a, b]``.

    E_fly = grow + fall with grow rising and fall falling in D (:func:`_grow`, :func:`_fall`), so
    on any piece ``[x, y]``, E_fly >= grow(x) + fall(y). ``[0, Vmax dt]`` is cut into ``pieces``
    pieces (edges ``Vmax dt (i / pieces)^2``: fine where the induced term falls fast); ``[a, b]``
    is covered by its part of the piece holding a, the pieces inside it (their smallest bound by a
    range-minimum table) and its part of the piece holding b; the smallest of these bounds it,
    less a relative 1e-12 for rounding. ``pieces = 1``: ``grow(a) + fall(b)``.
    """
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    edges = sc.step_max * np.linspace(0.0, 1.0, pieces + 1) ** 2
    ka = np.clip(np.searchsorted(edges, a, side="right") - 1, 0, pieces - 1)
    kb = np.clip(np.searchsorted(edges, b, side="left") - 1, 0, pieces - 1)
    single = ka >= kb
    low = np.where(single, _grow(sc, a) + _fall(sc, b), np.inf)
    first = _grow(sc, a) + _fall(sc, edges[np.minimum(ka + 1, pieces)])
    last = _grow(sc, edges[kb]) + _fall(sc, b)
    low = np.where(single, low, np.minimum(first, last))
    table = [_grow(sc, edges[:-1]) + _fall(sc, edges[1:])]  # table[l][k]: min over pieces k..k+2^l-1
    while 2 ** len(table) <= pieces:
        prev, half = table[-1], 2 ** (len(table) - 1)
        table.append(np.minimum(prev, np.concatenate([prev[half:], np.full(half, np.inf)])))
    lo, hi = ka + 1, kb - 1  # the pieces inside [a, b]
    inner = hi >= lo
    if inner.any():
        lo_i, hi_i = lo[inner], hi[inner]
        level = np.floor(np.log2(hi_i - lo_i + 1)).astype(int)
        stack = np.stack(table)
        mins = np.minimum(stack[level, lo_i], stack[level, hi_i - 2**level + 1])
        low[inner] = np.minimum(low[inner], mins)
    return low * (1.0 - 1e-12)


def slot_problem(
    sc: Scenario,
    m: int,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    checkpoints: tuple[int, ...] = CHECKPOINTS,
) -> SlotProblem:
    """The relaxed problem of UAV ``m`` (a scheme's fixed ``altitude``, ``Pu``, ``Ps`` if given), with
    the running sums of (29d) at slots ``checkpoints`` (those below N; the total, slot N, always) dualised."""
    lo, hi = np.asarray(sc.box_lo, dtype=float).copy(), np.asarray(sc.box_hi, dtype=float).copy()
    qI, qF = sc.qI_array[m].copy(), sc.qF_array[m].copy()
    if altitude is not None:
        lo[2] = hi[2] = qI[2] = qF[2] = altitude
    lo -= FTOL * np.maximum(1.0, np.abs(lo))
    hi += FTOL * np.maximum(1.0, np.abs(hi))
    step = sc.step_max + FTOL * max(1.0, sc.step_max)
    Ps_v = sc.Ps_max + FTOL if Ps is None else Ps
    Pu_v = sc.Pu_max + FTOL if Pu is None else Pu
    d_min = max(_box_distance(np.asarray(sc.Ws, float), lo, hi), DIST_FLOOR)
    Ru_top = sc.B * math.log2(1.0 + sc.theta * Ps_v / d_min**sc.alpha)
    Eh_top = sc.mu * sc.dt * sc.w0 * sc.P_WPT / d_min**sc.alpha
    rhs_29b = sc.c_r * sc.S + FTOL * max(1.0, sc.c_r * sc.S + sc.N * sc.dt * Ru_top * (1 + FTOL))
    rhs_29d = sc.E0 + FTOL * max(1.0, abs(sc.E0) + sc.N * Eh_top * (1 + FTOL))
    rate_top = sc.B * math.log2(
        1.0
        + sc.theta * (sc.eta * sc.w0 * Ps_v / d_min**sc.alpha + sc.cache_gain * Pu_v) / DIST_FLOOR**sc.alpha
    )
    nu_scale = max(rate_top, Ru_top) / (sc.Pb + Pu_v)
    slots = sorted({int(n) for n in checkpoints if 1 <= n < sc.N} | {sc.N})
    return SlotProblem(
        sc, lo, hi, qI, qF, step, Ps_v, Pu_v, Pu is not None, rhs_29b, rhs_29d, nu_scale, tuple(slots)
    )


def _box_distance(W: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from the point ``W`` to each box ``[lo, hi]`` (broadcast over leading axes)."""
    return np.linalg.norm(np.clip(W, lo, hi) - W, axis=-1)


def slot_scores(p: SlotProblem, lam: float, nu: float, ds: np.ndarray, dd: np.ndarray):
    """``(phi, d phi/d lambda, d phi/d nu)`` at distances ``ds, dd`` [m] (module docstring).

    ``phi`` is the per-slot bound [bit] (including the tolerance terms); the two derivatives are
    those of the affine piece attaining it (a subgradient, used only to steer the search).
    """
    sc = p.sc
    dt = sc.dt
    ds_a = np.maximum(ds, DIST_FLOOR) ** sc.alpha
    dd_a = np.maximum(dd, DIST_FLOOR) ** sc.alpha
    a = sc.theta * sc.eta * sc.w0 * p.Ps / (ds_a * dd_a)
    b = sc.theta * sc.cache_gain / dd_a
    if p.Pu_fixed or nu <= 0.0:
        Pu = np.full_like(a, p.Pu_hi)
    else:
        Pu = np.clip((1.0 - lam) * sc.B / (nu * math.log(2.0)) - (1.0 + a) / b, 0.0, p.Pu_hi)
    Rd = sc.B * np.log2(1.0 + a + b * Pu)
    Ru = sc.B * np.log2(1.0 + sc.theta * p.Ps / ds_a)
    A = dt * ((1.0 - lam) * Rd + lam * Ru - nu * (sc.Pb + Pu)) + nu * dt * FTOL
    Eh = sc.mu * dt * sc.w0 * sc.P_WPT / ds_a
    H = nu * Eh
    transmit = A >= H
    phi = np.maximum(A, H) + FTOL * np.abs(A - H)
    d_lam = np.where(transmit, dt * (Ru - Rd), 0.0)
    d_nu = np.where(transmit, -dt * (sc.Pb + Pu), Eh)
    return phi, d_lam, d_nu


def _cell_scores(p: SlotProblem, lam: float, nu: float, lo: np.ndarray, hi: np.ndarray):
    Ws, Wd = np.asarray(p.sc.Ws, float), np.asarray(p.sc.Wd, float)
    return slot_scores(p, lam, nu, _box_distance(Ws, lo, hi), _box_distance(Wd, lo, hi))


def _gaps(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Minimum distances between boxes a (K, 3) and b (L, 3): (K, L)."""
    g = np.maximum(0.0, np.maximum(lo_a[:, None, :] - hi_b[None, :, :], lo_b[None, :, :] - hi_a[:, None, :]))
    return np.sqrt(np.sum(g * g, axis=-1))


def _spans(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Maximum distances between boxes a (K, 3) and b (L, 3): (K, L)."""
    g = np.maximum(hi_a[:, None, :] - lo_b[None, :, :], hi_b[None, :, :] - lo_a[:, None, :])
    return np.sqrt(np.sum(g * g, axis=-1))


def _link(p: SlotProblem, lo_a, hi_a, lo_b, hi_b) -> tuple[np.ndarray, np.ndarray]:
    """``(allowed, E_fly lower bound [J])`` of the steps from boxes a to boxes b, (K, L) each:
    allowed when the boxes' minimum distance is within the step (with the rounding allowance),
    energy bounded over the distances the step can take (module docstring)."""
    near = _gaps(lo_a, hi_a, lo_b, hi_b)
    allowed = near <= p.step * (1.0 + ROUND)
    far = np.minimum(_spans(lo_a, hi_a, lo_b, hi_b) * (1.0 + ROUND), p.step)
    return allowed, flight_energy_lower(p.sc, np.minimum(near, far), far)


class Partition:
    """Cells of the (widened) flight box with their transition rule and end-point links.

    ``adj``/``E_fly`` are symmetric (the minimum and maximum distances of two boxes are), so a
    refinement computes only the links of the new cells (:func:`refine`); ``cost`` is ``E_fly``
    with ``+inf`` where a step is not allowed.
    """

    def __init__(
        self,
        p: SlotProblem,
        lo: np.ndarray,
        hi: np.ndarray,
        adj: np.ndarray | None = None,
        E_fly: np.ndarray | None = None,
    ) -> None:
        self.p, self.lo, self.hi = p, lo, hi
        if adj is None:
            adj, E_fly = _link(p, lo, hi, lo, hi)  # [c', c]: the step from c' to c
        self.adj, self.E_fly = adj, E_fly
        self.cost = np.where(adj, E_fly, np.inf)
        e_lo, e_hi = p.qI[None] - FTOL, p.qI[None] + FTOL
        f_lo, f_hi = p.qF[None] - FTOL, p.qF[None] + FTOL
        ok, e = _link(p, e_lo, e_hi, lo, hi)
        self.from_start, self.E_start = ok[0], e[0]
        ok, e = _link(p, lo, hi, f_lo, f_hi)
        self.to_end, self.E_end = ok[:, 0], e[:, 0]
        ok, e = _link(p, e_lo, e_hi, f_lo, f_hi)
        self.start_to_end, self.E_direct = bool(ok[0, 0]), float(e[0, 0])
        self.end_lo, self.end_hi = f_lo, f_hi

    @classmethod
    def grid(cls, p: SlotProblem, width: float) -> Partition:
        """A uniform grid of cells at most ``width`` [m] wide per axis."""
        counts = [max(1, math.ceil((h - l) / width)) for l, h in zip(p.lo, p.hi)]
        edges = [np.linspace(l, h, k + 1) for l, h, k in zip(p.lo, p.hi, counts)]
        idx = np.stack(np.meshgrid(*[np.arange(k) for k in counts], indexing="ij"), -1).reshape(-1, 3)
        lo = np.stack([edges[i][idx[:, i]] for i in range(3)], -1)
        hi = np.stack([edges[i][idx[:, i] + 1] for i in range(3)], -1)
        return cls(p, lo, hi)

    def __len__(self) -> int:
        return len(self.lo)


def _propagate(V: np.ndarray, phi: np.ndarray, costm: np.ndarray, steps: int) -> tuple[np.ndarray, list]:
    """``steps`` DP steps ``V <- phi + max over c' of (V[c'] - costm[c', c])`` (``costm`` is ``+inf``
    between cells too far apart); returns the last V and every V on the way.

    Stationary shortcut (long horizons): the step map F is monotone and commutes with adding a
    constant. If ``W_t <= W_{t-r} + u`` componentwise for a period r (``u`` the largest finite
    difference, the same cells unreachable in both), then ``W_{t+i} <= W_{t+i-r} + u`` for every
    i >= 1, so ``W_{t+i} <= W_{t+i-kr} + k u`` with k the least making ``t+i-kr <= t``. Once the
    differences agree to rounding (the best paths hover, or cycle between r cells: the flight
    energy bound of a step between two neighbouring cells can be below a hover's), the remaining
    steps take these upper bounds: the DP value can only grow, so the bound stays one.
    """
    out = [V]
    buf = np.empty_like(costm)
    while len(out) <= steps:
        np.subtract(out[-1][:, None], costm, out=buf)
        W = phi + buf.max(axis=0)
        out.append(W)
        t = len(out) - 1
        fin = np.isfinite(W)
        for r in range(1, min(PERIODS, t) + 1):
            if t >= steps or not fin.any() or not np.array_equal(fin, np.isfinite(out[t - r])):
                break
            D = W[fin] - out[t - r][fin]
            u = float(D.max())
            if u - float(D.min()) <= STATIONARY * max(1.0, float(np.abs(W[fin]).max())):
                for i in range(1, steps - t + 1):
                    k = -(-i // r)
                    out.append(out[t + i - k * r] + k * u)
                return out[-1], out[1:]
    return out[-1], out[1:]


def _slot_weights(p: SlotProblem, nus: np.ndarray) -> np.ndarray:
    """The multiplier of (29d) each slot 1..N carries, ``sum_{k: n_k >= n} nu_k`` (module docstring)."""
    nu_slot = np.zeros(p.sc.N + 1)
    for n_k, nu in zip(p.checkpoints, nus):
        nu_slot[1 : n_k + 1] += nu
    return nu_slot


def cell_path(part: Partition, lam: float, nu, through: bool = False):
    """``(g, grad, path[, through])``: the bound g(lambda, nu) [bit] of this partition, a subgradient
    ``(d lambda, d nu_1, ..., d nu_K)``, the best cell path (cell index per slot 1..N-1; module
    docstring); with ``through``, also each cell's best value of a path through it (forward plus
    backward DP), used to choose cells to refine. ``nu`` holds one multiplier per checkpoint of
    ``part.p``; a number is the total balance's (slot N), the earlier ones at 0."""
    p = part.p
    sc = p.sc
    N = sc.N
    nus = np.asarray(nu, dtype=float)
    if nus.ndim == 0:  # the total balance's multiplier, the earlier checkpoints' at 0
        nus = np.concatenate([np.zeros(len(p.checkpoints) - 1), [float(nu)]])
    nu_slot = _slot_weights(p, nus)
    w_slot = nu_slot * sc.flight_energy_scale  # [bit/J] on the flight energy of each slot's step
    levels = {}  # per distinct slot multiplier: (phi, d lambda, d nu, costm)
    for v in np.unique(nu_slot[1:]):
        w = v * sc.flight_energy_scale
        costm = np.where(part.adj, w * part.E_fly, np.inf) if w > 0 else np.where(part.adj, 0.0, np.inf)
        levels[float(v)] = (*_cell_scores(p, lam, float(v), part.lo, part.hi), costm)
    phi_F, dl_F, dn_F = _cell_scores(p, lam, float(nu_slot[N]), part.end_lo, part.end_hi)
    const = lam * p.rhs_29b + float(nus.sum()) * p.rhs_29d + phi_F[0]
    in_k = np.array([[n <= n_k for n in range(N + 1)] for n_k in p.checkpoints], dtype=float)  # (K, N+1)
    step_E = np.zeros(N + 1)  # flight energy of each slot's step along the best path
    d_nu_slot = np.zeros(N + 1)
    d_nu_slot[N] = dn_F[0]
    if N == 1:
        g = const - w_slot[1] * part.E_direct if part.start_to_end else -np.inf
        step_E[1] = part.E_direct
        grad_nu = p.rhs_29d + in_k @ (d_nu_slot - sc.flight_energy_scale * step_E)
        grad = np.concatenate([[p.rhs_29b + dl_F[0]], grad_nu])
        return (g, grad, np.zeros(0, dtype=np.int64)) + ((np.full(len(part), -np.inf),) if through else ())
    lev = [None] + [levels[float(nu_slot[n])] for n in range(1, N)]  # lev[n]: slot n's scores (n = 1..N-1)
    V = np.where(part.from_start, lev[1][0] - w_slot[1] * part.E_start, -np.inf)
    values = [V]
    n = 2
    while n <= N - 1:  # runs of slots with the same multiplier share one step map
        m = n
        while m + 1 <= N - 1 and nu_slot[m + 1] == nu_slot[n]:
            m += 1
        V, run = _propagate(V, lev[n][0], lev[n][3], m - n + 1)
        values.extend(run)
        n = m + 1
    end = np.where(part.to_end, V - w_slot[N] * part.E_end, -np.inf)
    path = np.empty(N - 1, dtype=np.int64)  # path[i]: the cell of slot i + 1
    path[-1] = int(end.argmax())
    g = float(const + end[path[-1]])
    for i in range(N - 3, -1, -1):  # back along the best predecessors
        path[i] = int(np.argmax(values[i] - lev[i + 2][3][:, path[i + 1]]))
    step_E[1] = part.E_start[path[0]]
    step_E[2:N] = part.E_fly[path[:-1], path[1:]]
    step_E[N] = part.E_end[path[-1]]
    slots = np.arange(1, N)
    d_lam = sum(lev[s][1][c] for s, c in zip(slots, path)) + dl_F[0]
    d_nu_slot[1:N] = [lev[s][2][c] for s, c in zip(slots, path)]
    grad_nu = p.rhs_29d + in_k @ (d_nu_slot - sc.flight_energy_scale * step_E)
    grad = np.concatenate([[p.rhs_29b + d_lam], grad_nu])
    if not through:
        return g, grad, path
    phi_last = lev[N - 1][0]
    B = np.where(
        part.to_end, phi_last - w_slot[N] * part.E_end, -np.inf
    )  # best from slot N-1 at c to the end
    best_through = values[-1] + B - phi_last
    s = N - 2
    while s >= 1:  # backward; a run of slots whose scores and steps share one multiplier shares one map
        m = s
        if nu_slot[s] == nu_slot[s + 1]:
            while m - 1 >= 1 and nu_slot[m - 1] == nu_slot[s]:
                m -= 1
        _, run = _propagate(B, lev[s][0], lev[s + 1][3], s - m + 1)  # the step cost is symmetric
        for t, Bt in zip(range(s, m - 1, -1), run):
            best_through = np.maximum(best_through, values[t - 1] + Bt - lev[t][0])
        B = run[-1]
        s = m - 1
    return g, grad, path, const + best_through


def refine(part: Partition, lam: float, nu, cells: np.ndarray, wide: float = np.inf) -> Partition:
    """``part`` with each of ``cells`` halved across the axis that lowers its children's bound most
    at slot multiplier ``nu`` (of a sequence, the total's, which most slots carry; the longest axis
    when no split lowers it, or when the cell is wider than ``wide`` [m] along it);
    degenerate cells are kept. Only the new cells' links are computed (they are symmetric)."""
    p = part.p
    nu = float(np.atleast_1d(nu)[-1])
    lo, hi = part.lo[cells], part.hi[cells]
    extent = hi - lo
    worst = np.empty_like(lo)
    for i in range(3):
        mid = 0.5 * (lo[:, i] + hi[:, i])
        a_hi, b_lo = hi.copy(), lo.copy()
        a_hi[:, i] = mid
        b_lo[:, i] = mid
        worst[:, i] = np.maximum(_cell_scores(p, lam, nu, lo, a_hi)[0], _cell_scores(p, lam, nu, b_lo, hi)[0])
    worst[extent <= 1e-7] = np.inf
    gain = _cell_scores(p, lam, nu, lo, hi)[0][:, None] - worst
    longest = np.where(extent <= 1e-7, -1, extent).argmax(axis=1)
    axis = np.where((gain.max(axis=1) > 0) & (extent.max(axis=1) <= wide), gain.argmax(axis=1), longest)
    ok = extent[np.arange(len(cells)), axis] > 1e-7
    cells, lo, hi, axis = cells[ok], lo[ok], hi[ok], axis[ok]
    rows = np.arange(len(cells))
    mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
    a_hi, b_lo = hi.copy(), lo.copy()
    a_hi[rows, axis] = mid
    b_lo[rows, axis] = mid
    keep = np.ones(len(part), dtype=bool)
    keep[cells] = False
    new_lo, new_hi = np.concatenate([lo, b_lo]), np.concatenate([a_hi, hi])
    all_lo, all_hi = np.concatenate([part.lo[keep], new_lo]), np.concatenate([part.hi[keep], new_hi])
    k0, k = int(keep.sum()), len(all_lo)
    adj, E_fly = np.empty((k, k), dtype=bool), np.empty((k, k))
    adj[:k0, :k0] = part.adj[np.ix_(keep, keep)]
    E_fly[:k0, :k0] = part.E_fly[np.ix_(keep, keep)]
    ok_new, e_new = _link(p, new_lo, new_hi, all_lo, all_hi)
    adj[k0:], adj[:, k0:] = ok_new, ok_new.T
    E_fly[k0:], E_fly[:, k0:] = e_new, e_new.T
    return Partition(p, all_lo, all_hi, adj, E_fly)


def kelley(part: Partition, x0: tuple[float, np.ndarray], nu_top: float, iters: int, rtol: float, log: list):
    """Cutting-plane search of min g over ``lambda in [0, 1]``, each ``nu_k in [0, nu_top]`` from
    ``x0``; every evaluation is appended to ``log`` as ``(g, lambda, nu, path)``. Returns the best entry."""
    s = part.p.nu_scale
    K = len(part.p.checkpoints)
    cuts_A, cuts_b = [], []
    x = np.concatenate([[x0[0]], np.broadcast_to(np.asarray(x0[1], dtype=float), (K,)) / s])
    best = None
    for _ in range(iters):
        g, grad, path = cell_path(part, float(x[0]), x[1:] * s)
        entry = (g, float(x[0]), x[1:] * s, path)
        log.append(entry)
        if best is None or g < best[0]:
            best = entry
        gs = np.concatenate([[grad[0]], grad[1:] * s])
        cuts_A.append([*gs, -1.0])
        cuts_b.append(float(gs @ x - g))
        lp = linprog(
            [0.0] * (K + 1) + [1.0],
            A_ub=cuts_A,
            b_ub=cuts_b,
            bounds=[(0.0, 1.0)] + [(0.0, nu_top / s)] * K + [(None, None)],
            method="highs",
        )
        if lp.status != 0 or best[0] - lp.x[-1] <= rtol * abs(best[0]):
            break
        x = lp.x[:-1]
    return best


def uav_bound_dp(
    sc: Scenario,
    m: int = 0,
    altitude: float | None = None,
    Pu: float | None = None,
    Ps: float | None = None,
    rtol: float = STOP_RTOL,
    max_cells: int = MAX_CELLS,
    batch: int = BATCH,
    rounds: int = ROUNDS,
    checkpoints: tuple[int, ...] = CHECKPOINTS,
    iterations: tuple[int, int] = ITERATIONS,
    extend_cells: int = EXTEND_CELLS,
) -> dict:
    """The DP bound of UAV ``m``: ``{"bound" [bit], "lambda", "nu", "cells", "evaluations", "history"}``.

    Kelley's search of the multipliers on the initial grid, then ``rounds`` times: ``ROUND_SPLITS``
    refinements (the ``batch`` cells with the best paths through them are split; every other time
    those wider than ``WIDE Vmax dt`` across their longest axis) at the best multipliers, and
    Kelley's search again from them. Stops early when a round lowers the bound by
    less than ``rtol`` (relative) or the partition reaches ``max_cells``; there, if the round
    lowered it by at least :data:`EXTEND_RTOL`, refinement goes on up to ``extend_cells``. ``bound`` is the smallest g
    evaluated, times :data:`ADMITTED_SLACK`; ``history`` the bound after each round (non-increasing);
    ``nu`` one multiplier per checkpoint (:func:`slot_problem`).
    """
    p = slot_problem(sc, m, altitude, Pu, Ps, checkpoints)
    part = Partition.grid(p, INITIAL_CELL * sc.step_max)
    log: list = []
    nu_top = 10.0 * p.nu_scale
    best = kelley(part, (0.5, np.zeros(len(p.checkpoints))), nu_top, iterations[0], KELLEY_RTOL, log)
    history = [best[0]]
    splits, cap = 0, max_cells
    for _ in range(rounds):
        for _ in range(ROUND_SPLITS):
            if len(part) + batch > cap:
                break
            g, _, path, through = cell_path(part, best[1], best[2], through=True)
            log.append((g, best[1], best[2], path))
            small = np.max(part.hi - part.lo, axis=1) <= MIN_WIDTH
            order = np.argsort(np.where(small, -np.inf, -through), kind="stable")
            wide = WIDE * sc.step_max if splits % 2 == 0 else np.inf
            part = refine(part, best[1], best[2], order[: min(batch, int((~small).sum()))], wide)
            splits += 1
        new = kelley(part, (best[1], best[2]), nu_top, iterations[1], KELLEY_RTOL, log)
        best = min(new, (min(e[0] for e in log), best[1], best[2], best[3]), key=lambda e: e[0])
        history.append(best[0])
        moved = (history[-2] - history[-1]) / abs(history[-2])
        if moved < rtol:
            break
        if len(part) + batch > cap:
            if cap >= extend_cells or moved < EXTEND_RTOL:
                break
            cap = extend_cells
    g_min = min(e[0] for e in log) * ADMITTED_SLACK
    return {
        "bound": g_min,
        "lambda": best[1],
        "nu": [float(v) for v in best[2]],
        "cells": len(part),
        "evaluations": len(log),
        "history": [h * ADMITTED_SLACK for h in history],
    }
