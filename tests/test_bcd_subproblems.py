"""BCD subproblems: DPP compliance, built once and re-solved, and the surrogates' bound properties."""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.bcd import BCDConfig, run_bcd
from skycache.bcd.coefficients import MW, induced_term, power_values, trajectory_values
from skycache.bcd.subproblems import BUILDS, build_power, build_tau_lp, build_trajectory
from skycache.kernels.numpy_backend import distances, dts_closed_form, evaluate, step_lengths


@pytest.fixture(scope="module")
def one_uav():
    """UAV 1 of the reference preset at T = 5 s, at the authors' initial point with Theorem 1's tau."""
    sc = Scenario.preset("reference", T=5.0).replace(M=1, qI=[[0.0, 10.0, 10.0]], qF=[[20.0, 10.0, 10.0]])
    x0 = Solution.initial(sc)
    tau = dts_closed_form(sc, x0.q, x0.Pu, x0.Ps)
    return sc, x0.q[0], tau[0], x0.Pu[0], x0.Ps[0]


@pytest.mark.parametrize("altitude", [None, 5.0])
def test_trajectory_is_dpp(one_uav, altitude):
    sc = one_uav[0]
    assert build_trajectory(sc, altitude).problem.is_dpp()


@pytest.mark.parametrize("surrogate", ["exact", "paper"])
def test_power_and_lp_are_dpp(one_uav, surrogate):
    sc = one_uav[0]
    assert build_power(sc, surrogate).problem.is_dpp()
    assert build_tau_lp(sc).problem.is_dpp()


def test_resolve_does_not_rebuild(one_uav):
    sc, q, tau, Pu, Ps = one_uav
    before = dict(BUILDS)
    sp = build_trajectory(sc)
    assert BUILDS["trajectory"] == before.get("trajectory", 0) + 1
    for _ in range(3):
        sp.set_values(trajectory_values(sc, q, tau, Pu, Ps, 0.0))
        sp.solve("CLARABEL", {}, canon_backend="COO")
    assert BUILDS["trajectory"] == before.get("trajectory", 0) + 1
    assert sp.solves == 3 and sp.compile_s > 0 and sp.solve_s > 0


@pytest.mark.parametrize("workers", [1, 2])
def test_run_builds_each_problem_once_per_process(workers):
    """Each kind is built once per process and problem key (never per iteration, UAV or start): with
    worker processes in the parent, before they fork from it."""
    res = run_bcd(
        Scenario.preset("reference", T=5.0, S=10e6, M=3, Vmax=17.0 + workers),  # keys no other test builds
        BCDConfig(workers=workers, max_outer=3, max_inner=3),
    )
    b = res.info["builds"]
    assert b["trajectory"] == 1 and b["power"] == 1
    assert b.get("tau_lp", 0) <= 1
    solves = res.info["subproblems"]["trajectory"]["solves"]
    assert solves >= 2 * 3 and solves == sum(
        1 for t in res.info["trace"] for x in t if x["block"] == "trajectory"
    )


def test_trajectory_surrogate_is_tight_and_below(one_uav):
    """At the linearisation point the SCA objective equals F; elsewhere it is a lower bound (Lemma 2)."""
    sc, q, tau, Pu, Ps = one_uav
    v = trajectory_values(sc, q, tau, Pu, Ps, 0.0)
    F = evaluate(sc, q[None], tau[None], Pu[None], Ps[None]).throughput[0]

    def surrogate(q_new):
        dsu, ddu = distances(sc, q_new[1:])
        return 1e6 * (
            v["obj_const"] + v["obj_a"] @ (dsu**sc.alpha / v["a0"]) + v["obj_b"] @ (ddu**sc.alpha / v["b0"])
        )

    assert surrogate(q) == pytest.approx(F, rel=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_new = q.copy()
        q_new[1:-1] = np.clip(q[1:-1] + rng.normal(0.0, 3.0, q[1:-1].shape), sc.box_lo, sc.box_hi)
        F_new = evaluate(sc, q_new[None], tau[None], Pu[None], Ps[None]).throughput[0]
        assert surrogate(q_new) <= F_new * (1 + 1e-12)


def test_induced_term_matches_eq9(one_uav):
    """y of the rotary-wing bound solves y^4 + 2 k2 D^2 y^2 = dt^4 (eq. (9))."""
    sc = one_uav[0]
    D = np.array([0.0, 1.0, 5.0, 10.0])
    y = induced_term(sc, D)
    np.testing.assert_allclose(y**4 + 2 * sc.k2 * D**2 * y**2, sc.dt**4, rtol=1e-12)
    assert y[0] == pytest.approx(sc.dt)


def test_power_surrogates_bound_the_rate(one_uav):
    """Minoriser <= ln(1+z) <= tangent, both tight at z0 (Lemma 4 as used in P1.1^P)."""
    sc, q, tau, Pu, Ps = one_uav
    v = power_values(sc, q, tau, Pu, Ps, 0.0)
    z0 = v["kP"] * Ps * MW + v["kU"] * Pu * MW
    exact = lambda z: float(np.sum(v["w"] * np.log1p(z)))
    minor = lambda z: v["min_const"] - float(v["min_w"] @ (1.0 / z))
    assert minor(z0) == pytest.approx(exact(z0), rel=1e-12)
    for s in (0.2, 0.7, 1.5):
        z = s * z0
        tangent = v["tan_const"] + float(v["tan_P"] @ (s * Ps * MW) + v["tan_U"] @ (s * Pu * MW))
        assert minor(z) <= exact(z) <= tangent
    assert step_lengths(q[None]).shape == (1, sc.N)
