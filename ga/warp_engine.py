"""The Warp GA engine: K generations of every population in one tiled launch, a block per population.

The lanes of population b's block (``block_dim`` threads on a GPU; one on the CPU, where Warp runs a
block as one thread) split each phase of a generation, with a block barrier between phases (every
``wp.tile_scatter_masked`` ends with one; a masked-off one is a plain barrier). The paper's operators
(:func:`paper_kernel`, Section IV):

1. lane 0: the mutation plan, a partial Fisher-Yates shuffle in a local vector (:func:`mutation_plan`:
   ``mutation_rate * I`` distinct offspring and one gene per evolved block each), into global scratch;
2. the pairs' draws (stream ``gen (I/2 + 1) + k`` of pair k: father, mother, weight u): lanes over pairs
   into shared tiles, then lanes over (pair, gene) items, each lane loading the parent genes of
   :data:`UNROLL` items before it stores any child gene: arithmetic crossover with the plan's mutations,
   into the free pool rows. One lane instead walks pair by pair and applies the mutations afterwards;
3. the offspring's fitness (:func:`rate_lanes`): per chunk of offspring rows, lanes over (row, slot):
   decoding and the slot's terms (:func:`ga.device_decode.decoded_terms`: :func:`kernels.device_model.slot`
   and the slacks) into a shared tile; then lanes over rows (:func:`buffered_margins`): the running sums of
   (29d), the objective and (29b), serial over the N slots in slot order (a block-wide scan would share one
   float32 sum between rows). One lane instead rates the rows one by one in passes over local slot vectors
   (:func:`rate_rows`, :func:`simd_margins`: the same terms and sums, the slot terms' loop vectorised on
   the CPU);
4. lanes over the 2I candidates: each counts the better ones, a stable rank sort (one lane: insertion
   sorts and a merge, :func:`merge_order`, the same order);
5. lanes over the I survivor slots: kept ranks become the parents, culled ranks the next children's rows
   (:func:`survivors`; sep-CMA-ES keeps ranks 0..I-1).

sep-CMA-ES (:func:`cma_kernel`, :mod:`ga.operators_cma`): the samples (lanes over (sample, gene pair);
the normal numbers of :func:`ga.operators_random.sample_normals`, which the numpy engine draws too), their
ranking keys (Deb's rules, :func:`row_value`: the fitness kernel's margins, by the same :func:`rate_rows` /
:func:`rate_lanes` as the paper's fitness),
the order of the 2I candidates and of the I samples, the update of the mean, both paths, C (lanes over
genes) and sigma (``||p_sigma||`` by ``wp.tile_sum``), and the I best candidates as the elitist parents.

The parents' rows, fitness and the sorted order live in shared tiles for the whole launch; the genes
stay in the engine's global pool (2I rows of G genes per population, row-major: consecutive lanes read
consecutive genes, coalesced on a GPU and sequential on the CPU). Decoding a pool row and walking it to
its margins is :mod:`ga.device_decode`, the source both engines build (:data:`gd`).
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import warp as wp

from skycache.errors import ConfigError
from skycache.ga import operators_cma as cma
from skycache.ga import operators_random as opr
from skycache.ga.device_engine import DeviceEngine
from skycache.kernels import dsl
from skycache.kernels.warp_backend import VECTOR_NAMESPACE, WarpBackend

wp.set_module_options({"enable_backward": False})
gd = dsl.build(VECTOR_NAMESPACE, "skycache.ga.device_decode")
"""A pool row decoded on the device (:mod:`ga.device_decode` as ``@wp.func`` s, built from the device model
without libm calls, :data:`kernels.warp_backend.VECTOR_NAMESPACE`): ``gd.Population``, ``gd.population``,
``gd.decoded_terms`` (the GPU path); the CPU path is :func:`simd_margins`."""
dm = gd.dm
"""The device model the engine's kernels call (:mod:`kernels.device_model` built from ``VECTOR_NAMESPACE``)."""
wp.set_module_options({"enable_backward": False}, module=gd)
wp.set_module_options({"enable_backward": False}, module=dm)

key_vec = dm.vec7
"""The :data:`KEY_TERMS` terms of a slot in the GPU row pass (:func:`kernels.device_model.slot_terms`)."""
UNROLL = 4
"""Crossover items per lane whose parent genes are loaded before any child gene is stored (GPU path)."""
unroll_t = wp.types.vector(length=UNROLL, dtype=float)
TURN_LOW = wp.constant(2 ** (24 - opr.TURN_BITS) - 1)
"""Mask of the bits of ``u * 2^24`` below the turn table's (:func:`turn_cos_sin`)."""
TURN_STEP = wp.constant(opr.TWO_PI / 2**24)
"""The angle of one unit of ``u * 2^24``."""


@wp.func
def buffered_margins(slots: Any, off: int, N: int, c: gd.Population) -> dm.Margins:
    """The margins of the row whose :func:`ga.device_decode.decoded_terms` start at ``slots[off]`` (sums in slot order)."""
    a = dm.sums_start(c.m, c.qI)
    for n in range(N):
        a = dm.sums_add(a, slots[off + n])
    return dm.sums_margins(a, c.m, c.qI, c.qF)


@wp.func
def row_value(g: dm.Margins, m: dm.Model, deb: int) -> float:
    """The GA fitness (MODEL.md section 6, :func:`kernels.device_model.ga_fitness`); with ``deb`` Deb's ranking
    key (:func:`ga.operators_feasibility.ranking_key`): minus the summed violation of the hard margins where
    the fitness is not positive."""
    fit = dm.ga_fitness(g, m)
    if deb != 0 and fit <= 0.0:
        fit = -dm.violation(g)
    return fit


