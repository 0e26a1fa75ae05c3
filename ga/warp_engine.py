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
3. per chunk of offspring rows, lanes over (row, slot): decoding and the slot's physics
   (:func:`decoded_slot`, composed of :mod:`kernels.warp_backend`'s ``@wp.func`` pieces) into a shared
   tile; then lanes over rows (:func:`buffered_fitness`): the running sums of (29d), the objective and
   (29b), serial over the N slots in slot order (a block-wide scan would share one float32 sum between
   rows). One lane instead walks each row's slots (:func:`serial_fitness`, the same per-slot terms and
   the same order of additions);
4. lanes over the 2I candidates: each counts the better ones, a stable rank sort (one lane: insertion
   sorts and a merge, :func:`merge_order`, the same order);
5. lanes over the I survivor slots: kept ranks become the parents, culled ranks the next children's rows.

sep-CMA-ES (:func:`cma_kernel`, :mod:`ga.operators_cma`): the samples (lanes over (sample, gene pair);
the normal numbers of :func:`ga.operators_random.sample_normals`, which the numpy engine draws too), their
ranking keys (Deb's rules, :func:`row_key`: the fitness kernel's margins, per chunk lanes over (row, slot)),
the order of the 2I candidates and of the I samples, the update of the mean, both paths, C (lanes over
genes) and sigma (``||p_sigma||`` by ``wp.tile_sum``), and the I best candidates as the elitist parents.

The parents' rows, fitness and the sorted order live in shared tiles for the whole launch; the genes
stay in the engine's global pool (2I rows of G genes per population, row-major: consecutive lanes read
consecutive genes, coalesced on a GPU and sequential on the CPU).
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import warp as wp

from skycache.errors import ConfigError
from skycache.ga import device_data as dd
from skycache.ga import operators_cma as cma
from skycache.ga import operators_random as opr
from skycache.ga.device_engine import KEY_TERMS, SLOT_TERMS, DeviceEngine
from skycache.kernels import warp_backend as wb
from skycache.kernels.warp_backend import WarpBackend

wp.set_module_options({"enable_backward": False})

slot_vec = wp.types.vector(length=SLOT_TERMS, dtype=float)
row_vec = wp.types.vector(length=6, dtype=float)
key_vec = wp.types.vector(length=KEY_TERMS, dtype=float)
key_acc = wp.types.vector(length=8, dtype=float)
UNROLL = 4
"""Crossover items per lane whose parent genes are loaded before any child gene is stored (GPU path)."""
unroll_t = wp.types.vector(length=UNROLL, dtype=float)
TURN_LOW = wp.constant(2 ** (24 - opr.TURN_BITS) - 1)
"""Mask of the bits of ``u * 2^24`` below the turn table's (:func:`turn_cos_sin`)."""
TURN_STEP = wp.constant(opr.TWO_PI / 2**24)
"""The angle of one unit of ``u * 2^24``."""


@wp.struct
class Population:
    """Per-population constants of decoding (``ga.device_data.decode_table``) and fitness (``kernels.params``)."""

    lo: wp.vec3
    span: wp.vec3
    qI: wp.vec3
    qF: wp.vec3
    Pu_max: float
    Ps_max: float
    P_max: float
    Pu_fix: float
    Ps_fix: float
    fixed: int
    tau_max: float
    B: float
    theta: float
    alpha: float
    eta_w0: float
    gain: float
    dt: float
    Pb: float
    harvest: float
    fly: wb.vec6
    Ws: wp.vec3
    Wd: wp.vec3
    box_lo: wp.vec3
    box_hi: wp.vec3
    inv_lo: wp.vec3
    inv_hi: wp.vec3
    qI_param: wp.vec3
    qF_param: wp.vec3
    step_max: float
    inv_step: float
    Pu_lim: float
    Ps_lim: float
    P_lim: float
    inv_pu: float
    inv_ps: float
    inv_p: float
    tol: float
    E0: float
    S: float
    c_r: float
    penalty: float


@wp.func
def inv_scale(h: float) -> float:
    """``1 / max(1, |h|)``: the normalisation of a slack against ``h`` (MODEL.md section 5) as a factor."""
    return 1.0 / wp.max(1.0, wp.abs(h))


