"""The host side of the Warp and Taichi GA engines, written once: device buffers, upload, host views.

Genes never move on the device: population ``b`` owns a pool of 2I float32 genome rows, ``alive[b]``
lists the rows of its I parents (best first) and ``free[b]`` the I rows its children go to; selection
rewrites only these two index lists, double-buffered (``src`` -> ``1 - src`` every generation). The
initial population is drawn and decoded on the host (:mod:`ga.initialisation`), evaluated by the
backend's fitness kernel and copied in; afterwards only the host views below copy. Arrays are
allocated, filled and read through the backend; a subclass holds its kernels and fills in
``backend_class``, ``operator_sets``, :meth:`~DeviceEngine.compile` and :meth:`~DeviceEngine.generation`.
With sep-CMA-ES the pool's parents are the elitist population (the I best points sampled so far) and the
strategy state (:data:`CMA_STATE`, ``sigma``) lives on the device too, started from the initial population.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from skycache.errors import ConfigError
from skycache.ga import operators_cma as cma
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.device_data import decode_table, device_params, population_seeds
from skycache.ga.encoding import decode
from skycache.ga.engine import Engine
from skycache.ga.initialisation import Evaluator, initial_population
from skycache.ga.operators import evolved_mask, kept_ranks
from skycache.kernels.numpy_backend import evaluate as reference_evaluate

CMA_STATE = ("mean", "C", "ps", "pc")
"""The (B, G) strategy arrays of sep-CMA-ES on the device (with ``sigma (B,)``, :class:`ga.operators_cma.CMAState`)."""


class DeviceEngine(Engine):
    """Device-resident GA state of B populations; :meth:`run` only launches (no host copy, no sync).

    ``sort`` is "merge" (insertion sorts and a merge per population, the CPU default) or "rank" (a thread
    per candidate counts the better ones, the GPU default); ``evaluate`` draws the initial population.
    ``operator_sets`` are the values of ``GAConfig.operators`` a subclass's kernels implement.
    """

    name: str
    backend_class: type
    operator_sets: tuple[str, ...] = ("paper",)

    def __init__(
        self,
        batch: GABatch,
        config: GAConfig,
        device: str = "cpu",
        sort: str | None = None,
        evaluate: Evaluator = reference_evaluate,
    ) -> None:
        if sort not in (None, "merge", "rank"):
            raise ConfigError(
                f"GA engine sort = {sort!r}: allowed 'merge', 'rank' or None (the device's default)"
            )
        if config.operators not in self.operator_sets:
            raise ConfigError(
                f"GA option operators = {config.operators!r}: the {self.name} engine runs "
                f"{', '.join(map(repr, self.operator_sets))} (the numpy engine runs every set)"
            )
        self.be = self.backend_class(device)
        self.batch, self.config, self.device, self.evaluate = batch, config, device, evaluate
        self.I, self.G = I, G = config.population, batch.layout.size
        B = batch.B
        self.fit_batch = self.be.new_batch(device_params(batch), np.repeat(batch.param_row, I), batch.N)
        starts, lengths = batch.evolved_starts_lengths()
        kept = kept_ranks(config)
        self.starts, self.lengths = self.upload(starts, "int32"), self.upload(lengths, "int32")
        self.table, self.seeds = (
            self.upload(decode_table(batch), "float32"),
            self.upload(population_seeds(batch), "int32"),
        )
        self.keep, self.cull = (
            self.upload(kept, "int32"),
            self.upload(np.setdiff1d(np.arange(2 * I), kept), "int32"),
        )
        self.active = self.upload(np.ones(B), "int32")
        n_mut, nb = max(config.mutants, 1), len(starts)
        shapes = {
            "pool": ((B * 2 * I, G), "float32"),
            "pool_fit": ((B * 2 * I,), "float32"),
            "perm": ((B, I), "int32"),
            "mut_of": ((B * I,), "int32"),
            "mut_pos": ((B * n_mut, nb), "int32"),
            "mut_val": ((B * n_mut, nb), "float32"),
            "order": ((B, 2 * I), "int32"),
            "order_fit": ((B, 2 * I), "float32"),
        }
        for name, (shape, dtype) in shapes.items():
            setattr(self, name, self.be._alloc(shape, dtype))
        self.alive = [self.be._alloc((B, I), "int32") for _ in range(2)]
        self.free = [self.be._alloc((B, I), "int32") for _ in range(2)]
        self.scratch = [self.be._alloc((B, I), t) for t in ("float32", "int32", "float32", "int32")]
        self.merge = (sort or ("merge" if self.be.device == "cpu" else "rank")) == "merge"
        self.cur = 0
        self.init_draws = np.zeros(B, dtype=np.int64)
        if config.operators == "sep-cma":
            self.allocate_cma(evolved_mask(G, starts, lengths))
        self.compile()

    def allocate_cma(self, mask: np.ndarray) -> None:
        """The sep-CMA-ES buffers: strategy table and weights (:func:`ga.operators_cma.device_table`), gene
        mask, the state :data:`CMA_STATE` and ``sigma``, ``h_sigma``, the update's per-gene sums ``yw`` and
        ``wy2``, the offspring's ranking keys and their order."""
        B, I, G = self.batch.B, self.I, self.G
        p = cma.parameters(int(mask.sum()), I)
        self.cma_table, self.weights = (
            self.upload(cma.device_table(p), "float32"),
            self.upload(p.weights, "float32"),
        )
        self.gene_mask, self.mask = mask, self.upload(mask, "int32")
        for name in (*CMA_STATE, "yw", "wy2"):
            setattr(self, name, self.be._alloc((B, G), "float32"))
        self.sigma, self.hs = self.be._alloc((B,), "float32"), self.be._alloc((B,), "float32")
        self.kid_key, self.kid_order = self.be._alloc((B * I,), "float32"), self.be._alloc((B, I), "int32")

    def upload(self, values: np.ndarray, dtype: str):
        """A new device array holding ``values`` as ``dtype`` ("int32" or "float32")."""
        out = self.be._alloc(np.shape(values), dtype)
        self.be._upload(out, np.asarray(values, dtype=dtype))
        return out

    @abstractmethod
    def compile(self) -> None:
        """Compile every kernel (setup time, on the zero genes) and record a generation graph where possible."""

    @abstractmethod
    def generation(self, src: int) -> None:
        """Launch one generation, index buffers ``src`` -> ``1 - src``."""

    # ------------------------------------------------------------------ phases
    def initialise(self) -> None:
        """The feasible initial population (host, float64), rated by the backend's fitness kernel, as parents."""
        drawn, _, self.init_draws = initial_population(self.batch, self.config, evaluate=self.evaluate)
        B, I, G = self.batch.B, self.I, self.G
        genes = drawn.astype(np.float32)
        decoded = decode(genes.astype(np.float64), self.batch.bounds, self.batch.layout)
        self.be.load(self.fit_batch, *(a.reshape(B * I, *a.shape[2:]) for a in decoded))
        self.be.run_fitness(self.fit_batch)
        pool, pool_fit = np.zeros((B, 2 * I, G), dtype=np.float32), np.zeros((B, 2 * I), dtype=np.float32)
        pool[:, :I], pool_fit[:, :I] = genes, self.be.to_numpy(self.fit_batch, "fitness").reshape(B, I)
        first = np.tile(np.arange(I, dtype=np.int32), (B, 1))
        for array, values in (
            (self.pool, pool.reshape(-1, G)),
            (self.pool_fit, pool_fit.reshape(-1)),
            (self.alive[0], first),
            (self.free[0], first + I),
        ):
            self.be._upload(array, values)
        if self.config.operators == "sep-cma":
            state = cma.initial_state(drawn, self.gene_mask)
            for name in (*CMA_STATE, "sigma"):
                self.be._upload(getattr(self, name), getattr(state, name).astype(np.float32))
        self.cur = 0

    def step(self) -> None:
        """One generation."""
        self.generation(self.cur)
        self.cur = 1 - self.cur

    # ------------------------------------------------------------------ host views
    def synchronize(self) -> None:
        """Wait for every launch (for timing)."""
        self.be.synchronize()

    def parent_rows(self) -> np.ndarray:
        """Pool rows ``(B, I)`` of the current parents, best first."""
        return self.be._download(self.alive[self.cur]) + (2 * self.I * np.arange(self.batch.B))[:, None]

    def population_fitness(self) -> np.ndarray:
        """float32 fitness ``(B, I)`` [bit] of the current parents, best first, as float64."""
        return self.be._download(self.pool_fit)[self.parent_rows()].astype(np.float64)

    def best_fitness(self) -> np.ndarray:
        """Best fitness [bit] of every population, ``(B,)`` (copies the pool's fitness; history samples only)."""
        return self.population_fitness().max(axis=1)

    def freeze(self, pops: range | np.ndarray) -> None:
        """Stop evolving populations ``pops``: their parents stay as they are."""
        flags = self.be._download(self.active)
        flags[np.asarray(pops)] = 0
        self.be._upload(self.active, flags)

    def population(self) -> tuple[np.ndarray, np.ndarray]:
        """The current populations on the host: genes ``(B, I, G)`` float64 in [0, 1] and float32 fitness ``(B, I)``."""
        genes = self.be._download(self.pool)[self.parent_rows()].astype(np.float64)
        return np.clip(genes, 0.0, 1.0), self.population_fitness()

    def cma_state(self) -> cma.CMAState:
        """The sep-CMA-ES strategy state on the host, float64 (diagnostics and the tests against numpy)."""
        get = lambda name: self.be._download(getattr(self, name)).astype(np.float64)
        return cma.CMAState(**{name: get(name) for name in (*CMA_STATE, "sigma")})
