"""The Taichi GA engine: every generation is a few kernel calls on one device, no host copy.

It mirrors :mod:`ga.warp_engine` kernel for kernel (same random streams and arithmetic, float32). The
paper's operators take three calls: :func:`variation_kernel` (mutation plan, crossover, mutation,
decoding), the backend's ``fitness_kernel`` and the selection kernel (stable sort, survivor/cull update).
sep-CMA-ES (:mod:`ga.operators_cma`) takes five: :func:`cma_sample_kernel`, the fitness kernel,
:func:`cma_rank_kernel` (ranking keys and the samples' order), the selection kernel (elitist: the I best
of parents and samples) and :func:`cma_update_kernel`. Taichi runs a kernel's top-level loops one after
the other, each in parallel, so one kernel holds the phases that need a barrier between them; the calls
of a generation are recorded once as a ``ti.graph``. Random numbers are the PCG hash of ``wp.rand_init`` /
``wp.randf`` (Jarzynski and Olano 2020) keyed by a per-population seed and the generation: ``ti.random``'s
per-thread states depend on the CPU thread schedule and its seed on ``ti.init`` (owned by the backend).
"""

# no `from __future__ import annotations`: Taichi reads the annotations of ti.func/ti.kernel as objects

import math

import taichi as ti

from skycache.evaluation import GA_HARD
from skycache.ga import device_data as dd
from skycache.ga import operators_cma as cma
from skycache.ga.device_engine import DeviceEngine
from skycache.kernels.layout import FITNESS_INPUTS, OUTPUT_FIELDS
from skycache.kernels.taichi_backend import TaichiBackend, fitness_kernel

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
def decode_row(
    genes: ti.template(),
    g: ti.i32,
    r: ti.i32,
    b: ti.i32,
    table: ti.template(),
    tau_max: ti.f32,
    x: ti.template(),
    y: ti.template(),
    z: ti.template(),
    tau: ti.template(),
    Pu: ti.template(),
    Ps: ti.template(),
):
    """Genes of row g (population b) into column r of the slot-major batch (:func:`ga.encoding.decode`)."""
    N = tau.shape[0]
    w = N - 1
    x[0, r] = table[b, dd.T_QI]
    y[0, r] = table[b, dd.T_QI + 1]
    z[0, r] = table[b, dd.T_QI + 2]
    x[N, r] = table[b, dd.T_QF]
    y[N, r] = table[b, dd.T_QF + 1]
    z[N, r] = table[b, dd.T_QF + 2]
    for n in range(w):
        x[n + 1, r] = table[b, dd.T_LO] + genes[g, n] * table[b, dd.T_SPAN]
        y[n + 1, r] = table[b, dd.T_LO + 1] + genes[g, w + n] * table[b, dd.T_SPAN + 1]
        z[n + 1, r] = table[b, dd.T_LO + 2] + genes[g, 2 * w + n] * table[b, dd.T_SPAN + 2]
    fixed = table[b, dd.T_FIXED] > 0.5
    for n in range(N):
        tau[n, r] = genes[g, 3 * w + n] * tau_max
        if fixed:
            Pu[n, r] = table[b, dd.T_PUFIX]
            Ps[n, r] = table[b, dd.T_PSFIX]
        else:
            pu = genes[g, 3 * w + N + n] * table[b, dd.T_PUMAX]
            Pu[n, r] = pu
            Ps[n, r] = genes[g, 3 * w + 2 * N + n] * ti.min(table[b, dd.T_PSMAX], table[b, dd.T_PMAX] - pu)


