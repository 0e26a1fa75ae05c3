"""Consistency checks from hand-made stored rows: where the feasible set grows, the best must not drop.

Monotone sweeps pass, a dip is found once with its numbers, the best is over every solver, scheme
containments are checked per UAV, quick and full cases never meet, T and a smaller S are no
relaxations; every relaxation is checked against the numpy float64 reference itself.
"""

import itertools
import json

import pytest

from skycache.bench.harness.store import ResultStore, Row
from skycache.bench.report.consistency import (
    PER_SOLVER,
    PER_UAV,
    RELAXATIONS,
    TOTAL,
    Point,
    carried,
    check_consistency,
    contains,
    points,
)
from skycache.bench.report.document import write_report
from skycache.errors import ScenarioError
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.solution import Solution
from skycache.units import db_to_linear

_ids = itertools.count(1)
BASE = {"T": 5.0, "S": 1e6}
"""A short horizon and a small demand: the authors' initial point is feasible from 35 dB on."""


def case(
    P_WPT_dB=40.0,
    thr=None,
    per_uav=None,
    algorithm="bcd",
    scheme="com",
    mode="full",
    seed=0,
    feasible=1,
    status="ok",
    H=5.0,
    config=None,
    panel="fig_algorithms_vs_PWPT",
    solution=None,
    **overrides,
):
    """A stored row as the harness writes it: the scheme's scenario, total and per-UAV throughput [Mbit]."""
    config = config or {}
    overrides = {**BASE, "P_WPT": db_to_linear(P_WPT_dB), **overrides}
    scenario = make_scheme(Scenario.preset("reference", **overrides), scheme, H).scenario
    if per_uav is None and thr is not None:
        per_uav = [thr / scenario.M] * scenario.M
    ok = status == "ok"
    return Row.from_columns(next(_ids), {
            "experiment": "figures", "case_key": f"k{next(_ids)}", "solve_key": "s", "mode": mode,
            "label": f"{panel} {algorithm} {scheme} {P_WPT_dB:g} dB seed {seed}", "algorithm": algorithm,
            "variant": "default", "scheme": scheme, "backend": "numpy", "device": "cpu", "device_name": "cpu",
            "seed": seed, "status": status, "error": None if ok else "RuntimeError: boom",
            "params": {"panel": panel, "x_name": "P_WPT_dB", "x": P_WPT_dB, "variant": "default",
                       "scheme": scheme, "H": H, "preset": "reference", "overrides": overrides,
                       "config": config},
            "throughput_mbit": sum(per_uav) if ok else None,
            "throughput_per_uav_mbit": per_uav if ok else None,
            "feasible": feasible if ok else None, "iterations": 3, "evaluations": 3, "time_total_s": 1.0,
            "timings": {"total": 1.0}, "history_mbit": [], "info": {}, "scenario": scenario.to_dict(),
            "config": config, "versions": {"python": "3"}, "machine": {"cpu": "x", "cores": 2},
            "started_at": "2026-01-01T00:00:00+00:00", "finished_at": "2026-01-01T00:00:01+00:00",
            "source": None, "reused_from": None, "solution": solution,
        },
    )  # fmt: skip


def sweep(values, **kw):
    """BCD rows along P_WPT: ``{dB: total throughput}``."""
    return [case(x, thr, **kw) for x, thr in values.items()]


# ---------------------------------------------------------------------- sweeps
def test_a_monotone_sweep_gives_no_violation():
    c = check_consistency("figures", sweep({30.0: 10.0, 35.0: 11.0, 40.0: 12.0}))
    assert c.violations == [] and c.per_solver == []
    assert dict(c.checks) == {"total: P_WPT": 3}  # 30 in 35, 30 in 40, 35 in 40


def test_a_dip_gives_exactly_one_violation_with_its_numbers():
    c = check_consistency("figures", sweep({30.0: 10.0, 32.0: 12.0, 34.0: 11.0, 36.0: 13.0}))
    (v,) = c.violations
    assert (v.level, v.experiment) == (TOTAL, "figures")
    assert [(ch.name, ch.text()) for ch in v.changes] == [("P_WPT", "P_WPT 32 dB → 34 dB")]
    assert (v.smaller.best, v.larger.best) == (12.0, 11.0)
    assert v.drop_pct == pytest.approx(-100.0 / 12.0)  # (11 - 12) / 12
    data = v.to_json()
    assert data["smaller"]["best_mbit"] == 12.0 and data["larger"]["best_mbit"] == 11.0
    assert [s["solver"] for s in data["larger"]["solvers"]] == ["bcd"]
    assert data["changes"] == [
        {"parameter": "P_WPT", "smaller": db_to_linear(32.0), "larger": db_to_linear(34.0)}
    ]
    assert v.witness is None  # no solution stored
    assert len(c.per_solver) == 1 and c.per_solver[0].solver == "bcd"


