"""Report tables from hand-made stored rows.

Aggregation over seeds, "not run"/"failed" cells, the ablation verdict; cases whose settings
differ are never averaged into one cell (rows, curves and verdicts of their own); quick-mode
cases are marked and kept out of the paper's columns.
"""

import pytest

from skycache.bench.harness.published import lookup, published
from skycache.bench.harness.store import Row
from skycache.bench.report.ablation import ablation_table, ablation_verdict
from skycache.bench.report.algorithm_tables import algorithms_tables
from skycache.bench.report.cells import Cells, aggregate, by_mode, describe, settings, target
from skycache.bench.report.figure_series import figure_series, runtime_series, series_table
from skycache.bench.report.runtime_tables import gpu_table, uav_table
from skycache.bench.report.table import QUICK_MARK, QUICK_NOTE, gap_pct


def row(
    algorithm,
    x,
    thr,
    time,
    variant="default",
    seed=0,
    status="ok",
    backend="numpy",
    M=2,
    config=None,
    overrides=None,
    mode="full",
    panel="p",
    scheme="com",
    feasible=1,
):
    config = config or {}
    overrides = {"T": x} if overrides is None else overrides
    return Row.from_columns(0, {
            "algorithm": algorithm, "status": status, "seed": seed, "backend": backend, "device": "cpu",
            "params": {"x": x, "variant": variant, "panel": panel, "x_name": "T", "preset": "reference",
                       "H": 5.0, "overrides": overrides, "config": config},
            "throughput_mbit": thr, "time_total_s": time, "iterations": 3, "feasible": feasible,
            "timings": {"total": time}, "scheme": scheme, "scenario": {"T": 20.0, "M": M},
            "config": config, "mode": mode,
        },
    )  # fmt: skip


def test_aggregate_means_successful_cases_only():
    agg = aggregate(
        [
            row("ga", 20, 100.0, 2.0),
            row("ga", 20, 110.0, 4.0, seed=1),
            row("ga", 20, None, None, seed=2, status="failed"),
        ]
    )
    assert (agg.n, agg.ok, agg.failed) == (3, 2, 1)
    assert agg.throughput_mbit == pytest.approx(105.0) and agg.time_s == pytest.approx(3.0)
    assert agg.throughput_std == pytest.approx(7.0710678, rel=1e-6)


def test_gap_is_relative_to_bcd_and_matches_the_published_8_to_11_percent():
    gaps = [
        gap_pct(
            lookup("table_algorithms", "T", T, "ga_throughput"),
            lookup("table_algorithms", "T", T, "bcd_throughput"),
        )
        for T in published()["table_algorithms"]["T"]
    ]
    assert gaps == pytest.approx(
        [11.44, 11.48, 8.97, 7.82], abs=0.01
    )  # (295.88-265.51)/265.51 = 11.44 %, ...
    assert gap_pct(110.0, 100.0) == pytest.approx(10.0)


def test_algorithm_table_cells_pair_paper_and_ours_and_say_not_run():
    tables = algorithms_tables([row("bcd", 20.0, 300.0, 5.0), row("ga", 20.0, 330.0, 50.0)])
    main, _, ratios, ablation = tables
    first = main.cells[0]
    assert first[0] == "20" and first[1] == "87.22 / not run" and first[4] == "265.51 / 300.00"
    assert first[8] == "1168 / 50"
    assert ratios.cells[0][-2:] == ["+11.4 %", "+10.0 %"]
    assert ablation.cells[0][2] == "not run" and "not enough ablation cases" in ablation.notes[0]


def test_uav_table_growth_is_relative_to_the_smallest_M():
    rows = [row("bcd", 2, 300.0, 4.0, M=2), row("bcd", 10, 1500.0, 10.0, M=10)]
    (bcd,) = uav_table(rows)
    assert bcd.cells[0][:4] == ["2", "7.47", "1×", "4 (1×)"]
    assert bcd.cells[1][:4] == ["10", "168", "22.5×", "10 (2.5×)"]


