"""Harness benchmarks (group ``harness``): the cost per case of running a sweep, serially and on executors.

``pytest bench/suites/test_bench_harness_speed.py --benchmark-only``. The sweep is :data:`CASES` trivial GA cases
(T = 2 s, 6 individuals, 1 generation: a few milliseconds of solving each), so what a run takes is
the harness itself: claiming, submitting, shipping the case and its result, recording it in the
results file. ``extra_info["overhead_ms_per_case"]`` is (wall time - solve time / workers) / cases,
with the solve time summed from the stored cases; each round writes a fresh results file, after one
untimed round that warms the workers (imports, source fingerprints).
"""

from __future__ import annotations

import itertools

import pytest

from skycache.bench.harness.executors import make_executor, slots
from skycache.bench.harness.experiments import Options
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.store import ResultStore
from skycache.bench.harness.sweep_file import parse_sweep

pytestmark = pytest.mark.benchmark(group="harness")

CASES = 40
TRIVIAL = f"""
name = "trivial"
algorithms = ["ga"]
seeds = {CASES // 10}
[grid]
c_r = {[round(0.05 + 0.09 * i, 2) for i in range(10)]}
[fixed]
T = 2.0
S = 2e6
[config.ga]
population = 6
max_generations = 1
"""


@pytest.mark.parametrize("where", ["serial", "jobs:2", "local:2"])
def test_bench_harness_overhead_per_case(benchmark, tmp_path, where: str) -> None:
    if where.startswith("local"):
        pytest.importorskip("distributed")
    sweep = parse_sweep(TRIVIAL, "trivial.toml", "trivial")
    jobs = int(where[5:]) if where.startswith("jobs") else None
    cluster = where if where.startswith("local") else None
    paths = (tmp_path / f"r{i}.sqlite" for i in itertools.count())
    stored: list = []

    with make_executor(jobs, cluster) as executor:

        def run() -> None:
            store = ResultStore(next(paths))
            log = run_experiment(sweep, Options(), store, executor=executor, show_progress=False)
            assert len(log.solved) == CASES and not log.failed
            stored[:] = store.rows()
            store.close()

        run()  # warm-up: worker imports, source fingerprints
        benchmark.pedantic(run, rounds=3, iterations=1)
        workers = slots(executor)
    if benchmark.disabled:  # --benchmark-disable (the CI smoke run): the sweeps ran, untimed
        return
    solve_s = sum(r.time_total_s for r in stored)
    wall_s = benchmark.stats.stats.mean
    benchmark.extra_info.update(
        executor=where,
        cases=CASES,
        workers=workers,
        solve_ms_per_case=round(1e3 * solve_s / CASES, 2),
        overhead_ms_per_case=round(1e3 * (wall_s - solve_s / workers) / CASES, 2),
    )
