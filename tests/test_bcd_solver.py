"""Algorithm 1 end to end: monotone acceptance, best point returned, paper mode, multi-start, schemes, failures."""

from __future__ import annotations

import dataclasses
import itertools
import pickle

import cvxpy as cp
import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.bcd import BCDConfig, run_bcd
from skycache.bcd.uav import UAVTask
from skycache.errors import SolutionFileError
from skycache.kernels import get_backend
from skycache.kernels.numpy_backend import evaluate
from skycache.schemes import make_scheme

SHORT = BCDConfig(workers=1, max_outer=3, max_inner=4)
PAPER_T10 = 143526929.34898278
"""[bit] T = 10 s, S = 20 Mbit, com, ``BCDConfig(workers=1)`` before monotone acceptance existed (paper
acceptance, authors' start only): 65.9446 + 77.5823 Mbit, outer iterations [2, 2], inner [4, 5], repairs [1, 2].
That code handed each solve to the previous solve's Clarabel object (cvxpy's warm_start)."""
PAPER_T10_NOW = 143508616.59322965
"""[bit] The same with a new solver object per solve (bcd/subproblems.py), with the versions of
``constraints.txt`` (cvxpy 1.9.3, Clarabel 0.11.1): 65.9436 + 77.5650 Mbit, inner iterations [5, 5],
repairs [1, 2]; 0.013 % below :data:`PAPER_T10`. cvxpy 1.9.4 gives 143527556.34 bit (+0.013 %), inner
iterations [4, 5]."""
PAPER_AGREEMENT = 1e-3
"""Relative agreement of the paper loop's result with :data:`PAPER_T10_NOW` that a solver release
must keep: the loop stops when F changes by less than epsilon = 1e-4 (relative) per outer iteration,
so a solver's rounding (Clarabel's tolerances are 1e-8) moves the stopping point by that order (cvxpy
1.9.3 -> 1.9.4: 1.3e-4); a change of the loop itself moves it by more (monotone acceptance: +9.1 %)."""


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
    summed = ("build_summed", "compile_summed", "solve_summed", "evaluate_summed")
    assert all(t[k] >= 0 for k in (*summed, "loop", "total"))
    assert t["total"] >= t["loop"]  # wall clock; the summed ones may exceed it with worker processes


@pytest.mark.parametrize("workers", [1, 2])
def test_subproblems_are_compiled_once_per_process_and_reused_across_sweep_points(workers):
    """The first solve of a key compiles (in this process, before workers fork from it); a second
    scenario that differs only in Parameter values (S, P_WPT, c_r) re-uses the compiled problems and
    gives bit for bit the result of a solve with freshly built ones."""
    from skycache.bcd import solver

    config = BCDConfig(workers=workers, max_outer=2, max_inner=3)
    sc = Scenario.preset("reference", T=5.0, S=10e6, Vmax=18.25 + 0.5 * workers)  # a key no other test builds
    first = run_bcd(sc, config)
    assert first.info["builds"]["trajectory"] == 1 and first.timings["compile_summed"] > 0
    assert first.info["subproblems"]["trajectory"]["compile_s"] > 0
    point = sc.replace(S=12e6, P_WPT=5e3, c_r=0.5)
    reused = run_bcd(point, config)
    assert sum(reused.info["builds"].values()) == 0 and reused.timings["compile_summed"] == 0.0
    solver._PROBLEMS.clear()
    fresh = run_bcd(point, config)
    assert fresh.info["builds"]["trajectory"] == 1
    np.testing.assert_array_equal(reused.solution.q, fresh.solution.q)
    np.testing.assert_array_equal(reused.history, fresh.history)
    assert reused.total_throughput == fresh.total_throughput


def test_the_builders_read_only_the_scenario_values_of_the_problem_key():
    """Every scenario value the builders write into the problems is part of the key
    (``BUILT_FROM``); ``step_max`` is ``Vmax dt``."""
    import inspect
    import re

    from skycache.bcd import subproblems

    source = inspect.getsource(subproblems)
    read = set(re.findall(r"\bsc\.([A-Za-z_][A-Za-z_0-9]*)", source))
    assert read <= {*subproblems.BUILT_FROM, "step_max"}, read - set(subproblems.BUILT_FROM)