# ---------------------------------------------------------------------- differing settings
def test_settings_name_everything_but_the_seed():
    a = settings(row("ga", 20.0, 1.0, 1.0, config={"max_generations": 12}, seed=0))
    b = settings(row("ga", 20.0, 1.0, 1.0, config={"max_generations": 12}, seed=5))
    assert a == b
    assert a[("ga", "max_generations")] == "12" and a[("scenario", "T")] == "20.0"
    assert a[("case", "mode")] == '"full"' and a[("case", "backend/device")] == '"numpy/cpu"'
    label = (
        (("ga", "max_generations"), "300"),
        (("scenario", "S"), "17500000.0"),
        (("case", "preset"), "null"),
    )
    assert describe(label) == "ga max_generations=300; scenario S=1.75e+07; preset=default"


def test_gpu_table_keeps_12_and_300_generation_cases_in_rows_of_their_own():
    rows = [
        row("ga", 20.0, 100.0, 2.0, config={"max_generations": 12}),
        row("ga", 20.0, 110.0, 4.0, config={"max_generations": 12}, seed=1),
        row("ga", 20.0, 300.0, 50.0, config={"max_generations": 300}),
        row("ga", 20.0, 290.0, 20.0, config={"max_generations": 300}, backend="warp"),
    ]
    (ga,) = gpu_table(rows)
    assert ga.headers[:3] == ["T [s]", "settings", "paper w/o GPU [s]"]
    ours = ga.headers.index("ours numpy/cpu [s]")
    warp = ga.headers.index("ours warp/cpu [s]")
    thr = ga.headers.index("ours throughput [Mbit]")
    by_settings = {c[1]: c for c in ga.cells}
    assert set(by_settings) == {"ga max_generations=12", "ga max_generations=300"}
    # 12 generations: mean of seeds 0, 1 (2 s, 4 s); no warp case; never the 3-case mean 18.7 s
    twelve = by_settings["ga max_generations=12"]
    assert (twelve[ours], twelve[warp], twelve[thr]) == ("3", "not run", "105.00")
    three_hundred = by_settings["ga max_generations=300"]
    assert (three_hundred[ours], three_hundred[warp], three_hundred[thr]) == ("50", "20", "300.00")
    assert three_hundred[ga.headers.index("ours fastest")] == "warp/cpu"
    assert [d["settings"] for d in ga.data] == [{"ga max_generations": 12}, {"ga max_generations": 300}]
    assert any("shown apart, never averaged" in n for n in ga.notes)
    assert not any("18.7" in c for r in ga.cells for c in r)


def test_uav_growth_compares_cases_of_the_same_settings():
    rows = [
        row("ga", 2.0, 300.0, 4.0, M=2, config={"population": 16}),
        row("ga", 2.0, 300.0, 40.0, M=2, config={"population": 160}),
        row("ga", 4.0, 600.0, 8.0, M=4, config={"population": 16}),
        row("ga", 4.0, 600.0, 60.0, M=4, config={"population": 160}),
    ]
    (ga,) = uav_table(rows)
    assert [c[:2] for c in ga.cells] == [
        ["2", "ga population=16"],
        ["2", "ga population=160"],
        ["4", "ga population=16"],
        ["4", "ga population=160"],
    ]
    assert [c[4] for c in ga.cells] == ["4 (1×)", "40 (1×)", "8 (2×)", "60 (1.5×)"]


def test_algorithm_table_repeats_the_one_bcd_run_next_to_each_ga_setting():
    rows = [
        row("bcd", 20.0, 300.0, 5.0),
        row("ga", 20.0, 250.0, 6.0, config={"max_generations": 12}),
        row("ga", 20.0, 330.0, 50.0, config={"max_generations": 300}),
    ]
    main, _, ratios, _ = algorithms_tables(rows)
    assert main.headers[1] == "settings"
    assert [(c[1], c[5], c[8]) for c in main.cells] == [
        ("ga max_generations=12", "265.51 / 300.00", "295.88 / 250.00"),
        ("ga max_generations=300", "265.51 / 300.00", "295.88 / 330.00"),
    ]
    # GA over BCD, ours: (250 - 300) / 300 and (330 - 300) / 300, never the mean GA 290
    assert [c[-1] for c in ratios.cells] == ["-16.7 %", "+10.0 %"]


