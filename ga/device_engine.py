"""The host side of the Warp and Taichi GA engines (:mod:`ga.warp_engine`, :mod:`ga.taichi_engine`), written once.

Genes never move on the device: population ``b`` owns a pool of 2I float32 genome rows, ``alive[b]``
lists the rows of its I parents (best first) and ``free[b]`` the I rows its children go to; selection
rewrites only these two index lists, double-buffered (``src`` -> ``1 - src`` at every launch). The
initial population is drawn and decoded on the host (:mod:`ga.initialisation`), evaluated by the
backend's fitness kernel and copied in; afterwards only the host views below copy.

An engine runs K whole generations in ONE kernel launch, one thread block (GPU) or one lane (CPU) per
population, all of a generation inside it (paper: the mutation plan, pairing and crossover, mutation,
decoding, the offspring's fitness, the stable rank sort of the 2I candidates, survivor selection;
sep-CMA-ES: sampling, the samples' ranking keys, their order, the strategy update, the elitist archive).
The launch reads ``alive[src]``/``free[src]`` and writes ``alive[1 - src]``/``free[1 - src]`` once at its
end, with the fitness of every pool row of the last generation (parents and culled candidates) into
``pool_fit``, and every population's best fitness into ``best (B,)``, the one array the driver copies at a
history sample. With sep-CMA-ES the pool's parents are the elitist population (the I best points sampled so
far) and the strategy state (:data:`CMA_STATE`, ``sigma``) lives on the device too, started from the
initial population.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import numpy as np

from skycache.errors import ConfigError
from skycache.ga import operators_cma as cma
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.device_data import decode_table, device_params, population_seeds
from skycache.ga.encoding import GeneLayout, decode
from skycache.ga.engine import Engine
from skycache.ga.initialisation import Evaluator, initial_population
from skycache.ga.operators import evolved_mask, kept_ranks
from skycache.ga.operators_random import turn_table
from skycache.kernels.numpy_backend import evaluate as reference_evaluate

CMA_STATE = ("mean", "C", "ps", "pc")
"""The (B, G) strategy arrays of sep-CMA-ES on the device (with ``sigma (B,)``, :class:`ga.operators_cma.CMAState`)."""
OPERATOR_SETS = ("paper", "sep-cma")
"""The operator sets the device kernels run (SBX and DE run on the numpy engine, docs/ga.md)."""
KEY_TERMS = 7
"""Per-slot values of the lanes path's row pass, both operator sets (:func:`ga.device_decode.decoded_terms`):
energy, harvest, tau Rd, tau Ru and the slacks of speed, box and bounds; they size ``chunk``."""
SLOT_BUDGET_BYTES = {"cuda": 40 * 1024, "cpu": 192 * 1024}
"""Shared memory for the per-slot values of one chunk of offspring rows (GPU: leaves room for several
blocks per SM; CPU: Warp's per-block stack area is 256 KiB)."""


def gene_blocks(layout: GeneLayout, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(G,)`` int32: the evolved block (index into ``starts``) each gene belongs to, -1 for a fixed block."""
    out = np.full(layout.size, -1, dtype=np.int32)
    for j, (s, n) in enumerate(zip(starts, lengths)):
        out[s : s + n] = j
    return out


def chunk_rows(I: int, N: int, device: str) -> int:
    """Offspring rows whose :data:`KEY_TERMS` per-slot values fit :data:`SLOT_BUDGET_BYTES` at once, balanced over the chunks."""
    fit = max(1, SLOT_BUDGET_BYTES[device] // (N * KEY_TERMS * 4))
    chunks = -(-I // min(I, fit))
    return -(-I // chunks)


class DeviceEngine(Engine):
    """Device-resident GA state of B populations; :meth:`run` is one launch of K generations (no host copy).

    ``sort`` is "merge" (insertion sorts and a merge by one lane, the CPU default) or "rank" (a lane per
    candidate counts the better ones, the GPU default; the CPU's one lane per population may run it too);
    ``block_dim`` is the GPU block size (lanes per population; the CPU runs a population on one lane);
    ``chunk`` the offspring rows per fitness pass of the lanes path (default: as many as
    :data:`SLOT_BUDGET_BYTES` holds); ``evaluate`` draws the initial population. A subclass supplies
    ``name``, ``backend_class`` and :meth:`launch` (and :meth:`allocate` for its own arrays).
    """

    name: str
    backend_class: type

    def __init__(
        self,
        batch: GABatch,
        config: GAConfig,
        device: str = "cpu",
        sort: str | None = None,
        block_dim: int | None = None,
        chunk: int | None = None,
        evaluate: Evaluator = reference_evaluate,
    ) -> None:
        if config.operators not in OPERATOR_SETS:
            raise ConfigError(
                f"GA option operators = {config.operators!r}: the {self.name} engine runs "
                f"{', '.join(map(repr, OPERATOR_SETS))} (the numpy engine runs every set)"
            )
        if sort not in (None, "merge", "rank"):
            raise ConfigError(
                f"GA engine sort = {sort!r}: allowed 'merge', 'rank' or None (the device's default)"
            )
        if sort == "merge" and device != "cpu":
            raise ConfigError(
                f"GA engine sort = 'merge' on device {device!r}: the merge runs on one lane "
                "per population, the CPU's; use 'rank' or None"
            )
        if block_dim is not None and (
            isinstance(block_dim, bool)
            or not isinstance(block_dim, int)
            or block_dim not in (32, 64, 128, 256, 512, 1024)
        ):
            raise ConfigError(
                f"GA engine block_dim = {block_dim!r}: allowed 32, 64, 128, 256, 512, 1024 or None (256)"
            )
        if chunk is not None and (
            isinstance(chunk, bool) or not isinstance(chunk, int) or not 1 <= chunk <= config.population
        ):
            raise ConfigError(
                f"GA engine chunk = {chunk!r}: offspring rows per fitness pass, an integer in "
                f"[1, {config.population}] (the population) or None (as many as fit)"
            )
        self.block_dim = 256 if block_dim is None else block_dim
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
        self.gene_block = self.upload(gene_blocks(batch.layout, starts, lengths), "int32")
        self.pop_param = self.upload(batch.param_row, "int32")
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
            "best": ((B,), "float32"),
        }
        for name, (shape, dtype) in shapes.items():
            setattr(self, name, self.be.allocate(shape, dtype))
        self.alive = [self.be.allocate((B, I), "int32") for _ in range(2)]
        self.free = [self.be.allocate((B, I), "int32") for _ in range(2)]
        self.scratch = [self.be.allocate((B, I), t) for t in ("float32", "int32", "float32", "int32")]
        self.merge = (sort or ("merge" if self.be.device == "cpu" else "rank")) == "merge"
        self.cur = self.gen = 0
        self.init_draws = np.zeros(B, dtype=np.int64)
        if config.operators == "sep-cma":
            self.allocate_cma(evolved_mask(G, starts, lengths))
        self.chunk = chunk or chunk_rows(I, batch.N, "cpu" if self.be.device == "cpu" else "cuda")
        self.allocate()
        try:
            self.launch(0, 0)  # compiles the kernel (setup time), on the zero genes
            self.be.synchronize()
        except RuntimeError as err:  # Warp's CUDA launch error 701 (an H100: block_dim 512 and 1024)
            if "too many resources" not in str(err):
                raise
            raise ConfigError(
                f"GA engine block_dim = {self.block_dim}: {type(self).__name__}'s kernel needs more registers "
                f"than {self.block_dim} lanes per population leave on {device!r}; use 256 or fewer"
            ) from None

    def allocate_cma(self, mask: np.ndarray) -> None:
        """The sep-CMA-ES buffers: strategy table and weights (:func:`ga.operators_cma.device_table`), the
        angle table of the normal numbers (:func:`ga.operators_random.turn_table`), gene
        mask, the state :data:`CMA_STATE` and ``sigma``, the update's per-gene sums ``yw`` and ``wy2`` and the
        samples' order ``kid_order`` (Taichi's working rows; Warp keeps them in shared tiles)."""
        B, I, G = self.batch.B, self.I, self.G
        p = cma.parameters(int(mask.sum()), I)
        self.cma_table, self.weights, self.turn = (
            self.upload(cma.device_table(p), "float32"),
            self.upload(p.weights, "float32"),
            self.upload(turn_table(), "float32"),
        )
        self.gene_mask, self.mask = mask, self.upload(mask, "int32")
        for name in (*CMA_STATE, "yw", "wy2"):
            setattr(self, name, self.be.allocate((B, G), "float32"))
        self.sigma, self.kid_order = self.be.allocate((B,), "float32"), self.be.allocate((B, I), "int32")

    def upload(self, values: np.ndarray, dtype: str):
        """A new device array holding ``values`` as ``dtype`` ("int32" or "float32")."""
        out = self.be.allocate(np.shape(values), dtype)
        self.be.upload(out, np.asarray(values, dtype=dtype))
        return out

    def allocate(self) -> None:
        """Further device arrays of a backend's kernel (called before the first launch)."""

    @abstractmethod
    def launch(self, generations: int, src: int) -> None:
        """Launch ``generations`` generations of every population, index buffers ``src`` -> ``1 - src``."""

    # ------------------------------------------------------------------ kernel arguments (both DSLs' order)
    def launch_inputs(self, generations: int, src: int) -> list[Any]:
        """The leading inputs of every kernel: the pool and its fitness, index buffers ``src``, the active
        flags, the populations' seeds, the first generation's counter and ``generations`` (K)."""
        return [
            self.pool,
            self.pool_fit,
            self.alive[src],
            self.free[src],
            self.active,
            self.seeds,
            int(self.gen),
            int(generations),
        ]

    def decode_inputs(self) -> list[Any]:
        """What decodes a pool row (:func:`ga.device_decode.population`): the decoding table, ``tau_max``,
        the fitness kernel's parameter rows and each population's row among them."""
        return [self.table, float(self.config.tau_max), self.fit_batch.fields["params"], self.pop_param]

    def paper_inputs(self, generations: int, src: int) -> list[Any]:
        """The paper kernel's inputs through its mutation plan's arrays (Section IV): :meth:`launch_inputs`,
        the mutants per generation, the evolved blocks, the survivor ranks, :meth:`decode_inputs` and the plan."""
        return [
            *self.launch_inputs(generations, src),
            self.config.mutants,
            self.starts,
            self.lengths,
            self.gene_block,
            self.keep,
            self.cull,
            *self.decode_inputs(),
            self.perm,
            self.mut_of,
            self.mut_pos,
            self.mut_val,
        ]

    def cma_inputs(self) -> list[Any]:
        """sep-CMA-ES's strategy inputs (:meth:`allocate_cma`): the recombination weights, the strategy table,
        the angle table of the normal numbers and the state (mean, C, sigma, p_sigma, p_c)."""
        return [self.weights, self.cma_table, self.turn, self.mean, self.C, self.sigma, self.ps, self.pc]

    def launch_outputs(self, src: int) -> list[Any]:
        """The trailing outputs of every kernel: index buffers ``1 - src`` and every population's best fitness."""
        return [self.alive[1 - src], self.free[1 - src], self.best]

    # ------------------------------------------------------------------ phases
    def initialise(self) -> None:
        """The feasible initial population (host, float64), rated by the backend's fitness kernel, as parents;
        every population's best initial fitness into ``best``."""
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
            (self.best, pool_fit[:, :I].max(axis=1)),
        ):
            self.be.upload(array, values)
        if self.config.operators == "sep-cma":
            state = cma.initial_state(drawn, self.gene_mask)
            for name in (*CMA_STATE, "sigma"):
                self.be.upload(getattr(self, name), getattr(state, name).astype(np.float32))
        self.cur = self.gen = 0

    def step(self) -> None:
        """One generation (one launch)."""
        self.run(1)

    def run(self, generations: int) -> None:
        """``generations`` generations in one launch (no host copy)."""
        if generations <= 0:
            return
        self.launch(generations, self.cur)
        self.gen += generations
        self.cur = 1 - self.cur

    # ------------------------------------------------------------------ host views
    def synchronize(self) -> None:
        """Wait for every launch (for timing)."""
        self.be.synchronize()

    def parent_rows(self) -> np.ndarray:
        """Pool rows ``(B, I)`` of the current parents, best first."""
        return self.be.download(self.alive[self.cur]) + (2 * self.I * np.arange(self.batch.B))[:, None]

    def population_fitness(self) -> np.ndarray:
        """float32 fitness ``(B, I)`` [bit] of the current parents, best first, as float64."""
        return self.be.download(self.pool_fit)[self.parent_rows()].astype(np.float64)

    def best_fitness(self) -> np.ndarray:
        """Best fitness [bit] of every population, ``(B,)``: one copy of ``best``."""
        return self.be.download(self.best).astype(np.float64)

    def freeze(self, pops: range | np.ndarray) -> None:
        """Stop evolving populations ``pops``: their parents stay as they are."""
        flags = self.be.download(self.active)
        flags[np.asarray(pops)] = 0
        self.be.upload(self.active, flags)

    def population(self) -> tuple[np.ndarray, np.ndarray]:
        """The current populations on the host: genes ``(B, I, G)`` float64 in [0, 1] and float32 fitness ``(B, I)``."""
        genes = self.be.download(self.pool)[self.parent_rows()].astype(np.float64)
        return np.clip(genes, 0.0, 1.0), self.population_fitness()

    def cma_state(self) -> cma.CMAState:
        """The sep-CMA-ES strategy state on the host, float64 (diagnostics and the tests against numpy)."""
        get = lambda name: self.be.download(getattr(self, name)).astype(np.float64)
        return cma.CMAState(**{name: get(name) for name in (*CMA_STATE, "sigma")})
