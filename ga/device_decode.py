"""A pool row of the GA engines decoded on the device, written once for Warp and Taichi (float32).

Like :mod:`kernels.device_model`, this file is not imported as is: :func:`kernels.dsl.build` executes it
once per DSL (``build(NAMESPACE, "skycache.ga.device_decode")``: ``gd`` of :mod:`ga.warp_engine` and of
:mod:`ga.taichi_engine`) with ``dsl`` the DSL's :class:`kernels.dsl.Namespace` and ``dm`` the device model
that DSL built, under the same rules (typed arguments, one ``return`` per function, structs as ``S()``
then fields or ``S(field=...)``). It holds what both engines do alike with a row of genes: the
population's decoding constants (:data:`Population`), the genes decoded into waypoints and radio values
(:func:`ga.encoding.decode` in float32: ``q = lo + g span`` per axis, ``tau = g tau_max``,
``Pu = g Pu_max``, ``Ps = g min(Ps_max, P_max - Pu)``), the one-lane walk of two rows to their
:data:`kernels.device_model.Margins` (Taichi's CPU path) and a slot's terms (the GPU path). The kernels, the
GA's phases, the fitness or ranking key of the margins and the sums of the buffered terms stay per DSL.
"""

from skycache.ga import device_data as dd
from skycache.kernels import dsl as _dsl

dsl = _dsl.target(__name__)
dm = _dsl.build(dsl)
"""The device model built by the same DSL."""
f32, i32, vec3 = dsl.f32, dsl.i32, dsl.vec3

Population = dsl.struct(
    "Population",
    {
        "m": dm.Model,  # the model of the population's parameter row, as (29d) takes it
        "lo": vec3,  # flight box corner [m]
        "span": vec3,  # flight box extent [m]
        "qI": vec3,  # fixed start (29g) [m]
        "qF": vec3,  # fixed end (29g) [m]
        "Pu_max": f32,  # (29e) [W]
        "Ps_max": f32,
        "P_max": f32,
        "Pu_fix": f32,  # the powers of a scheme that fixes them
        "Ps_fix": f32,
        "fixed": i32,  # 1: the powers are fixed, not genes
        "tau_max": f32,  # the largest tau a gene decodes to
    },
)
"""Population b's decoding constants (row b of :func:`ga.device_data.decode_table`) and the model of its
parameter row (:func:`population`)."""
MarginsPair = dsl.struct("MarginsPair", {"a": dm.Margins, "b": dm.Margins})
"""The :data:`kernels.device_model.Margins` of two rows walked together (:func:`serial_margins`)."""


@dsl.func
def table_point(table: dsl.table, b: i32, col: i32) -> vec3:
    """The 3-vector in columns ``col .. col + 2`` of decoding row b."""
    return vec3(table[b, col], table[b, col + 1], table[b, col + 2])


@dsl.func
def population(table: dsl.table, params: dsl.table, b: i32, p: i32, tau_max: f32) -> Population:
    """The constants of population b (decoding row b, parameter row p)."""
    fixed = 0
    if table[b, dd.T_FIXED] > 0.5:
        fixed = 1
    return Population(
        m=dm.model_29d(params, p),
        lo=table_point(table, b, dd.T_LO),
        span=table_point(table, b, dd.T_SPAN),
        qI=table_point(table, b, dd.T_QI),
        qF=table_point(table, b, dd.T_QF),
        Pu_max=table[b, dd.T_PUMAX],
        Ps_max=table[b, dd.T_PSMAX],
        P_max=table[b, dd.T_PMAX],
        Pu_fix=table[b, dd.T_PUFIX],
        Ps_fix=table[b, dd.T_PSFIX],
        fixed=fixed,
        tau_max=tau_max,
    )


@dsl.func
def decoded_point(pool: dsl.table, row: i32, i: i32, W: i32, c: Population) -> vec3:
    """Waypoint ``i + 1`` (``0 <= i < N - 1``) of pool row ``row``: ``lo + g span`` per axis."""
    return vec3(
        c.lo[0] + pool[row, i] * c.span[0],
        c.lo[1] + pool[row, W + i] * c.span[1],
        c.lo[2] + pool[row, 2 * W + i] * c.span[2],
    )


@dsl.func
def decoded_radio(pool: dsl.table, row: i32, n: i32, N: i32, c: Population) -> vec3:
    """``(tau, Pu, Ps)`` of slot ``n + 1``: ``g tau_max``, ``g Pu_max``, ``g min(Ps_max, P_max - Pu)`` (or fixed)."""
    W = N - 1
    pu = c.Pu_fix
    ps = c.Ps_fix
    if c.fixed == 0:
        pu = pool[row, 3 * W + N + n] * c.Pu_max
        ps = pool[row, 3 * W + 2 * N + n] * dsl.min(c.Ps_max, c.P_max - pu)
    return vec3(pool[row, 3 * W + n] * c.tau_max, pu, ps)


@dsl.func
def serial_margins(pool: dsl.table, row_a: i32, row_b: i32, N: i32, c: Population) -> MarginsPair:
    """The margins of pool rows ``row_a`` and ``row_b`` (decoded as :func:`ga.encoding.decode`, float32) by one
    lane walking their slots side by side (Taichi's CPU path; Warp's is ``ga.warp_engine.simd_margins``): :func:`kernels.device_model.row_add` per row and
    slot, the fitness kernel's arithmetic. A slot's chain of libm calls is long and its rows are independent:
    two rows in one loop give the core a second chain to overlap (4-6 % less CPU per generation than one;
    four rows gained nothing more, docs/kernels.md)."""
    W = N - 1
    acc_a = dm.row_start(c.m, c.qI)
    acc_b = dm.row_start(c.m, c.qI)
    qa_prev = c.qI
    qb_prev = c.qI
    for n in range(N):
        qa = c.qF
        qb = c.qF
        if n < W:
            qa = decoded_point(pool, row_a, n, W, c)
            qb = decoded_point(pool, row_b, n, W, c)
        ra = decoded_radio(pool, row_a, n, N, c)
        rb = decoded_radio(pool, row_b, n, N, c)
        acc_a = dm.row_add(acc_a, c.m, n, qa_prev, qa, ra[0], ra[1], ra[2])
        acc_b = dm.row_add(acc_b, c.m, n, qb_prev, qb, rb[0], rb[1], rb[2])
        qa_prev = qa
        qb_prev = qb
    return MarginsPair(a=dm.row_margins(acc_a, c.m, c.qI, c.qF), b=dm.row_margins(acc_b, c.m, c.qI, c.qF))


@dsl.func
def decoded_terms(pool: dsl.table, row: i32, n: i32, N: i32, c: Population) -> dm.vec7:
    """:func:`kernels.device_model.slot_terms` of slot ``n + 1`` of pool row ``row`` (the GPU path's row pass)."""
    W = N - 1
    q_prev = c.qI
    if n > 0:
        q_prev = decoded_point(pool, row, n - 1, W, c)
    q = c.qF
    if n < W:
        q = decoded_point(pool, row, n, W, c)
    return dm.slot_terms(c.m, q_prev, q, decoded_radio(pool, row, n, N, c))
