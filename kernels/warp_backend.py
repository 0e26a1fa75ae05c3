r"""NVIDIA Warp backend (float32, CPU or CUDA): the model of MODEL.md as device kernels.

The model's functions are :mod:`kernels.device_model`, written once for Warp and Taichi and built here
as ``@wp.func`` s (:data:`dm`, from :data:`NAMESPACE`: Warp's math, vectors and structs); this module adds
only what is Warp's: the bit cast of :func:`float_bits`, the struct factory and the three kernels, one
thread per row: :func:`fitness_kernel` (objective, uplink sum, every margin, the first violated slot of
(29d), GA fitness), :func:`slots_kernel` (the per-slot values of an ``Evaluation``) and :func:`dts_kernel`
(Theorem 1 with its safeguard); docs/kernels.md explains the fast float32 forms. One thread walks
one row's slots serially ((29d) is a running sum). The host side is :class:`kernels.device.DeviceBackendBase`.

Warp runs a CPU kernel on one thread (its CPU launch is a serial loop over thread ids), so on the
CPU it competes with numpy's vectorised float64 on a single core.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import numpy as np
import warp as wp

from skycache.kernels import dsl, warp_math
from skycache.kernels.device import DeviceBackendBase
from skycache.kernels.jit_cache import NO_DRIVER, kernel_cache_dir, native_stderr_without
from skycache.kernels.layout import Batch

wp.set_module_options({"enable_backward": False})


@wp.func
def float_bits(x: float) -> int:
    """The int32 bit pattern of float32 ``x`` (Warp's ``cast`` reinterprets)."""
    return wp.cast(x, wp.int32)


def struct(name: str, fields: dict) -> type:
    """A ``@wp.struct`` named ``name`` with ``fields`` (name -> Warp type), in the module being built
    (:func:`kernels.dsl.building`)."""
    cls = type(
        name, (), {"__annotations__": dict(fields), "__qualname__": name, "__module__": dsl.building()}
    )
    return wp.struct(cls)


NAMESPACE = dsl.Namespace(
    name="warp",
    func=wp.func,
    struct=struct,
    f32=float,
    i32=int,
    vec2=wp.vec2,
    vec3=wp.vec3,
    vector=lambda n: wp.types.vector(length=n, dtype=float),
    table=wp.array2d(dtype=float),
    column=wp.array(dtype=float),
    ints=wp.array(dtype=wp.int32),
    log2=wp.log2,
    pow=wp.pow,
    sqrt=wp.sqrt,
    abs=wp.abs,
    min=wp.min,
    max=wp.max,
    length=wp.length,
    length_sq=wp.length_sq,
    float_bits=float_bits,
)
"""What kernels/device_model.py takes from Warp (float -> float32, int -> int32)."""
VECTOR_NAMESPACE = dataclasses.replace(NAMESPACE, name="warp_vector", log2=warp_math.log2, pow=warp_math.pow)
""":data:`NAMESPACE` with the ``log2`` and ``pow`` of :mod:`kernels.warp_math` (straight-line float32 arithmetic)
in place of libm's: the device model built from it (``skycache.kernels.device_model_warp_vector``) has no call in
its slot functions, so a CPU loop over independent slots vectorises (the GA engine's one-lane path,
:func:`ga.warp_engine.simd_margins`). The kernels here keep libm's functions: a row walked slot after slot
is a chain of dependent calls, where libm's table-driven ``powf`` is faster than the polynomials (Warp
fitness kernel on the CPU, 1e5 rows: 460 vs 693 ms, docs/kernels.md)."""
dm = dsl.build(NAMESPACE)
"""The device model (:mod:`kernels.device_model`) as ``@wp.func`` s: ``dm.Model``, ``dm.slot``, ``dm.row_add``, ..."""
wp.set_module_options({"enable_backward": False}, module=dm)


# ---------------------------------------------------------------------- the kernels: one thread per row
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
    """:func:`kernels.device_model.fitness_row` of row ``wp.tid()`` (sections 5-6)."""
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
        wp.tid(),
    )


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
    """:func:`kernels.device_model.slots_row` of row ``wp.tid()`` (what ``Evaluation`` reports)."""
    dm.slots_row(
        params, row_param, x, y, z, tau, Pu, Ps, D_out, Ru_out, Rd_out, E_fly_out, E_tx_out, E_h_out, wp.tid()
    )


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
    """:func:`kernels.device_model.dts_row` of row ``wp.tid()`` (section 7)."""
    dm.dts_row(params, row_param, x, y, z, Pu, Ps, low, high, tau, wp.tid())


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