@ti.kernel
def variation_kernel(
    seeds: i32_1d,
    gen: ti.i32,
    n_mut: ti.i32,
    alive: i32_2d,
    free: i32_2d,
    starts: i32_1d,
    lengths: i32_1d,
    table: f32_2d,
    tau_max: ti.f32,
    perm: i32_2d,
    mut_of: i32_1d,
    mut_pos: i32_2d,
    mut_val: f32_2d,
    pool: f32_2d,
    x: f32_2d,
    y: f32_2d,
    z: f32_2d,
    tau: f32_2d,
    Pu: f32_2d,
    Ps: f32_2d,
):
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
def candidate_fitness(
    pool_fit: ti.template(), alive: ti.template(), kid_fit: ti.template(), b: ti.i32, I: ti.i32, c: ti.i32
) -> ti.f32:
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
    def selection_kernel(
        pool_fit: f32_1d,
        alive: i32_2d,
        free: i32_2d,
        kid_fit: f32_1d,
        keep: i32_1d,
        cull: i32_1d,
        active: i32_1d,
        pk: f32_2d,
        pi: i32_2d,
        kk: f32_2d,
        ki: i32_2d,
        order: i32_2d,
        order_fit: f32_2d,
        new_alive: i32_2d,
        new_free: i32_2d,
    ):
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


# ---------------------------------------------------------------------- sep-CMA-ES (ga.operators_cma)
@ti.func
def standard_normal(s: ti.u32, g: ti.i32) -> ti.f32:
    """The N(0, 1) number of gene g of a sample's stream ``s`` (:func:`ga.warp_engine.standard_normal`)."""
    t = rand_pcg(rand_init(ti.cast(s, ti.i32), g))
    u1 = unit(t)
    t = rand_pcg(t)
    u2 = unit(t)
    return ti.sqrt(-2.0 * ti.log(1.0 - u1)) * ti.cos(2.0 * math.pi * u2)


@ti.kernel
def cma_sample_kernel(
    seeds: i32_1d,
    gen: ti.i32,
    free: i32_2d,
    mask: i32_1d,
    mean: f32_2d,
    C: f32_2d,
    sigma: f32_1d,
    table: f32_2d,
    tau_max: ti.f32,
    pool: f32_2d,
    x: f32_2d,
    y: f32_2d,
    z: f32_2d,
    tau: f32_2d,
    Pu: f32_2d,
    Ps: f32_2d,
):
    """The I samples of every population into their free pool rows, decoded (:func:`ga.warp_engine.cma_sample_kernel`)."""
    I = free.shape[1]
    for tid in range(seeds.shape[0] * I):
        b = tid // I
        i = tid - b * I
        s = rand_init(seeds[b], gen * I + i)
        row = b * 2 * I + free[b, i]
        for g in range(pool.shape[1]):
            v = mean[b, g]
            if mask[g] != 0:
                v = ti.min(ti.max(v + sigma[b] * ti.sqrt(C[b, g]) * standard_normal(s, g), 0.0), 1.0)
            pool[row, g] = v
        decode_row(pool, row, tid, b, table, tau_max, x, y, z, tau, Pu, Ps)


@ti.kernel
def cma_rank_kernel(fitness: f32_1d, margins: f32_2d, n_hard: ti.i32, kid_key: f32_1d, kid_order: i32_2d):
    """Deb's ranking key of every sample, then each sample's rank among its population's I
    (:func:`ga.warp_engine.key_kernel`, :func:`ga.warp_engine.kid_rank_kernel`)."""
    I = kid_order.shape[1]
    for r in range(fitness.shape[0]):
        f = fitness[r]
        v = 0.0
        for k in range(n_hard):
            v += ti.max(0.0, -margins[k, r])
        kid_key[r] = f if f > 0.0 else -v
    for tid in range(fitness.shape[0]):
        b = tid // I
        e = tid - b * I
        key = kid_key[tid]
        rank = 0
        for c in range(I):
            other = kid_key[b * I + c]
            if other > key or (other == key and c < e):
                rank += 1
        kid_order[b, rank] = e


