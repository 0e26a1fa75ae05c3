"""``skycache scenario show``: every parameter with its unit, and the derived constants."""

from __future__ import annotations

import argparse
import json

from skycache.cli.common import add_scenario_options, scenario_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenario", help="inspect a scenario")
    actions = p.add_subparsers(dest="action", required=True)
    show = actions.add_parser("show", help="print every parameter with its unit and the derived constants")
    add_scenario_options(show)
    show.add_argument("--json", action="store_true", help="machine-readable output")
    show.add_argument("--toml", action="store_true", help="print as a scenario TOML file")
    show.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args)
    if args.json:
        print(json.dumps({"parameters": sc.to_dict(), "derived": sc.derived()}, indent=2))
    elif args.toml:
        print(sc.to_toml_string(), end="")
    else:
        width = max(len(n) for n, *_ in sc.describe())
        for name, value, unit, doc in sc.describe():
            print(f"{name:<{width}}  {_fmt(value):<44} [{unit}]  {doc}")
        print("\nderived (docs/model.md section 3)")
        for name, value in sc.derived().items():
            print(f"{name:<{width}}  {_fmt(value)}")
    return 0


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return f"{value:.10g}" if isinstance(value, float) else str(value)
