"""The host side of the fused GA engines (:mod:`ga.fused_warp`, :mod:`ga.fused_taichi`), written once.

A fused engine runs K whole generations in ONE kernel launch, one thread block (GPU) or one loop
iteration (CPU) per population, all of a generation inside it: the mutation plan, pairing and
crossover, mutation, decoding, the offspring's fitness, the stable rank sort of the 2I candidates and
survivor selection. It keeps :class:`ga.device_engine.DeviceEngine`'s state and random streams (the same
gene pool, ``alive``/``free`` row lists, PCG draws per generation and pair), so on the same draws it
produces the classic engine's generations; the launch reads ``alive[src]``/``free[src]`` and writes
``alive[1 - src]``/``free[1 - src]`` once at its end, with the fitness of every pool row of the last
generation (parents and culled candidates) into ``pool_fit``, and every population's best fitness into
``best (B,)``, the one array the driver copies at a history sample.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from skycache.errors import ConfigError
from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.device_engine import DeviceEngine
from skycache.ga.encoding import GeneLayout
from skycache.ga.initialisation import Evaluator
from skycache.kernels.numpy_backend import evaluate as reference_evaluate

SLOT_TERMS = 5
"""Per-slot values a fused kernel keeps for its row pass: flight + radio energy, harvest, tau Rd, tau Ru, worst slack."""
KEY_TERMS = 7
"""The same for sep-CMA-ES's ranking key: energy, harvest, tau Rd, tau Ru and the slacks of speed, box and bounds."""
OPERATOR_SETS = ("paper", "sep-cma")
"""The operator sets the fused kernels run (SBX and DE run on the numpy engine, docs/ga.md)."""
SLOT_BUDGET_BYTES = {"cuda": 40 * 1024, "cpu": 192 * 1024}
"""Shared memory for the per-slot values of one chunk of offspring rows (GPU: leaves room for several
blocks per SM; CPU: Warp's per-block stack area is 256 KiB)."""


def gene_blocks(layout: GeneLayout, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(G,)`` int32: the evolved block (index into ``starts``) each gene belongs to, -1 for a fixed block."""
    out = np.full(layout.size, -1, dtype=np.int32)
    for j, (s, n) in enumerate(zip(starts, lengths)):
        out[s : s + n] = j
    return out


def chunk_rows(I: int, N: int, device: str, terms: int = SLOT_TERMS) -> int:
    """Offspring rows whose ``terms`` per-slot values fit :data:`SLOT_BUDGET_BYTES` at once, balanced over the chunks."""
    fit = max(1, SLOT_BUDGET_BYTES[device] // (N * terms * 4))
    chunks = -(-I // min(I, fit))
    return -(-I // chunks)


class FusedEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` whose :meth:`run` is one launch of K generations.

    ``block_dim`` is the GPU block size (threads per population; the CPU runs a population on one
    thread); ``chunk`` the offspring rows per fitness pass (default: as many as
    :data:`SLOT_BUDGET_BYTES` holds); ``sort`` is DeviceEngine's ("merge" needs one lane per population, so the CPU only).
    A subclass supplies ``backend_class`` and :meth:`launch`.
    """

    operator_sets = OPERATOR_SETS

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
                f"GA option engine = 'fused' runs operators {', '.join(map(repr, OPERATOR_SETS))}; "
                f"operators = {config.operators!r} runs on backend 'numpy'"
            )
        if sort == "merge" and device != "cpu":
            raise ConfigError(
                f"fused GA engine sort = 'merge' on device {device!r}: the merge runs on one lane "
                "per population, the CPU's; use 'rank' or None"
            )
        if block_dim is not None and (
            isinstance(block_dim, bool)
            or not isinstance(block_dim, int)
            or block_dim not in (32, 64, 128, 256, 512, 1024)
        ):
            raise ConfigError(
                f"fused GA engine block_dim = {block_dim!r}: allowed 32, 64, 128, 256, 512, 1024 "
                "or None (256)"
            )
        if chunk is not None and (
            isinstance(chunk, bool) or not isinstance(chunk, int) or not 1 <= chunk <= config.population
        ):
            raise ConfigError(
                f"fused GA engine chunk = {chunk!r}: offspring rows per fitness pass, an integer in "
                f"[1, {config.population}] (the population) or None (as many as fit)"
            )
        self.block_dim = 256 if block_dim is None else block_dim
        self.chunk = chunk
        super().__init__(batch, config, device, sort, evaluate)

    def compile(self) -> None:
        """Allocate the fused engine's tables, then compile its kernel with a launch of 0 generations."""
        starts, lengths = self.batch.evolved_starts_lengths()
        self.gene_block = self.upload(gene_blocks(self.batch.layout, starts, lengths), "int32")
        self.pop_param = self.upload(self.batch.param_row, "int32")
        self.best = self.be._alloc((self.batch.B,), "float32")
        if self.chunk is None:
            terms = KEY_TERMS if self.config.operators == "sep-cma" else SLOT_TERMS
            self.chunk = chunk_rows(self.I, self.batch.N, "cpu" if self.be.device == "cpu" else "cuda", terms)
        self.allocate()
        self.gen = 0
        self.launch(0, 0)
        self.be.synchronize()

    def allocate(self) -> None:
        """Further device arrays of a backend's kernel (called by :meth:`compile` before the first launch)."""

    @abstractmethod
    def launch(self, generations: int, src: int) -> None:
        """Launch ``generations`` generations of every population, index buffers ``src`` -> ``1 - src``."""

    def generation(self, src: int) -> None:
        """One generation (one launch)."""
        self.launch(1, src)
        self.gen += 1

    def run(self, generations: int) -> None:
        """``generations`` generations in one launch (no host copy)."""
        if generations <= 0:
            return
        self.launch(generations, self.cur)
        self.gen += generations
        self.cur = 1 - self.cur

    def initialise(self) -> None:
        """:meth:`DeviceEngine.initialise`, and every population's best initial fitness into ``best``."""
        super().initialise()
        self.gen = 0
        self.be._upload(self.best, self.population_fitness().max(axis=1).astype(np.float32))

    def best_fitness(self) -> np.ndarray:
        """Best fitness [bit] of every population, ``(B,)``: one copy of ``best``."""
        return self.be._download(self.best).astype(np.float64)
