"""Progress reporting for long runs: a rich progress bar that shows the current best objective."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

ProgressCallback = Callable[[int, int, float], None]
"""``callback(done, total, best)``: steps done, steps planned, current best total objective [bit]."""


@contextmanager
def progress_bar(description: str, enabled: bool = True) -> Iterator[ProgressCallback]:
    """A context manager yielding a :data:`ProgressCallback` that drives a rich bar on stderr."""
    if not enabled:
        yield lambda done, total, best: None
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("best {task.fields[best]:.3f} Mbit"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task(description, total=None, best=0.0)

        def update(done: int, total: int, best: float) -> None:
            bar.update(task, completed=done, total=total, best=best / 1e6)

        yield update
