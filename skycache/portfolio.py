"""The portfolio solver ``best``: other solvers' results seed the multi-start NLP, per UAV the best is kept.

Stages, in order (docs/solvers.md gives the measurements behind the defaults):

1. the seed solvers (:func:`seed_solvers`), through the registry: the GA for at most
   ``ga_generations`` generations on the call's backend and device, stopped once it stops paying
   (the stall rule: ``ga_stall_generations`` generations without raising the seed's best total
   fitness by more than the relative ``ga_stall_rtol``; :class:`skycache.ga.GAConfig`'s
   ``stall_generations``/``stall_rtol``), the BCD with its defaults (on numpy);
2. each seed's solution polished by :func:`skycache.nlp.polish` (the exact LP for tau, then IPOPT
   from there);
3. the multi-start NLP (:func:`skycache.nlp.solve`) from its generated starts ``nlp_kinds``, with
   what is left of ``time_budget_s``.

UAVs are independent given their end points (MODEL.md section 1), so the result takes, per UAV,
the best point the float64 reference admits among every stage's result (feasible beats
infeasible, then the larger throughput): it is never below any stage's result, UAV by UAV.

The module is the ``best`` entry of the registry (:data:`skycache.solvers.SOLVERS`): ``solve`` is
its solver face and :class:`PortfolioConfig` its options (``skycache solve --algo best --best-...``).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from skycache.errors import ConfigError
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.nlp.config import START_KINDS
from skycache.progress import ITERATION_UNITS, PROGRESS_UNITS, STAGE_NAMES, ProgressCallback, begin_stage
from skycache.result import SolveResult
from skycache.schemes import Scheme
from skycache.solution import Solution
from skycache.solver_warnings import merge
from skycache.solvers import get_solver
from skycache.solvers import solve as registry_solve

SEED_SOLVERS = ("ga", "bcd")
"""Solvers whose results may seed the NLP."""
SEED_MAX = 2**63 - 1


@dataclass(frozen=True)
class PortfolioConfig:
    """Options of the portfolio; an invalid value raises a one-line :class:`~skycache.errors.ConfigError`.

    Attributes
    ----------
    seeds : tuple of str | None    seed solvers run first, in order, distinct names from :data:`SEED_SOLVERS`
                                   (may be empty); None = the GA on a device backend (Warp, Taichi), the
                                   BCD on numpy (:func:`seed_solvers`)
    ga_generations : int           generations of the GA seed run at most, >= 1 (the GA's own default)
    ga_stall_generations : int | None  stop the GA seed after this many generations without a gain of more
                                   than ``ga_stall_rtol`` (relative) in its best total fitness, >= 1;
                                   None = run all ``ga_generations``
    ga_stall_rtol : float          the relative gain that counts for ``ga_stall_generations``, >= 0
    nlp_kinds : tuple of str       generated start families of the NLP stage, distinct names from
                                   :data:`skycache.nlp.config.START_KINDS`; empty = no NLP stage (then ``seeds`` must not be empty)
    hover_points : int             the NLP's ``hover`` starts, >= 1
    two_phase : int                the NLP's ``two-phase`` starts (BS-dwell lengths), >= 1
    seed : int                     seed of the GA and of the NLP's ``random`` starts, in [0, 2**63 - 1]
    time_budget_s : float | None   wall-time budget [s] of the whole portfolio: the GA seed stops after half
                                   of it, the NLP stage gets what the seeds and polishes left (each UAV
                                   still solves one start; the BCD has no budget); None = off
    """

    seeds: tuple[str, ...] | None = None
    ga_generations: int = 10_000
    ga_stall_generations: int | None = 500
    ga_stall_rtol: float = 1e-4
    nlp_kinds: tuple[str, ...] = ("two-phase", "hover")
    hover_points: int = 2
    two_phase: int = 3
    seed: int = 0
    time_budget_s: float | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        if self.seeds is not None:
            put(self, "seeds", _names("seeds", self.seeds, SEED_SOLVERS, " or None (by backend)"))
        put(self, "nlp_kinds", _names("nlp_kinds", self.nlp_kinds, START_KINDS))
        if self.seeds == () and not self.nlp_kinds:
            raise ConfigError(
                "portfolio options seeds and nlp_kinds are both empty: the portfolio needs a stage"
            )
        put(self, "ga_generations", _integer("ga_generations", self.ga_generations, 1))
        if self.ga_stall_generations is not None:
            put(self, "ga_stall_generations", _integer("ga_stall_generations", self.ga_stall_generations, 1))
        rtol = self.ga_stall_rtol
        if not (
            isinstance(rtol, (int, float, np.integer, np.floating))
            and not isinstance(rtol, (bool, np.bool_))
            and math.isfinite(float(rtol))
            and rtol >= 0
        ):
            raise ConfigError(f"portfolio option ga_stall_rtol = {rtol!r}: must be a finite number >= 0")
        put(self, "ga_stall_rtol", float(rtol))
        put(self, "hover_points", _integer("hover_points", self.hover_points, 1))
        put(self, "two_phase", _integer("two_phase", self.two_phase, 1))
        put(self, "seed", _integer("seed", self.seed, 0, SEED_MAX))
        if self.time_budget_s is not None:
            budget = self.time_budget_s
            ok = isinstance(budget, (int, float, np.integer, np.floating)) and not isinstance(
                budget, (bool, np.bool_)
            )
            if not (ok and math.isfinite(float(budget)) and budget > 0):
                raise ConfigError(
                    f"portfolio option time_budget_s = {budget!r}: must be a finite number > 0 [s] "
                    "or None (off)"
                )
            put(self, "time_budget_s", float(budget))

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["seeds"] = None if self.seeds is None else list(self.seeds)
        d["nlp_kinds"] = list(self.nlp_kinds)
        return d


def _integer(name: str, value, low: int, high: int | None = None) -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ConfigError(f"portfolio option {name} = {value!r}: must be an integer {span}")
    return int(value)


def _names(name: str, value, allowed: tuple[str, ...], hint: str = "") -> tuple[str, ...]:
    ok = isinstance(value, (tuple, list)) and all(isinstance(v, str) and v in allowed for v in value)
    if not ok or len(set(value)) != len(value):
        raise ConfigError(
            f"portfolio option {name} = {value!r}: must be a list of distinct names from "
            f"{', '.join(allowed)}{hint}"
        )
    return tuple(value)


def seed_solvers(config: PortfolioConfig, backend: str) -> tuple[str, ...]:
    """The seed solvers a run uses: ``config.seeds``, or by default the GA on a device backend and the BCD on numpy.

    Measured (docs/solvers.md): the GA's 10,000 generations, polished, reach the basin of the best
    known result, but take about 50 s on numpy at T = 20 s against 10-25 s with Warp on the CPU
    (about 7 s on a GPU); the BCD seed (5-45 s) serves as well on numpy.
    """
    if config.seeds is not None:
        return config.seeds
    return ("bcd",) if backend == "numpy" else ("ga",)


GA_SECONDS_PER_INDIVIDUAL_SLOT = {"numpy": 7.1e-7, "warp": 4.4e-7, "taichi": 5.7e-7}
"""Measured seconds per generation, individual, slot and UAV of the GA seed (sep-CMA-ES on the 2-core CPU,
5.7, 3.48, 4.57 ms per generation at I = 100, N = 40, M = 2: numpy and the Warp and Taichi engines retired
on 2026-12-22); today's one device engine per backend needs less (docs/ga.md), so the Warp and Taichi
entries bound its time from above; a GPU is faster."""


def estimate(scheme: Scheme, config: PortfolioConfig | None = None, backend: str = "numpy"):
    """Estimated time (at most: the GA may stall earlier) and peak memory of :func:`solve`, as a
    :class:`skycache.nlp.estimate.Estimate`; the BCD seed has no cost model and is named in ``detail``."""
    from skycache.ga.config import GAConfig
    from skycache.ga.limits import batch_bytes
    from skycache.nlp.config import NLPConfig
    from skycache.nlp.estimate import Estimate
    from skycache.nlp.estimate import estimate as nlp_estimate

    config = config or PortfolioConfig()
    sc = scheme.scenario
    seconds, peak, parts = 0.0, 0, []
    for name in seed_solvers(config, backend):
        polish = nlp_estimate(scheme, NLPConfig(kinds=("line",)))  # one start per UAV
        seconds += polish.seconds
        if name == "ga":
            population = GAConfig().population
            per_generation = GA_SECONDS_PER_INDIVIDUAL_SLOT.get(backend, 7.1e-7) * population * sc.N * sc.M
            seconds += per_generation * config.ga_generations
            peak = max(peak, batch_bytes(sc.M, population, sc.N))
            parts.append(
                f"GA seed <= {config.ga_generations} generations (~{per_generation * 1e3:.2g} ms each)"
            )
        else:
            parts.append("BCD seed (not estimated)")
        parts.append("polish (1 start per UAV)")
    if config.nlp_kinds:
        nlp = nlp_estimate(
            scheme,
            NLPConfig(kinds=config.nlp_kinds, hover_points=config.hover_points, two_phase=config.two_phase),
        )
        seconds += nlp.seconds
        peak = max(peak, nlp.peak_bytes)
        parts.append(f"NLP: {nlp.detail}")
    if config.time_budget_s is not None:
        seconds = min(seconds, config.time_budget_s)
    return Estimate(seconds=seconds, peak_bytes=int(peak), detail="; ".join(parts))


def estimate_line(scheme: Scheme, config: PortfolioConfig | None, backend: str) -> str:
    """The portfolio's ``solve --dry-run`` line (its registry entry's ``estimate``): :func:`estimate`'s time and memory."""
    return estimate(scheme, config, backend).line()


