"""The numpy GA engine (float64), the operators' reference: B populations, vectorised operators.

Fitness is ``evaluate`` (default :func:`kernels.numpy_backend.evaluate`) on one-UAV views
(:class:`ga.initialisation.GenomeFitness`). Every operator set of :data:`ga.config.OPERATOR_SETS` runs
here (docs/ga.md). Population ``b`` draws every random number, from its initial population on, from
its own generator seeded ``(seed, uav)``; sep-CMA-ES draws its normal numbers from the device engines'
PCG streams instead (:func:`ga.operators_random.sample_normals`), so its generations are the Warp and
Taichi engines' on the same draws. Either way batched and separate runs agree.

The paper's operators rank by fitness; the others by Deb's feasibility key
(:mod:`ga.operators_feasibility`) and keep an elitist population, so every member is feasible and its
stored key is its fitness.
"""

from __future__ import annotations

import numpy as np

from skycache.ga import operators as op
from skycache.ga import operators_cma as cma
from skycache.ga import operators_de as de
from skycache.ga import operators_sbx as sbx
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.device_data import population_seeds
from skycache.ga.engine import Engine
from skycache.ga.initialisation import Evaluator, GenomeFitness, initial_population, population_streams
from skycache.ga.operators_random import sample_normals
from skycache.kernels.numpy_backend import evaluate as reference_evaluate


