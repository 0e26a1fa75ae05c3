"""The populations of one GA run: B = (scenarios x seeds x UAVs), scenario-major, then seed, then UAV.

UAVs never interact (MODEL.md section 1), so every UAV of every (scenario, seed) is its own population
of I single-UAV genomes, all evolved in the same array operations / kernel launches. Population ``b``
draws from a stream keyed by ``(seed, uav)`` only, so a batch reproduces the separate runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycache.arguments import require
from skycache.errors import ConfigError, ScenarioError, ShapeError
from skycache.ga.config import SEED_MAX, integer
from skycache.ga.encoding import BLOCKS, Bounds, GeneLayout, bounds_for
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
    seed: np.ndarray  # (B,) int64
    uav: np.ndarray  # (B,) int64
    param_row: np.ndarray  # (B,) int32: row of the parameter table (one per scenario x UAV)
    param_entries: tuple[tuple[Scenario, int], ...]

    @property
    def B(self) -> int:
        """Number of populations."""
        return len(self.seed)

    @property
    def N(self) -> int:
        """Slots per trajectory (shared by every scenario of the batch)."""
        return self.layout.N

    def evolved_starts_lengths(self) -> tuple[np.ndarray, np.ndarray]:
        """Start index and length of every block the operators evolve: not z when every population pins
        its altitude (span 0), not Pu, Ps when every population has them fixed (``2d-2uav``)."""
        skip = ({"z"} if np.all(self.bounds.span[:, 2] == 0.0) else set()) | (
            {"Pu", "Ps"} if np.all(np.isfinite(self.bounds.Pu_fixed)) else set()
        )
        starts, lengths = self.layout.starts_lengths()
        keep = [i for i, name in enumerate(BLOCKS) if name not in skip]
        return starts[keep], lengths[keep]


def build_batch(
    scenarios: list[Scenario], seeds: list[int], scheme: str, H: float, tau_max: float
) -> GABatch:
    """Apply ``scheme`` to every scenario and lay out ``len(scenarios) * len(seeds) * M`` populations."""
    return scheme_batch([make_scheme(sc, scheme, H) for sc in scenarios], seeds, tau_max)


def scheme_batch(schemes: list[Scheme], seeds: list[int], tau_max: float) -> GABatch:
    """Lay out ``len(schemes) * len(seeds) * M`` populations of scheme-applied scenarios that share N."""
    if not schemes:
        raise ScenarioError("a GA batch needs at least one scenario")
    for i, scheme in enumerate(schemes):
        require(scheme, Scheme, f"schemes[{i}]")
    if len(seeds) == 0:
        raise ConfigError("GA option seeds = []: a GA batch needs at least one seed")
    seeds = [integer(f"seeds[{i}]", s, 0, SEED_MAX) for i, s in enumerate(seeds)]
    N = schemes[0].scenario.N
    if any(s.scenario.N != N for s in schemes):
        raise ShapeError(
            f"every scenario of one GA batch must have the same N; got {[s.scenario.N for s in schemes]}"
        )
    runs, entries, seed_col, uav_col, row_col, params = [], [], [], [], [], []
    for sch in schemes:
        M = sch.scenario.M
        base_row = len(params)
        params.extend((sch.scenario, m) for m in range(M))
        for s in seeds:
            start = len(seed_col)
            runs.append(Run(sch, s, range(start, start + M)))
            for m in range(M):
                entries.append((sch, m))
                seed_col.append(s)
                uav_col.append(m)
                row_col.append(base_row + m)
    return GABatch(
        runs=tuple(runs),
        layout=GeneLayout(N),
        bounds=bounds_for(entries, tau_max),
        seed=np.array(seed_col, dtype=np.int64),
        uav=np.array(uav_col, dtype=np.int64),
        param_row=np.array(row_col, dtype=np.int32),
        param_entries=tuple(params),
    )
