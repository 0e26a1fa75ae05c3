"""The float64 numpy reference: one slot by hand (MODEL.md section 4), feasibility edges, shapes."""

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.errors import BackendUnavailableError, ShapeError
from skycache.kernels import get_backend
from skycache.kernels.numpy_backend import evaluate


def one_slot(preset: str) -> tuple[Scenario, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One UAV, one slot (T = dt = 0.5 s) climbing from (5, 0, 7) to (5, 0, 10): D = 3 m, dsu = 10 m,
    ddu = ||(5,0,10) - (15,0,0)|| = 10*sqrt(2) m; tau = 0.6, Pu = 4 mW, Ps = 20 mW."""
    sc = Scenario.preset(preset, M=1, T=0.5, qI=[[5.0, 0.0, 7.0]], qF=[[5.0, 0.0, 10.0]])
    q = np.array([[[5.0, 0.0, 7.0], [5.0, 0.0, 10.0]]])
    return sc, q, np.array([[0.6]]), np.array([[0.004]]), np.array([[0.02]])


def test_one_slot_by_hand_reference():
    ev = evaluate(*one_slot("reference"))
    # theta = exp(-gamma) w0/sigma2 = 561459.4836; dsu^2.2 = 10^2.2 = 158.4893192; ddu^2.2 = 200^1.1 = 339.7292929
    # Ru = 1e6 log2(1 + 561459.4836 * 0.02 / 158.4893192) = 1e6 log2(1 + 70.85139696) = 6.166944301e6 bit/s
    assert ev.Ru[0, 0] == pytest.approx(6166944.301162511, rel=1e-12)
    # Rd: SNR = theta (0.5*1e-3*0.02 + 2*0.004*158.4893192) / (158.4893192 * 339.7292929) = 13.22144245
    #     Rd = 1e6 log2(14.22144245) = 3.829995896e6 bit/s
    assert ev.Rd[0, 0] == pytest.approx(3829995.896456386, rel=1e-12)
    # E_fly (9), D = 3, dt = 0.5: P0 (dt + k1 D^2/dt) = 0.037632 * (0.5 + 0.046875*9/0.5) = 0.0505680
    #   P1 sqrt(sqrt(dt^4 + k2^2 D^4) - k2 D^2) = 0.2777919 * sqrt(sqrt(0.0625 + 17.64^2) - 17.64) = 0.0116912
    #   k3 D^3/dt^2 = 0.00924875 * 27 / 0.25 = 0.9988650   -> 1.0611249 J
    assert ev.E_fly[0, 0] == pytest.approx(1.0611248833423699, rel=1e-10)
    # E_h (7) = 0.84 * (1 - 0.6) * 0.5 * 1e-3 * 1e4 / 158.4893192 = 0.0106000834 J
    assert ev.E_h[0, 0] == pytest.approx(0.010600083387267242, rel=1e-12)
    # E_tx = tau dt (Pb + Pu) = 0.6 * 0.5 * (1e-6 + 0.004) = 0.0012003 J
    assert ev.E_tx[0, 0] == pytest.approx(0.0012003, rel=1e-12)
    # F = tau dt Rd = 0.3 * 3829995.896 bit; uplink = 0.3 * 6166944.301 bit
    assert ev.throughput[0] == pytest.approx(0.3 * 3829995.896456386, rel=1e-12)
    assert ev.uplink[0] == pytest.approx(0.3 * 6166944.301162511, rel=1e-12)


def test_one_slot_by_hand_paper():
    ev = evaluate(*one_slot("paper"))
    # alpha = 2.3: dsu^a = 10^2.3 = 199.5262315, ddu^a = 200^1.15 = 442.7764307
    # Ru = 1e6 log2(1 + 561459.4836*0.02/199.5262315) = 1e6 log2(57.27926507)
    assert ev.Ru[0, 0] == pytest.approx(5839941.076962149, rel=1e-12)
    # cache_gain = ceil(0.45) = 1: SNR = theta (1e-5 + 0.004*199.5262315)/(199.5262315*442.7764307) = 5.07223492
    assert ev.Rd[0, 0] == pytest.approx(2602227.606406823, rel=1e-12)
    # delta = 0.1 -> P0 = 0.3136 W: 0.3136*1.34375 = 0.4214 + 0.0116912 + 0.9988650 = 1.4319569 J
    assert ev.E_fly[0, 0] == pytest.approx(1.4319568833423701, rel=1e-10)
    # E_h = 0.84*0.4*0.5*1e-3*1e4/199.5262315 = 0.00841994552 J
    assert ev.E_h[0, 0] == pytest.approx(0.00841994552493818, rel=1e-12)
    # flight_energy_scale = 1: 1.43 J spent vs 0.0084 J harvested -> (29d) fails in slot 1
    assert not ev.constraints["energy"][0] and ev.first_violation_29d[0] == 1


def straight_line(steps: list[float], Vmax: float) -> tuple[Scenario, np.ndarray]:
    """One UAV along x at y = 5, z = 5 with the given step lengths (dt = 0.5 s)."""
    x = np.concatenate([[0.0], np.cumsum(steps)])
    sc = Scenario.preset(
        "reference", M=1, T=0.5 * len(steps), Vmax=Vmax, qI=[[0.0, 5.0, 5.0]], qF=[[float(x[-1]), 5.0, 5.0]]
    )
    q = np.stack([x, np.full_like(x, 5.0), np.full_like(x, 5.0)], axis=-1)[None]
    return sc, q


def test_step_exactly_at_vmax_passes_and_one_percent_longer_fails():
    sc, q = straight_line([5.0, 5.0, 5.0, 0.0], Vmax=10.0)  # Vmax dt = 5 m exactly
    N = sc.N
    ev = evaluate(sc, q, np.full((1, N), 0.5), np.full((1, N), 1e-3), np.full((1, N), 1e-2))
    assert ev.constraints["speed"][0] and ev.margins["speed"][0] == 0.0
    sc, q = straight_line([5.05, 5.05, 4.9, 0.0], Vmax=10.0)
    ev = evaluate(sc, q, np.full((1, N), 0.5), np.full((1, N), 1e-3), np.full((1, N), 1e-2))
    assert not ev.constraints["speed"][0]
    assert ev.margins["speed"][0] == pytest.approx((5.0 - 5.05) / 5.0)  # normalised slack (h - g)/max(1,|h|)
    assert ev.fitness[0] == 0.0


@pytest.mark.parametrize("k", [1, 4, 9])
def test_energy_budget_first_violated_at_slot_k(k):
    # Hover at one point with tau = 0: every slot costs c = s*E_fly(0) - E_h > 0 net, so with
    # E0 = (k - 1/2) c the running budget (29d) first fails in slot k.
    p = [10.0, 5.0, 5.0]
    base = Scenario.preset("reference", M=1, T=5.0, P_WPT=10.0, qI=[p], qF=[p])
    N = base.N
    q = np.tile(np.asarray(p), (1, N + 1, 1))
    args = (q, np.zeros((1, N)), np.full((1, N), 1e-3), np.full((1, N), 1e-2))
    ev0 = evaluate(base, *args)
    c = base.flight_energy_scale * ev0.E_fly[0, 0] - ev0.E_h[0, 0]
    assert c > 0
    ev = evaluate(base.replace(E0=(k - 0.5) * c), *args)
    assert ev.first_violation_29d[0] == k
    assert not ev.constraints["energy"][0] and ev.fitness[0] == 0.0


def test_29c_failing_alone_gives_penalty_times_F():
    sc = Scenario.preset("reference")
    s = Solution.initial(sc)
    ev = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
    # at the initial point F is about 49 and 53 Mbit < S = 70 Mbit; every other check holds
    assert all(ev.constraints[k].all() for k in ("speed", "endpoints", "box", "bounds", "energy", "29b"))
    assert not ev.constraints["29c"].any() and not ev.feasible.any()
    np.testing.assert_allclose(ev.fitness, 0.5 * ev.throughput, rtol=1e-15)
    np.testing.assert_allclose(ev.margins["29c"], (ev.throughput - 70e6) / ev.throughput)


def test_batch_shapes_are_consistent(short_scenario):
    sc = short_scenario
    s = Solution.initial(sc)
    rng = np.random.default_rng(0)
    P = 3
    q = s.q + rng.normal(0, 0.3, (P, *s.q.shape))
    q[:, :, 0], q[:, :, -1] = s.q[:, 0], s.q[:, -1]
    tau = rng.random((P, *s.tau.shape))
    batch = evaluate(sc, q, tau, np.broadcast_to(s.Pu, tau.shape), np.broadcast_to(s.Ps, tau.shape))
    assert batch.throughput.shape == (P, 2) and batch.Ru.shape == (P, 2, sc.N)
    for p in range(P):
        single = evaluate(sc, q[p], tau[p], s.Pu, s.Ps)
        np.testing.assert_array_equal(single.fitness, batch.fitness[p])
        np.testing.assert_array_equal(single.margins["energy"], batch.margins["energy"][p])
    nested = evaluate(
        sc,
        q.reshape(1, P, *s.q.shape),
        tau[None],
        np.broadcast_to(s.Pu, (1, *tau.shape)),
        np.broadcast_to(s.Ps, (1, *tau.shape)),
    )
    np.testing.assert_array_equal(nested.throughput[0], batch.throughput)


def test_bad_arrays_are_rejected():
    sc = Scenario.preset("reference")
    s = Solution.initial(sc)
    be = get_backend("numpy")
    with pytest.raises(ShapeError, match=r"q has shape \(2, 40, 3\); expected \(..., M, N\+1, 3\)"):
        be.evaluate(sc, s.q[:, 1:], s.tau, s.Pu, s.Ps)
    with pytest.raises(ShapeError, match=r"tau has shape \(2, 39\); expected \(2, 40\)"):
        be.evaluate(sc, s.q, s.tau[:, 1:], s.Pu, s.Ps)
    q = s.q.copy()
    q[0, 3, 1] = np.nan
    with pytest.raises(ShapeError, match=r"q holds NaN or inf \(first at index \[0, 3, 1\]\)"):
        be.evaluate(sc, q, s.tau, s.Pu, s.Ps)
    with pytest.raises(ShapeError, match="Pu must be a numeric array"):
        be.evaluate(sc, s.q, s.tau, "x", s.Ps)


def test_unknown_backend_and_device():
    with pytest.raises(BackendUnavailableError, match="unknown backend 'jax'; available backends: numpy"):
        get_backend("jax")
    with pytest.raises(BackendUnavailableError, match="unknown device 'tpu'; allowed devices: cpu, cuda"):
        get_backend("numpy", device="tpu")
