"""BCD benchmarks (group ``bcd``): whole Algorithm-1 runs against T and against M, with the time split.

``pytest bench/suites/test_bench_bcd.py --benchmark-only``. Each case runs ``run_bcd`` from the authors'
initial point (problem build and cvxpy compile included: every run builds its problems anew),
checks the result with the numpy float64 reference, and records in ``extra_info`` the total
throughput, iterations, workers and, per subproblem, build / compile (first solve) / solve time.
Targets (not asserted): T = 20, M = 2 within 5 s on a 2-core CPU; time at most linear in M.
"""

from __future__ import annotations

import pytest

from skycache import Scenario
from skycache.bcd import BCDConfig, run_bcd
from skycache.bench.harness.measured_on import extra_info

pytestmark = pytest.mark.benchmark(group="bcd")


def _measure(benchmark, scenario: Scenario, config: BCDConfig, rounds: int) -> None:
    result = benchmark.pedantic(run_bcd, args=(scenario, config), rounds=rounds, iterations=1)
    ev = result.evaluation
    assert ev.feasible.all(), "BCD returned an infeasible point"
    benchmark.extra_info.update(
        extra_info(
            "numpy",
            "cpu",
            scenario,
            workers=result.info["workers"],
            status=result.status,
            total_throughput_mbit=float(ev.throughput.sum() / 1e6),
            iterations=result.iterations,
            inner_iterations=result.info["inner_iterations"],
            timings_s=result.timings,
            subproblems=result.info["subproblems"],
            dts=config.dts,
        )
    )


@pytest.mark.parametrize("T", [20.0, 30.0, 40.0])
def test_bench_bcd_horizon(benchmark, T: float) -> None:
    """Total time vs T at M = 2 (paper: 569.5 / 1049 / 1454 s with MATLAB + CVX)."""
    _measure(benchmark, Scenario.preset("reference", T=T), BCDConfig(), rounds=3 if T == 20.0 else 1)


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("M", [2, 4, 6, 7, 10])
def test_bench_bcd_uavs(benchmark, M: int, workers: int) -> None:
    """Total time vs M at T = 20, sequential and with 2 worker processes (paper "GPU": 7.47 s ... 168 s)."""
    _measure(benchmark, Scenario.preset("reference", M=M), BCDConfig(workers=workers), rounds=1)
