"""The Taichi GA engine: K generations of every population in one kernel call, a block per population.

It mirrors :mod:`ga.warp_engine` function for function (same phases, draws and arithmetic, float32; on a
GPU the crossover runs lanes over the genes of :data:`UNROLL` pairs at a time and the plan permutes the
population's scratch row instead of a local vector). The kernel's parallel loop runs ``B * block_dim`` lanes, ``block_dim`` per population: on a GPU one CUDA
block (``ti.loop_config(block_dim=...)``, a barrier ``ti.simt.block.sync()`` between phases), on the CPU
one lane (``block_dim = 1``), so Taichi's thread pool runs the populations on every core and each walks
its phases serially. A population's working state (parent rows, candidate fitness, the sorted order,
the per-slot terms of the GPU fitness pass) lives in its own rows of global scratch arrays, which a
block's threads share through the L1 cache.
"""

# no `from __future__ import annotations`: Taichi reads the annotations of ti.func/ti.kernel as objects

import functools

import taichi as ti

from skycache.ga import device_data as dd
from skycache.ga import operators_cma as cma
from skycache.ga import operators_random as opr
from skycache.ga.device_engine import KEY_TERMS, SLOT_TERMS, DeviceEngine
from skycache.kernels import taichi_backend as tb
from skycache.kernels.taichi_backend import TaichiBackend

f32_1d = ti.types.ndarray(dtype=ti.f32, ndim=1)
f32_2d = ti.types.ndarray(dtype=ti.f32, ndim=2)
f32_3d = ti.types.ndarray(dtype=ti.f32, ndim=3)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2d = ti.types.ndarray(dtype=ti.i32, ndim=2)
vec2 = ti.math.vec2
vec3 = ti.math.vec3
vec4 = ti.math.vec4
TURN_LOW = 2 ** (24 - opr.TURN_BITS) - 1
"""Mask of the bits of ``u * 2^24`` below the turn table's (:func:`turn_cos_sin`)."""
TURN_STEP = opr.TWO_PI / 2**24
"""The angle of one unit of ``u * 2^24``."""
slot_vec = ti.types.vector(SLOT_TERMS, ti.f32)
row_vec = ti.types.vector(6, ti.f32)
key_vec = ti.types.vector(KEY_TERMS, ti.f32)
key_acc = ti.types.vector(8, ti.f32)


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


Population = ti.types.struct(
    lo=vec3,
    span=vec3,
    qI=vec3,
    qF=vec3,
    Pu_max=ti.f32,
    Ps_max=ti.f32,
    P_max=ti.f32,
    Pu_fix=ti.f32,
    Ps_fix=ti.f32,
    fixed=ti.i32,
    tau_max=ti.f32,
    B=ti.f32,
    theta=ti.f32,
    alpha=ti.f32,
    eta_w0=ti.f32,
    gain=ti.f32,
    dt=ti.f32,
    Pb=ti.f32,
    harvest=ti.f32,
    fly=tb.vec6,
    Ws=vec3,
    Wd=vec3,
    box_lo=vec3,
    box_hi=vec3,
    inv_lo=vec3,
    inv_hi=vec3,
    qI_param=vec3,
    qF_param=vec3,
    step_max=ti.f32,
    inv_step=ti.f32,
    Pu_lim=ti.f32,
    Ps_lim=ti.f32,
    P_lim=ti.f32,
    inv_pu=ti.f32,
    inv_ps=ti.f32,
    inv_p=ti.f32,
    tol=ti.f32,
    E0=ti.f32,
    S=ti.f32,
    c_r=ti.f32,
    penalty=ti.f32,
)
"""Per-population constants of decoding (``ga.device_data.decode_table``) and fitness (``kernels.params``)."""
Pair = ti.types.struct(rf=ti.i32, rm=ti.i32, u=ti.f32)
"""A parent pair: the pool rows of father and mother and the crossover weight u."""
UNROLL = 4
"""Pairs whose parent genes a lane loads before it stores any child gene (GPU path)."""


@ti.func
def inv_scale(h: ti.f32) -> ti.f32:
    """``1 / max(1, |h|)``: the normalisation of a slack against ``h`` (MODEL.md section 5) as a factor."""
    return 1.0 / ti.max(1.0, ti.abs(h))


