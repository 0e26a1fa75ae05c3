"""Progress reporting for long runs, on stderr: named stages, each counted in its own unit.

A solver reports ``progress(done, total, best)`` (:data:`ProgressCallback`); a solver made of
stages (the portfolio ``best``: GA seed, polish, NLP starts) names each before it starts with
:func:`begin_stage`, so ``done``/``total`` count that stage's own steps (generations, starts, block
updates) and are never summed across stages. :func:`progress_bar` draws a rich bar per stage where
stderr is a terminal, and otherwise (a log file, a pipe, CI) plain lines: one when a stage begins,
at most one every :data:`PLAIN_EVERY_S` seconds while it runs, and one when it ends.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

ProgressCallback = Callable[[int, int, float], None]
"""``callback(done, total, best)``: steps done, steps planned, current best total objective [bit]."""

PROGRESS_UNITS = {"ga": "generations", "bcd": "block updates", "nlp": "starts", "drl": "episodes"}
"""What one step of a solver's ``progress`` is (BCD: ``total`` is the most block updates its runs may take)."""
ITERATION_UNITS = {
    "ga": "generations",
    "bcd": "outer BCD iterations",
    "nlp": "IPOPT iterations",
    "drl": "training episodes",
    "best": "iterations summed over the stages (info.stages: each stage's in its own unit)",
}
"""What :attr:`skycache.result.SolveResult.iterations` counts, per solver."""
STAGE_NAMES = {"ga": "GA", "bcd": "BCD", "nlp": "NLP starts", "drl": "DRL training"}
"""The stage name of a solver's progress (the portfolio's seeds: ``"GA seed"``, ``"BCD seed"``)."""
PLAIN_EVERY_S = 10.0
"""Without a terminal: the least seconds between two progress lines of one stage."""


def begin_stage(progress: ProgressCallback | None, name: str, unit: str) -> None:
    """Tell ``progress`` that a new stage ``name`` begins, whose steps are ``unit``; a plain callable
    without a ``stage`` method (an API user's) is left alone."""
    stage = getattr(progress, "stage", None)
    if stage is not None:
        stage(name, unit)


class StageProgress:
    """A :data:`ProgressCallback` with named stages, drawn by a rich ``Progress`` or as plain lines.

    ``stage``, ``unit``, ``done``, ``total``, ``best`` [bit] are the latest report (for a message
    after Ctrl-C); ``stages`` lists ``(name, done, total, unit)`` of every stage that reported.
    """

    def __init__(
        self, description: str, unit: str, bar: Progress | None = None, stream: TextIO | None = None
    ) -> None:
        self.description, self.bar, self.stream = description, bar, stream
        self.stage_name, self.unit = "", unit
        self.done, self.total, self.best = 0, 0, math.nan
        self.stages: list[tuple[str, int, int, str]] = []
        self._task = None
        self._started = self._printed = time.perf_counter()

    def stage(self, name: str, unit: str) -> None:
        """End the current stage (its last line) and begin ``name``, counted in ``unit``."""
        self._end()
        self.stage_name, self.unit, self.done, self.total = name, unit, 0, 0
        self._task = None
        self._started = time.perf_counter()

    def __call__(self, done: int, total: int, best: float) -> None:
        self.done, self.total, self.best = done, total, best
        if self._task is None:
            self._begin()
        self.stages[-1] = (self._label(), done, total, self.unit)
        if self.bar is not None:
            self.bar.update(self._task, completed=done, total=total, best=_mbit(best))
        elif self.stream is not None and time.perf_counter() - self._printed >= PLAIN_EVERY_S:
            self._line("")

    def close(self) -> None:
        """End the last stage (its final plain line)."""
        self._end()

    def _label(self) -> str:
        return self.stage_name or self.description

    def _begin(self) -> None:
        self.stages.append((self._label(), 0, self.total, self.unit))
        self._task = 0
        if self.bar is not None:
            name = f"{self.description}: {self.stage_name}" if self.stage_name else self.description
            self._task = self.bar.add_task(name, total=None, best=0.0, unit=self.unit)
        elif self.stream is not None:
            self._line("")

    def _end(self) -> None:
        if self._task is not None and self.bar is None and self.stream is not None:
            self._line("done: ")
        self._task = None

    def _line(self, what: str) -> None:
        name = f"{self.description}: {self.stage_name}" if self.stage_name else self.description
        print(
            f"{name}: {what}{self.done}/{self.total} {self.unit}, best {_mbit(self.best):.3f} Mbit, "
            f"{time.perf_counter() - self._started:.1f} s",
            file=self.stream,
            flush=True,
        )
        self._printed = time.perf_counter()


def _mbit(bits: float) -> float:
    return 0.0 if math.isnan(bits) else bits / 1e6


@contextmanager
def progress_bar(
    description: str, enabled: bool = True, unit: str = "steps", plain: bool | None = None
) -> Iterator[StageProgress]:
    """A :class:`StageProgress` on stderr for the block's duration: rich bars where stderr is a
    terminal, plain lines otherwise (``plain`` forces either; ``enabled=False``: nothing is drawn)."""
    if not enabled:
        yield StageProgress(description, unit)
        return
    if plain is None:
        plain = not sys.stderr.isatty()
    if plain:
        report = StageProgress(description, unit, stream=sys.stderr)
        try:
            yield report
        finally:
            report.close()
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[unit]}, best {task.fields[best]:.3f} Mbit"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        report = StageProgress(description, unit, bar=bar)
        yield report