class NumpyEngine(Engine):
    """Host-memory GA state and one method per phase; ``genes (B, I, G)`` float64, fitness best first."""

    name = "numpy"

    def __init__(
        self, batch: GABatch, config: GAConfig, device: str = "cpu", evaluate: Evaluator = reference_evaluate
    ) -> None:
        """``device`` is accepted for the engines' common signature; numpy always runs on the host ("cpu")."""
        self.batch, self.config, self.device, self.evaluate = batch, config, "cpu", evaluate
        self.I, self.G = config.population, batch.layout.size
        self.rngs = population_streams(batch)
        self.fitness_of = GenomeFitness(batch, evaluate)
        self.starts, self.lengths = batch.evolved_starts_lengths()
        self.mask = op.evolved_mask(self.G, self.starts, self.lengths)
        self.ranks = op.kept_ranks(config)
        self.n = int(self.mask.sum())
        self.cma_params = cma.parameters(self.n, self.I)
        self.cma: cma.CMAState | None = None
        self.seeds = population_seeds(batch)
        self.generation = 0
        self.active = np.ones(batch.B, dtype=bool)
        self.genes = np.zeros((batch.B, self.I, self.G))
        self.fitness = np.zeros((batch.B, self.I))
        self.init_draws = np.zeros(batch.B, dtype=np.int64)

    def initialise(self) -> None:
        """Fill every population with I feasible individuals (:func:`ga.initialisation.initial_population`);
        sep-CMA-ES starts its strategy state from them (:func:`ga.operators_cma.initial_state`)."""
        self.genes, self.fitness, self.init_draws = initial_population(
            self.batch, self.config, self.rngs, self.evaluate
        )
        if self.config.operators == "sep-cma":
            self.cma = cma.initial_state(self.genes, self.mask)
        self.generation = 0

    # ------------------------------------------------------------------ one generation
    def uniforms(self, length: int) -> np.ndarray:
        """``(B, length)`` U(0,1) numbers, one row per active population's stream (frozen rows: 0)."""
        u = np.zeros((self.batch.B, length))
        for b in np.flatnonzero(self.active):
            u[b] = self.rngs[b].random(length)
        return u

    def step(self) -> None:
        """One generation of the configured operator set."""
        {"paper": self.paper_step, "sep-cma": self.cma_step, "sbx": self.sbx_step, "de": self.de_step}[
            self.config.operators
        ]()
        self.generation += 1

    def paper_step(self) -> None:
        """The paper's generation: pairs, crossover, mutation, fitness of the I offspring, survivor selection."""
        B, I, h, n, nb = self.batch.B, self.I, self.I // 2, self.config.mutants, len(self.starts)
        u = self.uniforms(3 * h + I + 2 * n * nb)
        father, mother = op.draw_pairs(u[:, :h], u[:, h : 2 * h], I)
        kids = op.crossover(self.genes, father, mother, u[:, 2 * h : 3 * h])
        if n:
            which = op.mutants(u[:, 3 * h : 3 * h + I], n)
            rest = u[:, 3 * h + I :].reshape(B, 2, n, nb)
            kids = op.mutate(kids, which, rest[:, 0], rest[:, 1], self.starts, self.lengths)
        kid_fit, _ = self.fitness_of(kids)
        self.survive(kids, kid_fit)

    def cma_step(self) -> None:
        """sep-CMA-ES: I samples, their keys, the strategy update from the best I/2, elitist survivors."""
        p, state = self.cma_params, self.cma
        x = cma.sample(state, sample_normals(self.seeds, self.generation, self.I, self.G), self.mask)
        key = self.fitness_of.keys(x)
        order = np.argsort(-key, axis=1, kind="stable")[:, : p.mu]
        new = cma.update(state, np.take_along_axis(x, order[..., None], axis=1), p, self.generation)
        live = self.active[:, None]
        self.cma = cma.CMAState(
            mean=np.where(live, new.mean, state.mean),
            C=np.where(live, new.C, state.C),
            sigma=np.where(self.active, new.sigma, state.sigma),
            ps=np.where(live, new.ps, state.ps),
            pc=np.where(live, new.pc, state.pc),
        )
        self.survive(x, key)

    def sbx_step(self) -> None:
        """SBX + polynomial mutation: tournaments, recombination, mutation, elitist survivors."""
        B, I, G, h = self.batch.B, self.I, self.G, self.I // 2
        u = self.uniforms(2 * I + h + 3 * h * G + 2 * I * G)
        win = sbx.tournament(self.fitness, u[:, :I], u[:, I : 2 * I])
        parents = np.take_along_axis(self.genes, win[..., None], axis=1)
        r = u[:, 2 * I + h : 2 * I + h + 3 * h * G].reshape(B, 3, h, G)
        c1, c2 = sbx.sbx(
            parents[:, 0::2], parents[:, 1::2], u[:, 2 * I : 2 * I + h], r[:, 0], r[:, 1], r[:, 2]
        )
        m = u[:, 2 * I + h + 3 * h * G :].reshape(B, 2, I, G)
        kids = sbx.polynomial_mutation(
            np.concatenate([c1, c2], axis=1), np.where(self.mask, m[:, 0], 1.0), m[:, 1], 1.0 / self.n
        )
        self.survive(kids, self.fitness_of.keys(kids))

    def de_step(self) -> None:
        """DE/rand/1/bin: a trial per individual, kept when its key is larger (one-to-one), best first."""
        B, I, G = self.batch.B, self.I, self.G
        u = self.uniforms(4 * I + I * G)
        r0, r1, r2 = de.donors(u[:, :I], u[:, I : 2 * I], u[:, 2 * I : 3 * I])
        trial = de.trials(
            self.genes, r0, r1, r2, u[:, 4 * I :].reshape(B, I, G), u[:, 3 * I : 4 * I], self.mask
        )
        key = self.fitness_of.keys(trial)
        better = (key > self.fitness)[..., None]
        genes, fit = op.select(
            np.where(better, trial, self.genes), np.where(better[..., 0], key, self.fitness), self.ranks
        )
        self.keep(genes, fit)

    def survive(self, kids: np.ndarray, kid_fit: np.ndarray) -> None:
        """Survivor selection of the parents and ``kids (B, I, G)`` at ``self.ranks`` (the paper's slices, or
        the I best), then :meth:`keep`."""
        self.keep(
            *op.select(
                np.concatenate([self.genes, kids], axis=1),
                np.concatenate([self.fitness, kid_fit], axis=1),
                self.ranks,
            )
        )

    def keep(self, genes: np.ndarray, fitness: np.ndarray) -> None:
        """The next parents of the active populations (frozen ones stay as they are)."""
        live = self.active[:, None]
        self.genes = np.where(live[..., None], genes, self.genes)
        self.fitness = np.where(live, fitness, self.fitness)

    # ------------------------------------------------------------------ host views
    def synchronize(self) -> None:
        """Nothing to wait for on the host (the device engines wait for their launches)."""

    def best_fitness(self) -> np.ndarray:
        """Best fitness [bit] of every population, ``(B,)``."""
        return self.fitness[:, 0].copy()

    def freeze(self, pops: range | np.ndarray) -> None:
        """Stop evolving populations ``pops`` (their run has stopped); the others go on unchanged."""
        self.active[np.asarray(pops)] = False

    def population(self) -> tuple[np.ndarray, np.ndarray]:
        """The final populations on the host: genes ``(B, I, G)`` float64 and fitness ``(B, I)``."""
        return self.genes.copy(), self.fitness.copy()
