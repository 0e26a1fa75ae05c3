r"""Taichi backend (float32, CPU or CUDA): the model of MODEL.md as Taichi kernels.

It mirrors :mod:`kernels.warp_backend` (docs/kernels.md): one ``@ti.func`` per formula, a parameter row
read once into a :data:`Model` by :func:`model`, and every per-slot quantity of MODEL.md section 4 from
:func:`slot`. ``fitness_kernel``, ``slots_kernel`` and ``dts_kernel`` here and both kernels of
:mod:`ga.taichi_engine` compose these, so a new model parameter is a column of :mod:`kernels.params`, a
field of :data:`Model` and its formula here. The kernels' outermost loop (over rows) runs in parallel while
each row walks its slots serially. The host side is :class:`kernels.device.DeviceBackendBase`.

``ti.init`` is process-global: the first :class:`TaichiBackend` initialises Taichi for its arch
(with the offline kernel cache of :func:`kernels.jit_cache.kernel_cache_dir`); asking for a
different arch later in the same process raises :class:`BackendUnavailableError`. Taichi keeps
its default fast math (about 15 % more slot-evaluations per second on the CPU than IEEE order);
:func:`log2_1p` is written to stay exact under it.
"""

# no `from __future__ import annotations`: Taichi reads the annotations of ti.func/ti.kernel as objects

import contextlib
import io
import os
from typing import ClassVar

import numpy as np
import taichi as ti  # quietly: skycache.kernels, imported first, set TAICHI_ENV

from skycache.errors import BackendUnavailableError
from skycache.kernels.device import DeviceBackendBase
from skycache.kernels.jit_cache import kernel_cache_dir
from skycache.kernels.layout import Batch
from skycache.kernels.numpy_backend import DIST_FLOOR
from skycache.kernels.params import COL
from skycache.kernels.registry import cuda_present

# parameter-row columns (kernels.params.COL), compile-time constants in Taichi scope
C_B, C_THETA, C_ALPHA, C_W0, C_ETA = (COL[k] for k in ("B", "theta", "alpha", "w0", "eta"))
C_GAIN, C_MU, C_PWPT, C_PB = (COL[k] for k in ("cache_gain", "mu", "P_WPT", "Pb"))
C_PUMAX, C_PSMAX, C_PMAX = (COL[k] for k in ("Pu_max", "Ps_max", "P_max"))
C_S, C_CR, C_STEP, C_DT = (COL[k] for k in ("S", "c_r", "step_max", "dt"))
C_P0, C_P1, C_K1, C_K2, C_K3 = (COL[k] for k in ("P0", "P1", "k1", "k2", "k3"))
C_FES, C_E0, C_PEN, C_TOL = (COL[k] for k in ("flight_energy_scale", "E0", "penalty", "tol"))
C_WS, C_WD, C_LO, C_HI, C_QI, C_QF = (COL[f"{k}_x"] for k in ("Ws", "Wd", "lo", "hi", "qI", "qF"))
D2_FLOOR = DIST_FLOOR * DIST_FLOOR
BIG = 3.0e38
INV_LN2 = 1.4426950408889634
ONE_BITS = 0x3F800000  # bit pattern of float32 1.0
ULP_ONE = 1.1920928955078125e-07  # 2^-23, the spacing of float32 in [1, 2)

f32_1d = ti.types.ndarray(dtype=ti.f32, ndim=1)
f32_2d = ti.types.ndarray(dtype=ti.f32, ndim=2)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
vec2, vec3 = ti.math.vec2, ti.math.vec3
vec6 = ti.types.vector(6, ti.f32)

_ARCH: str | None = None
"""Arch ("cpu" / "cuda") Taichi was initialised with in this process, None before."""


@ti.func
def point(params: ti.template(), p: ti.i32, c: ti.template()) -> vec3:
    """The 3-vector stored in columns ``c, c+1, c+2`` of parameter row ``p`` [m]."""
    return vec3(params[p, c], params[p, c + 1], params[p, c + 2])


