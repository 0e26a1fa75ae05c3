"""The harness end to end on the numpy backend: quick experiments, resume, failures, the report, and the
results file itself (foreign or damaged files, earlier files, claims shared by concurrent processes).

Every solve here is real (GA, BCD and, when installed, DRL at ``--quick`` sizes: T = 5-6 s).
"""

import dataclasses
import hashlib
import json
import lzma
import re
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.bench.harness import store as store_module
from skycache.bench.harness import tasks
from skycache.bench.harness.experiments import EXPERIMENTS, FIGURES, Options, build_cases
from skycache.bench.harness.fingerprint import source_fingerprint
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.solve_case import available_algorithms
from skycache.bench.harness.store import (
    APPLICATION_ID,
    BUSY,
    CLAIMED,
    SCHEMA_VERSION,
    ResultsFileError,
    ResultStore,
    Row,
    decode_solution,
    encode_solution,
)
from skycache.cli import main
from skycache.errors import ConfigError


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
        assert {r.case_key for r in rows} == expected and len(rows) == len(expected)
        for r in rows:
            assert r.ok, r.error
            assert r.throughput_mbit > 0 and r.time_total_s > 0 and r.iterations >= 1
            assert r.versions["numpy"] and r.machine["cores"] >= 1 and r.backend == "numpy"
    reused = [r for r in store.rows() if r.reused_from is not None]
    assert reused, "identical solves of different experiments should be copied, not re-run"
    for r in reused:
        src = store.rows_by_id([r.reused_from])[0]
        assert src.solve_key == r.solve_key and src.throughput_mbit == r.throughput_mbit
    store.close()


def test_stored_throughput_is_the_numpy_reference_of_the_stored_solution(quick_results):
    store = ResultStore(quick_results)
    for r in store.rows("gpu-table", with_solution=True):
        sc = Scenario.from_dict(r.scenario)
        s = r.solution
        from skycache.kernels.numpy_backend import evaluate

        ev = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
        assert r.throughput_mbit == pytest.approx(ev.throughput.sum() / 1e6, rel=1e-12)
        assert bool(r.feasible) == bool(ev.feasible.all())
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
    assert len(rows) == len(cases) and len({r.case_key for r in rows}) == len(cases)
    third = run_experiment("gpu-table", options, store, show_progress=False)
    assert third.solved == [] and len(third.skipped) == len(cases)
    store.close()


