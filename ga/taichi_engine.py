"""The Taichi GA engine: every generation is three kernel calls on one device, no host copy.

It mirrors :mod:`ga.warp_engine` kernel for kernel (same random streams, same arithmetic, float32):

1. :func:`variation_kernel`: a loop over populations builds the mutation plan (partial
   Fisher-Yates: ``mutation_rate * I`` distinct offspring, one gene per evolved block each), then a
   loop over parent pairs does the arithmetic crossover, applies the plan and decodes both
   children straight into the slot-major fitness batch of :mod:`kernels.taichi_backend`;
2. the backend's fitness kernel (``kernels.taichi_backend.fitness_kernel``, what ``run_fitness`` launches);
3. :func:`selection_kernel`: the stable descending sort of each population's 2I parents+offspring
   (per-population insertion sorts and a merge on the CPU, per-candidate rank counting on a GPU),
   then the kept ranks become the next parents' pool rows and the culled ones the next children's.

Taichi runs the top-level loops of a kernel one after the other, each in parallel, so a kernel
holds the phases that need a barrier between them. The three calls are recorded once as a Taichi
compute graph (``ti.graph``), so a generation costs one call from Python. Random numbers are the PCG hash that
``wp.rand_init(seed, offset)`` / ``wp.randf`` use (Jarzynski and Olano 2020), keyed by a
per-population seed and the generation: ``ti.random`` draws from per-thread states whose use
depends on the CPU thread schedule, and its seed belongs to ``ti.init`` (owned by the backend),
so it could not give a reproducible, batch-independent run. The initial population is drawn on
the host by the numpy engine and copied in once.
"""

# no `from __future__ import annotations`: Taichi reads the annotations of ti.func/ti.kernel as objects

import numpy as np
import taichi as ti

from skycache.ga.batch import GABatch
from skycache.ga.config import GAConfig
from skycache.ga.device_data import (
    T_FIXED,
    T_LO,
    T_PMAX,
    T_PSFIX,
    T_PSMAX,
    T_PUFIX,
    T_PUMAX,
    T_QF,
    T_QI,
    T_SPAN,
    decode_table,
    device_params,
    population_seeds,
)
from skycache.ga.encoding import BLOCKS
from skycache.ga.numpy_engine import NumpyEngine
from skycache.ga.operators import survivor_ranks
from skycache.kernels.layout import OUTPUT_FIELDS
from skycache.kernels.taichi_backend import TaichiBackend, fitness_kernel

FITNESS_INPUTS = ("params", "row_param", "x", "y", "z", "tau", "Pu", "Ps")
"""Input fields of ``kernels.taichi_backend.fitness_kernel``, in its argument order (then ``OUTPUT_FIELDS``)."""

f32_1d = ti.types.ndarray(dtype=ti.f32, ndim=1)
f32_2d = ti.types.ndarray(dtype=ti.f32, ndim=2)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2d = ti.types.ndarray(dtype=ti.i32, ndim=2)


# ---------------------------------------------------------------------- random numbers
@ti.func
def rand_pcg(state: ti.u32) -> ti.u32:
    """PCG hash of a 32-bit state (the same function as Warp's ``rand_pcg``)."""
    b = state * ti.u32(747796405) + ti.u32(2891336453)
    c = ((b >> ((b >> ti.u32(28)) + ti.u32(4))) ^ b) * ti.u32(277803737)
    return (c >> ti.u32(22)) ^ c


@ti.func
def rand_init(seed: ti.i32, offset: ti.i32) -> ti.u32:
    """Stream start of ``(seed, offset)``, as ``wp.rand_init(seed, offset)``."""
    return rand_pcg(ti.cast(seed, ti.u32) + rand_pcg(ti.cast(offset, ti.u32)))


@ti.func
def unit(state: ti.u32) -> ti.f32:
    """The U[0, 1) number of an advanced state, as ``wp.randf``: ``(state >> 8) / 2^24``."""
    return ti.cast(state >> ti.u32(8), ti.f32) * (1.0 / 16777216.0)


@ti.func
def below(u: ti.f32, n: ti.i32) -> ti.i32:
    """``min(floor(u n), n - 1)``: a uniform index in [0, n)."""
    return ti.min(ti.cast(u * ti.cast(n, ti.f32), ti.i32), n - 1)