@ti.func
def waypoint(x: ti.template(), y: ti.template(), z: ti.template(), n: ti.i32, r: ti.i32) -> vec3:
    """Waypoint ``q[n]`` of row ``r`` from the slot-major coordinate arrays [m]."""
    return vec3(x[n, r], y[n, r], z[n, r])


@ti.func
def relaxed(g: ti.f32, h: ti.f32) -> ti.f32:
    """Normalised slack ``(h - g) / max(1, |h|)`` of ``g <= h`` (MODEL.md section 5)."""
    return (h - g) / ti.max(1.0, ti.abs(h))


@ti.func
def log2_1p(x: ti.f32) -> ti.f32:
    """``log2(1 + x)`` accurate for small ``x >= 0``, with no division or branch (derivation: the Warp mirror);
    ``u - 1`` read from the bits of ``u`` survives Taichi's fast math, which folds a float ``(1 + x) - 1`` to ``x``."""
    u = 1.0 + x
    c = x - ti.cast(ti.bit_cast(u, ti.i32) - ONE_BITS, ti.f32) * ULP_ONE
    return ti.math.log2(u) + c * ti.max(2.0 - u, 0.0) * INV_LN2


# ---------------------------------------------------------------------- section 4, per slot
@ti.func
def distances(q: vec3, Ws: vec3, Wd: vec3) -> vec2:
    """Squared ``dsu^2, ddu^2`` [m^2] at slot end point ``q``, floored at ``DIST_FLOOR^2``."""
    a = q - Ws
    b = q - Wd
    return vec2(ti.max(a.dot(a), D2_FLOOR), ti.max(b.dot(b), D2_FLOOR))


@ti.func
def path_gain(d2: ti.f32, alpha: ti.f32) -> ti.f32:
    """``d^-alpha = (d^2)^(-alpha/2)`` from the squared distance: one ``pow`` (no square root, and one libm
    call where ``exp(-alpha/2 log d^2)`` made two)."""
    return ti.pow(d2, -0.5 * alpha)


@ti.func
def uplink_rate(B: ti.f32, theta: ti.f32, Ps: ti.f32, g_su: ti.f32) -> ti.f32:
    """``Ru = B log2(1 + theta Ps dsu^-alpha)`` [bit/s], eq. (21); ``g_su = dsu^-alpha``."""
    return B * log2_1p(theta * Ps * g_su)


@ti.func
def sink_rate(
    B: ti.f32, theta: ti.f32, eta_w0: ti.f32, gain: ti.f32, Ps: ti.f32, Pu: ti.f32, g_su: ti.f32, g_du: ti.f32
) -> ti.f32:
    """``Rd = B log2(1 + theta ddu^-a (eta w0 Ps dsu^-a + cache_gain Pu))`` [bit/s], eq. (22)."""
    return B * log2_1p(theta * g_du * (eta_w0 * Ps * g_su + gain * Pu))


@ti.func
def flight_coefficients(
    scale: ti.f32, dt: ti.f32, P0: ti.f32, P1: ti.f32, k1: ti.f32, k2: ti.f32, k3: ti.f32
) -> vec6:
    """Per-row constants of eq. (9), the energy ones times ``scale``:
    ``(s P0 dt, s P0 k1 / dt, s P1 dt^2, s k3 / dt^2, dt^4, k2)`` (the divisions leave the slot loop)."""
    dt2 = dt * dt
    return vec6(scale * P0 * dt, scale * P0 * k1 / dt, scale * P1 * dt2, scale * k3 / dt2, dt2 * dt2, k2)


