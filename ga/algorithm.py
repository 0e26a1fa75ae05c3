"""``run_ga`` / ``run_ga_batch``: the paper's GA (Section IV) on a numpy, Warp or Taichi engine.

The driver owns the stopping rules and the bookkeeping; an engine (``ga.numpy_engine``,
``ga.warp_engine``, ``ga.taichi_engine``) owns the populations. Between two history samples
(every ``history_every`` generations) the driver only asks the engine to run; at a sample it
copies the B best fitness values, checks stall and time budget, and reports progress. At the end
the final populations are copied once and every population's best individual is re-evaluated
by the float64 numpy reference, which decides the returned solution and its reported fitness.
"""

from __future__ import annotations

import importlib
import time

import numpy as np

from skycache.ga.batch import GABatch, Run, build_batch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode
from skycache.evaluation import GA_HARD
from skycache.kernels.numpy_backend import evaluate, evaluate_solution
from skycache.errors import BackendUnavailableError
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE
from skycache.solution import Solution

ENGINES: dict[str, tuple[str, str]] = {
    "numpy": ("skycache.ga.numpy_engine", "NumpyEngine"),
    "warp": ("skycache.ga.warp_engine", "WarpEngine"),
    "taichi": ("skycache.ga.taichi_engine", "TaichiEngine"),
}
"""Backend name -> (module, engine class); modules are imported only when asked for."""


def make_engine(backend: str, batch: GABatch, config: GAConfig, device: str):
    """The GA engine of ``backend`` on ``device`` (allocates and compiles; no population yet)."""
    if backend not in ENGINES:
        raise BackendUnavailableError(f"unknown GA backend {backend!r}; available: {', '.join(ENGINES)}")
    if device not in ("cpu", "cuda"):
        raise BackendUnavailableError(f"unknown device {device!r}; allowed devices: cpu, cuda")
    module, cls = ENGINES[backend]
    return getattr(importlib.import_module(module), cls)(batch, config, device)


def run_ga(scenario: Scenario, config: GAConfig | None = None, backend: str = "numpy", device: str = "cpu",
           scheme: str = "com", H: float = DEFAULT_ALTITUDE, progress: ProgressCallback | None = None) -> SolveResult:
    """Maximise P1 (MODEL.md section 5) for ``scenario`` under ``scheme`` with the paper's GA.

    Every UAV evolves its own population of ``config.population`` single-UAV genomes (UAVs are
    independent, MODEL.md section 1); the result assembles the best genome of each.

    Raises
    ------
    InfeasibleError   no feasible initial population could be drawn (e.g. the ``paper`` preset)
    """
    config = config or GAConfig()
    return run_ga_batch([scenario], config, [config.seed], backend, device, scheme, H, progress)[0]


def run_ga_batch(scenarios: list[Scenario], config: GAConfig | None = None, seeds: list[int] | None = None,
                 backend: str = "numpy", device: str = "cpu", scheme: str = "com", H: float = DEFAULT_ALTITUDE,
                 progress: ProgressCallback | None = None) -> list[SolveResult]:
    """Run the GA for every (scenario, seed) at once: B = sum of M over scenarios x seeds populations.

    All scenarios must share N. Results come scenario-major, then seed. Each run stops on its
    own (stall) and is then frozen; the generation limit and the time budget apply to all.
    """
    config = config or GAConfig()
    seeds = [config.seed] if seeds is None else list(seeds)
    t0 = time.perf_counter()
    batch = build_batch(list(scenarios), seeds, scheme, H, config.tau_max)
    engine = make_engine(backend, batch, config, device)
    t1 = time.perf_counter()
    engine.initialise()
    t2 = time.perf_counter()
    runs = batch.runs
    best = engine.best_fitness()
    history = [[float(best[r.pops].sum())] for r in runs]
    sampled = [0]
    stopped: dict[int, tuple[str, int]] = {}
    last_gain = [0] * len(runs)
    gen = 0
    while gen < config.max_generations and len(stopped) < len(runs):
        n = min(config.history_every, config.max_generations - gen)
        engine.run(n)
        gen += n
        best = engine.best_fitness()
        sampled.append(gen)
        for i, r in enumerate(runs):
            total = float(best[r.pops].sum())
            if i not in stopped and total > history[i][-1]:
                last_gain[i] = gen
            history[i].append(total if i not in stopped else history[i][-1])
            if (i not in stopped and config.stall_generations is not None
                    and gen - last_gain[i] >= config.stall_generations):
                stopped[i] = ("stall", gen)
                engine.freeze(r.pops)
        if config.time_budget_s is not None and time.perf_counter() - t2 >= config.time_budget_s:
            for i in range(len(runs)):
                stopped.setdefault(i, ("time_budget", gen))
        if progress is not None:
            progress(gen, config.max_generations, max(h[-1] for h in history))
    t3 = time.perf_counter()
    genes, fitness = engine.population()
    timings = {"setup": t1 - t0, "init": t2 - t1, "loop": t3 - t2, "total": t3 - t0}
    return [assemble(batch, r, genes, fitness, np.asarray(history[i]), sampled, *stopped.get(i, ("max_generations", gen)),
                     timings, engine, config) for i, r in enumerate(runs)]


def assemble(batch: GABatch, run: Run, genes: np.ndarray, fitness: np.ndarray, history: np.ndarray,
             sampled: list[int], status: str, generations: int, timings: dict, engine, config: GAConfig) -> SolveResult:
    """The :class:`SolveResult` of one run: per UAV, the final individual that the float64 reference
    rates best (the engine's own ranking decides only on float32 backends' ties and tolerances)."""
    pops = np.asarray(run.pops)
    q, tau, Pu, Ps = decode(genes[pops], batch.bounds.take(pops), batch.layout)
    sc = run.scheme.scenario
    ref = evaluate(sc, np.swapaxes(q, 0, 1), np.swapaxes(tau, 0, 1), np.swapaxes(Pu, 0, 1), np.swapaxes(Ps, 0, 1))
    pick = np.argmax(ref.fitness, axis=0)                                   # (M,) best individual per UAV
    m = np.arange(sc.M)
    solution = Solution(q=q[m, pick], tau=tau[m, pick], Pu=Pu[m, pick], Ps=Ps[m, pick])
    ok = np.logical_and.reduce([ref.constraints[k][pick, m] for k in GA_HARD])
    n_samples = len(history)
    return SolveResult(
        algorithm="ga", scheme=run.scheme.name, scenario=sc, solution=solution, evaluation=evaluate_solution(sc, solution), history=history,
        iterations=generations, evaluations=int(engine.init_draws[pops].sum() + config.population * generations * sc.M),
        timings=dict(timings), status=status, backend=engine.name, device=engine.device, seed=run.seed,
        info={
            "population": config.population, "mutation_rate": config.mutation_rate,
            "selection": list(config.selection), "tau_max": config.tau_max, "batch_populations": batch.B,
            "history_generations": sampled[:n_samples],
            "best_fitness_mbit": (ref.fitness[pick, m] / 1e6).tolist(),
            "engine_best_fitness_mbit": (fitness[pops, 0] / 1e6).tolist(),
            "hard_constraints_ok": ok.tolist(),
            "init_draws": engine.init_draws[pops].tolist(),
            "ms_per_generation": 1e3 * timings["loop"] / max(generations, 1),
        })
