"""``skycache solve --algo ga``: the GA's own options and the :class:`GAConfig` they make."""

from __future__ import annotations

import argparse

from skycache.ga.algorithm import solve as solve_scheme
from skycache.ga.config import OPERATOR_SETS, GAConfig
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import Scheme

_DEFAULT = GAConfig()


def add_options(group: argparse._ArgumentGroup) -> None:
    """GA options: generations, population, operator set, stall, time budget, tau_max, history sampling."""
    group.add_argument("--generations", type=int, default=_DEFAULT.max_generations,
                       help=f"maximum generations (default {_DEFAULT.max_generations})")
    group.add_argument("--population", type=int, default=_DEFAULT.population,
                       help=f"individuals per UAV population, even, >= 6 (default {_DEFAULT.population})")
    group.add_argument("--ga-operators", default=_DEFAULT.operators, metavar="SET",
                       help=f"operator set: {', '.join(OPERATOR_SETS)} (default {_DEFAULT.operators}; "
                            "'paper' is the paper's GA, docs/ga.md)")
    group.add_argument("--stall", type=int, default=None, metavar="K",
                       help="stop after K generations without improvement (default: off)")
    group.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                       help="stop the loop after this wall time [s] (default: off)")
    group.add_argument("--tau-max", type=float, default=_DEFAULT.tau_max,
                       help=f"upper bound of the DTS ratio tau (default {_DEFAULT.tau_max})")
    group.add_argument("--history-every", type=int, default=_DEFAULT.history_every, metavar="K",
                       help=f"sample the best fitness every K generations (default {_DEFAULT.history_every})")


def config_from_args(args: argparse.Namespace) -> GAConfig:
    """The :class:`GAConfig` of the parsed options of :func:`add_options` and the common ``--seed``."""
    return GAConfig(population=args.population, max_generations=args.generations, seed=args.seed,
                    stall_generations=args.stall, time_budget_s=args.time_budget, tau_max=args.tau_max,
                    history_every=args.history_every, operators=args.ga_operators)


def solve(args: argparse.Namespace, scheme: Scheme, backend: str, device: str,
          progress: ProgressCallback) -> SolveResult:
    """Run the GA on ``scheme`` with the options in ``args``."""
    return solve_scheme(scheme, config_from_args(args), backend, device, progress)
