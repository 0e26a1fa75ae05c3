r"""NVIDIA Warp backend (float32, CPU or CUDA): the model of MODEL.md as device kernels.

Each formula of :mod:`kernels.numpy_backend` is a ``@wp.func`` on one slot, composed by
:func:`fitness_kernel` (objective, uplink sum, every margin, the first violated slot of (29d), GA
fitness), :func:`slots_kernel` (the per-slot values of an ``Evaluation``) and :func:`dts_kernel`
(Theorem 1 with its safeguard); docs/kernels.md explains the fast float32 forms. One thread walks
one row's slots serially ((29d) is a running sum). The host side is :class:`kernels.device.DeviceBackendBase`.

Warp runs a CPU kernel on one thread (its CPU launch is a serial loop over thread ids), so on the
CPU it competes with numpy's vectorised float64 on a single core.
"""

from __future__ import annotations

import functools
from typing import ClassVar

import numpy as np
import warp as wp

from skycache.kernels.device import DeviceBackendBase
from skycache.kernels.jit_cache import NO_DRIVER, kernel_cache_dir, native_stderr_without
from skycache.kernels.layout import Batch
from skycache.kernels.numpy_backend import DIST_FLOOR
from skycache.kernels.params import COL

wp.set_module_options({"enable_backward": False})

# parameter-row columns (kernels.params.COL) as compile-time constants
C_B, C_THETA, C_ALPHA, C_W0, C_ETA = (wp.constant(COL[k]) for k in ("B", "theta", "alpha", "w0", "eta"))
C_GAIN, C_MU, C_PWPT, C_PB = (wp.constant(COL[k]) for k in ("cache_gain", "mu", "P_WPT", "Pb"))
C_PUMAX, C_PSMAX, C_PMAX = (wp.constant(COL[k]) for k in ("Pu_max", "Ps_max", "P_max"))
C_S, C_CR, C_STEP, C_DT = (wp.constant(COL[k]) for k in ("S", "c_r", "step_max", "dt"))
C_P0, C_P1, C_K1, C_K2, C_K3 = (wp.constant(COL[k]) for k in ("P0", "P1", "k1", "k2", "k3"))
C_FES, C_E0, C_PEN, C_TOL = (wp.constant(COL[k]) for k in ("flight_energy_scale", "E0", "penalty", "tol"))
C_WS, C_WD, C_LO, C_HI, C_QI, C_QF = (
    wp.constant(COL[f"{k}_x"]) for k in ("Ws", "Wd", "lo", "hi", "qI", "qF")
)
D2_FLOOR = wp.constant(DIST_FLOOR * DIST_FLOOR)
BIG = wp.constant(3.0e38)
INV_LN2 = wp.constant(1.4426950408889634)
ONE_BITS = wp.constant(0x3F800000)  # bit pattern of float32 1.0
ULP_ONE = wp.constant(1.1920928955078125e-07)  # 2^-23, the spacing of float32 in [1, 2)
vec6 = wp.types.vector(length=6, dtype=float)


@wp.func
def point(params: wp.array2d(dtype=float), p: int, c: int) -> wp.vec3:
    """The 3-vector stored in columns ``c, c+1, c+2`` of parameter row ``p`` [m]."""
    return wp.vec3(params[p, c], params[p, c + 1], params[p, c + 2])


@wp.func
def waypoint(
    x: wp.array2d(dtype=float), y: wp.array2d(dtype=float), z: wp.array2d(dtype=float), n: int, r: int
) -> wp.vec3:
    """Waypoint ``q[n]`` of row ``r`` from the slot-major coordinate arrays [m]."""
    return wp.vec3(x[n, r], y[n, r], z[n, r])


@wp.func
def relaxed(g: float, h: float) -> float:
    """Normalised slack ``(h - g) / max(1, |h|)`` of ``g <= h`` (MODEL.md section 5)."""
    return (h - g) / wp.max(1.0, wp.abs(h))


