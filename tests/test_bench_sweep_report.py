"""``skycache report`` on a user's sweep (bench/report/user_sweeps.py): a section per stored experiment that is
not the paper's, its tables' cells equal to the stored throughputs and times (mean ± std over seeds of
the better of each cold case and its warm cases, marked where a warm case won), a PNG per panel of one
or two axes, ``results.json`` holding its cases and tables, ``--experiment``.

Every solve is real and tiny (numpy, T = 4 s, BCD one outer and one inner iteration, GA 8 x 3); BCD's
by-S points are warm-started from each other (the harness decides it, the tests read what it stored).
"""

import json
import statistics
import sys
import textwrap

import pytest

from skycache.bench.harness.experiments import Options, build_cases
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.store import ResultStore
from skycache.bench.harness.sweep_file import load_sweep
from skycache.bench.report.cells import WARM_MARK, WARM_NOTE
from skycache.bench.report.table import INFEASIBLE_MARK, NOT_RUN
from skycache.bench.report.user_sweeps import case_point
from skycache.cli import main

SWEEP = """
name = "my-sweep"
description = "BCD vs GA over the demand S, two GA seeds"
algorithms = ["bcd", "ga"]
seeds = 2
[fixed]
T = 4.0
[config.ga]
population = 8
max_generations = 3
[config.bcd]
max_outer = 1
max_inner = 1
workers = 1

[[panels]]
name = "by-S"
[panels.grid]
S_Mbit = [10, 20]
[[panels.variants]]
algorithm = "ga"
name = "tau-max-0.9"
config = { tau_max = 0.9 }

[[panels]]
name = "S-and-PWPT"
algorithms = ["ga"]
[panels.grid]
S_Mbit = [10, 20]
P_WPT_dB = [36, 40]
"""
OTHER = """
name = "other"
algorithms = ["bcd"]
[fixed]
T = 4.0
[config.bcd]
max_outer = 1
max_inner = 1
workers = 1
"""


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    """``my-sweep`` run by ``skycache bench sweep FILE`` (its command line logged), ``other`` from Python."""
    tmp = tmp_path_factory.mktemp("sweep")
    path, other, results = tmp / "my-sweep.toml", tmp / "other.toml", tmp / "r.sqlite"
    path.write_text(textwrap.dedent(SWEEP))
    other.write_text(textwrap.dedent(OTHER))
    argv = ["bench", "sweep", str(path), "--results", str(results), "--quiet"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["skycache", *argv])
        assert main(argv) == 0
    store = ResultStore(results)
    run_experiment(load_sweep(other), Options(), store, show_progress=False)
    store.close()
    out = tmp / "rep"
    assert main(["report", "--results", str(results), "--out", str(out)]) == 0
    return path, results, out


def _stored(results, experiment="my-sweep"):
    store = ResultStore(results)
    rows = store.rows(experiment)
    store.close()
    return rows


def _table(md: str, title: str) -> list[dict[str, str]]:
    """The Markdown table under ``**title**`` as ``{header: cell}`` rows."""
    lines = md.split(f"**{title}**\n\n")[1].split("\n\n")[0].splitlines()
    headers = [h.strip() for h in lines[0].strip("|").split("|")]
    return [
        dict(zip(headers, (c.strip() for c in line.strip("|").split("|")), strict=True)) for line in lines[2:]
    ]


def _results(rows):
    """Per successful cold case: (cold row, throughput, feasible, time, from a warm case) of the better
    of it and its successful warm cases (feasible first, then throughput), the time of both solves
    where a warm case won."""
    out = []
    for cold in (r for r in rows if r.ok and "warm_of" not in r.params):
        warm = [r for r in rows if r.ok and r.params.get("warm_of") == cold.case_key]
        best = max([cold, *warm], key=lambda r: (bool(r.feasible), r.throughput_mbit))
        time_s = cold.time_total_s + (0.0 if best is cold else best.time_total_s)
        out.append((cold, best.throughput_mbit, bool(best.feasible), time_s, best is not cold))
    return out


