"""The populations of one GA run: B = (scenarios x seeds x UAVs), scenario-major, then seed, then UAV.

UAVs never interact (MODEL.md section 1), so every UAV of every (scenario, seed) is its own
population of I single-UAV genomes; a batch evolves them all in the same array operations /
kernel launches. Population ``b`` draws its random numbers from a stream keyed by
``(seed, uav)`` only, so a batch reproduces the separate runs exactly (numpy engine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycache.ga.encoding import Bounds, GeneLayout, bounds_for
from skycache.errors import ScenarioError, ShapeError
from skycache.scenario import Scenario
from skycache.schemes import Scheme, make_scheme


@dataclass(frozen=True)
class Run:
    """One (scenario, seed) pair of a batch and its populations ``pops`` (one per UAV)."""

    scheme: Scheme
    seed: int
    pops: range


@dataclass(frozen=True)
class GABatch:
    """The B populations of a batch, their decoding constants and their (scenario, seed, UAV) keys."""

    runs: tuple[Run, ...]
    layout: GeneLayout
    bounds: Bounds
    seed: np.ndarray        # (B,) int64
    uav: np.ndarray         # (B,) int64
    param_row: np.ndarray   # (B,) int32: row of the parameter table (one per scenario x UAV)
    param_entries: tuple[tuple[Scenario, int], ...]

    @property
    def B(self) -> int:
        """Number of populations."""
        return len(self.seed)

    @property
    def N(self) -> int:
        """Slots per trajectory (shared by every scenario of the batch)."""
        return self.layout.N


def build_batch(scenarios: list[Scenario], seeds: list[int], scheme: str, H: float, tau_max: float) -> GABatch:
    """Apply ``scheme`` to every scenario and lay out ``len(scenarios) * len(seeds) * M`` populations."""
    if not scenarios or not seeds:
        raise ScenarioError("run_ga_batch needs at least one scenario and one seed")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ScenarioError(f"GA seed {s!r}: every seed must be an integer >= 0")
    schemes = [make_scheme(sc, scheme, H) for sc in scenarios]
    N = schemes[0].scenario.N
    if any(s.scenario.N != N for s in schemes):
        raise ShapeError(f"every scenario of one GA batch must have the same N; got {[s.scenario.N for s in schemes]}")
    runs, entries, seed_col, uav_col, row_col, params = [], [], [], [], [], []
    for k, sch in enumerate(schemes):
        M = sch.scenario.M
        base_row = len(params)
        params.extend((sch.scenario, m) for m in range(M))
        for s in seeds:
            start = len(seed_col)
            runs.append(Run(sch, int(s), range(start, start + M)))
            for m in range(M):
                entries.append((sch, m))
                seed_col.append(int(s))
                uav_col.append(m)
                row_col.append(base_row + m)
    return GABatch(runs=tuple(runs), layout=GeneLayout(N), bounds=bounds_for(entries, tau_max),
                   seed=np.array(seed_col, dtype=np.int64), uav=np.array(uav_col, dtype=np.int64),
                   param_row=np.array(row_col, dtype=np.int32), param_entries=tuple(params))