@wp.func
def inv_scale3(h: wp.vec3) -> wp.vec3:
    """:func:`inv_scale` per axis."""
    return wp.vec3(inv_scale(h[0]), inv_scale(h[1]), inv_scale(h[2]))


@wp.func
def population(
    table: wp.array2d(dtype=float), params: wp.array2d(dtype=float), b: int, p: int, tau_max: float
) -> Population:
    """The constants of population b (decoding row b, parameter row p)."""
    c = Population()
    c.lo = wp.vec3(table[b, dd.T_LO], table[b, dd.T_LO + 1], table[b, dd.T_LO + 2])
    c.span = wp.vec3(table[b, dd.T_SPAN], table[b, dd.T_SPAN + 1], table[b, dd.T_SPAN + 2])
    c.qI = wp.vec3(table[b, dd.T_QI], table[b, dd.T_QI + 1], table[b, dd.T_QI + 2])
    c.qF = wp.vec3(table[b, dd.T_QF], table[b, dd.T_QF + 1], table[b, dd.T_QF + 2])
    c.Pu_max = table[b, dd.T_PUMAX]
    c.Ps_max = table[b, dd.T_PSMAX]
    c.P_max = table[b, dd.T_PMAX]
    c.Pu_fix = table[b, dd.T_PUFIX]
    c.Ps_fix = table[b, dd.T_PSFIX]
    c.fixed = 0
    if table[b, dd.T_FIXED] > 0.5:
        c.fixed = 1
    c.tau_max = tau_max
    c.B = params[p, wb.C_B]
    c.theta = params[p, wb.C_THETA]
    c.alpha = params[p, wb.C_ALPHA]
    c.eta_w0 = params[p, wb.C_ETA] * params[p, wb.C_W0]
    c.gain = params[p, wb.C_GAIN]
    c.dt = params[p, wb.C_DT]
    c.Pb = params[p, wb.C_PB]
    c.harvest = params[p, wb.C_MU] * c.dt * params[p, wb.C_W0] * params[p, wb.C_PWPT]
    c.fly = wb.flight_coefficients(
        params[p, wb.C_FES],
        c.dt,
        params[p, wb.C_P0],
        params[p, wb.C_P1],
        params[p, wb.C_K1],
        params[p, wb.C_K2],
        params[p, wb.C_K3],
    )
    c.Ws = wb.point(params, p, wb.C_WS)
    c.Wd = wb.point(params, p, wb.C_WD)
    c.box_lo = wb.point(params, p, wb.C_LO)
    c.box_hi = wb.point(params, p, wb.C_HI)
    c.inv_lo = inv_scale3(c.box_lo)
    c.inv_hi = inv_scale3(c.box_hi)
    c.qI_param = wb.point(params, p, wb.C_QI)
    c.qF_param = wb.point(params, p, wb.C_QF)
    c.step_max = params[p, wb.C_STEP]
    c.inv_step = inv_scale(c.step_max)
    c.Pu_lim = params[p, wb.C_PUMAX]
    c.Ps_lim = params[p, wb.C_PSMAX]
    c.P_lim = params[p, wb.C_PMAX]
    c.inv_pu = inv_scale(c.Pu_lim)
    c.inv_ps = inv_scale(c.Ps_lim)
    c.inv_p = inv_scale(c.P_lim)
    c.tol = params[p, wb.C_TOL]
    c.E0 = params[p, wb.C_E0]
    c.S = params[p, wb.C_S]
    c.c_r = params[p, wb.C_CR]
    c.penalty = params[p, wb.C_PEN]
    return c


@wp.func
def box_slack(q: wp.vec3, c: Population) -> float:
    """Worst normalised slack of ``lo <= q <= hi`` (the flight box) at one waypoint."""
    m = float(wb.BIG)
    for i in range(3):
        m = wp.min(m, wp.min((c.box_hi[i] - q[i]) * c.inv_hi[i], (q[i] - c.box_lo[i]) * c.inv_lo[i]))
    return m


@wp.func
def decoded_point(pool: wp.array2d(dtype=float), row: int, i: int, W: int, c: Population) -> wp.vec3:
    """Waypoint ``i + 1`` (``0 <= i < N - 1``) of pool row ``row``: ``lo + g span`` per axis."""
    return wp.vec3(
        c.lo[0] + pool[row, i] * c.span[0],
        c.lo[1] + pool[row, W + i] * c.span[1],
        c.lo[2] + pool[row, 2 * W + i] * c.span[2],
    )


