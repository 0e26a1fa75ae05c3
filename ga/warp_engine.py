"""The Warp GA engine: every generation is a fixed sequence of kernel launches on one device.

The kernels of :mod:`ga.device_engine`'s generation, float32, one launch each:

1. :func:`plan_kernel` (a thread per population): the mutation plan, a partial Fisher-Yates shuffle
   picking ``mutation_rate * I`` distinct offspring and, for each, one gene per evolved block;
2. :func:`variation_kernel` (a thread per parent pair): pair, crossover, the plan's mutations, and both
   children decoded into the slot-major fitness batch of :mod:`kernels.warp_backend`; then ``run_fitness``;
3. the stable descending sort of each population's 2I candidates: :func:`merge_order_kernel` on the CPU
   (insertion sorts and a merge), :func:`rank_order_kernel` on a GPU (a thread per candidate);
4. :func:`survivor_kernel` (kept ranks -> next parents, culled ranks -> next children's rows) and
   :func:`tick_kernel` (generation counter).

sep-CMA-ES (``GAConfig.operators = "sep-cma"``, :mod:`ga.operators_cma`) replaces 1-2 by
:func:`cma_sample_kernel` (a thread per sample: draw, clip, decode), adds :func:`key_kernel` (Deb's
ranking key from the fitness kernel's margins) and :func:`kid_rank_kernel` (the samples' order) before
the sort, keeps the I best of parents and samples (elitist), and updates the strategy after the survivors:
:func:`cma_mean_kernel` (a thread per gene), :func:`cma_sigma_kernel` (a thread per population),
:func:`cma_cov_kernel` (a thread per gene).

Random numbers: ``wp.rand_init(seed_b, offset)``, ``seed_b`` a hash of ``(seed, uav)``, the offset from
the generation counter and the thread's index in its population (reproducible, batch-independent); the
normal numbers of sep-CMA-ES are :func:`ga.operators_random.sample_normals`, which the numpy engine draws too.
Two generations (A -> B, B -> A) are captured once as graphs (CUDA graphs; APIC on the CPU) and replayed.
"""

from __future__ import annotations

import warp as wp

from skycache.evaluation import GA_HARD
from skycache.ga import device_data as dd
from skycache.ga import operators_cma as cma
from skycache.ga.device_engine import DeviceEngine
from skycache.kernels.warp_backend import WarpBackend

wp.set_module_options({"enable_backward": False})


# ---------------------------------------------------------------------- kernels
@wp.func
def decode_row(
    genes: wp.array2d(dtype=float),
    g: int,
    r: int,
    b: int,
    table: wp.array2d(dtype=float),
    tau_max: float,
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    tau: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
):
    """Genes of row g (population b) into column r of the slot-major batch: waypoints ``lo + g span``
    with pinned ends (29g), ``tau = g tau_max``, ``Pu = g Pu_max``, ``Ps = g min(Ps_max, P_max - Pu)``
    (or the scheme's fixed powers) -- :func:`ga.encoding.decode` in float32."""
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
            Ps[n, r] = genes[g, 3 * w + 2 * N + n] * wp.min(table[b, dd.T_PSMAX], table[b, dd.T_PMAX] - pu)


