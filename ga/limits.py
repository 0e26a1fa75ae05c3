"""The GA's memory guard: refuse, before any allocation, a batch this machine cannot hold.

A batch holds ``B`` populations of ``I`` individuals of ``N`` slots; the peak resident memory of a
run was measured at 500-700 bytes per individual and slot (numpy and Warp engines on the CPU,
I = 20,000, N = 40 and 160: 0.86-3.8 GB), most of it while drawing the feasible initial population.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from skycache.errors import ConfigError
from skycache.memory import available_memory

if TYPE_CHECKING:
    from skycache.ga.config import GAConfig
    from skycache.schemes import Scheme

GA_BYTES_PER_INDIVIDUAL_SLOT = 700
"""Measured peak resident bytes of a GA run per individual and slot (the larger, Warp, figure)."""


def batch_bytes(populations: int, population: int, N: int) -> int:
    """Estimated peak memory [bytes] of ``populations`` populations of ``population`` individuals of ``N`` slots."""
    return GA_BYTES_PER_INDIVIDUAL_SLOT * populations * population * N


def estimate_line(scheme: Scheme, config: GAConfig, backend: str) -> str:
    """The GA's ``solve --dry-run`` line (its registry entry's ``estimate``): the peak memory of its guard,
    the generations at most (no time model)."""
    sc = scheme.scenario
    need = batch_bytes(sc.M, config.population, sc.N)
    return (
        f"estimate: peak memory ~{need / 2**20:.0f} MiB ({sc.M} populations x {config.population} "
        f"individuals x {sc.N} slots); time: at most {config.max_generations} generations (not estimated)"
    )


def check_batch_memory(
    populations: int, population: int, N: int, available: int | None = None, subject: str = "GA batch of"
) -> None:
    """Refuse a GA batch whose estimated peak memory exceeds the memory available now.

    ``subject`` opens the message (the CLI names its flag, ``--ga-population 1000:``).

    Raises
    ------
    ConfigError
        naming the batch (B populations of I individuals of N slots), the estimate and what is available.
    """
    available = available_memory() if available is None else available
    need = batch_bytes(populations, population, N)
    if available is not None and need > available:
        raise ConfigError(
            f"{subject} B = {populations} populations x I = {population} individuals x N = {N} slots need "
            f"about {need / 2**30:.3g} GiB (~{GA_BYTES_PER_INDIVIDUAL_SLOT} B per individual and slot), more "
            f"than the {available / 2**30:.3g} GiB available; lower the population, B or N"
        )


def preflight(scheme: Scheme, config: GAConfig) -> None:
    """The pre-flight check of a GA solve (the registry's ``SolverEntry.preflight``): the memory guard for
    its M populations, one per UAV, of ``config.population`` individuals of N slots, before any allocation.

    Raises
    ------
    ConfigError
        as :func:`check_batch_memory`, naming the option ("GA option population = 1000: ...").
    """
    sc = scheme.scenario
    check_batch_memory(sc.M, config.population, sc.N, subject=f"GA option population = {config.population}:")
