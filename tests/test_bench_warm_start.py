"""Warm starts along a sweep (bench/harness/warm_start.py): a grid point solved again from a neighbour's better
solution, decided after the cold cases, stored once, switched by the sweep file and the command line.

Every solve is a real BCD at T = 5 s with two outer and two inner iterations. Under the paper's
acceptance (one start, the authors' initial point) the cold result at P_WPT = 40 dBW is below the
solution of 38 dBW evaluated at 40 dBW (a larger P_WPT only relaxes (29d)), so that point gets a warm case.
"""

from __future__ import annotations

import pickle
import textwrap
from pathlib import Path

import numpy as np
import pytest

from skycache.bench.harness.executors import make_executor
from skycache.bench.harness.experiments import Options, build_cases
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.store import ResultStore
from skycache.bench.harness.sweep_file import SweepError, load_sweep
from skycache.bench.harness.warm_start import RTOL, WarmCase, warm_cases, warm_enabled
from skycache.cli import main
from skycache.errors import ConfigError
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.nlp.solver import fixed_by_scheme
from skycache.schemes import make_scheme
from skycache.solution import Solution
from skycache.solvers import solve

SWEEP = """
name = "warm"
algorithms = ["bcd"]
[grid]
P_WPT_dB = [38, 40]
[fixed]
T = 5.0
S_Mbit = 10
[config.bcd]
max_outer = 2
max_inner = 2
workers = 1
acceptance = "{acceptance}"
"""