@wp.kernel
def plan_kernel(
    seeds: wp.array(dtype=wp.int32),
    gen: wp.array(dtype=wp.int32),
    I: int,
    n_mut: int,
    starts: wp.array(dtype=wp.int32),
    lengths: wp.array(dtype=wp.int32),
    # outputs
    perm: wp.array2d(dtype=wp.int32),
    mut_of: wp.array(dtype=wp.int32),
    mut_pos: wp.array2d(dtype=wp.int32),
    mut_val: wp.array2d(dtype=float),
):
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
def variation_kernel(
    seeds: wp.array(dtype=wp.int32),
    gen: wp.array(dtype=wp.int32),
    I: int,
    alive: wp.array2d(dtype=wp.int32),
    free: wp.array2d(dtype=wp.int32),
    mut_of: wp.array(dtype=wp.int32),
    mut_pos: wp.array2d(dtype=wp.int32),
    mut_val: wp.array2d(dtype=float),
    table: wp.array2d(dtype=float),
    tau_max: float,
    # outputs
    pool: wp.array2d(dtype=float),
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    tau: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
):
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
def candidate_fitness(
    pool_fit: wp.array(dtype=float),
    alive: wp.array2d(dtype=wp.int32),
    kid_fit: wp.array(dtype=float),
    b: int,
    I: int,
    c: int,
) -> float:
    """Fitness of candidate c of population b: parents are 0..I-1, offspring I..2I-1."""
    if c < I:
        return pool_fit[b * 2 * I + alive[b, c]]
    return kid_fit[b * I + c - I]


@wp.kernel
def rank_order_kernel(
    pool_fit: wp.array(dtype=float),
    alive: wp.array2d(dtype=wp.int32),
    kid_fit: wp.array(dtype=float),
    I: int,
    # outputs
    order: wp.array2d(dtype=wp.int32),
    order_fit: wp.array2d(dtype=float),
):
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
def merge_order_kernel(
    pool_fit: wp.array(dtype=float),
    alive: wp.array2d(dtype=wp.int32),
    kid_fit: wp.array(dtype=float),
    I: int,
    pk: wp.array2d(dtype=float),
    pi: wp.array2d(dtype=wp.int32),
    kk: wp.array2d(dtype=float),
    ki: wp.array2d(dtype=wp.int32),
    # outputs
    order: wp.array2d(dtype=wp.int32),
    order_fit: wp.array2d(dtype=float),
):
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
def candidate_row(
    alive: wp.array2d(dtype=wp.int32), free: wp.array2d(dtype=wp.int32), b: int, I: int, c: int
) -> int:
    """Pool row (within population b) of candidate c: a parent's row or the free row its child went to."""
    if c < I:
        return alive[b, c]
    return free[b, c - I]


@wp.kernel
def survivor_kernel(
    alive: wp.array2d(dtype=wp.int32),
    free: wp.array2d(dtype=wp.int32),
    order: wp.array2d(dtype=wp.int32),
    order_fit: wp.array2d(dtype=float),
    keep: wp.array(dtype=wp.int32),
    cull: wp.array(dtype=wp.int32),
    active: wp.array(dtype=wp.int32),
    I: int,
    # outputs
    new_alive: wp.array2d(dtype=wp.int32),
    new_free: wp.array2d(dtype=wp.int32),
    pool_fit: wp.array(dtype=float),
):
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
def tick_kernel(gen: wp.array(dtype=wp.int32)):
    """Advance the device generation counter (fresh random offsets for the next generation)."""
    gen[0] = gen[0] + 1


# ---------------------------------------------------------------------- sep-CMA-ES (ga.operators_cma)
@wp.func
def standard_normal(s: wp.uint32, g: int) -> float:
    """The N(0, 1) number of gene g of a sample's stream ``s``: ``t = rand_init(s, g)``, two ``randf`` in
    order, ``sqrt(-2 ln(1 - u1)) cos(2 pi u2)`` (:func:`ga.operators_random.sample_normals`)."""
    t = wp.rand_init(wp.int32(s), g)
    u1 = wp.randf(t)
    u2 = wp.randf(t)
    return wp.sqrt(-2.0 * wp.log(1.0 - u1)) * wp.cos(2.0 * wp.pi * u2)