def test_a_setting_shared_by_all_solvers_splits_rows_consistently():
    """BCD ran at one S only; the GA at two: the second S gets a row where BCD is "not run"."""
    s1, s2 = {"T": 20.0, "S": 70e6}, {"T": 20.0, "S": 35e6}
    rows = [
        row("bcd", 20.0, 300.0, 5.0, overrides=s1),
        row("ga", 20.0, 330.0, 50.0, overrides=s1),
        row("ga", 20.0, 200.0, 40.0, overrides=s2),
    ]
    cells = Cells(rows, lambda r: r.algorithm)
    assert cells.split == (("scenario", "S"),)
    combos = cells.combinations(20.0, ("bcd", "ga"))
    assert [describe(c) for c in combos] == ["scenario S=7e+07", "scenario S=3.5e+07"]
    assert cells.get("bcd", 20.0, combos[0]).throughput_mbit == 300.0
    assert cells.get("ga", 20.0, combos[0]).throughput_mbit == 330.0
    assert cells.get("bcd", 20.0, combos[1]) is None
    assert cells.get("ga", 20.0, combos[1]).throughput_mbit == 200.0


def test_ablation_gives_one_verdict_per_settings():
    bcd_var, ga_var = "tau-0-1", "tau-max-0.9"
    rows = [row("bcd", 20.0, 300.0, 5.0), row("bcd", 20.0, 330.0, 5.0, variant=bcd_var)]
    for gens, thr in ((12, 150.0), (300, 315.0)):
        cfg = {"max_generations": gens}
        rows += [
            row("ga", 20.0, thr, 9.0, config=cfg),
            row("ga", 20.0, thr - 15, 9.0, config=cfg, variant=ga_var),
        ]
    table = ablation_table(rows)
    assert [c[1:6] for c in table.cells] == [
        ["ga max_generations=12", "300.00", "330.00", "150.00", "135.00"],
        ["ga max_generations=300", "300.00", "330.00", "315.00", "300.00"],
    ]
    twelve, three_hundred = table.notes[:2]
    # our gap (paper's caps): (150 - 300) / 300 = -50 %; (315 - 300) / 300 = +5 %, of which capping removes
    # (5 - 0) / 5 = 100 % (GA capped 300 vs BCD 300)
    assert twelve.startswith("ga max_generations=12: Verdict") and "paper's caps -50.0 %" in twelve
    assert three_hundred.startswith("ga max_generations=300: Verdict")
    assert "removes 100 % of our gap" in three_hundred


def test_figure_curve_splits_by_settings_and_shares_the_paper_series():
    def case(algo, c_r, thr, generations=None):
        config = {"max_generations": generations} if generations else {}
        return row(algo, c_r, thr, 5.0, panel="fig_cache", overrides={"c_r": c_r}, config=config)

    rows = [case("ga", 0.2, 250.0, 12), case("ga", 0.2, 260.0, 300), case("ga", 0.35, 270.0, 300)]
    rows.append(case("bcd", 0.2, 280.0))
    series = figure_series(rows, "fig_cache")
    assert set(series) == {"bcd", "ga [ga max_generations=12]", "ga [ga max_generations=300]"}
    twelve, three_hundred = series["ga [ga max_generations=12]"], series["ga [ga max_generations=300]"]
    assert (twelve["x"], twelve["ours"]) == ([0.2], [250.0])
    assert (three_hundred["x"], three_hundred["ours"]) == ([0.2, 0.35], [260.0, 270.0])
    assert twelve["paper"] == three_hundred["paper"] == [float(v) for v in published()["fig_cache"]["ga"]]
    table = series_table("cache", "c_r", series)
    assert table.headers[1:] == [
        "BCD paper / ours",
        "GA (ga max_generations=12) paper / ours",
        "GA (ga max_generations=300) paper / ours",
    ]
    assert table.cells[0] == ["0.2", "231.06 / 280.00", "256.95 / 250.00", "256.95 / 260.00"]


