"""Kernel throughput (group ``kernels``): slot-evaluations per second, backend x device x population.

``pytest bench/suites/test_bench_kernels.py --benchmark-only [--backend B] [--device cpu|cuda]``.
A slot-evaluation is one slot of one UAV of one individual (``P * M * N`` per evaluation), with
every constraint check and the GA fitness. Populations 1e2 ... 1e6 on the CPU and up to 1e7 on
CUDA, reference preset, M = 2, N = 40.

* ``test_bench_fitness_device``: the device-resident path the GA uses: load once, time
  ``run_fitness + synchronize`` (Warp, Taichi). numpy has no device path; its case times
  :func:`kernels.numpy_backend.evaluate` (float64), the baseline, up to 1e5 individuals.
* ``test_bench_evaluate_host``: ``be.evaluate`` on host arrays (copies in, per-slot outputs, copies out).

Each case checks the backend against the numpy float64 reference once before timing; first-call JIT
time (``jit_s``) is recorded apart from the timed steady state. ``extra_info`` holds backend, device
name, versions, P, N, M, slot_evals_per_s (from the median round) and jit_s.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import skycache.kernels.numpy_backend as nb
from skycache.bench.harness.measured_on import extra_info
from skycache.bench.studies.bandwidth import device_copy_bandwidth, roofline_fraction
from skycache.kernels import get_backend
from skycache.kernels.layout import population_rows
from skycache.kernels.samples import random_population
from skycache.scenario import Scenario

pytestmark = [pytest.mark.benchmark(group="kernels"), pytest.mark.backends("numpy", "warp", "taichi")]

POPULATIONS = [100, 1_000, 10_000, 100_000, 1_000_000, 10_000_000]
CPU_MAX = 1_000_000
NUMPY_MAX = 100_000
"""numpy float64 above 1e5 individuals needs > 10 GB of temporaries and minutes per call; not run."""
POOL = 4096
"""Distinct random individuals; larger populations repeat them (the kernels' cost does not depend on values)."""
SCENARIO = Scenario.preset("reference")


@functools.cache
def pool() -> tuple[np.ndarray, ...]:
    """``POOL`` individuals (P, M, ...) float64, mixing feasible and infeasible ones, and their reference."""
    q, tau, Pu, Ps, _ = random_population(SCENARIO, POOL, np.random.default_rng(0))
    return q, tau, Pu, Ps


def population(P: int) -> tuple[np.ndarray, ...]:
    """``P`` individuals (P, M, ...) built by repeating the pool."""
    idx = np.arange(P) % POOL
    return tuple(a[idx] for a in pool())


@functools.cache
def backend(name: str, device: str):
    return get_backend(name, device)


def check_against_numpy(fitness: np.ndarray, throughput: np.ndarray, P: int) -> None:
    """Rows of the first min(P, POOL) individuals against numpy float64 (throughput rel 1e-4)."""
    n = min(P, POOL)
    ref = nb.evaluate(SCENARIO, *(a[:n] for a in pool()))
    M = SCENARIO.M
    np.testing.assert_allclose(throughput[: n * M], ref.throughput.reshape(-1), rtol=1e-4, atol=1.0)
    agree = np.isclose(fitness[: n * M], ref.fitness.reshape(-1), rtol=1e-4, atol=1.0)
    assert agree.mean() > 0.99, "fitness disagrees with numpy beyond the float32 tolerance band"


def rounds_for(slot_evals: int) -> int:
    """About 5e7 slot-evaluations of timing per case (3 to 50 rounds)."""
    return int(min(50, max(3, 5e7 // slot_evals)))


def record(benchmark, name: str, device: str, be, P: int, path: str) -> None:
    M, N = SCENARIO.M, SCENARIO.N
    info = extra_info(
        name,
        device,
        SCENARIO,
        P=P,
        M=M,
        N=N,
        slot_evals=P * M * N,
        path=path,
        dtype=be.dtype,
        jit_s=getattr(be, "jit_seconds", None),
    )
    if benchmark.stats is not None:
        info["slot_evals_per_s"] = P * M * N / benchmark.stats.stats.median
        if device == "cuda":
            info["copy_bandwidth_Bps"] = copy_bandwidth()
            info["roofline_fraction"] = roofline_fraction(
                info["slot_evals_per_s"], info["copy_bandwidth_Bps"]
            )
    benchmark.extra_info.update(info)


@functools.cache
def copy_bandwidth() -> float:
    """Device-to-device copy bandwidth [B/s] of this run's GPU (read + write), measured once."""
    return device_copy_bandwidth("cuda")


def skip_unless_size_fits(name: str, device: str, P: int, host_path: bool) -> None:
    if name == "numpy" and device != "cpu":
        pytest.skip("numpy runs on the CPU only: its baseline is the --device cpu run")
    if device == "cpu" and P > CPU_MAX:
        pytest.skip(f"P = {P:.0e} is a CUDA-only size (CPU runs 1e2 ... 1e6)")
    if name == "numpy" and P > NUMPY_MAX:
        pytest.skip(f"numpy float64 is run up to P = {NUMPY_MAX:.0e} (memory and minutes per call above)")
    if host_path and P > NUMPY_MAX:
        pytest.skip("the host-array path is timed up to P = 1e5")


@pytest.mark.parametrize("P", POPULATIONS, ids=[f"P{p:.0e}" for p in POPULATIONS])
def test_bench_fitness_device(benchmark, backend_name: str, device: str, P: int) -> None:
    skip_unless_size_fits(backend_name, device, P, host_path=False)
    be = backend(backend_name, device)
    slot_evals = P * SCENARIO.M * SCENARIO.N
    if backend_name == "numpy":
        args = population(P)
        ev = be.evaluate(SCENARIO, *args)
        check_against_numpy(ev.fitness.reshape(-1), ev.throughput.reshape(-1), P)
        benchmark.pedantic(be.evaluate, args=(SCENARIO, *args), rounds=rounds_for(slot_evals), iterations=1)
        record(benchmark, backend_name, device, be, P, "host")
        return
    _, params, row_param, q, tau, Pu, Ps = population_rows(SCENARIO, *population(P))
    batch = be.new_batch(params, row_param, SCENARIO.N)
    be.load(batch, q, tau, Pu, Ps)
    del q, tau, Pu, Ps
    be.run_fitness(batch)
    be.synchronize()
    check_against_numpy(be.to_numpy(batch, "fitness"), be.to_numpy(batch, "throughput"), P)

    def run() -> None:
        be.run_fitness(batch)
        be.synchronize()

    benchmark.pedantic(run, rounds=rounds_for(slot_evals), iterations=1, warmup_rounds=1)
    record(benchmark, backend_name, device, be, P, "device")


@pytest.mark.parametrize("P", [1_000, 100_000], ids=["P1e+03", "P1e+05"])
def test_bench_evaluate_host(benchmark, backend_name: str, device: str, P: int) -> None:
    skip_unless_size_fits(backend_name, device, P, host_path=True)
    be = backend(backend_name, device)
    args = population(P)
    ev = be.evaluate(SCENARIO, *args)
    check_against_numpy(ev.fitness.reshape(-1), ev.throughput.reshape(-1), P)
    benchmark.pedantic(
        be.evaluate, args=(SCENARIO, *args), rounds=rounds_for(P * SCENARIO.M * SCENARIO.N), iterations=1
    )
    record(benchmark, backend_name, device, be, P, "host")
