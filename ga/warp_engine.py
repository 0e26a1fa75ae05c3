"""The Warp GA engine: every generation is a fixed sequence of kernel launches on one device.

It mirrors :mod:`ga.numpy_engine` (same methods, same operators, float32 on the device):

1. :func:`plan_kernel` (one thread per population): a partial Fisher-Yates shuffle picks the
   ``mutation_rate * I`` distinct offspring to mutate and, for each, one gene per evolved block
   and its new value;
2. :func:`variation_kernel` (one thread per parent pair): draws the pair and ``u``, writes the two
   arithmetic-crossover children, applies the plan's mutations, and decodes both children
   straight into the slot-major fitness batch of :mod:`kernels.warp_backend`; then ``run_fitness``;
3. the sort of each population's 2I parents+offspring by fitness (stable, descending):
   :func:`merge_order_kernel` on the CPU (one thread per population: insertion sorts and a merge),
   :func:`rank_order_kernel` on a GPU (one thread per candidate counts the better ones);
4. :func:`survivor_kernel` turns the kept ranks into the next parents and the culled ones into
   the rows the next children overwrite, and :func:`tick_kernel` advances the generation counter.

Genes never move: each population owns a pool of 2I genome rows, ``alive`` lists the rows of its I
parents (best first) and ``free`` the I rows its children are written to; selection rewrites only
these two index lists (double-buffered).

No launch copies between host and device. Random numbers come from ``wp.rand_init(seed_b, offset)``
with a per-population seed (a hash of ``(seed, uav)``) and an offset from the generation counter
and the thread's index in its population, so a run is reproducible and independent of the batch.
On CUDA, and on CPU (Warp's APIC capture), two generations (A -> B, B -> A) are captured once as
graphs and replayed. The initial population is drawn on the host by the numpy engine (float64,
feasible by the reference) and copied to the device once.
"""

from __future__ import annotations

import numpy as np
import warp as wp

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
from skycache.kernels.warp_backend import WarpBackend

wp.set_module_options({"enable_backward": False})

# ---------------------------------------------------------------------- kernels
@wp.func
def decode_row(genes: wp.array2d(dtype=float), g: int, r: int, b: int, table: wp.array2d(dtype=float),
               tau_max: float, x: wp.array2d(dtype=float), y: wp.array2d(dtype=float), z: wp.array2d(dtype=float),
               tau: wp.array2d(dtype=float), Pu: wp.array2d(dtype=float), Ps: wp.array2d(dtype=float)):
    """Genes of row g (population b) into column r of the slot-major batch: waypoints ``lo + g span``
    with pinned ends (29g), ``tau = g tau_max``, ``Pu = g Pu_max``, ``Ps = g min(Ps_max, P_max - Pu)``
    (or the scheme's fixed powers) -- :func:`ga.encoding.decode` in float32."""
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
            Ps[n, r] = genes[g, 3 * w + 2 * N + n] * wp.min(table[b, T_PSMAX], table[b, T_PMAX] - pu)


@wp.kernel
def decode_kernel(pool: wp.array2d(dtype=float), alive: wp.array2d(dtype=wp.int32), table: wp.array2d(dtype=float),
                  I: int, tau_max: float,
                  # outputs
                  x: wp.array2d(dtype=float), y: wp.array2d(dtype=float), z: wp.array2d(dtype=float),
                  tau: wp.array2d(dtype=float), Pu: wp.array2d(dtype=float), Ps: wp.array2d(dtype=float)):
    """Decode the parents (used once, for the initial population): parent i of b into column b*I + i."""
    r = wp.tid()
    b = r // I
    decode_row(pool, b * 2 * I + alive[b, r - b * I], r, b, table, tau_max, x, y, z, tau, Pu, Ps)


