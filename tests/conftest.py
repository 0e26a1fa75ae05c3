"""Scenarios shared by the unit tests (the root ``conftest.py`` holds the backend options and caches).

Each fixture is session-scoped: a :class:`~skycache.scenario.Scenario` is a frozen dataclass, so one
object serves every test that asks for it.

- ``short_scenario``: the reference preset cut to T = 5 s (M = 2 UAVs, N = 10 slots), its demand S.
- ``small_scenario``: the same horizon with S = 10 Mbit, a demand the solvers reach in a few
  iterations (GA generations, BCD rounds).
"""

from __future__ import annotations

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
