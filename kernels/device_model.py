"""The model of MODEL.md on the device, written once for Warp and Taichi (float32, one slot at a time).

This file is not imported as is: :func:`kernels.dsl.build` executes it once per DSL with ``dsl`` the DSL's
:class:`kernels.dsl.Namespace` (``wp.func`` / ``ti.func``, their math, vector and struct types), so every
kernel of :mod:`kernels.warp_backend` and :mod:`ga.warp_engine` calls the Warp build and every kernel of
:mod:`kernels.taichi_backend` and :mod:`ga.taichi_engine` the Taichi build of the same functions. It is
written in the Python both compile: typed arguments, one ``return`` per function, structs built as
``S()`` then fields or ``S(field=...)``, vectors from one value per component, math as ``dsl.<name>``.

The parameter struct :data:`Model` is generated from the table of :mod:`kernels.params`: a field per column
it names in :data:`PARAMETERS` (float32 per scalar, vec3 per point, under the column's name; a new
:class:`~skycache.scenario.Scenario` parameter is a column without an edit), read by a generated reader,
plus the per-row products that leave the slot loop (``eta_w0``, ``harvest``, ``fly``), built by :func:`model`. docs/kernels.md explains the fast float32 forms (``log2_1p``, the path gain as one ``pow``,
the flight coefficients, the margins from per-row extremes).
"""

from skycache.kernels import dsl as _dsl
from skycache.kernels import params as _params
from skycache.kernels.numpy_backend import DIST_FLOOR

dsl = _dsl.target()
f32, i32, vec2, vec3 = dsl.f32, dsl.i32, dsl.vec2, dsl.vec3
vec6 = dsl.vector(6)
vec7 = dsl.vector(7)
"""The seven terms a slot adds to its row's margins (:func:`slot_terms`)."""

FES = _params.COL["flight_energy_scale"]
D2_FLOOR = DIST_FLOOR * DIST_FLOOR
BIG = 3.0e38
INV_LN2 = 1.4426950408889634
ONE_BITS = 0x3F800000  # bit pattern of float32 1.0
ULP_ONE = 1.1920928955078125e-07  # 2^-23, the spacing of float32 in [1, 2)


@dsl.func
def waypoint(x: dsl.table, y: dsl.table, z: dsl.table, n: i32, r: i32) -> vec3:
    """Waypoint ``q[n]`` of row ``r`` from the slot-major coordinate arrays [m]."""
    return vec3(x[n, r], y[n, r], z[n, r])


@dsl.func
def relaxed(g: f32, h: f32) -> f32:
    """Normalised slack ``(h - g) / max(1, |h|)`` of ``g <= h`` (MODEL.md section 5)."""
    return (h - g) / dsl.max(1.0, dsl.abs(h))


@dsl.func
def log2_1p(x: f32) -> f32:
    """``log2(1 + x)`` accurate for small ``x >= 0``, with no division or branch.

    ``u = 1 + x`` rounded; for ``u < 2`` its offset ``u - 1`` is exact and read from the bits of ``u``
    (``(bits(u) - bits(1)) 2^-23``), so ``c = x - (u - 1)`` is the exact rounding error even where a
    compiler may reassociate (Taichi's fast math folds a float ``(1 + x) - 1`` to ``x``). Then
    ``log2(1 + x) = log2(u) + c / (u ln 2)`` to first order, with ``1/u`` taken as ``2 - u`` (error
    ``(u-1)^2/u``); the term is dropped for ``u >= 2``, where it is under one ulp of ``log2(u)``.
    """
    u = 1.0 + x
    c = x - f32(dsl.float_bits(u) - ONE_BITS) * ULP_ONE
    return dsl.log2(u) + c * dsl.max(2.0 - u, 0.0) * INV_LN2


# ---------------------------------------------------------------------- section 4, per slot
@dsl.func
def distances(q: vec3, Ws: vec3, Wd: vec3) -> vec2:
    """Squared ``dsu^2, ddu^2`` [m^2] at slot end point ``q``, floored at ``DIST_FLOOR^2``."""
    return vec2(dsl.max(dsl.length_sq(q - Ws), D2_FLOOR), dsl.max(dsl.length_sq(q - Wd), D2_FLOOR))


