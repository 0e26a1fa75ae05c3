"""The paper's genetic algorithm (Section IV) on numpy, Warp and Taichi engines; see docs/ga.md.

>>> from skycache.ga import GAConfig, solve                       # doctest: +SKIP
>>> solve(make_scheme(Scenario.preset("reference"), "com"), GAConfig(max_generations=500), backend="warp")
"""

from skycache.ga.algorithm import run_ga, run_ga_batch, solve
from skycache.ga.config import GAConfig

__all__ = ["GAConfig", "run_ga", "run_ga_batch", "solve"]