@wp.func
def decoded_radio(pool: wp.array2d(dtype=float), row: int, n: int, N: int, c: Population) -> wp.vec3:
    """``(tau, Pu, Ps)`` of slot ``n + 1``: ``g tau_max``, ``g Pu_max``, ``g min(Ps_max, P_max - Pu)`` (or fixed)."""
    W = N - 1
    t = pool[row, 3 * W + n] * c.tau_max
    if c.fixed == 0:
        pu = pool[row, 3 * W + N + n] * c.Pu_max
        return wp.vec3(t, pu, pool[row, 3 * W + 2 * N + n] * wp.min(c.Ps_max, c.P_max - pu))
    return wp.vec3(t, c.Pu_fix, c.Ps_fix)


@wp.func
def slot_terms(q_prev: wp.vec3, q: wp.vec3, radio: wp.vec3, c: Population) -> slot_vec:
    """One slot from waypoint ``q_prev`` to ``q`` with ``radio = (tau, Pu, Ps)``: its flight + radio energy (9),
    harvested energy (7), ``tau Rd``, ``tau Ru`` (21)-(22) and the worst normalised slack of its step (29f),
    end waypoint (box) and bounds (29e), (29h)."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    d2 = wb.distances(q, c.Ws, c.Wd)
    g_su = wb.path_gain(d2[0], c.alpha)
    g_du = wb.path_gain(d2[1], c.alpha)
    D = wb.step_lengths(q_prev, q)
    spent = wb.flight_energy(D, c.fly) + wb.radio_energy(t, c.dt, c.Pb, pu)
    harvest = wb.harvested_energy(t, g_su, c.harvest)
    tRd = t * wb.sink_rate(c.B, c.theta, c.eta_w0, c.gain, ps, pu, g_su, g_du)
    tRu = t * wb.uplink_rate(c.B, c.theta, ps, g_su)
    slack = wp.min((c.step_max - D) * c.inv_step, box_slack(q, c))
    slack = wp.min(slack, wp.min(1.0 - t, t))
    slack = wp.min(slack, wp.min((c.Pu_lim - pu) * c.inv_pu, pu))
    slack = wp.min(slack, wp.min((c.Ps_lim - ps) * c.inv_ps, ps))
    slack = wp.min(slack, (c.P_lim - (pu + ps)) * c.inv_p)
    return slot_vec(spent, harvest, tRd, tRu, slack)


@wp.func
def decoded_slot(pool: wp.array2d(dtype=float), row: int, n: int, N: int, c: Population) -> slot_vec:
    """:func:`slot_terms` of slot ``n + 1`` of pool row ``row``, decoded as :func:`ga.encoding.decode` (float32)."""
    W = N - 1
    q_prev = c.qI
    if n > 0:
        q_prev = decoded_point(pool, row, n - 1, W, c)
    q = c.qF
    if n < W:
        q = decoded_point(pool, row, n, W, c)
    return slot_terms(q_prev, q, decoded_radio(pool, row, n, N, c), c)


@wp.func
def row_start(c: Population) -> row_vec:
    """Running sums of a row before its first slot: spent, gained (E0), sum tau Rd, sum tau Ru, worst slack, (29d) ok."""
    return row_vec(0.0, c.E0, 0.0, 0.0, wb.BIG, 1.0)


@wp.func
def add_slot(acc: row_vec, v: slot_vec, c: Population) -> row_vec:
    """The running sums after one more slot, in slot order; (29d) is checked on the energy spent and gained so far."""
    spent = acc[0] + v[0]
    gained = acc[1] + v[1]
    ok = acc[5]
    if gained - spent < -c.tol * wp.max(1.0, wp.abs(gained)):
        ok = 0.0
    return row_vec(spent, gained, acc[2] + v[2], acc[3] + v[3], wp.min(acc[4], v[4]), ok)


@wp.func
def row_fitness(acc: row_vec, c: Population) -> float:
    """GA fitness (MODEL.md section 6) from a row's running sums: 0 unless every hard constraint holds
    ((29d) at every slot, the worst slack of speed, box, bounds, the end points and (29b)), ``penalty F``
    when only (29c) fails, else the objective ``F = dt sum tau Rd``."""
    F = c.dt * acc[2]
    U = c.dt * acc[3]
    m_end = -wp.max(wp.length(c.qI - c.qI_param), wp.length(c.qF - c.qF_param))
    worst = wp.min(wp.min(acc[4], m_end), wp.min(box_slack(c.qI, c), wb.relaxed(F, U + c.c_r * c.S)))
    fit = 0.0
    if worst >= -c.tol and acc[5] > 0.5:
        fit = F
        if wb.relaxed(c.S, F) < -c.tol:
            fit = c.penalty * F
    return fit


@wp.func
def serial_fitness(pool: wp.array2d(dtype=float), row: int, N: int, c: Population) -> float:
    """Fitness of pool row ``row`` by one lane walking its slots (the CPU path)."""
    W = N - 1
    acc = row_start(c)
    q_prev = c.qI
    for n in range(N):
        q = c.qF
        if n < W:
            q = decoded_point(pool, row, n, W, c)
        acc = add_slot(acc, slot_terms(q_prev, q, decoded_radio(pool, row, n, N, c), c), c)
        q_prev = q
    return row_fitness(acc, c)


@wp.func
def buffered_fitness(slots: Any, off: int, N: int, c: Population) -> float:
    """Fitness of the row whose slot terms start at ``slots[off]`` (the row pass of the GPU path)."""
    acc = row_start(c)
    for n in range(N):
        acc = add_slot(acc, slots[off + n], c)
    return row_fitness(acc, c)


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
    items = chunk * N
    chunks = -(-I // chunk)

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
        if active[b] == 0:
            for s in range(lane, I, bd):
                new_alive[b, s] = alive[b, s]
                new_free[b, s] = free[b, s]
            return
        c = population(table, params, b, pop_param[b], tau_max)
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
            slots = wp.tile_zeros(shape=(items,), dtype=slot_vec, storage="shared")
            pair_f = wp.tile_zeros(shape=(h,), dtype=wp.int32, storage="shared")
            pair_m = wp.tile_zeros(shape=(h,), dtype=wp.int32, storage="shared")
            pair_u = wp.tile_zeros(shape=(h,), dtype=float, storage="shared")
        if wp.static(merge):
            pk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            pi = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
            kk = wp.tile_zeros(shape=(I,), dtype=float, storage="shared")
            ki = wp.tile_zeros(shape=(I,), dtype=wp.int32, storage="shared")
        rounds_I = (I + bd - 1) // bd
        rounds_h = (h + bd - 1) // bd
        rounds_genes = (h * G + bd * UNROLL - 1) // (bd * UNROLL)
        rounds_2I = (2 * I + bd - 1) // bd
        rounds_items = (items + bd - 1) // bd
        rounds_rows = (chunk + bd - 1) // bd
        for r in range(rounds_I):
            s = r * bd + lane
            sc = wp.min(s, I - 1)
            row = alive[b, sc]
            wp.tile_scatter_masked(s_alive, sc, row, s < I)
            wp.tile_scatter_masked(s_free, sc, free[b, sc], s < I)
            wp.tile_scatter_masked(s_fit, sc, pool_fit[base + row], s < I)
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
            if wp.static(serial):
                for j in range(n_mut):
                    row = base + s_free[perm[b, j]]
                    for blk in range(starts.shape[0]):
                        pool[row, mut_pos[b * n_mut + j, blk]] = mut_val[b * n_mut + j, blk]
            wp.tile_scatter_masked(n_fit, 0, 0.0, False)
            # 3. offspring fitness: one lane row by row, or per chunk lanes over (row, slot), then over rows
            if wp.static(serial):
                for i in range(I):
                    wp.tile_scatter_masked(s_fit, I + i, serial_fitness(pool, base + s_free[i], N, c), True)
            else:
                for ch in range(chunks):
                    c0 = ch * chunk
                    for r in range(rounds_items):
                        e = r * bd + lane
                        i_loc = e // N
                        child = c0 + i_loc
                        ok = e < items and child < I
                        value = slot_vec()
                        if ok:
                            value = decoded_slot(pool, base + s_free[child], e - i_loc * N, N, c)
                        wp.tile_scatter_masked(slots, wp.min(e, items - 1), value, ok)
                    for r in range(rounds_rows):
                        t = r * bd + lane
                        child = c0 + t
                        ok = t < chunk and child < I
                        fit = 0.0
                        if ok:
                            fit = buffered_fitness(slots, t * N, N, c)
                        wp.tile_scatter_masked(s_fit, I + wp.min(child, I - 1), fit, ok)
            # 4. stable descending order of the 2I candidates
            if wp.static(merge):
                merge_order(s_fit, order, order_fit, pk, pi, kk, ki, I)
            else:
                for r in range(rounds_2I):
                    e = r * bd + lane
                    ec = wp.min(e, 2 * I - 1)
                    key = s_fit[ec]
                    rank = int(0)  # noqa: UP018, RUF046 (Warp: declared with its type, it changes in a loop)
                    for cc in range(2 * I):
                        other = s_fit[cc]
                        if other > key or (other == key and cc < ec):
                            rank += 1
                    wp.tile_scatter_masked(order, rank, ec, e < 2 * I)
                    wp.tile_scatter_masked(order_fit, rank, key, e < 2 * I)
            # 5. survivors: kept ranks -> parents (best first), culled ranks -> rows of the next children
            for r in range(rounds_I):
                s = r * bd + lane
                sc = wp.min(s, I - 1)
                kept = keep[sc]
                wp.tile_scatter_masked(n_alive, sc, candidate_row(s_alive, s_free, order[kept], I), s < I)
                wp.tile_scatter_masked(n_free, sc, candidate_row(s_alive, s_free, order[cull[sc]], I), s < I)
                wp.tile_scatter_masked(n_fit, sc, order_fit[kept], s < I)
            for r in range(rounds_I):
                s = r * bd + lane
                sc = wp.min(s, I - 1)
                wp.tile_scatter_masked(s_alive, sc, n_alive[sc], s < I)
                wp.tile_scatter_masked(s_free, sc, n_free[sc], s < I)
                wp.tile_scatter_masked(s_fit, sc, n_fit[sc], s < I)
        for s in range(lane, I, bd):
            new_alive[b, s] = s_alive[s]
            new_free[b, s] = s_free[s]
            pool_fit[base + s_alive[s]] = s_fit[s]
            if K > 0:
                pool_fit[base + s_free[s]] = order_fit[cull[s]]
        if lane == 0:
            best[b] = s_fit[0]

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


@wp.func
def box_margin_at(q: wp.vec3, c: Population) -> float:
    """Normalised slack of the flight box at one waypoint, divided as :func:`kernels.warp_backend.box_margin`
    (its minimum over the waypoints is that function's, float32 rounding being monotone)."""
    return wb.box_margin(q, q, c.box_lo, c.box_hi)


@wp.func
def key_physics(q_prev: wp.vec3, q: wp.vec3, radio: wp.vec3, c: Population) -> wp.vec4:
    """One slot's flight + radio energy (9), harvest (7), ``tau Rd`` and ``tau Ru`` (21)-(22)."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    d2 = wb.distances(q, c.Ws, c.Wd)
    g_su = wb.path_gain(d2[0], c.alpha)
    g_du = wb.path_gain(d2[1], c.alpha)
    return wp.vec4(
        wb.flight_energy(wb.step_lengths(q_prev, q), c.fly) + wb.radio_energy(t, c.dt, c.Pb, pu),
        wb.harvested_energy(t, g_su, c.harvest),
        t * wb.sink_rate(c.B, c.theta, c.eta_w0, c.gain, ps, pu, g_su, g_du),
        t * wb.uplink_rate(c.B, c.theta, ps, g_su),
    )


@wp.func
def key_terms(q_prev: wp.vec3, q: wp.vec3, radio: wp.vec3, c: Population) -> key_vec:
    """One slot's :func:`key_physics` and its slacks of (29f), the box and the bounds (29e), (29h), each as
    :func:`kernels.warp_backend.fitness_kernel` divides it."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    e = key_physics(q_prev, q, radio, c)
    return key_vec(
        e[0],
        e[1],
        e[2],
        e[3],
        wb.relaxed(wb.step_lengths(q_prev, q), c.step_max),
        box_margin_at(q, c),
        wb.bounds_margin(t, t, pu, pu, ps, ps, pu + ps, c.Pu_lim, c.Ps_lim, c.P_lim),
    )


@wp.func
def decoded_key_terms(pool: wp.array2d(dtype=float), row: int, n: int, N: int, c: Population) -> key_vec:
    """:func:`key_terms` of slot ``n + 1`` of pool row ``row``."""
    W = N - 1
    q_prev = c.qI
    if n > 0:
        q_prev = decoded_point(pool, row, n - 1, W, c)
    q = c.qF
    if n < W:
        q = decoded_point(pool, row, n, W, c)
    return key_terms(q_prev, q, decoded_radio(pool, row, n, N, c), c)


@wp.func
def key_start(c: Population) -> key_acc:
    """A row's sums before its first slot: spent, gained (E0), sum tau Rd, sum tau Ru and the worst
    slack of (29d), (29f), the box (its first waypoint qI) and the bounds."""
    return key_acc(0.0, c.E0, 0.0, 0.0, wb.BIG, wb.BIG, box_margin_at(c.qI, c), wb.BIG)


@wp.func
def add_key_slot(acc: key_acc, v: key_vec) -> key_acc:
    """The sums after one more slot, in slot order; (29d)'s slack ``relaxed(spent, gained)`` at every slot."""
    spent = acc[0] + v[0]
    gained = acc[1] + v[1]
    return key_acc(
        spent,
        gained,
        acc[2] + v[2],
        acc[3] + v[3],
        wp.min(acc[4], wb.relaxed(spent, gained)),
        wp.min(acc[5], v[4]),
        wp.min(acc[6], v[5]),
        wp.min(acc[7], v[6]),
    )


@wp.func
def row_key(acc: key_acc, c: Population) -> float:
    """Deb's ranking key (:func:`ga.operators_feasibility.ranking_key`) from a row's sums: the GA fitness
    (MODEL.md section 6) where positive, else minus the summed violation of the margins of GA_HARD
    (speed, end points, box, bounds, energy, (29b)), as the fitness kernel's margins give them."""
    F = c.dt * acc[2]
    U = c.dt * acc[3]
    m_end = -wp.max(wp.length(c.qI - c.qI_param), wp.length(c.qF - c.qF_param))
    m_29b = wb.relaxed(F, U + c.c_r * c.S)
    hard = wp.min(wp.min(wp.min(acc[5], m_end), wp.min(acc[6], acc[7])), wp.min(acc[4], m_29b))
    fit = float(0.0)  # noqa: UP018
    if hard >= -c.tol:
        fit = F
        if wb.relaxed(c.S, F) < -c.tol:
            fit = c.penalty * F
    if fit <= 0.0:
        v = wp.max(0.0, -acc[5]) + wp.max(0.0, -m_end)
        v = v + wp.max(0.0, -acc[6])
        v = v + wp.max(0.0, -acc[7])
        v = v + wp.max(0.0, -acc[4])
        fit = -(v + wp.max(0.0, -m_29b))
    return fit


@wp.func
def serial_key(pool: wp.array2d(dtype=float), row: int, N: int, c: Population) -> float:
    """Ranking key of pool row ``row`` by one lane walking its slots (the CPU path): the sums of
    :func:`add_key_slot` in slot order, and the slacks of (29f), the box and the bounds once per row from the
    row's extremes (step length; waypoints, qI and qF included; tau, Pu, Ps, Pu + Ps), as the fitness kernel
    takes them. Each slack is a monotone rounded function of its quantity, so this is the minimum of
    :func:`key_terms`' per-slot slacks bit for bit, without their 11 divisions per slot."""
    W = N - 1
    spent = float(0.0)  # noqa: UP018 (Warp: declared with its type, it changes in a loop)
    gained = c.E0
    rd = float(0.0)  # noqa: UP018
    ru = float(0.0)  # noqa: UP018
    m_energy = float(wb.BIG)
    D_max = float(0.0)  # noqa: UP018
    q_min = c.qI
    q_max = c.qI
    r_min = wp.vec3(wb.BIG, wb.BIG, wb.BIG)  # tau, Pu, Ps
    r_max = wp.vec3(-wb.BIG, -wb.BIG, -wb.BIG)
    sum_max = float(-wb.BIG)
    q_prev = c.qI
    for n in range(N):
        q = c.qF
        if n < W:
            q = decoded_point(pool, row, n, W, c)
        radio = decoded_radio(pool, row, n, N, c)
        e = key_physics(q_prev, q, radio, c)
        spent = spent + e[0]
        gained = gained + e[1]
        rd = rd + e[2]
        ru = ru + e[3]
        m_energy = wp.min(m_energy, wb.relaxed(spent, gained))
        D_max = wp.max(D_max, wb.step_lengths(q_prev, q))
        q_min = wp.min(q_min, q)
        q_max = wp.max(q_max, q)
        r_min = wp.min(r_min, radio)
        r_max = wp.max(r_max, radio)
        sum_max = wp.max(sum_max, radio[1] + radio[2])
        q_prev = q
    bounds = wb.bounds_margin(
        r_min[0], r_max[0], r_min[1], r_max[1], r_min[2], r_max[2], sum_max, c.Pu_lim, c.Ps_lim, c.P_lim
    )
    box = wb.box_margin(q_min, q_max, c.box_lo, c.box_hi)
    return row_key(key_acc(spent, gained, rd, ru, m_energy, wb.relaxed(D_max, c.step_max), box, bounds), c)


@wp.func
def buffered_key(slots: Any, off: int, N: int, c: Population) -> float:
    """Ranking key of the row whose slot terms start at ``slots[off]`` (the row pass of the GPU path)."""
    acc = key_start(c)
    for n in range(N):
        acc = add_key_slot(acc, slots[off + n])
    return row_key(acc, c)


@functools.cache
def cma_kernel(I: int, N: int, G: int, chunk: int, serial: bool, merge: bool, replica: int = 0) -> wp.Kernel:
    """The sep-CMA-ES kernel (:mod:`ga.operators_cma`) for I samples per generation, N slots and G genes;
    ``serial``: one lane per population (the CPU: samples and slots walked row by row), else lanes over
    (sample, gene pair), (row, slot) in chunks of ``chunk`` rows, candidates and genes, with block reductions
    (``wp.tile_sum``) for ``||p_sigma||``; ``merge`` (one lane) or rank sort. ``replica`` as :func:`paper_kernel`."""
    mu = I // 2
    I2 = 2 * I
    P = (G + 1) // 2
    items = chunk * N
    chunks = -(-I // chunk)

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
        if active[b] == 0:
            for s in range(lane, I, bd):
                new_alive[b, s] = alive[b, s]
                new_free[b, s] = free[b, s]
            return
        c = population(table, params, b, pop_param[b], tau_max)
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
        rounds_I = (I + bd - 1) // bd
        rounds_G = (G + bd - 1) // bd
        rounds_2I = (I2 + bd - 1) // bd
        rounds_samples = (I * P + bd - 1) // bd
        rounds_items = (items + bd - 1) // bd
        rounds_rows = (chunk + bd - 1) // bd
        for r in range(rounds_I):
            s = r * bd + lane
            sc = wp.min(s, I - 1)
            row = alive[b, sc]
            wp.tile_scatter_masked(s_alive, sc, row, s < I)
            wp.tile_scatter_masked(s_free, sc, free[b, sc], s < I)
            wp.tile_scatter_masked(s_fit, sc, pool_fit[base + row], s < I)
        sg = sigma[b]
        for k in range(K):
            gen = gen0 + k
            # 1. samples x_i = clip(m + sigma sqrt(C) z_i, 0, 1) on the evolved genes into the free rows
            for r in range(rounds_G):
                g = r * bd + lane
                gc = wp.min(g, G - 1)
                wp.tile_scatter_masked(sd, gc, sg * wp.sqrt(C[b, gc]), g < G)
            if wp.static(serial):
                for i in range(I):
                    st = wp.rand_init(seeds[b], gen * I + i)
                    row = base + s_free[i]
                    for k2 in range(P):
                        g1 = wp.min(2 * k2 + 1, G - 1)
                        sample_pair(pool, row, st, k2, mean[b, 2 * k2], mean[b, g1], sd, G, mask, turn)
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
                for i in range(I):
                    wp.tile_scatter_masked(s_fit, I + i, serial_key(pool, base + s_free[i], N, c), True)
            else:
                for ch in range(chunks):
                    c0 = ch * chunk
                    for r in range(rounds_items):
                        e = r * bd + lane
                        i_loc = e // N
                        child = c0 + i_loc
                        ok = e < items and child < I
                        value = key_vec()
                        if ok:
                            value = decoded_key_terms(pool, base + s_free[child], e - i_loc * N, N, c)
                        wp.tile_scatter_masked(slots, wp.min(e, items - 1), value, ok)
                    for r in range(rounds_rows):
                        t = r * bd + lane
                        child = c0 + t
                        ok = t < chunk and child < I
                        key = 0.0
                        if ok:
                            key = buffered_key(slots, t * N, N, c)
                        wp.tile_scatter_masked(s_fit, I + wp.min(child, I - 1), key, ok)
            # 3. stable descending order of the 2I candidates and of the I samples (kid: sample indices)
            if wp.static(merge):
                merge_order(s_fit, order, order_fit, pk, pi, kk, ki, I)
                for j in range(I):
                    wp.tile_scatter_masked(kid, j, ki[j] - I, True)
            else:
                for r in range(rounds_2I):
                    e = r * bd + lane
                    ec = wp.min(e, I2 - 1)
                    key = s_fit[ec]
                    rank = int(0)  # noqa: UP018, RUF046 (Warp: declared with its type, it changes in a loop)
                    krank = int(0)  # noqa: UP018, RUF046
                    for cc2 in range(I2):
                        other = s_fit[cc2]
                        if other > key or (other == key and cc2 < ec):
                            rank += 1
                            if cc2 >= I:
                                krank += 1
                    wp.tile_scatter_masked(order, rank, ec, e < I2)
                    wp.tile_scatter_masked(order_fit, rank, key, e < I2)
                    wp.tile_scatter_masked(kid, wp.min(krank, I - 1), ec - I, e < I2 and ec >= I)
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
            for r in range(rounds_I):
                s = r * bd + lane
                sc = wp.min(s, I - 1)
                wp.tile_scatter_masked(n_alive, sc, candidate_row(s_alive, s_free, order[sc], I), s < I)
                wp.tile_scatter_masked(n_free, sc, candidate_row(s_alive, s_free, order[I + sc], I), s < I)
            for r in range(rounds_I):
                s = r * bd + lane
                sc = wp.min(s, I - 1)
                wp.tile_scatter_masked(s_alive, sc, n_alive[sc], s < I)
                wp.tile_scatter_masked(s_free, sc, n_free[sc], s < I)
                wp.tile_scatter_masked(s_fit, sc, order_fit[sc], s < I)
        for s in range(lane, I, bd):
            new_alive[b, s] = s_alive[s]
            new_free[b, s] = s_free[s]
            pool_fit[base + s_alive[s]] = s_fit[s]
            if K > 0:
                pool_fit[base + s_free[s]] = order_fit[I + s]
        if lane == 0:
            best[b] = s_fit[0]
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
        one per thread over contiguous ranges of populations."""
        cfg, f = self.config, self.fit_batch.fields
        lanes = 1 if self.be.device == "cpu" and not wp.config.enable_cpu_blocks else self.block_dim
        if self.merge and lanes > 1:
            raise ConfigError(f"GA engine sort = 'merge' with {lanes} lanes per population: use sort='rank'")
        args = [
            self.pool,
            self.pool_fit,
            self.alive[src],
            self.free[src],
            self.active,
            self.seeds,
            int(self.gen),
            int(generations),
            cfg.mutants,
            self.starts,
            self.lengths,
            self.gene_block,
            self.keep,
            self.cull,
            self.table,
            float(cfg.tau_max),
            f["params"],
            self.pop_param,
            self.perm,
            self.mut_of,
            self.mut_pos,
            self.mut_val,
            self.alive[1 - src],
            self.free[1 - src],
            self.best,
        ]

        if cfg.operators == "sep-cma":
            args = [
                self.pool,
                self.pool_fit,
                self.alive[src],
                self.free[src],
                self.active,
                self.seeds,
                int(self.gen),
                int(generations),
                self.mask,
                self.table,
                float(cfg.tau_max),
                f["params"],
                self.pop_param,
                self.weights,
                self.cma_table,
                self.turn,
                self.mean,
                self.C,
                self.sigma,
                self.ps,
                self.pc,
                self.alive[1 - src],
                self.free[1 - src],
                self.best,
            ]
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
