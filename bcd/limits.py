"""BCD's memory guard: refuse, before cvxpy compiles anything, a horizon this machine cannot hold.

cvxpy's canonicalisation of the trajectory subproblem grows with the square of the slots N (the
coefficient matrices of the SCA constraints (29b)-(29d) couple every slot with every earlier one).
Measured peak resident memory of one BCD process (the driver that compiles the subproblems; forked
workers share its pages) at M = 2, `reports/cpu-2026-12-22/scaling/`: 320 MiB at N = 40, 1,454 MiB at
N = 100, 5,453 MiB at N = 200; at N = 400 the compilation stopped with a MemoryError under a 10 GB
limit. ``BASE + PER_SLOT_SQUARED * N^2`` meets those three within 1.2 %.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from skycache.errors import ConfigError
from skycache.memory import available_memory

if TYPE_CHECKING:
    from skycache.bcd.config import BCDConfig
    from skycache.schemes import Scheme

BASE_BYTES = 110 * 2**20
"""The interpreter, numpy, cvxpy and Clarabel before any problem [bytes]."""
PER_SLOT_SQUARED_BYTES = 140_000
"""Peak resident bytes per N^2 of cvxpy's compiled subproblems (fitted to the measurements above)."""


def process_bytes(N: int) -> int:
    """Estimated peak resident memory [bytes] of one BCD process for ``N`` slots."""
    return BASE_BYTES + PER_SLOT_SQUARED_BYTES * N * N


def preflight(scheme: Scheme, config: BCDConfig | None, available: int | None = None) -> None:
    """The pre-flight check of a BCD solve (the registry's ``SolverEntry.preflight``): refuse, before
    any compilation, N slots whose estimated peak memory exceeds the memory available now.

    Raises
    ------
    ConfigError
        naming N (and T, dt), the estimate and what is available.
    """
    sc = scheme.scenario
    available = available_memory() if available is None else available
    need = process_bytes(sc.N)
    if available is not None and need > available:
        raise ConfigError(
            f"BCD at N = {sc.N} slots (T = {sc.T:g} s, dt = {sc.dt:g} s) needs about {need / 2**30:.3g} GiB "
            f"(cvxpy's subproblems grow with N^2: bcd/limits.py), more than the {available / 2**30:.3g} GiB "
            f"available; use --algo nlp (linear in N) or a shorter horizon"
        )


def estimate_line(scheme: Scheme, config: BCDConfig | None, backend: str) -> str:
    """BCD's ``solve --dry-run`` line (its registry entry's ``estimate``): the peak memory of its guard
    (no time model)."""
    N = scheme.scenario.N
    return (
        f"estimate: peak memory ~{process_bytes(N) / 2**20:.0f} MiB (cvxpy's subproblems at "
        f"N = {N} slots, bcd/limits.py); time not estimated"
    )
