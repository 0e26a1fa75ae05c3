"""The numpy GA engine (float64 reference): B populations evolved with vectorised operators.

Fitness comes from :func:`kernels.numpy_backend.evaluate` (MODEL.md section 6) on a one-UAV view of
each (scenario, UAV); populations of the same view (different seeds) share one call. Population
``b`` draws every random number from its own ``numpy.random.Generator`` seeded with
``(seed, uav)``, so batched and separate runs are identical. The Warp and Taichi engines mirror
this module's class: ``initialise``, ``run``, ``best_fitness``, ``freeze``, ``population``.
"""

from __future__ import annotations

import numpy as np

from skycache.ga import operators as op
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.encoding import decode, encode_waypoints
from skycache.evaluation import GA_HARD
from skycache.kernels.numpy_backend import evaluate
from skycache.errors import InfeasibleError
from skycache.scenario import Scenario


class NumpyEngine:
    """Host-memory GA state and one method per phase; ``genes (B, I, G)`` float64, fitness best first."""

    name = "numpy"

    def __init__(self, batch: GABatch, config: GAConfig, device: str = "cpu") -> None:
        """``device`` is accepted for the engines' common signature; numpy always runs on the host ("cpu")."""
        self.batch, self.config, self.device = batch, config, "cpu"
        self.I, self.G = config.population, batch.layout.size
        self.rngs = [np.random.default_rng([int(s), int(m)]) for s, m in zip(batch.seed, batch.uav)]
        self.views = [one_uav_view(sc, m) for sc, m in batch.param_entries]
        self.row_pops = [np.flatnonzero(batch.param_row == r) for r in range(len(self.views))]
        blocks = batch.bounds.evolved_blocks()
        starts, lengths = batch.layout.starts_lengths()
        keep = [i for i, b in enumerate(("x", "y", "z", "tau", "Pu", "Ps")) if b in blocks]
        self.starts, self.lengths = starts[keep], lengths[keep]
        self.ranks = op.survivor_ranks(self.I, config.selection)
        self.active = np.ones(batch.B, dtype=bool)
        self.genes = np.zeros((batch.B, self.I, self.G))
        self.fitness = np.zeros((batch.B, self.I))
        self.init_draws = np.zeros(batch.B, dtype=np.int64)

    # ------------------------------------------------------------------ fitness
    def evaluate_genes(self, genes: np.ndarray, pops: np.ndarray | None = None):
        """Decode ``genes (b, P, G)`` of populations ``pops`` and evaluate them; ``(fitness, hard_ok)`` (b, P)."""
        pops = np.arange(self.batch.B) if pops is None else pops
        q, tau, Pu, Ps = decode(genes, self.batch.bounds.take(pops), self.batch.layout)
        fitness = np.zeros(genes.shape[:2])
        hard = np.zeros(genes.shape[:2], dtype=bool)
        rows = self.batch.param_row[pops]
        for r in np.unique(rows):
            sel = np.flatnonzero(rows == r)
            ev = evaluate(self.views[r], *(a[sel].reshape(-1, 1, *a.shape[2:]) for a in (q, tau, Pu, Ps)))
            fitness[sel] = ev.fitness.reshape(len(sel), -1)
            hard[sel] = np.logical_and.reduce([ev.constraints[k] for k in GA_HARD]).reshape(len(sel), -1)
        return fitness, hard

    # ------------------------------------------------------------------ initialisation
    def draw_candidates(self, pops: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """``counts[i]`` random genomes for population ``pops[i]`` (trajectory by
        :func:`ga.operators.sample_waypoints`, radio genes uniform), padded to ``(b, max(counts), G)``."""
        N, P = self.batch.N, int(counts.max())
        u = np.zeros((len(pops), P, 1 + 3 * (N - 1) + 3 * N))
        for i, (b, c) in enumerate(zip(pops, counts)):
            u[i, :c] = self.rngs[b].random((c, u.shape[-1]))
        u_ball, u_radio = u[..., 1:3 * N - 2].reshape(len(pops), P, N - 1, 3), u[..., 3 * N - 2:]
        q_inner = op.sample_waypoints(u[..., 0], u_ball, self.batch.bounds.take(pops), N)
        return np.concatenate([encode_waypoints(q_inner, self.batch.bounds.take(pops)), u_radio], axis=-1)

    def initialise(self) -> None:
        """Fill every population with I individuals that meet every hard constraint (MODEL.md section 6).

        Rounds of draws (I, 2I, 4I, ... per population still short) keep the first feasible
        candidates in draw order; a population that has not found I after ``init_max_draws`` raises
        :class:`InfeasibleError`.
        """
        I, cap = self.I, self.config.init_max_draws
        found = np.zeros(self.batch.B, dtype=np.int64)
        rnd = 0
        while True:
            short = np.flatnonzero(found < I)
            if short.size == 0:
                break
            if np.any(self.init_draws[short] >= cap):
                self.raise_infeasible(int(short[np.argmax(self.init_draws[short] >= cap)]), int(found.min()))
            counts = np.minimum(I << min(rnd, 6), cap - self.init_draws[short])
            genes = self.draw_candidates(short, counts)
            fit, ok = self.evaluate_genes(genes, short)
            for i, b in enumerate(short):
                hit = np.flatnonzero(ok[i, :counts[i]])[: I - found[b]]
                self.genes[b, found[b]:found[b] + hit.size] = genes[i, hit]
                self.fitness[b, found[b]:found[b] + hit.size] = fit[i, hit]
                found[b] += hit.size
                # draws are counted up to the last one used, so the count does not depend on the round size
                self.init_draws[b] += counts[i] if found[b] < I else hit[-1] + 1
            rnd += 1
        order = np.argsort(-self.fitness, axis=1, kind="stable")
        self.genes = np.take_along_axis(self.genes, order[..., None], axis=1)
        self.fitness = np.take_along_axis(self.fitness, order, axis=1)

    def raise_infeasible(self, b: int, found: int) -> None:
        """Raise the :class:`InfeasibleError` of population ``b``, naming the constraints that fail."""
        run = next(r for r in self.batch.runs if b in r.pops)
        sc, m = run.scheme.scenario, int(self.batch.uav[b])
        genes = self.draw_candidates(np.array([b]), np.array([min(self.I, 256)]))
        q, tau, Pu, Ps = decode(genes, self.batch.bounds.take(np.array([b])), self.batch.layout)
        ev = evaluate(self.views[self.batch.param_row[b]], q[0][:, None], tau[0][:, None], Pu[0][:, None],
                      Ps[0][:, None])
        fails = {k: float(np.mean(~ev.constraints[k])) for k in GA_HARD}
        worst = max(fails, key=fails.get)
        slots = ev.first_violation_29d[ev.first_violation_29d > 0]
        where = f", first in slot {int(np.bincount(slots).argmax())}" if worst == "energy" and slots.size else ""
        raise InfeasibleError(
            f"GA initialisation: UAV {m + 1} found {found} of I = {self.I} feasible individuals in "
            f"{self.config.init_max_draws} random draws; constraint '{worst}' fails in {fails[worst]:.0%} of "
            f"draws{where} (scheme {run.scheme.name}, T = {sc.T} s, P_WPT = {sc.P_WPT} W, E0 = {sc.E0} J, "
            f"flight_energy_scale = {sc.flight_energy_scale}); the scenario admits (almost) no feasible point"
            + ("; (29d) needs E0 or the harvest to cover the flight energy (try --preset reference, a larger E0 "
               "or a smaller flight_energy_scale)" if worst == "energy" else ""))

    # ------------------------------------------------------------------ one generation
    def uniforms(self, length: int) -> np.ndarray:
        """``(B, length)`` U(0,1) numbers, one row per active population's stream (frozen rows: 0)."""
        u = np.zeros((self.batch.B, length))
        for b in np.flatnonzero(self.active):
            u[b] = self.rngs[b].random(length)
        return u

    def step(self) -> None:
        """One generation: pairs, crossover, mutation, fitness of the I offspring, survivor selection."""
        I, n, nb = self.I, self.config.mutants, len(self.starts)
        h = I // 2
        u = self.uniforms(3 * h + I + 2 * n * nb)
        B = self.batch.B
        father, mother = op.draw_pairs(u[:, :h], u[:, h:2 * h], I)
        kids = op.crossover(self.genes, father, mother, u[:, 2 * h:3 * h])
        if n:
            which = op.mutants(u[:, 3 * h:3 * h + I], n)
            rest = u[:, 3 * h + I:].reshape(B, 2, n, nb)
            kids = op.mutate(kids, which, rest[:, 0], rest[:, 1], self.starts, self.lengths)
        kid_fit, _ = self.evaluate_genes(kids)
        genes, fit = op.select(np.concatenate([self.genes, kids], axis=1),
                               np.concatenate([self.fitness, kid_fit], axis=1), self.ranks)
        live = self.active[:, None]
        self.genes = np.where(live[..., None], genes, self.genes)
        self.fitness = np.where(live, fit, self.fitness)

    def run(self, generations: int) -> None:
        """``generations`` generations."""
        for _ in range(generations):
            self.step()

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


def one_uav_view(sc: Scenario, m: int) -> Scenario:
    """UAV ``m`` of ``sc`` as a one-UAV scenario (UAVs are independent, MODEL.md section 1)."""
    return sc.uav(m)