@ti.func
def flight_energy(D: ti.f32, c: vec6) -> ti.f32:
    """Rotary-wing flight energy of a step ``D`` [m], eq. (9) [J], from :func:`flight_coefficients` ``c``:
    ``P0 (dt + k1 D^2/dt) + P1 dt^2 / sqrt(sqrt(dt^4 + k2^2 D^4) + k2 D^2) + k3 D^3/dt^2``
    (stable induced term; times the ``scale`` of ``c``)."""
    D2 = D * D
    kD2 = c[5] * D2
    return c[0] + c[1] * D2 + c[2] / ti.sqrt(ti.sqrt(c[4] + kD2 * kD2) + kD2) + c[3] * D2 * D


@ti.func
def radio_energy(tau: ti.f32, dt: ti.f32, Pb: ti.f32, Pu: ti.f32) -> ti.f32:
    """``E_tx = tau dt (Pb + Pu)`` [J]."""
    return tau * dt * (Pb + Pu)


@ti.func
def harvested_energy(tau: ti.f32, g_su: ti.f32, mu_dt_w0_P: ti.f32) -> ti.f32:
    """``E_h = mu (1 - tau) dt w0 P_WPT dsu^-alpha`` [J], eq. (7); ``mu_dt_w0_P = mu dt w0 P_WPT``."""
    return mu_dt_w0_P * (1.0 - tau) * g_su


@ti.func
def step_lengths(q_prev: vec3, q: vec3) -> ti.f32:
    """``D[n] = ||q[n] - q[n-1]||`` [m]."""
    return (q - q_prev).norm()


@ti.func
def box_margin(q_min: vec3, q_max: vec3, lo: vec3, hi: vec3) -> ti.f32:
    """Worst normalised slack of ``lo <= q <= hi`` (flight box) over waypoints spanning ``[q_min, q_max]``.

    The slack is monotone in q, so its minimum over the waypoints is reached at the per-axis extremes:
    one division per axis for the whole row instead of one per waypoint.
    """
    m = BIG
    for i in ti.static(range(3)):
        m = ti.min(m, relaxed(q_max[i], hi[i]), (q_min[i] - lo[i]) / ti.max(1.0, ti.abs(lo[i])))
    return m


@ti.func
def bounds_margin(
    tau_min: ti.f32,
    tau_max: ti.f32,
    Pu_min: ti.f32,
    Pu_top: ti.f32,
    Ps_min: ti.f32,
    Ps_top: ti.f32,
    PuPs_top: ti.f32,
    Pu_max: ti.f32,
    Ps_max: ti.f32,
    P_max: ti.f32,
) -> ti.f32:
    """Worst normalised slack of (29h) ``0 <= tau <= 1`` and the (29e) power bounds over all slots,
    from the per-row extremes of tau, Pu, Ps and Pu + Ps (the slacks are monotone in each)."""
    return ti.min(
        relaxed(tau_max, 1.0),
        tau_min,
        relaxed(Pu_top, Pu_max),
        Pu_min,
        relaxed(Ps_top, Ps_max),
        Ps_min,
        relaxed(PuPs_top, P_max),
    )


# ---------------------------------------------------------------------- the parameter row, read once
Model = ti.types.struct(
    B=ti.f32,
    theta=ti.f32,
    alpha=ti.f32,
    eta_w0=ti.f32,
    gain=ti.f32,
    dt=ti.f32,
    Pb=ti.f32,
    harvest=ti.f32,
    fly=vec6,
    Ws=vec3,
    Wd=vec3,
    lo=vec3,
    hi=vec3,
    qI=vec3,
    qF=vec3,
    step_max=ti.f32,
    Pu_max=ti.f32,
    Ps_max=ti.f32,
    P_max=ti.f32,
    S=ti.f32,
    c_r=ti.f32,
    E0=ti.f32,
    penalty=ti.f32,
    tol=ti.f32,
)
"""One parameter row (:mod:`kernels.params`) as every Taichi kernel reads it: the scalars of (7), (9), (21),
(22) and (29b)-(29h) with the per-row products folded (``eta_w0 = eta w0``, ``harvest = mu dt w0 P_WPT``,
``fly`` = :func:`flight_coefficients`), the flight box ``lo``/``hi`` and the UAV's end points ``qI``/``qF``."""