# ---------------------------------------------------------------------- kernels
@ti.func
def decode_row(genes: ti.template(), g: ti.i32, r: ti.i32, b: ti.i32, table: ti.template(), tau_max: ti.f32,
               x: ti.template(), y: ti.template(), z: ti.template(), tau: ti.template(), Pu: ti.template(),
               Ps: ti.template()):
    """Genes of row g (population b) into column r of the slot-major batch (:func:`ga.encoding.decode`)."""
    N = tau.shape[0]
    w = N - 1
    x[0, r] = table[b, T_QI]
    y[0, r] = table[b, T_QI + 1]
    z[0, r] = table[b, T_QI + 2]
    x[N, r] = table[b, T_QF]
    y[N, r] = table[b, T_QF + 1]
    z[N, r] = table[b, T_QF + 2]
    for n in range(w):
        x[n + 1, r] = table[b, T_LO] + genes[g, n] * table[b, T_SPAN]
        y[n + 1, r] = table[b, T_LO + 1] + genes[g, w + n] * table[b, T_SPAN + 1]
        z[n + 1, r] = table[b, T_LO + 2] + genes[g, 2 * w + n] * table[b, T_SPAN + 2]
    fixed = table[b, T_FIXED] > 0.5
    for n in range(N):
        tau[n, r] = genes[g, 3 * w + n] * tau_max
        if fixed:
            Pu[n, r] = table[b, T_PUFIX]
            Ps[n, r] = table[b, T_PSFIX]
        else:
            pu = genes[g, 3 * w + N + n] * table[b, T_PUMAX]
            Pu[n, r] = pu
            Ps[n, r] = genes[g, 3 * w + 2 * N + n] * ti.min(table[b, T_PSMAX], table[b, T_PMAX] - pu)


@ti.kernel
def initial_fitness_kernel(pool: f32_2d, alive: i32_2d, table: f32_2d, tau_max: ti.f32,
                           x: f32_2d, y: f32_2d, z: f32_2d, tau: f32_2d, Pu: f32_2d, Ps: f32_2d):
    """Decode the parents (used once, for the initial population): parent i of b into column b*I + i."""
    I = alive.shape[1]
    for r in range(alive.shape[0] * I):
        b = r // I
        decode_row(pool, b * 2 * I + alive[b, r - b * I], r, b, table, tau_max, x, y, z, tau, Pu, Ps)


@ti.kernel
def parent_fitness_kernel(fitness: f32_1d, alive: i32_2d, pool_fit: f32_1d):
    """The first evaluation's fitness (batch column b*I + i) into parent i's pool row."""
    I = alive.shape[1]
    for r in range(fitness.shape[0]):
        b = r // I
        pool_fit[b * 2 * I + alive[b, r - b * I]] = fitness[r]


@ti.kernel
def variation_kernel(seeds: i32_1d, gen: ti.i32, n_mut: ti.i32, alive: i32_2d, free: i32_2d,
                     starts: i32_1d, lengths: i32_1d, table: f32_2d, tau_max: ti.f32,
                     perm: i32_2d, mut_of: i32_1d, mut_pos: i32_2d, mut_val: f32_2d,
                     pool: f32_2d, x: f32_2d, y: f32_2d, z: f32_2d, tau: f32_2d, Pu: f32_2d, Ps: f32_2d):
    """Mutation plan per population, then crossover + mutation + decoding per parent pair
    (:func:`ga.warp_engine.plan_kernel` and :func:`ga.warp_engine.variation_kernel`)."""
    I = alive.shape[1]
    h = I // 2
    for b in range(seeds.shape[0]):
        state = rand_init(seeds[b], gen * (h + 1) + h)
        for j in range(I):
            perm[b, j] = j
            mut_of[b * I + j] = -1
        for j in range(n_mut):
            state = rand_pcg(state)
            k = j + below(unit(state), I - j)
            o = perm[b, k]
            perm[b, k] = perm[b, j]
            perm[b, j] = o
            mut_of[b * I + o] = b * n_mut + j
            for blk in range(starts.shape[0]):
                state = rand_pcg(state)
                mut_pos[b * n_mut + j, blk] = starts[blk] + below(unit(state), lengths[blk])
                state = rand_pcg(state)
                mut_val[b * n_mut + j, blk] = unit(state)
    for tid in range(seeds.shape[0] * h):
        b = tid // h
        k = tid - b * h
        state = rand_pcg(rand_init(seeds[b], gen * (h + 1) + k))
        f = below(unit(state), I)
        state = rand_pcg(state)
        m = (f + 1 + below(unit(state), I - 1)) % I
        state = rand_pcg(state)
        u = unit(state)
        base = b * 2 * I
        rf = base + alive[b, f]
        rm = base + alive[b, m]
        r1 = base + free[b, 2 * k]
        r2 = base + free[b, 2 * k + 1]
        for g in range(pool.shape[1]):
            pf = pool[rf, g]
            pm = pool[rm, g]
            pool[r1, g] = u * pf + (1.0 - u) * pm
            pool[r2, g] = (1.0 - u) * pf + u * pm
        for c in range(2):
            row = r1 if c == 0 else r2
            col = b * I + 2 * k + c
            j = mut_of[col]
            if j >= 0:
                for blk in range(mut_pos.shape[1]):
                    pool[row, mut_pos[j, blk]] = mut_val[j, blk]
            decode_row(pool, row, col, b, table, tau_max, x, y, z, tau, Pu, Ps)


