"""The Taichi GA engine: K generations of every population in one kernel call, a block per population.

It mirrors :mod:`ga.warp_engine` function for function (same phases, draws and arithmetic, float32; on a
GPU the crossover runs lanes over the genes of :data:`UNROLL` pairs at a time and the plan permutes the
population's scratch row instead of a local vector). The kernel's parallel loop runs ``block_dim`` lanes
per population: on a GPU one CUDA block (``ti.loop_config(block_dim=...)``, a barrier
``ti.simt.block.sync()`` between phases), on the CPU one lane that walks the phases serially, in a span of
:data:`CPU_TASK` iterations (the others idle), so that Taichi's thread pool runs the populations on every
core. A population's working state (parent rows, candidate fitness, the sorted order,
the per-slot terms of the GPU fitness pass) lives in its own rows of global scratch arrays, which a
block's threads share through the L1 cache. Decoding a pool row and walking it to its margins is
:mod:`ga.device_decode`, the source both engines build (:data:`gd`).
"""

# no `from __future__ import annotations`: Taichi reads the annotations of ti.func/ti.kernel as objects

import functools

import taichi as ti

from skycache.ga import operators_cma as cma
from skycache.ga import operators_random as opr
from skycache.ga.device_engine import KEY_TERMS, DeviceEngine
from skycache.kernels import dsl
from skycache.kernels.taichi_backend import NAMESPACE, TaichiBackend, dm

f32_1d = ti.types.ndarray(dtype=ti.f32, ndim=1)
f32_2d = ti.types.ndarray(dtype=ti.f32, ndim=2)
f32_3d = ti.types.ndarray(dtype=ti.f32, ndim=3)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2d = ti.types.ndarray(dtype=ti.i32, ndim=2)
vec2 = ti.math.vec2
TURN_LOW = 2 ** (24 - opr.TURN_BITS) - 1
"""Mask of the bits of ``u * 2^24`` below the turn table's (:func:`turn_cos_sin`)."""
TURN_STEP = opr.TWO_PI / 2**24
"""The angle of one unit of ``u * 2^24``."""
key_vec = dm.vec7
"""The :data:`KEY_TERMS` terms of a slot in the GPU row pass (:func:`kernels.device_model.slot_terms`)."""
tmpl = ti.template()
"""Annotation of a ``ti.func`` argument bound at compile time: a device array, a Python constant or flag."""
gd = dsl.build(NAMESPACE, "skycache.ga.device_decode")
"""A pool row decoded on the device (:mod:`ga.device_decode` as ``@ti.func`` s): ``gd.Population``,
``gd.population``, ``gd.serial_margins`` (the CPU path), ``gd.decoded_terms`` (the GPU path)."""


# ---------------------------------------------------------------------- random numbers (wp.rand_init / wp.randf)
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


Pair = ti.types.struct(rf=ti.i32, rm=ti.i32, u=ti.f32)
"""A parent pair: the pool rows of father and mother and the crossover weight u."""
UNROLL = 4
"""Pairs whose parent genes a lane loads before it stores any child gene (GPU path)."""
CPU_TASK = 512
"""Iterations of a Taichi CPU range-for that one thread takes at a time: its code generator sets the block of a
loop with a run-time bound to max(512, ...) whatever ``ti.loop_config`` says (Taichi 1.7.4; measured: a loop
of 2 populations ran on one thread), so the CPU kernels give each population a span of 512 iterations."""


@ti.func
def buffered_margins(slots: tmpl, b: ti.i32, off: ti.i32, N: ti.i32, c: gd.Population) -> dm.Margins:
    """The margins of the row whose :func:`ga.device_decode.decoded_terms` start at ``slots[b, off]`` (sums in slot order)."""
    a = dm.sums_start(c.m, c.qI)
    for n in range(N):
        v = key_vec(
            slots[b, off + n, 0],
            slots[b, off + n, 1],
            slots[b, off + n, 2],
            slots[b, off + n, 3],
            slots[b, off + n, 4],
            slots[b, off + n, 5],
            slots[b, off + n, 6],
        )
        a = dm.sums_add(a, v)
    return dm.sums_margins(a, c.m, c.qI, c.qF)