@ti.func
def model(params: ti.template(), p: ti.i32, energy_scale: ti.f32) -> Model:
    """Parameter row ``p`` of ``params`` as a :data:`Model`; ``energy_scale`` multiplies the flight energy (9)
    (``flight_energy_scale`` in (29d), 1 for the reported per-slot values)."""
    dt = params[p, C_DT]
    return Model(
        B=params[p, C_B],
        theta=params[p, C_THETA],
        alpha=params[p, C_ALPHA],
        eta_w0=params[p, C_ETA] * params[p, C_W0],
        gain=params[p, C_GAIN],
        dt=dt,
        Pb=params[p, C_PB],
        harvest=params[p, C_MU] * dt * params[p, C_W0] * params[p, C_PWPT],
        fly=flight_coefficients(
            energy_scale,
            dt,
            params[p, C_P0],
            params[p, C_P1],
            params[p, C_K1],
            params[p, C_K2],
            params[p, C_K3],
        ),
        Ws=point(params, p, C_WS),
        Wd=point(params, p, C_WD),
        lo=point(params, p, C_LO),
        hi=point(params, p, C_HI),
        qI=point(params, p, C_QI),
        qF=point(params, p, C_QF),
        step_max=params[p, C_STEP],
        Pu_max=params[p, C_PUMAX],
        Ps_max=params[p, C_PSMAX],
        P_max=params[p, C_PMAX],
        S=params[p, C_S],
        c_r=params[p, C_CR],
        E0=params[p, C_E0],
        penalty=params[p, C_PEN],
        tol=params[p, C_TOL],
    )


Slot = ti.types.struct(D=ti.f32, Ru=ti.f32, Rd=ti.f32, E_fly=ti.f32, E_tx=ti.f32, E_h=ti.f32)
"""The per-slot quantities of MODEL.md section 4: step [m], rates [bit/s], energies [J]."""


@ti.func
def slot(m: Model, q_prev: vec3, q: vec3, tau: ti.f32, Pu: ti.f32, Ps: ti.f32) -> Slot:
    """The slot from waypoint ``q_prev`` to ``q`` with ``(tau, Pu, Ps)``: ``D``, ``Ru`` (21), ``Rd`` (22),
    ``E_fly`` (9) (scaled as ``m.fly``), ``E_tx`` and ``E_h`` (7). Transcendentals: a ``pow`` per path gain
    (from the squared distance, no square root), a log per rate, and the three square roots of D and the
    induced power; the row's constants come from ``m``, read once per row."""
    d2 = distances(q, m.Ws, m.Wd)
    g_su = path_gain(d2[0], m.alpha)
    g_du = path_gain(d2[1], m.alpha)
    D = step_lengths(q_prev, q)
    return Slot(
        D=D,
        Ru=uplink_rate(m.B, m.theta, Ps, g_su),
        Rd=sink_rate(m.B, m.theta, m.eta_w0, m.gain, Ps, Pu, g_su, g_du),
        E_fly=flight_energy(D, m.fly),
        E_tx=radio_energy(tau, m.dt, m.Pb, Pu),
        E_h=harvested_energy(tau, g_su, m.harvest),
    )


Row = ti.types.struct(
    rd=ti.f32,
    ru=ti.f32,
    spent=ti.f32,
    gained=ti.f32,
    m_energy=ti.f32,
    first=ti.i32,
    D_max=ti.f32,
    q_min=vec3,
    q_max=vec3,
    r_min=vec3,
    r_max=vec3,
    PuPs_max=ti.f32,
)
"""A row's running sums after the slots added so far (:func:`row_start`, :func:`row_add`): ``rd = sum tau Rd``
(F / dt), ``ru = sum tau Ru`` (U / dt), energy spent and gained (E0 + harvest) [J] of (29d), its worst slack
and first failing slot (1-based, -1: none), and the extremes of D, the waypoints (the first included),
``(tau, Pu, Ps)`` and ``Pu + Ps`` that its margins need."""