# ---------------------------------------------------------------------- quick mode
def test_quick_cases_get_their_own_marked_table_without_the_paper():
    rows = [row("bcd", 20.0, 300.0, 5.0), row("bcd", 20.0, 100.0, 1.0, mode="quick", overrides={"T": 20.0})]
    full, quick = gpu_table(rows)
    assert QUICK_MARK not in full.title and full.cells[0][1:3] == ["570", "7.47"]
    assert full.cells[0][full.headers.index("ours numpy/cpu [s]")] == "5"
    assert quick.title.endswith(QUICK_MARK) and QUICK_NOTE in quick.notes
    assert not any("paper" in h for h in quick.headers)
    assert quick.cells[0][quick.headers.index("ours numpy/cpu [s]")] == "1"
    assert not any("paper" in k for d in quick.data for k in d)
    assert [quick for quick, _ in by_mode(rows)] == [False, True]


def test_quick_algorithm_table_shows_ours_only_and_no_ratios_to_the_paper():
    rows = [row("bcd", 5.0, 40.0, 0.5, mode="quick"), row("ga", 5.0, 44.0, 0.4, mode="quick")]
    main, _, ablation = algorithms_tables(rows)
    assert main.title.endswith(QUICK_MARK) and "paper / ours" not in main.title
    assert main.cells[0][4] == "40.00" and main.cells[0][7] == "44.00"
    assert "paper" not in main.data[0]
    assert ablation.title.endswith(QUICK_MARK) and "gap paper" not in ablation.headers


def test_quick_figure_series_carry_no_paper_numbers_and_mark_the_title():
    rows = [
        row("bcd", 30.0, 50.0, 0.3, panel="fig_algorithms_vs_PWPT", mode="quick", overrides={"T": 5.0}),
        row("ga", 30.0, 45.0, 0.2, panel="fig_algorithms_vs_PWPT", mode="quick", overrides={"T": 5.0}),
    ]
    series = figure_series(rows, "fig_algorithms_vs_PWPT")
    assert set(series) == {"bcd (quick)", "ga (quick)"}  # and no paper-only DRL curve
    assert all(s["paper"] == [] and s["x_paper"] == [] and s["quick"] for s in series.values())
    table = series_table("P_WPT", "P_WPT [dB]", series)
    assert table.title == f"P_WPT {QUICK_MARK}"
    assert table.headers == ["P_WPT [dB]", "BCD ours (quick)", "GA ours (quick)"]
    assert table.cells == [["30", "50.00", "45.00"]]  # published P_WPT = 30 dB: 162.29 / 255.69, not shown
    times = runtime_series([row("bcd", 5.0, 50.0, 0.3, panel="fig_algorithms_vs_T", mode="quick")])
    assert times["bcd (quick)"]["ours"] == [0.3] and times["bcd (quick)"]["paper"] == []


def test_target_names_backend_and_device():
    assert target(row("ga", 20.0, 1.0, 1.0, backend="warp")) == "warp/cpu"


# ---------------------------------------------------------------------- the verdict
def _gaps(paper, default, capped, uncapped, T=20.0, lifted=None, ga_capped=None):
    return {
        "T": T,
        "gaps_pct": {
            "paper": paper,
            "ours_default": default,
            "ours_capped": capped,
            "ours_uncapped": uncapped,
        },
        "cap_effect_pct": {"bcd_lifted": lifted, "ga_capped": ga_capped},
    }


@pytest.mark.parametrize(
    ("default", "capped", "word"), [(10.0, 1.0, "mostly"), (10.0, 5.0, "partly"), (10.0, 9.0, "not")]
)
def test_ablation_verdict_says_how_much_of_the_gap_the_cap_explains(default, capped, word):
    text = ablation_verdict([_gaps(11.0, default, capped, 2.0), _gaps(9.0, default, capped, 2.0, T=30.0)])
    share = round(100 * (default - capped) / default)
    assert f"removes {share} % of our gap" in text and f"gap is {word} explained" in text
    assert "paper gap +10.0 %" in text


