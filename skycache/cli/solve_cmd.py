"""``skycache solve --algo bcd|ga|drl``: run a solver, write the solution, summary and a plot.

The solvers come from the registry (:data:`skycache.solvers.SOLVERS`): each solver's ``cli``
module adds its own options (``add_options``) and turns them into its config
(``config_from_args``); this module owns the options common to all of them, builds the scheme
and calls :func:`skycache.solvers.solve`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from skycache.cli.common import add_backend_options, add_scenario_options, scenario_from_args
from skycache.progress import progress_bar
from skycache.schemes import DEFAULT_ALTITUDE, SCHEMES, make_scheme
from skycache.solvers import SOLVERS, get_solver, solve


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="optimise trajectories, DTS ratios and powers (GA, BCD, ...)")
    p.add_argument("--algo", choices=sorted(SOLVERS), default="ga",
                   help="solver (default: ga): " + "; ".join(f"{e.name}: {e.description}" for e in SOLVERS.values()))
    p.add_argument("--scheme", choices=SCHEMES, default="com", help="scheme of MODEL.md section 8 (default: com)")
    p.add_argument("--H", type=float, default=DEFAULT_ALTITUDE, help="altitude [m] of the 2d-2uav scheme (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/<algo>-<scheme>-<time>)")
    p.add_argument("--plot", action="store_true", help="also write trajectories.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="also print the summary as JSON")
    add_scenario_options(p)
    add_backend_options(p)
    for entry in SOLVERS.values():
        entry.cli().add_options(p.add_argument_group(f"{entry.name} options"))
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Options -> config and scheme (every bad value fails here, before any work) -> solve -> files."""
    args.out = args.out or f"runs/{args.algo}-{args.scheme}-{time.strftime('%Y%m%d-%H%M%S')}"
    config = get_solver(args.algo).cli().config_from_args(args)
    scheme = make_scheme(scenario_from_args(args), args.scheme, args.H)
    with progress_bar(f"{args.algo} {args.scheme}", enabled=not args.quiet) as progress:
        result = solve(args.algo, scheme, config, args.backend, args.device, progress)
    out = Path(args.out)
    paths = result.save(out)
    if args.plot:
        from skycache.plotting import plot_trajectories

        paths["plot"] = plot_trajectories(result.scenario, result.solution, out / "trajectories.png",
                                          f"{args.algo.upper()} {args.scheme}, T = {result.scenario.T:g} s")
    summary = result.summary()
    print(f"{args.algo} ({result.backend}/{result.device}), scheme {args.scheme}: total throughput "
          f"{summary['total_throughput_mbit']:.4f} Mbit "
          f"(per UAV {', '.join(f'{x:.3f}' for x in summary['throughput_mbit'])}), "
          f"feasible {all(summary['feasible'])}, {result.iterations} iterations, status {result.status}, "
          f"{result.timings.get('total', float('nan')):.3f} s")
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    if args.json:
        print(json.dumps(summary, indent=2))
    return 0