@dsl.func
def path_gain(d2: f32, alpha: f32) -> f32:
    """``d^-alpha = (d^2)^(-alpha/2)`` from the squared distance: one ``pow`` (libm's, within an ulp), where
    ``exp(-alpha/2 ln d^2)`` took two calls and two roundings (2.5 % of a GA generation's CPU time)."""
    return dsl.pow(d2, -0.5 * alpha)


@dsl.func
def uplink_rate(B: f32, theta: f32, Ps: f32, g_su: f32) -> f32:
    """``Ru = B log2(1 + theta Ps dsu^-alpha)`` [bit/s], eq. (21); ``g_su = dsu^-alpha``."""
    return B * log2_1p(theta * Ps * g_su)


@dsl.func
def sink_rate(B: f32, theta: f32, eta_w0: f32, gain: f32, Ps: f32, Pu: f32, g_su: f32, g_du: f32) -> f32:
    """``Rd = B log2(1 + theta ddu^-a (eta w0 Ps dsu^-a + cache_gain Pu))`` [bit/s], eq. (22)."""
    return B * log2_1p(theta * g_du * (eta_w0 * Ps * g_su + gain * Pu))


@dsl.func
def flight_coefficients(scale: f32, dt: f32, P0: f32, P1: f32, k1: f32, k2: f32, k3: f32) -> vec6:
    """Per-row constants of eq. (9), the energy ones times ``scale``:
    ``(s P0 dt, s P0 k1 / dt, s P1 dt^2, s k3 / dt^2, dt^4, k2)`` (the divisions leave the slot loop)."""
    dt2 = dt * dt
    return vec6(scale * P0 * dt, scale * P0 * k1 / dt, scale * P1 * dt2, scale * k3 / dt2, dt2 * dt2, k2)


@dsl.func
def flight_energy(D: f32, c: vec6) -> f32:
    """Rotary-wing flight energy of a step ``D`` [m], eq. (9) [J], from :func:`flight_coefficients` ``c``:
    ``P0 (dt + k1 D^2/dt) + P1 dt^2 / sqrt(sqrt(dt^4 + k2^2 D^4) + k2 D^2) + k3 D^3/dt^2``
    (stable induced term; times the ``scale`` of ``c``)."""
    D2 = D * D
    kD2 = c[5] * D2
    return c[0] + c[1] * D2 + c[2] / dsl.sqrt(dsl.sqrt(c[4] + kD2 * kD2) + kD2) + c[3] * D2 * D


@dsl.func
def radio_energy(tau: f32, dt: f32, Pb: f32, Pu: f32) -> f32:
    """``E_tx = tau dt (Pb + Pu)`` [J]."""
    return tau * dt * (Pb + Pu)


@dsl.func
def harvested_energy(tau: f32, g_su: f32, mu_dt_w0_P: f32) -> f32:
    """``E_h = mu (1 - tau) dt w0 P_WPT dsu^-alpha`` [J], eq. (7); ``mu_dt_w0_P = mu dt w0 P_WPT``."""
    return mu_dt_w0_P * (1.0 - tau) * g_su


@dsl.func
def step_lengths(q_prev: vec3, q: vec3) -> f32:
    """``D[n] = ||q[n] - q[n-1]||`` [m]."""
    return dsl.length(q - q_prev)


@dsl.func
def axis_margin(q_min: f32, q_max: f32, lo: f32, hi: f32) -> f32:
    """Worst normalised slack of ``lo <= q <= hi`` on one axis over waypoints spanning ``[q_min, q_max]``."""
    return dsl.min(relaxed(q_max, hi), (q_min - lo) / dsl.max(1.0, dsl.abs(lo)))