def test_reference_T20_default_is_within_1_percent_of_the_best_known():
    """Default (monotone, four starts, the mid start best): 169.93 + 172.18 = 342.11 Mbit; best known 342.2 Mbit."""
    sc = Scenario.preset("reference")
    x0 = Solution.initial(sc)
    F0 = evaluate(sc, x0.q, x0.tau, x0.Pu, x0.Ps).throughput.sum()
    res = run_bcd(sc, BCDConfig(workers=1))
    ev = check_feasible_and_reported(res)
    assert ev.throughput.sum() > F0 * 3.3  # 102.5 Mbit (infeasible: 29c) -> 342 Mbit, feasible
    assert ev.throughput.sum() >= 0.99 * 342.2e6 and np.all(ev.throughput >= sc.S)
    assert res.info["uav_start"] == ["mid", "mid"] and res.status == "converged"


def test_3d_op_at_30_dB_is_within_1_percent_of_the_nlp_from_the_paced_bs_start():
    """3D+OP, T = 30 s, S = 20 Mbit, P_WPT = 30 dB, E0 = 0: no structured path can fly full speed, so all
    are paced; from ``bs`` BCD reaches 222.73 Mbit, within 1 % of the NLP's 223.58 (three starts on paths
    at a uniform 1/4 of Vmax, epsilon 1e-4, ended at 220.73, 1.27 % below)."""
    res = run_bcd(Scenario.preset("reference", T=30.0, S=20e6, P_WPT=1000.0), BCDConfig(), scheme="3d-op")
    ev = check_feasible_and_reported(res)
    assert ev.throughput.sum() >= 0.99 * 223.58e6
    assert res.info["uav_start"] == ["bs"]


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
    """A run's numbers depend on its own inputs only (a new solver object per solve, bcd/subproblems.py),
    so one process and two worker processes give the same result bit for bit, in any order."""
    sc = Scenario.preset("reference", T=5.0, S=10e6)
    one = BCDConfig(workers=1, max_outer=3, max_inner=4)
    a = run_bcd(sc, one)
    b = run_bcd(sc, dataclasses.replace(one, workers=2))
    assert b.info["workers"] == 2 and a.info["workers"] == 1
    np.testing.assert_array_equal(a.solution.q, b.solution.q)
    np.testing.assert_array_equal(a.solution.tau, b.solution.tau)
    assert a.total_throughput == b.total_throughput
    np.testing.assert_array_equal(a.history, b.history)


def test_starts_share_the_worker_pool():
    """2 UAVs x 4 starts = 8 runs on 2 worker processes; each worker builds its subproblems once."""
    res = run_bcd(
        Scenario.preset("reference", T=5.0, S=10e6),
        BCDConfig(workers=2, max_outer=3, max_inner=4, stall_starts=None),
    )
    assert res.info["workers"] == 2 and res.info["builds"].get("trajectory", 0) <= 1
    assert [[r["start"] for r in runs] for runs in res.info["starts"]] == [
        ["initial", "mid", "bs-sink", "bs"]
    ] * 2
    for m, runs in enumerate(res.info["starts"]):
        assert res.evaluation.throughput[m] / 1e6 == pytest.approx(max(r["F_mbit"] for r in runs), rel=1e-12)
    check_feasible_and_reported(res)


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
    sc = Scenario.preset("reference", T=5.0, S=10e6).replace(
        M=1, qI=[[0.0, 10.0, 10.0]], qF=[[20.0, 10.0, 10.0]]
    )
    res = run_bcd(sc, BCDConfig(workers=1, max_outer=3, max_inner=4, starts="initial"))
    assert res.status == "solver_failed"
    (failure,) = res.info["failures"]
    assert ("infeasible" if mode == "status" else "solver_error") in failure["status"]
    assert failure["subproblem"] == "trajectory" and failure["after_block"] == "dts_lp"
    assert np.all(np.diff(res.history) >= 0.0)
    check_feasible_and_reported(res)  # the incumbent after the first trajectory step


