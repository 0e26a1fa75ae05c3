"""The ``skycache`` command. Each subcommand lives in its own module with ``register(subparsers)``."""

from __future__ import annotations

import argparse
import sys

from skycache import __version__
from skycache.cli import (
    backends_cmd,
    bench_cmd,
    cluster_cmd,
    evaluate_cmd,
    report_cmd,
    scenario_cmd,
    solve_cmd,
)
from skycache.errors import SkycacheError

COMMANDS = [scenario_cmd, evaluate_cmd, solve_cmd, backends_cmd, bench_cmd, report_cmd, cluster_cmd]
"""Subcommand modules, in the order ``skycache --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skycache", description="Multi-UAV cached IoT: model, GA, BCD, benchmarks")
    parser.add_argument("--version", action="version", version=f"skycache {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: a :class:`SkycacheError` is printed as one line on stderr, exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except SkycacheError as exc:
        print(f"skycache: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
