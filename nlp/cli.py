"""``skycache solve --algo nlp``: the NLP solver's options (prefixed ``--nlp-``) and the :class:`NLPConfig` they describe."""

from __future__ import annotations

import argparse

from skycache.nlp.config import START_KINDS, NLPConfig

_DEFAULT = NLPConfig()


def add_options(group: argparse._ArgumentGroup) -> None:
    """Register the ``--nlp-*`` options (defaults from :class:`NLPConfig`; the seed is the common ``--seed``)."""
    group.add_argument("--nlp-kinds", type=_kinds, default=_DEFAULT.kinds, metavar="KIND[,KIND...]",
                       help=f"start families in order, from {', '.join(START_KINDS)} "
                            f"(default {','.join(_DEFAULT.kinds)})")
    group.add_argument("--nlp-hover-points", type=int, default=_DEFAULT.hover_points,
                       help=f"hover starts between Ws and Wd (default {_DEFAULT.hover_points})")
    group.add_argument("--nlp-two-phase", type=int, default=_DEFAULT.two_phase,
                       help=f"two-phase starts (BS dwell lengths, default {_DEFAULT.two_phase})")
    group.add_argument("--nlp-random-starts", type=int, default=_DEFAULT.random_starts,
                       help="random hover starts when 'random' is among the kinds (default 0)")
    group.add_argument("--nlp-max-starts", type=int, default=None, help="cap on starts per UAV (default: none)")
    group.add_argument("--nlp-max-iter", type=int, default=_DEFAULT.max_iter,
                       help=f"IPOPT iterations per start (default {_DEFAULT.max_iter})")
    group.add_argument("--nlp-tol", type=float, default=_DEFAULT.tol, help=f"IPOPT tolerance (default {_DEFAULT.tol:g})")
    group.add_argument("--nlp-print-level", type=int, default=_DEFAULT.print_level,
                       help="IPOPT print level 0..12 (default 0)")
    group.add_argument("--nlp-no-lp-tau", action="store_true",
                       help="skip the final exact LP for tau at the best trajectory and powers")
    group.add_argument("--nlp-time-budget", type=float, default=None, metavar="SECONDS",
                       help="wall-time budget of the starts, shared by the UAVs (default: none)")


def _kinds(text: str) -> tuple[str, ...]:
    """``--nlp-kinds`` value: comma-separated names (checked by NLPConfig)."""
    return tuple(k.strip() for k in text.split(",") if k.strip())


def config_from_args(args: argparse.Namespace) -> NLPConfig:
    """The :class:`NLPConfig` of the parsed ``--nlp-*`` options and the common ``--seed`` (validated)."""
    return NLPConfig(kinds=args.nlp_kinds, hover_points=args.nlp_hover_points, two_phase=args.nlp_two_phase,
                     random_starts=args.nlp_random_starts, max_starts=args.nlp_max_starts,
                     max_iter=args.nlp_max_iter, tol=args.nlp_tol, print_level=args.nlp_print_level,
                     lp_tau=not args.nlp_no_lp_tau, seed=args.seed, time_budget_s=args.nlp_time_budget)