@ti.func
def candidate_fitness(pool_fit: ti.template(), alive: ti.template(), kid_fit: ti.template(), b: ti.i32,
                      I: ti.i32, c: ti.i32) -> ti.f32:
    """Fitness of candidate c of population b: parents are 0..I-1, offspring I..2I-1."""
    value = 0.0
    if c < I:
        value = pool_fit[b * 2 * I + alive[b, c]]
    else:
        value = kid_fit[b * I + c - I]
    return value


@ti.func
def candidate_row(alive: ti.template(), free: ti.template(), b: ti.i32, I: ti.i32, c: ti.i32) -> ti.i32:
    """Pool row (within population b) of candidate c: a parent's row or the free row its child went to."""
    row = 0
    if c < I:
        row = alive[b, c]
    else:
        row = free[b, c - I]
    return row


@ti.func
def insertion_sort(keys: ti.template(), idx: ti.template(), b: ti.i32, n: ti.i32):
    """Stable in-place sort of ``keys[b, :n]`` (with ``idx``) by descending key."""
    for i in range(1, n):
        key = keys[b, i]
        ix = idx[b, i]
        j = i - 1
        while j >= 0 and keys[b, j] < key:
            keys[b, j + 1] = keys[b, j]
            idx[b, j + 1] = idx[b, j]
            j -= 1
        keys[b, j + 1] = key
        idx[b, j + 1] = ix


def make_selection_kernel(merge: bool):
    """The selection kernel, sorting by per-population merge (``merge``, CPU) or by rank counting (GPU)."""

    @ti.kernel
    def selection_kernel(pool_fit: f32_1d, alive: i32_2d, free: i32_2d, kid_fit: f32_1d, keep: i32_1d,
                         cull: i32_1d, active: i32_1d, pk: f32_2d, pi: i32_2d, kk: f32_2d, ki: i32_2d,
                         order: i32_2d, order_fit: f32_2d, new_alive: i32_2d, new_free: i32_2d):
        """Stable descending sort of the 2I candidates of every population, then the kept ranks become
        the next parents and the culled ranks the rows of the next children (no gene moves)."""
        B = active.shape[0]
        I = alive.shape[1]
        if ti.static(merge):
            for b in range(B):
                for i in range(I):
                    pk[b, i] = candidate_fitness(pool_fit, alive, kid_fit, b, I, i)
                    pi[b, i] = i
                    kk[b, i] = kid_fit[b * I + i]
                    ki[b, i] = I + i
                insertion_sort(pk, pi, b, I)
                insertion_sort(kk, ki, b, I)
                a = 0
                c = 0
                for pos in range(2 * I):
                    if c >= I or (a < I and pk[b, a] >= kk[b, c]):
                        order[b, pos] = pi[b, a]
                        order_fit[b, pos] = pk[b, a]
                        a += 1
                    else:
                        order[b, pos] = ki[b, c]
                        order_fit[b, pos] = kk[b, c]
                        c += 1
        else:
            for tid in range(B * 2 * I):
                b = tid // (2 * I)
                e = tid - b * 2 * I
                key = candidate_fitness(pool_fit, alive, kid_fit, b, I, e)
                rank = 0
                for c in range(2 * I):
                    other = candidate_fitness(pool_fit, alive, kid_fit, b, I, c)
                    if other > key or (other == key and c < e):
                        rank += 1
                order[b, rank] = e
                order_fit[b, rank] = key
        for tid in range(B * I):
            b = tid // I
            s = tid - b * I
            if active[b] == 0:
                new_alive[b, s] = alive[b, s]
                new_free[b, s] = free[b, s]
            else:
                row = candidate_row(alive, free, b, I, order[b, keep[s]])
                new_alive[b, s] = row
                pool_fit[b * 2 * I + row] = order_fit[b, keep[s]]
                new_free[b, s] = candidate_row(alive, free, b, I, order[b, cull[s]])

    return selection_kernel


