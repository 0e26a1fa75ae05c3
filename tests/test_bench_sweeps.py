"""Sweep files (bench/harness/sweep_file.py, bench/harness/experiments.py, ``skycache bench sweep FILE``): the format, the
cases a grid expands into, scenario options on top of a sweep, one-line errors, dry runs, GA batches."""

from __future__ import annotations

import math
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from skycache.bench.harness.experiments import EXPERIMENTS, EXTRA_EXPERIMENTS, Options, build_cases
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.store import ResultStore
from skycache.bench.harness.sweep_file import load_sweep, shipped_names, shipped_sweep
from skycache.bench.harness.tasks import plan_tasks
from skycache.cli import main
from skycache.scenario import Scenario

ROOT = Path(__file__).parents[1]
GRID = """
name = "my-sweep"
algorithms = ["bcd", "ga"]
schemes = ["com", "3d-op"]
seeds = 2
H = 6.0
[grid]
T = [4.0, 5.0]
P_WPT_dB = [36, 40]
[fixed]
S_Mbit = 10
c_r = 0.5
[config.ga]
population = 8
max_generations = 3
[config.bcd]
max_outer = 1
max_inner = 1
workers = 1
"""


def _file(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_grid_expands_into_every_point_algorithm_scheme_and_seed(tmp_path):
    sweep = load_sweep(_file(tmp_path, GRID))
    cases = build_cases(sweep, Options())
    # 2 T x 2 P_WPT points; BCD (no seed option: once) and GA (seeds 0, 1), each under 2 schemes
    assert len(cases) == 4 * (1 + 2) * 2 and len({c.key for c in cases}) == len(cases)
    first = cases[0]
    assert (first.experiment, first.panel, first.x_name, first.x, first.H) == (
        "my-sweep",
        "my-sweep",
        "T",
        4.0,
        6.0,
    )
    assert first.overrides == {"S": 10e6, "c_r": 0.5, "T": 4.0, "P_WPT": pytest.approx(10**3.6)}
    assert [(c.x, c.point[1][1]) for c in cases[::6]] == [(4.0, 36.0), (4.0, 40.0), (5.0, 36.0), (5.0, 40.0)]
    assert [(c.algorithm, c.scheme, c.seed) for c in cases[:6]] == [
        ("bcd", "com", 0),
        ("bcd", "3d-op", 0),
        ("ga", "com", 0),
        ("ga", "com", 1),
        ("ga", "3d-op", 0),
        ("ga", "3d-op", 1),
    ]
    assert {c.algorithm: c.config for c in cases} == {
        "bcd": {"max_inner": 1, "max_outer": 1, "workers": 1},
        "ga": {"max_generations": 3, "population": 8},
    }
    sc = cases[-1].scenario()
    assert (sc.T, sc.P_WPT, sc.S, sc.c_r) == (5.0, 1e4, 10e6, 0.5)
    assert "T=5 P_WPT_dB=40 ga 3D+OP numpy/cpu seed 1" in cases[-1].label


def test_command_options_apply_on_top_of_a_sweep(tmp_path):
    sweep = load_sweep(_file(tmp_path, GRID))
    quick = build_cases(sweep, Options(quick=True, seeds=1, algorithms=("ga",)))
    assert {(c.scenario().T, c.seed) for c in quick} == {(5.0, 0), (6.0, 0)}  # QUICK_T by position
    assert {round(c.overrides["S"] / c.overrides["T"]) for c in quick} == {
        round(10e6 / 4.0),
        round(10e6 / 5.0),
    }
    assert all(c.config == {"max_generations": 3, "population": 8} for c in quick)  # the file's settings win
    overridden = build_cases(
        sweep, Options(scenario_overrides={"Vmax": 15.0}, config={"ga": {"population": 10}})
    )
    assert {c.scenario().Vmax for c in overridden} == {15.0}
    assert {c.config.get("population") for c in overridden if c.algorithm == "ga"} == {10}
    with pytest.raises(ValueError, match="--set c_r conflicts with sweep 'my-sweep', panel 'my-sweep'"):
        build_cases(sweep, Options(scenario_overrides={"c_r": 0.2}))
    base = Scenario.preset("reference", Vmax=12.0).to_dict()
    from_file = build_cases(sweep, Options(base=base, preset="file mine.toml"))
    assert {c.scenario().Vmax for c in from_file} == {12.0} and from_file[0].params()["base"] == base
    assert from_file[0].key != build_cases(sweep, Options())[0].key


def test_a_shipped_experiment_run_as_a_sweep_file_is_the_same_experiment(tmp_path):
    copy = tmp_path / "figures.toml"
    copy.write_text((ROOT / "bench" / "sweeps" / "figures.toml").read_text())
    options = Options(quick=True)
    assert [c.key for c in build_cases(load_sweep(copy), options)] == [
        c.key for c in build_cases("figures", options)
    ]
    assert set(shipped_names()) == set(EXPERIMENTS) | set(EXTRA_EXPERIMENTS)
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "skycache.bench.sweeps" in setuptools["packages"]  # shipped in the wheel
    assert "*.toml" in setuptools["package-data"]["skycache.bench.sweeps"]
    assert shipped_sweep("uav-table").panels[0].grid[0].quick == (2, 3)


BAD = [
    ("nme = 'x'\nalgorithms = ['ga']", "key 'nme': unknown key; allowed: name, description"),
    (
        "algorithms = ['ga']\n[grid]\nTx = [1]",
        "table [grid], key 'Tx': is not a parameter; allowed: M, T, dt",
    ),
    (
        "algorithms = ['ga']\n[grid]\nqI = [1]",
        "table [grid], key 'qI': is not a number parameter (give it in [fixed])",
    ),
    (
        "algorithms = ['ga']\n[grid]\nT = [20, -5]",
        "table [grid], key 'T': value -5.0: parameter 'T' must be > 0",
    ),
    ("algorithms = ['ga']\n[grid]\nM = [2.5]", "table [grid], key 'M': 2.5 is not an integer"),
    ("algorithms = ['ga']\n[grid]\nT = []", "table [grid], key 'T': must be a non-empty list of numbers"),
    (
        "algorithms = ['ga']\n[grid]\nT = {published = 'table_gpu.X'}",
        "published table 'table_gpu' has no column 'X'; allowed: T",
    ),
    ("algorithms = ['ga']\n[fixed]\nc_r = 1.5", "table [fixed]: parameter 'c_r' must lie in [0, 1], got 1.5"),
    ("algorithms = ['ga']\n[fixed]\nT = 30\n[grid]\nT = [20]", "key 'T': parameter 'T' is also in [fixed]"),
    ("algorithms = ['gaa']", "key 'algorithms': 'gaa' is not a solver; allowed: bcd, ga"),
    (
        "schemes = ['2d']\nalgorithms = ['ga']",
        "key 'schemes': '2d' is not a scheme; allowed: com, 3d-op, 2d-2uav",
    ),
    ("seeds = 0\nalgorithms = ['ga']", "key 'seeds': must be an integer R >= 1 (seeds 0..R-1)"),
    ("description = 'no algorithms'", "key 'algorithms': missing; allowed: a list of bcd, ga"),
    (
        "algorithms = ['ga']\n[config.ga]\npopulaton = 10",
        "table [config], key 'ga': GAConfig has no option 'populaton'",
    ),
    (
        "algorithms = ['ga']\n[config.ga]\npopulation = 7",
        "key 'ga': GA option population = 7: must be an even integer",
    ),
    (
        "algorithms = ['bcd']\n[config.bcd]\nmax_outer = 0",
        "key 'bcd': BCD option max_outer must be an integer >= 1, got 0",
    ),
    (
        "algorithms = ['ga']\n[[variants]]\nalgorithm = 'ga'\nname = 'v'\nconfig = {tau_max = 2.0}",
        "table [[variants]] 'v', key 'config': GA option tau_max",
    ),
    (
        "[[panels]]\nname = 'a'\nalgorithms = ['ga']\n[panels.grid]\nB = [1e6]\nBB = [1]",
        "[[panels]] 'a' table [grid], key 'BB': is not a parameter",
    ),
    ("algorithms = ['ga'\n", "is not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD, ids=[m.split(":")[0][:40] for _, m in BAD])
def test_a_bad_sweep_file_is_one_line_naming_file_table_key_and_what_is_allowed(
    tmp_path, capsys, text, message
):
    path = _file(tmp_path, text, "bad.toml")
    results = tmp_path / "r.sqlite"
    assert main(["bench", "sweep", str(path), "--results", str(results), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"skycache: error: sweep file {str(path)!r}") and err.count("\n") == 1, err
    assert message in err, err
    assert not results.exists()


def test_sweep_command_errors(tmp_path, capsys):
    assert main(["bench", "sweep", "--results", str(tmp_path / "r.sqlite")]) == 2
    assert "skycache bench sweep needs a sweep file" in capsys.readouterr().err
    assert main(["bench", "sweep", str(tmp_path / "none.toml")]) == 2
    assert f"sweep file {str(tmp_path / 'none.toml')!r} does not exist" in capsys.readouterr().err
    assert main(["bench", "figures", "--figure", "fig_nope", "--results", str(tmp_path / "r.sqlite")]) == 2
    assert "unknown panel 'fig_nope'; available: fig_algorithms_vs_T" in capsys.readouterr().err


def test_dry_run_lists_the_cases_what_is_stored_and_estimates_the_rest(tmp_path, capsys):
    path = _file(
        tmp_path,
        GRID.replace("T = [4.0, 5.0]", "T = [4.0]")
        .replace("seeds = 2", "seeds = 1")
        .replace('schemes = ["com", "3d-op"]', 'schemes = ["com"]'),
    )
    results = tmp_path / "r.sqlite"
    argv = ["bench", "sweep", str(path), "--results", str(results), "--quiet"]
    assert main([*argv, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.count("  to run  ") == 4 and "4 without a stored timing" in out and not results.exists()
    store = ResultStore(results)
    run_experiment(load_sweep(path), Options(algorithms=("ga",)), store, show_progress=False)
    rows = store.rows()
    store.close()
    assert main([*argv, "--dry-run", "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert out.count("  stored  ") == 2 and out.count("  to run  ") == 2
    ga_mean = sum(r.time_total_s for r in rows) / len(rows)
    assert "2 already stored, 2 to run" in out and "2 without a stored timing" in out  # BCD: nothing to go by
    assert out.count("  stored  my-sweep my-sweep T=4 P_WPT_dB=") == 2 and all(
        "ga" in line for line in out.splitlines() if "stored  " in line
    )
    assert math.isfinite(ga_mean) and len(rows) == 2


def test_ga_batches_join_cases_sharing_N_and_settings_and_store_the_same_results(tmp_path):
    sweep = load_sweep(_file(tmp_path, GRID))
    options = Options(algorithms=("ga",), quick=True)
    cases = build_cases(sweep, options)
    tasks = plan_tasks(cases, ga_batch=True)
    # quick: T -> 5 and 6 s (two N), 2 schemes: 4 batches of 2 P_WPT points x 2 seeds
    assert sorted(len(t) for t in tasks) == [4, 4, 4, 4] and plan_tasks(cases, ga_batch=None) == [
        (c,) for c in cases
    ]
    assert sorted(len(t) for t in plan_tasks(cases, ga_batch=True, slots=8)) == [2] * 8  # 8 workers: 8 tasks
    timed = shipped_sweep("uav-table")
    assert all(len(t) == 1 for t in plan_tasks(build_cases(timed, Options(quick=True)), ga_batch=True))
    one, batched = ResultStore(tmp_path / "one.sqlite"), ResultStore(tmp_path / "batched.sqlite")
    run_experiment(sweep, options, one, show_progress=False, ga_batch=False)
    log = run_experiment(sweep, options, batched, show_progress=False, ga_batch=True)
    assert len(log.solved) == len(cases) == 16
    a = {r.case_key: r for r in one.rows(with_solution=True)}
    b = {r.case_key: r for r in batched.rows(with_solution=True)}
    assert a.keys() == b.keys() == {c.key for c in cases}
    for key, ref in a.items():
        # the same GA runs; batched numpy arithmetic may round differently in the last bits (array
        # shapes differ; 7.854415391521835 against ...834 Mbit seen), another run differs by far more
        assert b[key].throughput_mbit == pytest.approx(ref.throughput_mbit, rel=1e-12, abs=0)
        np.testing.assert_allclose(b[key].solution.tau, ref.solution.tau, rtol=0, atol=1e-12)
        assert b[key].info["ga_batch"]["cases"] == 4 and "ga_batch" not in ref.info
    one.close()
    batched.close()


def test_bench_takes_the_scenario_options_of_every_command(tmp_path, capsys):
    scenario = tmp_path / "sc.toml"
    Scenario.preset("reference", Vmax=15.0).to_toml(scenario)
    path = _file(tmp_path, GRID)
    results = tmp_path / "r.sqlite"
    argv = [
        "bench",
        "sweep",
        str(path),
        "--quick",
        "--algorithm",
        "ga",
        "--seeds",
        "1",
        "--results",
        str(results),
        "--quiet",
    ]
    assert main([*argv, "--scenario", str(scenario), "--set", "E0=0.5", "--ga-batch"]) == 0
    assert "8 cases: 8 solved" in capsys.readouterr().out
    store = ResultStore(results)
    rows = store.rows()
    store.close()
    assert {(r.scenario["Vmax"], r.scenario["E0"], r.params["preset"]) for r in rows} == {
        (15.0, 0.5, "file sc.toml")
    }
    assert sorted(r.info["ga_batch"]["cases"] for r in rows) == [2] * 8  # (2 N x 2 schemes) batches of 2
    assert main([*argv, "--set", "c_r=0.3"]) == 2
    err = capsys.readouterr().err
    assert "--set c_r conflicts with sweep 'my-sweep', panel 'my-sweep', which sets c_r itself" in err
    with pytest.raises(SystemExit):  # argparse: --preset or --scenario, not both
        main([*argv, "--preset", "reference", "--scenario", str(scenario)])