def _file(tmp_path: Path, text: str, name: str = "warm.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _at(case, solution: Solution) -> tuple[bool, float]:
    """(feasible, total throughput [Mbit]) of ``solution`` on the applied scheme of ``case`` (numpy float64)."""
    scheme = make_scheme(case.scenario(), case.scheme, case.H)
    judged = evaluate_solution(scheme.scenario, fixed_by_scheme(scheme, solution))
    return bool(np.all(judged.feasible)), float(judged.throughput.sum()) / 1e6


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper-acceptance sweep run once: (sweep, cases, store path, log)."""
    folder = tmp_path_factory.mktemp("warm")
    sweep = load_sweep(_file(folder, SWEEP.format(acceptance="paper")))
    path = folder / "r.sqlite"
    store = ResultStore(path)
    log = run_experiment(sweep, Options(), store, show_progress=False)
    store.close()
    return sweep, build_cases(sweep, Options()), path, log


def test_a_better_neighbour_creates_one_warm_case_at_least_as_good(paper):
    _, (low, high), path, log = paper
    store = ResultStore(path)
    rows = {r.case_key: r for r in store.rows(with_solution=True)}
    store.close()
    assert len(rows) == 3 and len(log.warm) == 1 and len(log.solved) == 3 and not log.failed
    cold_low, cold_high = rows[low.key], rows[high.key]
    feasible, start_value = _at(high, cold_low.solution)
    assert feasible and start_value > cold_high.throughput_mbit * (1 + RTOL)  # cold: not monotone
    (warm,) = [r for r in rows.values() if r.variant == "default+warm"]
    assert warm.case_key == log.warm[0] and warm.status == "ok" and warm.feasible == 1
    assert warm.params["warm_of"] == high.key and warm.info["warm_from"] == [low.key]
    assert warm.info["warm_of"] == high.key and warm.params["x"] == high.x
    assert warm.scenario == cold_high.scenario and warm.solve_key != cold_high.solve_key
    assert _at(high, warm.solution) == (True, pytest.approx(warm.throughput_mbit, rel=1e-12))
    assert warm.throughput_mbit >= start_value - 1e-9 > cold_high.throughput_mbit
    # the warmed 40 dBW point does not start 38 dBW better than its own result (else a second pass case)
    feasible, back = _at(low, warm.solution)
    assert not (feasible and back > cold_low.throughput_mbit * (1 + RTOL))


def test_a_rerun_resumes_without_solving_anything_twice(paper):
    sweep, cases, path, first = paper
    store = ResultStore(path)
    before = store.rows()
    log = run_experiment(sweep, Options(), store, show_progress=False)
    after = store.rows()
    store.close()
    assert not log.solved and not log.reused and not log.failed and not log.warm
    assert sorted(log.skipped) == sorted(c.key for c in cases) and log.total == 2
    assert [(r.id, r.case_key) for r in after] == [(r.id, r.case_key) for r in before]
    assert first.warm[0] in {r.case_key for r in after}


def test_warm_cases_pickle_and_run_the_same_on_worker_processes(paper, tmp_path):
    sweep, (low, high), path, _ = paper
    serial = ResultStore(path)
    (warm,) = warm_cases([low, high], serial, [r for r in serial.rows() if r.variant == "default"])
    expected = {r.case_key: r.throughput_mbit for r in serial.rows()}
    serial.close()
    copy = pickle.loads(pickle.dumps(warm))
    assert isinstance(copy, WarmCase) and (copy.key, copy.solve_key) == (warm.key, warm.solve_key)
    assert np.array_equal(copy.starts[0].q, warm.starts[0].q) and warm.key in expected
    store = ResultStore(tmp_path / "pool.sqlite")
    with make_executor(jobs=2) as pool:
        log = run_experiment(sweep, Options(), store, show_progress=False, executor=pool)
    got = {r.case_key: r.throughput_mbit for r in store.rows()}
    store.close()
    assert log.warm == [warm.key] and got == pytest.approx(expected, rel=1e-12)


def test_no_warm_case_when_no_neighbour_improves(tmp_path):
    sweep = load_sweep(_file(tmp_path, SWEEP.format(acceptance="monotone")))
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(sweep, Options(), store, show_progress=False)
    rows = store.rows(with_solution=True)
    store.close()
    low, high = build_cases(sweep, Options())
    by_key = {r.case_key: r for r in rows}
    for p, q in ((low, high), (high, low)):  # the rule, by the numpy reference: no neighbour beats p
        feasible, value = _at(p, by_key[q.key].solution)
        assert not (feasible and value > by_key[p.key].throughput_mbit * (1 + RTOL))
    assert not log.warm and len(rows) == 2 and {r.variant for r in rows} == {"default"}


def test_a_T_sweep_has_no_transferable_neighbour(tmp_path):
    text = SWEEP.format(acceptance="paper").replace("P_WPT_dB = [38, 40]", "T = [4.0, 5.0]")
    sweep = load_sweep(_file(tmp_path, text.replace("T = 5.0", "P_WPT_dB = 40")))
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(sweep, Options(), store, show_progress=False)
    rows = store.rows()
    store.close()
    assert [r.scenario["T"] for r in rows] == [4.0, 5.0] and not log.warm and len(rows) == 2


@pytest.mark.parametrize(
    ("flag", "key", "warm"),
    [("--no-warm-start", None, 0), (None, "false", 0), ("--warm-start", "false", 1)],
)
def test_the_command_line_overrides_the_sweep_files_warm_start(tmp_path, capsys, flag, key, warm):
    text = SWEEP.format(acceptance="paper")
    if key is not None:
        text = f"warm_start = {key}\n" + text
    path, results = _file(tmp_path, text), tmp_path / "r.sqlite"
    argv = ["bench", "sweep", str(path), "--results", str(results), "--quiet", *([flag] if flag else [])]
    assert main(argv) == 0
    shown = " (1 of them warm-started)" if warm else ""
    assert f"warm: {2 + warm} cases{shown}: {2 + warm} solved" in capsys.readouterr().out
    store = ResultStore(results)
    variants = [r.variant for r in store.rows()]
    store.close()
    assert variants.count("default+warm") == warm and variants.count("default") == 2


def test_dry_run_says_warm_cases_are_decided_after_the_cold_ones(tmp_path, capsys):
    path = _file(tmp_path, SWEEP.format(acceptance="paper"))
    argv = ["bench", "sweep", str(path), "--results", str(tmp_path / "r.sqlite"), "--dry-run"]
    assert main(argv) == 0
    assert "warm starts on for 2 BCD/NLP cases: their warm cases are decided after" in capsys.readouterr().out
    assert main([*argv, "--no-warm-start"]) == 0
    assert "warm starts" not in capsys.readouterr().out


def test_a_bad_warm_start_value_is_a_one_line_error(tmp_path):
    path = _file(
        tmp_path,
        """
        algorithms = ["bcd"]
        [[panels]]
        name = "pw"
        warm_start = "yes"
        [panels.grid]
        P_WPT_dB = [38, 40]
        """,
    )
    with pytest.raises(SweepError) as err:
        load_sweep(path)
    assert str(err.value) == (
        f"sweep file {str(path)!r}, [[panels]] 'pw', key 'warm_start': must be true or false, got 'yes'"
    )


def test_starts_for_a_solver_without_them_name_those_that_take_them(short_scenario):
    scheme = make_scheme(short_scenario, "com")
    with pytest.raises(ConfigError, match="solver 'ga' takes no start points; solvers that do: bcd, nlp"):
        solve("ga", scheme, starts=[Solution.initial(scheme.scenario)])


def test_quick_runs_make_warm_cases_only_when_asked(tmp_path):
    sweep = load_sweep(_file(tmp_path, SWEEP.format(acceptance="paper")))
    quick, full = build_cases(sweep, Options(quick=True)), build_cases(sweep, Options())
    assert [warm_enabled(c, sweep, None) for c in quick + full] == [False, False, True, True]
    assert all(warm_enabled(c, sweep, True) for c in quick)
    assert not any(warm_enabled(c, sweep, False) for c in full)