def test_ablation_verdict_without_a_gap_weighs_the_cap_against_the_paper_gap():
    rows = [_gaps(11.0, -20.0, -22.0, -18.0, T=20.0, lifted=6.0, ga_capped=-4.0),
            _gaps(9.0, -10.0, -15.0, -25.0, T=40.0, lifted=14.0, ga_capped=-6.0)]  # fmt: skip
    text = ablation_verdict(rows)
    assert "does not beat our BCD" in text
    assert (
        "worth +10.0 % to BCD" in text and "+6.0 % to +14.0 % over T" in text and "-5.0 % to the GA" in text
    )
    assert "about as much as the paper's gap" in text  # |10 - 10| <= 30 % of 10
    assert "the paper's gap shrinks while the cap's worth to BCD grows" in text
    small = ablation_verdict(
        [_gaps(11.0, -20.0, -22.0, -18.0, lifted=2.0), _gaps(9.0, -20.0, -22.0, -18.0, T=30.0, lifted=2.0)]
    )
    assert "less than the paper's gap, so the cap alone is too small" in small


def test_ablation_verdict_without_paper_numbers_leaves_the_paper_out():
    entry = _gaps(None, -20.0, -22.0, -18.0, lifted=6.0)
    del entry["gaps_pct"]["paper"]
    text = ablation_verdict([entry])
    assert "paper" not in text.replace("paper's caps", "") and text.endswith("under the paper's caps.")


# ---------------------------------------------------------------------- bound and gap
def bounded(r: Row, bound_mbit: list[float]) -> Row:
    """``r`` stored with the registry's certificate: per-UAV bounds [Mbit]."""
    return Row.from_columns(
        r.id, {**r.columns(), "info": {"certificate": {"bound_mbit": bound_mbit, "reach": False}}}
    )


def test_algorithm_table_shows_the_bound_and_each_solvers_gap():
    rows = [
        bounded(row("bcd", 20.0, 300.0, 5.0), [175.0, 175.0]),
        bounded(row("ga", 20.0, 330.0, 50.0), [175.0, 175.0]),
        row("ga", 20.0, 310.0, 40.0, seed=1),
    ]  # stored without a bound: in the throughput mean, not in the gap
    main = algorithms_tables(rows)[0]
    assert main.headers[-4:] == ["bound [Mbit]", "DRL / bound", "BCD / bound", "GA / bound"]
    assert main.cells[0][-4:] == [
        "350.00",
        "not run",
        "85.7 % (14.3 % short)",
        "94.3 % (5.7 % short)",
    ]  # 300/350, 330/350
    assert main.cells[0][main.headers.index("GA [Mbit]")] == "295.88 / 320.00"
    ours = main.data[0]["ours"]
    assert ours["bcd"]["bound_mbit"] == 350.0 and ours["bcd"]["gap"] == pytest.approx(300.0 / 350.0)
    assert ours["ga"]["gap"] == pytest.approx(330.0 / 350.0) and ours["drl"] is None
    assert any("relaxation upper bound" in n for n in main.notes)
    plain = algorithms_tables([row("bcd", 20.0, 300.0, 5.0)])[0]
    assert "bound [Mbit]" not in plain.headers and not any("relaxation" in n for n in plain.notes)


def test_quick_algorithm_table_keeps_the_gap_and_drops_the_paper():
    rows = [bounded(row("bcd", 5.0, 40.0, 1.0, mode="quick"), [25.0, 25.0])]
    main, _, _ = algorithms_tables(rows)
    assert QUICK_MARK in main.title and main.cells[0][-4:] == [
        "50.00",
        "not run",
        "80.0 % (20.0 % short)",
        "not run",
    ]


def test_gap_is_averaged_per_case_and_only_within_a_cell():
    agg = aggregate(
        [
            bounded(row("ga", 20.0, 300.0, 1.0), [200.0, 200.0]),
            bounded(row("ga", 20.0, 200.0, 1.0, seed=1), [100.0, 150.0]),
        ]
    )
    assert agg.bound_mbit == pytest.approx(325.0) and agg.gap == pytest.approx((0.75 + 0.8) / 2)
    cells = Cells(
        [
            bounded(row("ga", 20.0, 300.0, 1.0, config={"max_generations": 12}), [200.0, 200.0]),
            bounded(row("ga", 20.0, 380.0, 1.0, config={"max_generations": 300}), [200.0, 200.0]),
        ],
        lambda r: r.algorithm,
    )
    gaps = sorted(cells.get("ga", 20.0, lab).gap for lab in cells.labels("ga"))
    assert gaps == pytest.approx([0.75, 0.95])  # settings apart: never one mean


