"""What every solver (GA, BCD, DRL) returns, and how a result is written to disk."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skycache.evaluation import Evaluation
from skycache.progress import ITERATION_UNITS
from skycache.provenance import finite_json, provenance, write_atomic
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
    bound : float | None              upper bound [bit] on the scheme's optimal total throughput (the
                                      relaxation bound of ``kernels/bound.py``, attached by the registry's
                                      ``solve``); None when not computed
    uav_bounds : ndarray (M,) | None  the per-UAV bounds [bit] summing to ``bound``
    warnings : list of dict           the warnings the solve raised, captured instead of printed
                                      (:mod:`skycache.solver_warnings`): ``{"category", "message", "count"}``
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
    bound: float | None = None
    uav_bounds: np.ndarray | None = None
    warnings: list[dict] = field(default_factory=list)

    @property
    def throughput(self) -> np.ndarray:
        """Per-UAV throughput F [bit] by the numpy reference, shape (M,)."""
        return self.evaluation.throughput

    @property
    def total_throughput(self) -> float:
        """Total throughput [bit] by the numpy reference."""
        return float(self.throughput.sum())

    @property
    def gap(self) -> float | None:
        """Total throughput / :attr:`bound`, in (0, 1] for a feasible result (1: proven optimal); None without a bound."""
        return None if self.bound is None else self.total_throughput / self.bound

    @property
    def shortfall_pct(self) -> float | None:
        """How far the total throughput lies below :attr:`bound`, in percent: ``100 (1 - gap)`` (3.3 for a
        gap of 0.967: "within 3.3 % of the bound"); None without a bound."""
        return None if self.bound is None else 100.0 * (1.0 - self.total_throughput / self.bound)

    @property
    def certified(self) -> str | None:
        """What the bound proves, in words: ``"within 0.86 % of optimal"`` (no feasible point of the
        scheme is more than :attr:`shortfall_pct` above this one), or ``"0.3 % above the bound (not
        feasible)"``; None without a bound. The CLI's summary line and summary.json say this."""
        short = self.shortfall_pct
        if short is None:
            return None
        if short >= 0:
            return f"within {_pct_text(short)} % of optimal"
        return f"{_pct_text(-short)} % above the bound (not feasible)"

    def summary(self) -> dict:
        """JSON-ready summary: reference throughput and feasibility, the bound, the gap (``gap`` =
        ``bound_ratio`` = throughput / bound) and ``shortfall_pct`` (percent below the bound), time
        split, iterations and their unit, the warnings the solve raised."""
        ev = self.evaluation
        return {
            **self._identity(),
            "evaluations": self.evaluations,
            "timings_s": self.timings,
            "throughput_mbit": (ev.throughput / 1e6).tolist(),
            "total_throughput_mbit": float(ev.throughput.sum() / 1e6),
            "feasible": ev.feasible.tolist(),
            "bound_mbit": None if self.bound is None else self.bound / 1e6,
            "uav_bound_mbit": None
            if self.uav_bounds is None
            else (np.asarray(self.uav_bounds) / 1e6).tolist(),
            "gap": self.gap,
            "bound_ratio": self.gap,
            "shortfall_pct": self.shortfall_pct,
            "certified": self.certified,
            "warnings": self.warnings,
            "constraints": {k: v.tolist() for k, v in ev.constraints.items()},
            "M": self.scenario.M,
            "N": self.scenario.N,
            "T": self.scenario.T,
            "history_mbit": (np.asarray(self.history, dtype=float) / 1e6).tolist(),
            "info": self.info,
        }

    def _identity(self) -> dict:
        """Algorithm, scheme, backend, device, seed, status and iterations: the head of every record of a run."""
        return {
            "algorithm": self.algorithm,
            "scheme": self.scheme,
            "backend": self.backend,
            "device": self.device,
            "seed": self.seed,
            "status": self.status,
            "iterations": self.iterations,
            "iterations_unit": ITERATION_UNITS.get(self.algorithm, "iterations"),
        }

    def solver_record(self) -> dict:
        """What solved it (JSON-ready): algorithm, scheme, backend, device, seed, status, iterations and
        the solver's settings (``info["config"]`` where the solver reports them)."""
        record = self._identity()
        if isinstance(self.info.get("config"), dict):
            record["config"] = self.info["config"]
        return record

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``solution.npz``, ``solution.json``, ``scenario.toml`` and ``summary.json`` into ``out_dir``.

        Both solution files embed the scenario solved, :meth:`solver_record` and the provenance;
        ``summary.json`` is :meth:`summary` with the scenario, the solver record and the provenance
        (strict JSON: a non-finite number is ``null`` and listed under ``non_finite``). Every file is
        written atomically (``docs/files.md``).
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        solver = self.solver_record()
        paths = {
            name: self.solution.save(out / f"solution.{name}", self.scenario, solver)
            for name in ("npz", "json")
        }
        paths["scenario"] = write_atomic(out / "scenario.toml", self.scenario.to_toml_string())
        summary = {
            **self.summary(),
            "scenario": self.scenario.to_dict(),
            "solver": solver,
            "provenance": provenance(),
        }
        paths["summary"] = write_atomic(out / "summary.json", finite_json(summary))
        return paths


def _pct_text(x: float) -> str:
    """A percentage for text: two decimals (``0.86``), two significant digits below 0.1 (``0.043``)."""
    return f"{x:.2f}" if x >= 0.1 else f"{x:.2g}"
