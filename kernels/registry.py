"""``get_backend(name, device)``: the one switch between the numpy, Warp and Taichi backends."""

from __future__ import annotations

import ctypes
import importlib
import importlib.util
from typing import Any

from skycache.errors import BackendUnavailableError
from skycache.kernels.protocol import Backend

BACKENDS: dict[str, tuple[str, str]] = {
    "numpy": ("skycache.kernels.numpy_backend", "NumpyBackend"),
    "warp": ("skycache.kernels.warp_backend", "WarpBackend"),
    "taichi": ("skycache.kernels.taichi_backend", "TaichiBackend"),
}
"""Backend name -> (module, class). Modules are imported only when asked for."""
PACKAGES: dict[str, tuple[str, str]] = {"warp": ("warp", "warp-lang"), "taichi": ("taichi", "taichi")}
"""Backend name -> (import name, PyPI distribution) of the package it needs beyond numpy."""
DEVICES = ("cpu", "cuda")


def get_backend(name: str = "numpy", device: str = "cpu", **options: Any) -> Backend:
    """The backend object ``name`` on ``device`` ("cpu" or "cuda").

    Raises
    ------
    BackendUnavailableError
        unknown name, a backend whose package is not installed, or a device it cannot see;
        the message lists what is available.
    """
    if name not in BACKENDS:
        raise BackendUnavailableError(f"unknown backend {name!r}; available backends: {', '.join(BACKENDS)}")
    if device not in DEVICES:
        raise BackendUnavailableError(f"unknown device {device!r}; allowed devices: {', '.join(DEVICES)}")
    if name not in available_backends():
        raise BackendUnavailableError(
            f"backend {name!r} needs {PACKAGES[name][1]}: pip install {PACKAGES[name][1]}; "
            f"available backends: {', '.join(available_backends())}"
        )
    module, cls = BACKENDS[name]
    return getattr(importlib.import_module(module), cls)(device=device, **options)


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
    return [n for n in BACKENDS if n not in PACKAGES or importlib.util.find_spec(PACKAGES[n][0]) is not None]