@wp.kernel
def cma_sample_kernel(
    seeds: wp.array(dtype=wp.int32),
    gen: wp.array(dtype=wp.int32),
    I: int,
    free: wp.array2d(dtype=wp.int32),
    mask: wp.array(dtype=wp.int32),
    mean: wp.array2d(dtype=float),
    C: wp.array2d(dtype=float),
    sigma: wp.array(dtype=float),
    table: wp.array2d(dtype=float),
    tau_max: float,
    # outputs
    pool: wp.array2d(dtype=float),
    x: wp.array2d(dtype=float),
    y: wp.array2d(dtype=float),
    z: wp.array2d(dtype=float),
    tau: wp.array2d(dtype=float),
    Pu: wp.array2d(dtype=float),
    Ps: wp.array2d(dtype=float),
):
    """Sample i of population b: ``clip(m + sigma sqrt(C) z, 0, 1)`` on the evolved genes (the others
    keep m) into the free pool row i, decoded into batch column b*I + i (:func:`ga.operators_cma.sample`)."""
    tid = wp.tid()
    b = tid // I
    i = tid - b * I
    s = wp.rand_init(seeds[b], gen[0] * I + i)
    row = b * 2 * I + free[b, i]
    for g in range(pool.shape[1]):
        v = mean[b, g]
        if mask[g] != 0:
            v = wp.clamp(v + sigma[b] * wp.sqrt(C[b, g]) * standard_normal(s, g), 0.0, 1.0)
        pool[row, g] = v
    decode_row(pool, row, tid, b, table, tau_max, x, y, z, tau, Pu, Ps)


@wp.kernel
def key_kernel(
    fitness: wp.array(dtype=float),
    margins: wp.array2d(dtype=float),
    n_hard: int,
    # outputs
    kid_key: wp.array(dtype=float),
):
    """Deb's ranking key of row r (:func:`ga.operators_feasibility.ranking_key`): the fitness where positive,
    else minus the summed violation of the first ``n_hard`` margins (the hard constraints)."""
    r = wp.tid()
    f = fitness[r]
    if f > 0.0:
        kid_key[r] = f
        return
    v = float(0.0)  # noqa: UP018 (Warp: declared with its type, it changes in a loop)
    for k in range(n_hard):
        v += wp.max(0.0, -margins[k, r])
    kid_key[r] = -v


@wp.kernel
def kid_rank_kernel(
    kid_key: wp.array(dtype=float),
    I: int,
    # outputs
    kid_order: wp.array2d(dtype=wp.int32),
):
    """Sample e of population b finds its rank among the I samples (larger key first, ties by index)."""
    tid = wp.tid()
    b = tid // I
    e = tid - b * I
    key = kid_key[tid]
    rank = int(0)  # noqa: UP018, RUF046 (Warp: declared with its type, it changes in a loop)
    for c in range(I):
        other = kid_key[b * I + c]
        if other > key or (other == key and c < e):
            rank += 1
    kid_order[b, rank] = e


@wp.kernel
def cma_mean_kernel(
    active: wp.array(dtype=wp.int32),
    pool: wp.array2d(dtype=float),
    free: wp.array2d(dtype=wp.int32),
    kid_order: wp.array2d(dtype=wp.int32),
    weights: wp.array(dtype=float),
    par: wp.array(dtype=float),
    C: wp.array2d(dtype=float),
    sigma: wp.array(dtype=float),
    I: int,
    # outputs
    mean: wp.array2d(dtype=float),
    ps: wp.array2d(dtype=float),
    yw: wp.array2d(dtype=float),
    wy2: wp.array2d(dtype=float),
):
    """Gene g of population b: ``y_w = sum w_j y_j`` and ``sum w_j y_j^2`` over the mu best samples,
    ``m' = m + sigma y_w`` and ``p_sigma'`` (:func:`ga.operators_cma.update`)."""
    tid = wp.tid()
    G = mean.shape[1]
    b = tid // G
    g = tid - b * G
    if active[b] == 0:
        return
    m = mean[b, g]
    sg = sigma[b]
    acc = float(0.0)  # noqa: UP018
    acc2 = float(0.0)  # noqa: UP018
    for j in range(weights.shape[0]):
        yj = (pool[b * 2 * I + free[b, kid_order[b, j]], g] - m) / sg
        acc += weights[j] * yj
        acc2 += weights[j] * yj * yj
    cs = par[cma.K_CS]
    yw[b, g] = acc
    wy2[b, g] = acc2
    ps[b, g] = (1.0 - cs) * ps[b, g] + wp.sqrt(cs * (2.0 - cs) * par[cma.K_MUEFF]) * acc / wp.sqrt(C[b, g])
    mean[b, g] = m + sg * acc


