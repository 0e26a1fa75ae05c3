"""The report's cells show the harness's result along a sweep: per seed the better of a cold case and
its warm cases (bench/harness/warm_start.py ``harness_rows``), marked ʷ where a warm case won, its time that of
both solves; a warm case is never a column, row or curve of its own.

Hand-made stored rows (the fields the tables read): a cold case keyed ``case_key``, its warm cases
with ``params["warm_of"]`` and ``info["warm_of"]`` naming it, as the harness stores them.
"""

import statistics

import pytest

from skycache.bench.harness.store import Row
from skycache.bench.harness.warm_start import from_warm, harness_rows, orphan_warm_rows
from skycache.bench.report.cells import WARM_MARK, WARM_NOTE, Cells, fmt_thr
from skycache.bench.report.figure_series import figure_series, series_table
from skycache.bench.report.runtime_tables import gpu_table
from skycache.bench.report.table import INFEASIBLE_MARK
from skycache.bench.report.user_sweeps import sweep_section

PANELS = {"fig_cache": ("figures", "c_r"), "by-S": ("mine", "S_Mbit"), "table_gpu": ("gpu-table", "T")}


def cold(x, thr, time, seed=0, feasible=1, panel="by-S", algorithm="bcd", variant="default"):
    """A cold case at ``x`` (its key names panel, run, x and seed)."""
    experiment, x_name = PANELS[panel]
    key = f"{panel}-{algorithm}-{variant}-{x:g}-{seed}"
    shown = "" if variant == "default" else f" [{variant}]"
    return Row.from_columns(len(key), {
            "experiment": experiment, "case_key": key, "status": "ok", "mode": "full",
            "label": f"{experiment} {panel} {x_name}={x:g} {algorithm}{shown} numpy/cpu seed {seed}",
            "algorithm": algorithm, "variant": variant, "scheme": "com", "backend": "numpy", "device": "cpu",
            "seed": seed, "params": {"x": x, "x_name": x_name, "variant": variant, "panel": panel,
                                     "preset": "reference", "H": 5.0, "overrides": {x_name: x}},
            "config": {}, "throughput_mbit": thr, "feasible": feasible, "time_total_s": time,
            "iterations": 3, "evaluations": 10, "timings": {"total": time, "loop": time / 2}, "info": {},
        },
    )  # fmt: skip


def warm(of: Row, thr, time, n=1, feasible=1, status="ok"):
    """The ``n``-th warm case of ``of`` (a neighbour's solution as its start)."""
    key = f"{of.case_key}+warm{n}"
    starts = {"warm_of": of.case_key, "warm_from": ["q"]}
    params = {**of.params, "variant": of.variant + "+warm", **starts}
    values = {
        **of.columns(), "case_key": key, "variant": params["variant"], "params": params, "status": status,
        "label": of.label.replace(of.algorithm, f"{of.algorithm} [{params['variant']}]", 1),
        "throughput_mbit": thr, "feasible": feasible, "time_total_s": time, "iterations": 4, "evaluations": 7,
        "timings": None if time is None else {"total": time, "loop": time / 2},
        "info": starts,
    }  # fmt: skip
    return Row.from_columns(of.id + 100 * n, values)


def _cell(rows):
    """The one cell of ``rows`` (one run at one x): its aggregate, and the families ``Cells`` made."""
    cells = Cells(rows, lambda r: (r.algorithm, r.params["variant"]))
    (family,) = {f for f, _, _ in cells.aggs}
    return cells.get(family, cells.xs()[0]), family, cells


def test_a_better_warm_case_is_its_cold_cases_result_marked_at_the_cost_of_both_solves():
    c = cold(10.0, 100.0, 2.0)
    w = warm(c, 110.0, 1.0)
    agg, family, cells = _cell([c, w])
    assert family == ("bcd", "default")  # no "default+warm" family
    assert (agg.n, agg.ok, agg.throughput_mbit, agg.warm) == (1, 1, 110.0, 1)
    # the number's cost: 2 s cold + 1 s warm, 3 + 4 iterations, each timing phase summed
    assert agg.time_s == pytest.approx(3.0) and agg.iterations == 7
    assert agg.timings == {"total": 3.0, "loop": 1.5}
    assert fmt_thr(agg) == "110.00" + WARM_MARK and WARM_NOTE in cells.note()
    assert agg.to_json()["warm_seeds"] == [0] and agg.to_json()["seeds"] == [0]
    (merged,) = agg.rows
    assert (merged.case_key, merged.label, merged.variant) == (c.case_key, c.label, "default")
    assert merged.id == w.id and from_warm(merged) and not from_warm(c)  # the warm case's solution
    assert (
        harness_rows(harness_rows([c, w]))[0].columns() == merged.columns()
    )  # applying it again changes nothing


def test_a_worse_warm_case_leaves_the_cold_value_unmarked():
    c = cold(10.0, 100.0, 2.0)
    agg, _, cells = _cell([c, warm(c, 95.0, 1.0)])
    assert (agg.throughput_mbit, agg.time_s, agg.iterations, agg.warm) == (100.0, 2.0, 3, 0)
    assert fmt_thr(agg) == "100.00" and cells.note() == [] and agg.rows == [c]


def test_seeds_are_averaged_after_each_seed_takes_its_better_result():
    c0, c1 = cold(10.0, 100.0, 2.0, seed=0), cold(10.0, 110.0, 4.0, seed=1)
    agg, _, _ = _cell([c0, c1, warm(c0, 120.0, 1.0), warm(c1, 105.0, 1.0)])
    # seed 0: warm 120 (2 + 1 s); seed 1: cold 110 (4 s); never the mean of all four rows, 108.75
    assert agg.throughput_mbit == pytest.approx(115.0) and agg.time_s == pytest.approx(3.5)
    assert agg.throughput_std == pytest.approx(statistics.stdev([120.0, 110.0]))
    assert (agg.n, agg.warm) == (2, 1) and agg.to_json()["warm_seeds"] == [0]