SELECTION_KERNELS = {True: make_selection_kernel(True), False: make_selection_kernel(False)}


# ---------------------------------------------------------------------- host side
class TaichiEngine:
    """Device-resident GA state; :meth:`run` only calls kernels (the generation number is a scalar argument)."""

    name = "taichi"

    def __init__(self, batch: GABatch, config: GAConfig, device: str = "cpu", sort: str | None = None) -> None:
        """Allocate and compile; ``sort`` is "merge" or "rank" (default: merge on CPU, rank on GPU)."""
        self.be = TaichiBackend(device)
        self.device, self.batch, self.config = device, batch, config
        self.I, self.G, B = config.population, batch.layout.size, batch.B
        self.host = NumpyEngine(batch, config)
        self.fit_batch = self.be.new_batch(device_params(batch),
                                           np.repeat(batch.param_row, self.I), batch.N)
        blocks = batch.bounds.evolved_blocks()
        starts, lengths = batch.layout.starts_lengths()
        keep = [i for i, name in enumerate(BLOCKS) if name in blocks]
        n_mut, nb = max(config.mutants, 1), len(keep)

        def array(values: np.ndarray, dtype) -> ti.Ndarray:
            out = ti.ndarray(dtype, values.shape)
            out.from_numpy(values)
            return out

        self.starts = array(starts[keep].astype(np.int32), ti.i32)
        self.lengths = array(lengths[keep].astype(np.int32), ti.i32)
        self.table = array(decode_table(batch), ti.f32)
        self.seeds = array(population_seeds(batch), ti.i32)
        kept = survivor_ranks(self.I, config.selection).astype(np.int32)
        self.keep = array(kept, ti.i32)
        self.cull = array(np.setdiff1d(np.arange(2 * self.I), kept).astype(np.int32), ti.i32)
        self.active = array(np.ones(B, dtype=np.int32), ti.i32)
        first = np.tile(np.arange(self.I, dtype=np.int32), (B, 1))
        self.alive = [array(first, ti.i32), ti.ndarray(ti.i32, (B, self.I))]
        self.free = [array(first + self.I, ti.i32), ti.ndarray(ti.i32, (B, self.I))]
        self.pool = ti.ndarray(ti.f32, (B * 2 * self.I, self.G))
        self.pool_fit = ti.ndarray(ti.f32, B * 2 * self.I)
        self.perm = ti.ndarray(ti.i32, (B, self.I))
        self.mut_of = ti.ndarray(ti.i32, B * self.I)
        self.mut_pos = ti.ndarray(ti.i32, (B * n_mut, nb))
        self.mut_val = ti.ndarray(ti.f32, (B * n_mut, nb))
        self.order = ti.ndarray(ti.i32, (B, 2 * self.I))
        self.order_fit = ti.ndarray(ti.f32, (B, 2 * self.I))
        self.scratch = [ti.ndarray(t, (B, self.I)) for t in (ti.f32, ti.i32, ti.f32, ti.i32)]
        self.merge = (sort or ("merge" if device == "cpu" else "rank")) == "merge"
        self.cur, self.gen = 0, 0
        self.init_draws = self.host.init_draws
        self.graph = None
        self.launch_generation(0)                     # compiles every kernel (setup time), on zero genes
        self.build_graph()
        if self.graph is not None:
            self.launch_generation(0)                 # and the graph
        self.be.synchronize()
        self.gen = 0

    # ------------------------------------------------------------------ phases
    def initialise(self) -> None:
        """Draw the feasible initial population on the host (numpy engine), copy it in, evaluate it here."""
        self.host.initialise()
        B, I, G = self.batch.B, self.I, self.G
        pool = np.zeros((B, 2 * I, G), dtype=np.float32)
        pool[:, :I] = self.host.genes
        self.pool.from_numpy(pool.reshape(-1, G))
        first = np.tile(np.arange(I, dtype=np.int32), (B, 1))
        self.alive[0].from_numpy(first)
        self.free[0].from_numpy(first + I)
        self.cur = 0
        f = self.fit_batch.fields
        initial_fitness_kernel(self.pool, self.alive[0], self.table, float(self.config.tau_max),
                               f["x"], f["y"], f["z"], f["tau"], f["Pu"], f["Ps"])
        self.be.run_fitness(self.fit_batch)
        parent_fitness_kernel(self.fit_batch.fitness, self.alive[0], self.pool_fit)

    def generation_args(self, src: int) -> dict:
        """Every argument of one generation's kernels by name, index buffers ``src`` -> ``1 - src``."""
        f = self.fit_batch.fields
        args = {name: f[name] for name in (*FITNESS_INPUTS, *OUTPUT_FIELDS)}
        args.update(seeds=self.seeds, starts=self.starts, lengths=self.lengths, table=self.table, perm=self.perm,
                    mut_of=self.mut_of, mut_pos=self.mut_pos, mut_val=self.mut_val, pool=self.pool,
                    pool_fit=self.pool_fit, keep=self.keep, cull=self.cull, active=self.active, order=self.order,
                    order_fit=self.order_fit, alive=self.alive[src], free=self.free[src],
                    new_alive=self.alive[1 - src], new_free=self.free[1 - src], gen=self.gen)
        args.update(zip(("pk", "pi", "kk", "ki"), self.scratch))
        args.update(n_mut=self.config.mutants, tau_max=float(self.config.tau_max))
        return args

    def launch_generation(self, src: int) -> None:
        """The three kernel calls of one generation (one compute-graph run when the graph was built)."""
        args = self.generation_args(src)
        if self.graph is not None:
            self.graph.run(args)
        else:
            for kernel, names in self.sequence():
                kernel(*(args[n] for n in names))
        self.gen += 1

    def sequence(self) -> list:
        """(kernel, argument names) of one generation, in launch order."""
        return [
            (variation_kernel, ("seeds", "gen", "n_mut", "alive", "free", "starts", "lengths", "table", "tau_max",
                                "perm", "mut_of", "mut_pos", "mut_val", "pool", "x", "y", "z", "tau", "Pu", "Ps")),
            (fitness_kernel, (*FITNESS_INPUTS, *OUTPUT_FIELDS)),
            (SELECTION_KERNELS[self.merge], ("pool_fit", "alive", "free", "fitness", "keep", "cull", "active", "pk",
                                             "pi", "kk", "ki", "order", "order_fit", "new_alive", "new_free")),
        ]

    def build_graph(self) -> None:
        """Record the generation as a Taichi compute graph (one call from Python per generation);
        stays ``None`` (plain kernel calls) where this Taichi cannot build one."""
        args = self.generation_args(0)
        scalars = {"gen": ti.i32, "n_mut": ti.i32, "tau_max": ti.f32}
        symbols = {}
        for name, value in args.items():
            if name in scalars:
                symbols[name] = ti.graph.Arg(ti.graph.ArgKind.SCALAR, name, scalars[name])
            else:
                symbols[name] = ti.graph.Arg(ti.graph.ArgKind.NDARRAY, name, dtype=value.dtype, ndim=len(value.shape))
        try:
            builder = ti.graph.GraphBuilder()
            for kernel, names in self.sequence():
                builder.dispatch(kernel, *(symbols[n] for n in names))
            self.graph = builder.compile()
        except (RuntimeError, TypeError, ValueError, ti.TaichiCompilationError):
            self.graph = None

    def step(self) -> None:
        """One generation."""
        self.launch_generation(self.cur)
        self.cur = 1 - self.cur

    def run(self, generations: int) -> None:
        """``generations`` generations, kernel calls only (no host copy, no synchronisation)."""
        for _ in range(generations):
            self.step()

    # ------------------------------------------------------------------ host views
    def synchronize(self) -> None:
        """Wait for every launch (for timing)."""
        self.be.synchronize()

    def best_fitness(self) -> np.ndarray:
        """Best fitness [bit] of every population, ``(B,)`` (copies the pool's fitness; history samples only)."""
        return self.population_fitness().max(axis=1)

    def population_fitness(self) -> np.ndarray:
        """float32 fitness ``(B, I)`` of the current parents, best first, as float64."""
        rows = self.alive[self.cur].to_numpy() + (2 * self.I * np.arange(self.batch.B))[:, None]
        return self.pool_fit.to_numpy()[rows].astype(np.float64)

    def freeze(self, pops: range | np.ndarray) -> None:
        """Stop evolving populations ``pops``: their parents stay as they are."""
        flags = self.active.to_numpy()
        flags[np.asarray(pops)] = 0
        self.active.from_numpy(flags)

    def population(self) -> tuple[np.ndarray, np.ndarray]:
        """The final populations on the host: genes ``(B, I, G)`` float64 and float32 fitness ``(B, I)``."""
        rows = self.alive[self.cur].to_numpy() + (2 * self.I * np.arange(self.batch.B))[:, None]
        genes = self.pool.to_numpy()[rows].astype(np.float64)
        return np.clip(genes, 0.0, 1.0), self.population_fitness()
