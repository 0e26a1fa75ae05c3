"""The contracts of a backend: :class:`Backend` (host arrays, every backend) and :class:`DeviceBackend`
(batches that stay on the device: Warp and Taichi, through :class:`kernels.device.DeviceBackendBase`,
which documents each method). Both are ``runtime_checkable``: ``isinstance(be, Backend)``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from skycache.evaluation import Evaluation
from skycache.kernels.layout import Batch
from skycache.scenario import Scenario


@runtime_checkable
class Backend(Protocol):
    """The model of MODEL.md on host arrays ``q (..., M, N+1, 3)`` [m], ``tau, Pu, Ps (..., M, N)`` [-], [W].

    ``name`` is the registry name, ``device`` "cpu", "cuda" or "cuda:0", ``dtype`` "float64" or "float32".
    """

    name: str
    device: str
    dtype: str

    def evaluate(self, sc: Scenario, q, tau, Pu, Ps) -> Evaluation:
        """Objective, uplink sum, every constraint margin and flag, GA fitness (sections 4-6), axes ``(..., M)``."""

    def dts_closed_form(
        self, sc: Scenario, q, Pu, Ps, bounds: tuple[float, float] = (0.1, 0.9)
    ) -> np.ndarray:
        """Per-slot DTS ratio ``tau (..., M, N)``, Theorem 1 with the safeguard ``bounds`` (section 7)."""


@runtime_checkable
class DeviceBackend(Backend, Protocol):
    """A backend whose batches (layout: :mod:`kernels.layout`) stay on the device between launches: only
    ``load`` and ``to_numpy`` cross the boundary, ``run_*`` return at once and ``synchronize`` waits."""

    jit_seconds: float | None

    def new_batch(
        self, params: np.ndarray, row_param: np.ndarray, N: int, per_slot: bool = False
    ) -> Batch: ...
    def load(self, batch: Batch, q, tau, Pu, Ps) -> None: ...
    def run_fitness(self, batch: Batch) -> None: ...
    def run_slots(self, batch: Batch) -> None: ...
    def run_dts(self, batch: Batch, bounds: tuple[float, float] = (0.1, 0.9)) -> None: ...
    def synchronize(self) -> None: ...
    def to_numpy(self, batch: Batch, field_name: str) -> np.ndarray: ...
