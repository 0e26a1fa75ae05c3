"""The host side of the Warp and Taichi backends, written once: batches, uploads, launches, host-array calls.

:class:`DeviceBackendBase` implements :class:`~kernels.protocol.DeviceBackend` over the batch layout of
:mod:`kernels.layout`. A backend module keeps its kernels and its runtime start-up, and supplies
``kernels`` (``{"fitness", "slots", "dts"}`` -> kernel), ``available_devices()``, ``_launch(kernel,
batch, inputs, outputs)`` (over the ``batch.R`` rows), ``synchronize()`` and the public device-array
layer that the GA engines use too: ``allocate(shape, dtype)`` (zeroed device array, "float32" or
"int32"), ``upload(arr, values)`` and ``download(arr)`` (a host copy, never a view).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from skycache.errors import BackendUnavailableError, ShapeError
from skycache.evaluation import TOL, Evaluation, check_bounds, check_inputs
from skycache.kernels import layout
from skycache.kernels.layout import Batch
from skycache.kernels.params import COL, K
from skycache.kernels.registry import DEVICES
from skycache.scenario import Scenario


class DeviceBackendBase(ABC):
    """A float32 backend with device-resident batches; ``device_name`` and ``version`` (of warp-lang or
    taichi) describe it, ``jit_seconds`` is the time of its first, compiling launches (None before)."""

    name: str
    dtype = "float32"
    tol = TOL["float32"]
    kernels: dict[str, Any]

    def __init__(self, device: str, device_name: str, version: str) -> None:
        self.device, self.device_name, self.version = device, device_name, version
        self.jit_seconds: float | None = None
        self._eval_batch: Batch | None = None

    @classmethod
    def _check_device(cls, device: str, cuda_seen: bool) -> None:
        """Refuse a device other than "cpu"/"cuda", and "cuda" where ``cuda_seen`` is False (one-line errors)."""
        if device in DEVICES and (device == "cpu" or cuda_seen):
            return
        problem = f"has no device {device!r}" if device not in DEVICES else "sees no CUDA device"
        raise BackendUnavailableError(
            f"backend {cls.name!r} {problem}; available devices: {', '.join(cls.available_devices())}"
        )

    # hooks, documented in the module docstring
    @staticmethod
    @abstractmethod
    def available_devices() -> list[str]: ...
    @abstractmethod
    def allocate(self, shape: tuple[int, ...], dtype: str) -> Any:
        """A zeroed device array of ``shape``; ``dtype`` is "float32" or "int32"."""

    @abstractmethod
    def upload(self, arr: Any, values: np.ndarray) -> None:
        """Copy host ``values`` (same shape and dtype) into the device array ``arr``."""

    @abstractmethod
    def download(self, arr: Any) -> np.ndarray:
        """A host copy of the device array ``arr`` (synchronises); never a view that later launches overwrite."""

    @abstractmethod
    def _launch(self, kernel: Any, batch: Batch, inputs: list, outputs: list) -> None: ...
    @abstractmethod
    def synchronize(self) -> None: ...

    # ------------------------------------------------------------------ device-resident API
    def new_batch(self, params: np.ndarray, row_param: np.ndarray, N: int, per_slot: bool = False) -> Batch:
        """Allocate every field on the device and copy ``params``/``row_param`` in; the first batch of a
        backend object compiles (or loads from the kernel cache) the kernels first."""
        if self.jit_seconds is None:
            self._warm_up()
        return self._batch(params, row_param, N, per_slot)

    def _batch(self, params: np.ndarray, row_param: np.ndarray, N: int, per_slot: bool) -> Batch:
        """:meth:`new_batch` without the warm-up."""
        params32, row_param32 = layout.check_batch_spec(params, row_param, N)
        R, N = row_param32.size, int(N)
        fields = {
            name: self.allocate(shape, dtype)
            for name, (shape, dtype) in layout.field_shapes(R, N, params32.shape[0], per_slot).items()
        }
        self.upload(fields["params"], params32)
        self.upload(fields["row_param"], row_param32)
        return Batch(R, N, fields)

    def load(self, batch: Batch, q, tau, Pu, Ps) -> None:
        """Copy host ``q (R, N+1, 3)`` [m] and ``tau, Pu, Ps (R, N)`` into the batch (slot-major)."""
        for name, arr in layout.slot_major(batch.R, batch.N, q, tau, Pu, Ps).items():
            self.upload(batch.fields[name], arr)

    def run_fitness(self, batch: Batch) -> None:
        """Launch ``fitness_kernel`` (asynchronous on CUDA; call :meth:`synchronize` before timing)."""
        self._run("fitness", batch, layout.FITNESS_INPUTS, layout.OUTPUT_FIELDS)

    def run_slots(self, batch: Batch) -> None:
        """Launch ``slots_kernel`` into the per-slot fields (needs ``new_batch(..., per_slot=True)``)."""
        if "Ru" not in batch.fields:
            raise ShapeError("run_slots needs a batch created with new_batch(..., per_slot=True)")
        self._run("slots", batch, layout.FITNESS_INPUTS, layout.SLOT_FIELDS)

    def run_dts(self, batch: Batch, bounds: tuple[float, float] = (0.1, 0.9)) -> None:
        """Launch ``dts_kernel``: overwrite ``batch.tau`` with the closed-form DTS ratios (Theorem 1)."""
        self._run("dts", batch, layout.DTS_INPUTS, ("tau",), float(bounds[0]), float(bounds[1]))

    def _run(
        self, kernel: str, batch: Batch, inputs: tuple[str, ...], outputs: tuple[str, ...], *scalars
    ) -> None:
        """Launch ``kernels[kernel]`` on the named input fields, then ``scalars``, then the named output fields."""
        f = batch.fields
        self._launch(
            self.kernels[kernel], batch, [*(f[k] for k in inputs), *scalars], [f[k] for k in outputs]
        )

    def to_numpy(self, batch: Batch, field_name: str) -> np.ndarray:
        """Host copy of one batch field (synchronises); never a view of device memory."""
        if field_name not in batch.fields:
            raise ShapeError(f"batch has no field {field_name!r}; fields: {', '.join(batch.fields)}")
        return self.download(batch.fields[field_name])

    def _warm_up(self) -> None:
        """Compile (or load from the kernel cache) the kernels on a 1-row batch, timed into ``jit_seconds``;
        both DSLs specialise a kernel on array dtype and ndim, not shape, so later batches reuse them."""
        params = np.zeros((1, K), dtype=np.float32)
        params[0, COL["dt"]] = 1.0
        tiny = self._batch(params, np.zeros(1, dtype=np.int32), 1, per_slot=True)
        start = time.perf_counter()
        self.run_fitness(tiny)
        self.run_slots(tiny)
        self.run_dts(tiny)
        self.synchronize()
        self.jit_seconds = time.perf_counter() - start

    # ------------------------------------------------------------------ host-array API
    def evaluate(self, sc: Scenario, q, tau, Pu, Ps) -> Evaluation:
        """:func:`kernels.numpy_backend.evaluate` in float32 on the device; same ``Evaluation`` fields."""
        lead, batch = self._host_batch(sc, *check_inputs(sc, q, tau, Pu, Ps))
        self.run_fitness(batch)
        self.run_slots(batch)
        out = {k: self.to_numpy(batch, k) for k in (*layout.OUTPUT_FIELDS, *layout.SLOT_FIELDS)}
        return layout.assemble_evaluation(sc, lead, out, self.tol, self.name, self.device)

    def dts_closed_form(
        self, sc: Scenario, q, Pu, Ps, bounds: tuple[float, float] = (0.1, 0.9)
    ) -> np.ndarray:
        """:func:`kernels.numpy_backend.dts_closed_form` in float32 on the device; ``tau (..., M, N)``."""
        lead, batch = self._host_batch(sc, *check_inputs(sc, q, np.zeros(np.shape(Pu)), Pu, Ps))
        self.run_dts(batch, check_bounds(bounds))
        return self.to_numpy(batch, "tau").T.reshape(*lead, sc.M, sc.N)

    def _host_batch(self, sc: Scenario, q, tau, Pu, Ps) -> tuple[tuple[int, ...], Batch]:
        """Checked ``(*lead, M, ...)`` arrays loaded into a per-slot batch, which is reused while R, N and the
        parameter-row count stay the same; returns ``(lead, batch)``."""
        lead, params, row_param, *rows = layout.population_rows(sc, q, tau, Pu, Ps)
        b = self._eval_batch
        if b is None or b.R != row_param.size or b.N != sc.N or b.params.shape[0] != params.shape[0]:
            b = self._eval_batch = self.new_batch(params, row_param, sc.N, per_slot=True)
        else:
            self.upload(b.params, params.astype(np.float32))
            self.upload(b.row_param, row_param)
        self.load(b, *rows)
        return lead, b

    def __repr__(self) -> str:
        return f"{type(self).__name__}(device={self.device!r}, dtype={self.dtype!r})"