@ti.func
def inv_scale3(h: vec3) -> vec3:
    """:func:`inv_scale` per axis."""
    return vec3(inv_scale(h[0]), inv_scale(h[1]), inv_scale(h[2]))


@ti.func
def table_point(table: ti.template(), b: ti.i32, col: ti.template()) -> vec3:
    """The 3-vector in columns ``col .. col + 2`` of decoding row b."""
    return vec3(table[b, col], table[b, col + 1], table[b, col + 2])


@ti.func
def population(
    table: ti.template(), params: ti.template(), b: ti.i32, p: ti.i32, tau_max: ti.f32
) -> Population:
    """The constants of population b (decoding row b, parameter row p)."""
    dt = params[p, tb.C_DT]
    box_lo = tb.point(params, p, tb.C_LO)
    box_hi = tb.point(params, p, tb.C_HI)
    step_max = params[p, tb.C_STEP]
    Pu_lim = params[p, tb.C_PUMAX]
    Ps_lim = params[p, tb.C_PSMAX]
    P_lim = params[p, tb.C_PMAX]
    return Population(
        lo=table_point(table, b, dd.T_LO),
        span=table_point(table, b, dd.T_SPAN),
        qI=table_point(table, b, dd.T_QI),
        qF=table_point(table, b, dd.T_QF),
        Pu_max=table[b, dd.T_PUMAX],
        Ps_max=table[b, dd.T_PSMAX],
        P_max=table[b, dd.T_PMAX],
        Pu_fix=table[b, dd.T_PUFIX],
        Ps_fix=table[b, dd.T_PSFIX],
        fixed=1 if table[b, dd.T_FIXED] > 0.5 else 0,
        tau_max=tau_max,
        B=params[p, tb.C_B],
        theta=params[p, tb.C_THETA],
        alpha=params[p, tb.C_ALPHA],
        eta_w0=params[p, tb.C_ETA] * params[p, tb.C_W0],
        gain=params[p, tb.C_GAIN],
        dt=dt,
        Pb=params[p, tb.C_PB],
        harvest=params[p, tb.C_MU] * dt * params[p, tb.C_W0] * params[p, tb.C_PWPT],
        fly=tb.flight_coefficients(
            params[p, tb.C_FES],
            dt,
            params[p, tb.C_P0],
            params[p, tb.C_P1],
            params[p, tb.C_K1],
            params[p, tb.C_K2],
            params[p, tb.C_K3],
        ),
        Ws=tb.point(params, p, tb.C_WS),
        Wd=tb.point(params, p, tb.C_WD),
        box_lo=box_lo,
        box_hi=box_hi,
        inv_lo=inv_scale3(box_lo),
        inv_hi=inv_scale3(box_hi),
        qI_param=tb.point(params, p, tb.C_QI),
        qF_param=tb.point(params, p, tb.C_QF),
        step_max=step_max,
        inv_step=inv_scale(step_max),
        Pu_lim=Pu_lim,
        Ps_lim=Ps_lim,
        P_lim=P_lim,
        inv_pu=inv_scale(Pu_lim),
        inv_ps=inv_scale(Ps_lim),
        inv_p=inv_scale(P_lim),
        tol=params[p, tb.C_TOL],
        E0=params[p, tb.C_E0],
        S=params[p, tb.C_S],
        c_r=params[p, tb.C_CR],
        penalty=params[p, tb.C_PEN],
    )


@ti.func
def box_slack(q: vec3, c: Population) -> ti.f32:
    """Worst normalised slack of ``lo <= q <= hi`` (the flight box) at one waypoint."""
    m = tb.BIG
    for i in ti.static(range(3)):
        m = ti.min(m, (c.box_hi[i] - q[i]) * c.inv_hi[i], (q[i] - c.box_lo[i]) * c.inv_lo[i])
    return m


@ti.func
def decoded_point(pool: ti.template(), row: ti.i32, i: ti.i32, W: ti.i32, c: Population) -> vec3:
    """Waypoint ``i + 1`` (``0 <= i < N - 1``) of pool row ``row``: ``lo + g span`` per axis."""
    return vec3(
        c.lo[0] + pool[row, i] * c.span[0],
        c.lo[1] + pool[row, W + i] * c.span[1],
        c.lo[2] + pool[row, 2 * W + i] * c.span[2],
    )


