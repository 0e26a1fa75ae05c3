"""Quality against the best-known point, from hand-made stored rows with hand-set throughputs.

A default GA 2 % below the NLP's best is flagged with that shortfall, 0.5 % is not; the GA is
judged by its seed mean with the best and worst seed beside it; a ``+warm`` re-solve lifts its
run; infeasible cases never set the best; other backends never meet; paper-mode runs are shown,
never flagged.
"""

import json

import pytest

from skycache.bench.report.quality import (
    FAILED,
    INFEASIBLE,
    TARGET_PCT,
    Run,
    check_quality,
    quality_json,
    quality_section,
)
from tests.test_bench_consistency import case


def run(algorithm, thr, variant="default", backend="numpy", experiment="algorithms", **kw):
    """A stored case of ``algorithm`` (variant, backend, experiment) at the default point."""
    r = case(40.0, thr, algorithm=algorithm, **kw)
    r.backend, r.experiment, r.variant = backend, experiment, variant
    r.params["variant"] = variant
    return r


def checked(rows):
    """{run name: Checked} of the single point of ``rows``."""
    q = check_quality("algorithms", rows)
    assert len(q.points) == 1
    return {q.names[c.outcome.run]: c for c in q.checked()}


def test_a_default_ga_2_percent_below_the_nlp_is_flagged_and_half_a_percent_is_not():
    far = checked([run("nlp", 100.0), run("ga", 98.0)])
    assert far["GA"].mean_pct == pytest.approx(2.0) and far["GA"].violation
    assert far["NLP"].mean_pct == 0.0 and not far["NLP"].violation  # not a flagged run anyway
    near = checked([run("nlp", 100.0), run("ga", 99.5)])
    assert near["GA"].mean_pct == pytest.approx(0.5) and not near["GA"].violation
    assert TARGET_PCT == 1.0


def test_the_ga_is_judged_by_its_seed_mean_with_the_best_and_worst_seed_beside_it():
    rows = [run("nlp", 100.0), run("ga", 99.5, seed=0), run("ga", 97.5, seed=1)]
    ga = checked(rows)["GA"]
    # mean 98.5 Mbit: 1.5 % below 100; seeds 0.5 % and 2.5 %
    assert ga.mean_pct == pytest.approx(1.5) and ga.violation
    assert ga.best_seed_pct == pytest.approx(0.5) and ga.worst_seed() == "2.50 %"
    rows = [run("nlp", 100.0), run("ga", 99.5, seed=0), run("ga", 150.0, seed=1, feasible=0)]
    one_bad = checked(rows)["GA"]
    assert one_bad.mean_pct == pytest.approx(0.5) and not one_bad.violation
    assert one_bad.worst_seed() == INFEASIBLE  # the infeasible seed is shown, not averaged


def test_a_warm_re_solve_counts_as_its_run_and_lifts_its_value():
    rows = [run("nlp", 100.0), run("bcd", 97.0), run("bcd", 99.6, variant="default+warm")]
    found = checked(rows)
    assert set(found) == {"BCD", "NLP"}  # one BCD run, not two
    assert found["BCD"].outcome.seeds == {0: 99.6} and found["BCD"].mean_pct == pytest.approx(0.4)
    assert not found["BCD"].violation
    cold = checked(rows[:2])["BCD"]
    assert cold.mean_pct == pytest.approx(3.0) and cold.violation
    assert Run.of(rows[2]) == Run.of(rows[1])


def test_an_infeasible_case_never_sets_the_best_and_is_listed_as_infeasible():
    found = checked([run("nlp", 120.0, feasible=0), run("ga", 100.0)])
    assert found["GA"].best == 100.0 and found["GA"].mean_pct == 0.0 and not found["GA"].violation
    assert found["NLP"].outcome.status() == INFEASIBLE and found["NLP"].mean_pct is None
    only_infeasible = checked([run("nlp", 100.0), run("bcd", 120.0, feasible=0)])["BCD"]
    assert only_infeasible.outcome.status() == INFEASIBLE and only_infeasible.violation
    failed = checked([run("nlp", 100.0), run("bcd", None, status="failed")])["BCD"]
    assert failed.outcome.status() == FAILED and failed.violation


def test_cases_of_other_backends_never_meet():
    q = check_quality("algorithms", [run("nlp", 100.0, backend="warp"), run("ga", 95.0)])
    assert sorted(p.group for p in q.points) == [("full", "numpy/cpu"), ("full", "warp/cpu")]
    assert [(c.point.group[1], c.best, c.mean_pct) for c in q.checked()] == [
        ("warp/cpu", 100.0, 0.0),
        ("numpy/cpu", 95.0, 0.0),
    ]  # the GA is the best on numpy/cpu: nothing to fall short of there
    assert not any(c.violation for c in q.checked())


def test_paper_mode_runs_are_shown_but_never_flagged():
    found = checked([run("nlp", 100.0), run("bcd", 80.0, variant="paper"), run("ga", 70.0, variant="paper")])
    assert found["BCD [paper]"].mean_pct == pytest.approx(20.0) and not found["BCD [paper]"].violation
    assert found["GA [paper]"].mean_pct == pytest.approx(30.0) and not found["GA [paper]"].violation


def test_the_section_counts_points_and_lists_the_violations():
    rows = [run("nlp", 100.0), run("ga", 98.0), run("bcd", 99.5), run("bcd", 90.0, variant="paper")]
    rows += [run("nlp", 200.0, T=6.0), run("ga", 199.0, T=6.0), run("bcd", 190.0, T=6.0)]
    text = quality_section(rows)
    assert "## Quality against the best-known point" in text
    assert "BCD (full, numpy/cpu): 2 points checked, 1 within 1 %, 1 violations" in text
    assert "GA (full, numpy/cpu): 2 points checked, 1 within 1 %, 1 violations" in text
    violations = text.split("**Points where a default run")[1].split("**Shortfall")[0]
    assert "| GA | 1 | 98.00 | 2.00 % |" in violations and "| BCD | 1 | 190.00 | 5.00 % |" in violations
    assert "BCD [paper]" not in violations and "10.00 %" in text  # shown in the point table
    data = quality_json(rows)["algorithms"]
    summary = {s["run"]: s for s in data["summary"]}
    assert (summary["BCD"]["points_checked"], summary["BCD"]["violations"]) == (2, 1)
    assert summary["BCD [paper]"]["flagged"] is False
    assert summary["GA"]["shortfall_worst_pct"] == pytest.approx(2.0)
    assert json.loads(json.dumps(data)) == data  # plain JSON for results.json


def test_the_gap_range_is_taken_over_the_runs_cases_with_a_bound():
    rows = [run("nlp", 100.0), run("bcd", 99.5), run("bcd", 190.0, T=6.0), run("nlp", 195.0, T=6.0)]
    rows[1].info = {"certificate": {"bound_mbit": [100.0, 100.0]}}
    rows[2].info = {"certificate": {"bound_mbit": [125.0, 125.0]}}
    summary = {s["run"]: s for s in quality_json(rows)["algorithms"]["summary"]}
    # 99.5 / (100 + 100) and 190 / (125 + 125)
    assert (summary["BCD"]["gap_min"], summary["BCD"]["gap_max"]) == pytest.approx((0.4975, 0.76))
    assert summary["NLP"]["gap_min"] is None  # stored without a bound