@ti.func
def row_value(g: dm.Margins, m: dm.Model, deb: tmpl) -> ti.f32:
    """The GA fitness (MODEL.md section 6, :func:`kernels.device_model.ga_fitness`); with ``deb`` Deb's ranking
    key (:func:`ga.operators_feasibility.ranking_key`, sep-CMA-ES): minus the summed violation of the hard
    margins where the fitness is not positive."""
    fit = dm.ga_fitness(g, m)
    if ti.static(deb):  # noqa: SIM102 (a compile-time branch around a run-time one)
        if fit <= 0.0:
            fit = -dm.violation(g)
    return fit


@ti.func
def mutation_plan(
    seed: ti.i32,
    offset: ti.i32,
    b: ti.i32,
    I: ti.i32,
    n_mut: ti.i32,
    starts: tmpl,
    lengths: tmpl,
    perm: tmpl,
    mut_of: tmpl,
    mut_pos: tmpl,
    mut_val: tmpl,
):
    """Population b's mutation plan: ``n_mut`` distinct offspring by a partial Fisher-Yates shuffle and,
    for each, one gene position per evolved block with its new U(0,1) value (one thread)."""
    state = rand_init(seed, offset)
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


@ti.func
def pair_parents(seeds: tmpl, alive: tmpl, b: ti.i32, base: ti.i32, offset: ti.i32, I: ti.i32) -> Pair:
    """The pool rows of a pair's two distinct uniform parents and its crossover weight, from the stream
    ``(seeds[b], offset)`` (:func:`ga.warp_engine.paper_kernel`'s pair draws)."""
    state = rand_pcg(rand_init(seeds[b], offset))
    f = below(unit(state), I)
    state = rand_pcg(state)
    m = (f + 1 + below(unit(state), I - 1)) % I
    state = rand_pcg(state)
    return Pair(rf=base + alive[b, f], rm=base + alive[b, m], u=unit(state))


@ti.func
def mutated(value: ti.f32, j: ti.i32, blk: ti.i32, g: ti.i32, mut_pos: tmpl, mut_val: tmpl) -> ti.f32:
    """Gene g (of evolved block blk) of an offspring with plan entry j (-1: not a mutant) after mutation."""
    out = value
    if j >= 0:  # noqa: SIM102 (Taichi's `and` evaluates both sides: mut_pos[-1] must not be read)
        if mut_pos[j, blk] == g:
            out = mut_val[j, blk]
    return out


@ti.func
def candidate_row(alive: tmpl, free: tmpl, b: ti.i32, c: ti.i32, I: ti.i32) -> ti.i32:
    """Pool row (within population b) of candidate c: parent c's row, or the row child c - I went to."""
    row = 0
    if c < I:
        row = alive[b, c]
    else:
        row = free[b, c - I]
    return row


@ti.func
def insertion_sort(keys: tmpl, idx: tmpl, b: ti.i32, n: ti.i32):
    """Stable in-place sort of ``keys[b, :n]`` (with ``idx``) by descending key (one lane)."""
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


@ti.func
def merge_order(
    fit: tmpl, order: tmpl, order_fit: tmpl, pk: tmpl, pi: tmpl, kk: tmpl, ki: tmpl, b: ti.i32, I: ti.i32
):
    """Stable descending order of the 2I candidates by one lane: insertion-sort parents (already sorted
    after a generation) and offspring, then merge them, parents first on ties (the rank sort's order)."""
    for i in range(I):
        pk[b, i] = fit[b, i]
        pi[b, i] = i
        kk[b, i] = fit[b, I + i]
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


# ---------------------------------------------------------------------- phases of both kernels
@ti.func
def barrier(serial: tmpl):
    """The block barrier between two phases of a population's lanes; none for one lane (the CPU path)."""
    if ti.static(not serial):
        ti.simt.block.sync()


