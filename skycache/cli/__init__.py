"""The ``skycache`` command. Each subcommand lives in its own module with ``register(subparsers)``.

stdout carries results only: progress bars and every other rich output go to stderr. A
:class:`~skycache.errors.SkycacheError` is one line on stderr and exit code 2; Ctrl-C ends any
command with exit code 130 and one line, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import sys

import rich

from skycache import __version__
from skycache.cli import (
    backends_cmd,
    bench_cmd,
    bound_cmd,
    cluster_cmd,
    evaluate_cmd,
    report_cmd,
    scenario_cmd,
    solve_cmd,
)
from skycache.errors import OutputStreamError, SkycacheError

COMMANDS = [
    scenario_cmd,
    evaluate_cmd,
    solve_cmd,
    bound_cmd,
    backends_cmd,
    bench_cmd,
    report_cmd,
    cluster_cmd,
]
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
    """Entry point: bad input is one line on stderr and exit code 2, Ctrl-C exit code 130.

    Standard output is guarded (:class:`_StdoutGuard`): a reader that stops reading (``| head``)
    ends the command silently with :data:`BROKEN_PIPE_EXIT`; a full or closed stdout is one line
    on stderr and exit code 2 (a closed one is refused before any work); neither leaves a
    traceback or an "Exception ignored" at the interpreter's last flush.
    """
    rich.reconfigure(stderr=True)
    args = None
    saved = sys.stdout
    guard = _StdoutGuard(saved) if saved is not None else None
    if guard is not None:
        sys.stdout = guard
    try:
        try:
            args = build_parser().parse_args(argv)
            args.argv = list(sys.argv[1:] if argv is None else argv)  # what the user typed, for messages
            if args.command != "cluster" and _stdout_closed(saved):
                raise OutputStreamError(
                    "standard output is closed, so the results have nowhere to go; redirect it to a "
                    "file or to /dev/null instead of closing it (>&-)"
                )
            return args.handler(args)
        finally:
            if guard is not None:
                guard.flush()  # here, not at interpreter exit: a failure is reported like any other
    except _StdoutFailed as failed:
        return _stdout_failed(failed.error, saved)
    except SkycacheError as exc:
        print(f"skycache: error: {exc}", file=sys.stderr)
        return ERROR_EXIT
    except KeyboardInterrupt:
        print(f"skycache: interrupted{_interrupt_note(args)}", file=sys.stderr)
        return INTERRUPTED_EXIT
    finally:
        if sys.stdout is guard:
            sys.stdout = saved


BROKEN_PIPE_EXIT = 141
"""Exit code when the reader of stdout went away (``skycache scenario show | head -1``): 128 +
SIGPIPE, what a shell reports for any Unix tool ended by that signal (seen only with ``set -o
pipefail``; the pipeline's own status is the reader's). Nothing is printed: the reader asked for
no more."""


class _StdoutFailed(BaseException):
    """A write to (or flush of) standard output failed; a ``BaseException`` so that no handler's
    ``except Exception`` takes it for its own failure."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class _StdoutGuard:
    """``sys.stdout`` while a command runs: the stream it wraps, except that a failed write or flush
    raises :class:`_StdoutFailed`, so the failure is known to be stdout's (not another file's)."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _StdoutFailed(exc) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            raise _StdoutFailed(exc) from None
        except ValueError:  # flushing a closed file object: nothing is left to write
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _stdout_closed(stream) -> bool:
    """True when stdout is closed: Python found no file descriptor 1 at start, or it was closed since."""
    if stream is None:
        return True
    try:
        fd = stream.fileno()
    except (OSError, ValueError, AttributeError):
        return False  # not a file (a test's capture buffer): writable as far as anyone can tell
    try:
        os.fstat(fd)
    except OSError:
        return True
    return False


def _stdout_failed(error: OSError, stream) -> int:
    """Silence stdout for the rest of the process (its buffer is flushed once more at exit, as the
    Python docs advise: onto /dev/null), then the exit code: quiet :data:`BROKEN_PIPE_EXIT` for a
    reader that went away, else one line and :data:`ERROR_EXIT`."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    if isinstance(error, BrokenPipeError):
        return BROKEN_PIPE_EXIT
    why = "it is closed" if error.errno == errno.EBADF else (error.strerror or str(error))
    print(
        f"skycache: error: standard output cannot be written ({why}); the results printed there are lost "
        "(files the command wrote are complete)",
        file=sys.stderr,
    )
    return ERROR_EXIT


def _interrupt_note(args: argparse.Namespace | None) -> str:
    """What survives an interrupted command, where something does (the results file of ``bench``)."""
    if getattr(args, "command", None) == "bench":
        return f"; every finished case is stored in {args.results} (the same command resumes)"
    return ""


if __name__ == "__main__":
    sys.exit(main())