def test_initial_point_must_match_the_schemes_scenario():
    sc = Scenario.preset("reference", T=5.0, S=10e6)
    with pytest.raises(
        SolutionFileError, match="initial solution has M=2, N=20; the scenario needs M=2, N=10"
    ):
        run_bcd(sc, SHORT, initial=Solution.initial(Scenario.preset("reference", T=10.0)))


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
    deficit = -ev.margins["energy"][0]  # J missing for (29d) with E0 = 0 (hovering costs more)
    assert deficit > 0
    # E0 short of the need by 1e-6 J: inside the float32 tolerance band (1e-5), outside float64's (1e-9)
    tight = sc.replace(E0=deficit - 1e-6)
    warp_flags = (
        get_backend("warp").evaluate(tight, q[None], tau[None], Pu[None], Ps[None]).constraints["energy"]
    )
    assert warp_flags[0]
    _, admissible, _ = _State(tight, get_backend("warp"), True, (q, tau, Pu, Ps)).check(q, tau, Pu, Ps)
    assert not admissible


def test_uav_task_has_named_fields_and_pickles_for_the_process_pool():
    scheme = make_scheme(Scenario.preset("reference", T=5.0), "2d-2uav", H=10.0)
    x0 = Solution.initial(scheme.scenario)
    task = UAVTask(scheme, 1, x0.q[1], x0.tau[1], x0.Pu[1], x0.Ps[1], SHORT, "numpy", "cpu")
    back = pickle.loads(pickle.dumps(task))
    assert (back.scheme, back.m, back.config, back.backend, back.device) == (scheme, 1, SHORT, "numpy", "cpu")
    for name in ("q0", "tau0", "Pu0", "Ps0"):
        np.testing.assert_array_equal(getattr(back, name), getattr(task, name))
    assert back.altitude == 10.0 and back.problem_key() == task.problem_key()


# ---------------------------------------------------------------- acceptance, best point, iteration counts
def accepted_F(trace: list[dict], start: str) -> np.ndarray:
    return np.array([t["F"] for t in trace if t["start"] == start and t["accepted"]])


@pytest.fixture(scope="module")
def both_modes():
    sc = Scenario.preset("reference", T=10.0, S=20e6)
    return {
        mode: run_bcd(sc, BCDConfig(workers=1, acceptance=mode, starts="initial"))
        for mode in ("monotone", "paper")
    }


def test_monotone_accepted_iterates_never_lower_F(both_modes):
    res = both_modes["monotone"]
    for trace in res.info["trace"]:
        F = accepted_F(trace, "initial")
        assert len(F) > 5 and np.all(np.diff(F) >= 0.0)
    check_feasible_and_reported(res)


def test_paper_acceptance_takes_updates_that_lower_F(both_modes):
    """Theorem 1 lowers F once the UAV flies where Rd > Ru; paper acceptance takes that step, monotone does not."""
    drops = [np.diff(accepted_F(trace, "initial")).min() for trace in both_modes["paper"].info["trace"]]
    assert min(drops) < -1e6  # more than 1 Mbit lost by one accepted update
    assert both_modes["monotone"].total_throughput > both_modes["paper"].total_throughput


@pytest.mark.parametrize("mode", ["monotone", "paper"])
def test_returned_point_is_the_best_admissible_point_visited(both_modes, mode):
    res = both_modes[mode]
    for m, trace in enumerate(res.info["trace"]):
        best = max(t["F"] for t in trace if t["admissible"])
        assert res.evaluation.throughput[m] == pytest.approx(best, rel=1e-12)
        assert best == max(t["F"] for t in trace if t["feasible"])  # (29c) met: best admissible is feasible
    check_feasible_and_reported(res)


