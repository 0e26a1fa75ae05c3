"""``skycache backends``: which compute backends are installed, their versions, the devices each sees.

``--probe`` also builds each backend on each device it sees, evaluates the authors' initial point
once and reports the first-call JIT time (compile, or load from the kernel cache) separately from
the steady-state time of a second call, and the largest relative throughput error against numpy.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time

import numpy as np

from skycache.kernels.jit_cache import CACHE_ENV, kernel_cache_root
from skycache.kernels.registry import BACKENDS, PACKAGES, available_backends, get_backend
from skycache.errors import BackendUnavailableError
from skycache.scenario import Scenario
from skycache.solution import Solution


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("backends", help="list compute backends, versions and the devices each sees")
    p.add_argument("--probe", action="store_true",
                   help="run each backend once per device: JIT seconds, steady-state seconds, error vs numpy")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=run)


def backend_devices(name: str) -> list[str]:
    """skycache device names ("cpu", "cuda") that backend ``name`` can run on here (imports its package)."""
    if name == "numpy":
        return ["cpu"]
    if name == "warp":
        from skycache.kernels.warp_backend import available_devices
        return sorted({"cuda" if d.startswith("cuda") else d for d in available_devices()})
    from skycache.kernels.taichi_backend import available_devices
    return available_devices()


def describe() -> list[dict]:
    """One entry per known backend: name, installed, package version, devices."""
    installed = available_backends()
    rows = []
    for name in BACKENDS:
        dist = PACKAGES[name][1] if name in PACKAGES else "numpy"
        entry = {"backend": name, "installed": name in installed, "package": dist, "version": None, "devices": []}
        if entry["installed"]:
            entry["version"] = importlib.metadata.version(dist)
            entry["devices"] = backend_devices(name)
        rows.append(entry)
    return rows


def probe(name: str, device: str) -> dict:
    """First-call (JIT) and second-call seconds of ``evaluate`` on the initial point, and its error vs numpy."""
    sc = Scenario.preset("reference")
    sol = Solution.initial(sc)
    start = time.perf_counter()
    try:
        be = get_backend(name, device)
    except BackendUnavailableError as exc:
        return {"backend": name, "device": device, "error": str(exc)}
    ev = be.evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    first = time.perf_counter() - start
    start = time.perf_counter()
    be.evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    steady = time.perf_counter() - start
    ref = get_backend("numpy").evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    err = float(np.max(np.abs(ev.throughput - ref.throughput) / np.abs(ref.throughput)))
    return {"backend": name, "device": device, "device_name": getattr(be, "device_name", "host"),
            "first_call_s": first, "jit_s": getattr(be, "jit_seconds", None), "steady_s": steady,
            "max_rel_err_vs_numpy": err}


def run(args: argparse.Namespace) -> int:
    rows = describe()
    probes = []
    if args.probe:
        for row in rows:
            for device in row["devices"]:
                if row["backend"] == "taichi" and device != row["devices"][0]:
                    probes.append({"backend": "taichi", "device": device,
                                   "error": f"not probed: ti.init is process-global and this process already "
                                            f"runs Taichi on {row['devices'][0]}"})
                    continue
                probes.append(probe(row["backend"], device))
    if args.json:
        print(json.dumps({"backends": rows, "kernel_cache": str(kernel_cache_root()), "probes": probes},
                         indent=2))
        return 0
    for row in rows:
        state = (f"{row['package']} {row['version']}, devices: {', '.join(row['devices']) or 'none'}"
                 if row["installed"] else f"not installed (pip install {row['package']})")
        print(f"{row['backend']:<8} {state}")
    print(f"kernel cache: {kernel_cache_root()}  (set ${CACHE_ENV} to move it)")
    for p in probes:
        if "error" in p:
            print(f"probe {p['backend']}/{p['device']}: {p['error']}")
        else:
            jit = "n/a" if p["jit_s"] is None else f"{p['jit_s']:.3f} s"
            print(f"probe {p['backend']}/{p['device']} ({p['device_name']}): first call {p['first_call_s']:.3f} s "
                  f"(JIT/cache load {jit}), steady {p['steady_s'] * 1e3:.2f} ms, "
                  f"max rel. throughput error vs numpy {p['max_rel_err_vs_numpy']:.1e}")
    return 0
