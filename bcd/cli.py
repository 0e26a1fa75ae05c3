"""``skycache solve --algo bcd``: the BCD's own options (prefixed ``--bcd-``) and the :class:`BCDConfig` they describe."""

from __future__ import annotations

import argparse
import dataclasses
from types import SimpleNamespace

from skycache.bcd.config import ACCEPTANCE_MODES, DTS_METHODS, POWER_SURROGATES, START_SETS, BCDConfig

_DEFAULT = SimpleNamespace(**{f.name: f.default for f in dataclasses.fields(BCDConfig)
                              if f.default is not dataclasses.MISSING})
"""The BCDConfig defaults, read without building (and validating) a config, so the parser stays
free of the cvxpy import (building the config imports it, to check the solver names)."""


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
                       help="DTS block: Theorem 1 (monotone: or the exact LP where better; paper: LP repair "
                            "when it breaks 29b/29d) or the exact LP alone")
    group.add_argument("--bcd-acceptance", choices=ACCEPTANCE_MODES, default=_DEFAULT.acceptance,
                       help="monotone (never lower F, stop on the best point; default) or paper (Algorithm 1 as printed)")
    group.add_argument("--bcd-starts", type=_starts, default=_DEFAULT.starts, metavar="{initial,structured,K}",
                       help="start points per UAV: the authors' initial point, every structured start, or the "
                            "first K (default: 2 under monotone acceptance, initial under paper)")
    group.add_argument("--bcd-power-surrogate", choices=POWER_SURROGATES, default=_DEFAULT.power_surrogate,
                       help="power step: exact concave log or the SCA minoriser (default exact)")
    group.add_argument("--bcd-workers", type=int, default=None,
                       help="worker processes over UAVs (default: 1 on <= 2 cores, else min(M, CPU count))")
    group.add_argument("--bcd-verbose", type=int, default=0, choices=(0, 1, 2),
                       help="1: one line per iteration, 2: also the solver log")


def _starts(text: str) -> str | int:
    """``--bcd-starts`` value: a start set name or an integer (its range is checked by BCDConfig)."""
    if text in START_SETS:
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(START_SETS)} or an integer, got {text!r}") from None


def config_from_args(args: argparse.Namespace) -> BCDConfig:
    """The :class:`BCDConfig` the ``--bcd-*`` options describe (validated)."""
    return BCDConfig(tau_bounds=tuple(args.bcd_tau_bounds), epsilon=args.bcd_epsilon, max_inner=args.bcd_max_inner,
                     max_outer=args.bcd_max_outer, solver=args.bcd_solver, lp_solver=args.bcd_lp_solver,
                     dts=args.bcd_dts, acceptance=args.bcd_acceptance, starts=args.bcd_starts,
                     power_surrogate=args.bcd_power_surrogate, workers=args.bcd_workers, verbose=args.bcd_verbose)