@wp.kernel
def cma_sigma_kernel(
    active: wp.array(dtype=wp.int32),
    gen: wp.array(dtype=wp.int32),
    par: wp.array(dtype=float),
    ps: wp.array2d(dtype=float),
    # outputs
    hs: wp.array(dtype=float),
    sigma: wp.array(dtype=float),
):
    """Population b: ``||p_sigma'||``, ``h_sigma`` and the step-size update ``sigma'`` (:func:`ga.operators_cma.update`)."""
    b = wp.tid()
    if active[b] == 0:
        return
    n2 = float(0.0)  # noqa: UP018
    for g in range(ps.shape[1]):
        n2 += ps[b, g] * ps[b, g]
    norm = wp.sqrt(n2)
    cs = par[cma.K_CS]
    chin = par[cma.K_CHIN]
    h = float(0.0)  # noqa: UP018
    if norm / wp.sqrt(1.0 - wp.pow(1.0 - cs, 2.0 * float(gen[0] + 1))) < par[cma.K_HS_LIMIT] * chin:
        h = 1.0
    hs[b] = h
    sigma[b] = wp.max(sigma[b] * wp.exp(cs / par[cma.K_DS] * (norm / chin - 1.0)), cma.STATE_MIN)


@wp.kernel
def cma_cov_kernel(
    active: wp.array(dtype=wp.int32),
    par: wp.array(dtype=float),
    hs: wp.array(dtype=float),
    yw: wp.array2d(dtype=float),
    wy2: wp.array2d(dtype=float),
    # outputs
    pc: wp.array2d(dtype=float),
    C: wp.array2d(dtype=float),
):
    """Gene g of population b: ``p_c'`` and the rank-one + rank-mu update of the diagonal C (:func:`ga.operators_cma.update`)."""
    tid = wp.tid()
    G = C.shape[1]
    b = tid // G
    g = tid - b * G
    if active[b] == 0:
        return
    cc = par[cma.K_CC]
    c1 = par[cma.K_C1]
    cmu = par[cma.K_CMU]
    h = hs[b]
    p = (1.0 - cc) * pc[b, g] + h * wp.sqrt(cc * (2.0 - cc) * par[cma.K_MUEFF]) * yw[b, g]
    pc[b, g] = p
    c = C[b, g]
    C[b, g] = wp.max(
        (1.0 - c1 - cmu) * c + c1 * (p * p + (1.0 - h) * cc * (2.0 - cc) * c) + cmu * wy2[b, g], cma.STATE_MIN
    )