# ---------------------------------------------------------------------- the solver face
def solve(
    scheme: Scheme,
    config: PortfolioConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """Run the portfolio (module docstring) on ``scheme``; ``progress`` follows the seed solvers, then the NLP.

    Returns
    -------
    SolveResult (algorithm ``"best"``): per UAV the best admitted point of every stage; ``history``
    [bit] the total after each stage (per-UAV best so far); ``timings`` [s] per stage (``ga``,
    ``bcd``, ``polish``, ``nlp``) and ``total``; ``iterations``/``evaluations`` summed over the stages;
    ``status`` the NLP stage's (``completed``, ``time_budget``), ``seeds`` without one, or
    ``infeasible`` when some UAV has no feasible point; ``info["stages"]`` each stage's
    ``{"total_throughput_mbit", "throughput_mbit", "feasible", "time_s", "status", "iterations",
    "iterations_unit", "evaluations"}`` (``iterations`` above is their sum; ``warnings`` all stages'),
    ``info["chosen"]`` the stage that gave each UAV's point.
    """
    from skycache.nlp import NLPConfig, polish
    from skycache.nlp import solve as nlp_solve

    t0 = time.perf_counter()
    config = config or PortfolioConfig()
    stages: list[tuple[str, SolveResult]] = []
    timings: dict[str, float] = {}
    for name in seed_solvers(config, backend):
        settings, run_on = {}, ("numpy", "cpu")
        if name == "ga":
            settings = {
                "max_generations": config.ga_generations,
                "stall_generations": config.ga_stall_generations,
                "stall_rtol": config.ga_stall_rtol,
                "seed": config.seed,
                "time_budget_s": None if config.time_budget_s is None else config.time_budget_s / 2,
            }
            run_on = (backend, device)
        begin_stage(progress, f"{STAGE_NAMES[name]} seed", PROGRESS_UNITS[name])
        result = registry_solve(
            name, scheme, get_solver(name).make_config(settings), *run_on, progress, certify=False
        )
        stages.append((name, result))
        timings[name] = time.perf_counter() - t0 - sum(timings.values())
        begin_stage(progress, f"polish of the {STAGE_NAMES[name]} seed", "UAVs")
        polished = polish(scheme, result.solution, NLPConfig(), backend, device, progress)
        stages.append((f"{name}+polish", polished))
        timings["polish"] = timings.get("polish", 0.0) + time.perf_counter() - t0 - sum(timings.values())
    status = "seeds"
    if config.nlp_kinds:
        budget = None
        if config.time_budget_s is not None:
            budget = max(config.time_budget_s - (time.perf_counter() - t0), 1e-3)
        nlp_config = NLPConfig(
            kinds=config.nlp_kinds,
            hover_points=config.hover_points,
            two_phase=config.two_phase,
            seed=config.seed,
            time_budget_s=budget,
        )
        begin_stage(progress, "NLP starts", PROGRESS_UNITS["nlp"])
        result = nlp_solve(scheme, nlp_config, backend, device, progress)
        stages.append(("nlp", result))
        status = result.status
        timings["nlp"] = time.perf_counter() - t0 - sum(timings.values())
    return _combine(scheme, stages, config, backend, device, status, timings, t0)


def _combine(
    scheme: Scheme,
    stages: list[tuple[str, SolveResult]],
    config: PortfolioConfig,
    backend: str,
    device: str,
    status: str,
    timings: dict[str, float],
    t0: float,
) -> SolveResult:
    """Per UAV the best stage's point (feasible first, then throughput), stacked and evaluated by the reference."""
    sc = scheme.scenario
    chosen: list[int] = []
    history = []
    for k in range(len(stages)):
        picks = [max(range(k + 1), key=lambda j: _rank(stages[j][1], m)) for m in range(sc.M)]
        history.append(sum(float(stages[j][1].throughput[m]) for m, j in enumerate(picks)))
        chosen = picks
    parts = [stages[j][1].solution for j in chosen]
    sol = Solution(
        **{f: np.stack([getattr(p, f)[m] for m, p in enumerate(parts)]) for f in ("q", "tau", "Pu", "Ps")}
    )
    evaluation = evaluate_solution(sc, sol)
    if not bool(np.all(evaluation.feasible)):
        status = "infeasible"
    timings["total"] = time.perf_counter() - t0
    info = {
        "config": config.to_dict(),
        "chosen": [stages[j][0] for j in chosen],
        "stages": {
            name: {
                "total_throughput_mbit": r.total_throughput / 1e6,
                "throughput_mbit": (r.throughput / 1e6).tolist(),
                "feasible": r.evaluation.feasible.tolist(),
                "time_s": r.timings.get("total"),
                "status": r.status,
                "iterations": r.iterations,
                "iterations_unit": ITERATION_UNITS[r.algorithm],
                "evaluations": r.evaluations,
            }
            for name, r in stages
        },
    }
    return SolveResult(
        algorithm="best",
        scheme=scheme.name,
        scenario=sc,
        solution=sol,
        evaluation=evaluation,
        history=np.array(history),
        iterations=sum(r.iterations for _, r in stages),
        evaluations=sum(r.evaluations for _, r in stages),
        timings=timings,
        status=status,
        backend=backend,
        device=device,
        seed=config.seed,
        info=info,
        warnings=merge(r.warnings for _, r in stages),
    )


def _rank(result: SolveResult, m: int) -> tuple[bool, float]:
    """UAV ``m``'s point of ``result``: feasible first, then its throughput."""
    return bool(result.evaluation.feasible[m]), float(result.throughput[m])
