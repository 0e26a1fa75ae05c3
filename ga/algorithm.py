"""``solve``: the paper's GA (Section IV) on a numpy, Warp or Taichi engine; ``run_ga`` / ``run_ga_batch``.

The driver owns the stopping rules and the bookkeeping, an engine (:class:`ga.engine.Engine`) the
populations: between two history samples (every ``history_every`` generations) the driver only asks
it to run; at a sample it copies the B best fitness values, checks stall and time budget and reports
progress. The final populations are copied once; each UAV's returned individual is the one ``evaluate``
(float64, the numpy reference by default) rates best, and ``SolveResult.evaluation`` is the reference's.
Ctrl-C during the loop stops it after the chunk in flight and raises :class:`GAInterrupted`, which carries
those results (status "interrupted"), so ``skycache solve`` can save the best solution found so far.
"""

from __future__ import annotations

import importlib
import time

import numpy as np

from skycache.errors import ConfigError, ParameterTypeError, SolveInterrupted
from skycache.evaluation import GA_HARD
from skycache.ga.batch import GABatch, Run, scheme_batch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode
from skycache.ga.engine import Engine
from skycache.ga.initialisation import Evaluator
from skycache.ga.limits import check_batch_memory
from skycache.interrupt import INTERRUPTED, deferred_interrupt
from skycache.kernels.numpy_backend import evaluate as reference_evaluate
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.kernels.registry import BACKENDS, check_target
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme
from skycache.solution import Solution

ENGINES: dict[str, tuple[str, str]] = {
    name: (f"skycache.ga.{entry.ga_engine[0]}", entry.ga_engine[1]) for name, entry in BACKENDS.items()
}
"""Backend name -> (module, engine class), as the kernels registry's :attr:`BackendEntry.ga_engine` names
them; modules are imported only when asked for."""