def test_a_drop_within_the_tolerance_is_no_violation():
    c = check_consistency("figures", sweep({30.0: 12.0, 32.0: 12.0 * (1 - 1e-7)}))
    assert c.violations == []


def test_the_best_is_taken_over_every_solver_and_seed():
    rows = sweep({30.0: 10.0, 32.0: 12.0, 34.0: 11.0})
    rows += [case(34.0, 9.0, algorithm="ga", seed=0), case(34.0, 12.5, algorithm="ga", seed=1)]
    c = check_consistency("figures", rows)
    assert c.violations == []  # GA seed 1 found 12.5 >= 12 at 34 dB
    (dip,) = c.per_solver  # BCD's own curve still dips
    assert (dip.level, dip.solver, dip.smaller.best, dip.larger.best) == (PER_SOLVER, "bcd", 12.0, 11.0)


def test_infeasible_cases_do_not_count_and_a_contained_feasible_point_flags_their_point():
    rows = [case(35.0, 12.0), case(40.0, 20.0, feasible=0)]
    (v,) = check_consistency("figures", rows).violations
    assert (v.smaller.best, v.larger.best) == (12.0, None)  # the 35 dB solution is feasible at 40 dB
    assert check_consistency("figures", [case(35.0, 12.0), case(40.0, status="failed")]).violations == []


# ---------------------------------------------------------------------- what is compared
def test_quick_and_full_rows_are_never_compared():
    full, quick = case(30.0, 12.0), case(40.0, 10.0, mode="quick")
    c = check_consistency("figures", [full, quick])
    assert c.violations == [] and not c.checks
    assert len(check_consistency("figures", [full, case(40.0, 10.0)]).violations) == 1


def test_other_backends_are_a_settings_group_of_their_own():
    rows = [case(30.0, 12.0), case(40.0, 10.0)]
    rows[1].backend = "warp"
    assert not check_consistency("figures", rows).checks


def test_T_is_never_compared():
    c = check_consistency("figures", [case(40.0, 12.0, T=5.0), case(40.0, 10.0, T=6.0)])
    assert c.violations == [] and not c.checks


def test_a_larger_S_is_checked_and_a_smaller_one_is_not():
    # S is not a feasible-set relaxation, but B's optimum grows with it (per UAV, (29b) vs (29c))
    (v,) = check_consistency("figures", [case(40.0, 12.0, S=1e6), case(40.0, 10.0, S=2e6)]).violations
    assert [ch.text() for ch in v.changes] == ["S 1 Mbit → 2 Mbit"]
    assert check_consistency("figures", [case(40.0, 10.0, S=1e6), case(40.0, 12.0, S=2e6)]).violations == []


def test_a_larger_S_flags_a_point_without_feasible_case_only_when_the_smaller_solution_meets_it():
    small = case(40.0, per_uav=[2.5, 3.0], S=1e6)
    met = check_consistency("figures", [small, case(40.0, 9.0, S=2e6, feasible=0)]).violations
    assert len(met) == 1 and met[0].larger.best is None  # 2.5 and 3 Mbit >= S = 2 Mbit per UAV
    unmet = check_consistency("figures", [small, case(40.0, 9.0, S=2.8e6, feasible=0)]).violations
    assert unmet == []  # UAV 1's 2.5 Mbit misses S = 2.8 Mbit: nothing says the larger point is feasible


def test_c_r_is_compared_only_where_the_cache_gain_is_the_same():
    assert (
        len(check_consistency("figures", [case(40.0, 12.0, c_r=0.3), case(40.0, 10.0, c_r=0.5)]).violations)
        == 1
    )
    # ceil(0) = 0 changes the cache gain (22): another objective
    assert not check_consistency("figures", [case(40.0, 12.0, c_r=0.0), case(40.0, 10.0, c_r=0.5)]).checks


