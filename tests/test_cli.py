"""The ``skycache`` command: scenario show, evaluate, and every bad-input case (stderr, exit 2)."""

import json
import subprocess
import sys

import pytest

from skycache import Scenario, Solution
from skycache.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_scenario_show_lists_units_and_derived(capsys):
    code, out, _ = run_cli(capsys, "scenario", "show", "--preset", "paper", "--set", "T=30")
    assert code == 0
    assert "P_WPT" in out and "[W]" in out and "derived" in out
    assert "N                    60" in out and "0.3136" in out  # P0 of the paper preset


def test_scenario_show_json_and_toml_round_trip(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "scenario", "show", "--json", "--set", "c_r=0.9")
    data = json.loads(out)
    assert code == 0 and data["parameters"]["c_r"] == 0.9 and data["derived"]["cache_gain"] == 2.0
    code, out, _ = run_cli(capsys, "scenario", "show", "--toml", "--set", "M=3")
    path = tmp_path / "s.toml"
    path.write_text(out)
    assert Scenario.from_toml(path) == Scenario.preset("reference", M=3)
    code, out, _ = run_cli(capsys, "scenario", "show", "--scenario", str(path), "--set", "T=10", "--json")
    assert json.loads(out)["derived"]["N"] == 20


def test_evaluate_initial(capsys):
    code, out, _ = run_cli(capsys, "evaluate", "--initial")
    assert code == 0
    assert "UAV 1: throughput    49.1503 Mbit" in out and "29c        FAIL" in out
    assert "total throughput 102.4527 Mbit" in out
    code, out, _ = run_cli(capsys, "evaluate", "--initial", "--json")
    assert json.loads(out)["constraints"]["29c"]["ok"] == [False, False]


def test_evaluate_solution_file(capsys, tmp_path):
    sc = Scenario.preset("reference", T=10.0)
    path = Solution.initial(sc).save(tmp_path / "s.json")
    code, out, _ = run_cli(capsys, "evaluate", str(path), "--set", "T=10", "--json")
    assert code == 0 and len(json.loads(out)["throughput_mbit"]) == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["scenario", "show", "--preset", "nope"],
            "unknown preset 'nope'; available presets: reference, paper",
        ),
        (["scenario", "show", "--set", "foo=1"], "unknown parameter 'foo'"),
        (["scenario", "show", "--set", "T=abc"], "parameter 'T' must be a number"),
        (["scenario", "show", "--set", "T=nan"], "parameter 'T' must be finite"),
        (["scenario", "show", "--set", "P_WPT=inf"], "parameter 'P_WPT' must be finite"),
        (["scenario", "show", "--set", "T=-20"], "parameter 'T' must be > 0"),
        (["scenario", "show", "--set", "dt=0"], "parameter 'dt' must be > 0"),
        (["scenario", "show", "--set", "dt=0.3"], "T/dt must be a positive integer"),
        (["scenario", "show", "--set", "Vmax=0"], "parameter 'Vmax' must be > 0"),
        (["scenario", "show", "--set", "alpha=0"], "parameter 'alpha' must be > 0"),
        (["scenario", "show", "--set", "c_r=1.2"], "parameter 'c_r' must lie in [0, 1]"),
        (["scenario", "show", "--set", "mu=3"], "parameter 'mu' must lie in [0, 1]"),
        (["scenario", "show", "--set", "eta=-1"], "parameter 'eta' must lie in [0, 1]"),
        (["scenario", "show", "--set", "Ps_max=-1"], "parameter 'Ps_max' must be >= 0"),
        (["scenario", "show", "--set", "B=-1"], "parameter 'B' must be > 0"),
        (["scenario", "show", "--set", "S=-1"], "parameter 'S' must be >= 0"),
        (["scenario", "show", "--set", "sigma2=-1"], "parameter 'sigma2' must be > 0"),
        (["scenario", "show", "--set", "w0=-1"], "parameter 'w0' must be > 0"),
        (["scenario", "show", "--set", "qI=[[0,10,10]]"], "parameter 'qI' has 1 points; expected M = 2"),
        (
            ["scenario", "show", "--set", "qF=[[20,10,10],[20,10,50]]"],
            "qF[1] = [20.0, 10.0, 50.0] lies outside",
        ),
        (["scenario", "show", "--set", "T=0.5"], "farther than Vmax*T = 10.000 m"),
        (["scenario", "show", "--set", "T"], "--set expects NAME=VALUE"),
        (
            ["scenario", "show", "--set", "T=1e9"],
            (
                "the number of slots N = T/dt = 2e+09 (T=1000000000.0, dt=0.5) "
                "exceeds 10000; raise dt or lower T"
            ),
        ),
        (["scenario", "show", "--set", "dt=1e-9"], "N = T/dt = 2e+10 (T=20.0, dt=1e-09) exceeds 10000"),
        (["scenario", "show", "--set", "M=13"], "M = 13: the built-in placement rule covers M <= 12"),
        (["scenario", "show", "--scenario", "/nonexistent.toml"], "does not exist"),
        (["evaluate", "/nonexistent.npz"], "solution file '/nonexistent.npz' does not exist"),
        (["evaluate"], "give either a solution file or --initial"),
        (["evaluate", "--initial", "--backend", "nope"], "unknown backend 'nope'"),
        (["evaluate", "--initial", "--device", "tpu"], "unknown device 'tpu'"),
    ],
)
def test_bad_input_is_one_line_on_stderr_with_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err and out == ""


def test_mismatched_solution_file(capsys, tmp_path):
    path = Solution.initial(Scenario.preset("reference", T=10.0)).save(tmp_path / "s.npz")
    code, _, err = run_cli(capsys, "evaluate", str(path))
    assert code == 2 and "has M=2, N=20; the scenario needs M=2, N=40" in err


def test_console_entry_point_runs_as_a_process():
    proc = subprocess.run(
        [sys.executable, "-m", "skycache", "scenario", "show", "--set", "T=-1"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == "skycache: error: parameter 'T' must be > 0, got -1.0"


def test_building_the_parser_imports_no_solver_dependency():
    code = (
        "import sys; from skycache.cli import build_parser; build_parser(); "
        "print(*(m in sys.modules for m in ('cvxpy', 'torch', 'stable_baselines3', 'gymnasium')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.split() == ["False", "False", "False", "False"]


def test_solve_lists_the_registered_solvers_in_one_line(capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "--algo", "nope"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(
        "skycache solve: error: argument --algorithm/--algo: invalid choice: 'nope'"
    )
    assert "(choose from bcd, best, drl, ga, nlp)" in err.replace("'", "")


def test_the_slot_limit_is_inclusive():
    assert Scenario.preset("reference", T=5000.0).N == 10_000
    code = subprocess.run(
        [sys.executable, "-m", "skycache", "scenario", "show", "--set", "T=5000.5"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert code.returncode == 2 and "N = T/dt = 10001 (T=5000.5, dt=0.5) exceeds 10000" in code.stderr
