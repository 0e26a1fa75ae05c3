"""End-to-end benchmarks (group ``end-to-end``): one full small solve per algorithm per backend and horizon.

``pytest bench/suites/test_bench_end_to_end.py --benchmark-only [--backend B] [--device D]``; each case
first solves once untimed (JIT, cvxpy compile caches) and checks the result with the numpy float64
reference, then times whole solves. ``extra_info`` (bench/harness/measured_on.py) records the machine, device,
versions, scenario sizes, the solver settings and the reference throughput.
"""

from __future__ import annotations

import dataclasses

import pytest

from skycache import Scenario
from skycache.bench.harness.measured_on import extra_info
from skycache.bench.harness.solve_case import make_config
from skycache.schemes import make_scheme
from skycache.solvers import available_solvers, solve

pytestmark = [pytest.mark.benchmark(group="end-to-end"), pytest.mark.backends("numpy", "warp", "taichi")]

HORIZONS = (10.0, 20.0)
"""Horizons T [s] of the cases (N = 20 and 40 slots, M = 2): small, but every stage of a real solve."""
DEMAND_PER_S = 3.5e6
"""Demand per UAV and second [bit/s]: the reference S = 70 Mbit over T = 20 s, kept for every T."""
SETTINGS = {
    "ga": {"population": 100, "max_generations": 500},
    "bcd": {},
    "drl": {"episodes": 10, "net_arch": [64, 64]},
}
"""Solver settings on top of each solver's defaults (GA: 500 of the paper's 10,000 generations; DRL: 10
episodes of a 64x64 network instead of 2000 of 400x300)."""


@pytest.mark.parametrize("T", HORIZONS)
@pytest.mark.parametrize("algorithm", ["bcd", "ga", "drl"])
def test_bench_solve(benchmark, algorithm: str, T: float, backend_name: str, device: str) -> None:
    if algorithm not in available_solvers((algorithm,)):
        pytest.skip(f"solver {algorithm!r} is not installed")
    scenario = Scenario.preset("reference", T=T, S=DEMAND_PER_S * T)
    scheme = make_scheme(scenario, "com")
    config = make_config(algorithm, SETTINGS[algorithm], seed=0)

    def run_once():
        return solve(algorithm, scheme, config, backend_name, device)

    first = run_once()
    check = first.evaluation
    if algorithm != "drl":  # a briefly trained DRL policy may break (29b)-(29d): recorded, not asserted
        assert check.feasible.all(), (
            f"{algorithm} on {backend_name}/{device}: infeasible solution, "
            f"constraints { ({k: v.tolist() for k, v in check.constraints.items()}) }"
        )
    benchmark.extra_info.update(
        extra_info(
            backend_name,
            device,
            scenario,
            algorithm=algorithm,
            config=_plain(config),
            throughput_mbit=float(check.throughput.sum() / 1e6),
            feasible=bool(check.feasible.all()),
            iterations=first.iterations,
            timings_first_s=first.timings,
        )
    )
    benchmark.pedantic(run_once, rounds=2, iterations=1)


def _plain(config) -> dict:
    return {
        k: (list(v) if isinstance(v, tuple) else v)
        for k, v in dataclasses.asdict(config).items()
        if isinstance(v, (int, float, str, bool, tuple, list, type(None)))
    }
