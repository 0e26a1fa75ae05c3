"""Report tables from hand-made rows: aggregation over seeds, "not run"/"failed" cells, the ablation verdict."""

import pytest

from skycache.bench.published import lookup, published
from skycache.bench.store import Row
from skycache.bench.tables import ablation_verdict, aggregate, algorithms_tables, gap_pct, uav_table


def row(algorithm, x, thr, time, variant="default", seed=0, status="ok", backend="numpy", M=2):
    return Row(
        id=0,
        values={
            "algorithm": algorithm, "status": status, "seed": seed, "backend": backend, "device": "cpu",
            "params": {"x": x, "variant": variant, "panel": "p", "x_name": "T"}, "throughput_mbit": thr,
            "time_total_s": time, "iterations": 3, "feasible": 1, "timings": {"total": time}, "scheme": "com",
            "scenario": {"T": 20.0, "M": M},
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
    main, ratios, ablation = tables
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
