"""``get_backend(name, device)``: the one switch between the numpy, Warp and Taichi backends.

:data:`BACKENDS` is the one table of backends: what each one is (module and class), the package it
needs, the devices it runs on and the GA engine it has. :func:`check_target` is the one check of a
(backend, device) pair, used by :func:`get_backend`, the GA's engine factory and the solver registry;
:func:`check_names` its name check alone, for the solvers that only label a result with the pair.
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.util
from dataclasses import dataclass
from typing import Any

from skycache.errors import BackendUnavailableError
from skycache.kernels.protocol import Backend

DEVICES = ("cpu", "cuda")


@dataclass(frozen=True)
class BackendEntry:
    """One compute backend.

    Attributes
    ----------
    name : str                 "numpy", "warp", "taichi"
    module, cls : str          where its :class:`~skycache.kernels.protocol.Backend` class lives (imported on demand)
    requires : tuple[str, str] | None  (import name, PyPI distribution) of the package it needs beyond numpy
    devices : tuple[str, ...]  the devices it computes on
    ga_engine : tuple[str, str]  its GA engine: (module inside ``skycache.ga``, class), imported by the GA only
    """

    name: str
    module: str
    cls: str
    requires: tuple[str, str] | None
    devices: tuple[str, ...]
    ga_engine: tuple[str, str]

    def installed(self) -> bool:
        """True when the package it needs is installed (found without importing it)."""
        return self.requires is None or importlib.util.find_spec(self.requires[0]) is not None


BACKENDS: dict[str, BackendEntry] = {
    entry.name: entry
    for entry in (
        BackendEntry(
            "numpy",
            "skycache.kernels.numpy_backend",
            "NumpyBackend",
            None,
            ("cpu",),
            ("numpy_engine", "NumpyEngine"),
        ),
        BackendEntry(
            "warp",
            "skycache.kernels.warp_backend",
            "WarpBackend",
            ("warp", "warp-lang"),
            DEVICES,
            ("warp_engine", "WarpEngine"),
        ),
        BackendEntry(
            "taichi",
            "skycache.kernels.taichi_backend",
            "TaichiBackend",
            ("taichi", "taichi"),
            DEVICES,
            ("taichi_engine", "TaichiEngine"),
        ),
    )
}
"""Backend name -> :class:`BackendEntry`. Modules are imported only when asked for."""
PACKAGES: dict[str, tuple[str, str]] = {n: e.requires for n, e in BACKENDS.items() if e.requires}
"""Backend name -> (import name, PyPI distribution) of the package it needs beyond numpy (from :data:`BACKENDS`)."""


GPU_BACKENDS: tuple[str, ...] = tuple(n for n, e in BACKENDS.items() if "cuda" in e.devices)
"""The backends that compute on CUDA too (those with a device GA engine), from :data:`BACKENDS`."""


def check_names(name: str, device: str) -> BackendEntry:
    """The entry of backend ``name`` after checking only that ``name`` and ``device`` are known names
    (for a solver that uses the pair as a label of its result, as the NLP and BCD do).

    Raises
    ------
    BackendUnavailableError
        unknown name or device; the message lists the allowed ones.
    """
    if name not in BACKENDS:
        raise BackendUnavailableError(f"unknown backend {name!r}; available backends: {', '.join(BACKENDS)}")
    if device not in DEVICES:
        raise BackendUnavailableError(f"unknown device {device!r}; allowed devices: {', '.join(DEVICES)}")
    return BACKENDS[name]


def check_target(name: str, device: str) -> BackendEntry:
    """The entry of backend ``name`` after checking that it is known and installed and computes on ``device``.

    Raises
    ------
    BackendUnavailableError
        unknown name or device, a backend whose package is not installed, or a device it does not
        compute on; the message lists what is available.
    """
    entry = check_names(name, device)
    if not entry.installed():
        raise BackendUnavailableError(
            f"backend {name!r} needs {entry.requires[1]}: pip install {entry.requires[1]}; "
            f"available backends: {', '.join(available_backends())}"
        )
    if device not in entry.devices:
        others = [n for n, e in BACKENDS.items() if device in e.devices]
        raise BackendUnavailableError(
            f"backend {name!r} runs on {' and '.join(entry.devices)} only, got device {device!r}; "
            f"use --backend {' or '.join(others)} for {device}"
        )
    return entry


def get_backend(name: str = "numpy", device: str = "cpu", **options: Any) -> Backend:
    """The backend object ``name`` on ``device`` ("cpu" or "cuda"), checked by :func:`check_target`.

    Raises
    ------
    BackendUnavailableError
        unknown name, a backend whose package is not installed, or a device it cannot see;
        the message lists what is available.
    """
    entry = check_target(name, device)
    return getattr(importlib.import_module(entry.module), entry.cls)(device=device, **options)


def cuda_present() -> bool:
    """True when the CUDA driver loads and reports at least one GPU (imports neither Warp nor Taichi)."""
    try:
        lib = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return False
    count = ctypes.c_int(0)
    return lib.cuInit(0) == 0 and lib.cuDeviceGetCount(ctypes.byref(count)) == 0 and count.value > 0


def available_backends() -> list[str]:
    """Names of the backends whose package is installed (without importing the package)."""
    return [n for n, entry in BACKENDS.items() if entry.installed()]
