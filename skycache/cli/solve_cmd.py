"""``skycache solve --algo ga|bcd|drl``: run a solver, write the solution, summary and a plot.

Each algorithm module (``ALGORITHMS``) provides ``add_options(parser)`` for its own options and
``solve(args, scheme, backend, device, progress) -> SolveResult``; this module owns the options
common to all of them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time
from pathlib import Path

from skycache.cli.common import add_backend_options, add_scenario_options, scenario_from_args
from skycache.progress import progress_bar
from skycache.schemes import DEFAULT_ALTITUDE, SCHEMES, make_scheme

ALGORITHMS: dict[str, str] = {"ga": "skycache.ga.cli", "drl": "skycache.drl.cli", "bcd": "skycache.bcd.cli"}
"""Algorithm name -> module providing ``add_options`` and ``solve``."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="optimise trajectories, DTS ratios and powers (GA, BCD, ...)")
    p.add_argument("--algo", choices=sorted(ALGORITHMS), default="ga", help="solver (default: ga)")
    p.add_argument("--scheme", choices=SCHEMES, default="com", help="scheme of MODEL.md section 8 (default: com)")
    p.add_argument("--H", type=float, default=DEFAULT_ALTITUDE, help="altitude [m] of the 2d-2uav scheme (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/<algo>-<scheme>-<time>)")
    p.add_argument("--plot", action="store_true", help="also write trajectories.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="also print the summary as JSON")
    add_scenario_options(p)
    add_backend_options(p)
    for name, module in ALGORITHMS.items():
        importlib.import_module(module).add_options(p.add_argument_group(f"{name} options"))
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scheme = make_scheme(scenario_from_args(args), args.scheme, args.H)
    module = importlib.import_module(ALGORITHMS[args.algo])
    with progress_bar(f"{args.algo} {args.scheme}", enabled=not args.quiet) as progress:
        result = module.solve(args, scheme, args.backend, args.device, progress)
    out = Path(args.out or f"runs/{args.algo}-{args.scheme}-{time.strftime('%Y%m%d-%H%M%S')}")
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