def test_more_UAVs_with_the_first_ones_unchanged_are_checked():
    (v,) = check_consistency("uav-table", [case(40.0, 12.0, M=2), case(40.0, 11.0, M=3)]).violations
    assert [ch.text() for ch in v.changes] == ["M 2 → 3"]
    assert not carried(v.smaller, v.larger, v.changes)  # the third UAV needs a solution of its own


# ---------------------------------------------------------------------- schemes
def test_com_must_match_2d_2uav_on_the_UAV_whose_end_points_lie_at_H():
    # H = 5 m: 2D+2UAV moves UAV 1 from z = 10 m to 5 m (not contained), UAV 2 stays (contained)
    rows = [case(40.0, per_uav=[100.0, 90.0]), case(40.0, per_uav=[96.0, 96.0], scheme="2d-2uav")]
    c = check_consistency("figures", rows)
    (v,) = c.violations
    assert v.level == PER_UAV
    assert (v.smaller.best, v.larger.best) == (96.0, 90.0)
    assert v.smaller.where().startswith("UAV 1, 2 of 2D+2UAV") and v.larger.where().startswith("UAV 2 of Com")
    assert [ch.name for ch in v.changes] == ["altitude", "Pu", "Ps"]
    assert not any(k.startswith(TOTAL) for k in c.checks)  # the totals (190 vs 192) are not comparable
    ok = [case(40.0, per_uav=[100.0, 96.0]), case(40.0, per_uav=[96.0, 96.0], scheme="2d-2uav")]
    assert check_consistency("figures", ok).violations == []


def test_com_contains_2d_2uav_in_total_when_every_end_point_lies_at_H():
    ends = {"qI": [[0.0, 10.0, 5.0], [0.0, 8.0, 5.0]], "qF": [[20.0, 10.0, 5.0], [20.0, 8.0, 5.0]]}
    rows = [
        case(40.0, per_uav=[90.0, 90.0], **ends),
        case(40.0, per_uav=[95.0, 95.0], scheme="2d-2uav", **ends),
    ]
    c = check_consistency("figures", rows)
    assert c.checks["total: altitude + Pu + Ps"] == 1
    assert sorted(v.level for v in c.violations) == [PER_UAV, PER_UAV, TOTAL]  # total, UAV 1, UAV 2


def test_3d_op_contains_com_UAV_1_where_c_r_is_at_most_0_9():
    rows = [case(40.0, per_uav=[100.0, 90.0]), case(40.0, per_uav=[99.0], scheme="3d-op")]
    (v,) = check_consistency("figures", rows).violations
    assert (v.level, v.smaller.best, v.larger.best) == (PER_UAV, 100.0, 99.0)
    assert [ch.text() for ch in v.changes] == ["c_r 0.45 → 0.9"]
    assert v.larger.where().startswith("UAV 1 of 3D+OP")
    fine = [case(40.0, per_uav=[100.0, 90.0]), case(40.0, per_uav=[101.0], scheme="3d-op")]
    assert check_consistency("figures", fine).violations == []


# ---------------------------------------------------------------------- against the model itself
CONSTRAINT_OF = {"c_r": "29b", "Vmax": "speed"}
"""The margin a relaxation widens (the others: (29d), ``energy``)."""
ON_BOUND = ("Pu_max", "Ps_max", "P_max", "box_lo", "box_hi")
"""Bounds the authors' initial point sits on (or near): moving them the other way breaks it."""


def _move(sc, name, relax):
    """``sc`` with ``name`` moved in its relaxing direction (``relax``) or the other way."""
    up = RELAXATIONS[name].larger == relax
    value = getattr(sc, name)
    if name in ("box_lo", "box_hi"):
        return sc.replace(**{name: [v + (1.0 if up else -1.0) for v in value]})
    factor = 2.0 if name in ON_BOUND else 1.1
    return sc.replace(**{name: value * factor if up else value / factor})


