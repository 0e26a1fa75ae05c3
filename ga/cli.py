"""``skycache solve --algo ga``: the GA's own options and the call into :func:`ga.algorithm.run_ga`."""

from __future__ import annotations

import argparse

from skycache.ga.algorithm import run_ga
from skycache.ga.config import GAConfig
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import Scheme

_DEFAULT = GAConfig()


def add_options(group: argparse._ArgumentGroup) -> None:
    """GA options: generations, population, stall, time budget, tau_max, history sampling."""
    group.add_argument("--generations", type=int, default=_DEFAULT.max_generations,
                       help=f"maximum generations (default {_DEFAULT.max_generations})")
    group.add_argument("--population", type=int, default=_DEFAULT.population,
                       help=f"individuals per UAV population, even (default {_DEFAULT.population})")
    group.add_argument("--stall", type=int, default=None, metavar="K",
                       help="stop after K generations without improvement (default: off)")
    group.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                       help="stop the loop after this wall time [s] (default: off)")
    group.add_argument("--tau-max", type=float, default=_DEFAULT.tau_max,
                       help=f"upper bound of the DTS ratio tau (default {_DEFAULT.tau_max})")
    group.add_argument("--history-every", type=int, default=_DEFAULT.history_every, metavar="K",
                       help=f"sample the best fitness every K generations (default {_DEFAULT.history_every})")


def solve(args: argparse.Namespace, scheme: Scheme, backend: str, device: str,
          progress: ProgressCallback) -> SolveResult:
    """Run the GA on ``scheme``: its scenario already carries the scheme, and applying a scheme
    twice changes nothing (``make_scheme`` is idempotent), so ``run_ga`` may apply it again."""
    config = GAConfig(population=args.population, max_generations=args.generations, seed=args.seed,
                      stall_generations=args.stall, time_budget_s=args.time_budget, tau_max=args.tau_max,
                      history_every=args.history_every)
    return run_ga(scheme.scenario, config, backend=backend, device=device, scheme=scheme.name, H=args.H,
                  progress=progress)