@dsl.func
def box_margin(q_min: vec3, q_max: vec3, lo: vec3, hi: vec3) -> f32:
    """Worst normalised slack of ``lo <= q <= hi`` (flight box) over waypoints spanning ``[q_min, q_max]``.

    The slack is monotone in q, so its minimum over the waypoints is reached at the per-axis extremes:
    one division per axis for the whole row instead of one per waypoint.
    """
    m = dsl.min(BIG, axis_margin(q_min[0], q_max[0], lo[0], hi[0]))
    m = dsl.min(m, axis_margin(q_min[1], q_max[1], lo[1], hi[1]))
    return dsl.min(m, axis_margin(q_min[2], q_max[2], lo[2], hi[2]))


@dsl.func
def bounds_margin(
    tau_min: f32,
    tau_max: f32,
    Pu_min: f32,
    Pu_top: f32,
    Ps_min: f32,
    Ps_top: f32,
    PuPs_top: f32,
    Pu_max: f32,
    Ps_max: f32,
    P_max: f32,
) -> f32:
    """Worst normalised slack of (29h) ``0 <= tau <= 1`` and the (29e) power bounds over all slots,
    from the per-row extremes of tau, Pu, Ps and Pu + Ps (the slacks are monotone in each)."""
    m = dsl.min(relaxed(tau_max, 1.0), tau_min)
    m = dsl.min(m, dsl.min(relaxed(Pu_top, Pu_max), Pu_min))
    m = dsl.min(m, dsl.min(relaxed(Ps_top, Ps_max), Ps_min))
    return dsl.min(m, relaxed(PuPs_top, P_max))


# ---------------------------------------------------------------------- one parameter row, one slot, one row
PARAMETERS = (
    *("B", "theta", "alpha", "w0", "eta", "cache_gain", "mu", "P_WPT", "Pb"),  # (21), (22), (7)
    *("Pu_max", "Ps_max", "P_max", "S", "c_r", "step_max"),  # (29b), (29c), (29e), (29f)
    *("dt", "P0", "P1", "k1", "k2", "k3", "E0", "penalty", "tol"),  # (9), (29d), sections 5-6
    *("Ws", "Wd", "box_lo", "box_hi", "qI", "qF"),  # points [m]
)
"""The columns of :mod:`kernels.params` the device model reads, fields of :data:`Model` under their names: a
new model parameter is its name here and its formula (its column comes from the Scenario). Only these,
because every column more is a field that each kernel's model copies through its functions: with all 55,
Taichi compiled about 5 % slower, and both loaded their cached kernels a few percent slower."""

Model = dsl.struct(
    "Model",
    {
        **_params.struct_fields(PARAMETERS, f32, vec3),  # the columns, by name
        "eta_w0": f32,  # eta w0, (22)
        "harvest": f32,  # mu dt w0 P_WPT [J], (7)
        "fly": vec6,  # flight_coefficients of (9), times the energy scale
    },
)
"""Parameter row p (:mod:`kernels.params`) as every kernel reads it, with the products that leave the slot
loop (:func:`model`): a new model parameter enters the device code here, by its column's name."""

read_row = _dsl.generated(globals(), "read_row", _params.reader_source("read_row", "Model", PARAMETERS))


@dsl.func
def model(params: dsl.table, p: i32, energy_scale: f32) -> Model:
    """:data:`Model` of parameter row ``p``; ``energy_scale`` multiplies the flight energy (9)
    (``flight_energy_scale`` in (29d), 1 for the reported per-slot values)."""
    m = read_row(params, p)
    m.eta_w0 = m.eta * m.w0
    m.harvest = m.mu * m.dt * m.w0 * m.P_WPT
    m.fly = flight_coefficients(energy_scale, m.dt, m.P0, m.P1, m.k1, m.k2, m.k3)
    return m


@dsl.func
def model_29d(params: dsl.table, p: i32) -> Model:
    """:func:`model` with the flight energy scaled by ``flight_energy_scale``, as (29d) and the fitness take it."""
    return model(params, p, params[p, FES])