@ti.kernel
def cma_update_kernel(
    active: i32_1d,
    gen: ti.i32,
    pool: f32_2d,
    free: i32_2d,
    kid_order: i32_2d,
    weights: f32_1d,
    par: f32_1d,
    mean: f32_2d,
    C: f32_2d,
    sigma: f32_1d,
    ps: f32_2d,
    pc: f32_2d,
    yw: f32_2d,
    wy2: f32_2d,
    hs: f32_1d,
):
    """The sep-CMA-ES update of every active population: mean and p_sigma per gene, then sigma and h_sigma,
    then p_c and C per gene (:func:`ga.warp_engine.cma_mean_kernel`, ``cma_sigma_kernel``, ``cma_cov_kernel``)."""
    B = mean.shape[0]
    G = mean.shape[1]
    I = free.shape[1]
    cs = par[cma.K_CS]
    cc = par[cma.K_CC]
    c1 = par[cma.K_C1]
    cmu = par[cma.K_CMU]
    mueff = par[cma.K_MUEFF]
    chin = par[cma.K_CHIN]
    for tid in range(B * G):
        b = tid // G
        g = tid - b * G
        if active[b] != 0:
            m = mean[b, g]
            sg = sigma[b]
            acc = 0.0
            acc2 = 0.0
            for j in range(weights.shape[0]):
                yj = (pool[b * 2 * I + free[b, kid_order[b, j]], g] - m) / sg
                acc += weights[j] * yj
                acc2 += weights[j] * yj * yj
            yw[b, g] = acc
            wy2[b, g] = acc2
            ps[b, g] = (1.0 - cs) * ps[b, g] + ti.sqrt(cs * (2.0 - cs) * mueff) * acc / ti.sqrt(C[b, g])
            mean[b, g] = m + sg * acc
    for b in range(B):
        if active[b] != 0:
            n2 = 0.0
            for g in range(G):
                n2 += ps[b, g] * ps[b, g]
            norm = ti.sqrt(n2)
            h = 0.0
            if (
                norm / ti.sqrt(1.0 - ti.pow(1.0 - cs, 2.0 * ti.cast(gen + 1, ti.f32)))
                < par[cma.K_HS_LIMIT] * chin
            ):
                h = 1.0
            hs[b] = h
            sigma[b] = ti.max(sigma[b] * ti.exp(cs / par[cma.K_DS] * (norm / chin - 1.0)), cma.STATE_MIN)
    for tid in range(B * G):
        b = tid // G
        g = tid - b * G
        if active[b] != 0:
            h = hs[b]
            p = (1.0 - cc) * pc[b, g] + h * ti.sqrt(cc * (2.0 - cc) * mueff) * yw[b, g]
            pc[b, g] = p
            c = C[b, g]
            C[b, g] = ti.max(
                (1.0 - c1 - cmu) * c + c1 * (p * p + (1.0 - h) * cc * (2.0 - cc) * c) + cmu * wy2[b, g],
                cma.STATE_MIN,
            )