def test_paper_acceptance_reproduces_the_published_algorithm():
    """The paper's loop from the authors' start agrees with its recorded result to the solver's
    accuracy (:data:`PAPER_AGREEMENT`), converges within a few outer iterations and uses the LP repair
    of a Theorem 1 tau (paper acceptance) at least once per UAV."""
    config = BCDConfig(workers=1, acceptance="paper")
    res = run_bcd(Scenario.preset("reference", T=10.0, S=20e6), config)
    check_feasible_and_reported(res)
    assert res.total_throughput == pytest.approx(PAPER_T10_NOW, rel=PAPER_AGREEMENT)
    assert res.total_throughput == pytest.approx(PAPER_T10, rel=PAPER_AGREEMENT)
    np.testing.assert_allclose(
        res.evaluation.throughput, [65943602.39086312, 77565014.20236655], rtol=PAPER_AGREEMENT
    )
    assert res.status == "converged" and res.info["uav_start"] == ["initial", "initial"]
    outer, inner = res.info["outer_iterations"], res.info["inner_iterations"]
    # recorded: outer [2, 2], inner [5, 5] or [4, 5], repairs [1, 2]
    assert all(1 <= o <= 3 and o <= i <= o * config.max_inner for o, i in zip(outer, inner))
    assert min(res.info["dts_repairs"]) >= 1


@pytest.mark.parametrize("mode", ["monotone", "paper"])
def test_iteration_and_update_counts_match_the_trace(both_modes, mode):
    res = both_modes[mode]
    for m, trace in enumerate(res.info["trace"]):
        blocks = [t["block"] for t in trace[1:]]
        assert res.info["inner_iterations"][m] == blocks.count("trajectory")
        assert res.info["outer_iterations"][m] == blocks.count(
            "power"
        )  # no failure: every outer ends with it
        for block, counts in res.info["updates"][m].items():
            on_trace = [t["accepted"] for t in trace if t["block"] == block]
            assert counts == {"accepted": sum(on_trace), "rejected": len(on_trace) - sum(on_trace)}
        assert len(res.info["uav_history_mbit"][m]) == len(blocks)  # one entry per candidate


def test_monotone_dts_block_keeps_the_better_of_theorem1_and_the_lp(both_modes):
    for trace in both_modes["monotone"].info["trace"]:
        for k, t in enumerate(trace):
            if t["block"] == "dts_lp" and trace[k - 1]["block"] == "dts":
                cf = trace[k - 1]
                kept = t["F"] if t["accepted"] else (cf["F"] if cf["accepted"] else None)
                if kept is not None:
                    assert kept >= max(x["F"] for x in (cf, t) if x["admissible"])


# ---------------------------------------------------------------- multi-start
@pytest.fixture(scope="module")
def structured_run():
    return run_bcd(
        Scenario.preset("reference", T=10.0, S=20e6),
        BCDConfig(workers=1, starts="structured", stall_starts=None),
    )


def test_multi_start_keeps_the_best_start_per_uav(structured_run):
    res = structured_run
    check_feasible_and_reported(res)
    for m, runs in enumerate(res.info["starts"]):
        assert [r["start"] for r in runs] == ["initial", "mid", "bs-sink", "bs", "sink"]
        F = [r["F_mbit"] for r in runs if r["feasible"]]
        assert res.evaluation.throughput[m] / 1e6 == pytest.approx(max(F), rel=1e-12)
        chosen = next(r for r in runs if r["start"] == res.info["uav_start"][m])
        assert chosen["F_mbit"] == max(F)
    assert np.all(np.diff(res.history) >= 0.0)


def test_multi_start_is_at_least_every_single_start(structured_run, both_modes):
    """Exactly, against its own runs and against separate single-start runs: a run does not depend on
    what the process solved before it, so the bs start alone gives the bs run of the multi-start."""
    runs = structured_run.info["starts"]
    assert all(
        structured_run.evaluation.throughput[m] / 1e6 >= r["F_mbit"] for m in range(2) for r in runs[m]
    )
    single = both_modes["monotone"]
    assert np.all(structured_run.evaluation.throughput >= single.evaluation.throughput)
    one = run_bcd(
        single.scenario,
        BCDConfig(workers=1, starts="initial"),
        initial=_structured_solution(single.scenario, "bs"),
    )
    assert np.all(structured_run.evaluation.throughput >= one.evaluation.throughput)
    bs = [next(r["F_mbit"] for r in runs[m] if r["start"] == "bs") for m in range(2)]
    np.testing.assert_array_equal(one.evaluation.throughput / 1e6, bs)