Slot = dsl.struct(
    "Slot",
    {
        "D": f32,  # step length [m]
        "g_su": f32,  # dsu^-alpha
        "Ru": f32,  # (21) [bit/s]
        "Rd": f32,  # (22) [bit/s]
        "E_fly": f32,  # (9) times the model's energy scale [J]
        "E_tx": f32,  # tau dt (Pb + Pu) [J]
        "E_h": f32,  # (7) [J]
    },
)
"""One slot's physics (MODEL.md section 4), from :func:`slot`."""


@dsl.func
def slot(m: Model, q_prev: vec3, q: vec3, tau: f32, Pu: f32, Ps: f32) -> Slot:
    """The slot flown from ``q_prev`` to ``q`` with ``tau``, ``Pu``, ``Ps``: eqs. (21), (22), (9), E_tx, (7).
    Transcendentals: a ``pow`` per path gain, a log per rate, the three square roots of D and (9); both path
    gains come first (Taichi: the slots kernel took 5-9 % more CPU with the second ``pow`` after ``Ru``)."""
    d2 = distances(q, m.Ws, m.Wd)
    g_su = path_gain(d2[0], m.alpha)
    g_du = path_gain(d2[1], m.alpha)
    D = step_lengths(q_prev, q)
    return Slot(
        D=D,
        g_su=g_su,
        Ru=uplink_rate(m.B, m.theta, Ps, g_su),
        Rd=sink_rate(m.B, m.theta, m.eta_w0, m.cache_gain, Ps, Pu, g_su, g_du),
        E_fly=flight_energy(D, m.fly),
        E_tx=radio_energy(tau, m.dt, m.Pb, Pu),
        E_h=harvested_energy(tau, g_su, m.harvest),
    )


Row = dsl.struct(
    "Row",
    {
        "rd": f32,  # sum tau Rd = F / dt
        "ru": f32,  # sum tau Ru = U / dt
        "spent": f32,  # flight + radio energy [J]
        "gained": f32,  # E0 + harvest [J]
        "m_energy": f32,  # worst slack of (29d) so far
        "first": i32,  # first slot (1-based) where (29d) fails, -1: none
        "D_max": f32,
        "q_min": vec3,  # waypoints, the first included
        "q_max": vec3,
        "r_min": vec3,  # tau, Pu, Ps
        "r_max": vec3,
        "PuPs_max": f32,
    },
)
"""A row's running sums (the objective and (29b) over ``dt``, (29d)) and the extremes its margins need,
after the slots added so far (:func:`row_start`, :func:`row_add`)."""


@dsl.func
def row_start(m: Model, q0: vec3) -> Row:
    """A row before its first slot, from its first waypoint ``q0``."""
    return Row(
        rd=0.0,
        ru=0.0,
        spent=0.0,
        gained=m.E0,
        m_energy=BIG,
        first=-1,
        D_max=0.0,
        q_min=q0,
        q_max=q0,
        r_min=vec3(BIG, BIG, BIG),
        r_max=vec3(-BIG, -BIG, -BIG),
        PuPs_max=-BIG,
    )


@dsl.func
def row_add(r: Row, m: Model, n: i32, q_prev: vec3, q: vec3, tau: f32, Pu: f32, Ps: f32) -> Row:
    """``r`` after slot ``n`` (0-based) from ``q_prev`` to ``q``: (29d) is checked on the sums so far."""
    s = slot(m, q_prev, q, tau, Pu, Ps)
    spent = r.spent + (s.E_fly + s.E_tx)
    gained = r.gained + s.E_h
    slack = relaxed(spent, gained)
    first = r.first
    if slack < -m.tol and first < 0:
        first = n + 1
    radio = vec3(tau, Pu, Ps)
    return Row(
        rd=r.rd + tau * s.Rd,
        ru=r.ru + tau * s.Ru,
        spent=spent,
        gained=gained,
        m_energy=dsl.min(r.m_energy, slack),
        first=first,
        D_max=dsl.max(r.D_max, s.D),
        q_min=dsl.min(r.q_min, q),
        q_max=dsl.max(r.q_max, q),
        r_min=dsl.min(r.r_min, radio),
        r_max=dsl.max(r.r_max, radio),
        PuPs_max=dsl.max(r.PuPs_max, Pu + Ps),
    )