# ---------------------------------------------------------------------- host side
class TaichiEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` on Taichi: the generation number is a scalar argument."""

    name = "taichi"
    backend_class = TaichiBackend
    operator_sets = ("paper", "sep-cma")

    def compile(self) -> None:
        """Compile every kernel (on the zero genes), then build and compile the compute graph."""
        self.gen, self.graph = 0, None
        self.generation(0)
        self.build_graph()
        if self.graph is not None:
            self.generation(0)
        self.be.synchronize()
        self.gen = 0

    def generation_args(self, src: int) -> dict:
        """Every argument of one generation's kernels by name, index buffers ``src`` -> ``1 - src``."""
        f = self.fit_batch.fields
        args = {name: f[name] for name in (*FITNESS_INPUTS, *OUTPUT_FIELDS)}
        args.update(
            seeds=self.seeds,
            starts=self.starts,
            lengths=self.lengths,
            table=self.table,
            perm=self.perm,
            mut_of=self.mut_of,
            mut_pos=self.mut_pos,
            mut_val=self.mut_val,
            pool=self.pool,
            pool_fit=self.pool_fit,
            keep=self.keep,
            cull=self.cull,
            active=self.active,
            order=self.order,
            order_fit=self.order_fit,
            alive=self.alive[src],
            free=self.free[src],
            new_alive=self.alive[1 - src],
            new_free=self.free[1 - src],
            gen=self.gen,
        )
        args.update(zip(("pk", "pi", "kk", "ki"), self.scratch))
        args.update(n_mut=self.config.mutants, tau_max=float(self.config.tau_max))
        if self.config.operators == "sep-cma":
            args.update(
                {
                    name: getattr(self, name)
                    for name in (
                        "mask",
                        "mean",
                        "C",
                        "sigma",
                        "ps",
                        "pc",
                        "yw",
                        "wy2",
                        "hs",
                        "weights",
                        "kid_key",
                        "kid_order",
                    )
                }
            )
            args.update(par=self.cma_table, n_hard=len(GA_HARD))
        return args

    def generation(self, src: int) -> None:
        """The three kernel calls of one generation (one compute-graph run when the graph was built)."""
        args = self.generation_args(src)
        if self.graph is not None:
            self.graph.run(args)
        else:
            for kernel, names in self.sequence():
                kernel(*(args[n] for n in names))
        self.gen += 1

    def sequence(self) -> list:
        """(kernel, argument names) of one generation, in launch order: the operator set's variation, the
        backend's fitness, (sep-CMA-ES: the samples' keys and ranks), selection, (sep-CMA-ES: the update)."""
        rows = ("pool", "x", "y", "z", "tau", "Pu", "Ps")
        fitness = (fitness_kernel, (*FITNESS_INPUTS, *OUTPUT_FIELDS))

        def selection(kid_fit: str) -> tuple:
            return (
                SELECTION_KERNELS[self.merge],
                (
                    "pool_fit",
                    "alive",
                    "free",
                    kid_fit,
                    "keep",
                    "cull",
                    "active",
                    "pk",
                    "pi",
                    "kk",
                    "ki",
                    "order",
                    "order_fit",
                    "new_alive",
                    "new_free",
                ),
            )

        if self.config.operators == "paper":
            return [
                (
                    variation_kernel,
                    (
                        "seeds",
                        "gen",
                        "n_mut",
                        "alive",
                        "free",
                        "starts",
                        "lengths",
                        "table",
                        "tau_max",
                        "perm",
                        "mut_of",
                        "mut_pos",
                        "mut_val",
                        *rows,
                    ),
                ),
                fitness,
                selection("fitness"),
            ]
        return [
            (
                cma_sample_kernel,
                ("seeds", "gen", "free", "mask", "mean", "C", "sigma", "table", "tau_max", *rows),
            ),
            fitness,
            (cma_rank_kernel, ("fitness", "margins", "n_hard", "kid_key", "kid_order")),
            selection("kid_key"),
            (
                cma_update_kernel,
                (
                    "active",
                    "gen",
                    "pool",
                    "free",
                    "kid_order",
                    "weights",
                    "par",
                    "mean",
                    "C",
                    "sigma",
                    "ps",
                    "pc",
                    "yw",
                    "wy2",
                    "hs",
                ),
            ),
        ]

    def build_graph(self) -> None:
        """Record the generation as a Taichi compute graph (one call from Python per generation);
        stays ``None`` (plain kernel calls) where this Taichi cannot build one."""
        scalars = {"gen": ti.i32, "n_mut": ti.i32, "n_hard": ti.i32, "tau_max": ti.f32}
        symbols = {
            name: ti.graph.Arg(ti.graph.ArgKind.SCALAR, name, scalars[name])
            if name in scalars
            else ti.graph.Arg(ti.graph.ArgKind.NDARRAY, name, dtype=value.dtype, ndim=len(value.shape))
            for name, value in self.generation_args(0).items()
        }
        try:
            builder = ti.graph.GraphBuilder()
            for kernel, names in self.sequence():
                builder.dispatch(kernel, *(symbols[n] for n in names))
            self.graph = builder.compile()
        except (RuntimeError, TypeError, ValueError, ti.TaichiCompilationError):
            self.graph = None
