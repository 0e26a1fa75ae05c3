"""GA benchmarks (group ``ga``): time per generation, a full 10,000-generation run, scaling in M and B.

``pytest bench/suites/test_bench_ga.py --benchmark-only [--backend B] [--device cpu|cuda] [-k ...]``.
Every case runs each operator set of its engine: the paper's (Section IV) and sep-CMA-ES (the default) on
every backend (numpy: the float64 reference engine; Warp, Taichi: the device engine, K generations per
launch, ga.device_engine). ``extra_info`` names backend, device, operators, engine, M, B and
ms_per_generation. The retired classic device engines are compared in one process by
``bench/studies/ga_classic_compare.py`` (docs/ga.md); the authors' pure-Python GA, whose code is not in this
repository, by ``bench/studies/authors_ga.py --authors PATH`` (and ``test_bench_authors_ga`` below, skipped
unless ``SKYCACHE_AUTHORS_GA`` names a checkout of it).

* ``test_bench_ga_generation``: one generation at paper scale (I = 100, N = 40, M = 2): crossover,
  mutation, fitness of the I offspring of every UAV population, sort and selection. Timed as
  blocks of :data:`BLOCK` generations (one ``run`` call: one launch on the device backends) with a
  synchronisation at the end; ``ms_per_generation``.
* ``test_bench_ga_full_run``: ``run_ga`` for 10,000 generations on the reference preset, T = 20
  (setup/JIT, initialisation and loop times; best total throughput next to the published GA's
  295.88 Mbit).
* ``test_bench_ga_uavs``: per-generation time for M = 2, 4, 6, 7, 10 (one population per UAV).
* ``test_bench_ga_batch``: per-generation time for B = 2 ... 1000 populations (M = 2 x seeds) in the
  same launches; above B = 256 in rounds of :data:`BLOCK_LARGE` generations (device backends only).

Each case first checks the initial populations with the numpy float64 reference (every
individual meets every hard constraint). Targets (reported, not asserted):
<= 0.25 ms per generation with the best backend; the authors' pure Python needs 100-125 ms of CPU per
generation at its own sizes (N = 60; ``bench/studies/authors_ga.py``, docs/ga.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario
from skycache.bench.harness.measured_on import extra_info
from skycache.bench.harness.published import published
from skycache.evaluation import GA_HARD
from skycache.ga.algorithm import ENGINES, make_engine, run_ga
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode
from skycache.kernels.numpy_backend import evaluate

pytestmark = [pytest.mark.benchmark(group="ga"), pytest.mark.backends("numpy", "warp", "taichi")]

BLOCK = 50
"""Generations per timed round."""
BLOCK_LARGE = 5
"""Generations per timed round for batches above :data:`LARGE` populations."""
LARGE = 256
PAPER = GAConfig(operators="paper")
"""I = 100, 10,000 generations, mutation 0.1, selection 40/40/20."""
OPERATORS = pytest.mark.parametrize("operators", ["paper", "sep-cma"])


def ready_engine(backend_name: str, device: str, scenario: Scenario, seeds: list[int], operators: str):
    """An initialised engine whose initial populations pass the numpy reference check."""
    config = GAConfig(operators=operators)
    batch = build_batch([scenario], seeds, "com", 5.0, config.tau_max)
    ga = make_engine(backend_name, batch, config, device)
    ga.initialise()
    genes, _ = ga.population()
    q, tau, Pu, Ps = decode(genes, batch.bounds, batch.layout)
    for b in range(batch.B):
        ev = evaluate(
            scenario.uav(int(batch.uav[b])), q[b][:, None], tau[b][:, None], Pu[b][:, None], Ps[b][:, None]
        )
        assert all(ev.constraints[k].all() for k in GA_HARD), f"population {b}: infeasible initial individual"
    ga.run(2)
    ga.synchronize()
    return ga


def time_generations(benchmark, engine, rounds: int, block: int = BLOCK) -> float:
    """Benchmark rounds of ``block`` generations; returns the median ms per generation."""

    def run_block() -> None:
        engine.run(block)
        engine.synchronize()

    benchmark.pedantic(run_block, rounds=rounds, iterations=1, warmup_rounds=1)
    return 1e3 * benchmark.stats.stats.median / block if benchmark.stats is not None else float("nan")


def rounds_for(backend_name: str, B: int) -> int:
    """numpy is ~5 ms per generation and population pair: fewer rounds for it and for large batches."""
    return 3 if backend_name == "numpy" or B > 32 else 10


@OPERATORS
def test_bench_ga_generation(benchmark, backend_name: str, device: str, operators: str) -> None:
    sc = Scenario.preset("reference")
    ga = ready_engine(backend_name, device, sc, [0], operators)
    ms = time_generations(benchmark, ga, rounds_for(backend_name, sc.M))
    benchmark.extra_info.update(
        extra_info(
            backend_name,
            device,
            sc,
            I=PAPER.population,
            M=sc.M,
            N=sc.N,
            B=sc.M,
            operators=operators,
            engine=type(ga).__name__,
            ms_per_generation=ms,
            target_ms=0.25,
            authors_python_ms=120.0,
        )
    )


@OPERATORS
def test_bench_ga_full_run(benchmark, backend_name: str, device: str, operators: str) -> None:
    """10,000 generations, reference preset, T = 20, seed 0 (one round)."""
    sc = Scenario.preset("reference")
    result = benchmark.pedantic(
        run_ga,
        args=(sc, GAConfig(operators=operators)),
        kwargs={"backend": backend_name, "device": device},
        rounds=1,
        iterations=1,
    )
    ev = result.evaluation
    assert ev.feasible.all(), "the GA returned an infeasible best solution"
    pub = published()["table_algorithms"]
    benchmark.extra_info.update(
        extra_info(
            backend_name,
            device,
            sc,
            I=PAPER.population,
            generations=result.iterations,
            operators=operators,
            engine=ENGINES[backend_name][1],
            M=sc.M,
            B=sc.M,
            total_throughput_mbit=float(ev.throughput.sum() / 1e6),
            per_uav_mbit=(ev.throughput / 1e6).tolist(),
            published_ga_mbit=pub["ga_throughput"][0],
            published_ga_s=pub["ga_running_s"][0],
            timings_s=result.timings,
            ms_per_generation=result.info["ms_per_generation"],
        )
    )


@OPERATORS
@pytest.mark.parametrize("M", [2, 4, 6, 7, 10])
def test_bench_ga_uavs(benchmark, backend_name: str, device: str, M: int, operators: str) -> None:
    sc = Scenario.preset("reference", M=M)
    ga = ready_engine(backend_name, device, sc, [0], operators)
    ms = time_generations(benchmark, ga, rounds_for(backend_name, M))
    benchmark.extra_info.update(
        extra_info(
            backend_name,
            device,
            sc,
            I=PAPER.population,
            M=M,
            N=sc.N,
            B=M,
            operators=operators,
            engine=type(ga).__name__,
            ms_per_generation=ms,
        )
    )


@OPERATORS
@pytest.mark.parametrize("seeds", [1, 4, 16, 128, 500], ids=lambda s: f"B{2 * s}")
def test_bench_ga_batch(benchmark, backend_name: str, device: str, seeds: int, operators: str) -> None:
    if backend_name == "numpy" and seeds > 16:
        pytest.skip("numpy: ~5 ms per generation per UAV pair; batches above B = 32 are not timed")
    B = 2 * seeds
    sc = Scenario.preset("reference")
    ga = ready_engine(backend_name, device, sc, list(range(seeds)), operators)
    ms = time_generations(benchmark, ga, rounds_for(backend_name, B), BLOCK if B <= LARGE else BLOCK_LARGE)
    benchmark.extra_info.update(
        extra_info(
            backend_name,
            device,
            sc,
            I=PAPER.population,
            M=sc.M,
            N=sc.N,
            B=B,
            operators=operators,
            engine=type(ga).__name__,
            ms_per_generation=ms,
            ms_per_generation_per_population=ms / B,
        )
    )
    assert np.isfinite(ms)


AUTHORS_GENERATIONS = 10
"""Generations of the authors' GA timed by :func:`test_bench_authors_ga` (about 0.2 s each on an idle core)."""


