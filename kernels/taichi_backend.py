r"""Taichi backend (float32, CPU or CUDA): the model of MODEL.md as Taichi kernels.

It mirrors :mod:`kernels.warp_backend` line for line (docs/kernels.md): one ``@ti.func`` per formula,
composed by ``fitness_kernel``, ``slots_kernel`` and ``dts_kernel``, whose outermost loop (over rows) runs in
parallel while each row walks its slots serially. The host side is :class:`kernels.device.DeviceBackendBase`.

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
    """``d^-alpha = exp(-alpha/2 log d^2)`` from the squared distance (linear domain)."""
    return ti.exp(-0.5 * alpha * ti.log(d2))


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
    margins: f32_2d,
    first_violation: i32_1d,
):
    """Objective, uplink sum, the 7 constraint margins, first (29d) violation and GA fitness of every row."""
    for r in range(row_param.shape[0]):
        p = row_param[r]
        N = tau.shape[0]
        B = params[p, C_B]
        theta = params[p, C_THETA]
        alpha = params[p, C_ALPHA]
        eta_w0 = params[p, C_ETA] * params[p, C_W0]
        gain = params[p, C_GAIN]
        dt = params[p, C_DT]
        Pb = params[p, C_PB]
        harvest = params[p, C_MU] * dt * params[p, C_W0] * params[p, C_PWPT]
        fly = flight_coefficients(
            params[p, C_FES],
            dt,
            params[p, C_P0],
            params[p, C_P1],
            params[p, C_K1],
            params[p, C_K2],
            params[p, C_K3],
        )
        step_max = params[p, C_STEP]
        Pu_max = params[p, C_PUMAX]
        Ps_max = params[p, C_PSMAX]
        P_max = params[p, C_PMAX]
        tol = params[p, C_TOL]
        Ws = point(params, p, C_WS)
        Wd = point(params, p, C_WD)
        lo = point(params, p, C_LO)
        hi = point(params, p, C_HI)

        q_prev = waypoint(x, y, z, 0, r)
        m_end = -ti.max(
            (q_prev - point(params, p, C_QI)).norm(),
            (waypoint(x, y, z, N, r) - point(params, p, C_QF)).norm(),
        )
        q_min = q_prev
        q_max = q_prev
        D_max = 0.0
        tau_min = BIG
        tau_max = -BIG
        Pu_min = BIG
        Pu_top = -BIG
        Ps_min = BIG
        Ps_top = -BIG
        PuPs_top = -BIG
        m_energy = BIG
        first = -1
        sum_tau_Rd = 0.0  # F / dt
        sum_tau_Ru = 0.0  # U / dt
        spent = 0.0
        gained = params[p, C_E0]
        for n in range(N):
            q = waypoint(x, y, z, n + 1, r)
            t = tau[n, r]
            pu = Pu[n, r]
            ps = Ps[n, r]
            d2 = distances(q, Ws, Wd)
            g_su = path_gain(d2[0], alpha)
            g_du = path_gain(d2[1], alpha)
            D = step_lengths(q_prev, q)
            sum_tau_Rd += t * sink_rate(B, theta, eta_w0, gain, ps, pu, g_su, g_du)
            sum_tau_Ru += t * uplink_rate(B, theta, ps, g_su)
            spent += flight_energy(D, fly) + radio_energy(t, dt, Pb, pu)
            gained += harvested_energy(t, g_su, harvest)
            slack = relaxed(spent, gained)
            if slack < -tol and first < 0:
                first = n + 1
            m_energy = ti.min(m_energy, slack)
            D_max = ti.max(D_max, D)
            tau_min = ti.min(tau_min, t)
            tau_max = ti.max(tau_max, t)
            Pu_min = ti.min(Pu_min, pu)
            Pu_top = ti.max(Pu_top, pu)
            Ps_min = ti.min(Ps_min, ps)
            Ps_top = ti.max(Ps_top, ps)
            PuPs_top = ti.max(PuPs_top, pu + ps)
            q_min = ti.min(q_min, q)
            q_max = ti.max(q_max, q)
            q_prev = q

        F = dt * sum_tau_Rd
        U = dt * sum_tau_Ru
        m_speed = relaxed(D_max, step_max)
        m_box = box_margin(q_min, q_max, lo, hi)
        m_bounds = bounds_margin(
            tau_min, tau_max, Pu_min, Pu_top, Ps_min, Ps_top, PuPs_top, Pu_max, Ps_max, P_max
        )

        S = params[p, C_S]
        m_29b = relaxed(F, U + params[p, C_CR] * S)
        m_29c = relaxed(S, F)
        hard = ti.min(m_speed, m_end, m_box, m_bounds, m_energy, m_29b)
        fit = 0.0
        if hard >= -tol:
            fit = F
            if m_29c < -tol:
                fit = params[p, C_PEN] * F
        margins[0, r] = m_speed
        margins[1, r] = m_end
        margins[2, r] = m_box
        margins[3, r] = m_bounds
        margins[4, r] = m_energy
        margins[5, r] = m_29b
        margins[6, r] = m_29c
        throughput[r] = F
        uplink[r] = U
        fitness[r] = fit
        first_violation[r] = first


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
        p = row_param[r]
        alpha = params[p, C_ALPHA]
        dt = params[p, C_DT]
        harvest = params[p, C_MU] * dt * params[p, C_W0] * params[p, C_PWPT]
        fly = flight_coefficients(
            1.0, dt, params[p, C_P0], params[p, C_P1], params[p, C_K1], params[p, C_K2], params[p, C_K3]
        )
        Ws = point(params, p, C_WS)
        Wd = point(params, p, C_WD)
        q_prev = waypoint(x, y, z, 0, r)
        for n in range(tau.shape[0]):
            q = waypoint(x, y, z, n + 1, r)
            d2 = distances(q, Ws, Wd)
            g_su = path_gain(d2[0], alpha)
            g_du = path_gain(d2[1], alpha)
            D = step_lengths(q_prev, q)
            D_out[n, r] = D
            Ru_out[n, r] = uplink_rate(params[p, C_B], params[p, C_THETA], Ps[n, r], g_su)
            Rd_out[n, r] = sink_rate(
                params[p, C_B],
                params[p, C_THETA],
                params[p, C_ETA] * params[p, C_W0],
                params[p, C_GAIN],
                Ps[n, r],
                Pu[n, r],
                g_su,
                g_du,
            )
            E_fly_out[n, r] = flight_energy(D, fly)
            E_tx_out[n, r] = radio_energy(tau[n, r], dt, params[p, C_PB], Pu[n, r])
            E_h_out[n, r] = harvested_energy(tau[n, r], g_su, harvest)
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
        N = tau.shape[0]
        B = params[p, C_B]
        theta = params[p, C_THETA]
        alpha = params[p, C_ALPHA]
        dt = params[p, C_DT]
        harvest = params[p, C_MU] * dt * params[p, C_W0] * params[p, C_PWPT]
        c_r_S = params[p, C_CR] * params[p, C_S]
        N_dt = ti.cast(N, ti.f32) * dt
        fly = flight_coefficients(
            params[p, C_FES],
            dt,
            params[p, C_P0],
            params[p, C_P1],
            params[p, C_K1],
            params[p, C_K2],
            params[p, C_K3],
        )
        Ws = point(params, p, C_WS)
        Wd = point(params, p, C_WD)
        q_prev = waypoint(x, y, z, 0, r)
        for n in range(N):
            q = waypoint(x, y, z, n + 1, r)
            d2 = distances(q, Ws, Wd)
            g_su = path_gain(d2[0], alpha)
            g_du = path_gain(d2[1], alpha)
            Ru = uplink_rate(B, theta, Ps[n, r], g_su)
            Rd = sink_rate(
                B,
                theta,
                params[p, C_ETA] * params[p, C_W0],
                params[p, C_GAIN],
                Ps[n, r],
                Pu[n, r],
                g_su,
                g_du,
            )
            E_fly = flight_energy(step_lengths(q_prev, q), fly)
            value = dts_closed_form(Ru, Rd, harvest * g_su, E_fly, c_r_S, N_dt, dt, params[p, C_PB], Pu[n, r])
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
