"""The certified bound's cost (group ``bound``): ``scheme_bound`` computed, and read back from its disk cache.

``pytest bench/suites/test_bench_bound.py --benchmark-only``. Reference preset, M = 2, com, T = 20 s
(N = 40) and T = 70 s (N = 140): the DP bound of both UAVs and the box relaxation, without the
cache (``cache=False``), then a call that finds it in the cache (``$SKYCACHE_KERNEL_CACHE``, a
temporary directory under pytest). ``extra_info`` holds the bound [Mbit] and N. docs/bound.md
gives the measured CPU times.
"""

from __future__ import annotations

import pytest

from skycache.kernels.bound import scheme_bound
from skycache.scenario import Scenario
from skycache.schemes import make_scheme

pytestmark = pytest.mark.benchmark(group="bound")


@pytest.mark.parametrize("T", [20.0, 70.0])
def test_bench_scheme_bound_computed(benchmark, T):
    scheme = make_scheme(Scenario.preset("reference", T=T), "com")
    bound = benchmark.pedantic(scheme_bound, args=(scheme,), kwargs={"cache": False}, rounds=3, iterations=1)
    benchmark.extra_info.update(bound_mbit=float(bound.sum()) / 1e6, N=scheme.scenario.N)
    assert bound.shape == (2,) and bound.min() > 0


def test_bench_scheme_bound_from_the_cache(benchmark):
    scheme = make_scheme(Scenario.preset("reference", T=20.0), "com")
    computed = scheme_bound(scheme)  # fills the cache
    read = benchmark(scheme_bound, scheme)
    assert (read == computed).all()