Margins = dsl.struct(
    "Margins",
    {
        "F": f32,  # objective [bit]
        "U": f32,  # uplink [bit]
        "speed": f32,  # (29f)
        "end": f32,  # (29g)
        "box": f32,
        "bounds": f32,  # (29e), (29h)
        "energy": f32,  # (29d)
        "b29": f32,  # (29b)
        "c29": f32,  # (29c)
    },
)
"""A row's objective F and uplink U [bit] and its constraint margins (MODEL.md section 5)."""


@dsl.func
def margins(m: Model, rd: f32, ru: f32, speed: f32, end: f32, box: f32, bounds: f32, energy: f32) -> Margins:
    """:data:`Margins` from the sums ``rd = sum tau Rd``, ``ru = sum tau Ru`` and the other margins."""
    F = m.dt * rd
    U = m.dt * ru
    return Margins(
        F=F,
        U=U,
        speed=speed,
        end=end,
        box=box,
        bounds=bounds,
        energy=energy,
        b29=relaxed(F, U + m.c_r * m.S),
        c29=relaxed(m.S, F),
    )


@dsl.func
def end_margin(m: Model, q0: vec3, qN: vec3) -> f32:
    """Margin of the fixed end points (29g): minus the larger distance from ``qI``, ``qF`` [m]."""
    return -dsl.max(dsl.length(q0 - m.qI), dsl.length(qN - m.qF))


@dsl.func
def row_margins(r: Row, m: Model, q0: vec3, qN: vec3) -> Margins:
    """The :data:`Margins` of a whole row (first and last waypoints ``q0``, ``qN``); each slack of speed,
    box and bounds is monotone in its quantity, so the row's extremes give it (one division per row)."""
    bounds = bounds_margin(
        r.r_min[0],
        r.r_max[0],
        r.r_min[1],
        r.r_max[1],
        r.r_min[2],
        r.r_max[2],
        r.PuPs_max,
        m.Pu_max,
        m.Ps_max,
        m.P_max,
    )
    return margins(
        m,
        r.rd,
        r.ru,
        relaxed(r.D_max, m.step_max),
        end_margin(m, q0, qN),
        box_margin(r.q_min, r.q_max, m.box_lo, m.box_hi),
        bounds,
        r.m_energy,
    )


@dsl.func
def box_margin_at(q: vec3, m: Model) -> f32:
    """Normalised slack of the flight box at one waypoint, divided as :func:`box_margin` (its minimum over
    the waypoints is that function's, float32 rounding being monotone)."""
    return box_margin(q, q, m.box_lo, m.box_hi)


@dsl.func
def hard_margin(g: Margins) -> f32:
    """The worst margin of the hard constraints (GA_HARD: speed, end points, box, bounds, (29d), (29b))."""
    return dsl.min(dsl.min(dsl.min(g.speed, g.end), dsl.min(g.box, g.bounds)), dsl.min(g.energy, g.b29))


@dsl.func
def ga_fitness(g: Margins, m: Model) -> f32:
    """GA fitness (MODEL.md section 6): 0 unless every hard constraint holds, ``penalty F`` when only (29c)
    fails, else ``F``."""
    fit = f32(0.0)
    if hard_margin(g) >= -m.tol:
        fit = g.F
        if g.c29 < -m.tol:
            fit = m.penalty * g.F
    return fit