# ---------------------------------------------------------------------- host side
class WarpEngine(DeviceEngine):
    """:class:`ga.device_engine.DeviceEngine` on Warp: a generation replays a captured graph."""

    name = "warp"
    backend_class = WarpBackend
    operator_sets = ("paper", "sep-cma")

    def compile(self) -> None:
        """Compile every kernel (on the zero genes), capture generations A -> B and B -> A (if Warp can)."""
        self.gen = wp.zeros(1, dtype=wp.int32, device=self.be.device)
        self.launch_generation(0)
        self.gen.zero_()
        try:
            graphs = []
            for src in (0, 1):
                with wp.ScopedCapture(device=self.be.device) as cap:
                    self.launch_generation(src)
                graphs.append(cap.graph)
            self.graphs: list | None = graphs
        except RuntimeError:
            self.graphs = None

    def launch_generation(self, src: int) -> None:
        """The kernel sequence of one generation, index buffers ``src`` -> ``1 - src``: the operator set's
        variation, the backend's fitness, the sort and survivor update, the generation counter."""
        B, I, dev, cfg, f = self.batch.B, self.I, self.be.device, self.config, self.fit_batch.fields
        alive, free = self.alive[src], self.free[src]
        rows = [self.pool, f["x"], f["y"], f["z"], f["tau"], f["Pu"], f["Ps"]]
        if cfg.operators == "paper":
            wp.launch(
                plan_kernel,
                dim=B,
                inputs=[self.seeds, self.gen, I, cfg.mutants, self.starts, self.lengths],
                outputs=[self.perm, self.mut_of, self.mut_pos, self.mut_val],
                device=dev,
            )
            wp.launch(
                variation_kernel,
                dim=B * I // 2,
                inputs=[
                    self.seeds,
                    self.gen,
                    I,
                    alive,
                    free,
                    self.mut_of,
                    self.mut_pos,
                    self.mut_val,
                    self.table,
                    float(cfg.tau_max),
                ],
                outputs=rows,
                device=dev,
            )
            self.be.run_fitness(self.fit_batch)
            kid_key = self.fit_batch.fitness
        else:
            wp.launch(
                cma_sample_kernel,
                dim=B * I,
                inputs=[
                    self.seeds,
                    self.gen,
                    I,
                    free,
                    self.mask,
                    self.mean,
                    self.C,
                    self.sigma,
                    self.table,
                    float(cfg.tau_max),
                ],
                outputs=rows,
                device=dev,
            )
            self.be.run_fitness(self.fit_batch)
            kid_key = self.kid_key
            wp.launch(
                key_kernel,
                dim=B * I,
                inputs=[self.fit_batch.fitness, self.fit_batch.margins, len(GA_HARD)],
                outputs=[kid_key],
                device=dev,
            )
            wp.launch(kid_rank_kernel, dim=B * I, inputs=[kid_key, I], outputs=[self.kid_order], device=dev)
        if self.merge:
            wp.launch(
                merge_order_kernel,
                dim=B,
                inputs=[self.pool_fit, alive, kid_key, I, *self.scratch],
                outputs=[self.order, self.order_fit],
                device=dev,
            )
        else:
            wp.launch(
                rank_order_kernel,
                dim=B * 2 * I,
                inputs=[self.pool_fit, alive, kid_key, I],
                outputs=[self.order, self.order_fit],
                device=dev,
            )
        wp.launch(
            survivor_kernel,
            dim=B * I,
            inputs=[alive, free, self.order, self.order_fit, self.keep, self.cull, self.active, I],
            outputs=[self.alive[1 - src], self.free[1 - src], self.pool_fit],
            device=dev,
        )
        if cfg.operators == "sep-cma":
            self.launch_cma_update(free)
        wp.launch(tick_kernel, dim=1, inputs=[self.gen], device=dev)

    def launch_cma_update(self, free: wp.array) -> None:
        """The sep-CMA-ES update from this generation's samples (rows ``free``, order ``kid_order``)."""
        B, G, dev, active, par = self.batch.B, self.G, self.be.device, self.active, self.cma_table
        wp.launch(
            cma_mean_kernel,
            dim=B * G,
            inputs=[active, self.pool, free, self.kid_order, self.weights, par, self.C, self.sigma, self.I],
            outputs=[self.mean, self.ps, self.yw, self.wy2],
            device=dev,
        )
        wp.launch(
            cma_sigma_kernel,
            dim=B,
            inputs=[active, self.gen, par, self.ps],
            outputs=[self.hs, self.sigma],
            device=dev,
        )
        wp.launch(
            cma_cov_kernel,
            dim=B * G,
            inputs=[active, par, self.hs, self.yw, self.wy2],
            outputs=[self.pc, self.C],
            device=dev,
        )

    def generation(self, src: int) -> None:
        """One generation: a graph replay when captured, else the launches."""
        if self.graphs is not None:
            wp.capture_launch(self.graphs[src])
        else:
            self.launch_generation(src)
