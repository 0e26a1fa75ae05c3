"""The feasible initial population of every engine, drawn and checked on the host in float64.

Candidates (:func:`ga.operators.sample_waypoints`: (29f), box and end points hold by construction; uniform
radio genes) are kept when the injectable ``evaluate`` (default: the float64 reference
:func:`kernels.numpy_backend.evaluate`) finds every hard constraint ``GA_HARD`` met (MODEL.md section 6).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import NoReturn

import numpy as np

from skycache.errors import InfeasibleError
from skycache.evaluation import GA_HARD, Evaluation
from skycache.ga import operators as op
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode, encode_waypoints
from skycache.ga.operators_feasibility import ranking_key, violation
from skycache.kernels.numpy_backend import evaluate as reference_evaluate
from skycache.scenario import Scenario

Evaluator = Callable[[Scenario, np.ndarray, np.ndarray, np.ndarray, np.ndarray], Evaluation]
"""``evaluate(sc, q (P, M, N+1, 3), tau, Pu, Ps (P, M, N)) -> Evaluation``, as :func:`kernels.numpy_backend.evaluate`."""
ROUND_GROWTH_CAP = 6  # draw rounds grow as I, 2I, 4I, ... up to I << 6 per population still short
DIAGNOSIS_DRAWS = 256  # fresh candidates raise_infeasible evaluates to name the failing constraint


def population_streams(batch: GABatch) -> list[np.random.Generator]:
    """One ``numpy.random.Generator`` per population, seeded ``(seed, uav)`` only."""
    return [np.random.default_rng([int(s), int(m)]) for s, m in zip(batch.seed, batch.uav)]


class GenomeFitness:
    """Fitness and hard feasibility of genomes by ``evaluate`` on one-UAV views (MODEL.md section 1)."""

    def __init__(self, batch: GABatch, evaluate: Evaluator = reference_evaluate) -> None:
        self.batch, self.evaluate = batch, evaluate
        self.views = [sc.uav(m) for sc, m in batch.param_entries]

    def by_row(self, genes: np.ndarray, pops: np.ndarray) -> Iterator[tuple[np.ndarray, Evaluation]]:
        """Decode ``genes (b, P, G)`` of ``pops``; per (scenario, UAV) row, ``sel`` into ``pops`` and one evaluation."""
        q, tau, Pu, Ps = decode(genes, self.batch.bounds.take(pops), self.batch.layout)
        rows = self.batch.param_row[pops]
        for r in np.unique(rows):
            sel = np.flatnonzero(rows == r)
            yield (
                sel,
                self.evaluate(
                    self.views[r], *(a[sel].reshape(-1, 1, *a.shape[2:]) for a in (q, tau, Pu, Ps))
                ),
            )

    def __call__(self, genes: np.ndarray, pops: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(fitness [bit], hard_ok)``, both ``(b, P)``, of genes ``(b, P, G)`` of populations ``pops`` (default all)."""
        fitness, hard = np.zeros(genes.shape[:2]), np.zeros(genes.shape[:2], dtype=bool)
        for sel, ev in self.by_row(genes, np.arange(self.batch.B) if pops is None else pops):
            fitness[sel] = ev.fitness.reshape(len(sel), -1)
            hard[sel] = np.logical_and.reduce([ev.constraints[k] for k in GA_HARD]).reshape(len(sel), -1)
        return fitness, hard

    def keys(self, genes: np.ndarray, pops: np.ndarray | None = None) -> np.ndarray:
        """Ranking keys ``(b, P)`` of Deb's feasibility rules (:func:`ga.operators_feasibility.ranking_key`):
        the fitness [bit] where it is positive, else minus the total violation of the hard constraints."""
        key = np.zeros(genes.shape[:2])
        for sel, ev in self.by_row(genes, np.arange(self.batch.B) if pops is None else pops):
            key[sel] = ranking_key(ev.fitness, violation(ev)).reshape(len(sel), -1)
        return key


def draw_candidates(
    batch: GABatch, rngs: list[np.random.Generator], pops: np.ndarray, counts: np.ndarray
) -> np.ndarray:
    """``counts[i]`` random genomes for population ``pops[i]`` (trajectory by
    :func:`ga.operators.sample_waypoints`, radio genes uniform), padded to ``(b, max(counts), G)``."""
    N, P = batch.N, int(counts.max())
    u = np.zeros((len(pops), P, 1 + 3 * (N - 1) + 3 * N))
    for i, (b, c) in enumerate(zip(pops, counts)):
        u[i, :c] = rngs[b].random((c, u.shape[-1]))
    u_ball, u_radio = u[..., 1 : 3 * N - 2].reshape(len(pops), P, N - 1, 3), u[..., 3 * N - 2 :]
    bounds = batch.bounds.take(pops)
    q_inner = op.sample_waypoints(u[..., 0], u_ball, bounds, N)
    return np.concatenate([encode_waypoints(q_inner, bounds), u_radio], axis=-1)


