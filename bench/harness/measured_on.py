"""What every measurement records next to its numbers: machine, device, package versions, sizes.

Shared by the pytest-benchmark suites (``benchmark.extra_info.update(extra_info(...))``) and the
harness's results file (``bench/harness/store.py``), so a number can always be traced to where it ran.

>>> info = extra_info(backend="numpy", device="cpu", P=1000)
>>> info["backend"], info["P"]
('numpy', 1000)
"""

from __future__ import annotations

import functools
from typing import Any

from skycache.provenance import cpu_model, installed_versions, machine_info
from skycache.scenario import Scenario

TOOLS = ("matplotlib", "pytest-benchmark")
"""Measurement tools recorded next to the compute packages of :data:`skycache.provenance.IMPORTED_PACKAGES`."""


@functools.cache
def package_versions() -> dict[str, str]:
    """Installed versions of the compute packages (:func:`skycache.provenance.installed_versions`) and of
    :data:`TOOLS`, plus Python and the git commit of the working tree."""
    return installed_versions(*TOOLS)


@functools.cache
def device_name(backend: str, device: str) -> str:
    """Human name of the compute device: the CPU model for ``cpu``, the GPU's name for ``cuda``."""
    if device == "cpu":
        return cpu_model()
    try:
        import warp as wp

        from skycache.kernels.warp_backend import available_devices

        available_devices()  # initialises Warp as the backend does (kernel cache, log level)
        return str(wp.get_device("cuda:0").name)
    except Exception:  # noqa: BLE001 - any failure only loses the name, never the measurement
        return "cuda (name unavailable)"


def scenario_info(scenario: Scenario) -> dict[str, Any]:
    """The sizes and headline parameters of a scenario: M, N, T, dt, S [Mbit], P_WPT [W], c_r."""
    return {
        "M": scenario.M,
        "N": scenario.N,
        "T": scenario.T,
        "dt": scenario.dt,
        "S_Mbit": scenario.S / 1e6,
        "P_WPT": scenario.P_WPT,
        "c_r": scenario.c_r,
        "alpha": scenario.alpha,
        "flight_energy_scale": scenario.flight_energy_scale,
    }


def extra_info(backend: str, device: str, scenario: Scenario | None = None, **sizes: Any) -> dict[str, Any]:
    """The ``extra_info`` of one pytest-benchmark case.

    Parameters
    ----------
    backend, device : str     compute backend and device of the measured code
    scenario : Scenario       the problem (its sizes and headline parameters are recorded)
    **sizes                   any further sizes (population ``P``, generations, ...)
    """
    info: dict[str, Any] = {
        "backend": backend,
        "device": device,
        "device_name": device_name(backend, device),
        "machine": machine_info(),
        "versions": package_versions(),
    }
    if scenario is not None:
        info["scenario"] = scenario_info(scenario)
    info.update(sizes)
    return info