@wp.func
def log2_1p(x: float) -> float:
    """``log2(1 + x)`` accurate for small ``x >= 0``, with no division or branch.

    ``u = 1 + x`` rounded; for ``u < 2`` its offset ``u - 1`` is exact and read from the bits of ``u``
    (``(bits(u) - bits(1)) 2^-23``), so ``c = x - (u - 1)`` is the exact rounding error even where a
    compiler may reassociate (fast math would fold a float ``(1 + x) - 1`` to ``x``). Then
    ``log2(1 + x) = log2(u) + c / (u ln 2)`` to first order, with ``1/u`` taken as ``2 - u`` (error
    ``(u-1)^2/u``); the term is dropped for ``u >= 2``, where it is under one ulp of ``log2(u)``.
    """
    u = 1.0 + x
    c = x - float(wp.cast(u, wp.int32) - ONE_BITS) * ULP_ONE
    return wp.log2(u) + c * wp.max(2.0 - u, 0.0) * INV_LN2


# ---------------------------------------------------------------------- section 4, per slot
@wp.func
def distances(q: wp.vec3, Ws: wp.vec3, Wd: wp.vec3) -> wp.vec2:
    """Squared ``dsu^2, ddu^2`` [m^2] at slot end point ``q``, floored at ``DIST_FLOOR^2``."""
    return wp.vec2(wp.max(wp.length_sq(q - Ws), D2_FLOOR), wp.max(wp.length_sq(q - Wd), D2_FLOOR))


@wp.func
def path_gain(d2: float, alpha: float) -> float:
    """``d^-alpha = (d^2)^(-alpha/2)`` from the squared distance: one ``powf`` (libm's, within an ulp), where
    ``exp(-alpha/2 ln d^2)`` took two calls and two roundings (2.5 % of a GA generation's CPU time)."""
    return wp.pow(d2, -0.5 * alpha)


@wp.func
def uplink_rate(B: float, theta: float, Ps: float, g_su: float) -> float:
    """``Ru = B log2(1 + theta Ps dsu^-alpha)`` [bit/s], eq. (21); ``g_su = dsu^-alpha``."""
    return B * log2_1p(theta * Ps * g_su)


@wp.func
def sink_rate(
    B: float, theta: float, eta_w0: float, gain: float, Ps: float, Pu: float, g_su: float, g_du: float
) -> float:
    """``Rd = B log2(1 + theta ddu^-a (eta w0 Ps dsu^-a + cache_gain Pu))`` [bit/s], eq. (22)."""
    return B * log2_1p(theta * g_du * (eta_w0 * Ps * g_su + gain * Pu))


@wp.func
def flight_coefficients(
    scale: float, dt: float, P0: float, P1: float, k1: float, k2: float, k3: float
) -> vec6:
    """Per-row constants of eq. (9), the energy ones times ``scale``:
    ``(s P0 dt, s P0 k1 / dt, s P1 dt^2, s k3 / dt^2, dt^4, k2)`` (the divisions leave the slot loop)."""
    dt2 = dt * dt
    return vec6(scale * P0 * dt, scale * P0 * k1 / dt, scale * P1 * dt2, scale * k3 / dt2, dt2 * dt2, k2)


@wp.func
def flight_energy(D: float, c: vec6) -> float:
    """Rotary-wing flight energy of a step ``D`` [m], eq. (9) [J], from :func:`flight_coefficients` ``c``:
    ``P0 (dt + k1 D^2/dt) + P1 dt^2 / sqrt(sqrt(dt^4 + k2^2 D^4) + k2 D^2) + k3 D^3/dt^2``
    (stable induced term; times the ``scale`` of ``c``)."""
    D2 = D * D
    kD2 = c[5] * D2
    return c[0] + c[1] * D2 + c[2] / wp.sqrt(wp.sqrt(c[4] + kD2 * kD2) + kD2) + c[3] * D2 * D