def _expected(rows, run, point):
    """(mean, std or None, mean time, any infeasible, any warm) of one run's results at one point;
    None where the run has no case there."""
    mine = [res for res in _results(rows) if _run(res[0]) == run and case_point(res[0]) == point]
    if not mine:
        return None
    thr = [t for _, t, _, _, _ in mine]
    std = statistics.stdev(thr) if len(thr) > 1 else None
    return (
        statistics.fmean(thr),
        std,
        statistics.fmean(time_s for _, _, _, time_s, _ in mine),
        not all(feasible for _, _, feasible, _, _ in mine),
        any(warm for *_, warm in mine),
    )


def _run(r):
    return (r.algorithm, r.params["variant"])


def _runs(rows):
    """Column name -> run of every run stored (a warm case is its cold case's run, no column of its own)."""
    runs = dict.fromkeys(_run(r) for r in rows if "warm_of" not in r.params)
    return {a.upper() + ("" if v == "default" else f" [{v}]"): (a, v) for a, v in runs}


def _check_cell(text, time_text, expected):
    if expected is None:
        assert (text, time_text) == (NOT_RUN, NOT_RUN)
        return
    mean, std, time_s, infeasible, warm = expected
    assert text.endswith(WARM_MARK) is warm
    text = text.removesuffix(WARM_MARK)
    assert text.endswith(INFEASIBLE_MARK) is infeasible
    numbers = [float(v) for v in text.rstrip(INFEASIBLE_MARK).split(" ± ")]
    assert numbers[0] == pytest.approx(mean, abs=0.005)
    assert (len(numbers) == 2) is (std is not None)
    if std is not None:
        assert numbers[1] == pytest.approx(std, abs=0.005)
    assert float(time_text) == pytest.approx(time_s, rel=0.005)


def test_the_grid_point_read_from_each_case_is_the_point_it_was_built_at(sweep_run):
    path, results, _ = sweep_run
    built = {c.key: c for c in build_cases(load_sweep(path), Options())}
    rows = _stored(results)
    assert {r.case_key for r in rows if "warm_of" not in r.params} == set(built)
    for r in rows:
        case = built[r.params.get("warm_of", r.case_key)]  # a warm case: the point it solves again
        point = case.point if len(case.point) > 1 else ((case.x_name, case.x),)
        assert [a for a, _ in case_point(r)] == [a for a, _ in point]
        assert [v for _, v in case_point(r)] == pytest.approx([v for _, v in point], rel=1e-5)
    assert case_point(_stored(results, "other")[0]) == ()


def test_a_user_sweep_gets_a_section_whose_cells_are_the_stored_numbers(sweep_run):
    _, results, out = sweep_run
    md = (out / "REPORT.md").read_text()
    section = md.split("## Sweep `my-sweep` (full mode)")[1].split("\n## ")[0]
    assert "BCD vs GA over the demand S, two GA seeds. Sweep file `" in section
    rows = _stored(results)
    table = _table(section, "my-sweep: by-S")
    assert [r["S_Mbit"] for r in table] == ["10", "20"]
    runs = _runs([r for r in rows if r.params["panel"] == "by-S"])
    assert set(runs) == {"BCD", "GA", "GA [tau-max-0.9]"}
    assert list(table[0]) == ["S_Mbit", *(f"{k}{c}" for k in runs for c in (" [Mbit]", " time [s]"))]
    for line in table:
        for text, run in runs.items():
            expected = _expected(rows, run, (("S_Mbit", float(line["S_Mbit"])),))
            _check_cell(line[f"{text} [Mbit]"], line[f"{text} time [s]"], expected)
    assert "Seeds per run: BCD 1, GA 2, GA [tau-max-0.9] 2" in section
    # at 1 x 1 iterations a neighbour's BCD solution beats the cold one, so the harness warm-started
    # BCD: the winning warm value is in BCD's column, marked, and the note says what the mark means
    won = [res for res in _results(rows) if res[4]]
    assert won and all(res[0].algorithm == "bcd" for res in won)
    assert any(line["BCD [Mbit]"].endswith(WARM_MARK) for line in table) and WARM_NOTE in section
    assert "+warm" not in section.split("**my-sweep: by-S**")[1]
    png = out / "sweep-my-sweep-by-S.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "(sweep-my-sweep-by-S.png)" in section