@pytest.mark.parametrize("name", [n for n, r in RELAXATIONS.items() if r.carries])
def test_every_relaxation_enlarges_the_feasible_set_in_its_direction_only(name):
    sc = Scenario.preset("reference", **BASE, P_WPT=db_to_linear(35.0), E0=1e-3)
    sol = Solution.initial(sc)
    before = evaluate_solution(sc, sol)
    assert before.feasible.all()
    after = evaluate_solution(_move(sc, name, relax=True), sol)
    assert after.feasible.all()
    assert after.throughput == pytest.approx(before.throughput, rel=1e-12)  # the objective is unchanged
    if name in ON_BOUND:
        try:
            tighter = evaluate_solution(_move(sc, name, relax=False), sol).feasible.all()
        except ScenarioError:  # the start and end points leave the box
            tighter = False
        assert not tighter
    else:
        c = CONSTRAINT_OF.get(name, "energy")
        tighter = evaluate_solution(_move(sc, name, relax=False), sol)
        assert (after.margins[c] > before.margins[c]).all() and (tighter.margins[c] < before.margins[c]).all()
    fixed = dict.fromkeys(("altitude", "Pu", "Ps"))
    a, b = (Point(("full", "numpy/cpu"), s.to_dict(), fixed) for s in (sc, _move(sc, name, relax=True)))
    assert [c.name for c in contains(a, b)] == [name] and contains(b, a) is None


def test_the_smaller_points_solution_is_evaluated_at_the_larger_point():
    sc = Scenario.preset("reference", **BASE, P_WPT=db_to_linear(35.0))
    sol = Solution.initial(sc)
    ev = evaluate_solution(sc, sol)
    at35 = case(35.0, per_uav=(ev.throughput / 1e6).tolist(), solution=sol)
    (v,) = check_consistency("figures", [at35, case(40.0, 20.0)]).violations
    feasible, mbit = v.witness
    assert feasible and mbit == pytest.approx(ev.throughput.sum() / 1e6, rel=1e-12)  # 25.79 Mbit > 20
    assert v.to_json()["smaller_solution_at_larger"] == {"feasible": True, "throughput_mbit": mbit}


def test_a_larger_S_carries_a_solution_only_while_every_UAV_meets_it():
    sc = Scenario.preset("reference", **BASE, P_WPT=db_to_linear(40.0))
    sol = Solution.initial(sc)
    per_uav = evaluate_solution(sc, sol).throughput / 1e6  # 12.37 and 13.42 Mbit
    (a,) = points([case(40.0, per_uav=per_uav.tolist(), solution=sol)], per_uav=False)
    for S, meets in ((12e6, True), (13e6, False)):
        (b,) = points([case(40.0, 1.0, S=S)], per_uav=False)
        assert carried(a, b, contains(a, b)) is meets
        assert bool(evaluate_solution(sc.replace(S=S), sol).feasible.all()) is meets


# ---------------------------------------------------------------------- the report
def _store(path, rows):
    store = ResultStore(path)
    for r in rows:
        values = {k: v for k, v in r.columns().items() if k != "solution"}
        store.record(values, r.solution)
    store.close()
    return path


def test_the_report_lists_each_violation_and_results_json_holds_it(tmp_path):
    results = _store(tmp_path / "r.sqlite", sweep({30.0: 10.0, 32.0: 12.0, 34.0: 11.0}))
    write_report(results, tmp_path / "rep")
    md = (tmp_path / "rep" / "REPORT.md").read_text()
    section = md.split("## Consistency checks")[1]
    assert "- `figures` (full mode): 3 pairs of points compared; violations: 1; per-solver dips" in section
    assert "  - total: P_WPT: 3" in section
    assert "| figures | total | full, numpy/cpu | P_WPT 32 dB → 34 dB |" in section
    assert "| 12.00 (bcd seed 0) |" in section and "| 11.00 (bcd seed 0) | -8.3 % |" in section
    assert "Per-solver monotonicity (informational" in section
    data = json.loads((tmp_path / "rep" / "results.json").read_text())["consistency"]["figures"]
    (v,) = data["violations"]
    assert (v["smaller"]["best_mbit"], v["larger"]["best_mbit"]) == (12.0, 11.0)
    assert data["pairs_compared"] == {"total: P_WPT": 3} and data["rel_tol"] == 1e-6


def test_the_report_says_which_checks_ran_when_none_failed(tmp_path):
    results = _store(tmp_path / "r.sqlite", sweep({30.0: 10.0, 32.0: 12.0}))
    write_report(results, tmp_path / "rep")
    section = (tmp_path / "rep" / "REPORT.md").read_text().split("## Consistency checks")[1]
    assert "1 pairs of points compared; violations: 0;" in section and "No check failed" in section
    assert "Consistency violations" not in section