@ti.func
def row_start(m: Model, q0: vec3) -> Row:
    """A row before its first slot, from its first waypoint ``q0``."""
    return Row(
        rd=0.0,
        ru=0.0,
        spent=0.0,
        gained=m.E0,
        m_energy=BIG,
        first=-1,
        D_max=0.0,
        q_min=q0,
        q_max=q0,
        r_min=vec3(BIG),
        r_max=vec3(-BIG),
        PuPs_max=-BIG,
    )


@ti.func
def row_add(r: Row, m: Model, n: ti.i32, q_prev: vec3, q: vec3, tau: ti.f32, Pu: ti.f32, Ps: ti.f32) -> Row:
    """``r`` after slot ``n`` (0-based) from ``q_prev`` to ``q``: (29d) is checked on the sums so far."""
    s = slot(m, q_prev, q, tau, Pu, Ps)
    spent = r.spent + (s.E_fly + s.E_tx)
    gained = r.gained + s.E_h
    slack = relaxed(spent, gained)
    first = r.first
    if slack < -m.tol and first < 0:
        first = n + 1
    radio = vec3(tau, Pu, Ps)
    return Row(
        rd=r.rd + tau * s.Rd,
        ru=r.ru + tau * s.Ru,
        spent=spent,
        gained=gained,
        m_energy=ti.min(r.m_energy, slack),
        first=first,
        D_max=ti.max(r.D_max, s.D),
        q_min=ti.min(r.q_min, q),
        q_max=ti.max(r.q_max, q),
        r_min=ti.min(r.r_min, radio),
        r_max=ti.max(r.r_max, radio),
        PuPs_max=ti.max(r.PuPs_max, Pu + Ps),
    )


Margins = ti.types.struct(
    F=ti.f32,
    U=ti.f32,
    speed=ti.f32,
    end=ti.f32,
    box=ti.f32,
    bounds=ti.f32,
    energy=ti.f32,
    b29=ti.f32,
    c29=ti.f32,
)
"""A row's objective F and uplink U [bit] and its constraint margins (MODEL.md section 5): speed (29f), end
points (29g), box, bounds (29e), (29h), energy (29d), (29b), (29c)."""


@ti.func
def margins(
    m: Model, rd: ti.f32, ru: ti.f32, speed: ti.f32, end: ti.f32, box: ti.f32, bounds: ti.f32, energy: ti.f32
) -> Margins:
    """:data:`Margins` from the sums ``rd = sum tau Rd``, ``ru = sum tau Ru`` and the other margins."""
    F = m.dt * rd
    U = m.dt * ru
    return Margins(
        F=F,
        U=U,
        speed=speed,
        end=end,
        box=box,
        bounds=bounds,
        energy=energy,
        b29=relaxed(F, U + m.c_r * m.S),
        c29=relaxed(m.S, F),
    )


@ti.func
def end_margin(m: Model, q0: vec3, qN: vec3) -> ti.f32:
    """Margin of the fixed end points (29g): minus the larger distance from ``qI``, ``qF`` [m]."""
    return -ti.max((q0 - m.qI).norm(), (qN - m.qF).norm())