def test_figure_tables_get_a_gap_column_per_bounded_curve():
    rows = [
        bounded(row("bcd", 20.0, 300.0, 5.0, panel="fig_algorithms_vs_T"), [200.0, 200.0]),
        row("bcd", 30.0, 450.0, 9.0, panel="fig_algorithms_vs_T"),
        row("ga", 20.0, 320.0, 4.0, panel="fig_algorithms_vs_T"),
    ]
    series = figure_series(rows, "fig_algorithms_vs_T")
    assert series["bcd"]["gap"] == [0.75, None] and series["ga"]["gap"] == [None]
    table = series_table("T", "T [s]", series)
    assert table.headers[1:3] == ["BCD paper / ours", "BCD / bound"]
    assert "GA / bound" not in table.headers
    assert table.cells[0][2] == "75.0 %" and table.cells[1][2] == "—"
    assert table.data[0]["bcd"]["gap"] == 0.75 and "gap" not in table.data[0]["ga"]
    assert any("relaxation upper bound" in n for n in table.notes)
    times = series_table("runtime", "T [s]", runtime_series(rows), seconds=True)
    assert not any("bound" in h for h in times.headers)


# ---------------------------------------------------------------------- every solver side by side
def test_solvers_table_puts_paper_mode_beside_the_improved_runs_and_spreads_seeds():
    rows = [
        bounded(row("bcd", 20.0, 280.0, 3.0, variant="paper"), [200.0, 200.0]),
        bounded(row("bcd", 20.0, 320.0, 4.0), [200.0, 200.0]),
        row("ga", 20.0, 300.0, 10.0),
        row("ga", 20.0, 310.0, 12.0, seed=1),
        row("ga", 20.0, 290.0, 9.0, seed=2),
        row("nlp", 20.0, 330.0, 20.0),
        row("drl", 20.0, 90.0, 100.0, feasible=0),
    ]
    side = algorithms_tables(rows)[1]
    assert side.headers == [
        "T [s]", "solver", "paper [Mbit]", "ours [Mbit]", "ours / paper", "paper time [s]", "time [s]",
        "ours / bound",
    ]  # fmt: skip
    by_solver = {c[1]: c for c in side.cells}
    assert list(by_solver) == ["BCD (paper)", "BCD", "GA (paper)", "GA", "DRL", "NLP", "best"]
    # both BCD rows against the published BCD 265.51 Mbit, 569.51 s; gap 280/400, 320/400
    assert by_solver["BCD (paper)"][2:] == ["265.51", "280.00", "1.05×", "570", "3", "70.0 % (30.0 % short)"]
    assert by_solver["BCD"][2:] == ["265.51", "320.00", "1.21×", "570", "4", "80.0 % (20.0 % short)"]
    # GA: mean 300 over 3 seeds, sample std of (300, 310, 290) = 10; not stored with a bound
    assert by_solver["GA"][3] == "300.00 ± 10.00 (3 seeds)" and by_solver["GA"][-1] == "—"
    assert by_solver["GA (paper)"][2:] == ["295.88", "—", "—", "1168", "—", "—"]  # not run: dashes
    # DRL's paper time is training + inference: 2640 + 1.13 s; its case is infeasible
    assert by_solver["DRL"][2:6] == ["87.22", "90.00†", "1.03×", "2641"]
    assert by_solver["NLP"][2:5] == ["—", "330.00", "—"] and by_solver["best"][3] == "—"
    ours = side.data[0]["ours"]
    assert ours["ga_default"]["throughput_std_mbit"] == pytest.approx(10.0)
    assert ours["bcd_paper"]["gap"] == pytest.approx(0.7) and ours["ga_paper"] is None


def test_quick_solvers_table_has_no_paper_columns():
    rows = [
        row("bcd", 5.0, 40.0, 0.5, mode="quick", variant="paper"),
        row("best", 5.0, 44.0, 2.0, mode="quick"),
    ]
    side = algorithms_tables(rows)[1]
    assert side.title.endswith(QUICK_MARK) and side.headers == ["T [s]", "solver", "ours [Mbit]", "time [s]"]
    assert [c[2] for c in side.cells] == ["40.00", "—", "—", "—", "—", "—", "44.00"]
