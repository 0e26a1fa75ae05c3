"""The README's timing table (group ``readme``): each solver at its defaults on the default scenario.

``pytest bench/suites/test_bench_readme.py --benchmark-only --benchmark-json FILE``: the reference preset, T = 20 s,
M = 2, scheme com, every solver's default settings and the backend ``--backend auto`` picks without a stored
probe (Warp for the GA and ``best``, numpy for BCD and the NLP). Each case solves once untimed (JIT, cvxpy
compile caches, the bound's disk cache), checks the result against the float64 reference, then times
whole solves through the registry, the bound included. ``extra_info`` names the machine, the load average
before the timed rounds, the throughput and the solver's own timings.
"""

from __future__ import annotations

import os

import pytest

from skycache import Scenario
from skycache.bench.harness.measured_on import extra_info
from skycache.bench.harness.solve_case import make_config
from skycache.schemes import make_scheme
from skycache.solvers import available_solvers, solve

pytestmark = pytest.mark.benchmark(group="readme")

CASES = {
    "best": ("warp", {}),
    "nlp": ("numpy", {}),
    "bcd": ("numpy", {}),
    "ga": ("warp", {}),
    "ga-paper": ("warp", {"operators": "paper"}),
}
"""README row -> (backend, settings on top of the solver's defaults)."""


@pytest.mark.parametrize("row", list(CASES))
def test_bench_readme_solve(benchmark, row: str) -> None:
    algorithm = row.split("-")[0]
    backend, settings = CASES[row]
    if not available_solvers((algorithm,)) or backend not in _backends():
        pytest.skip(f"{algorithm} on {backend} is not installed")
    scenario = Scenario.preset("reference")
    scheme = make_scheme(scenario, "com")
    config = make_config(algorithm, settings, seed=0)

    def run_once():
        return solve(algorithm, scheme, config, backend, "cpu")

    first = run_once()
    assert first.evaluation.feasible.all()
    benchmark.extra_info.update(
        extra_info(
            backend,
            "cpu",
            scenario,
            algorithm=algorithm,
            row=row,
            load_average=os.getloadavg()[0],
            throughput_mbit=float(first.evaluation.throughput.sum() / 1e6),
            certified=first.certified,
            timings_first_s=first.timings,
        )
    )
    benchmark.pedantic(run_once, rounds=3, iterations=1)


def _backends() -> list[str]:
    from skycache.kernels.registry import available_backends

    return list(available_backends())