@ti.func
def decoded_radio(pool: ti.template(), row: ti.i32, n: ti.i32, N: ti.i32, c: Population) -> vec3:
    """``(tau, Pu, Ps)`` of slot ``n + 1``: ``g tau_max``, ``g Pu_max``, ``g min(Ps_max, P_max - Pu)`` (or fixed)."""
    W = N - 1
    out = vec3(pool[row, 3 * W + n] * c.tau_max, c.Pu_fix, c.Ps_fix)
    if c.fixed == 0:
        pu = pool[row, 3 * W + N + n] * c.Pu_max
        out[1] = pu
        out[2] = pool[row, 3 * W + 2 * N + n] * ti.min(c.Ps_max, c.P_max - pu)
    return out


@ti.func
def slot_terms(q_prev: vec3, q: vec3, radio: vec3, c: Population) -> slot_vec:
    """One slot from waypoint ``q_prev`` to ``q`` with ``radio = (tau, Pu, Ps)``: its flight + radio energy (9),
    harvested energy (7), ``tau Rd``, ``tau Ru`` (21)-(22) and the worst normalised slack of its step (29f),
    end waypoint (box) and bounds (29e), (29h)."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    d2 = tb.distances(q, c.Ws, c.Wd)
    g_su = tb.path_gain(d2[0], c.alpha)
    g_du = tb.path_gain(d2[1], c.alpha)
    D = tb.step_lengths(q_prev, q)
    spent = tb.flight_energy(D, c.fly) + tb.radio_energy(t, c.dt, c.Pb, pu)
    harvest = tb.harvested_energy(t, g_su, c.harvest)
    tRd = t * tb.sink_rate(c.B, c.theta, c.eta_w0, c.gain, ps, pu, g_su, g_du)
    tRu = t * tb.uplink_rate(c.B, c.theta, ps, g_su)
    slack = ti.min(
        (c.step_max - D) * c.inv_step,
        box_slack(q, c),
        1.0 - t,
        t,
        (c.Pu_lim - pu) * c.inv_pu,
        pu,
        (c.Ps_lim - ps) * c.inv_ps,
        ps,
        (c.P_lim - (pu + ps)) * c.inv_p,
    )
    return slot_vec(spent, harvest, tRd, tRu, slack)


@ti.func
def decoded_slot(pool: ti.template(), row: ti.i32, n: ti.i32, N: ti.i32, c: Population) -> slot_vec:
    """:func:`slot_terms` of slot ``n + 1`` of pool row ``row``, decoded as :func:`ga.encoding.decode` (float32)."""
    W = N - 1
    q_prev = c.qI
    if n > 0:
        q_prev = decoded_point(pool, row, n - 1, W, c)
    q = c.qF
    if n < W:
        q = decoded_point(pool, row, n, W, c)
    return slot_terms(q_prev, q, decoded_radio(pool, row, n, N, c), c)


@ti.func
def row_start(c: Population) -> row_vec:
    """Running sums of a row before its first slot: spent, gained (E0), sum tau Rd, sum tau Ru, worst slack, (29d) ok."""
    return row_vec(0.0, c.E0, 0.0, 0.0, tb.BIG, 1.0)


@ti.func
def add_slot(acc: row_vec, v: slot_vec, c: Population) -> row_vec:
    """The running sums after one more slot, in slot order; (29d) is checked on the energy spent and gained so far."""
    spent = acc[0] + v[0]
    gained = acc[1] + v[1]
    ok = acc[5]
    if gained - spent < -c.tol * ti.max(1.0, ti.abs(gained)):
        ok = 0.0
    return row_vec(spent, gained, acc[2] + v[2], acc[3] + v[3], ti.min(acc[4], v[4]), ok)


@ti.func
def row_fitness(acc: row_vec, c: Population) -> ti.f32:
    """GA fitness (MODEL.md section 6) from a row's running sums: 0 unless every hard constraint holds
    ((29d) at every slot, the worst slack of speed, box, bounds, the end points and (29b)), ``penalty F``
    when only (29c) fails, else the objective ``F = dt sum tau Rd``."""
    F = c.dt * acc[2]
    U = c.dt * acc[3]
    m_end = -ti.max((c.qI - c.qI_param).norm(), (c.qF - c.qF_param).norm())
    worst = ti.min(acc[4], m_end, box_slack(c.qI, c), tb.relaxed(F, U + c.c_r * c.S))
    fit = 0.0
    if worst >= -c.tol and acc[5] > 0.5:
        fit = F
        if tb.relaxed(c.S, F) < -c.tol:
            fit = c.penalty * F
    return fit


@ti.func
def serial_fitness(pool: ti.template(), row: ti.i32, N: ti.i32, c: Population) -> ti.f32:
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


@ti.func
def buffered_fitness(slots: ti.template(), b: ti.i32, off: ti.i32, N: ti.i32, c: Population) -> ti.f32:
    """Fitness of the row whose slot terms start at ``slots[b, off]`` (the row pass of the GPU path)."""
    acc = row_start(c)
    for n in range(N):
        v = slot_vec(0.0)
        for k in ti.static(range(SLOT_TERMS)):
            v[k] = slots[b, off + n, k]
        acc = add_slot(acc, v, c)
    return row_fitness(acc, c)


@ti.func
def mutation_plan(
    seed: ti.i32,
    offset: ti.i32,
    b: ti.i32,
    I: ti.i32,
    n_mut: ti.i32,
    starts: ti.template(),
    lengths: ti.template(),
    perm: ti.template(),
    mut_of: ti.template(),
    mut_pos: ti.template(),
    mut_val: ti.template(),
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
def pair_parents(
    seeds: ti.template(), alive: ti.template(), b: ti.i32, base: ti.i32, offset: ti.i32, I: ti.i32
) -> Pair:
    """The pool rows of a pair's two distinct uniform parents and its crossover weight, from the stream
    ``(seeds[b], offset)`` (:func:`ga.warp_engine.paper_kernel`'s pair draws)."""
    state = rand_pcg(rand_init(seeds[b], offset))
    f = below(unit(state), I)
    state = rand_pcg(state)
    m = (f + 1 + below(unit(state), I - 1)) % I
    state = rand_pcg(state)
    return Pair(rf=base + alive[b, f], rm=base + alive[b, m], u=unit(state))


@ti.func
def mutated(
    value: ti.f32, j: ti.i32, blk: ti.i32, g: ti.i32, mut_pos: ti.template(), mut_val: ti.template()
) -> ti.f32:
    """Gene g (of evolved block blk) of an offspring with plan entry j (-1: not a mutant) after mutation."""
    out = value
    if j >= 0:  # noqa: SIM102 (Taichi's `and` evaluates both sides: mut_pos[-1] must not be read)
        if mut_pos[j, blk] == g:
            out = mut_val[j, blk]
    return out


@ti.func
def candidate_row(alive: ti.template(), free: ti.template(), b: ti.i32, c: ti.i32, I: ti.i32) -> ti.i32:
    """Pool row (within population b) of candidate c: parent c's row, or the row child c - I went to."""
    row = 0
    if c < I:
        row = alive[b, c]
    else:
        row = free[b, c - I]
    return row


@ti.func
def insertion_sort(keys: ti.template(), idx: ti.template(), b: ti.i32, n: ti.i32):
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
    fit: ti.template(),
    order: ti.template(),
    order_fit: ti.template(),
    pk: ti.template(),
    pi: ti.template(),
    kk: ti.template(),
    ki: ti.template(),
    b: ti.i32,
    I: ti.i32,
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


@functools.cache
def paper_kernel(I: int, N: int, G: int, chunk: int, lanes: int, merge: bool):
    """The paper's generation kernel for I individuals, N slots, G genes and ``lanes`` threads per population
    (1: the CPU path, one lane walks each offspring's slots; else lanes over (row, slot) fill ``chunk`` rows
    of slot terms at a time and a block barrier separates the phases); ``merge`` (one lane) or rank sort."""
    h = I // 2
    items = chunk * N
    chunks = -(-I // chunk)
    serial = lanes == 1

    @ti.func
    def barrier():
        if ti.static(not serial):
            ti.simt.block.sync()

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
        for tid in range(active.shape[0] * lanes):
            b = tid // lanes
            lane = tid % lanes
            if active[b] == 0:
                for r in range((I + lanes - 1) // lanes):
                    s = r * lanes + lane
                    if s < I:
                        new_alive[b, s] = alive[b, s]
                        new_free[b, s] = free[b, s]
            else:
                c = population(table, params, b, pop_param[b], tau_max)
                base = b * 2 * I
                for r in range((I + lanes - 1) // lanes):
                    s = r * lanes + lane
                    if s < I:
                        s_alive[b, s] = alive[b, s]
                        s_free[b, s] = free[b, s]
                        s_fit[b, s] = pool_fit[base + alive[b, s]]
                barrier()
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
                    barrier()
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
                    barrier()
                    # 3. offspring fitness: one lane row by row, or per chunk lanes over (row, slot), then over rows
                    if ti.static(serial):
                        for i in range(I):
                            s_fit[b, I + i] = serial_fitness(pool, base + s_free[b, i], N, c)
                    else:
                        for ch in range(chunks):
                            c0 = ch * chunk
                            for r in range((items + lanes - 1) // lanes):
                                e = r * lanes + lane
                                i_loc = e // N
                                child = c0 + i_loc
                                if e < items and child < I:
                                    v = decoded_slot(pool, base + s_free[b, child], e - i_loc * N, N, c)
                                    for q in ti.static(range(SLOT_TERMS)):
                                        slots[b, e, q] = v[q]
                            barrier()
                            for r in range((chunk + lanes - 1) // lanes):
                                t = r * lanes + lane
                                child = c0 + t
                                if t < chunk and child < I:
                                    s_fit[b, I + child] = buffered_fitness(slots, b, t * N, N, c)
                            barrier()
                    # 4. stable descending order of the 2I candidates
                    if ti.static(merge):
                        merge_order(s_fit, order, order_fit, pk, pi, kk, ki, b, I)
                    else:
                        for r in range((2 * I + lanes - 1) // lanes):
                            e = r * lanes + lane
                            if e < 2 * I:
                                key = s_fit[b, e]
                                rank = 0
                                for cc in range(2 * I):
                                    other = s_fit[b, cc]
                                    if other > key or (other == key and cc < e):
                                        rank += 1
                                order[b, rank] = e
                                order_fit[b, rank] = key
                    barrier()
                    # 5. survivors: kept ranks -> parents (best first), culled ranks -> rows of the next children
                    for r in range((I + lanes - 1) // lanes):
                        s = r * lanes + lane
                        if s < I:
                            kept = keep[s]
                            n_alive[b, s] = candidate_row(s_alive, s_free, b, order[b, kept], I)
                            n_free[b, s] = candidate_row(s_alive, s_free, b, order[b, cull[s]], I)
                            n_fit[b, s] = order_fit[b, kept]
                    barrier()
                    for r in range((I + lanes - 1) // lanes):
                        s = r * lanes + lane
                        if s < I:
                            s_alive[b, s] = n_alive[b, s]
                            s_free[b, s] = n_free[b, s]
                            s_fit[b, s] = n_fit[b, s]
                    barrier()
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

    return fused_generations


# ---------------------------------------------------------------------- sep-CMA-ES (ga.operators_cma)
@ti.func
def turn_cos_sin(bits: ti.u32, turn: ti.template()) -> vec2:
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
def normal_pair(s: ti.u32, k: ti.i32, turn: ti.template()) -> vec2:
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
    pool: ti.template(),
    row: ti.i32,
    s: ti.u32,
    k: ti.i32,
    mean: ti.template(),
    sd: ti.template(),
    b: ti.i32,
    G: ti.i32,
    mask: ti.template(),
    turn: ti.template(),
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


@ti.func
def box_margin_at(q: vec3, c: Population) -> ti.f32:
    """Normalised slack of the flight box at one waypoint (:func:`ga.warp_engine.box_margin_at`)."""
    return tb.box_margin(q, q, c.box_lo, c.box_hi)


@ti.func
def key_physics(q_prev: vec3, q: vec3, radio: vec3, c: Population) -> vec4:
    """One slot's energy, harvest, ``tau Rd`` and ``tau Ru`` (:func:`ga.warp_engine.key_physics`)."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    d2 = tb.distances(q, c.Ws, c.Wd)
    g_su = tb.path_gain(d2[0], c.alpha)
    g_du = tb.path_gain(d2[1], c.alpha)
    return vec4(
        tb.flight_energy(tb.step_lengths(q_prev, q), c.fly) + tb.radio_energy(t, c.dt, c.Pb, pu),
        tb.harvested_energy(t, g_su, c.harvest),
        t * tb.sink_rate(c.B, c.theta, c.eta_w0, c.gain, ps, pu, g_su, g_du),
        t * tb.uplink_rate(c.B, c.theta, ps, g_su),
    )


@ti.func
def key_terms(q_prev: vec3, q: vec3, radio: vec3, c: Population) -> key_vec:
    """One slot's :func:`key_physics` and slacks of speed, box and bounds (:func:`ga.warp_engine.key_terms`)."""
    t = radio[0]
    pu = radio[1]
    ps = radio[2]
    e = key_physics(q_prev, q, radio, c)
    return key_vec(
        e[0],
        e[1],
        e[2],
        e[3],
        tb.relaxed(tb.step_lengths(q_prev, q), c.step_max),
        box_margin_at(q, c),
        tb.bounds_margin(t, t, pu, pu, ps, ps, pu + ps, c.Pu_lim, c.Ps_lim, c.P_lim),
    )


@ti.func
def decoded_key_terms(pool: ti.template(), row: ti.i32, n: ti.i32, N: ti.i32, c: Population) -> key_vec:
    """:func:`key_terms` of slot ``n + 1`` of pool row ``row``."""
    W = N - 1
    q_prev = c.qI
    if n > 0:
        q_prev = decoded_point(pool, row, n - 1, W, c)
    q = c.qF
    if n < W:
        q = decoded_point(pool, row, n, W, c)
    return key_terms(q_prev, q, decoded_radio(pool, row, n, N, c), c)


@ti.func
def key_start(c: Population) -> key_acc:
    """A row's sums before its first slot (:func:`ga.warp_engine.key_start`)."""
    return key_acc(0.0, c.E0, 0.0, 0.0, tb.BIG, tb.BIG, box_margin_at(c.qI, c), tb.BIG)


@ti.func
def add_key_slot(acc: key_acc, v: key_vec) -> key_acc:
    """The sums after one more slot, in slot order (:func:`ga.warp_engine.add_key_slot`)."""
    spent = acc[0] + v[0]
    gained = acc[1] + v[1]
    return key_acc(
        spent,
        gained,
        acc[2] + v[2],
        acc[3] + v[3],
        ti.min(acc[4], tb.relaxed(spent, gained)),
        ti.min(acc[5], v[4]),
        ti.min(acc[6], v[5]),
        ti.min(acc[7], v[6]),
    )


@ti.func
def row_key(acc: key_acc, c: Population) -> ti.f32:
    """Deb's ranking key from a row's sums (:func:`ga.warp_engine.row_key`)."""
    F = c.dt * acc[2]
    U = c.dt * acc[3]
    m_end = -ti.max((c.qI - c.qI_param).norm(), (c.qF - c.qF_param).norm())
    m_29b = tb.relaxed(F, U + c.c_r * c.S)
    hard = ti.min(ti.min(ti.min(acc[5], m_end), ti.min(acc[6], acc[7])), ti.min(acc[4], m_29b))
    fit = 0.0
    if hard >= -c.tol:
        fit = F
        if tb.relaxed(c.S, F) < -c.tol:
            fit = c.penalty * F
    if fit <= 0.0:
        v = ti.max(0.0, -acc[5]) + ti.max(0.0, -m_end)
        v = v + ti.max(0.0, -acc[6])
        v = v + ti.max(0.0, -acc[7])
        v = v + ti.max(0.0, -acc[4])
        fit = -(v + ti.max(0.0, -m_29b))
    return fit


@ti.func
def serial_key(pool: ti.template(), row: ti.i32, N: ti.i32, c: Population) -> ti.f32:
    """Ranking key of pool row ``row`` by one lane walking its slots (the CPU path): the sums in slot order,
    the slacks of speed, box and bounds once per row from the row's extremes (:func:`ga.warp_engine.serial_key`:
    the per-slot slacks' minimum bit for bit)."""
    W = N - 1
    spent = 0.0
    gained = c.E0
    rd = 0.0
    ru = 0.0
    m_energy = tb.BIG
    D_max = 0.0
    q_min = c.qI
    q_max = c.qI
    r_min = vec3(tb.BIG)  # tau, Pu, Ps
    r_max = vec3(-tb.BIG)
    sum_max = -tb.BIG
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
        m_energy = ti.min(m_energy, tb.relaxed(spent, gained))
        D_max = ti.max(D_max, tb.step_lengths(q_prev, q))
        q_min = ti.min(q_min, q)
        q_max = ti.max(q_max, q)
        r_min = ti.min(r_min, radio)
        r_max = ti.max(r_max, radio)
        sum_max = ti.max(sum_max, radio[1] + radio[2])
        q_prev = q
    bounds = tb.bounds_margin(
        r_min[0], r_max[0], r_min[1], r_max[1], r_min[2], r_max[2], sum_max, c.Pu_lim, c.Ps_lim, c.P_lim
    )
    box = tb.box_margin(q_min, q_max, c.box_lo, c.box_hi)
    return row_key(key_acc(spent, gained, rd, ru, m_energy, tb.relaxed(D_max, c.step_max), box, bounds), c)


@ti.func
def buffered_key(slots: ti.template(), b: ti.i32, off: ti.i32, N: ti.i32, c: Population) -> ti.f32:
    """Ranking key of the row whose slot terms start at ``slots[b, off]`` (the row pass of the GPU path)."""
    acc = key_start(c)
    for n in range(N):
        v = key_vec(0.0)
        for k in ti.static(range(KEY_TERMS)):
            v[k] = slots[b, off + n, k]
        acc = add_key_slot(acc, v)
    return row_key(acc, c)


@functools.cache
def cma_kernel(I: int, N: int, G: int, chunk: int, lanes: int, merge: bool):
    """The sep-CMA-ES kernel (:func:`ga.warp_engine.cma_kernel`) for ``lanes`` threads per population
    (1: the CPU path; else a block per population, lanes over (sample, gene pair), (row, slot), candidates and
    genes, barriers between phases, ``||p_sigma||`` reduced over the lanes' partial sums in ``red``);
    ``merge`` (one lane) or rank sort."""
    mu = I // 2
    I2 = 2 * I
    P = (G + 1) // 2
    items = chunk * N
    chunks = -(-I // chunk)
    serial = lanes == 1

    @ti.func
    def barrier():
        if ti.static(not serial):
            ti.simt.block.sync()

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
        for tid in range(active.shape[0] * lanes):
            b = tid // lanes
            lane = tid % lanes
            if active[b] == 0:
                for r in range((I + lanes - 1) // lanes):
                    s = r * lanes + lane
                    if s < I:
                        new_alive[b, s] = alive[b, s]
                        new_free[b, s] = free[b, s]
            else:
                c = population(table, params, b, pop_param[b], tau_max)
                base = b * 2 * I
                cs = par[cma.K_CS]
                cc = par[cma.K_CC]
                c1 = par[cma.K_C1]
                cmu = par[cma.K_CMU]
                mueff = par[cma.K_MUEFF]
                chin = par[cma.K_CHIN]
                for r in range((I + lanes - 1) // lanes):
                    s = r * lanes + lane
                    if s < I:
                        s_alive[b, s] = alive[b, s]
                        s_free[b, s] = free[b, s]
                        s_fit[b, s] = pool_fit[base + alive[b, s]]
                sg = sigma[b] * 1.0  # a copy (a bare read may alias the element, which step 4 reassigns)
                barrier()
                for k in range(K):
                    gen = gen0 + k
                    # 1. samples x_i = clip(m + sigma sqrt(C) z_i, 0, 1) on the evolved genes into the free rows
                    for r in range((G + lanes - 1) // lanes):
                        g = r * lanes + lane
                        if g < G:
                            sd[b, g] = sg * ti.sqrt(C[b, g])
                    barrier()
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
                    barrier()
                    # 2. the samples' ranking keys: one lane row by row, or per chunk lanes over (row, slot), then rows
                    if ti.static(serial):
                        for i in range(I):
                            s_fit[b, I + i] = serial_key(pool, base + s_free[b, i], N, c)
                    else:
                        for ch in range(chunks):
                            c0 = ch * chunk
                            for r in range((items + lanes - 1) // lanes):
                                e = r * lanes + lane
                                i_loc = e // N
                                child = c0 + i_loc
                                if e < items and child < I:
                                    v = decoded_key_terms(pool, base + s_free[b, child], e - i_loc * N, N, c)
                                    for q in ti.static(range(KEY_TERMS)):
                                        slots[b, e, q] = v[q]
                            barrier()
                            for r in range((chunk + lanes - 1) // lanes):
                                t = r * lanes + lane
                                child = c0 + t
                                if t < chunk and child < I:
                                    s_fit[b, I + child] = buffered_key(slots, b, t * N, N, c)
                            barrier()
                    # 3. stable descending order of the 2I candidates and of the I samples
                    if ti.static(merge):
                        merge_order(s_fit, order, order_fit, pk, pi, kk, ki, b, I)
                        for j in range(I):
                            kid[b, j] = ki[b, j] - I
                    else:
                        for r in range((I2 + lanes - 1) // lanes):
                            e = r * lanes + lane
                            if e < I2:
                                key = s_fit[b, e]
                                rank = 0
                                krank = 0
                                for cc2 in range(I2):
                                    other = s_fit[b, cc2]
                                    if other > key or (other == key and cc2 < e):
                                        rank += 1
                                        if cc2 >= I:
                                            krank += 1
                                order[b, rank] = e
                                order_fit[b, rank] = key
                                if e >= I:
                                    kid[b, krank] = e - I
                    barrier()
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
                        barrier()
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
                    for r in range((I + lanes - 1) // lanes):
                        s = r * lanes + lane
                        if s < I:
                            n_alive[b, s] = candidate_row(s_alive, s_free, b, order[b, s], I)
                            n_free[b, s] = candidate_row(s_alive, s_free, b, order[b, I + s], I)
                    barrier()
                    for r in range((I + lanes - 1) // lanes):
                        s = r * lanes + lane
                        if s < I:
                            s_alive[b, s] = n_alive[b, s]
                            s_free[b, s] = n_free[b, s]
                            s_fit[b, s] = order_fit[b, s]
                    barrier()
                for r in range((I + lanes - 1) // lanes):
                    s = r * lanes + lane
                    if s < I:
                        new_alive[b, s] = s_alive[b, s]
                        new_free[b, s] = s_free[b, s]
                        pool_fit[base + s_alive[b, s]] = s_fit[b, s]
                        if K > 0:
                            pool_fit[base + s_free[b, s]] = order_fit[b, I + s]
                if lane == 0:
                    best[b] = s_fit[b, 0]
                    sigma[b] = sg

    return cma_generations


# ---------------------------------------------------------------------- host side
class TaichiEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` on Taichi: one kernel call per :meth:`run`."""

    name = "taichi"
    backend_class = TaichiBackend

    def allocate(self) -> None:
        """Every population's working state: parent rows and fitness, survivors, the per-slot terms (GPU)."""
        B, I = self.batch.B, self.I
        self.lanes = 1 if self.be.device == "cpu" else self.block_dim
        terms = KEY_TERMS if self.config.operators == "sep-cma" else SLOT_TERMS
        shapes = {
            "w_alive": ((B, I), "int32"),
            "w_free": ((B, I), "int32"),
            "w_fit": ((B, 2 * I), "float32"),
            "n_alive": ((B, I), "int32"),
            "n_free": ((B, I), "int32"),
            "n_fit": ((B, I), "float32"),
            "slots": (
                (B, self.chunk * self.batch.N, terms) if self.lanes > 1 else (1, 1, terms),
                "float32",
            ),
        }
        if self.config.operators == "sep-cma":
            shapes.update(sd=((B, self.G), "float32"), red=((B, self.lanes), "float32"))
        for name, (shape, dtype) in shapes.items():
            setattr(self, name, self.be.allocate(shape, dtype))

    def launch(self, generations: int, src: int) -> None:
        """One kernel call of ``generations`` generations over the B populations."""
        cfg, f = self.config, self.fit_batch.fields
        if cfg.operators == "sep-cma":
            cma_kernel(self.I, self.batch.N, self.G, self.chunk, self.lanes, self.merge)(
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
                self.yw,
                self.wy2,
                self.sd,
                self.red,
                self.kid_order,
                self.w_alive,
                self.w_free,
                self.w_fit,
                self.n_alive,
                self.n_free,
                self.order,
                self.order_fit,
                self.slots,
                *self.scratch,
                self.alive[1 - src],
                self.free[1 - src],
                self.best,
            )
            return
        kernel = paper_kernel(self.I, self.batch.N, self.G, self.chunk, self.lanes, self.merge)
        kernel(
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
            self.alive[1 - src],
            self.free[1 - src],
            self.best,
        )