def test_bench_authors_ga(benchmark) -> None:
    """The authors' pure-Python GA (``GA/Genetic_Algorithm.py``, plots removed, ``bench/studies/authors_ga.py``) for
    :data:`AUTHORS_GENERATIONS` generations at its own sizes (N = 60, I = 100, M = 2): wall and CPU ms
    per generation in ``extra_info``. Their code is not in this repository: the case skips unless
    ``SKYCACHE_AUTHORS_GA`` names a checkout of it; ``python bench/studies/authors_ga.py --authors PATH`` times our
    engines beside it in the same run."""
    import os
    from pathlib import Path

    from skycache.bench.studies.authors_ga import SCRIPT, authors_generations

    path = os.environ.get("SKYCACHE_AUTHORS_GA")
    if not path or not (Path(path) / SCRIPT).is_file():
        pytest.skip(
            f"SKYCACHE_AUTHORS_GA does not name a checkout of the authors' repository (with {SCRIPT})"
        )
    got = benchmark.pedantic(
        authors_generations, args=(Path(path), AUTHORS_GENERATIONS, 0), rounds=1, iterations=1
    )
    benchmark.extra_info.update(
        implementation="authors' pure Python", I=100, M=2, N=60, operators="paper", **got
    )
    assert got["wall_ms"] > 0 and got["cpu_ms"] > 0
