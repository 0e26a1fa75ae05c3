"""Size checks of ``skycache solve`` that refuse, before any allocation, a run this machine cannot hold.

The scenario bounds the slots (``N <= skycache.scenario.MAX_SLOTS``) and the placement rule the
UAVs (``M <= 12`` without explicit ``qI``/``qF``); here the GA's populations are checked against
the memory available now. The GA holds ``B = M`` populations of ``I`` individuals of ``N`` slots;
its peak resident memory was measured at 500-700 bytes per individual and slot (numpy and Warp
engines on the CPU, I = 20,000, N = 40 and 160: 0.86-3.8 GB), most of it while drawing the
feasible initial population.
"""

from __future__ import annotations

from skycache.errors import ConfigError
from skycache.ga.limits import GA_BYTES_PER_INDIVIDUAL_SLOT, available_memory, batch_bytes
from skycache.schemes import Scheme


def check_ga_size(scheme: Scheme, population: int, available: int | None = None) -> None:
    """Refuse GA populations whose estimated peak memory exceeds what is available.

    Raises
    ------
    ConfigError
        naming ``--ga-population``, the batch (B populations of I individuals of N slots), the
        estimate and the memory available.
    """
    available = available_memory() if available is None else available
    sc = scheme.scenario
    need = batch_bytes(sc.M, population, sc.N)
    if available is not None and need > available:
        raise ConfigError(
            f"--ga-population {population}: B = {sc.M} populations x I = {population} individuals x N = {sc.N} "
            f"slots need about {need / 2**30:.3g} GiB (~{GA_BYTES_PER_INDIVIDUAL_SLOT} B per individual and slot), "
            f"more than the {available / 2**30:.3g} GiB available; lower the population, M or N"
        )
