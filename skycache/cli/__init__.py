"""The ``skycache`` command. Each subcommand lives in its own module with ``register(subparsers)``.

stdout carries results only: progress bars and every other rich output go to stderr. A
:class:`~skycache.errors.SkycacheError` is one line on stderr and exit code 2; Ctrl-C ends any
command with exit code 130 and one line, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

import rich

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
ERROR_EXIT = 2
INTERRUPTED_EXIT = solve_cmd.INTERRUPTED_EXIT


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage of ``skycache solve`` alone is dozens)."""

    def error(self, message: str):
        self.exit(ERROR_EXIT, f"{self.prog}: error: {message} (`{self.prog} --help` lists the options)\n")

    def parse_args(self, args=None, namespace=None) -> argparse.Namespace:
        """As argparse's, but an unknown option is reported by the (sub)command it was given to, whose
        ``--help`` lists the options (argparse leaves it to the top-level parser)."""
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            chosen_command(self, parsed).error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed


def chosen_command(parser: argparse.ArgumentParser, parsed: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost (sub)command parser that ``parsed`` went through (``skycache scenario show``'s for
    ``skycache scenario show ...``); ``parser`` itself when no subcommand was chosen."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            name = getattr(parsed, action.dest, None)
            if name in action.choices:
                return chosen_command(action.choices[name], parsed)
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="skycache", description="Multi-UAV cached IoT: model, GA, BCD, benchmarks")
    parser.add_argument("--version", action="version", version=f"skycache {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: bad input is one line on stderr and exit code 2, Ctrl-C exit code 130."""
    rich.reconfigure(stderr=True)
    args = None
    try:
        args = build_parser().parse_args(argv)
        return args.handler(args)
    except SkycacheError as exc:
        print(f"skycache: error: {exc}", file=sys.stderr)
        return ERROR_EXIT
    except KeyboardInterrupt:
        print(f"skycache: interrupted{_interrupt_note(args)}", file=sys.stderr)
        return INTERRUPTED_EXIT


def _interrupt_note(args: argparse.Namespace | None) -> str:
    """What survives an interrupted command, where something does (the results file of ``bench``)."""
    if getattr(args, "command", None) == "bench":
        return f"; every finished case is stored in {args.results} (the same command resumes)"
    return ""


if __name__ == "__main__":
    sys.exit(main())