@dsl.func
def slot_terms(m: Model, q_prev: vec3, q: vec3, radio: vec3) -> vec7:
    """What the slot from ``q_prev`` to ``q`` with ``radio = (tau, Pu, Ps)`` adds to its row's margins, for a
    row pass that evaluates the slots apart and sums them afterwards (:func:`sums_add`; the GA engines' GPU
    path): its flight + radio energy (9), harvest (7), ``tau Rd``, ``tau Ru`` (21)-(22) and its slacks of
    (29f), the box and the bounds (29e), (29h), each a monotone function of its quantity as :func:`row_margins`
    takes it, so their minimum over the slots is that function's bit for bit."""
    s = slot(m, q_prev, q, radio[0], radio[1], radio[2])
    return vec7(
        s.E_fly + s.E_tx,
        s.E_h,
        radio[0] * s.Rd,
        radio[0] * s.Ru,
        relaxed(s.D, m.step_max),
        box_margin_at(q, m),
        bounds_margin(
            radio[0],
            radio[0],
            radio[1],
            radio[1],
            radio[2],
            radio[2],
            radio[1] + radio[2],
            m.Pu_max,
            m.Ps_max,
            m.P_max,
        ),
    )


Sums = dsl.struct(
    "Sums",
    {
        "spent": f32,  # flight + radio energy [J]
        "gained": f32,  # E0 + harvest [J]
        "rd": f32,  # sum tau Rd = F / dt
        "ru": f32,  # sum tau Ru = U / dt
        "energy": f32,  # worst slack of (29d) so far
        "speed": f32,  # worst slack of (29f)
        "box": f32,
        "bounds": f32,  # (29e), (29h)
    },
)
"""A row's sums of :func:`slot_terms` in slot order (:func:`sums_start`, :func:`sums_add`)."""


@dsl.func
def sums_start(m: Model, q0: vec3) -> Sums:
    """:data:`Sums` before the first slot of a row whose first waypoint is ``q0``."""
    return Sums(
        spent=0.0, gained=m.E0, rd=0.0, ru=0.0, energy=BIG, speed=BIG, box=box_margin_at(q0, m), bounds=BIG
    )


@dsl.func
def sums_add(a: Sums, v: vec7) -> Sums:
    """``a`` after the next slot's :func:`slot_terms` ``v``: (29d) is checked on the sums so far."""
    spent = a.spent + v[0]
    gained = a.gained + v[1]
    return Sums(
        spent=spent,
        gained=gained,
        rd=a.rd + v[2],
        ru=a.ru + v[3],
        energy=dsl.min(a.energy, relaxed(spent, gained)),
        speed=dsl.min(a.speed, v[4]),
        box=dsl.min(a.box, v[5]),
        bounds=dsl.min(a.bounds, v[6]),
    )


@dsl.func
def sums_margins(a: Sums, m: Model, q0: vec3, qN: vec3) -> Margins:
    """The :data:`Margins` of a row from its :data:`Sums` (first and last waypoints ``q0``, ``qN``)."""
    return margins(m, a.rd, a.ru, a.speed, end_margin(m, q0, qN), a.box, a.bounds, a.energy)


@dsl.func
def violation(g: Margins) -> f32:
    """The summed violation of the hard margins (Deb's ranking key is minus it where the fitness is not
    positive, :func:`ga.operators_feasibility.ranking_key`)."""
    v = dsl.max(0.0, -g.speed) + dsl.max(0.0, -g.end)
    v = v + dsl.max(0.0, -g.box)
    v = v + dsl.max(0.0, -g.bounds)
    v = v + dsl.max(0.0, -g.energy)
    return v + dsl.max(0.0, -g.b29)