@wp.kernel
def plan_kernel(seeds: wp.array(dtype=wp.int32), gen: wp.array(dtype=wp.int32), I: int, n_mut: int,
                starts: wp.array(dtype=wp.int32), lengths: wp.array(dtype=wp.int32),
                # outputs
                perm: wp.array2d(dtype=wp.int32), mut_of: wp.array(dtype=wp.int32),
                mut_pos: wp.array2d(dtype=wp.int32), mut_val: wp.array2d(dtype=float)):
    """Population b's mutation plan: ``n_mut`` distinct offspring by a partial Fisher-Yates shuffle,
    and for each one gene position per evolved block with its new U(0,1) value."""
    b = wp.tid()
    h = I // 2
    state = wp.rand_init(seeds[b], gen[0] * (h + 1) + h)
    for j in range(I):
        perm[b, j] = j
        mut_of[b * I + j] = -1
    for j in range(n_mut):
        k = j + wp.min(int(wp.randf(state) * float(I - j)), I - j - 1)
        o = perm[b, k]
        perm[b, k] = perm[b, j]
        perm[b, j] = o
        mut_of[b * I + o] = b * n_mut + j
        for blk in range(starts.shape[0]):
            L = lengths[blk]
            mut_pos[b * n_mut + j, blk] = starts[blk] + wp.min(int(wp.randf(state) * float(L)), L - 1)
            mut_val[b * n_mut + j, blk] = wp.randf(state)


@wp.kernel
def variation_kernel(seeds: wp.array(dtype=wp.int32), gen: wp.array(dtype=wp.int32), I: int,
                     alive: wp.array2d(dtype=wp.int32), free: wp.array2d(dtype=wp.int32),
                     mut_of: wp.array(dtype=wp.int32), mut_pos: wp.array2d(dtype=wp.int32),
                     mut_val: wp.array2d(dtype=float), table: wp.array2d(dtype=float), tau_max: float,
                     # outputs
                     pool: wp.array2d(dtype=float), x: wp.array2d(dtype=float), y: wp.array2d(dtype=float),
                     z: wp.array2d(dtype=float), tau: wp.array2d(dtype=float), Pu: wp.array2d(dtype=float),
                     Ps: wp.array2d(dtype=float)):
    """Pair k of population b: distinct uniform parents f, m and one u; arithmetic crossover
    ``c1 = u f + (1-u) m``, ``c2 = (1-u) f + u m`` into two free pool rows; the plan's mutations;
    both children decoded into batch columns b*I + 2k, b*I + 2k + 1."""
    tid = wp.tid()
    h = I // 2
    b = tid // h
    k = tid - b * h
    state = wp.rand_init(seeds[b], gen[0] * (h + 1) + k)
    f = wp.min(int(wp.randf(state) * float(I)), I - 1)
    m = (f + 1 + wp.min(int(wp.randf(state) * float(I - 1)), I - 2)) % I
    u = wp.randf(state)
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
        row = r1
        if c == 1:
            row = r2
        col = b * I + 2 * k + c
        j = mut_of[col]
        if j >= 0:
            for blk in range(mut_pos.shape[1]):
                pool[row, mut_pos[j, blk]] = mut_val[j, blk]
        decode_row(pool, row, col, b, table, tau_max, x, y, z, tau, Pu, Ps)


@wp.func
def candidate_fitness(pool_fit: wp.array(dtype=float), alive: wp.array2d(dtype=wp.int32),
                      kid_fit: wp.array(dtype=float), b: int, I: int, c: int) -> float:
    """Fitness of candidate c of population b: parents are 0..I-1, offspring I..2I-1."""
    if c < I:
        return pool_fit[b * 2 * I + alive[b, c]]
    return kid_fit[b * I + c - I]


@wp.kernel
def rank_order_kernel(pool_fit: wp.array(dtype=float), alive: wp.array2d(dtype=wp.int32),
                      kid_fit: wp.array(dtype=float), I: int,
                      # outputs
                      order: wp.array2d(dtype=wp.int32), order_fit: wp.array2d(dtype=float)):
    """Candidate e of population b finds its rank (better fitness first, ties by index) in O(2I): GPU sort."""
    tid = wp.tid()
    b = tid // (2 * I)
    e = tid - b * 2 * I
    key = candidate_fitness(pool_fit, alive, kid_fit, b, I, e)
    rank = int(0)  # noqa: UP018, RUF046 (Warp: a variable changed in a loop is declared with its type)
    for c in range(2 * I):
        other = candidate_fitness(pool_fit, alive, kid_fit, b, I, c)
        if other > key or (other == key and c < e):
            rank += 1
    order[b, rank] = e
    order_fit[b, rank] = key


