"""Ctrl-C in a solver loop: the first SIGINT is deferred to the next safe point, a second one stops at once."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

INTERRUPTED = "interrupted"
"""Status of a result whose run was stopped by Ctrl-C (:class:`skycache.errors.SolveInterrupted`)."""
FIRST_INTERRUPT_NOTICE = "skycache: Ctrl-C: stopping after the step in flight (Ctrl-C again stops at once)"
"""The line :func:`deferred_interrupt` writes to stderr when it records the first SIGINT."""


@contextmanager
def deferred_interrupt() -> Iterator[Callable[[], bool]]:
    """Within: the first SIGINT is recorded (the callable yielded tells whether one came, and
    :data:`FIRST_INTERRUPT_NOTICE` goes to stderr) instead of raised, so the step in flight (a GA
    chunk, an IPOPT solve, a BCD outer iteration, a DRL episode) finishes and the solver's state
    stays consistent; a second SIGINT raises ``KeyboardInterrupt`` at once. Only in the main
    thread, and only where SIGINT has Python's default handler (elsewhere, e.g. nested in another
    solver's deferral, nothing changes and the callable stays False)."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield lambda: False
        return
    received: list[int] = []

    def record(signum: int, frame: object) -> None:
        if received:
            raise KeyboardInterrupt
        received.append(signum)
        _write_notice()

    signal.signal(signal.SIGINT, record)
    try:
        yield lambda: bool(received)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _write_notice() -> None:
    """:data:`FIRST_INTERRUPT_NOTICE` on stderr, from a signal handler. If the signal came in the middle
    of a write to ``sys.stderr`` (a progress line), Python refuses a re-entrant write to it: the notice
    then goes past its buffer, straight to the file descriptor, on a line of its own. Nothing is
    written where stderr is closed or has no descriptor."""
    try:
        print(FIRST_INTERRUPT_NOTICE, file=sys.stderr, flush=True)
        return
    except RuntimeError:  # re-entrant: the handler interrupted a write to sys.stderr
        pass
    except (OSError, ValueError):  # closed
        return
    try:
        os.write(sys.stderr.fileno(), f"\n{FIRST_INTERRUPT_NOTICE}\n".encode())
    except (OSError, ValueError):  # no descriptor (a replaced stream) or closed
        pass