def solve(
    scheme: Scheme,
    config: GAConfig,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """Maximise P1 (MODEL.md section 5) for ``scheme.scenario`` under ``scheme`` with the paper's GA: every
    UAV evolves its own population (UAVs are independent, MODEL.md section 1), the result holds the best of each.

    Parameters
    ----------
    scheme : Scheme          ``skycache.schemes.make_scheme(scenario, name, H)``: what to solve
    config : GAConfig        GA settings, stopping rules and seed
    backend, device : str    engine ("numpy", "warp", "taichi") and "cpu" / "cuda"
    progress : callable      ``progress(generation, max_generations, best_total_fitness)`` at history samples

    Raises :class:`~skycache.errors.InfeasibleError` when no feasible initial population can be drawn
    (e.g. the ``paper`` preset).
    """
    return solve_batch([scheme], config, None, backend, device, progress)[0]


def run_ga(
    scenario: Scenario,
    config: GAConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    scheme: str = "com",
    H: float = DEFAULT_ALTITUDE,
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """:func:`solve` of ``make_scheme(scenario, scheme, H)``; ``config`` defaults to the paper's ``GAConfig()``."""
    return solve(
        make_scheme(scenario, scheme, H), GAConfig() if config is None else config, backend, device, progress
    )


def run_ga_batch(
    scenarios: list[Scenario],
    config: GAConfig | None = None,
    seeds: list[int] | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    scheme: str = "com",
    H: float = DEFAULT_ALTITUDE,
    progress: ProgressCallback | None = None,
    evaluate: Evaluator = reference_evaluate,
) -> list[SolveResult]:
    """:func:`solve_batch` of every scenario under ``make_scheme(scenario, scheme, H)``."""
    return solve_batch(
        [make_scheme(sc, scheme, H) for sc in scenarios],
        GAConfig() if config is None else config,
        seeds,
        backend,
        device,
        progress,
        evaluate,
    )


def solve_batch(
    schemes: list[Scheme],
    config: GAConfig,
    seeds: list[int] | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    evaluate: Evaluator = reference_evaluate,
) -> list[SolveResult]:
    """The GA for every (scheme, seed) at once (``seeds`` default ``[config.seed]``), B = sum of M over
    schemes x seeds populations of scenarios sharing N; results scheme-major, then seed. A run that stalls
    is frozen; the generation limit and the time budget apply to all. ``evaluate`` (default: the float64
    reference) draws the initial population, picks the returned individuals and is the numpy engine's
    fitness (Warp and Taichi evolve with their float32 kernel)."""
    if not isinstance(config, GAConfig):
        raise ConfigError(f"GA config = {config!r}: must be a skycache.ga.GAConfig")
    if not all(isinstance(s, Scheme) for s in schemes):
        raise ParameterTypeError("the GA solves a Scheme: skycache.schemes.make_scheme(scenario, name, H)")
    t0 = time.perf_counter()
    batch = scheme_batch(list(schemes), [config.seed] if seeds is None else list(seeds), config.tau_max)
    check_batch_memory(batch.B, config.population, batch.N)
    engine = make_engine(backend, batch, config, device, evaluate)
    t1 = time.perf_counter()
    engine.initialise()
    t2 = time.perf_counter()
    runs = batch.runs
    best = engine.best_fitness()
    history = [[float(best[r.pops].sum())] for r in runs]
    sampled = [0]
    stopped: dict[int, tuple[str, int]] = {}
    last_gain = [0] * len(runs)
    gain_ref = [h[0] for h in history]  # the best total at the last counted improvement (stall_rtol)
    gen = 0
    with deferred_interrupt() as interrupted:
        while gen < config.max_generations and len(stopped) < len(runs):
            n = min(config.history_every, config.max_generations - gen)
            engine.run(n)
            gen += n
            best = engine.best_fitness()
            sampled.append(gen)
            for i, r in enumerate(runs):
                total = float(best[r.pops].sum())
                if i not in stopped and total > gain_ref[i] + config.stall_rtol * abs(gain_ref[i]):
                    last_gain[i], gain_ref[i] = gen, total
                if i not in stopped:  # a frozen run's history ends where it stopped, as its separate run's
                    history[i].append(total)
                if (
                    i not in stopped
                    and config.stall_generations is not None
                    and gen - last_gain[i] >= config.stall_generations
                ):
                    stopped[i] = ("stall", gen)
                    engine.freeze(r.pops)
            if config.time_budget_s is not None and time.perf_counter() - t2 >= config.time_budget_s:
                for i in range(len(runs)):
                    stopped.setdefault(i, ("time_budget", gen))
            if progress is not None:
                progress(gen, config.max_generations, max(h[-1] for h in history))
            if interrupted() and gen < config.max_generations:  # Ctrl-C: stop here, keep the best so far
                for i in range(len(runs)):
                    stopped.setdefault(i, (INTERRUPTED, gen))
    t3 = time.perf_counter()
    genes, fitness = engine.population()
    timings = {"setup": t1 - t0, "init": t2 - t1, "loop": t3 - t2, "total": t3 - t0}
    results = [
        assemble(
            batch,
            r,
            genes,
            fitness,
            np.asarray(history[i]),
            sampled,
            *stopped.get(i, ("max_generations", gen)),
            timings,
            engine,
            config,
            evaluate,
        )
        for i, r in enumerate(runs)
    ]
    if any(result.status == INTERRUPTED for result in results):
        raise GAInterrupted(results)
    return results


class GAInterrupted(SolveInterrupted):
    """Ctrl-C (SIGINT) stopped the generation loop: ``results`` holds every run's best individuals at
    that generation (status "interrupted" for the runs still evolving), each evaluated by the float64
    reference like a finished result."""

    def __init__(self, results: list[SolveResult]) -> None:
        super().__init__(f"GA interrupted after {max(r.iterations for r in results)} generations", results)


def make_engine(
    backend: str, batch: GABatch, config: GAConfig, device: str, evaluate: Evaluator = reference_evaluate
) -> Engine:
    """The GA engine of ``backend`` on ``device`` (allocates and compiles; no population yet)."""
    check_target(backend, device)  # the kernels registry's one check of the pair
    module, cls = ENGINES[backend]
    return getattr(importlib.import_module(module), cls)(batch, config, device, evaluate=evaluate)


def assemble(
    batch: GABatch,
    run: Run,
    genes: np.ndarray,
    fitness: np.ndarray,
    history: np.ndarray,
    sampled: list[int],
    status: str,
    generations: int,
    timings: dict,
    engine: Engine,
    config: GAConfig,
    evaluate: Evaluator = reference_evaluate,
) -> SolveResult:
    """The :class:`SolveResult` of one run: per UAV, the final individual that ``evaluate`` (float64)
    rates best (the engine's own ranking decides only on float32 backends' ties and tolerances)."""
    pops = np.asarray(run.pops)
    q, tau, Pu, Ps = decode(genes[pops], batch.bounds.take(pops), batch.layout)
    sc = run.scheme.scenario
    ref = evaluate(
        sc, np.swapaxes(q, 0, 1), np.swapaxes(tau, 0, 1), np.swapaxes(Pu, 0, 1), np.swapaxes(Ps, 0, 1)
    )
    pick = np.argmax(ref.fitness, axis=0)  # (M,) best individual per UAV
    m = np.arange(sc.M)
    solution = Solution(q=q[m, pick], tau=tau[m, pick], Pu=Pu[m, pick], Ps=Ps[m, pick])
    ok = np.logical_and.reduce([ref.constraints[k][pick, m] for k in GA_HARD])
    return SolveResult(
        algorithm="ga",
        scheme=run.scheme.name,
        scenario=sc,
        solution=solution,
        evaluation=evaluate_solution(sc, solution),
        history=history,
        iterations=generations,
        evaluations=int(engine.init_draws[pops].sum() + config.population * generations * sc.M),
        timings=dict(timings),
        status=status,
        backend=engine.name,
        device=engine.device,
        seed=run.seed,
        info={
            "operators": config.operators,
            "population": config.population,
            "mutation_rate": config.mutation_rate,
            "selection": list(config.selection),
            "tau_max": config.tau_max,
            "batch_populations": batch.B,
            "history_generations": sampled[: len(history)],
            "best_fitness_mbit": (ref.fitness[pick, m] / 1e6).tolist(),
            "engine_best_fitness_mbit": (fitness[pops, 0] / 1e6).tolist(),
            "hard_constraints_ok": ok.tolist(),
            "init_draws": engine.init_draws[pops].tolist(),
            "ms_per_generation": 1e3 * timings["loop"] / max(generations, 1),
        },
    )
