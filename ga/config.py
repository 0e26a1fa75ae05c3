"""GA hyper-parameters (paper Section IV, ``published.toml [ga_settings]``) and stopping rules."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from skycache import options
from skycache.errors import ConfigError

SEED_MAX = 2**63 - 1  # largest seed: seeds are stored as int64 (ga.batch)
POPULATION_SEARCH = 2**16  # largest population searched for the smallest that a selection split admits
OPERATOR_SETS = ("paper", "sep-cma", "sbx", "de")
"""Operator sets (docs/ga.md): the paper's GA, sep-CMA-ES, SBX + polynomial mutation, differential evolution."""


@dataclass(frozen=True)
class GAConfig:
    """Settings of one GA run: the paper's I = 100, 10,000 generations and 10 % mutation; sep-CMA-ES operators
    by default (docs/ga.md: the paper's are ``operators="paper"``).

    Every field is checked on construction: a wrong type or an out-of-range value raises
    :class:`~skycache.errors.ConfigError` naming the option and its allowed range. numpy scalars are
    accepted and stored as Python ``int``/``float``.

    Attributes
    ----------
    population : int                 I, individuals per population: even (parents are paired) and
                                     large enough that each selection slice keeps a rank (I >= 6
                                     for 40/40/20)
    max_generations : int            generation limit, >= 0
    mutation_rate : float            fraction of the I offspring that are mutated (one gene per block each)
    selection : (float, float, float) survivor split of the 2I sorted parents+offspring: best share,
                                     share taken from rank 2I/3 on, worst share (sums to 1; each
                                     slice holds at least one rank, :func:`rank_slices`)
    seed : int                       random seed in [0, 2**63 - 1] (each population draws from its own stream)
    stall_generations : int | None   K: stop when the best total fitness has not improved for K
                                     generations (checked at history samples); None = off
    stall_rtol : float               an improvement counts for ``stall_generations`` only when it raises
                                     the best total fitness above (1 + stall_rtol) x its value at the
                                     last counted one; 0 = any improvement counts, >= 0
    time_budget_s : float | None     stop after this wall time of the loop [s] (checked at history
                                     samples); None = off
    history_every : int              sample the best fitness every this many generations (device
                                     engines copy it to the host only then)
    tau_max : float                  upper bound of the decoded DTS ratio, tau in [0, tau_max] (29h)
    init_max_draws : int             initial candidates a population may draw before the scenario is
                                     declared infeasible for the GA (InfeasibleError)
    operators : str                  operator set, one of :data:`OPERATOR_SETS`: "sep-cma" (sep-CMA-ES, the
                                     default), "paper" (Section IV; uses mutation_rate and selection), "sbx", "de"
    """

    population: int = 100
    max_generations: int = 10_000
    mutation_rate: float = 0.1
    selection: tuple[float, float, float] = (0.4, 0.4, 0.2)
    seed: int = 0
    stall_generations: int | None = None
    stall_rtol: float = 0.0
    time_budget_s: float | None = None
    history_every: int = 10
    tau_max: float = 1.0
    init_max_draws: int = 10_000
    operators: str = "sep-cma"

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "selection", shares(self.selection))
        put(self, "population", population(self.population, self.selection))
        put(self, "max_generations", integer("max_generations", self.max_generations, 0))
        put(self, "mutation_rate", number("mutation_rate", self.mutation_rate, 0.0, 1.0))
        put(self, "seed", integer("seed", self.seed, 0, SEED_MAX))
        if self.stall_generations is not None:
            put(
                self,
                "stall_generations",
                integer("stall_generations", self.stall_generations, 1, hint=" or None (off)"),
            )
        put(self, "stall_rtol", number("stall_rtol", self.stall_rtol, 0.0))
        if self.time_budget_s is not None:
            put(
                self,
                "time_budget_s",
                number("time_budget_s", self.time_budget_s, 0.0, hint=" [s] or None (off)", open_low=True),
            )
        put(self, "history_every", integer("history_every", self.history_every, 1))
        put(self, "tau_max", number("tau_max", self.tau_max, 0.0, 1.0, open_low=True))
        put(
            self,
            "init_max_draws",
            integer("init_max_draws", self.init_max_draws, self.population, hint=" (the population)"),
        )
        if not isinstance(self.operators, str) or self.operators not in OPERATOR_SETS:
            raise refuse("operators", self.operators, f"must be one of {', '.join(map(repr, OPERATOR_SETS))}")

    @property
    def mutants(self) -> int:
        """Number of offspring mutated per generation, ``round(mutation_rate * I)``."""
        return round(self.mutation_rate * self.population)


# ---------------------------------------------------------------------- option checks
refuse = functools.partial(options.refuse, "GA")
integer = functools.partial(options.integer, "GA")
number = functools.partial(options.number, "GA")


def shares(value) -> tuple[float, float, float]:
    """The selection split: three finite reals >= 0 summing to 1."""
    rule = "must be three finite shares >= 0 summing to 1, e.g. (0.4, 0.4, 0.2)"
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 3:
        raise refuse("selection", value, rule)
    try:
        split = tuple(number("selection", s, 0.0) for s in value)
    except ConfigError:
        raise refuse("selection", value, rule) from None
    if abs(sum(split) - 1.0) > 1e-9:
        raise refuse("selection", value, rule)
    return split


def population(value, split: tuple[float, float, float]) -> int:
    """The population size I: an even integer for which the rank slices of ``split`` fit (:func:`slices_fit`)."""
    smallest = next((i for i in range(2, POPULATION_SEARCH + 1, 2) if slices_fit(i, split)), None)
    if smallest is None:
        raise refuse(
            "selection",
            split,
            "its three rank slices (best, from rank 2I/3, worst) must each keep a rank "
            f"without overlapping for some even population <= {POPULATION_SEARCH}",
        )
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < smallest or value % 2:
        raise refuse(
            "population",
            value,
            f"must be an even integer >= {smallest} (parents are paired; the "
            f"smallest that selection {split} admits)",
        )
    if not slices_fit(int(value), split):  # a rounding corner above the smallest
        raise refuse("selection", split, f"a rank slice is empty or two overlap for population {value}")
    return int(value)


# ---------------------------------------------------------------------- survivor ranks
def rank_slices(I: int, split: tuple[float, float, float]) -> tuple[range, range, range]:
    """The survivor ranks of the 2I sorted parents+offspring (descending fitness), paper Section IV.

    Best ``n1 = round(split[0] I)`` ranks from 0, ``n2 = round(split[1] I)`` ranks from ``floor(2I/3)``,
    and the worst ``I - n1 - n2`` ranks (ending at 2I-1). For I = 100: 0..39, 66..105, 180..199.
    """
    n1, n2, start2 = round(split[0] * I), round(split[1] * I), (2 * I) // 3
    return range(n1), range(start2, start2 + n2), range(I + n1 + n2, 2 * I)


def slices_fit(I: int, split: tuple[float, float, float]) -> bool:
    """True when each slice of :func:`rank_slices` holds a rank and no two overlap."""
    best, middle, worst = rank_slices(I, split)
    return (
        min(len(best), len(middle), len(worst)) >= 1
        and best.stop <= middle.start
        and middle.stop <= worst.start
    )