@wp.func
def insertion_sort(keys: wp.array2d(dtype=float), idx: wp.array2d(dtype=wp.int32), b: int, n: int):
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


@wp.kernel
def merge_order_kernel(pool_fit: wp.array(dtype=float), alive: wp.array2d(dtype=wp.int32),
                       kid_fit: wp.array(dtype=float), I: int,
                       pk: wp.array2d(dtype=float), pi: wp.array2d(dtype=wp.int32),
                       kk: wp.array2d(dtype=float), ki: wp.array2d(dtype=wp.int32),
                       # outputs
                       order: wp.array2d(dtype=wp.int32), order_fit: wp.array2d(dtype=float)):
    """Population b: insertion-sort parents (already sorted after a generation) and offspring, then
    merge them stably (parents first on ties) -- the same order as :func:`rank_order_kernel`, CPU sort."""
    b = wp.tid()
    for i in range(I):
        pk[b, i] = candidate_fitness(pool_fit, alive, kid_fit, b, I, i)
        pi[b, i] = i
        kk[b, i] = kid_fit[b * I + i]
        ki[b, i] = I + i
    insertion_sort(pk, pi, b, I)
    insertion_sort(kk, ki, b, I)
    a = int(0)  # noqa: UP018, RUF046 (Warp: declared with its type, it changes in a loop)
    c = int(0)  # noqa: UP018, RUF046
    for pos in range(2 * I):
        if c >= I or (a < I and pk[b, a] >= kk[b, c]):
            order[b, pos] = pi[b, a]
            order_fit[b, pos] = pk[b, a]
            a += 1
        else:
            order[b, pos] = ki[b, c]
            order_fit[b, pos] = kk[b, c]
            c += 1


@wp.func
def candidate_row(alive: wp.array2d(dtype=wp.int32), free: wp.array2d(dtype=wp.int32), b: int, I: int,
                  c: int) -> int:
    """Pool row (within population b) of candidate c: a parent's row or the free row its child went to."""
    if c < I:
        return alive[b, c]
    return free[b, c - I]


@wp.kernel
def survivor_kernel(alive: wp.array2d(dtype=wp.int32), free: wp.array2d(dtype=wp.int32),
                    order: wp.array2d(dtype=wp.int32), order_fit: wp.array2d(dtype=float),
                    keep: wp.array(dtype=wp.int32), cull: wp.array(dtype=wp.int32),
                    active: wp.array(dtype=wp.int32), I: int,
                    # outputs
                    new_alive: wp.array2d(dtype=wp.int32), new_free: wp.array2d(dtype=wp.int32),
                    pool_fit: wp.array(dtype=float)):
    """Slot s of population b: the candidate at sorted rank ``keep[s]`` survives (its pool row becomes
    parent s, best first), the one at rank ``cull[s]`` dies (its row takes a child next time). No gene moves."""
    tid = wp.tid()
    b = tid // I
    s = tid - b * I
    if active[b] == 0:
        new_alive[b, s] = alive[b, s]
        new_free[b, s] = free[b, s]
        return
    row = candidate_row(alive, free, b, I, order[b, keep[s]])
    new_alive[b, s] = row
    pool_fit[b * 2 * I + row] = order_fit[b, keep[s]]
    new_free[b, s] = candidate_row(alive, free, b, I, order[b, cull[s]])


@wp.kernel
def parent_fitness_kernel(fitness: wp.array(dtype=float), alive: wp.array2d(dtype=wp.int32), I: int,
                          # outputs
                          pool_fit: wp.array(dtype=float)):
    """The first evaluation's fitness (batch column b*I + i) into parent i's pool row."""
    r = wp.tid()
    b = r // I
    pool_fit[b * 2 * I + alive[b, r - b * I]] = fitness[r]