@wp.func
def radio_energy(tau: float, dt: float, Pb: float, Pu: float) -> float:
    """``E_tx = tau dt (Pb + Pu)`` [J]."""
    return tau * dt * (Pb + Pu)


@wp.func
def harvested_energy(tau: float, g_su: float, mu_dt_w0_P: float) -> float:
    """``E_h = mu (1 - tau) dt w0 P_WPT dsu^-alpha`` [J], eq. (7); ``mu_dt_w0_P = mu dt w0 P_WPT``."""
    return mu_dt_w0_P * (1.0 - tau) * g_su


@wp.func
def step_lengths(q_prev: wp.vec3, q: wp.vec3) -> float:
    """``D[n] = ||q[n] - q[n-1]||`` [m]."""
    return wp.length(q - q_prev)


@wp.func
def box_margin(q_min: wp.vec3, q_max: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> float:
    """Worst normalised slack of ``lo <= q <= hi`` (flight box) over waypoints spanning ``[q_min, q_max]``.

    The slack is monotone in q, so its minimum over the waypoints is reached at the per-axis extremes:
    one division per axis for the whole row instead of one per waypoint.
    """
    m = BIG
    for i in range(3):
        m = wp.min(m, wp.min(relaxed(q_max[i], hi[i]), (q_min[i] - lo[i]) / wp.max(1.0, wp.abs(lo[i]))))
    return m


@wp.func
def bounds_margin(
    tau_min: float,
    tau_max: float,
    Pu_min: float,
    Pu_top: float,
    Ps_min: float,
    Ps_top: float,
    PuPs_top: float,
    Pu_max: float,
    Ps_max: float,
    P_max: float,
) -> float:
    """Worst normalised slack of (29h) ``0 <= tau <= 1`` and the (29e) power bounds over all slots,
    from the per-row extremes of tau, Pu, Ps and Pu + Ps (the slacks are monotone in each)."""
    m = wp.min(relaxed(tau_max, 1.0), tau_min)
    m = wp.min(m, wp.min(relaxed(Pu_top, Pu_max), Pu_min))
    m = wp.min(m, wp.min(relaxed(Ps_top, Ps_max), Ps_min))
    return wp.min(m, relaxed(PuPs_top, P_max))


# ---------------------------------------------------------------------- one parameter row, one slot, one row
@wp.struct
class Model:
    """Parameter row p (:mod:`kernels.params`) as every Warp kernel reads it, the products that leave the
    slot loop precomputed (:func:`model`): the one place where a new model parameter enters Warp code."""

    B: float  # bandwidth [Hz], (21)-(22)
    theta: float  # exp(-gamma) w0 / sigma2 [1/W]
    alpha: float  # path-loss exponent
    eta_w0: float  # eta w0, (22)
    gain: float  # cache gain on Pu, (22)
    dt: float  # slot [s]
    Pb: float  # backscatter circuit power [W]
    harvest: float  # mu dt w0 P_WPT [J], (7)
    fly: vec6  # flight_coefficients of (9), times the energy scale
    Ws: wp.vec3  # BS [m]
    Wd: wp.vec3  # sink [m]
    lo: wp.vec3  # flight box [m]
    hi: wp.vec3
    qI: wp.vec3  # fixed end points (29g) [m]
    qF: wp.vec3
    step_max: float  # Vmax dt, (29f) [m]
    Pu_max: float  # (29e) [W]
    Ps_max: float
    P_max: float
    S: float  # demand [bit], (29c)
    c_r: float  # cache ratio, (29b)
    E0: float  # stored energy [J], (29d)
    penalty: float  # GA factor when (29c) fails (MODEL.md section 6)
    tol: float  # feasibility tolerance (MODEL.md section 5)


@wp.func
def model(params: wp.array2d(dtype=float), p: int, energy_scale: float) -> Model:
    """:class:`Model` of parameter row ``p``; ``energy_scale`` multiplies the flight energy (9)
    (``flight_energy_scale`` in (29d), 1 for the reported per-slot values)."""
    m = Model()
    m.B = params[p, C_B]
    m.theta = params[p, C_THETA]
    m.alpha = params[p, C_ALPHA]
    m.eta_w0 = params[p, C_ETA] * params[p, C_W0]
    m.gain = params[p, C_GAIN]
    m.dt = params[p, C_DT]
    m.Pb = params[p, C_PB]
    m.harvest = params[p, C_MU] * m.dt * params[p, C_W0] * params[p, C_PWPT]
    m.fly = flight_coefficients(
        energy_scale,
        m.dt,
        params[p, C_P0],
        params[p, C_P1],
        params[p, C_K1],
        params[p, C_K2],
        params[p, C_K3],
    )
    m.Ws = point(params, p, C_WS)
    m.Wd = point(params, p, C_WD)
    m.lo = point(params, p, C_LO)
    m.hi = point(params, p, C_HI)
    m.qI = point(params, p, C_QI)
    m.qF = point(params, p, C_QF)
    m.step_max = params[p, C_STEP]
    m.Pu_max = params[p, C_PUMAX]
    m.Ps_max = params[p, C_PSMAX]
    m.P_max = params[p, C_PMAX]
    m.S = params[p, C_S]
    m.c_r = params[p, C_CR]
    m.E0 = params[p, C_E0]
    m.penalty = params[p, C_PEN]
    m.tol = params[p, C_TOL]
    return m


@wp.struct
class Slot:
    """One slot's physics (MODEL.md section 4), from :func:`slot`."""

    D: float  # step length [m]
    g_su: float  # dsu^-alpha
    Ru: float  # (21) [bit/s]
    Rd: float  # (22) [bit/s]
    E_fly: float  # (9) times the model's energy scale [J]
    E_tx: float  # tau dt (Pb + Pu) [J]
    E_h: float  # (7) [J]


@wp.func
def slot(m: Model, q_prev: wp.vec3, q: wp.vec3, tau: float, Pu: float, Ps: float) -> Slot:
    """The slot flown from ``q_prev`` to ``q`` with ``tau``, ``Pu``, ``Ps``: eqs. (21), (22), (9), E_tx, (7)."""
    d2 = distances(q, m.Ws, m.Wd)
    s = Slot()
    s.g_su = path_gain(d2[0], m.alpha)
    s.D = step_lengths(q_prev, q)
    s.Ru = uplink_rate(m.B, m.theta, Ps, s.g_su)
    s.Rd = sink_rate(m.B, m.theta, m.eta_w0, m.gain, Ps, Pu, s.g_su, path_gain(d2[1], m.alpha))
    s.E_fly = flight_energy(s.D, m.fly)
    s.E_tx = radio_energy(tau, m.dt, m.Pb, Pu)
    s.E_h = harvested_energy(tau, s.g_su, m.harvest)
    return s


@wp.struct
class Row:
    """A row's running sums (the objective and (29b) over ``dt``, (29d)) and the extremes its margins
    need, after the slots added so far (:func:`row_start`, :func:`row_add`)."""

    rd: float  # sum tau Rd = F / dt
    ru: float  # sum tau Ru = U / dt
    spent: float  # flight + radio energy [J]
    gained: float  # E0 + harvest [J]
    m_energy: float  # worst slack of (29d) so far
    first: int  # first slot (1-based) where (29d) fails, -1: none
    D_max: float
    q_min: wp.vec3  # waypoints, the first included
    q_max: wp.vec3
    r_min: wp.vec3  # tau, Pu, Ps
    r_max: wp.vec3
    PuPs_max: float


@wp.func
def row_start(m: Model, q0: wp.vec3) -> Row:
    """A row before its first slot, from its first waypoint ``q0``."""
    r = Row()
    r.rd = 0.0
    r.ru = 0.0
    r.spent = 0.0
    r.gained = m.E0
    r.m_energy = BIG
    r.first = -1
    r.D_max = 0.0
    r.q_min = q0
    r.q_max = q0
    r.r_min = wp.vec3(BIG, BIG, BIG)
    r.r_max = wp.vec3(-BIG, -BIG, -BIG)
    r.PuPs_max = -BIG
    return r


@wp.func
def row_add(r: Row, m: Model, n: int, q_prev: wp.vec3, q: wp.vec3, tau: float, Pu: float, Ps: float) -> Row:
    """``r`` after slot ``n`` (0-based) from ``q_prev`` to ``q``: (29d) is checked on the sums so far."""
    s = slot(m, q_prev, q, tau, Pu, Ps)
    out = r
    out.rd = r.rd + tau * s.Rd
    out.ru = r.ru + tau * s.Ru
    out.spent = r.spent + (s.E_fly + s.E_tx)
    out.gained = r.gained + s.E_h
    slack = relaxed(out.spent, out.gained)
    if slack < -m.tol and r.first < 0:
        out.first = n + 1
    out.m_energy = wp.min(r.m_energy, slack)
    out.D_max = wp.max(r.D_max, s.D)
    out.q_min = wp.min(r.q_min, q)
    out.q_max = wp.max(r.q_max, q)
    radio = wp.vec3(tau, Pu, Ps)
    out.r_min = wp.min(r.r_min, radio)
    out.r_max = wp.max(r.r_max, radio)
    out.PuPs_max = wp.max(r.PuPs_max, Pu + Ps)
    return out


@wp.struct
class Margins:
    """A row's objective F and uplink U [bit] and its constraint margins (MODEL.md section 5)."""

    F: float
    U: float
    speed: float  # (29f)
    end: float  # (29g)
    box: float
    bounds: float  # (29e), (29h)
    energy: float  # (29d)
    b29: float  # (29b)
    c29: float  # (29c)


@wp.func
def margins(
    m: Model, rd: float, ru: float, speed: float, end: float, box: float, bounds: float, energy: float
) -> Margins:
    """:class:`Margins` from the sums ``rd = sum tau Rd``, ``ru = sum tau Ru`` and the other margins."""
    g = Margins()
    g.F = m.dt * rd
    g.U = m.dt * ru
    g.speed = speed
    g.end = end
    g.box = box
    g.bounds = bounds
    g.energy = energy
    g.b29 = relaxed(g.F, g.U + m.c_r * m.S)
    g.c29 = relaxed(m.S, g.F)
    return g


@wp.func
def end_margin(m: Model, q0: wp.vec3, qN: wp.vec3) -> float:
    """Margin of the fixed end points (29g): minus the larger distance from ``qI``, ``qF`` [m]."""
    return -wp.max(wp.length(q0 - m.qI), wp.length(qN - m.qF))


@wp.func
def row_margins(r: Row, m: Model, q0: wp.vec3, qN: wp.vec3) -> Margins:
    """The :class:`Margins` of a whole row (first and last waypoints ``q0``, ``qN``); each slack of speed,
    box and bounds is monotone in its quantity, so the row's extremes give it (one division per row)."""
    bounds = bounds_margin(
        r.r_min[0],
        r.r_max[0],
        r.r_min[1],
        r.r_max[1],
        r.r_min[2],
        r.r_max[2],
        r.PuPs_max,
        m.Pu_max,
        m.Ps_max,
        m.P_max,
    )
    return margins(
        m,
        r.rd,
        r.ru,
        relaxed(r.D_max, m.step_max),
        end_margin(m, q0, qN),
        box_margin(r.q_min, r.q_max, m.lo, m.hi),
        bounds,
        r.m_energy,
    )


@wp.func
def hard_margin(g: Margins) -> float:
    """The worst margin of the hard constraints (GA_HARD: speed, end points, box, bounds, (29d), (29b))."""
    return wp.min(wp.min(wp.min(g.speed, g.end), wp.min(g.box, g.bounds)), wp.min(g.energy, g.b29))


@wp.func
def ga_fitness(g: Margins, m: Model) -> float:
    """GA fitness (MODEL.md section 6): 0 unless every hard constraint holds, ``penalty F`` when only (29c)
    fails, else ``F``."""
    fit = float(0.0)  # noqa: UP018 (Warp: declared with its type, it changes below)
    if hard_margin(g) >= -m.tol:
        fit = g.F
        if g.c29 < -m.tol:
            fit = m.penalty * g.F
    return fit


# ---------------------------------------------------------------------- sections 5-6
@wp.kernel
def fitness_kernel(
    params: wp.array2d(dtype=float),
    row_param: wp.array(dtype=wp.int32),
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    tau: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
    # outputs
    fitness: wp.array(dtype=float),
    throughput: wp.array(dtype=float),
    uplink: wp.array(dtype=float),
    margins_out: wp.array2d(dtype=float),
    first_violation: wp.array(dtype=wp.int32),
):
    """Objective, uplink sum, the 7 constraint margins, first (29d) violation and GA fitness of row r."""
    r = wp.tid()
    p = row_param[r]
    N = tau.shape[0]
    m = model(params, p, params[p, C_FES])
    q_prev = waypoint(x, y, z, 0, r)
    acc = row_start(m, q_prev)
    for n in range(N):
        q = waypoint(x, y, z, n + 1, r)
        acc = row_add(acc, m, n, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
        q_prev = q
    g = row_margins(acc, m, waypoint(x, y, z, 0, r), q_prev)
    margins_out[0, r] = g.speed
    margins_out[1, r] = g.end
    margins_out[2, r] = g.box
    margins_out[3, r] = g.bounds
    margins_out[4, r] = g.energy
    margins_out[5, r] = g.b29
    margins_out[6, r] = g.c29
    throughput[r] = g.F
    uplink[r] = g.U
    fitness[r] = ga_fitness(g, m)
    first_violation[r] = acc.first


@wp.kernel
def slots_kernel(
    params: wp.array2d(dtype=float),
    row_param: wp.array(dtype=wp.int32),
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    tau: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
    # outputs
    D_out: wp.array2d(dtype=float),
    Ru_out: wp.array2d(dtype=float),
    Rd_out: wp.array2d(dtype=float),
    E_fly_out: wp.array2d(dtype=float),
    E_tx_out: wp.array2d(dtype=float),
    E_h_out: wp.array2d(dtype=float),
):
    """Per-slot D, Ru, Rd, E_fly (unscaled), E_tx, E_h of row r (what ``Evaluation`` reports)."""
    r = wp.tid()
    m = model(params, row_param[r], 1.0)
    q_prev = waypoint(x, y, z, 0, r)
    for n in range(tau.shape[0]):
        q = waypoint(x, y, z, n + 1, r)
        s = slot(m, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
        D_out[n, r] = s.D
        Ru_out[n, r] = s.Ru
        Rd_out[n, r] = s.Rd
        E_fly_out[n, r] = s.E_fly
        E_tx_out[n, r] = s.E_tx
        E_h_out[n, r] = s.E_h
        q_prev = q


# ---------------------------------------------------------------------- section 7
@wp.func
def dts_closed_form(
    Ru: float, Rd: float, X1: float, E_fly: float, c_r_S: float, N_dt: float, dt: float, Pb: float, Pu: float
) -> float:
    """Theorem 1: ``c_r S / (N dt (Rd - Ru))`` if ``Rd > Ru`` else ``(X1 - E_fly) / (X1 + dt (Pb + Pu))``.

    ``E_fly`` is already scaled by ``flight_energy_scale``; ``X1 = mu dt w0 P_WPT dsu^-alpha`` [J].
    """
    gap = Rd - Ru
    if gap > 0.0:
        return c_r_S / (N_dt * gap)
    return (X1 - E_fly) / (X1 + dt * (Pb + Pu))


@wp.func
def safeguard(tau: float, low: float, high: float) -> float:
    """``tau >= 1`` -> ``high``, ``tau <= 0`` -> ``low``, else ``tau`` (MODEL.md section 7)."""
    if tau >= 1.0:
        return high
    if tau <= 0.0:
        return low
    return tau


@wp.kernel
def dts_kernel(
    params: wp.array2d(dtype=float),
    row_param: wp.array(dtype=wp.int32),
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
    low: float,
    high: float,
    # outputs
    tau: wp.array2d(dtype=float),
):
    """Closed-form DTS ratio of every slot of row r, with the safeguard, written into ``tau``."""
    r = wp.tid()
    p = row_param[r]
    N = tau.shape[0]
    m = model(params, p, params[p, C_FES])
    c_r_S = m.c_r * m.S
    N_dt = float(N) * m.dt
    q_prev = waypoint(x, y, z, 0, r)
    for n in range(N):
        q = waypoint(x, y, z, n + 1, r)
        s = slot(m, q_prev, q, 0.0, Pu[n, r], Ps[n, r])
        value = dts_closed_form(s.Ru, s.Rd, m.harvest * s.g_su, s.E_fly, c_r_S, N_dt, m.dt, m.Pb, Pu[n, r])
        tau[n, r] = safeguard(value, low, high)
        q_prev = q


# ---------------------------------------------------------------------- host side
@functools.cache
def _init_warp() -> None:
    """``wp.init()`` once per process, with the kernel cache of :func:`kernel_cache_dir`, quietly
    (without the :data:`~kernels.jit_cache.NO_DRIVER` line)."""
    wp.config.kernel_cache_dir = str(kernel_cache_dir("warp"))
    wp.config.log_level = wp.LOG_WARNING
    with native_stderr_without(NO_DRIVER):
        wp.init()


def available_devices() -> list[str]:
    """Warp device aliases this process sees (``cpu``, ``cuda:0``, ...)."""
    _init_warp()
    return [d.alias for d in wp.get_devices()]


class WarpBackend(DeviceBackendBase):
    """``get_backend("warp", device)``: float32 Warp kernels on ``cpu`` or ``cuda`` (the first GPU)."""

    name = "warp"
    kernels: ClassVar[dict[str, wp.Kernel]] = {
        "fitness": fitness_kernel,
        "slots": slots_kernel,
        "dts": dts_kernel,
    }
    available_devices = staticmethod(available_devices)

    def __init__(self, device: str = "cpu") -> None:
        _init_warp()
        self._check_device(device, cuda_seen=wp.get_cuda_device_count() > 0)
        device = "cuda:0" if device == "cuda" else device
        super().__init__(device, wp.get_device(device).name, wp.config.version)

    def allocate(self, shape: tuple[int, ...], dtype: str) -> wp.array:
        """A zeroed device array (``dtype`` "float32" or "int32")."""
        return wp.zeros(shape, dtype=wp.int32 if dtype == "int32" else wp.float32, device=self.device)

    def upload(self, arr: wp.array, values: np.ndarray) -> None:
        """Copy host ``values`` into ``arr``."""
        arr.assign(values)

    def download(self, arr: wp.array) -> np.ndarray:
        """A host copy of ``arr``, never a view."""
        # on the CPU wp.array.numpy() is a zero-copy view, which later launches would overwrite
        return arr.numpy().copy() if arr.device.is_cpu else arr.numpy()

    def _launch(self, kernel: wp.Kernel, batch: Batch, inputs: list, outputs: list) -> None:
        wp.launch(kernel, dim=batch.R, inputs=inputs, outputs=outputs, device=self.device)

    def synchronize(self) -> None:
        """Wait for every launch on this backend's device."""
        wp.synchronize_device(self.device)
