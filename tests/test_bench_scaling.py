"""The ``scaling`` experiment (issue 24): its shipped sweep file, per-case peak memory and CPU time,
and the report's fitted exponent and log-log plot."""

from __future__ import annotations

import numpy as np
import pytest

from skycache.bench.harness.experiments import (
    EXPERIMENTS,
    EXTRA_EXPERIMENTS,
    ExperimentError,
    Options,
    build_cases,
)
from skycache.bench.harness.peak_memory import PeakMemory
from skycache.bench.harness.store import OK, Row
from skycache.bench.report.scaling import T_PANEL, fit_exponent, scaling_section


def test_the_scaling_sweep_has_the_horizons_and_fleet_sizes_of_issue_24():
    cases = build_cases("scaling", Options())
    assert "scaling" in EXTRA_EXPERIMENTS and "scaling" not in EXPERIMENTS  # not run by `bench all`
    assert {c.algorithm for c in cases} == {"nlp", "bcd", "ga", "best"}
    by_panel = {}
    for c in cases:
        sc = c.scenario()
        by_panel.setdefault(c.panel, set()).add((sc.M, sc.T))
    assert by_panel[T_PANEL] == {(2, 20.0), (2, 50.0), (2, 100.0), (2, 200.0)}
    assert by_panel["scaling_M"] == {(2, 20.0), (4, 20.0), (8, 20.0)}
    quick = build_cases("scaling", Options(quick=True))
    assert {(c.scenario().M, c.scenario().T) for c in quick} == {(2, 5.0), (2, 6.0), (3, 5.0)}
    with pytest.raises(ExperimentError, match="available: .*scaling"):
        build_cases("scalingx", Options())


def test_peak_memory_of_a_case_covers_what_it_allocated():
    with PeakMemory() as peak:
        block = np.ones(40 * 2**20 // 8)  # 40 MiB, touched
        block.sum()
        del block
    record = peak.record()
    if record["scope"] == "case":  # Linux: the peak was reset before the case
        with PeakMemory() as small:
            pass
        assert record["peak_rss_mib"] >= small.record()["peak_rss_mib"] + 35
    assert record["cpu_s"] >= 0.0


def test_fit_exponent_recovers_a_power_law():
    N = [40, 100, 200, 400]
    a, b = fit_exponent(N, [3e-3 * n**1.3 for n in N])
    assert b == pytest.approx(1.3, rel=1e-9) and a == pytest.approx(3e-3, rel=1e-9)
    assert fit_exponent([40, 40], [1.0, 2.0]) is None  # one distinct N: nothing to fit
    assert fit_exponent([40, 100], [1.0, None]) is None


def _row(i: int, algorithm: str, panel: str, M: int, T: float, seconds: float, resources: dict | None) -> Row:
    info = {"certificate": {"bound_mbit": [10.0 * T] * M}}
    if resources is not None:
        info["resources"] = resources
    return Row.from_columns(
        i,
        {
            "status": OK,
            "algorithm": algorithm,
            "variant": "default",
            "params": {"panel": panel},
            "scenario": {"T": T, "dt": 0.5, "M": M},
            "time_total_s": seconds,
            "throughput_mbit": 9.0 * T * M,
            "feasible": 1,
            "info": info,
        },
    )


def test_scaling_section_tables_the_cases_and_plots_time_against_N(tmp_path):
    rows = [
        _row(
            k,
            "nlp",
            T_PANEL,
            2,
            T,
            0.01 * (2 * T) ** 1.5,
            {"cpu_s": 0.02 * (2 * T) ** 1.5, "peak_rss_mib": 120.0},
        )
        for k, T in enumerate((20.0, 50.0, 100.0))
    ]
    rows.append(_row(9, "bcd", "scaling_M", 4, 20.0, 5.0, None))  # stored before resources were recorded
    section = scaling_section(rows, tmp_path)
    every, fits = section.tables
    assert len(every.cells) == 4
    shortfall = every.headers.index("shortfall")
    assert {r[shortfall] for r in every.cells} == {"10.00 %"}
    bcd = next(r for r in every.cells if r[every.headers.index("solver")] == "bcd")
    assert bcd[every.headers.index("CPU [s]")] == "—"
    assert fits.data == [
        {
            "solver": "nlp",
            "N": [40, 100, 200],
            "time_fit": pytest.approx({"a": 0.01, "b": 1.5}),
            "cpu_fit": pytest.approx({"a": 0.02, "b": 1.5}),
        }
    ]
    assert [p.name for p in section.files] == ["sweep-scaling-time-vs-N.png"] and section.files[
        0
    ].stat().st_size > 0