def test_starts_stop_when_they_stop_paying(structured_run):
    """With the stall rule each UAV's starts run in RUN_ORDER and stop after stall_starts runs in a
    row without a gain; each kept run equals the same start's run without the rule (a run depends on
    its own inputs only), the result is the best kept run, sequential and parallel agree bit for bit."""
    from skycache.bcd.config import RUN_ORDER

    sc = structured_run.scenario
    config = BCDConfig(workers=1, starts="structured", stall_starts=1)
    res = run_bcd(sc, config)
    every = {(m, r["start"]): r for m, runs in enumerate(structured_run.info["starts"]) for r in runs}
    for m, runs in enumerate(res.info["starts"]):
        names = [r["start"] for r in runs]
        assert names == list(RUN_ORDER[: len(names)])
        F = [r["F_mbit"] for r in runs]
        assert all(b > a for a, b in itertools.pairwise(F[:-1]))  # every run but the last paid
        if len(runs) < len(RUN_ORDER):
            assert F[-1] <= max(F[:-1]) * (1 + 1e-6)  # the last did not: the UAV stopped
        assert all(r["F_mbit"] == every[(m, r["start"])]["F_mbit"] for r in runs)
        assert res.evaluation.throughput[m] / 1e6 == pytest.approx(max(F), rel=1e-12)
    skipped = {(s["uav"], s["start"]) for s in res.info["starts_skipped"]}
    assert skipped == {(m, n) for m in range(2) for n in RUN_ORDER} - {
        (m, r["start"]) for m, runs in enumerate(res.info["starts"]) for r in runs
    }
    parallel = run_bcd(sc, dataclasses.replace(config, workers=2))
    np.testing.assert_array_equal(parallel.solution.q, res.solution.q)
    assert parallel.info["starts"] == res.info["starts"]


def test_runs_past_the_stop_are_terminated_not_waited_for(monkeypatch):
    """One UAV, two workers, stall_starts = 1: while `mid` and `bs-sink` decide the rule, the idle
    worker takes `bs` ahead of it, which does not count (`bs-sink` does not pay). Here `bs` blocks
    until it is ended, so the solve returns only because the workers are terminated once nothing in
    flight can count; the result equals one process's bit for bit."""
    import multiprocessing as mp

    import skycache.bcd.solver as bcd_solver

    sc = Scenario.preset("reference", T=5.0, S=10e6, M=1)
    config = BCDConfig(workers=1, starts="structured", stall_starts=1, max_outer=2, max_inner=2)
    one = run_bcd(sc, config)
    moot = {(s["uav"], s["start"]) for s in one.info["starts_skipped"]}
    assert (0, "bs") in moot and len(one.info["starts"][0]) == 2
    never = mp.get_context("fork").Event()
    real, calls = bcd_solver._solve_uav, []

    def blocking(task, *args):  # runs in the forked workers
        if (task.m, task.start) in moot:
            never.wait(60.0)
        return real(task, *args)

    def terminate(pool):
        calls.append(len(pool._processes))
        real_terminate(pool)

    real_terminate = bcd_solver.terminate_workers
    monkeypatch.setattr(bcd_solver, "_solve_uav", blocking)
    monkeypatch.setattr(bcd_solver, "terminate_workers", terminate)
    two = run_bcd(sc, dataclasses.replace(config, workers=2))
    assert calls == [2]
    np.testing.assert_array_equal(two.solution.q, one.solution.q)
    np.testing.assert_array_equal(two.history, one.history)
    assert two.total_throughput == one.total_throughput
    assert two.info["starts"] == one.info["starts"]
    assert two.info["starts_skipped"] == one.info["starts_skipped"]