@ti.func
def row_margins(r: Row, m: Model, q0: vec3, qN: vec3) -> Margins:
    """The :data:`Margins` of a whole row (first and last waypoints ``q0``, ``qN``); each slack of speed,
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


@ti.func
def hard_margin(g: Margins) -> ti.f32:
    """The worst margin of the hard constraints (GA_HARD: speed, end points, box, bounds, (29d), (29b))."""
    return ti.min(ti.min(ti.min(g.speed, g.end), ti.min(g.box, g.bounds)), ti.min(g.energy, g.b29))


@ti.func
def ga_fitness(g: Margins, m: Model) -> ti.f32:
    """GA fitness (MODEL.md section 6): 0 unless every hard constraint holds, ``penalty F`` when only (29c)
    fails, else ``F``."""
    fit = 0.0
    if hard_margin(g) >= -m.tol:
        fit = g.F
        if g.c29 < -m.tol:
            fit = m.penalty * g.F
    return fit


# ---------------------------------------------------------------------- sections 5-6
@ti.kernel
def fitness_kernel(
    params: f32_2d,
    row_param: i32_1d,
    x: f32_2d,
    y: f32_2d,
    z: f32_2d,
    tau: f32_2d,
    Pu: f32_2d,
    Ps: f32_2d,
    # outputs
    fitness: f32_1d,
    throughput: f32_1d,
    uplink: f32_1d,
    margins_out: f32_2d,
    first_violation: i32_1d,
):
    """Objective, uplink sum, the 7 constraint margins, first (29d) violation and GA fitness of every row."""
    for r in range(row_param.shape[0]):
        p = row_param[r]
        m = model(params, p, params[p, C_FES])
        q_prev = waypoint(x, y, z, 0, r)
        acc = row_start(m, q_prev)
        for n in range(tau.shape[0]):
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


@ti.kernel
def slots_kernel(
    params: f32_2d,
    row_param: i32_1d,
    x: f32_2d,
    y: f32_2d,
    z: f32_2d,
    tau: f32_2d,
    Pu: f32_2d,
    Ps: f32_2d,
    # outputs
    D_out: f32_2d,
    Ru_out: f32_2d,
    Rd_out: f32_2d,
    E_fly_out: f32_2d,
    E_tx_out: f32_2d,
    E_h_out: f32_2d,
):
    """Per-slot D, Ru, Rd, E_fly (unscaled), E_tx, E_h of every row (what ``Evaluation`` reports)."""
    for r in range(row_param.shape[0]):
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
@ti.func
def dts_closed_form(
    Ru: ti.f32,
    Rd: ti.f32,
    X1: ti.f32,
    E_fly: ti.f32,
    c_r_S: ti.f32,
    N_dt: ti.f32,
    dt: ti.f32,
    Pb: ti.f32,
    Pu: ti.f32,
) -> ti.f32:
    """Theorem 1: ``c_r S / (N dt (Rd - Ru))`` if ``Rd > Ru`` else ``(X1 - E_fly) / (X1 + dt (Pb + Pu))``.

    ``E_fly`` is already scaled by ``flight_energy_scale``; ``X1 = mu dt w0 P_WPT dsu^-alpha`` [J].
    """
    gap = Rd - Ru
    value = (X1 - E_fly) / (X1 + dt * (Pb + Pu))
    if gap > 0.0:
        value = c_r_S / (N_dt * gap)
    return value


@ti.func
def safeguard(tau: ti.f32, low: ti.f32, high: ti.f32) -> ti.f32:
    """``tau >= 1`` -> ``high``, ``tau <= 0`` -> ``low``, else ``tau`` (MODEL.md section 7)."""
    value = tau
    if tau >= 1.0:
        value = high
    elif tau <= 0.0:
        value = low
    return value


@ti.kernel
def dts_kernel(
    params: f32_2d,
    row_param: i32_1d,
    x: f32_2d,
    y: f32_2d,
    z: f32_2d,
    Pu: f32_2d,
    Ps: f32_2d,
    low: ti.f32,
    high: ti.f32,
    # outputs
    tau: f32_2d,
):
    """Closed-form DTS ratio of every slot of every row, with the safeguard, written into ``tau``."""
    for r in range(row_param.shape[0]):
        p = row_param[r]
        m = model(params, p, params[p, C_FES])
        N = tau.shape[0]
        c_r_S = m.c_r * m.S
        N_dt = ti.cast(N, ti.f32) * m.dt
        q_prev = waypoint(x, y, z, 0, r)
        for n in range(N):
            q = waypoint(x, y, z, n + 1, r)
            s = slot(m, q_prev, q, 0.0, Pu[n, r], Ps[n, r])  # at tau = 0, E_h is X1
            value = dts_closed_form(s.Ru, s.Rd, s.E_h, s.E_fly, c_r_S, N_dt, m.dt, m.Pb, Pu[n, r])
            tau[n, r] = safeguard(value, low, high)
            q_prev = q


# ---------------------------------------------------------------------- host side
def init_taichi(device: str) -> None:
    """``ti.init`` once per process for ``device`` ("cpu" or "cuda"), with the offline kernel cache.

    Raises
    ------
    BackendUnavailableError
        no CUDA device for "cuda", or Taichi already initialised for the other arch in this process.
    """
    global _ARCH
    if _ARCH == device:
        return
    if _ARCH is not None:
        raise BackendUnavailableError(
            f"backend 'taichi' is already initialised for device {_ARCH!r} in this process and ti.init is "
            f"process-global; use device {_ARCH!r} or start a new process for {device!r}"
        )
    # Taichi reads the cache path from this variable (a ti.init argument would warn when it is set too)
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = str(kernel_cache_dir("taichi"))
    with contextlib.redirect_stdout(io.StringIO()):  # drops "[Taichi] Starting on arch=..."
        ti.init(
            arch=ti.cuda if device == "cuda" else ti.cpu,
            default_fp=ti.f32,
            default_ip=ti.i32,
            offline_cache=True,
            log_level=ti.WARN,
        )
    arch = ti.lang.impl.current_cfg().arch
    if device == "cuda" and arch != ti.cuda:
        ti.reset()
        raise BackendUnavailableError(
            f"backend 'taichi' sees no CUDA device (Taichi fell back to {arch.name}); "
            f"available devices: {', '.join(available_devices())}"
        )
    _ARCH = device


def available_devices() -> list[str]:
    """Devices Taichi can run on here: always "cpu", plus "cuda" where a CUDA driver and GPU respond."""
    devices = ["cpu"]
    if _ARCH == "cuda" or cuda_present():
        devices.append("cuda")
    return devices


class TaichiBackend(DeviceBackendBase):
    """``get_backend("taichi", device)``: float32 Taichi kernels on ``cpu`` or ``cuda`` (one arch per process)."""

    name = "taichi"
    kernels: ClassVar[dict] = {"fitness": fitness_kernel, "slots": slots_kernel, "dts": dts_kernel}
    available_devices = staticmethod(available_devices)

    def __init__(self, device: str = "cpu") -> None:
        self._check_device(device, cuda_seen=_ARCH == "cuda" or cuda_present())
        init_taichi(device)
        version = ti.__version__ if isinstance(ti.__version__, str) else ".".join(map(str, ti.__version__))
        super().__init__(device, ti.lang.impl.current_cfg().arch.name, version)

    def allocate(self, shape: tuple[int, ...], dtype: str) -> ti.Ndarray:
        """A zeroed device array (``dtype`` "float32" or "int32")."""
        return ti.ndarray(ti.i32 if dtype == "int32" else ti.f32, shape)

    def upload(self, arr: ti.Ndarray, values: np.ndarray) -> None:
        """Copy host ``values`` into ``arr``."""
        arr.from_numpy(values)

    def download(self, arr: ti.Ndarray) -> np.ndarray:
        """A host copy of ``arr``, never a view."""
        return arr.to_numpy()

    def _launch(self, kernel, batch: Batch, inputs: list, outputs: list) -> None:
        kernel(*inputs, *outputs)

    def synchronize(self) -> None:
        """Wait for every launch."""
        ti.sync()
