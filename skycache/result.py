"""What every solver (GA, BCD, DRL) returns, and how a result is written to disk."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skycache.evaluation import Evaluation
from skycache.scenario import Scenario
from skycache.solution import Solution


@dataclass
class SolveResult:
    """One solver run: plain data, including the float64 reference evaluation its solver computed.

    Attributes
    ----------
    algorithm, scheme : str           e.g. "ga", "com"
    scenario : Scenario               the scenario actually solved (after the scheme)
    solution : Solution               the best solution found, (M, ...) arrays
    evaluation : Evaluation           ``solution`` evaluated by the float64 numpy reference (shape (M,)):
                                      the numbers to trust, computed once by the solver
    history : ndarray (K,)            best total objective [bit] after each iteration/generation
                                      (GA: possibly sampled every few generations; see ``info``)
    iterations : int                  BCD iterations / GA generations done
    evaluations : int                 model evaluations (GA: fitness evaluations)
    timings : dict[str, float]        [s], e.g. {"setup": .., "init": .., "loop": .., "total": ..}
    status : str                      why it stopped ("max_generations", "stall", "converged", ...)
    backend, device : str             compute backend of the model evaluations
    seed : int | None
    info : dict                       algorithm-specific extras (JSON-serialisable)
    """

    algorithm: str
    scheme: str
    scenario: Scenario
    solution: Solution
    evaluation: Evaluation
    history: np.ndarray
    iterations: int
    evaluations: int
    timings: dict[str, float]
    status: str
    backend: str = "numpy"
    device: str = "cpu"
    seed: int | None = None
    info: dict = field(default_factory=dict)

    @property
    def throughput(self) -> np.ndarray:
        """Per-UAV throughput F [bit] by the numpy reference, shape (M,)."""
        return self.evaluation.throughput

    @property
    def total_throughput(self) -> float:
        """Total throughput [bit] by the numpy reference."""
        return float(self.throughput.sum())

    def summary(self) -> dict:
        """JSON-ready summary: reference throughput and feasibility, time split, iterations."""
        ev = self.evaluation
        return {
            "algorithm": self.algorithm, "scheme": self.scheme, "backend": self.backend, "device": self.device,
            "seed": self.seed, "status": self.status, "iterations": self.iterations,
            "evaluations": self.evaluations, "timings_s": self.timings,
            "throughput_mbit": (ev.throughput / 1e6).tolist(),
            "total_throughput_mbit": float(ev.throughput.sum() / 1e6),
            "feasible": ev.feasible.tolist(),
            "constraints": {k: v.tolist() for k, v in ev.constraints.items()},
            "M": self.scenario.M, "N": self.scenario.N, "T": self.scenario.T,
            "history_mbit": (np.asarray(self.history, dtype=float) / 1e6).tolist(),
            "info": self.info,
        }

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``solution.npz``, ``solution.json``, ``scenario.toml`` and ``summary.json`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"npz": self.solution.save(out / "solution.npz"), "json": self.solution.save(out / "solution.json"),
                 "scenario": self.scenario.to_toml(out / "scenario.toml"), "summary": out / "summary.json"}
        paths["summary"].write_text(json.dumps(self.summary(), indent=2))
        return paths