# ---------------------------------------------------------------------- sections 5-6: a row of the kernels
@dsl.func
def fitness_row(
    params: dsl.table,
    row_param: dsl.ints,
    x: dsl.table,
    y: dsl.table,
    z: dsl.table,
    tau: dsl.table,
    Pu: dsl.table,
    Ps: dsl.table,
    fitness: dsl.column,
    throughput: dsl.column,
    uplink: dsl.column,
    margins_out: dsl.table,
    first_violation: dsl.ints,
    r: i32,
):
    """Objective, uplink sum, the 7 constraint margins, first (29d) violation and GA fitness of row r."""
    p = row_param[r]
    m = model_29d(params, p)
    q_prev = waypoint(x, y, z, 0, r)
    acc = row_start(m, q_prev)
    for n in range(tau.shape[0]):
        q = waypoint(x, y, z, n + 1, r)
        acc = row_add(acc, m, n, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
        q_prev = q
    g = row_margins(acc, m, waypoint(x, y, z, 0, r), q_prev)
    margins_out[0, r] = g.speed
    margins_out[1, r] = g.end
    margins_out[2, r] = g.box
    margins_out[3, r] = g.bounds
    margins_out[4, r] = g.energy
    margins_out[5, r] = g.b29
    margins_out[6, r] = g.c29
    throughput[r] = g.F
    uplink[r] = g.U
    fitness[r] = ga_fitness(g, m)
    first_violation[r] = acc.first


@dsl.func
def slots_row(
    params: dsl.table,
    row_param: dsl.ints,
    x: dsl.table,
    y: dsl.table,
    z: dsl.table,
    tau: dsl.table,
    Pu: dsl.table,
    Ps: dsl.table,
    D_out: dsl.table,
    Ru_out: dsl.table,
    Rd_out: dsl.table,
    E_fly_out: dsl.table,
    E_tx_out: dsl.table,
    E_h_out: dsl.table,
    r: i32,
):
    """Per-slot D, Ru, Rd, E_fly (unscaled), E_tx, E_h of row r (what ``Evaluation`` reports)."""
    m = model(params, row_param[r], 1.0)
    q_prev = waypoint(x, y, z, 0, r)
    for n in range(tau.shape[0]):
        q = waypoint(x, y, z, n + 1, r)
        s = slot(m, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
        D_out[n, r] = s.D
        Ru_out[n, r] = s.Ru
        Rd_out[n, r] = s.Rd
        E_fly_out[n, r] = s.E_fly
        E_tx_out[n, r] = s.E_tx
        E_h_out[n, r] = s.E_h
        q_prev = q


# ---------------------------------------------------------------------- section 7
@dsl.func
def dts_closed_form(
    Ru: f32, Rd: f32, X1: f32, E_fly: f32, c_r_S: f32, N_dt: f32, dt: f32, Pb: f32, Pu: f32
) -> f32:
    """Theorem 1: ``c_r S / (N dt (Rd - Ru))`` if ``Rd > Ru`` else ``(X1 - E_fly) / (X1 + dt (Pb + Pu))``.

    ``E_fly`` is already scaled by ``flight_energy_scale``; ``X1 = mu dt w0 P_WPT dsu^-alpha`` [J].
    """
    gap = Rd - Ru
    value = (X1 - E_fly) / (X1 + dt * (Pb + Pu))
    if gap > 0.0:
        value = c_r_S / (N_dt * gap)
    return value


@dsl.func
def safeguard(tau: f32, low: f32, high: f32) -> f32:
    """``tau >= 1`` -> ``high``, ``tau <= 0`` -> ``low``, else ``tau`` (MODEL.md section 7)."""
    value = tau
    if tau >= 1.0:
        value = high
    elif tau <= 0.0:
        value = low
    return value


@dsl.func
def dts_row(
    params: dsl.table,
    row_param: dsl.ints,
    x: dsl.table,
    y: dsl.table,
    z: dsl.table,
    Pu: dsl.table,
    Ps: dsl.table,
    low: f32,
    high: f32,
    tau: dsl.table,
    r: i32,
):
    """Closed-form DTS ratio of every slot of row r, with the safeguard, written into ``tau``."""
    m = model_29d(params, row_param[r])
    N = tau.shape[0]
    c_r_S = m.c_r * m.S
    N_dt = f32(N) * m.dt
    q_prev = waypoint(x, y, z, 0, r)
    for n in range(N):
        q = waypoint(x, y, z, n + 1, r)
        s = slot(m, q_prev, q, 0.0, Pu[n, r], Ps[n, r])  # at tau = 0, E_h is X1
        value = dts_closed_form(s.Ru, s.Rd, s.E_h, s.E_fly, c_r_S, N_dt, m.dt, m.Pb, Pu[n, r])
        tau[n, r] = safeguard(value, low, high)
        q_prev = q