def test_a_failing_case_is_stored_with_its_error_and_the_run_goes_on(tmp_path):
    store = ResultStore(tmp_path / "r.sqlite")
    # the paper preset (E0 = 0, flight energy in J) admits no feasible GA initial population: the GA raises
    bad = Options(quick=True, algorithms=("bcd", "ga"), preset="paper")
    with pytest.raises(
        ConfigError, match="population = 3"
    ):  # a setting no case can use: refused before the run
        run_experiment(
            "gpu-table", Options(quick=True, config={"ga": {"population": 3}}), store, show_progress=False
        )
    log = run_experiment("gpu-table", bad, store, show_progress=False)
    rows = {r.algorithm: r for r in store.rows("gpu-table")}
    assert len(log.failed) == 2 and len(log.solved) == 2
    assert rows["ga"].status == "failed" and rows["ga"].error.startswith("InfeasibleError: GA initialisation")
    assert rows["ga"].throughput_mbit is None and rows["bcd"].ok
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
    assert {r.source for r in store.rows() if r.algorithm == "ga"} == {source_fingerprint("ga", "numpy")}
    with store.db:  # as if the BCD code had changed since these cases were solved
        store.db.execute("UPDATE cases SET source = 'older-code' WHERE algorithm = 'bcd'")
    plain = run_experiment("gpu-table", options, store, show_progress=False)
    assert plain.solved == [] and len(plain.skipped) == 4
    stale = run_experiment("gpu-table", options, store, show_progress=False, rerun_stale=True)
    bcd_keys = [c.key for c in build_cases("gpu-table", options) if c.algorithm == "bcd"]
    assert stale.solved == bcd_keys and len(stale.skipped) == 2
    assert {r.source for r in store.rows()} == {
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


def test_a_stored_row_has_one_typed_attribute_per_column():
    assert [f.name for f in dataclasses.fields(Row)] == ["id", *store_module._COLUMNS]
    row = Row.from_columns(3, {"status": "ok", "throughput_mbit": 1.5})
    assert row.ok and row.id == 3 and row.throughput_mbit == 1.5 and row.error is None
    assert list(row.columns()) == list(store_module._COLUMNS)
    with pytest.raises(KeyError, match="no column 'nope'"):
        Row.from_columns(1, {"nope": 1})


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


# ---------------------------------------------------------------------- the file itself: foreign, damaged, legacy
BENCH_QUICK = ["bench", "gpu-table", "--quick", "--backend", "numpy", "--device", "cpu", "--quiet"]


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _foreign(path, application_id=0):
    db = sqlite3.connect(path)
    with db:
        db.execute("CREATE TABLE users (name TEXT)")
        db.execute("INSERT INTO users VALUES ('ada')")
        db.execute(f"PRAGMA application_id = {application_id}")
    db.close()
    return path


@pytest.mark.parametrize(
    ("app_id", "found"), [(0, "tables users"), (0x4D504246, "application id 0x4d504246")]
)
def test_a_foreign_sqlite_file_is_refused_in_one_line_and_left_untouched(tmp_path, capsys, app_id, found):
    path = _foreign(tmp_path / "other.sqlite", app_id)
    before = _sha(path)
    line = (
        f"skycache: error: results file {str(path)!r} is not a skycache results file ({found}); "
        "skycache writes nothing into it\n"
    )
    for argv in (
        [*BENCH_QUICK, "--results", str(path)],
        ["report", "--results", str(path), "--out", str(tmp_path / "r")],
    ):
        assert main(argv) == 2
        assert capsys.readouterr().err == line
    assert _sha(path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["other.sqlite"]
    db = sqlite3.connect(path)
    assert [r[0] for r in db.execute("SELECT name FROM sqlite_master")] == ["users"]
    db.close()


def test_a_damaged_results_file_is_one_line(quick_results, tmp_path, capsys):
    data = quick_results.read_bytes()
    truncated = tmp_path / "half.sqlite"
    truncated.write_bytes(data[: len(data) // 2])
    garbled = bytearray(data)
    garbled[4 * 4096 : 6 * 4096] = bytes(range(256)) * 32
    (tmp_path / "garbled.sqlite").write_bytes(bytes(garbled))
    for path in (truncated, tmp_path / "garbled.sqlite"):
        assert main(["report", "--results", str(path), "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert (
            err.startswith(f"skycache: error: results file {str(path)!r} is damaged (")
            and err.count("\n") == 1
        )
        assert "Traceback" not in err and "DatabaseError" not in err


def test_a_compressed_results_file_is_read_in_memory_and_refuses_writes(tmp_path):
    plain = tmp_path / "r.sqlite"
    store = ResultStore(plain)
    store.record_run("gpu-table", {"seeds": 1}, "2026-12-22T00:00:00", "2026-12-22T00:00:01", 1.0, {"ok": 0})
    store.close()
    packed = tmp_path / "r.sqlite.xz"
    packed.write_bytes(lzma.compress(plain.read_bytes()))
    before = _sha(packed)
    store = ResultStore(packed)
    assert [r["experiment"] for r in store.runs()] == ["gpu-table"] and store.claims() == []
    store.release_claims()  # nothing to drop, nothing written
    with pytest.raises(ResultsFileError, match=r"is compressed and read-only: unpack it first \(xz -dk "):
        store.claim("gpu-table", "k")
    store.close()
    assert _sha(packed) == before
    damaged = tmp_path / "bad.sqlite.xz"
    damaged.write_bytes(packed.read_bytes()[:40])
    with pytest.raises(ResultsFileError, match="is not an xz file or is damaged"):
        ResultStore(damaged)
    with pytest.raises(ResultsFileError, match="does not exist"):
        ResultStore(tmp_path / "absent.sqlite.xz")


def test_an_earlier_skycache_file_is_read_unchanged_and_upgraded_on_first_write(tmp_path):
    path = tmp_path / "v1.sqlite"  # a results file of the first schema: no application id, no claims table
    path.write_bytes(
        lzma.decompress(
            (Path(__file__).parents[1] / "reports" / "cpu-2026-12-14" / "results.sqlite.xz").read_bytes()
        )
    )
    before = _sha(path)
    store = ResultStore(path)
    rows = len(store.rows())
    assert rows > 0 and store.runs() and store.claims() == []
    store.close()
    assert _sha(path) == before  # reading an earlier file changes nothing (a committed report stays as it is)
    store = ResultStore(path)
    assert store.claim("gpu-table", "k") == CLAIMED
    assert store.db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert store.db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert store.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert [c["case_key"] for c in store.claims()] == ["k"] and len(store.rows()) == rows
    store.close()


def test_a_fresh_file_is_marked_as_skycache_and_in_wal_mode(tmp_path):
    store = ResultStore(tmp_path / "new" / "r.sqlite")
    assert store.db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID == 0x534B5943
    assert store.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    store.close()
    with pytest.raises(ResultsFileError, match="does not exist"):
        ResultStore(tmp_path / "absent.sqlite", create=False)
    (tmp_path / "zero.sqlite").write_bytes(b"")
    with pytest.raises(ResultsFileError, match="is empty: it holds no skycache results"):
        ResultStore(tmp_path / "zero.sqlite", create=False)
    assert (tmp_path / "zero.sqlite").read_bytes() == b"" and not (tmp_path / "absent.sqlite").exists()


# ---------------------------------------------------------------------- claims
def _insert_claim(store, key, host, pid, started):
    with store.db:
        store.db.execute(
            "INSERT OR REPLACE INTO claims VALUES ('e', ?, ?, ?, ?, 'token', 'then')",
            (key, host, pid, started),
        )


def test_claims_respect_live_owners_and_take_over_those_that_are_gone(tmp_path):
    path = tmp_path / "r.sqlite"
    mine, other = ResultStore(path), ResultStore(path)
    host, me = socket.gethostname(), mine.owner
    assert mine.claim("e", "a") == CLAIMED and mine.claim("e", "a") == CLAIMED  # ours already
    assert other.claim("e", "a") == BUSY  # held by a live owner (another store of this very process)
    _insert_claim(mine, "remote", "some-other-host", 1, None)
    assert other.claim("e", "remote") == BUSY  # another machine's process cannot be checked: left alone
    exited = subprocess.Popen([sys.executable, "-c", "pass"])
    exited.wait()
    _insert_claim(mine, "dead", host, exited.pid, None)
    assert other.claim("e", "dead") == CLAIMED
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])  # exits, and stays a zombie until wait()
    deadline = time.monotonic() + 60
    while _state(zombie.pid) != "Z" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _state(zombie.pid) == "Z"
    _insert_claim(mine, "zombie", host, zombie.pid, None)
    assert other.claim("e", "zombie") == CLAIMED
    zombie.wait()
    _insert_claim(mine, "reused", host, me.pid, (me.started or 0) + 1)  # our pid, but another start time
    assert other.claim("e", "reused") == CLAIMED
    assert {(c["case_key"], c["pid"]) for c in other.claims()} >= {("dead", me.pid), ("reused", me.pid)}
    other.release_claims()
    assert [c["case_key"] for c in other.claims()] == ["a", "remote"]
    mine.close()
    other.close()


def _state(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return None


def test_run_leaves_a_case_claimed_elsewhere_and_skips_one_stored_meanwhile(tmp_path):
    path = tmp_path / "r.sqlite"
    store, other = ResultStore(path), ResultStore(path)
    options = Options(quick=True, algorithms=("ga",), T_values=(5.0, 6.0, 7.0))
    cases = build_cases("gpu-table", options)
    assert other.claim("gpu-table", cases[0].key) == CLAIMED

    def other_finishes_case_2(case, values):  # another process stores case 2 while we solve case 1
        if case.key == cases[1].key:
            other.record({**values, "case_key": cases[2].key})

    log = run_experiment("gpu-table", options, store, show_progress=False, after_case=other_finishes_case_2)
    assert log.claimed == [cases[0].key] and log.solved == [cases[1].key] and log.skipped == [cases[2].key]
    assert [c["case_key"] for c in store.claims()] == [cases[0].key]  # our own claims are gone
    other.release_claims()
    again = run_experiment("gpu-table", options, store, show_progress=False)
    assert again.solved == [cases[0].key] and store.claims() == []
    assert store.runs()[-1]["counts"]["solved"] == 1
    store.close()
    other.close()


def test_two_bench_processes_on_one_file_solve_every_case_exactly_once(tmp_path):
    path = tmp_path / "shared.sqlite"
    argv = [
        sys.executable,
        "-m",
        "skycache",
        *BENCH_QUICK,
        "--T",
        "5",
        "--T",
        "6",
        "--T",
        "7",
        "--algorithm",
        "bcd",
        "--algorithm",
        "ga",
        "--results",
        str(path),
    ]
    procs = [
        subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    cases = build_cases("gpu-table", Options(quick=True, algorithms=("bcd", "ga"), T_values=(5.0, 6.0, 7.0)))
    solved = [int(re.search(r"(\d+) solved", out).group(1)) for out, _ in outputs]
    store = ResultStore(path)
    rows = store.rows("gpu-table")
    assert sorted(r.case_key for r in rows) == sorted(c.key for c in cases) and all(r.ok for r in rows)
    assert sum(solved) == len(cases) == 6  # no case solved twice, none left out
    assert sorted(r["counts"]["solved"] for r in store.runs()) == sorted(solved) and store.claims() == []
    store.close()


# ---------------------------------------------------------------------- exit status and option values
def test_bench_exits_1_when_a_case_failed(tmp_path, capsys, monkeypatch):
    def broken(case, progress=None):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(tasks, "solve_case", broken)
    path = tmp_path / "r.sqlite"
    assert main([*BENCH_QUICK, "--algorithm", "ga", "--results", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "2 failed" in out and err.startswith("skycache: 2 cases failed (stored with their errors;")
    store = ResultStore(path)
    assert [r.error for r in store.rows()] == ["RuntimeError: solver crashed"] * 2
    store.close()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--ga-population", "7"], "--ga-population 7: must be an even integer"),
        (["--seeds", "-1"], "--seeds must be an integer >= 1 (GA/DRL seeds 0..SEEDS-1), got -1"),
        (["--seeds", "0"], "--seeds must be an integer >= 1"),
        (["--bcd-max-outer", "0"], "--bcd-max-outer must be an integer >= 1, got 0"),
        (["--T", "-5"], "parameter 'T' must be > 0"),
        (["--algorithm", "drl"], "the options select no case"),
    ],
)
def test_option_values_that_no_case_can_use_are_errors_before_the_file_exists(
    tmp_path, capsys, extra, message
):
    path = tmp_path / "r.sqlite"
    assert main([*BENCH_QUICK, "--results", str(path), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not path.exists()
