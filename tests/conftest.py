"""Scenarios shared by the unit tests (the root ``conftest.py`` holds the backend options and caches).

Each fixture is session-scoped: a :class:`~skycache.scenario.Scenario` is a frozen dataclass, so one
object serves every test that asks for it.

- ``short_scenario``: the reference preset cut to T = 5 s (M = 2 UAVs, N = 10 slots), its demand S.
- ``small_scenario``: the same horizon with S = 10 Mbit, a demand the solvers reach in a few
  iterations (GA generations, BCD rounds).

``assert_cma_matches`` is the one check that a device GA engine's sep-CMA-ES state and elitist population
equal the numpy reference engine's to float32 precision.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycache.scenario import Scenario


@pytest.fixture(scope="session")
def short_scenario() -> Scenario:
    """Reference preset, T = 5 s: M = 2, N = 10."""
    return Scenario.preset("reference", T=5.0)


@pytest.fixture(scope="session")
def small_scenario() -> Scenario:
    """Reference preset, T = 5 s and S = 10 Mbit: M = 2, N = 10, demand reachable in few iterations."""
    return Scenario.preset("reference", T=5.0, S=10e6)


def _assert_cma_matches(ref, dev) -> None:
    """``dev`` (a Warp/Taichi engine) holds ``ref``'s (the numpy engine's) mean, C, sigma, both evolution
    paths and elitist population, to float32 precision."""
    a, b = ref.cma, dev.cma_state()
    np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=2e-6)
    np.testing.assert_allclose(b.C, a.C, rtol=2e-5)
    np.testing.assert_allclose(b.sigma, a.sigma, rtol=2e-6)
    np.testing.assert_allclose(b.ps, a.ps, rtol=0, atol=2e-5)
    np.testing.assert_allclose(b.pc, a.pc, rtol=0, atol=2e-5)
    genes, fit = dev.population()
    np.testing.assert_allclose(fit, ref.fitness, rtol=2e-5)
    np.testing.assert_allclose(genes, ref.genes, rtol=0, atol=2e-6)


@pytest.fixture(scope="session")
def assert_cma_matches():
    """The check :func:`_assert_cma_matches` (a fixture, so test modules need not import each other)."""
    return _assert_cma_matches
