"""The certificate and the polish of the registry's ``solve`` (skycache/solvers.py), and the harness's cases.

Every solver's result carries the relaxation bound of its scheme (``kernels/bound.py``): at least
the throughput of every feasible UAV, so the gap (throughput / bound) lies in (0, 1]. The NLP
polish never returns less than the solver's own result and is feasible by the float64 reference.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

from skycache import Scenario
from skycache.bench.harness import solve_case as bench_solvers
from skycache.bench.harness.experiments import Case
from skycache.bench.harness.store import Row
from skycache.bench.harness.tasks import result_values
from skycache.bench.report.cells import aggregate, case_bound
from skycache.drl import config as drl_config
from skycache.kernels.bound import scheme_bound
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.schemes import make_scheme
from skycache.solution import Solution
from skycache.solvers import attach_bound, get_solver, polish_result, solve

HAVE_DRL = all(importlib.util.find_spec(m) is not None for m in drl_config.REQUIRED_MODULES)
SMALL = Scenario.preset("reference", T=5.0, S=10e6)
TINY = {
    "bcd": {"max_outer": 2, "max_inner": 3, "workers": 1},
    "ga": {"population": 20, "max_generations": 30, "seed": 1},
    "nlp": {"kinds": ["two-phase"], "two_phase": 1},
    "best": {"seeds": ["ga"], "ga_generations": 20, "nlp_kinds": ["two-phase"], "two_phase": 1},
    "drl": {"episodes": 2, "net_arch": [8, 8], "learning_starts": 5},
}
SOLVED = ["bcd", "ga", "nlp", "best"] + (["drl"] if HAVE_DRL else [])


def tiny(name: str):
    return get_solver(name).make_config(TINY[name])


@pytest.fixture(scope="module")
def results():
    """Each solver once on Com and on 2D+2UAV (H = 10 m: fixed altitude and powers), T = 5 s."""
    out = {}
    for scheme_name in ("com", "2d-2uav"):
        scheme = make_scheme(SMALL, scheme_name, 10.0)
        for name in SOLVED:
            out[name, scheme_name] = (scheme, solve(name, scheme, tiny(name)))
    return out


@pytest.mark.parametrize("scheme_name", ["com", "2d-2uav"])
@pytest.mark.parametrize("name", SOLVED)
def test_every_solver_result_carries_a_bound_above_its_throughput(results, name, scheme_name):
    scheme, result = results[name, scheme_name]
    expected = scheme_bound(scheme)
    np.testing.assert_allclose(result.uav_bounds, expected, rtol=1e-12)
    assert result.bound == pytest.approx(expected.sum(), rel=1e-12)
    feasible = result.evaluation.feasible
    assert np.all(result.uav_bounds[feasible] >= result.throughput[feasible])
    if feasible.all():
        assert 0.0 < result.gap <= 1.0
    summary = result.summary()
    assert summary["bound_mbit"] == pytest.approx(result.bound / 1e6)
    assert summary["uav_bound_mbit"] == pytest.approx((expected / 1e6).tolist())
    assert summary["gap"] == pytest.approx(summary["total_throughput_mbit"] / summary["bound_mbit"])
    certificate = result.info["certificate"]
    assert certificate["reach"] is False and certificate["seconds"] >= 0.0
    assert sum(certificate["bound_mbit"]) == pytest.approx(summary["bound_mbit"])


def test_fixing_altitude_and_powers_lowers_the_bound(results):
    # 2D+2UAV fixes the powers and the plane; the bound cannot be below what the NLP reaches there
    # and the Com bound (free altitude and powers) is at least the 2D one.
    _, flat = results["nlp", "2d-2uav"]
    _, free = results["nlp", "com"]
    assert free.bound >= flat.bound > flat.total_throughput


def test_certify_off_leaves_no_bound_and_reach_tightens_it():
    scheme = make_scheme(SMALL, "3d-op")
    bare = solve("nlp", scheme, tiny("nlp"), certify=False)
    assert bare.bound is None and bare.uav_bounds is None and bare.gap is None
    summary = bare.summary()
    assert (summary["bound_mbit"], summary["uav_bound_mbit"], summary["gap"]) == (None, None, None)
    assert "certificate" not in bare.info
    fast, tight = attach_bound(bare, scheme), attach_bound(bare, scheme, reach=True)
    assert fast.solution is bare.solution and fast.bound == pytest.approx(
        scheme_bound(scheme).sum(), rel=1e-12
    )
    assert bare.total_throughput <= tight.bound <= fast.bound  # the default DP bound ignores reach
    assert tight.info["certificate"]["reach"] is True
    box, box_reach = scheme_bound(scheme, method="box"), scheme_bound(scheme, reach=True, method="box")
    assert bare.total_throughput <= box_reach.sum() < box.sum()
    assert fast.bound <= box.sum()  # the DP bound is never looser than the box relaxation


# ---------------------------------------------------------------------- polish
@pytest.fixture(scope="module")
def polished():
    scheme = make_scheme(SMALL, "com")
    return scheme, solve("ga", scheme, tiny("ga")), solve("ga", scheme, tiny("ga"), polish=True)


def test_polish_raises_a_short_ga_run_and_reports_both(polished):
    _, raw, result = polished
    assert result.algorithm == "ga" and result.seed == raw.seed and result.iterations == raw.iterations
    assert result.evaluation.feasible.all()
    assert result.total_throughput > raw.total_throughput  # 30 generations are far from a local optimum
    record, step = result.info["raw"], result.info["polish"]
    assert record["total_throughput_mbit"] == pytest.approx(raw.total_throughput / 1e6, rel=1e-12)
    assert record["throughput_mbit"] == pytest.approx((raw.throughput / 1e6).tolist(), rel=1e-12)
    assert record["feasible"] is True and step["accepted"] is True
    assert step["gain_mbit"] == pytest.approx(
        (result.total_throughput - raw.total_throughput) / 1e6, rel=1e-9
    )
    assert result.history[-1] == pytest.approx(result.total_throughput)
    np.testing.assert_array_equal(result.history[:-1], raw.history)
    assert result.timings["total"] == pytest.approx(record["time_s"] + step["seconds"])
    np.testing.assert_allclose(evaluate_solution(SMALL, result.solution).throughput, result.throughput)
    assert result.summary()["info"]["raw"] == record  # summary() reports both
    assert result.gap <= 1.0 and result.bound == raw.bound


def test_polish_never_lowers_a_result(polished):
    scheme, _, result = polished
    again = polish_result(result, scheme)  # already a local optimum of the NLP
    assert again.total_throughput >= result.total_throughput
    if not again.info["polish"]["accepted"]:
        assert again.info["polish"]["gain_mbit"] == 0.0
        np.testing.assert_array_equal(again.solution.q, result.solution.q)
        np.testing.assert_array_equal(again.solution.tau, result.solution.tau)
        assert len(again.history) == len(result.history)


def test_polish_replaces_an_infeasible_result_by_a_feasible_one(polished):
    scheme, raw, _ = polished
    sol = raw.solution
    broken = Solution(
        q=sol.q,
        tau=np.ones_like(sol.tau),
        Pu=np.full_like(sol.Pu, SMALL.Pu_max),
        Ps=np.full_like(sol.Ps, SMALL.Ps_max),
    )
    evaluation = evaluate_solution(SMALL, broken)
    assert not evaluation.feasible.all()  # tau = 1 at full power breaks (29b)/(29d)
    result = polish_result(dataclasses.replace(raw, solution=broken, evaluation=evaluation), scheme)
    assert result.info["polish"]["accepted"] is True and result.info["raw"]["feasible"] is False
    assert result.evaluation.feasible.all()


@pytest.mark.parametrize("name", ["nlp", "best"])
def test_polish_leaves_solvers_that_end_in_the_nlp_alone(name):
    scheme = make_scheme(SMALL, "3d-op")
    plain, asked = solve(name, scheme, tiny(name)), solve(name, scheme, tiny(name), polish=True)
    assert "raw" not in asked.info and asked.timings.keys() == plain.timings.keys()
    assert asked.total_throughput == pytest.approx(plain.total_throughput, rel=1e-12)


# ---------------------------------------------------------------------- harness
def test_a_harness_case_is_stored_with_its_bound():
    case = Case(
        experiment="test",
        mode="quick",
        panel="p",
        x_name="T",
        x=5.0,
        algorithm="nlp",
        variant="default",
        scheme="com",
        H=5.0,
        preset="reference",
        overrides={"T": 5.0, "S": 10e6},
        config=TINY["nlp"],
        backend="numpy",
        device="cpu",
        seed=0,
    )
    result = bench_solvers.solve_case(case)
    values = result_values(result)
    row = Row.from_columns(1, {**values, "params": {"x": 5.0}})
    assert case_bound(row) == pytest.approx(result.bound / 1e6, rel=1e-12)
    agg = aggregate([row])
    assert agg.bound_mbit == pytest.approx(result.bound / 1e6, rel=1e-12)
    assert agg.gap == pytest.approx(result.gap, rel=1e-12)


# ---------------------------------------------------------------------- the report's certified shortfall
def test_the_quality_section_gives_each_points_best_its_certified_shortfall():
    """The point's bound is the smallest stored with any of its cases (an infeasible one's too);
    the best-known value's certified shortfall is 100 (1 - best / bound); points without a stored
    bound are counted, not certified."""
    from skycache.bench.report.quality import (
        certified_shortfall,
        check_quality,
        quality_json,
        quality_section,
    )
    from tests.test_bench_quality import run

    rows = [run("nlp", 100.0), run("ga", 99.0), run("bcd", 120.0, feasible=0)]
    rows += [run("nlp", 200.0, T=6.0), run("ga", 199.0, T=6.0)]
    rows[0].info = {"certificate": {"bound_mbit": [51.0, 51.0]}}
    rows[2].info = {"certificate": {"bound_mbit": [50.5, 50.5]}}  # tighter: 101
    q = check_quality("algorithms", rows)
    assert [certified_shortfall(p) for p in q.points] == [pytest.approx(100 * (1 - 100 / 101)), None]
    data = quality_json(rows)["algorithms"]
    point = next(p for p in data["points"] if p["best_mbit"] == 100.0)
    assert point["bound_mbit"] == 101.0 and point["certified_shortfall_pct"] == pytest.approx(
        0.990099, rel=1e-5
    )
    assert data["certified"] == {
        "points_with_bound": 1,
        "points": 2,
        "certified_shortfall_median_pct": pytest.approx(0.990099, rel=1e-5),
        "certified_shortfall_worst_pct": pytest.approx(0.990099, rel=1e-5),
    }
    text = quality_section(rows)
    assert "the best-known values are within 0.99 % of optimal at the median, 0.99 % at worst" in text
    assert "| 101.00 | within 0.99 % of optimal |" in text
