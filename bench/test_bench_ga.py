"""GA benchmarks (group ``ga``): time per generation, a full 10,000-generation run, scaling in M and B.

``pytest bench/test_bench_ga.py --benchmark-only [--backend B] [--device cpu|cuda] [-k ...]``.

* ``test_bench_ga_generation``: one generation at paper scale (I = 100, N = 40, M = 2): crossover,
  mutation, fitness of the I offspring of every UAV population, sort and selection. Timed as
  blocks of :data:`BLOCK` generations with a synchronisation at the end; ``ms_per_generation``.
* ``test_bench_ga_full_run``: ``run_ga`` for 10,000 generations on the reference preset, T = 20
  (setup/JIT, initialisation and loop times; best total throughput next to the published GA's
  295.88 Mbit).
* ``test_bench_ga_uavs``: per-generation time for M = 2, 4, 6, 7, 10 (one population per UAV).
* ``test_bench_ga_batch``: per-generation time for B = 2 ... 256 populations (M = 2 x seeds).

Each case first checks the initial populations with the numpy float64 reference (every
individual meets every hard constraint). Targets (closing note of issue 4, not asserted):
<= 0.25 ms per generation with the best backend; the authors' pure Python needs ~120 ms.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycache.bench.common import extra_info
from skycache.bench.published import published
from skycache.ga.algorithm import make_engine, run_ga
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode
from skycache.ga.numpy_engine import one_uav_view
from skycache.evaluation import GA_HARD
from skycache.kernels.numpy_backend import evaluate
from skycache import Scenario

pytestmark = [pytest.mark.benchmark(group="ga"), pytest.mark.backends("numpy", "warp", "taichi")]

BLOCK = 50
"""Generations per timed round."""
PAPER = GAConfig()
"""I = 100, 10,000 generations, mutation 0.1, selection 40/40/20."""


def ready_engine(backend_name: str, device: str, scenario: Scenario, seeds: list[int]):
    """An initialised engine whose initial populations pass the numpy reference check."""
    batch = build_batch([scenario], seeds, "com", 5.0, PAPER.tau_max)
    engine = make_engine(backend_name, batch, PAPER, device)
    engine.initialise()
    genes, _ = engine.population()
    q, tau, Pu, Ps = decode(genes, batch.bounds, batch.layout)
    for b in range(batch.B):
        ev = evaluate(one_uav_view(scenario, int(batch.uav[b])), q[b][:, None], tau[b][:, None], Pu[b][:, None], Ps[b][:, None])
        assert all(ev.constraints[k].all() for k in GA_HARD), f"population {b}: infeasible initial individual"
    engine.run(2)
    engine.synchronize()
    return engine


def time_generations(benchmark, engine, rounds: int) -> float:
    """Benchmark blocks of BLOCK generations; returns the median ms per generation."""
    def block() -> None:
        engine.run(BLOCK)
        engine.synchronize()

    benchmark.pedantic(block, rounds=rounds, iterations=1, warmup_rounds=1)
    return 1e3 * benchmark.stats.stats.median / BLOCK if benchmark.stats is not None else float("nan")


def rounds_for(backend_name: str, B: int) -> int:
    """numpy is ~5 ms per generation and population pair: fewer rounds for it and for large batches."""
    return 3 if backend_name == "numpy" or B > 32 else 10


def test_bench_ga_generation(benchmark, backend_name: str, device: str) -> None:
    sc = Scenario.preset("reference")
    engine = ready_engine(backend_name, device, sc, [0])
    ms = time_generations(benchmark, engine, rounds_for(backend_name, sc.M))
    benchmark.extra_info.update(extra_info(backend_name, device, sc, I=PAPER.population, M=sc.M, N=sc.N, B=sc.M,
                                           ms_per_generation=ms, target_ms=0.25, authors_python_ms=120.0))


def test_bench_ga_full_run(benchmark, backend_name: str, device: str) -> None:
    """10,000 generations, reference preset, T = 20, seed 0 (one round)."""
    sc = Scenario.preset("reference")
    result = benchmark.pedantic(run_ga, args=(sc, PAPER), kwargs={"backend": backend_name, "device": device},
                                rounds=1, iterations=1)
    ev = result.evaluation
    assert ev.feasible.all(), "the GA returned an infeasible best solution"
    pub = published()["table_algorithms"]
    benchmark.extra_info.update(extra_info(
        backend_name, device, sc, I=PAPER.population, generations=result.iterations,
        total_throughput_mbit=float(ev.throughput.sum() / 1e6), per_uav_mbit=(ev.throughput / 1e6).tolist(),
        published_ga_mbit=pub["ga_throughput"][0], published_ga_s=pub["ga_running_s"][0],
        timings_s=result.timings, ms_per_generation=result.info["ms_per_generation"]))


@pytest.mark.parametrize("M", [2, 4, 6, 7, 10])
def test_bench_ga_uavs(benchmark, backend_name: str, device: str, M: int) -> None:
    sc = Scenario.preset("reference", M=M)
    engine = ready_engine(backend_name, device, sc, [0])
    ms = time_generations(benchmark, engine, rounds_for(backend_name, M))
    benchmark.extra_info.update(extra_info(backend_name, device, sc, I=PAPER.population, M=M, N=sc.N, B=M,
                                           ms_per_generation=ms))


@pytest.mark.parametrize("seeds", [1, 4, 16, 128], ids=lambda s: f"B{2 * s}")
def test_bench_ga_batch(benchmark, backend_name: str, device: str, seeds: int) -> None:
    if backend_name == "numpy" and seeds > 16:
        pytest.skip("numpy: ~5 ms per generation per UAV pair; batches above B = 32 are not timed")
    sc = Scenario.preset("reference")
    engine = ready_engine(backend_name, device, sc, list(range(seeds)))
    B = sc.M * seeds
    ms = time_generations(benchmark, engine, rounds_for(backend_name, B))
    benchmark.extra_info.update(extra_info(backend_name, device, sc, I=PAPER.population, M=sc.M, N=sc.N, B=B,
                                           ms_per_generation=ms, ms_per_generation_per_population=ms / B))
    assert np.isfinite(ms)