def test_an_infeasible_warm_case_never_beats_a_feasible_cold_one():
    c = cold(10.0, 100.0, 2.0)
    agg, _, _ = _cell([c, warm(c, 150.0, 1.0, feasible=0)])
    assert (agg.throughput_mbit, agg.feasible, agg.warm) == (100.0, True, 0) and fmt_thr(agg) == "100.00"
    bad = cold(10.0, 150.0, 2.0, feasible=0)
    agg, _, _ = _cell([bad, warm(bad, 90.0, 1.0)])  # a feasible warm case beats an infeasible cold one
    assert (agg.throughput_mbit, agg.feasible) == (90.0, True) and fmt_thr(agg) == "90.00" + WARM_MARK
    agg, _, _ = _cell([bad, warm(bad, 160.0, 1.0, feasible=0)])  # both infeasible: the higher throughput
    assert fmt_thr(agg) == "160.00" + INFEASIBLE_MARK + WARM_MARK


def test_the_best_of_several_warm_passes_counts_and_a_failed_one_changes_nothing():
    c = cold(10.0, 100.0, 2.0)
    rows = [c, warm(c, 105.0, 1.0, n=1), warm(c, 112.0, 0.5, n=2), warm(c, None, None, n=3, status="failed")]
    agg, _, _ = _cell(rows)
    assert (agg.n, agg.ok, agg.throughput_mbit) == (1, 1, 112.0) and agg.time_s == pytest.approx(2.5)
    orphan = warm(cold(20.0, 100.0, 2.0), 130.0, 1.0)  # its cold case is not among the rows
    assert harness_rows([orphan]) == [] and harness_rows([c, orphan])[0] is c


def test_figure_series_show_the_warm_value_on_the_cold_curve_and_mark_it():
    low, high = cold(0.2, 280.0, 5.0, panel="fig_cache"), cold(0.35, 290.0, 5.0, panel="fig_cache")
    rows = [low, high, warm(high, 300.0, 2.0), warm(low, 270.0, 2.0)]
    series = figure_series(rows, "fig_cache")
    assert not any("warm" in key for key in series)
    bcd = series["bcd"]
    assert (bcd["x"], bcd["ours"], bcd["warm"]) == ([0.2, 0.35], [280.0, 300.0], [0.35])
    table = series_table("cache", "c_r", series)
    column = table.headers.index("BCD paper / ours")
    at = {line[0]: line[column] for line in table.cells}
    assert at["0.2"].endswith(" / 280.00") and at["0.35"].endswith(" / 300.00" + WARM_MARK)
    shown = [(d["x"], d["bcd"]["ours_warm"]) for d in table.data if d["bcd"]["ours"] is not None]
    assert WARM_NOTE in table.notes and shown == [(0.2, False), (0.35, True)]
    plain = series_table("cache", "c_r", figure_series([low, high], "fig_cache"))
    assert WARM_NOTE not in plain.notes and not any(WARM_MARK in c for line in plain.cells for c in line)


def test_a_sweep_table_has_no_warm_column_and_a_marked_cell(tmp_path):
    c10, c20 = cold(10.0, 48.0, 0.2), cold(20.0, 50.0, 0.2)
    g10 = cold(10.0, 17.0, 0.01, algorithm="ga")
    rows = [c10, c20, g10, warm(c10, 55.5, 0.25), warm(c20, 49.0, 0.3)]
    section = sweep_section("mine", rows, [], tmp_path)
    (table,) = section.tables
    assert table.headers == ["S_Mbit", "BCD [Mbit]", "BCD time [s]", "GA [Mbit]", "GA time [s]"]
    assert [line[1:3] for line in table.cells] == [["55.50" + WARM_MARK, "0.45"], ["50.00", "0.2"]]
    assert WARM_NOTE in table.notes and "Seeds per run: BCD 1, GA 1." in " ".join(table.notes)
    assert [d["runs"]["BCD"]["warm_seeds"] for d in table.data] == [[0], []]
    assert "+warm" not in section.markdown and section.files[0].is_file()


def test_a_running_time_table_times_both_solves_where_the_warm_case_won():
    c = cold(20.0, 300.0, 5.0, panel="table_gpu")
    (bcd,) = gpu_table([c, warm(c, 320.0, 2.0)])
    line = dict(zip(bcd.headers, bcd.cells[0], strict=True))
    assert line["ours numpy/cpu [s]"] == "7" and line["ours throughput [Mbit]"] == "320.00" + WARM_MARK
    assert line["ours iterations"] == "7" and WARM_NOTE in bcd.notes


def test_a_warm_row_of_other_solver_code_than_its_cold_row_is_an_orphan():
    """After ``--rerun-stale`` the cold case is the new code's; a warm row the new warm pass did not
    repeat (old code, 120 Mbit) is left out, while the new code's warm row (110 Mbit) still counts."""
    c = cold(1.0, 100.0, 2.0)
    c.source = "new"
    old, new = warm(c, 120.0, 1.0, n=1), warm(c, 110.0, 1.0, n=2)
    old.source, new.source = "old", "new"
    assert orphan_warm_rows([c, old, new]) == [old]
    (row,) = harness_rows([r for r in (c, old, new) if r not in orphan_warm_rows([c, old, new])])
    assert row.throughput_mbit == 110.0 and from_warm(row)
    other = cold(2.0, 90.0, 2.0)  # a warm row whose cold row is absent is no orphan (harness_rows drops it)
    assert orphan_warm_rows([warm(other, 95.0, 1.0)]) == []
