"""The model's two other array types agree with the float64 numpy reference at every preset and
scheme. The NLP (``nlp/model.py``: objective (29a), (29b), (29c), (29f) and (29d) rows) and the
DRL's per-slot physics (``drl/slot.py``: eqs. (7), (9), (21), (22)) hold no copy of the formulas:
they call the reference's functions (``kernels/numpy_backend.py``) on CasADi symbols and on Python
floats. What stays theirs, and is checked here, is how they compose them: the NLP's units, its
parameter vector, its smooth hover term and its constraint rows; the DRL's sums per slot.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario
from skycache.drl.slot import SlotPhysics
from skycache.kernels.numpy_backend import evaluate
from skycache.scenario import PRESETS
from skycache.schemes import SCHEMES, Scheme, make_scheme

T_SMALL = 5.0  # N = 10 slots


def _scheme(preset: str, name: str) -> Scheme:
    return make_scheme(Scenario.preset(preset, T=T_SMALL), name)


def _point(scheme: Scheme, seed: int) -> tuple[np.ndarray, ...]:
    """A random point of every UAV, inside the flight box and the power bounds, with the scheme's
    fixed altitude and powers where it has them: q (M, N+1, 3), tau, Pu, Ps (M, N)."""
    sc = scheme.scenario
    rng = np.random.default_rng(seed)
    q = rng.uniform(sc.box_lo, sc.box_hi, size=(sc.M, sc.N + 1, 3))
    tau = rng.uniform(0, 1, (sc.M, sc.N))
    Pu = rng.uniform(0, sc.Pu_max, (sc.M, sc.N))
    Ps = rng.uniform(0, sc.Ps_max, (sc.M, sc.N))
    if scheme.altitude is not None:
        q[..., 2] = scheme.altitude
    if scheme.fixed_powers:
        Pu[:], Ps[:] = scheme.Pu, scheme.Ps
    return q, tau, Pu, Ps


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("preset", PRESETS)
def test_the_nlp_casadi_model_is_the_reference(preset, name):
    """f and g of ``nlp.model.p1_function`` equal the reference's F, (29b), (29c) and (29f) to 1e-10
    for every UAV; the (29d) rows lie between the reference's and that plus the smoothing bound of
    the hover term (``HOVER_EPS``)."""
    pytest.importorskip("casadi")
    from skycache.nlp.model import HOVER_EPS, MBIT, MJ, Layout, p1_function, parameter_values

    scheme = _scheme(preset, name)
    sc = scheme.scenario
    q, tau, Pu, Ps = _point(scheme, seed=PRESETS.index(preset) * 10 + SCHEMES.index(name))
    ev = evaluate(sc, q, tau, Pu, Ps)
    lay = Layout(sc.N, "cumulative")
    G = lay.g_slices()
    function = p1_function(sc.N, "cumulative")
    for m in range(sc.M):
        one = sc.uav(m)
        f, g = (
            np.asarray(v).ravel()
            for v in function(lay.pack(q[m], tau[m], Pu[m], Ps[m]), parameter_values(one))
        )
        assert -f[0] == pytest.approx(ev.throughput[m] * MBIT, rel=1e-10)
        assert g[G["29b"]][0] == pytest.approx((ev.throughput[m] - ev.uplink[m]) * MBIT, rel=1e-10, abs=1e-12)
        assert g[G["29c"]][0] == pytest.approx(ev.throughput[m] * MBIT, rel=1e-10)
        np.testing.assert_allclose(g[G["speed"]], ev.D[m] ** 2, rtol=1e-10)
        spent = np.cumsum(one.flight_energy_scale * ev.E_fly[m] + ev.E_tx[m] - ev.E_h[m]) * MJ
        slack = np.cumsum(one.flight_energy_scale * one.k3 * ev.D[m] * HOVER_EPS**2 / (2 * one.dt**2)) * MJ
        scale = np.abs(spent).max() + 1.0
        assert np.all(g[G["energy"]] >= spent - 1e-12 * scale)
        assert np.all(g[G["energy"]] <= spent + slack + 1e-12 * scale)
        np.testing.assert_allclose(g[G["power"]], (Pu[m] + Ps[m]) * 1e3, rtol=1e-12)


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("preset", PRESETS)
def test_the_drl_slot_model_is_the_reference(preset, name):
    """``drl.slot.SlotPhysics.slot`` of every UAV and slot equals the reference's delivered bits
    ``tau dt Rd``, uplink bits ``tau dt Ru`` and (29d) margin change ``E_h - s E_fly - E_tx`` to 1e-12."""
    scheme = _scheme(preset, name)
    sc = scheme.scenario
    q, tau, Pu, Ps = _point(scheme, seed=100 + PRESETS.index(preset) * 10 + SCHEMES.index(name))
    ev = evaluate(sc, q, tau, Pu, Ps)
    physics = SlotPhysics.of(sc)
    got = np.array(
        [
            [
                physics.slot(
                    tuple(q[m, n]), tuple(q[m, n + 1]), float(tau[m, n]), float(Pu[m, n]), float(Ps[m, n])
                )
                for n in range(sc.N)
            ]
            for m in range(sc.M)
        ]
    )
    t_dt = tau * sc.dt
    np.testing.assert_allclose(got[..., 0], t_dt * ev.Rd, rtol=1e-12)
    np.testing.assert_allclose(got[..., 1], t_dt * ev.Ru, rtol=1e-12)
    change = ev.E_h - sc.flight_energy_scale * ev.E_fly - ev.E_tx
    np.testing.assert_allclose(got[..., 2], change, rtol=1e-12, atol=1e-12 * np.abs(change).max())
    np.testing.assert_allclose(got[..., 0].sum(axis=1), ev.throughput, rtol=1e-12)
    np.testing.assert_allclose(got[..., 1].sum(axis=1), ev.uplink, rtol=1e-12)


def test_the_nlp_reads_every_scenario_number_from_its_parameter_vector():
    """``parameter_symbols(p)`` gives each attribute of ``CONSTANTS`` the entry of ``p`` that
    ``parameter_values`` put there (a point as a 1x3 row), and the float constants the DRL reads are
    the scenario's own: so a formula reading any scenario number sees the same value in numpy, NLP and DRL."""
    ca = pytest.importorskip("casadi")
    from skycache.kernels.numpy_backend import CONSTANTS, constants
    from skycache.nlp.model import PARAMS, parameter_symbols, parameter_values

    sc = Scenario.preset("paper", T=T_SMALL, alpha=2.45, E0=0.3, cache_gain_offset=0.5)
    p = ca.SX.sym("p", len(PARAMS))
    symbols, floats = parameter_symbols(p), constants(sc)
    names = [name for name, _ in CONSTANTS]
    assert {"alpha", "theta", "cache_gain", "P0", "k3", "E0", "Ws", "Wd", "flight_energy_scale"} <= set(names)
    read = ca.Function("read", [p], [ca.vec(getattr(symbols, name)) for name in names])
    values = read(parameter_values(sc))
    for name, value in zip(names, values):
        expected = np.ravel(getattr(sc, name))
        np.testing.assert_array_equal(np.asarray(value).ravel(), expected)
        np.testing.assert_array_equal(np.ravel(getattr(floats, name)), expected)
