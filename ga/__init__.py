"""The paper's genetic algorithm (Section IV) on numpy, Warp and Taichi engines; see docs/ga.md.

>>> from skycache.ga import GAConfig, run_ga                      # doctest: +SKIP
>>> run_ga(Scenario.preset("reference"), GAConfig(max_generations=500), backend="warp").total_throughput
"""

from skycache.ga.algorithm import run_ga, run_ga_batch
from skycache.ga.config import GAConfig

__all__ = ["GAConfig", "run_ga", "run_ga_batch"]
