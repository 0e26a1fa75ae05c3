"""What a DRL training records per episode, and the progress report it drives (shared by both agents)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from skycache.progress import ProgressCallback
from skycache.solution import Solution


class TrainingLog:
    """Every finished training episode and greedy evaluation, reported as ``progress(done, total, best_bits)``.

    ``best_bits`` is the best kernels-evaluated total throughput of a *feasible* episode seen so far,
    training episode or greedy evaluation (0 while none was feasible); ``best`` holds that episode
    (:class:`Candidate`), which the solver reports unless it finds a better one (it never reports less).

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
        self.evaluations: list[tuple[int, float, bool]] = []
        """(episodes done, throughput [bit], feasible) of every greedy evaluation."""
        self.best: Candidate | None = None
        self.best_policy: Candidate | None = None
        """The best feasible greedy evaluation, with a snapshot of its actor."""
        self.rollbacks: list[int] = []
        """Episodes after which training was set back to :attr:`best_policy` (``DRLConfig.rollback``)."""

    @property
    def best_bits(self) -> float:
        """Throughput [bit] of the best feasible episode seen (0 if none)."""
        return self.best.throughput if self.best is not None else 0.0

    def record(self, info: dict[str, Any], episode_return: float) -> None:
        """Add one finished episode: ``info`` is the environment's final info, ``episode_return`` its shaped return."""
        self.throughput.append(info["throughput"])
        self.feasible.append(info["feasible"])
        self.returns.append(episode_return)
        self.offer(info, f"training episode {len(self.throughput)}")
        self.best_history.append(self.best_bits)
        if self.progress is not None:
            self.progress(len(self.throughput), self.episodes, self.best_bits)

    @property
    def policy_bits(self) -> float:
        """Throughput [bit] of the best feasible greedy evaluation (0 if none)."""
        return self.best_policy.throughput if self.best_policy is not None else 0.0

    def record_evaluation(self, episodes_done: int, info: dict[str, Any], policy: Any = None) -> None:
        """Add the greedy evaluation after ``episodes_done`` episodes; ``policy`` (a snapshot of its actor,
        given when it beats :attr:`best_policy`) is kept with it. The last ``best_history`` entry is raised
        to the best feasible episode seen."""
        self.evaluations.append((episodes_done, info["throughput"], info["feasible"]))
        source = f"evaluation after episode {episodes_done}"
        if policy is not None and info["feasible"] and info["throughput"] > self.policy_bits:
            self.best_policy = Candidate(info["throughput"], info["solution"], source, policy)
        self.offer(info, source, policy)
        if self.best_history:
            self.best_history[-1] = self.best_bits

    def offer(self, info: dict[str, Any], source: str, policy: Any = None) -> bool:
        """Keep the episode of final ``info`` if it is feasible and better than the best so far."""
        if not info["feasible"] or info["throughput"] <= self.best_bits:
            return False
        self.best = Candidate(info["throughput"], info["solution"], source, policy)
        return True


@dataclass(frozen=True)
class Candidate:
    """A feasible episode: total throughput [bit], its Solution, where it came from, the actor snapshot (or None)."""

    throughput: float
    solution: Solution
    source: str
    policy: Any = None