def test_a_two_axis_grid_renders_a_row_per_point(sweep_run):
    _, results, out = sweep_run
    md = (out / "REPORT.md").read_text()
    table = _table(md, "my-sweep: S-and-PWPT")
    assert [(r["S_Mbit"], r["P_WPT_dB"]) for r in table] == [
        ("10", "36"),
        ("10", "40"),
        ("20", "36"),
        ("20", "40"),
    ]
    rows = [r for r in _stored(results) if r.params["panel"] == "S-and-PWPT"]
    for line in table:
        point = (("S_Mbit", float(line["S_Mbit"])), ("P_WPT_dB", float(line["P_WPT_dB"])))
        _check_cell(line["GA [Mbit]"], line["GA time [s]"], _expected(rows, ("ga", "default"), point))
    assert (out / "sweep-my-sweep-S-and-PWPT.png").is_file()


def test_a_sweep_without_its_file_is_rendered_from_its_cases(sweep_run):
    _, results, out = sweep_run
    md = (out / "REPORT.md").read_text()
    section = md.split("## Sweep `other` (full mode)")[1].split("\n## ")[0]
    assert "The sweep file is not found" in section
    (line,) = _table(section, "other: other")
    assert line["point"] == "single point" and NOT_RUN not in line.values()
    (row,) = _stored(results, "other")
    assert float(line["BCD [Mbit]"].rstrip(INFEASIBLE_MARK)) == pytest.approx(row.throughput_mbit, abs=0.005)
    assert not list(out.glob("sweep-other-*.png"))
    assert (
        f"- `my-sweep`: {len(_stored(results))} cases, full mode" in md
        and "- `other`: 1 cases, full mode" in md
    )
    assert "- `my-sweep` (full mode):" in md.split("## Consistency checks")[1]


def test_results_json_holds_the_sweeps_cases_and_tables(sweep_run):
    _, results, out = sweep_run
    data = json.loads((out / "results.json").read_text())
    assert set(data["experiments"]) == {"my-sweep", "other"}
    rows = _stored(results)
    assert {c["id"] for c in data["experiments"]["my-sweep"]["cases"]} == {r.id for r in rows}
    by_s, grid = data["tables"]["my-sweep"]
    assert (by_s["title"], grid["title"]) == ("my-sweep: by-S", "my-sweep: S-and-PWPT")
    for entry in by_s["data"]:
        point = tuple(entry["point"].items())
        for text, run in (("BCD", ("bcd", "default")), ("GA [tau-max-0.9]", ("ga", "tau-max-0.9"))):
            mean, std, _, _, warm = _expected(rows, run, point)
            got = entry["runs"][text]
            assert got["throughput_mbit"] == pytest.approx(mean, rel=1e-12)
            assert got["throughput_std_mbit"] == (None if std is None else pytest.approx(std, rel=1e-12))
            assert bool(got["warm_seeds"]) is warm


def test_report_experiment_keeps_only_the_named_experiments(sweep_run, tmp_path, capsys):
    _, results, _ = sweep_run
    out = tmp_path / "only"
    assert main(["report", "--results", str(results), "--out", str(out), "--experiment", "other"]) == 0
    md = (out / "REPORT.md").read_text()
    assert "## Sweep `other`" in md and "my-sweep" not in md
    assert set(json.loads((out / "results.json").read_text())["experiments"]) == {"other"}
    capsys.readouterr()
    assert main(["report", "--results", str(results), "--out", str(out), "--experiment", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--experiment 'nope': no case of it in" in err and "stored: my-sweep, other" in err
    assert err.count("\n") == 1
