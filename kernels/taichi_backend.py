r"""Taichi backend (float32, CPU or CUDA): the model of MODEL.md as Taichi kernels.

The model's functions are :mod:`kernels.device_model`, written once for Warp and Taichi and built here as
``@ti.func`` s (:data:`dm`, from :data:`NAMESPACE`: Taichi's math, vectors and structs); this module adds
only what is Taichi's: ``length``/``length_sq``/``float_bits`` as Taichi writes them, and the three kernels
(``fitness_kernel``, ``slots_kernel``, ``dts_kernel``), whose outermost loop (over rows) runs in parallel
while each row walks its slots serially (docs/kernels.md). The host side is :class:`kernels.device.DeviceBackendBase`.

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
from skycache.kernels import dsl
from skycache.kernels.device import DeviceBackendBase
from skycache.kernels.jit_cache import kernel_cache_dir
from skycache.kernels.layout import Batch
from skycache.kernels.registry import cuda_present

f32_1d = ti.types.ndarray(dtype=ti.f32, ndim=1)
f32_2d = ti.types.ndarray(dtype=ti.f32, ndim=2)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
vec2, vec3 = ti.math.vec2, ti.math.vec3

_ARCH: str | None = None
"""Arch ("cpu" / "cuda") Taichi was initialised with in this process, None before."""


@ti.func
def length(v: vec3) -> ti.f32:
    """``||v||``."""
    return v.norm()


@ti.func
def length_sq(v: vec3) -> ti.f32:
    """``v . v``."""
    return v.dot(v)


@ti.func
def float_bits(x: ti.f32) -> ti.i32:
    """The int32 bit pattern of float32 ``x``."""
    return ti.bit_cast(x, ti.i32)


def struct(name: str, fields: dict) -> ti.lang.struct.StructType:
    """A Taichi struct type with ``fields`` (name -> Taichi type); Taichi's structs carry no name."""
    return ti.types.struct(**fields)


NAMESPACE = dsl.Namespace(
    name="taichi",
    func=ti.func,
    struct=struct,
    f32=ti.f32,
    i32=ti.i32,
    vec2=vec2,
    vec3=vec3,
    vector=lambda n: ti.types.vector(n, ti.f32),
    table=ti.template(),
    column=ti.template(),
    ints=ti.template(),
    log2=ti.math.log2,
    pow=ti.pow,
    sqrt=ti.sqrt,
    abs=ti.abs,
    min=ti.min,
    max=ti.max,
    length=length,
    length_sq=length_sq,
    float_bits=float_bits,
)
"""What kernels/device_model.py takes from Taichi (arrays by ``ti.template()``)."""
dm = dsl.build(NAMESPACE)
"""The device model (:mod:`kernels.device_model`) as ``@ti.func`` s: ``dm.Model``, ``dm.slot``, ``dm.row_add``, ..."""


# ---------------------------------------------------------------------- the kernels: rows in parallel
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
    """:func:`kernels.device_model.fitness_row` of every row (sections 5-6)."""
    for r in range(row_param.shape[0]):
        dm.fitness_row(
            params,
            row_param,
            x,
            y,
            z,
            tau,
            Pu,
            Ps,
            fitness,
            throughput,
            uplink,
            margins_out,
            first_violation,
            r,
        )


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
    """:func:`kernels.device_model.slots_row` of every row (what ``Evaluation`` reports)."""
    for r in range(row_param.shape[0]):
        dm.slots_row(
            params, row_param, x, y, z, tau, Pu, Ps, D_out, Ru_out, Rd_out, E_fly_out, E_tx_out, E_h_out, r
        )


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
    """:func:`kernels.device_model.dts_row` of every row (section 7)."""
    for r in range(row_param.shape[0]):
        dm.dts_row(params, row_param, x, y, z, Pu, Ps, low, high, tau, r)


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