@wp.kernel
def tick_kernel(gen: wp.array(dtype=wp.int32)):
    """Advance the device generation counter (fresh random offsets for the next generation)."""
    gen[0] = gen[0] + 1


# ---------------------------------------------------------------------- host side
class WarpEngine:
    """Device-resident GA state; :meth:`run` only launches (or replays captured graphs)."""

    name = "warp"

    def __init__(self, batch: GABatch, config: GAConfig, device: str = "cpu", sort: str | None = None) -> None:
        """Allocate, compile and capture; ``sort`` is "merge" or "rank" (default: merge on CPU, rank on GPU)."""
        self.be = WarpBackend(device)
        self.device, self.batch, self.config = device, batch, config
        self.I, self.G, B = config.population, batch.layout.size, batch.B
        self.host = NumpyEngine(batch, config)            # draws the feasible initial population
        dev = self.be.device
        self.fit_batch = self.be.new_batch(device_params(batch),
                                           np.repeat(batch.param_row, self.I), batch.N)
        blocks = batch.bounds.evolved_blocks()
        starts, lengths = batch.layout.starts_lengths()
        keep = [i for i, name in enumerate(BLOCKS) if name in blocks]
        self.starts = wp.array(starts[keep].astype(np.int32), dtype=wp.int32, device=dev)
        self.lengths = wp.array(lengths[keep].astype(np.int32), dtype=wp.int32, device=dev)
        self.table = wp.array(decode_table(batch), dtype=float, device=dev)
        self.seeds = wp.array(population_seeds(batch), dtype=wp.int32, device=dev)
        self.active = wp.ones(B, dtype=wp.int32, device=dev)
        self.gen = wp.zeros(1, dtype=wp.int32, device=dev)
        I = self.I
        self.pool = wp.zeros((B * 2 * I, self.G), dtype=float, device=dev)
        self.pool_fit = wp.zeros(B * 2 * I, dtype=float, device=dev)
        first = np.tile(np.arange(I, dtype=np.int32), (B, 1))
        self.alive = [wp.array(first, dtype=wp.int32, device=dev), wp.zeros((B, I), dtype=wp.int32, device=dev)]
        self.free = [wp.array(first + I, dtype=wp.int32, device=dev), wp.zeros((B, I), dtype=wp.int32, device=dev)]
        kept = survivor_ranks(I, config.selection).astype(np.int32)
        self.keep = wp.array(kept, dtype=wp.int32, device=dev)
        self.cull = wp.array(np.setdiff1d(np.arange(2 * I), kept).astype(np.int32), dtype=wp.int32, device=dev)
        n_mut, nb = max(config.mutants, 1), len(keep)
        self.perm = wp.zeros((B, self.I), dtype=wp.int32, device=dev)
        self.mut_of = wp.zeros(B * self.I, dtype=wp.int32, device=dev)
        self.mut_pos = wp.zeros((B * n_mut, nb), dtype=wp.int32, device=dev)
        self.mut_val = wp.zeros((B * n_mut, nb), dtype=float, device=dev)
        self.order = wp.zeros((B, 2 * self.I), dtype=wp.int32, device=dev)
        self.order_fit = wp.zeros((B, 2 * self.I), dtype=float, device=dev)
        self.merge = (sort or ("merge" if self.be.device == "cpu" else "rank")) == "merge"
        self.scratch = [wp.zeros((B, self.I), dtype=t, device=dev) for t in (float, wp.int32, float, wp.int32)]
        self.cur = 0
        self.graphs: list | None = None
        self.init_draws = self.host.init_draws
        self.launch_generation(0)                     # compiles every kernel (setup time), on zero genes
        self.gen.zero_()
        self.capture()

    # ------------------------------------------------------------------ phases
    def initialise(self) -> None:
        """Draw the feasible initial population on the host (numpy engine), copy it in, evaluate it here."""
        self.host.initialise()
        B, I, G, dev = self.batch.B, self.I, self.G, self.be.device
        pool = np.zeros((B, 2 * I, G), dtype=np.float32)
        pool[:, :I] = self.host.genes
        self.pool.assign(pool.reshape(-1, G))
        first = np.tile(np.arange(I, dtype=np.int32), (B, 1))
        self.alive[0].assign(first)
        self.free[0].assign(first + I)
        self.cur = 0
        f = self.fit_batch.fields
        wp.launch(decode_kernel, dim=B * I, inputs=[self.pool, self.alive[0], self.table, I,
                                                    float(self.config.tau_max)],
                  outputs=[f["x"], f["y"], f["z"], f["tau"], f["Pu"], f["Ps"]], device=dev)
        self.be.run_fitness(self.fit_batch)
        wp.launch(parent_fitness_kernel, dim=B * I, inputs=[self.fit_batch.fitness, self.alive[0], I],
                  outputs=[self.pool_fit], device=dev)

    def launch_generation(self, src: int) -> None:
        """The kernel sequence of one generation, index buffers ``src`` -> ``1 - src``."""
        B, I, dev, cfg = self.batch.B, self.I, self.be.device, self.config
        f = self.fit_batch.fields
        alive, free = self.alive[src], self.free[src]
        wp.launch(plan_kernel, dim=B, inputs=[self.seeds, self.gen, I, cfg.mutants, self.starts, self.lengths],
                  outputs=[self.perm, self.mut_of, self.mut_pos, self.mut_val], device=dev)
        wp.launch(variation_kernel, dim=B * I // 2,
                  inputs=[self.seeds, self.gen, I, alive, free, self.mut_of, self.mut_pos, self.mut_val,
                          self.table, float(cfg.tau_max)],
                  outputs=[self.pool, f["x"], f["y"], f["z"], f["tau"], f["Pu"], f["Ps"]], device=dev)
        self.be.run_fitness(self.fit_batch)
        if self.merge:
            wp.launch(merge_order_kernel, dim=B, inputs=[self.pool_fit, alive, self.fit_batch.fitness, I,
                                                         *self.scratch], outputs=[self.order, self.order_fit],
                      device=dev)
        else:
            wp.launch(rank_order_kernel, dim=B * 2 * I, inputs=[self.pool_fit, alive, self.fit_batch.fitness, I],
                      outputs=[self.order, self.order_fit], device=dev)
        wp.launch(survivor_kernel, dim=B * I,
                  inputs=[alive, free, self.order, self.order_fit, self.keep, self.cull, self.active, I],
                  outputs=[self.alive[1 - src], self.free[1 - src], self.pool_fit], device=dev)
        wp.launch(tick_kernel, dim=1, inputs=[self.gen], device=dev)

    def capture(self) -> None:
        """Capture the two generation graphs (A -> B, B -> A); stays uncaptured if Warp refuses."""
        try:
            graphs = []
            for src in (0, 1):
                with wp.ScopedCapture(device=self.be.device) as cap:
                    self.launch_generation(src)
                graphs.append(cap.graph)
            self.graphs = graphs
        except RuntimeError:
            self.graphs = None

    def step(self) -> None:
        """One generation (a graph replay when captured)."""
        if self.graphs is not None:
            wp.capture_launch(self.graphs[self.cur])
        else:
            self.launch_generation(self.cur)
        self.cur = 1 - self.cur

    def run(self, generations: int) -> None:
        """``generations`` generations, launches only (no host copy, no synchronisation)."""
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
        B, I = self.batch.B, self.I
        rows = self.alive[self.cur].numpy() + (2 * I * np.arange(B))[:, None]
        return self.pool_fit.numpy()[rows].astype(np.float64)

    def freeze(self, pops: range | np.ndarray) -> None:
        """Stop evolving populations ``pops``: their parents stay as they are."""
        flags = self.active.numpy()
        flags[np.asarray(pops)] = 0
        self.active.assign(flags)

    def population(self) -> tuple[np.ndarray, np.ndarray]:
        """The final populations on the host: genes ``(B, I, G)`` float64 and float32 fitness ``(B, I)``."""
        B, I = self.batch.B, self.I
        rows = self.alive[self.cur].numpy() + (2 * I * np.arange(B))[:, None]
        genes = self.pool.numpy()[rows].astype(np.float64)
        return np.clip(genes, 0.0, 1.0), self.population_fitness()