def test_user_starts_run_first_and_always_under_the_stall_rule():
    """A user start (a warm start, another solver's point) runs before the structured starts and
    the stall rule never skips it: with stall_starts = 1 and three equal user starts all three run
    (the second did not pay), then the rule stops before the structured ones."""
    sc = Scenario.preset("reference", T=5.0, S=10e6)
    config = BCDConfig(workers=1, max_outer=2, max_inner=2, stall_starts=1)
    init = Solution.initial(sc)
    res = run_bcd(sc, config, starts=[init, init, init])
    for runs in res.info["starts"]:
        assert [r["start"] for r in runs] == ["user-0", "user-1", "user-2"]
        assert runs[0]["F_mbit"] == runs[1]["F_mbit"] == runs[2]["F_mbit"]
    assert BCDConfig().run_order(["initial", "mid", "user-0", "bs"]) == ["user-0", "mid", "bs", "initial"]
    assert BCDConfig(stall_starts=None).run_order(["initial", "mid", "user-0"]) == [
        "initial",
        "mid",
        "user-0",
    ]


def test_counted_is_the_stall_rule():
    from skycache.bcd.solver import counted
    from skycache.bcd.uav import UAVOutcome

    def run(F, feasible=True):
        z = np.zeros(1)
        return UAVOutcome(0, "x", z, z, z, z, F, feasible, "converged")

    a, b, c = run(1.0), run(2.0), run(1.5)
    assert counted([a, b, c, None], 1) == 3  # c did not pay: stop after it
    assert counted([a, c, None], 2) is None  # undecided until the third run is in
    assert counted([a, run(0.5), run(0.9), b], 2) == 3
    assert counted([run(5.0, False), a, c], 1) == 3  # feasible over infeasible pays
    assert counted([a, None, c], None) is None and counted([a, b, c], None) == 3
    low = [a, run(0.5), run(0.5), b]
    assert counted(low, 1) == 2 and counted(low, 1, always=3) == 3  # the first three (user starts) always run


def _structured_solution(sc: Scenario, name: str) -> Solution:
    from skycache.bcd.starts import structured_path

    scheme = make_scheme(sc, "com")
    pts = [structured_path(scheme, sc.uav(m), name) for m in range(sc.M)]
    return Solution(
        q=np.stack([p[0] for p in pts]),
        tau=np.stack([p[1] for p in pts]),
        Pu=np.stack([p[2] for p in pts]),
        Ps=np.stack([p[3] for p in pts]),
    )


def test_a_user_start_is_used_and_a_bad_one_discarded(structured_run):
    sc = Scenario.preset("reference", T=10.0, S=20e6)
    good = structured_run.solution
    bad_q = Solution.initial(sc).q.copy()
    bad_q[:, 1] = [20.0, 0.0, 3.0]  # 23.4 m / 21.2 m in slot 1 > Vmax dt = 10 m
    bad = Solution(q=bad_q, tau=good.tau, Pu=good.Pu, Ps=good.Ps)
    res = run_bcd(sc, BCDConfig(workers=1, starts="initial"), starts=[bad, good])
    assert [d["start"] for d in res.info["starts_discarded"]] == ["user-0", "user-0"]
    assert [[r["start"] for r in runs] for runs in res.info["starts"]] == [
        ["user-1", "initial"]
    ] * 2  # user first
    # from the multi-start optimum BCD cannot lose anything (monotone), so the user start wins where it is better
    assert np.all(res.evaluation.throughput >= structured_run.evaluation.throughput)
    for m, start in enumerate(structured_run.info["uav_start"]):
        assert res.info["uav_start"][m] == ("initial" if start == "initial" else "user-1")


def test_29c_enters_the_subproblems_only_from_an_admissible_point_under_monotone_acceptance():
    """Hovering above the sink with tau = 1 gives F = 20 x 0.5 s x Rd >> S = 1 Mbit but harvests nothing: (29d) fails."""
    from skycache.bcd.uav import _State

    sc = Scenario.preset("reference", T=10.0, S=1e6, M=1, qI=[[15.0, 0.0, 3.0]], qF=[[15.0, 0.0, 3.0]])
    N = sc.N
    point = (np.tile([15.0, 0.0, 3.0], (N + 1, 1)), np.ones(N), np.full(N, 5e-3), np.full(N, 0.0398))
    monotone, paper = (_State(sc, get_backend("numpy"), flag, point) for flag in (True, False))
    assert monotone.F > 10 * sc.S and not monotone.cur_ok
    assert monotone.S_req() == 0.0 and paper.S_req() == sc.S