def initial_population(
    batch: GABatch,
    config: GAConfig,
    rngs: list[np.random.Generator] | None = None,
    evaluate: Evaluator = reference_evaluate,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """I individuals per population that ``evaluate`` calls hard-feasible (MODEL.md section 6): their genes
    ``(B, I, G)`` float64 and fitness ``(B, I)`` [bit], best first, and the candidates drawn ``(B,)`` int64.

    Rounds of draws (I, 2I, 4I, ... per population still short) keep the first feasible
    candidates in draw order; a population that has not found I after ``config.init_max_draws``
    raises :class:`InfeasibleError` (:func:`raise_infeasible`). ``rngs`` default to
    :func:`population_streams`; the numpy engine passes its own and goes on drawing from them.
    """
    rngs = population_streams(batch) if rngs is None else rngs
    fitness_of = GenomeFitness(batch, evaluate)
    B, I, cap = batch.B, config.population, config.init_max_draws
    genes, fitness = np.zeros((B, I, batch.layout.size)), np.zeros((B, I))
    draws, found = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.int64)
    rnd = 0
    while (short := np.flatnonzero(found < I)).size:
        if np.any(draws[short] >= cap):
            raise_infeasible(
                batch, config, rngs, fitness_of, int(short[np.argmax(draws[short] >= cap)]), int(found.min())
            )
        counts = np.minimum(I << min(rnd, ROUND_GROWTH_CAP), cap - draws[short])
        cand = draw_candidates(batch, rngs, short, counts)
        fit, ok = fitness_of(cand, short)
        for i, b in enumerate(short):
            hit = np.flatnonzero(ok[i, : counts[i]])[: I - found[b]]
            genes[b, found[b] : found[b] + hit.size] = cand[i, hit]
            fitness[b, found[b] : found[b] + hit.size] = fit[i, hit]
            found[b] += hit.size
            # draws are counted up to the last one used, so the count does not depend on the round size
            draws[b] += counts[i] if found[b] < I else hit[-1] + 1
        rnd += 1
    order = np.argsort(-fitness, axis=1, kind="stable")
    return (
        np.take_along_axis(genes, order[..., None], axis=1),
        np.take_along_axis(fitness, order, axis=1),
        draws,
    )


def raise_infeasible(
    batch: GABatch,
    config: GAConfig,
    rngs: list[np.random.Generator],
    fitness_of: GenomeFitness,
    b: int,
    found: int,
) -> NoReturn:
    """Raise the :class:`InfeasibleError` of population ``b``, naming the hard constraint that fails
    most often in :data:`DIAGNOSIS_DRAWS` fresh candidates (and, for (29d), its usual first slot)."""
    run = next(r for r in batch.runs if b in r.pops)
    sc, m, I = run.scheme.scenario, int(batch.uav[b]), config.population
    cand = draw_candidates(batch, rngs, np.array([b]), np.array([min(I, DIAGNOSIS_DRAWS)]))
    _, ev = next(fitness_of.by_row(cand, np.array([b])))
    fails = {k: float(np.mean(~ev.constraints[k])) for k in GA_HARD}
    worst = max(fails, key=fails.get)
    slots = ev.first_violation_29d[ev.first_violation_29d > 0]
    where = f", first in slot {int(np.bincount(slots).argmax())}" if worst == "energy" and slots.size else ""
    raise InfeasibleError(
        f"GA initialisation: UAV {m + 1} found {found} of I = {I} feasible individuals in "
        f"{config.init_max_draws} random draws; constraint '{worst}' fails in {fails[worst]:.0%} of "
        f"draws{where} (scheme {run.scheme.name}, T = {sc.T} s, P_WPT = {sc.P_WPT} W, E0 = {sc.E0} J, "
        f"flight_energy_scale = {sc.flight_energy_scale}); the scenario admits (almost) no feasible point"
        + (
            "; (29d) needs E0 or the harvest to cover the flight energy (try --preset reference, a larger E0 "
            "or a smaller flight_energy_scale)"
            if worst == "energy"
            else ""
        )
    )
