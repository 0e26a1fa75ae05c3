"""Algorithm 1 end to end: monotone incumbent, feasibility by the numpy reference, schemes, failures."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from skycache.bcd import BCDConfig, run_bcd
from skycache.kernels import get_backend
from skycache.kernels.numpy_backend import evaluate
from skycache import Scenario, Solution
from skycache.errors import ScenarioError

SHORT = BCDConfig(workers=1, max_outer=3, max_inner=4)


def check_feasible_and_reported(res):
    ev = evaluate(res.scenario, res.solution.q, res.solution.tau, res.solution.Pu, res.solution.Ps)
    for name in ("speed", "endpoints", "box", "bounds", "energy", "29b", "29c"):
        assert ev.constraints[name].all(), name
    assert ev.feasible.all()
    assert res.history[-1] == pytest.approx(ev.throughput.sum(), rel=1e-12)
    assert res.total_throughput == pytest.approx(ev.throughput.sum(), rel=1e-12)
    return ev


@pytest.fixture(scope="module")
def short_run():
    calls = []
    res = run_bcd(Scenario.preset("reference", T=5.0, S=10e6), SHORT, progress=lambda *a: calls.append(a))
    return res, calls


def test_history_non_decreasing_and_feasible(short_run):
    res, _ = short_run
    assert np.all(np.diff(res.history) >= 0.0)
    for h in res.info["uav_history_mbit"]:
        assert np.all(np.diff(h) >= 0.0)
    check_feasible_and_reported(res)
    assert res.algorithm == "bcd" and res.status in ("converged", "max_iterations")


def test_progress_reports_true_objective(short_run):
    res, calls = short_run
    done, total, best = zip(*calls)
    assert done[-1] == total[-1] and np.all(np.diff(done) >= 0)
    assert best[-1] == pytest.approx(res.total_throughput, rel=1e-12)
    assert len(calls) >= 3


def test_timings_split(short_run):
    res, _ = short_run
    t = res.timings
    assert all(t[k] >= 0 for k in ("build", "compile", "solve", "evaluate", "loop", "total"))
    assert t["compile"] > 0 and res.info["subproblems"]["trajectory"]["compile_s"] > 0


def test_reference_T20_improves_on_initial_point():
    sc = Scenario.preset("reference")
    x0 = Solution.initial(sc)
    F0 = evaluate(sc, x0.q, x0.tau, x0.Pu, x0.Ps).throughput.sum()
    res = run_bcd(sc, BCDConfig(workers=1))
    ev = check_feasible_and_reported(res)
    assert ev.throughput.sum() > F0 * 1.5          # 102.5 Mbit (infeasible: 29c) -> > 150 Mbit, feasible
    assert np.all(ev.throughput >= sc.S)


def test_scheme_2d_fixes_altitude_and_powers():
    res = run_bcd(Scenario.preset("reference", T=5.0, S=10e6), SHORT, scheme="2d-2uav", H=10.0)
    s = res.solution
    assert np.all(s.q[:, :, 2] == 10.0)
    np.testing.assert_array_equal(s.Pu, 5e-3)
    assert res.info["builds"].get("power", 0) == 0
    check_feasible_and_reported(res)


def test_scheme_3d_op_single_uav():
    res = run_bcd(Scenario.preset("reference", T=5.0, S=10e6), SHORT, scheme="3d-op")
    assert res.scenario.M == 1 and res.scenario.c_r == 0.9
    check_feasible_and_reported(res)


def test_parallel_workers_give_the_same_result():
    sc = Scenario.preset("reference", T=5.0, S=10e6)
    a = run_bcd(sc, SHORT)
    b = run_bcd(sc, BCDConfig(workers=2, max_outer=3, max_inner=4))
    assert b.info["workers"] == 2 and a.info["workers"] == 1
    # same algorithm per UAV; only solver round-off differs (a reused problem vs a fresh one per worker)
    np.testing.assert_allclose(a.solution.q, b.solution.q, atol=1e-3)
    assert a.total_throughput == pytest.approx(b.total_throughput, rel=1e-6)


@pytest.mark.parametrize("mode", ["status", "exception"])
def test_forced_solver_failure_keeps_last_feasible_point(monkeypatch, mode):
    """The 2nd trajectory solve fails: the loop ends cleanly, the incumbent (feasible) is returned."""
    original = cp.Problem.solve
    count = {"trajectory": 0}

    def flaky(self, *args, **kwargs):
        if any(v.name() == "q" for v in self.variables()):
            count["trajectory"] += 1
            if count["trajectory"] == 2:
                if mode == "exception":
                    raise cp.error.SolverError("forced failure")
                self._status = cp.INFEASIBLE
                return None
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", flaky)
    sc = Scenario.preset("reference", T=5.0, S=10e6).replace(M=1, qI=[[0.0, 10.0, 10.0]], qF=[[20.0, 10.0, 10.0]])
    res = run_bcd(sc, SHORT)
    assert res.status == "solver_failed"
    (failure,) = res.info["failures"]
    assert ("infeasible" if mode == "status" else "solver_error") in failure["status"]
    assert failure["subproblem"] == "trajectory" and failure["after_block"] in ("dts", "dts_repair")
    assert np.all(np.diff(res.history) >= 0.0)
    check_feasible_and_reported(res)        # the incumbent after the first trajectory step


def test_bad_options_are_clear_errors():
    with pytest.raises(ScenarioError, match="tau_bounds"):
        BCDConfig(tau_bounds=(0.5, 0.2))
    with pytest.raises(ScenarioError, match="solver"):
        BCDConfig(solver="NOPE")
    with pytest.raises(ScenarioError, match="dts"):
        BCDConfig(dts="magic")
    with pytest.raises(ScenarioError, match="max_inner"):
        BCDConfig(max_inner=0)


def test_workers_are_spawned_under_cuda_and_forked_on_the_cpu():
    from skycache.bcd.solver import start_method

    assert start_method("cpu") == "fork"
    assert start_method("cuda") == "spawn"


def test_float32_backend_accepts_only_points_the_float64_reference_admits():
    from skycache.bcd.uav import _State

    sc = Scenario.preset("reference", T=5.0, M=1, qI=[[0.0, 5.0, 5.0]], qF=[[0.0, 5.0, 5.0]], P_WPT=10.0)
    N = sc.N
    q = np.tile([0.0, 5.0, 5.0], (N + 1, 1))
    tau, Pu, Ps = np.zeros(N), np.full(N, 1e-3), np.full(N, 1e-2)
    ev = evaluate(sc, q[None], tau[None], Pu[None], Ps[None])
    deficit = -ev.margins["energy"][0]            # J missing for (29d) with E0 = 0 (hovering costs more)
    assert deficit > 0
    # E0 short of the need by 1e-6 J: inside the float32 tolerance band (1e-5), outside float64's (1e-9)
    tight = sc.replace(E0=deficit - 1e-6)
    warp_flags = get_backend("warp").evaluate(tight, q[None], tau[None], Pu[None], Ps[None]).constraints["energy"]
    assert warp_flags[0]
    _, admissible, _ = _State(tight, get_backend("warp"), q, tau, Pu, Ps).check(q, tau, Pu, Ps)
    assert not admissible