@ti.func
def copy_lists(
    alive: tmpl, free: tmpl, new_alive: tmpl, new_free: tmpl, b: ti.i32, lane: ti.i32, lanes: tmpl, I: tmpl
):
    """Population b's index lists ``alive``/``free`` unchanged into ``new_alive``/``new_free`` (a frozen population)."""
    for r in range((I + lanes - 1) // lanes):
        s = r * lanes + lane
        if s < I:
            new_alive[b, s] = alive[b, s]
            new_free[b, s] = free[b, s]


@ti.func
def load_parents(
    alive: tmpl,
    free: tmpl,
    pool_fit: tmpl,
    s_alive: tmpl,
    s_free: tmpl,
    s_fit: tmpl,
    b: ti.i32,
    base: ti.i32,
    lane: ti.i32,
    lanes: tmpl,
    I: tmpl,
):
    """Population b's index lists and its parents' fitness into its working rows."""
    for r in range((I + lanes - 1) // lanes):
        s = r * lanes + lane
        if s < I:
            s_alive[b, s] = alive[b, s]
            s_free[b, s] = free[b, s]
            s_fit[b, s] = pool_fit[base + alive[b, s]]


@ti.func
def rate_offspring(
    pool: tmpl,
    s_free: tmpl,
    s_fit: tmpl,
    slots: tmpl,
    b: ti.i32,
    base: ti.i32,
    lane: ti.i32,
    lanes: tmpl,
    chunk: tmpl,
    N: tmpl,
    I: tmpl,
    c: gd.Population,
    key: tmpl,
):
    """The fitness (paper) or ranking key (``key``: sep-CMA-ES) of the I rows ``s_free`` into ``s_fit[b, I:]``:
    one lane row by row, or per chunk of rows lanes over (row, slot) into ``slots``, then lanes over rows."""
    if ti.static(lanes == 1):
        for i2 in range((I + 1) // 2):  # rows 2 i2 and 2 i2 + 1 (the last one twice when I is odd)
            ia = 2 * i2
            ib = ti.min(ia + 1, I - 1)
            g = gd.serial_margins(pool, base + s_free[b, ia], base + s_free[b, ib], N, c)
            s_fit[b, I + ia] = row_value(g.a, c.m, key)
            s_fit[b, I + ib] = row_value(g.b, c.m, key)
    else:
        for ch in range(-(-I // chunk)):
            c0 = ch * chunk
            for r in range((chunk * N + lanes - 1) // lanes):
                e = r * lanes + lane
                i_loc = e // N
                child = c0 + i_loc
                if e < chunk * N and child < I:
                    v = gd.decoded_terms(pool, base + s_free[b, child], e - i_loc * N, N, c)
                    for k in ti.static(range(KEY_TERMS)):
                        slots[b, e, k] = v[k]
            barrier(False)
            for r in range((chunk + lanes - 1) // lanes):
                t = r * lanes + lane
                child = c0 + t
                if t < chunk and child < I:
                    s_fit[b, I + child] = row_value(buffered_margins(slots, b, t * N, N, c), c.m, key)
            barrier(False)


@ti.func
def sort_candidates(
    s_fit: tmpl,
    order: tmpl,
    order_fit: tmpl,
    kid: tmpl,
    pk: tmpl,
    pi: tmpl,
    kk: tmpl,
    ki: tmpl,
    b: ti.i32,
    lane: ti.i32,
    lanes: tmpl,
    I: tmpl,
    merge: tmpl,
    samples: tmpl,
):
    """Stable descending order of the 2I candidates into ``order``/``order_fit``: :func:`merge_order` by one
    lane, or a lane per candidate counting the better ones; with ``samples`` (sep-CMA-ES) also the order of the
    I samples (candidates I..2I-1) into ``kid``."""
    if ti.static(merge):
        merge_order(s_fit, order, order_fit, pk, pi, kk, ki, b, I)
        if ti.static(samples):
            for j in range(I):
                kid[b, j] = ki[b, j] - I
    else:
        for r in range((2 * I + lanes - 1) // lanes):
            e = r * lanes + lane
            if e < 2 * I:
                key = s_fit[b, e]
                rank = 0
                krank = 0
                for cc in range(2 * I):
                    other = s_fit[b, cc]
                    if other > key or (other == key and cc < e):
                        rank += 1
                        if cc >= I:
                            krank += 1
                order[b, rank] = e
                order_fit[b, rank] = key
                if ti.static(samples):  # noqa: SIM102 (a compile-time branch around a run-time one)
                    if e >= I:
                        kid[b, krank] = e - I


@ti.func
def survivors(
    order: tmpl,
    order_fit: tmpl,
    keep: tmpl,
    cull: tmpl,
    s_alive: tmpl,
    s_free: tmpl,
    s_fit: tmpl,
    n_alive: tmpl,
    n_free: tmpl,
    n_fit: tmpl,
    b: ti.i32,
    lane: ti.i32,
    lanes: tmpl,
    I: tmpl,
):
    """Survivor selection: the candidates at the kept ranks become the parents (best first), those at the
    culled ranks give their rows to the next children (sep-CMA-ES keeps ranks 0..I-1: the elitist archive)."""
    for r in range((I + lanes - 1) // lanes):
        s = r * lanes + lane
        if s < I:
            kept = keep[s]
            n_alive[b, s] = candidate_row(s_alive, s_free, b, order[b, kept], I)
            n_free[b, s] = candidate_row(s_alive, s_free, b, order[b, cull[s]], I)
            n_fit[b, s] = order_fit[b, kept]
    barrier(lanes == 1)
    for r in range((I + lanes - 1) // lanes):
        s = r * lanes + lane
        if s < I:
            s_alive[b, s] = n_alive[b, s]
            s_free[b, s] = n_free[b, s]
            s_fit[b, s] = n_fit[b, s]
    barrier(lanes == 1)


@ti.func
def store_parents(
    s_alive: tmpl,
    s_free: tmpl,
    s_fit: tmpl,
    order_fit: tmpl,
    cull: tmpl,
    new_alive: tmpl,
    new_free: tmpl,
    pool_fit: tmpl,
    best: tmpl,
    b: ti.i32,
    base: ti.i32,
    lane: ti.i32,
    lanes: tmpl,
    I: tmpl,
    K: ti.i32,
):
    """After the K generations: the index lists into ``new_alive``/``new_free``, the fitness of every pool row of
    the last generation (parents, and the culled candidates when K > 0) into ``pool_fit``, the best into ``best[b]``."""
    for r in range((I + lanes - 1) // lanes):
        s = r * lanes + lane
        if s < I:
            new_alive[b, s] = s_alive[b, s]
            new_free[b, s] = s_free[b, s]
            pool_fit[base + s_alive[b, s]] = s_fit[b, s]
            if K > 0:
                pool_fit[base + s_free[b, s]] = order_fit[b, cull[s]]
    if lane == 0:
        best[b] = s_fit[b, 0]


@functools.cache
def paper_kernel(I: int, N: int, G: int, chunk: int, lanes: int, merge: bool):
    """The paper's generation kernel for I individuals, N slots, G genes and ``lanes`` threads per population
    (1: the CPU path, one lane walks each offspring's slots; else lanes over (row, slot) fill ``chunk`` rows
    of slot terms at a time and a block barrier separates the phases); ``merge`` (one lane) or rank sort."""
    h = I // 2
    serial = lanes == 1
    span = CPU_TASK if serial else lanes

    @ti.kernel
    def fused_generations(
        pool: f32_2d,
        pool_fit: f32_1d,
        alive: i32_2d,
        free: i32_2d,
        active: i32_1d,
        seeds: i32_1d,
        gen0: ti.i32,
        K: ti.i32,
        n_mut: ti.i32,
        starts: i32_1d,
        lengths: i32_1d,
        gene_block: i32_1d,
        keep: i32_1d,
        cull: i32_1d,
        table: f32_2d,
        tau_max: ti.f32,
        params: f32_2d,
        pop_param: i32_1d,
        perm: i32_2d,
        mut_of: i32_1d,
        mut_pos: i32_2d,
        mut_val: f32_2d,
        s_alive: i32_2d,
        s_free: i32_2d,
        s_fit: f32_2d,
        n_alive: i32_2d,
        n_free: i32_2d,
        n_fit: f32_2d,
        order: i32_2d,
        order_fit: f32_2d,
        slots: f32_3d,
        pk: f32_2d,
        pi: i32_2d,
        kk: f32_2d,
        ki: i32_2d,
        new_alive: i32_2d,
        new_free: i32_2d,
        best: f32_1d,
    ):
        """K generations of every population (generation counter from gen0), index lists alive/free -> new_*."""
        ti.loop_config(block_dim=lanes, block_dim_adaptive=False)
        for tid in range(active.shape[0] * span):
            b = tid // span
            lane = tid % span
            if lane >= lanes:
                pass  # an idle iteration of a population's CPU span
            elif active[b] == 0:
                copy_lists(alive, free, new_alive, new_free, b, lane, lanes, I)
            else:
                c = gd.population(table, params, b, pop_param[b], tau_max)
                base = b * 2 * I
                load_parents(alive, free, pool_fit, s_alive, s_free, s_fit, b, base, lane, lanes, I)
                barrier(serial)
                for k in range(K):
                    gen = gen0 + k
                    # 1. mutation plan (one lane), then a barrier
                    if lane == 0:
                        mutation_plan(
                            seeds[b],
                            gen * (h + 1) + h,
                            b,
                            I,
                            n_mut,
                            starts,
                            lengths,
                            perm,
                            mut_of,
                            mut_pos,
                            mut_val,
                        )
                    barrier(serial)
                    # 2. pairing, crossover and mutation: one lane pair by pair (mutations after), or lanes over
                    #    the genes of UNROLL pairs at a time, their parent genes loaded before any child gene is stored
                    if ti.static(serial):
                        for kp in range(h):
                            p = pair_parents(seeds, s_alive, b, base, gen * (h + 1) + kp, I)
                            r1 = base + s_free[b, 2 * kp]
                            r2 = base + s_free[b, 2 * kp + 1]
                            for g in range(G):
                                pf = pool[p.rf, g]
                                pm = pool[p.rm, g]
                                pool[r1, g] = p.u * pf + (1.0 - p.u) * pm
                                pool[r2, g] = (1.0 - p.u) * pf + p.u * pm
                    else:
                        for kq in range((h + UNROLL - 1) // UNROLL):
                            rf = ti.Vector.zero(ti.i32, UNROLL)
                            rm = ti.Vector.zero(ti.i32, UNROLL)
                            uu = ti.Vector.zero(ti.f32, UNROLL)
                            for t in ti.static(range(UNROLL)):
                                p = pair_parents(
                                    seeds, s_alive, b, base, gen * (h + 1) + ti.min(kq * UNROLL + t, h - 1), I
                                )
                                rf[t] = p.rf
                                rm[t] = p.rm
                                uu[t] = p.u
                            for r in range((G + lanes - 1) // lanes):
                                g = r * lanes + lane
                                if g < G:
                                    pf = ti.Vector.zero(ti.f32, UNROLL)
                                    pm = ti.Vector.zero(ti.f32, UNROLL)
                                    for t in ti.static(range(UNROLL)):
                                        pf[t] = pool[rf[t], g]
                                        pm[t] = pool[rm[t], g]
                                    blk = gene_block[g]
                                    for t in ti.static(range(UNROLL)):
                                        kp = kq * UNROLL + t
                                        if kp < h:
                                            v1 = uu[t] * pf[t] + (1.0 - uu[t]) * pm[t]
                                            v2 = (1.0 - uu[t]) * pf[t] + uu[t] * pm[t]
                                            if blk >= 0:
                                                v1 = mutated(
                                                    v1, mut_of[b * I + 2 * kp], blk, g, mut_pos, mut_val
                                                )
                                                v2 = mutated(
                                                    v2, mut_of[b * I + 2 * kp + 1], blk, g, mut_pos, mut_val
                                                )
                                            pool[base + s_free[b, 2 * kp], g] = v1
                                            pool[base + s_free[b, 2 * kp + 1], g] = v2
                    if ti.static(serial):
                        for j in range(n_mut):
                            row = base + s_free[b, perm[b, j]]
                            for blk in range(starts.shape[0]):
                                pool[row, mut_pos[b * n_mut + j, blk]] = mut_val[b * n_mut + j, blk]
                    barrier(serial)
                    # 3. offspring fitness
                    rate_offspring(pool, s_free, s_fit, slots, b, base, lane, lanes, chunk, N, I, c, False)
                    # 4. stable descending order of the 2I candidates (no sample order: ``order`` stands in for it)
                    sort_candidates(
                        s_fit, order, order_fit, order, pk, pi, kk, ki, b, lane, lanes, I, merge, False
                    )
                    barrier(serial)
                    # 5. survivors: kept ranks -> parents (best first), culled ranks -> rows of the next children
                    survivors(
                        order,
                        order_fit,
                        keep,
                        cull,
                        s_alive,
                        s_free,
                        s_fit,
                        n_alive,
                        n_free,
                        n_fit,
                        b,
                        lane,
                        lanes,
                        I,
                    )
                store_parents(
                    s_alive,
                    s_free,
                    s_fit,
                    order_fit,
                    cull,
                    new_alive,
                    new_free,
                    pool_fit,
                    best,
                    b,
                    base,
                    lane,
                    lanes,
                    I,
                    K,
                )

    return fused_generations


# ---------------------------------------------------------------------- sep-CMA-ES (ga.operators_cma)
@ti.func
def turn_cos_sin(bits: ti.u32, turn: tmpl) -> vec2:
    """``(cos 2 pi u, sin 2 pi u)`` of ``u = (bits >> 8) / 2^24`` from the angle table and a small rotation
    (:func:`ga.warp_engine.turn_cos_sin`)."""
    j = ti.cast(bits >> ti.u32(32 - opr.TURN_BITS), ti.i32)
    d = ti.cast(ti.cast((bits >> ti.u32(8)) & ti.u32(TURN_LOW), ti.i32), ti.f32) * TURN_STEP
    d2 = d * d
    cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0))
    sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0))
    c = turn[j, 0]
    s = turn[j, 1]
    return vec2(c * cd - s * sd, s * cd + c * sd)


@ti.func
def normal_pair(s: ti.u32, k: ti.i32, turn: tmpl) -> vec2:
    """The N(0, 1) numbers of genes 2k and 2k + 1 of a sample's stream ``s`` (Box-Muller with both
    outputs, :func:`ga.warp_engine.normal_pair`)."""
    t = rand_pcg(rand_init(ti.cast(s, ti.i32), k))
    u1 = unit(t)
    t = rand_pcg(t)
    return ti.sqrt(-2.0 * ti.log(1.0 - u1)) * turn_cos_sin(t, turn)


@ti.func
def sampled_gene(m: ti.f32, sd: ti.f32, evolved: ti.i32, z: ti.f32) -> ti.f32:
    """``clip(m + sd z, 0, 1)`` for an evolved gene, else ``m`` (:func:`ga.operators_cma.sample`)."""
    v = m
    if evolved != 0:
        v = ti.min(ti.max(m + sd * z, 0.0), 1.0)
    return v


@ti.func
def sample_pair(
    pool: tmpl,
    row: ti.i32,
    s: ti.u32,
    k: ti.i32,
    mean: tmpl,
    sd: tmpl,
    b: ti.i32,
    G: ti.i32,
    mask: tmpl,
    turn: tmpl,
):
    """Genes 2k and 2k + 1 (where ``2k + 1 < G``) of the sample in pool row ``row`` of population ``b``
    (:func:`ga.warp_engine.sample_pair`)."""
    g = 2 * k
    g1 = ti.min(g + 1, G - 1)
    z = vec2(0.0, 0.0)
    if mask[g] != 0 or mask[g1] != 0:
        z = normal_pair(s, k, turn)
    pool[row, g] = sampled_gene(mean[b, g], sd[b, g], mask[g], z[0])
    if g + 1 < G:
        pool[row, g1] = sampled_gene(mean[b, g1], sd[b, g1], mask[g1], z[1])


@functools.cache
def cma_kernel(I: int, N: int, G: int, chunk: int, lanes: int, merge: bool):
    """The sep-CMA-ES kernel (:func:`ga.warp_engine.cma_kernel`) for ``lanes`` threads per population
    (1: the CPU path; else a block per population, lanes over (sample, gene pair), (row, slot), candidates and
    genes, barriers between phases, ``||p_sigma||`` reduced over the lanes' partial sums in ``red``);
    ``merge`` (one lane) or rank sort."""
    mu = I // 2
    P = (G + 1) // 2
    serial = lanes == 1
    span = CPU_TASK if serial else lanes

    @ti.kernel
    def cma_generations(
        pool: f32_2d,
        pool_fit: f32_1d,
        alive: i32_2d,
        free: i32_2d,
        active: i32_1d,
        seeds: i32_1d,
        gen0: ti.i32,
        K: ti.i32,
        mask: i32_1d,
        keep: i32_1d,
        cull: i32_1d,
        table: f32_2d,
        tau_max: ti.f32,
        params: f32_2d,
        pop_param: i32_1d,
        weights: f32_1d,
        par: f32_1d,
        turn: f32_2d,
        mean: f32_2d,
        C: f32_2d,
        sigma: f32_1d,
        ps: f32_2d,
        pc: f32_2d,
        yw: f32_2d,
        wy2: f32_2d,
        sd: f32_2d,
        red: f32_2d,
        kid: i32_2d,
        s_alive: i32_2d,
        s_free: i32_2d,
        s_fit: f32_2d,
        n_alive: i32_2d,
        n_free: i32_2d,
        n_fit: f32_2d,
        order: i32_2d,
        order_fit: f32_2d,
        slots: f32_3d,
        pk: f32_2d,
        pi: i32_2d,
        kk: f32_2d,
        ki: i32_2d,
        new_alive: i32_2d,
        new_free: i32_2d,
        best: f32_1d,
    ):
        """K sep-CMA-ES generations of every population (:func:`ga.warp_engine.cma_kernel`'s phases)."""
        ti.loop_config(block_dim=lanes, block_dim_adaptive=False)
        for tid in range(active.shape[0] * span):
            b = tid // span
            lane = tid % span
            if lane >= lanes:
                pass  # an idle iteration of a population's CPU span
            elif active[b] == 0:
                copy_lists(alive, free, new_alive, new_free, b, lane, lanes, I)
            else:
                c = gd.population(table, params, b, pop_param[b], tau_max)
                base = b * 2 * I
                cs = par[cma.K_CS]
                cc = par[cma.K_CC]
                c1 = par[cma.K_C1]
                cmu = par[cma.K_CMU]
                mueff = par[cma.K_MUEFF]
                chin = par[cma.K_CHIN]
                load_parents(alive, free, pool_fit, s_alive, s_free, s_fit, b, base, lane, lanes, I)
                sg = sigma[b] * 1.0  # a copy (a bare read may alias the element, which step 4 reassigns)
                barrier(serial)
                for k in range(K):
                    gen = gen0 + k
                    # 1. samples x_i = clip(m + sigma sqrt(C) z_i, 0, 1) on the evolved genes into the free rows
                    for r in range((G + lanes - 1) // lanes):
                        g = r * lanes + lane
                        if g < G:
                            sd[b, g] = sg * ti.sqrt(C[b, g])
                    barrier(serial)
                    if ti.static(serial):  # one lane: sample by sample, the sample's stream hashed once
                        for i in range(I):
                            st = rand_init(seeds[b], gen * I + i)
                            for k2 in range(P):
                                sample_pair(pool, base + s_free[b, i], st, k2, mean, sd, b, G, mask, turn)
                    else:
                        for r in range((I * P + lanes - 1) // lanes):  # lanes over (sample, gene pair)
                            e = r * lanes + lane
                            if e < I * P:
                                i = e // P
                                st = rand_init(seeds[b], gen * I + i)
                                sample_pair(
                                    pool, base + s_free[b, i], st, e - i * P, mean, sd, b, G, mask, turn
                                )
                    barrier(serial)
                    # 2. the samples' ranking keys
                    rate_offspring(pool, s_free, s_fit, slots, b, base, lane, lanes, chunk, N, I, c, True)
                    # 3. stable descending order of the 2I candidates and of the I samples
                    sort_candidates(
                        s_fit, order, order_fit, kid, pk, pi, kk, ki, b, lane, lanes, I, merge, True
                    )
                    barrier(serial)
                    # 4. the update from the mu best samples (:func:`ga.warp_engine.cma_kernel`, step 4)
                    part = 0.0
                    inv_sg = 1.0 / sg
                    for r in range((G + lanes - 1) // lanes):
                        g = r * lanes + lane
                        if g < G:
                            m = mean[b, g]
                            acc = 0.0
                            acc2 = 0.0
                            for j in range(mu):
                                yj = (pool[base + s_free[b, kid[b, j]], g] - m) * inv_sg
                                acc += weights[j] * yj
                                acc2 += weights[j] * yj * yj
                            p_s = (1.0 - cs) * ps[b, g] + ti.sqrt(cs * (2.0 - cs) * mueff) * acc / ti.sqrt(
                                C[b, g]
                            )
                            ps[b, g] = p_s
                            mean[b, g] = m + sg * acc
                            yw[b, g] = acc
                            wy2[b, g] = acc2
                            part += p_s * p_s
                    n2 = part
                    if ti.static(
                        not serial
                    ):  # one lane holds the sum (Taichi 1.7.4 on the CPU reads red back as 0)
                        red[b, lane] = part
                        barrier(serial)
                        n2 = 0.0
                        for j in range(lanes):
                            n2 += red[b, j]
                    norm = ti.sqrt(n2)
                    hs = 0.0
                    if (
                        norm / ti.sqrt(1.0 - ti.pow(1.0 - cs, 2.0 * ti.cast(gen + 1, ti.f32)))
                        < par[cma.K_HS_LIMIT] * chin
                    ):
                        hs = 1.0
                    sg = ti.max(sg * ti.exp(cs / par[cma.K_DS] * (norm / chin - 1.0)), cma.STATE_MIN)
                    for r in range((G + lanes - 1) // lanes):
                        g = r * lanes + lane
                        if g < G:
                            p_c = (1.0 - cc) * pc[b, g] + hs * ti.sqrt(cc * (2.0 - cc) * mueff) * yw[b, g]
                            pc[b, g] = p_c
                            cv = C[b, g]
                            C[b, g] = ti.max(
                                (1.0 - c1 - cmu) * cv
                                + c1 * (p_c * p_c + (1.0 - hs) * cc * (2.0 - cc) * cv)
                                + cmu * wy2[b, g],
                                cma.STATE_MIN,
                            )
                    # 5. elitist survivors: the I best candidates are the parents, the other rows take the next samples
                    survivors(
                        order,
                        order_fit,
                        keep,
                        cull,
                        s_alive,
                        s_free,
                        s_fit,
                        n_alive,
                        n_free,
                        n_fit,
                        b,
                        lane,
                        lanes,
                        I,
                    )
                store_parents(
                    s_alive,
                    s_free,
                    s_fit,
                    order_fit,
                    cull,
                    new_alive,
                    new_free,
                    pool_fit,
                    best,
                    b,
                    base,
                    lane,
                    lanes,
                    I,
                    K,
                )
                if lane == 0:
                    sigma[b] = sg

    return cma_generations


# ---------------------------------------------------------------------- host side
class TaichiEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` on Taichi: one kernel call per :meth:`run`."""

    name = "taichi"
    backend_class = TaichiBackend

    def allocate(self) -> None:
        """Every population's working state: parent rows and fitness, survivors, the per-slot terms (GPU);
        ``working`` lists it, with the sorted order and the merge's rows, as both kernels take it after their inputs."""
        B, I = self.batch.B, self.I
        self.lanes = 1 if self.be.device == "cpu" else self.block_dim
        shapes = {
            "w_alive": ((B, I), "int32"),
            "w_free": ((B, I), "int32"),
            "w_fit": ((B, 2 * I), "float32"),
            "n_alive": ((B, I), "int32"),
            "n_free": ((B, I), "int32"),
            "n_fit": ((B, I), "float32"),
            "slots": (
                (B, self.chunk * self.batch.N, KEY_TERMS) if self.lanes > 1 else (1, 1, KEY_TERMS),
                "float32",
            ),
        }
        if self.config.operators == "sep-cma":
            shapes.update(sd=((B, self.G), "float32"), red=((B, self.lanes), "float32"))
        for name, (shape, dtype) in shapes.items():
            setattr(self, name, self.be.allocate(shape, dtype))
        self.working = [
            self.w_alive,
            self.w_free,
            self.w_fit,
            self.n_alive,
            self.n_free,
            self.n_fit,
            self.order,
            self.order_fit,
            self.slots,
            *self.scratch,
        ]

    def launch(self, generations: int, src: int) -> None:
        """One kernel call of ``generations`` generations over the B populations."""
        if self.config.operators == "sep-cma":
            cma_kernel(self.I, self.batch.N, self.G, self.chunk, self.lanes, self.merge)(
                *self.launch_inputs(generations, src),
                self.mask,
                self.keep,
                self.cull,
                *self.decode_inputs(),
                *self.cma_inputs(),
                self.yw,
                self.wy2,
                self.sd,
                self.red,
                self.kid_order,
                *self.working,
                *self.launch_outputs(src),
            )
            return
        kernel = paper_kernel(self.I, self.batch.N, self.G, self.chunk, self.lanes, self.merge)
        kernel(*self.paper_inputs(generations, src), *self.working, *self.launch_outputs(src))
