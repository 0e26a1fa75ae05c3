"""``skycache bound``: the certified upper bound on a scenario's optimum alone (no solve)."""

from __future__ import annotations

import argparse
import json
import time

from skycache.cli.common import add_scenario_options, add_scheme_options, scheme_from_args


def register(sub: argparse._SubParsersAction) -> None:
    from skycache.kernels.bound import METHODS

    p = sub.add_parser(
        "bound",
        help="the certified upper bound on P1's optimum for a scenario and scheme (docs/bound.md)",
    )
    add_scenario_options(p)
    add_scheme_options(p)
    p.add_argument(
        "--method",
        choices=METHODS,
        default="dp",
        help="dp: cell dynamic programme keeping speed, end points and flight energy (default); "
        "box: every slot at the flight box's best point (fast, looser)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from skycache.kernels.bound import scheme_bound

    scheme = scheme_from_args(args)
    t0 = time.perf_counter()
    per_uav = scheme_bound(scheme, method=args.method)
    seconds = time.perf_counter() - t0
    sc = scheme.scenario
    record = {
        "scheme": scheme.name,
        "method": args.method,
        "T": sc.T,
        "M": sc.M,
        "bound_mbit": float(per_uav.sum()) / 1e6,
        "uav_bound_mbit": (per_uav / 1e6).tolist(),
        "seconds": seconds,
    }
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        uavs = ", ".join(f"{b:.4f}" for b in record["uav_bound_mbit"])
        print(
            f"bound ({args.method}) on {scheme.name}, T = {sc.T:g} s, M = {sc.M}: {record['bound_mbit']:.4f} Mbit "
            f"(per UAV {uavs}); no feasible point delivers more; {seconds:.1f} s"
        )
    return 0
