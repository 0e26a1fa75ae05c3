"""The harness end to end on the numpy backend: quick experiments, resume, failures, the report.

Every solve here is real (GA, BCD and, when installed, DRL at ``--quick`` sizes: T = 5-6 s).
"""

import json
import sqlite3

import numpy as np
import pytest

from skycache.bench.experiments import EXPERIMENTS, FIGURES, Options, build_cases
from skycache.bench.harness import run_experiment
from skycache.bench.solvers import available_algorithms, source_fingerprint
from skycache.bench.store import ResultsFileError, ResultStore, decode_solution, encode_solution
from skycache import Scenario, Solution
from skycache.cli import main


class Interrupt(Exception):
    """Raised by the test hook to stop a run after k cases, like a Ctrl-C."""


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    """Every experiment run once with ``skycache bench all --quick`` into one results file."""
    path = tmp_path_factory.mktemp("bench") / "results.sqlite"
    assert (
        main(
            [
                "bench",
                "all",
                "--quick",
                "--backend",
                "numpy",
                "--device",
                "cpu",
                "--results",
                str(path),
                "--quiet",
            ]
        )
        == 0
    )
    return path


@pytest.fixture(scope="module")
def quick_report(quick_results, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "rep"
    assert main(["report", "--results", str(quick_results), "--out", str(out)]) == 0
    return out


def test_quick_run_stores_every_case_once_with_its_numbers(quick_results):
    store = ResultStore(quick_results)
    algos = available_algorithms()
    for name in EXPERIMENTS:
        expected = {
            c.key
            for c in build_cases(
                name,
                Options(
                    quick=True,
                    algorithms=algos if name == "algorithms" else tuple(a for a in algos if a != "drl"),
                ),
            )
        }
        rows = store.rows(name)
        assert {r["case_key"] for r in rows} == expected and len(rows) == len(expected)
        for r in rows:
            assert r.ok, r["error"]
            assert r["throughput_mbit"] > 0 and r["time_total_s"] > 0 and r["iterations"] >= 1
            assert r["versions"]["numpy"] and r["machine"]["cores"] >= 1 and r["backend"] == "numpy"
    reused = [r for r in store.rows() if r["reused_from"] is not None]
    assert reused, "identical solves of different experiments should be copied, not re-run"
    for r in reused:
        src = store.rows_by_id([r["reused_from"]])[0]
        assert src["solve_key"] == r["solve_key"] and src["throughput_mbit"] == r["throughput_mbit"]
    store.close()


def test_stored_throughput_is_the_numpy_reference_of_the_stored_solution(quick_results):
    store = ResultStore(quick_results)
    for r in store.rows("gpu-table", with_solution=True):
        sc = Scenario.from_dict(r["scenario"])
        s = r["solution"]
        from skycache.kernels.numpy_backend import evaluate

        ev = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
        assert r["throughput_mbit"] == pytest.approx(ev.throughput.sum() / 1e6, rel=1e-12)
        assert bool(r["feasible"]) == bool(ev.feasible.all())
    store.close()


def test_report_renders_every_table_and_plot(quick_report):
    md = (quick_report / "REPORT.md").read_text()
    for title in (
        "BCD: running time with/without GPU",
        "GA: running time with/without GPU",
        "BCD: running time vs number of UAVs",
        "GA: running time vs number of UAVs",
        "Total throughput and computational time",
        "Ablation: the tau cap",
        "Verdict",
        "Machine, devices, versions",
    ):
        assert title in md
    for name in [*FIGURES, "fig_runtime_vs_T"]:
        png = quick_report / f"{name}.png"
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"({name}.png)" in md
    trajectories = sorted(quick_report.glob("traj-*.png"))
    assert {p.name.split("-")[1] for p in trajectories} >= {"gpu", "uav", "algorithms", "figures"}
    data = json.loads((quick_report / "results.json").read_text())
    assert set(data["experiments"]) == set(EXPERIMENTS)
    assert {t["title"].split(":")[0] for t in data["tables"]["gpu-table"]} == {"BCD", "GA"}


def test_report_numbers_come_from_the_results_file(quick_results, tmp_path):
    copy = tmp_path / "edited.sqlite"
    copy.write_bytes(quick_results.read_bytes())
    db = sqlite3.connect(copy)
    with db:
        db.execute(
            "UPDATE cases SET throughput_mbit = 123.456, time_total_s = 7.891 "
            "WHERE experiment = 'gpu-table' AND algorithm = 'bcd'"
        )
    db.close()
    assert main(["report", "--results", str(copy), "--out", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "REPORT.md").read_text()
    bcd_gpu = md.split("**BCD: running time with/without GPU")[1].split("**GA:")[0]
    assert bcd_gpu.count("| 7.89 |") == 2 and bcd_gpu.count("123.46") == 2
    data = json.loads((tmp_path / "r" / "results.json").read_text())
    cells = data["tables"]["gpu-table"][0]["data"]
    assert [c["ours"]["numpy/cpu"]["time_s"] for c in cells] == [7.891, 7.891]


def test_resume_after_an_interrupt_runs_exactly_the_remaining_cases(tmp_path):
    store = ResultStore(tmp_path / "r.sqlite")
    options = Options(quick=True, algorithms=("bcd", "ga"))
    cases = build_cases("gpu-table", options)
    k = 2
    ran: list[str] = []

    def stop_after_k(case, values):
        ran.append(case.key)
        if len(ran) == k:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_experiment("gpu-table", options, store, show_progress=False, after_case=stop_after_k)
    assert store.finished_keys("gpu-table") == {c.key for c in cases[:k]}
    second: list[str] = []
    log = run_experiment(
        "gpu-table",
        options,
        store,
        show_progress=False,
        after_case=lambda case, values: second.append(case.key),
    )
    assert second == [c.key for c in cases[k:]]
    assert log.skipped == [c.key for c in cases[:k]] and log.solved == second and not log.failed
    rows = store.rows("gpu-table")
    assert len(rows) == len(cases) and len({r["case_key"] for r in rows}) == len(cases)
    third = run_experiment("gpu-table", options, store, show_progress=False)
    assert third.solved == [] and len(third.skipped) == len(cases)
    store.close()


def test_a_failing_case_is_stored_with_its_error_and_the_run_goes_on(tmp_path):
    store = ResultStore(tmp_path / "r.sqlite")
    bad = Options(
        quick=True, algorithms=("bcd", "ga"), ga_population=3
    )  # GAConfig: population must be even >= 4
    log = run_experiment("gpu-table", bad, store, show_progress=False)
    rows = {r["algorithm"]: r for r in store.rows("gpu-table")}
    assert len(log.failed) == 2 and len(log.solved) == 2
    assert rows["ga"]["status"] == "failed" and "population" in rows["ga"]["error"]
    assert rows["ga"]["throughput_mbit"] is None and rows["bcd"].ok
    again = run_experiment("gpu-table", bad, store, show_progress=False)
    assert again.failed == [] and len(again.skipped) == 4
    retried = run_experiment("gpu-table", bad, store, show_progress=False, retry_failed=True)
    assert len(retried.failed) == 2 and len(retried.skipped) == 2 and len(store.rows("gpu-table")) == 4
    assert main(["report", "--results", str(tmp_path / "r.sqlite"), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "REPORT.md").read_text()
    assert "## Failed cases" in md and "failed (1)" in md
    store.close()


def test_rerun_stale_resolves_only_cases_of_changed_solver_code(tmp_path):
    path = tmp_path / "r.sqlite"
    store = ResultStore(path)
    options = Options(quick=True, algorithms=("bcd", "ga"))
    first = run_experiment("gpu-table", options, store, show_progress=False)
    assert len(first.solved) == 4
    assert {r["source"] for r in store.rows() if r["algorithm"] == "ga"} == {
        source_fingerprint("ga", "numpy")
    }
    with store.db:  # as if the BCD code had changed since these cases were solved
        store.db.execute("UPDATE cases SET source = 'older-code' WHERE algorithm = 'bcd'")
    plain = run_experiment("gpu-table", options, store, show_progress=False)
    assert plain.solved == [] and len(plain.skipped) == 4
    stale = run_experiment("gpu-table", options, store, show_progress=False, rerun_stale=True)
    bcd_keys = [c.key for c in build_cases("gpu-table", options) if c.algorithm == "bcd"]
    assert stale.solved == bcd_keys and len(stale.skipped) == 2
    assert {r["source"] for r in store.rows()} == {
        source_fingerprint("bcd", "numpy"),
        source_fingerprint("ga", "numpy"),
    }
    store.close()


def test_solution_blob_round_trips_exactly():
    rng = np.random.default_rng(0)
    sol = Solution(
        q=rng.random((2, 5, 3)), tau=rng.random((2, 4)), Pu=rng.random((2, 4)), Ps=rng.random((2, 4))
    )
    back = decode_solution(encode_solution(sol))
    for name in ("q", "tau", "Pu", "Ps"):
        assert np.array_equal(getattr(back, name), getattr(sol, name))


def test_a_file_that_is_not_a_results_database_is_refused(tmp_path):
    path = tmp_path / "junk.sqlite"
    path.write_text("not a database at all" * 50)
    with pytest.raises(ResultsFileError, match="not a SQLite database"):
        ResultStore(path)


def test_pytest_benchmark_json_renders_as_a_table(tmp_path, capsys):
    bench = {
        "machine_info": {"node": "box", "processor": "x86_64", "cpu": {"brand_raw": "Some CPU"}},
        "datetime": "2026-12-14T00:00:00",
        "benchmarks": [
            {
                "group": "end-to-end",
                "name": "test_bench_solve[numpy-ga]",
                "params": {"algorithm": "ga"},
                "stats": {"mean": 1.25, "stddev": 0.5, "min": 0.75, "max": 1.75, "median": 1.25, "rounds": 2},
                "extra_info": {"backend": "numpy", "device": "cpu", "scenario": {"M": 2, "N": 20}},
            }
        ],
    }
    path = tmp_path / "b.json"
    path.write_text(json.dumps(bench))
    assert main(["report", "--benchmarks", str(path), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "REPORT.md").read_text()
    assert "pytest-benchmark group `end-to-end`" in md
    assert "| `test_bench_solve[numpy-ga]` | 1.25 | 0.5 | 0.75 | 2 | numpy | cpu | 2 | 20 |" in md


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["report", "--results", "missing.sqlite"], "results file 'missing.sqlite' does not exist"),
        (["report", "--benchmarks", "missing.json"], "benchmark file 'missing.json' does not exist"),
        (
            ["bench", "gpu-table", "--quick", "--backend", "nosuch", "--device", "cpu"],
            "unknown backend 'nosuch'",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
