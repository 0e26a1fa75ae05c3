"""``skycache solve --algo bcd``: the BCD's own options (prefixed ``--bcd-``) and the solve entry point."""

from __future__ import annotations

import argparse
import dataclasses
from types import SimpleNamespace

from skycache.bcd.config import DTS_METHODS, POWER_SURROGATES, BCDConfig
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import Scheme

_DEFAULT = SimpleNamespace(**{f.name: f.default for f in dataclasses.fields(BCDConfig)
                              if f.default is not dataclasses.MISSING})
"""The BCDConfig defaults, read without building (and validating) a config, so the parser stays
free of the cvxpy import; ``solve`` imports the solver."""


def add_options(group: argparse._ArgumentGroup) -> None:
    """Register the ``--bcd-*`` options (defaults from :class:`BCDConfig`)."""
    group.add_argument("--bcd-tau-bounds", nargs=2, type=float, metavar=("LOW", "HIGH"), default=_DEFAULT.tau_bounds,
                       help="Theorem 1 safeguard replacements for tau <= 0 / >= 1 (default 0.1 0.9)")
    group.add_argument("--bcd-epsilon", type=float, default=_DEFAULT.epsilon,
                       help="relative improvement that stops the inner and outer loops (default 1e-4)")
    group.add_argument("--bcd-max-inner", type=int, default=_DEFAULT.max_inner, help="inner iterations cap (default 20)")
    group.add_argument("--bcd-max-outer", type=int, default=_DEFAULT.max_outer, help="outer iterations cap (default 10)")
    group.add_argument("--bcd-solver", default=_DEFAULT.solver, help="cvxpy solver of the SCA subproblems (default CLARABEL)")
    group.add_argument("--bcd-lp-solver", default=_DEFAULT.lp_solver, help="cvxpy solver of the DTS LP (default CLARABEL; HIGHS gives vertex solutions)")
    group.add_argument("--bcd-dts", choices=DTS_METHODS, default=_DEFAULT.dts,
                       help="DTS block: Theorem 1 closed form (LP repair when it breaks 29b/29d) or the exact LP")
    group.add_argument("--bcd-power-surrogate", choices=POWER_SURROGATES, default=_DEFAULT.power_surrogate,
                       help="power step: exact concave log or the SCA minoriser (default exact)")
    group.add_argument("--bcd-workers", type=int, default=None,
                       help="worker processes over UAVs (default: 1 on <= 2 cores, else min(M, CPU count))")
    group.add_argument("--bcd-verbose", type=int, default=0, choices=(0, 1, 2),
                       help="1: one line per iteration, 2: also the solver log")


def config_from_args(args: argparse.Namespace) -> BCDConfig:
    """The :class:`BCDConfig` the ``--bcd-*`` options describe (validated)."""
    return BCDConfig(tau_bounds=tuple(args.bcd_tau_bounds), epsilon=args.bcd_epsilon, max_inner=args.bcd_max_inner,
                     max_outer=args.bcd_max_outer, solver=args.bcd_solver, lp_solver=args.bcd_lp_solver,
                     dts=args.bcd_dts, power_surrogate=args.bcd_power_surrogate, workers=args.bcd_workers,
                     verbose=args.bcd_verbose)


def solve(args: argparse.Namespace, scheme: Scheme, backend: str, device: str,
          progress: ProgressCallback) -> SolveResult:
    """Run Algorithm 1 on ``scheme`` from the authors' initial point."""
    from skycache.bcd.solver import solve_scheme

    return solve_scheme(scheme, config_from_args(args), backend, device, None, progress)
