"""What a DRL training records per episode, and the progress report it drives (shared by both agents)."""

from __future__ import annotations

from typing import Any

from skycache.progress import ProgressCallback


class TrainingLog:
    """Every finished training episode, reported as ``progress(done, total, best_bits)``.

    ``best_bits`` is the best kernels-evaluated total throughput of a *feasible* training episode
    so far (0 while none was feasible).

    Parameters
    ----------
    episodes : int               training episodes planned (the ``total`` of the progress report)
    progress : callable or None  called after every episode
    """

    def __init__(self, episodes: int, progress: ProgressCallback | None) -> None:
        self.episodes, self.progress = episodes, progress
        self.throughput: list[float] = []
        self.feasible: list[bool] = []
        self.returns: list[float] = []
        self.best_history: list[float] = []

    def record(self, info: dict[str, Any], episode_return: float) -> None:
        """Add one finished episode: ``info`` is the environment's final info, ``episode_return`` its shaped return."""
        self.throughput.append(info["throughput"])
        self.feasible.append(info["feasible"])
        self.returns.append(episode_return)
        best = max(
            self.best_history[-1] if self.best_history else 0.0,
            info["throughput"] if info["feasible"] else 0.0,
        )
        self.best_history.append(best)
        if self.progress is not None:
            self.progress(len(self.throughput), self.episodes, best)