# ---------------------------------------------------------------------- phases both kernels share
@wp.func
def load_parents(
    alive: wp.array2d(dtype=wp.int32),
    free: wp.array2d(dtype=wp.int32),
    pool_fit: wp.array(dtype=float),
    b: int,
    base: int,
    s_alive: Any,
    s_free: Any,
    s_fit: Any,
    I: int,
    lane: int,
    bd: int,
):
    """Population b's parent rows, free rows and parents' fitness into the shared tiles."""
    for r in range((I + bd - 1) // bd):
        s = r * bd + lane
        sc = wp.min(s, I - 1)
        row = alive[b, sc]
        wp.tile_scatter_masked(s_alive, sc, row, s < I)
        wp.tile_scatter_masked(s_free, sc, free[b, sc], s < I)
        wp.tile_scatter_masked(s_fit, sc, pool_fit[base + row], s < I)


@wp.func
def simd_margins(
    pool: wp.array2d(dtype=float), row: int, c: gd.Population, zero: Any, waypoints: Any
) -> dm.Margins:
    """The margins of pool row ``row`` by one lane in passes over local slot vectors (``zero``, ``waypoints``:
    zero float32 vectors of length N and N + 1), the CPU path: the row decoded into its N + 1 waypoints and
    each slot's radio values, then :func:`kernels.device_model.slot_terms` of every slot into seven vectors, then their
    sums in slot order (:func:`kernels.device_model.sums_add`), the GPU path's arithmetic. The slots of the
    second pass are independent and make no libm call (:mod:`kernels.warp_math`), so Clang vectorises
    that loop over the slots; a serial walk of the sums (29d) needs keeps the third pass short. The slot
    vectors are exactly N long: slot vectors of N + 1 entries (one prototype for all) stopped Clang
    vectorising the slot loops, 4x the CPU time per generation (measured, not kept)."""
    W = len(zero) - 1
    x = waypoints + waypoints  # waypoint n of the row, n = 0 .. N: slot n flies from n to n + 1
    y = waypoints + waypoints
    z = waypoints + waypoints
    x[0] = c.qI[0]
    y[0] = c.qI[1]
    z[0] = c.qI[2]
    for n in range(len(zero) - 1):
        q = gd.decoded_point(pool, row, n, W, c)
        x[n + 1] = q[0]
        y[n + 1] = q[1]
        z[n + 1] = q[2]
    x[W + 1] = c.qF[0]
    y[W + 1] = c.qF[1]
    z[W + 1] = c.qF[2]
    tau = zero + zero
    pu = zero + zero
    ps = zero + zero
    for n in range(len(zero)):
        r = gd.decoded_radio(pool, row, n, len(zero), c)
        tau[n] = r[0]
        pu[n] = r[1]
        ps[n] = r[2]
    t0 = zero + zero
    t1 = zero + zero
    t2 = zero + zero
    t3 = zero + zero
    t4 = zero + zero
    t5 = zero + zero
    t6 = zero + zero
    for n in range(len(zero)):
        v = dm.slot_terms(
            c.m,
            wp.vec3(x[n], y[n], z[n]),
            wp.vec3(x[n + 1], y[n + 1], z[n + 1]),
            wp.vec3(tau[n], pu[n], ps[n]),
        )
        t0[n] = v[0]
        t1[n] = v[1]
        t2[n] = v[2]
        t3[n] = v[3]
        t4[n] = v[4]
        t5[n] = v[5]
        t6[n] = v[6]
    a = dm.sums_start(c.m, c.qI)
    for n in range(len(zero)):
        a = dm.sums_add(a, key_vec(t0[n], t1[n], t2[n], t3[n], t4[n], t5[n], t6[n]))
    return dm.sums_margins(a, c.m, c.qI, c.qF)


@wp.func
def rate_rows(
    pool: wp.array2d(dtype=float),
    base: int,
    s_free: Any,
    s_fit: Any,
    I: int,
    c: gd.Population,
    deb: int,
    zero: Any,
    waypoints: Any,
):
    """The I offspring's :func:`row_value` into ``s_fit[I:]`` by one lane, row by row (:func:`simd_margins`;
    ``zero``, ``waypoints``: its zero vectors of N and N + 1 entries)."""
    for k in range(I):
        g = simd_margins(pool, base + s_free[k], c, zero, waypoints)
        wp.tile_scatter_masked(s_fit, I + k, row_value(g, c.m, deb), True)


@wp.func
def rate_lanes(
    pool: wp.array2d(dtype=float),
    base: int,
    s_free: Any,
    s_fit: Any,
    slots: Any,
    I: int,
    N: int,
    c: gd.Population,
    deb: int,
    chunk: int,
    lane: int,
    bd: int,
):
    """The I offspring's :func:`row_value` into ``s_fit[I:]``: per chunk of ``chunk`` rows lanes over
    (row, slot) fill ``slots`` with :func:`ga.device_decode.decoded_terms`, then lanes over the rows add them in slot order."""
    items = chunk * N
    for ch in range((I + chunk - 1) // chunk):
        c0 = ch * chunk
        for r in range((items + bd - 1) // bd):
            e = r * bd + lane
            i_loc = e // N
            child = c0 + i_loc
            ok = e < items and child < I
            value = key_vec()
            if ok:
                value = gd.decoded_terms(pool, base + s_free[child], e - i_loc * N, N, c)
            wp.tile_scatter_masked(slots, wp.min(e, items - 1), value, ok)
        for r in range((chunk + bd - 1) // bd):
            t = r * bd + lane
            child = c0 + t
            ok = t < chunk and child < I
            fit = 0.0
            if ok:
                fit = row_value(buffered_margins(slots, t * N, N, c), c.m, deb)
            wp.tile_scatter_masked(s_fit, I + wp.min(child, I - 1), fit, ok)


@wp.func
def rank_order(s_fit: Any, order: Any, order_fit: Any, kid: Any, I: int, kids: int, lane: int, bd: int):
    """Stable descending order of the 2I candidates by lanes over them (each counts the better ones) into
    ``order``/``order_fit``; with ``kids`` also the order of the I offspring (their indices) into ``kid``."""
    I2 = 2 * I
    for r in range((I2 + bd - 1) // bd):
        e = r * bd + lane
        ec = wp.min(e, I2 - 1)
        key = s_fit[ec]
        rank = int(0)  # noqa: UP018, RUF046 (Warp: declared with its type, it changes in a loop)
        krank = int(0)  # noqa: UP018, RUF046
        for cc in range(I2):
            other = s_fit[cc]
            if other > key or (other == key and cc < ec):
                rank += 1
                if cc >= I:
                    krank += 1
        wp.tile_scatter_masked(order, rank, ec, e < I2)
        wp.tile_scatter_masked(order_fit, rank, key, e < I2)
        if kids != 0:
            wp.tile_scatter_masked(kid, wp.min(krank, I - 1), ec - I, e < I2 and ec >= I)


@wp.func
def survivors(
    s_alive: Any,
    s_free: Any,
    s_fit: Any,
    n_alive: Any,
    n_free: Any,
    n_fit: Any,
    order: Any,
    order_fit: Any,
    keep: wp.array(dtype=wp.int32),
    cull: wp.array(dtype=wp.int32),
    I: int,
    lane: int,
    bd: int,
):
    """The candidates of ranks ``keep`` become the parents (best first), those of ranks ``cull`` give their
    rows to the next offspring; two passes (read all, then write) through ``n_*``."""
    for r in range((I + bd - 1) // bd):
        s = r * bd + lane
        sc = wp.min(s, I - 1)
        kept = keep[sc]
        wp.tile_scatter_masked(n_alive, sc, candidate_row(s_alive, s_free, order[kept], I), s < I)
        wp.tile_scatter_masked(n_free, sc, candidate_row(s_alive, s_free, order[cull[sc]], I), s < I)
        wp.tile_scatter_masked(n_fit, sc, order_fit[kept], s < I)
    for r in range((I + bd - 1) // bd):
        s = r * bd + lane
        sc = wp.min(s, I - 1)
        wp.tile_scatter_masked(s_alive, sc, n_alive[sc], s < I)
        wp.tile_scatter_masked(s_free, sc, n_free[sc], s < I)
        wp.tile_scatter_masked(s_fit, sc, n_fit[sc], s < I)


@wp.func
def store_population(
    new_alive: wp.array2d(dtype=wp.int32),
    new_free: wp.array2d(dtype=wp.int32),
    pool_fit: wp.array(dtype=float),
    best: wp.array(dtype=float),
    s_alive: Any,
    s_free: Any,
    s_fit: Any,
    order_fit: Any,
    cull: wp.array(dtype=wp.int32),
    b: int,
    base: int,
    I: int,
    K: int,
    lane: int,
    bd: int,
):
    """End of a launch: the parent and free rows, the fitness of every pool row of the last generation
    (parents, and the culled candidates where K > 0) and the best fitness."""
    for s in range(lane, I, bd):
        new_alive[b, s] = s_alive[s]
        new_free[b, s] = s_free[s]
        pool_fit[base + s_alive[s]] = s_fit[s]
        if K > 0:
            pool_fit[base + s_free[s]] = order_fit[cull[s]]
    if lane == 0:
        best[b] = s_fit[0]


@wp.func
def frozen(
    active: wp.array(dtype=wp.int32),
    alive: wp.array2d(dtype=wp.int32),
    free: wp.array2d(dtype=wp.int32),
    new_alive: wp.array2d(dtype=wp.int32),
    new_free: wp.array2d(dtype=wp.int32),
    b: int,
    I: int,
    lane: int,
    bd: int,
) -> int:
    """1 where population b is frozen (stalled), its rows copied to the output buffers unchanged; else 0."""
    if active[b] != 0:
        return 0
    for s in range(lane, I, bd):
        new_alive[b, s] = alive[b, s]
        new_free[b, s] = free[b, s]
    return 1


@wp.func
def mutation_plan(
    perm: Any,
    seed: int,
    offset: int,
    b: int,
    I: int,
    n_mut: int,
    starts: wp.array(dtype=wp.int32),
    lengths: wp.array(dtype=wp.int32),
    chosen: wp.array2d(dtype=wp.int32),
    mut_of: wp.array(dtype=wp.int32),
    mut_pos: wp.array2d(dtype=wp.int32),
    mut_val: wp.array2d(dtype=float),
):
    """Population b's mutation plan (one thread): ``n_mut`` distinct offspring ``chosen[b, :n_mut]`` by a
    partial Fisher-Yates shuffle of the local vector ``perm`` (length I), and for each one gene position per
    evolved block with its new U(0,1) value; ``mut_of`` maps an offspring to its plan entry (-1: none)."""
    state = wp.rand_init(seed, offset)
    for j in range(I):
        perm[j] = j
        mut_of[b * I + j] = -1
    for j in range(n_mut):
        k = j + wp.min(int(wp.randf(state) * float(I - j)), I - j - 1)
        o = perm[k]
        perm[k] = perm[j]
        perm[j] = o
        chosen[b, j] = o
        mut_of[b * I + o] = b * n_mut + j
        for blk in range(starts.shape[0]):
            L = lengths[blk]
            mut_pos[b * n_mut + j, blk] = starts[blk] + wp.min(int(wp.randf(state) * float(L)), L - 1)
            mut_val[b * n_mut + j, blk] = wp.randf(state)


@wp.func
def mutated(
    value: float,
    j: int,
    blk: int,
    g: int,
    mut_pos: wp.array2d(dtype=wp.int32),
    mut_val: wp.array2d(dtype=float),
) -> float:
    """Gene g (of evolved block blk) of an offspring with plan entry j (-1: not a mutant) after mutation."""
    if j >= 0 and mut_pos[j, blk] == g:
        return mut_val[j, blk]
    return value


@wp.func
def candidate_row(alive: Any, free: Any, c: int, I: int) -> int:
    """Pool row (within the population) of candidate c: parent c's row, or the row child c - I went to."""
    if c < I:
        return alive[c]
    return free[c - I]


@wp.func
def insertion_sort(keys: Any, idx: Any, n: int):
    """Stable in-place sort of the tiles ``keys[:n]`` (with ``idx``) by descending key (one lane)."""
    for i in range(1, n):
        key = keys[i]
        ix = idx[i]
        j = i - 1
        while j >= 0 and keys[j] < key:
            wp.tile_scatter_masked(keys, j + 1, keys[j], True)
            wp.tile_scatter_masked(idx, j + 1, idx[j], True)
            j -= 1
        wp.tile_scatter_masked(keys, j + 1, key, True)
        wp.tile_scatter_masked(idx, j + 1, ix, True)


@wp.func
def merge_order(fit: Any, order: Any, order_fit: Any, pk: Any, pi: Any, kk: Any, ki: Any, I: int):
    """Stable descending order of the 2I candidates by one lane: insertion-sort parents (already sorted
    after a generation) and offspring, then merge them, parents first on ties (the rank sort's order)."""
    for i in range(I):
        wp.tile_scatter_masked(pk, i, fit[i], True)
        wp.tile_scatter_masked(pi, i, i, True)
        wp.tile_scatter_masked(kk, i, fit[I + i], True)
        wp.tile_scatter_masked(ki, i, I + i, True)
    insertion_sort(pk, pi, I)
    insertion_sort(kk, ki, I)
    a = int(0)  # noqa: UP018, RUF046 (Warp: a variable changed in a loop is declared with its type)
    c = int(0)  # noqa: UP018, RUF046
    for pos in range(2 * I):
        if c >= I or (a < I and pk[a] >= kk[c]):
            wp.tile_scatter_masked(order, pos, pi[a], True)
            wp.tile_scatter_masked(order_fit, pos, pk[a], True)
            a += 1
        else:
            wp.tile_scatter_masked(order, pos, ki[c], True)
            wp.tile_scatter_masked(order_fit, pos, kk[c], True)
            c += 1


@functools.cache
def paper_kernel(
    I: int, N: int, G: int, chunk: int, serial: bool, merge: bool, replica: int = 0
) -> wp.Kernel:
    """The paper's generation kernel for I individuals, N slots and G genes; ``serial``: one lane per
    population walks each offspring's slots (the CPU), else lanes over (row, slot) fill ``chunk`` rows of
    slot terms at a time; ``merge`` (one lane) or rank sort. Tile shapes are compile-time constants.

    Each ``replica`` is the same kernel in a module of its own: a CPU module keeps its tiles' storage
    pointer in one static variable, so concurrent CPU launches need one module per thread."""
    h = I // 2
    I2 = 2 * I
    perm_t = wp.types.vector(length=I, dtype=wp.int32)
    slot_vec = wp.types.vector(length=N, dtype=float)
    point_vec = wp.types.vector(length=N + 1, dtype=float)
    items = chunk * N

    @wp.kernel(
        enable_backward=False,
        module=f"skycache_fused_ga_{I}_{N}_{G}_{chunk}_{int(serial)}{int(merge)}_{replica}",
    )
    def fused_generations(
        b0: int,
        pool: wp.array2d(dtype=float),
        pool_fit: wp.array(dtype=float),
        alive: wp.array2d(dtype=wp.int32),
        free: wp.array2d(dtype=wp.int32),
        active: wp.array(dtype=wp.int32),
        seeds: wp.array(dtype=wp.int32),
        gen0: int,
        K: int,
        n_mut: int,
        starts: wp.array(dtype=wp.int32),
        lengths: wp.array(dtype=wp.int32),
        gene_block: wp.array(dtype=wp.int32),
        keep: wp.array(dtype=wp.int32),
        cull: wp.array(dtype=wp.int32),
        table: wp.array2d(dtype=float),
        tau_max: float,
        params: wp.array2d(dtype=float),
        pop_param: wp.array(dtype=wp.int32),
        perm: wp.array2d(dtype=wp.int32),
        mut_of: wp.array(dtype=wp.int32),
        mut_pos: wp.array2d(dtype=wp.int32),
        mut_val: wp.array2d(dtype=float),
        # outputs
        new_alive: wp.array2d(dtype=wp.int32),
        new_free: wp.array2d(dtype=wp.int32),
        best: wp.array(dtype=float),
    ):
        """K generations of population b = b0 + block (generation counter from gen0), alive/free -> new_*."""
        block, lane = wp.tid()
        b = b0 + block
        bd = wp.block_dim()
        if frozen(active, alive, free, new_alive, new_free, b, I, lane, bd) != 0:
            return
        c = gd.population(table, params, b, pop_param[b], tau_max)
        base = b * 2 * I
        s_alive = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        s_free = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        s_fit = wp.tile_zeros(shape=(I2,), dtype=float, storage="shared")
        n_alive = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        n_free = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        n_fit = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
        order = wp.tile_zeros(shape=(I2,), dtype=wp.int32, storage="shared")
        order_fit = wp.tile_zeros(shape=(I2,), dtype=float, storage="shared")
        if wp.static(not serial):
            slots = wp.tile_zeros(shape=(items,), dtype=key_vec, storage="shared")
            pair_f = wp.tile_zeros(shape=(h,), dtype=wp.int32, storage="shared")
            pair_m = wp.tile_zeros(shape=(h,), dtype=wp.int32, storage="shared")
            pair_u = wp.tile_zeros(shape=(h,), dtype=float, storage="shared")
        if wp.static(merge):
            pk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            pi = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
            kk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            ki = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        rounds_h = (h + bd - 1) // bd
        rounds_genes = (h * G + bd * UNROLL - 1) // (bd * UNROLL)
        load_parents(alive, free, pool_fit, b, base, s_alive, s_free, s_fit, I, lane, bd)
        for k in range(K):
            gen = gen0 + k
            # 1. mutation plan (one lane), then a barrier
            if lane == 0:
                mutation_plan(
                    perm_t(),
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
            wp.tile_scatter_masked(n_fit, 0, 0.0, False)
            # 2. pairing, crossover and mutation: one lane pair by pair (mutations after), or lanes over pairs
            #    for the draws, then over (pair, gene) items, UNROLL items' genes loaded before any is stored
            if wp.static(serial):
                for kp in range(h):
                    state = wp.rand_init(seeds[b], gen * (h + 1) + kp)
                    f = wp.min(int(wp.randf(state) * float(I)), I - 1)
                    m = (f + 1 + wp.min(int(wp.randf(state) * float(I - 1)), I - 2)) % I
                    u = wp.randf(state)
                    rf = base + s_alive[f]
                    rm = base + s_alive[m]
                    r1 = base + s_free[2 * kp]
                    r2 = base + s_free[2 * kp + 1]
                    for g in range(G):
                        pf = pool[rf, g]
                        pm = pool[rm, g]
                        pool[r1, g] = u * pf + (1.0 - u) * pm
                        pool[r2, g] = (1.0 - u) * pf + u * pm
                for j in range(n_mut):
                    row = base + s_free[perm[b, j]]
                    for blk in range(starts.shape[0]):
                        pool[row, mut_pos[b * n_mut + j, blk]] = mut_val[b * n_mut + j, blk]
            else:
                for r in range(rounds_h):
                    kp = r * bd + lane
                    kc = wp.min(kp, h - 1)
                    state = wp.rand_init(seeds[b], gen * (h + 1) + kc)
                    f = wp.min(int(wp.randf(state) * float(I)), I - 1)
                    m = (f + 1 + wp.min(int(wp.randf(state) * float(I - 1)), I - 2)) % I
                    wp.tile_scatter_masked(pair_f, kc, base + s_alive[f], kp < h)
                    wp.tile_scatter_masked(pair_m, kc, base + s_alive[m], kp < h)
                    wp.tile_scatter_masked(pair_u, kc, wp.randf(state), kp < h)
                for r in range(rounds_genes):
                    pf = unroll_t()
                    pm = unroll_t()
                    for t in range(UNROLL):
                        e = wp.min((r * UNROLL + t) * bd + lane, h * G - 1)
                        kp = e // G
                        pf[t] = pool[pair_f[kp], e - kp * G]
                        pm[t] = pool[pair_m[kp], e - kp * G]
                    for t in range(UNROLL):
                        e = (r * UNROLL + t) * bd + lane
                        if e < h * G:
                            kp = e // G
                            g = e - kp * G
                            u = pair_u[kp]
                            v1 = u * pf[t] + (1.0 - u) * pm[t]
                            v2 = (1.0 - u) * pf[t] + u * pm[t]
                            blk = gene_block[g]
                            if blk >= 0:
                                v1 = mutated(v1, mut_of[b * I + 2 * kp], blk, g, mut_pos, mut_val)
                                v2 = mutated(v2, mut_of[b * I + 2 * kp + 1], blk, g, mut_pos, mut_val)
                            pool[base + s_free[2 * kp], g] = v1
                            pool[base + s_free[2 * kp + 1], g] = v2
            wp.tile_scatter_masked(n_fit, 0, 0.0, False)
            # 3. offspring fitness: one lane row by row, or per chunk lanes over (row, slot), then over rows
            if wp.static(serial):
                rate_rows(pool, base, s_free, s_fit, I, c, 0, slot_vec(), point_vec())
            else:
                rate_lanes(pool, base, s_free, s_fit, slots, I, N, c, 0, chunk, lane, bd)
            # 4. stable descending order of the 2I candidates
            if wp.static(merge):
                merge_order(s_fit, order, order_fit, pk, pi, kk, ki, I)
            else:
                rank_order(s_fit, order, order_fit, order, I, 0, lane, bd)
            # 5. survivors: kept ranks -> parents (best first), culled ranks -> rows of the next children
            survivors(
                s_alive, s_free, s_fit, n_alive, n_free, n_fit, order, order_fit, keep, cull, I, lane, bd
            )
        store_population(
            new_alive,
            new_free,
            pool_fit,
            best,
            s_alive,
            s_free,
            s_fit,
            order_fit,
            cull,
            b,
            base,
            I,
            K,
            lane,
            bd,
        )

    return fused_generations


# ---------------------------------------------------------------------- sep-CMA-ES (ga.operators_cma)
@wp.func
def turn_cos_sin(bits: wp.uint32, turn: wp.array2d(dtype=float)) -> wp.vec2:
    """``(cos 2 pi u, sin 2 pi u)`` of ``u = (bits >> 8) / 2^24`` (``wp.randf`` of the PCG state ``bits``):
    the top 8 bits pick a row of ``turn`` (:func:`ga.operators_random.turn_table`), the next 16 a small angle
    ``d`` (cos, sin by Taylor polynomials of degree 4, 5), then one rotation: within 1.2e-7 of the exact
    values, no libm call (on the CPU a normal pair takes about half the time it takes with ``sincosf``)."""
    j = wp.int32(bits >> wp.uint32(32 - opr.TURN_BITS))
    d = float(wp.int32((bits >> wp.uint32(8)) & wp.uint32(TURN_LOW))) * TURN_STEP
    d2 = d * d
    cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0))
    sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0))
    c = turn[j, 0]
    s = turn[j, 1]
    return wp.vec2(c * cd - s * sd, s * cd + c * sd)


@wp.func
def normal_pair(s: wp.uint32, k: int, turn: wp.array2d(dtype=float)) -> wp.vec2:
    """The N(0, 1) numbers of genes 2k and 2k + 1 of a sample's stream ``s``: ``t = rand_init(s, k)``, two
    draws in order (``u1 = randf``; ``randi``, whose state gives ``u2``), ``r = sqrt(-2 ln(1 - u1))``,
    ``r (cos 2 pi u2, sin 2 pi u2)`` (Box-Muller with both outputs, :func:`ga.operators_random.sample_normals`;
    the angle by :func:`turn_cos_sin`)."""
    t = wp.rand_init(wp.int32(s), k)
    u1 = wp.randf(t)
    bits = wp.uint32(wp.randi(t))
    return wp.sqrt(-2.0 * wp.log(1.0 - u1)) * turn_cos_sin(bits, turn)


@wp.func
def sampled_gene(m: float, sd: float, evolved: int, z: float) -> float:
    """``clip(m + sd z, 0, 1)`` for an evolved gene, else ``m`` (:func:`ga.operators_cma.sample`)."""
    v = m
    if evolved != 0:
        v = wp.clamp(m + sd * z, 0.0, 1.0)
    return v


@wp.func
def sample_pair(
    pool: wp.array2d(dtype=float),
    row: int,
    s: wp.uint32,
    k: int,
    m0: float,
    m1: float,
    sd: Any,
    G: int,
    mask: wp.array(dtype=wp.int32),
    turn: wp.array2d(dtype=float),
):
    """Genes 2k and 2k + 1 (the latter where ``2k + 1 < G``) of the sample in pool row ``row``, from the
    means ``m0``, ``m1``; one normal pair drawn where either gene is evolved."""
    g = 2 * k
    g1 = wp.min(g + 1, G - 1)
    z = wp.vec2(0.0, 0.0)
    if mask[g] != 0 or mask[g1] != 0:
        z = normal_pair(s, k, turn)
    pool[row, g] = sampled_gene(m0, sd[g], mask[g], z[0])
    if g + 1 < G:
        pool[row, g1] = sampled_gene(m1, sd[g1], mask[g1], z[1])


@functools.cache
def cma_kernel(I: int, N: int, G: int, chunk: int, serial: bool, merge: bool, replica: int = 0) -> wp.Kernel:
    """The sep-CMA-ES kernel (:mod:`ga.operators_cma`) for I samples per generation, N slots and G genes;
    ``serial``: one lane per population (the CPU: samples and slots walked row by row), else lanes over
    (sample, gene pair), (row, slot) in chunks of ``chunk`` rows, candidates and genes, with block reductions
    (``wp.tile_sum``) for ``||p_sigma||``; ``merge`` (one lane) or rank sort. ``replica`` as :func:`paper_kernel`."""
    mu = I // 2
    I2 = 2 * I
    P = (G + 1) // 2
    slot_vec = wp.types.vector(length=N, dtype=float)
    point_vec = wp.types.vector(length=N + 1, dtype=float)
    items = chunk * N

    @wp.kernel(
        enable_backward=False,
        module=f"skycache_fused_cma_{I}_{N}_{G}_{chunk}_{int(serial)}{int(merge)}_{replica}",
    )
    def cma_generations(
        b0: int,
        pool: wp.array2d(dtype=float),
        pool_fit: wp.array(dtype=float),
        alive: wp.array2d(dtype=wp.int32),
        free: wp.array2d(dtype=wp.int32),
        active: wp.array(dtype=wp.int32),
        seeds: wp.array(dtype=wp.int32),
        gen0: int,
        K: int,
        mask: wp.array(dtype=wp.int32),
        table: wp.array2d(dtype=float),
        tau_max: float,
        params: wp.array2d(dtype=float),
        pop_param: wp.array(dtype=wp.int32),
        keep: wp.array(dtype=wp.int32),
        cull: wp.array(dtype=wp.int32),
        weights: wp.array(dtype=float),
        par: wp.array(dtype=float),
        turn: wp.array2d(dtype=float),
        # outputs
        mean: wp.array2d(dtype=float),
        C: wp.array2d(dtype=float),
        sigma: wp.array(dtype=float),
        ps: wp.array2d(dtype=float),
        pc: wp.array2d(dtype=float),
        new_alive: wp.array2d(dtype=wp.int32),
        new_free: wp.array2d(dtype=wp.int32),
        best: wp.array(dtype=float),
    ):
        """K sep-CMA-ES generations of population b = b0 + block (counter from gen0): sample, rate, rank,
        update the strategy from the mu best samples, keep the I best of parents and samples (elitist)."""
        block, lane = wp.tid()
        b = b0 + block
        bd = wp.block_dim()
        if frozen(active, alive, free, new_alive, new_free, b, I, lane, bd) != 0:
            return
        c = gd.population(table, params, b, pop_param[b], tau_max)
        base = b * 2 * I
        cs = par[cma.K_CS]
        cc = par[cma.K_CC]
        c1 = par[cma.K_C1]
        cmu = par[cma.K_CMU]
        mueff = par[cma.K_MUEFF]
        chin = par[cma.K_CHIN]
        s_alive = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        s_free = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        s_fit = wp.tile_zeros(shape=(I2,), dtype=float, storage="shared")
        n_alive = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        n_free = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        n_fit = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
        order = wp.tile_zeros(shape=(I2,), dtype=wp.int32, storage="shared")
        order_fit = wp.tile_zeros(shape=(I2,), dtype=float, storage="shared")
        kid = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        sd = wp.tile_zeros(shape=(G,), dtype=float, storage="shared")
        sq = wp.tile_zeros(shape=(G,), dtype=float, storage="shared")
        yw = wp.tile_zeros(shape=(G,), dtype=float, storage="shared")
        wy2 = wp.tile_zeros(shape=(G,), dtype=float, storage="shared")
        if wp.static(merge):
            pk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            pi = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
            kk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            ki = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        if wp.static(not serial):
            slots = wp.tile_zeros(shape=(items,), dtype=key_vec, storage="shared")
        rounds_G = (G + bd - 1) // bd
        rounds_samples = (I * P + bd - 1) // bd
        load_parents(alive, free, pool_fit, b, base, s_alive, s_free, s_fit, I, lane, bd)
        sg = sigma[b]
        for k in range(K):
            gen = gen0 + k
            # 1. samples x_i = clip(m + sigma sqrt(C) z_i, 0, 1) on the evolved genes into the free rows
            for r in range(rounds_G):
                g = r * bd + lane
                gc = wp.min(g, G - 1)
                wp.tile_scatter_masked(sd, gc, sg * wp.sqrt(C[b, gc]), g < G)
            if wp.static(serial):
                for i2 in range(I // 2):  # two samples side by side (I is even): two independent chains
                    i = 2 * i2
                    st = wp.rand_init(seeds[b], gen * I + i)
                    st1 = wp.rand_init(seeds[b], gen * I + i + 1)
                    row = base + s_free[i]
                    row1 = base + s_free[i + 1]
                    for k2 in range(P):
                        g1 = wp.min(2 * k2 + 1, G - 1)
                        m0 = mean[b, 2 * k2]
                        m1 = mean[b, g1]
                        sample_pair(pool, row, st, k2, m0, m1, sd, G, mask, turn)
                        sample_pair(pool, row1, st1, k2, m0, m1, sd, G, mask, turn)
            else:
                for r in range(rounds_samples):
                    e = r * bd + lane
                    if e < I * P:
                        i = e // P
                        k2 = e - i * P
                        g1 = wp.min(2 * k2 + 1, G - 1)
                        st = wp.rand_init(seeds[b], gen * I + i)
                        sample_pair(
                            pool, base + s_free[i], st, k2, mean[b, 2 * k2], mean[b, g1], sd, G, mask, turn
                        )
            wp.tile_scatter_masked(sq, 0, 0.0, False)
            # 2. the samples' ranking keys: one lane row by row, or per chunk lanes over (row, slot), then rows
            if wp.static(serial):
                rate_rows(pool, base, s_free, s_fit, I, c, 1, slot_vec(), point_vec())
            else:
                rate_lanes(pool, base, s_free, s_fit, slots, I, N, c, 1, chunk, lane, bd)
            # 3. stable descending order of the 2I candidates and of the I samples (kid: sample indices)
            if wp.static(merge):
                merge_order(s_fit, order, order_fit, pk, pi, kk, ki, I)
                for j in range(I):
                    wp.tile_scatter_masked(kid, j, ki[j] - I, True)
            else:
                rank_order(s_fit, order, order_fit, kid, I, 1, lane, bd)
            # 4. the update from the mu best samples: y_w, sum w y^2, m', p_sigma' per gene, ||p_sigma'|| by a
            #    block reduction, h_sigma and sigma' (every lane alike), then p_c' and C' per gene
            inv_sg = 1.0 / sg
            if wp.static(serial):  # one lane: the mu best rows walked row by row (contiguous genes)
                for g in range(G):
                    yw[g] = 0.0
                    wy2[g] = 0.0
                for j in range(mu):
                    row = base + s_free[kid[j]]
                    wj = weights[j]
                    for g in range(G):
                        yj = (pool[row, g] - mean[b, g]) * inv_sg
                        yw[g] += wj * yj
                        wy2[g] += wj * yj * yj
            for r in range(rounds_G):
                g = r * bd + lane
                gc = wp.min(g, G - 1)
                m = mean[b, gc]
                acc = float(0.0)  # noqa: UP018
                acc2 = float(0.0)  # noqa: UP018
                if wp.static(serial):
                    acc = yw[gc]
                    acc2 = wy2[gc]
                else:
                    for j in range(mu):
                        yj = (pool[base + s_free[kid[j]], gc] - m) * inv_sg
                        acc += weights[j] * yj
                        acc2 += weights[j] * yj * yj
                p_s = (1.0 - cs) * ps[b, gc] + wp.sqrt(cs * (2.0 - cs) * mueff) * acc / wp.sqrt(C[b, gc])
                if g < G:
                    ps[b, g] = p_s
                    mean[b, g] = m + sg * acc
                wp.tile_scatter_masked(sq, gc, p_s * p_s, g < G)
                wp.tile_scatter_masked(yw, gc, acc, g < G)
                wp.tile_scatter_masked(wy2, gc, acc2, g < G)
            norm = wp.sqrt(wp.tile_sum(sq)[0])
            hs = float(0.0)  # noqa: UP018
            if norm / wp.sqrt(1.0 - wp.pow(1.0 - cs, 2.0 * float(gen + 1))) < par[cma.K_HS_LIMIT] * chin:
                hs = 1.0
            sg = wp.max(sg * wp.exp(cs / par[cma.K_DS] * (norm / chin - 1.0)), cma.STATE_MIN)
            for r in range(rounds_G):
                g = r * bd + lane
                if g < G:
                    p_c = (1.0 - cc) * pc[b, g] + hs * wp.sqrt(cc * (2.0 - cc) * mueff) * yw[g]
                    pc[b, g] = p_c
                    cv = C[b, g]
                    C[b, g] = wp.max(
                        (1.0 - c1 - cmu) * cv
                        + c1 * (p_c * p_c + (1.0 - hs) * cc * (2.0 - cc) * cv)
                        + cmu * wy2[g],
                        cma.STATE_MIN,
                    )
            # 5. elitist survivors: the I best candidates are the parents, the other rows take the next samples
            survivors(
                s_alive, s_free, s_fit, n_alive, n_free, n_fit, order, order_fit, keep, cull, I, lane, bd
            )
        store_population(
            new_alive,
            new_free,
            pool_fit,
            best,
            s_alive,
            s_free,
            s_fit,
            order_fit,
            cull,
            b,
            base,
            I,
            K,
            lane,
            bd,
        )
        if lane == 0:
            sigma[b] = sg

    return cma_generations


# ---------------------------------------------------------------------- host side
class WarpEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` on Warp: one ``wp.launch_tiled`` per :meth:`run`; on the CPU,
    where Warp runs a launch on one thread, the populations are split over one launch per core, each
    from its own Python thread (a launch releases the GIL) with its own kernel replica."""

    name = "warp"
    backend_class = WarpBackend

    def allocate(self) -> None:
        """The CPU threads: one per core, at most one per population (1 on a GPU)."""
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        self.threads = min(cores, self.batch.B) if self.be.device == "cpu" else 1
        self.pool_threads = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    def launch(self, generations: int, src: int) -> None:
        """``generations`` generations of the B populations (a block each): one tiled launch, or on the CPU
        one per thread over contiguous ranges of populations. sep-CMA-ES's survivor ranks ``keep``/``cull``
        are the I best candidates and the others (:func:`ga.operators.kept_ranks`; :func:`survivors`)."""
        cfg = self.config
        lanes = 1 if self.be.device == "cpu" and not wp.config.enable_cpu_blocks else self.block_dim
        if self.merge and lanes > 1:
            raise ConfigError(f"GA engine sort = 'merge' with {lanes} lanes per population: use sort='rank'")
        if cfg.operators == "sep-cma":
            args = [
                *self.launch_inputs(generations, src),
                self.mask,
                *self.decode_inputs(),
                self.keep,
                self.cull,
                *self.cma_inputs(),
                *self.launch_outputs(src),
            ]
        else:
            args = [*self.paper_inputs(generations, src), *self.launch_outputs(src)]
        B, t = self.batch.B, self.threads if lanes == 1 else 1
        ranges = [(B * i // t, B * (i + 1) // t) for i in range(t)]

        def part(i: int) -> None:
            lo, hi = ranges[i]
            if cfg.operators == "sep-cma":
                kernel = cma_kernel(self.I, self.batch.N, self.G, self.chunk, lanes == 1, self.merge, i)
            else:
                kernel = paper_kernel(self.I, self.batch.N, self.G, self.chunk, lanes == 1, self.merge, i)
            wp.launch_tiled(
                kernel, dim=[hi - lo], block_dim=self.block_dim, device=self.be.device, inputs=[lo, *args]
            )

        # the compiling launch (0 generations) runs every replica on this thread: building kernels parses
        # Python ASTs, which is not thread-safe (CPython 3.11: "AST constructor recursion depth mismatch")
        if t == 1 or generations == 0:
            for i in range(t):
                part(i)
            return
        for done in [self.pool_threads.submit(part, i) for i in range(t)]:
            done.result()
