"""The bad-input families, each over every command and public function that takes such input.

1. a file or folder argument that is binary, a folder where a file is expected (or the reverse),
   below a regular file, a symbolic link loop, empty, missing (with its folder), a device, or
   unreadable: one line on stderr naming the argument, exit code 2 (:mod:`skycache.paths`);
2. standard output that is closed, full or whose reader went away (``| head``);
3. the Python API: the wrong kind of object, degenerate sizes, out-of-range or inconsistent values;
4. messages name the option the user typed, not the config field behind it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skycache import Scenario, Solution, errors
from skycache.cli import BROKEN_PIPE_EXIT, main
from skycache.paths import check_input_file, check_output_dir, check_output_file, read_text

SMALL = ["--set", "T=2"]


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line(code: int, out: str, err: str, *fragments: str) -> None:
    assert code == 2, err
    assert out == "" and err.count("\n") == 1 and err.startswith("skycache: error: "), err
    assert "Traceback" not in err
    assert any(f in err for f in fragments), err


# ---------------------------------------------------------------- family 1: file and folder arguments
@pytest.fixture
def fs(tmp_path: Path) -> dict[str, Path]:
    """Every kind of bad path, each named by its fault."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "folder.json").mkdir()
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    (tmp_path / "empty.toml").write_bytes(b"")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00\x9c garbage \x80")
    return {
        "binary": tmp_path / "binary.toml",
        "folder": tmp_path / "folder.toml",
        "below a file": tmp_path / "afile" / "sub.toml",
        "link loop": tmp_path / "loop",
        "empty": tmp_path / "empty.toml",
        "missing folder": tmp_path / "no" / "such" / "file.toml",
        "device": Path("/dev/zero"),
        "afile": tmp_path / "afile",
        "root": tmp_path,
    }


INPUT_FAULTS = {
    "binary": ("not UTF-8 text", "is not an .npz", "not a SQLite database", "suffix must be"),
    "folder": ("is a folder", "holds neither"),
    "below a file": ("lies below the file",),
    "link loop": ("symbolic link loop",),
    "empty": ("is empty", "suffix must be"),
    "missing folder": ("does not exist",),
    "device": ("is a character device",),
}
INPUT_ARGS = {
    "scenario show --scenario": lambda p, fs: ["scenario", "show", "--scenario", p],
    "evaluate SOLUTION": lambda p, fs: ["evaluate", p],
    "evaluate --scenario": lambda p, fs: ["evaluate", "--initial", "--scenario", p],
    "solve --scenario": lambda p, fs: ["solve", "--scenario", p, "--out", str(fs["root"] / "o")],
    "bench sweep FILE": lambda p, fs: ["bench", "sweep", p, "--dry-run"],
    "bench --scenario": lambda p, fs: ["bench", "gpu-table", "--quick", "--dry-run", "--scenario", p],
    "report --results": lambda p, fs: ["report", "--results", p, "--out", str(fs["root"] / "r")],
    "report --benchmarks": lambda p, fs: ["report", "--benchmarks", p, "--out", str(fs["root"] / "r")],
    "report --notes": lambda p, fs: ["report", "--notes", p, "--out", str(fs["root"] / "r")],
}


@pytest.mark.parametrize("fault", INPUT_FAULTS)
@pytest.mark.parametrize("arg", INPUT_ARGS)
def test_a_bad_input_path_is_one_line_with_exit_2(capsys, fs, arg, fault, monkeypatch):
    monkeypatch.chdir(fs["root"])
    code, out, err = run_cli(capsys, *INPUT_ARGS[arg](str(fs[fault]), fs))
    assert_one_line(code, out, err, *INPUT_FAULTS[fault])
    assert str(fs[fault]) in err  # the message names the path


OUTPUT_FAULTS = {
    "afile": ("is a file", "is a folder", "lies below"),  # a file where a folder is expected
    "below a file": ("lies below the file",),
    "link loop": ("symbolic link loop",),
    "device": ("is a character device",),
}
OUTPUT_ARGS = {
    "solve --out": lambda p, fs: ["solve", *SMALL, "--out", p],
    "report --out": lambda p, fs: ["report", "--benchmarks", str(fs["bench"]), "--out", p],
}


@pytest.fixture
def bench_json(fs) -> dict[str, Path]:
    path = fs["root"] / "bench.json"
    path.write_text(json.dumps({"benchmarks": []}))
    return {**fs, "bench": path}


@pytest.mark.parametrize("fault", OUTPUT_FAULTS)
@pytest.mark.parametrize("arg", OUTPUT_ARGS)
def test_a_bad_output_folder_is_one_line_with_exit_2(capsys, bench_json, arg, fault, monkeypatch):
    monkeypatch.chdir(bench_json["root"])
    code, out, err = run_cli(capsys, *OUTPUT_ARGS[arg](str(bench_json[fault]), bench_json))
    assert_one_line(code, out, err, *OUTPUT_FAULTS[fault])


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("folder", "is a folder; expected a file"),
        ("below a file", "lies below the file"),
        ("link loop", "symbolic link loop"),
        ("device", "is a character device"),
    ],
)
@pytest.mark.parametrize("dry_run", [True, False])
def test_a_bad_results_file_of_bench_is_refused_before_any_work(
    capsys, fs, fault, message, dry_run, monkeypatch
):
    monkeypatch.chdir(fs["root"])
    argv = ["bench", "gpu-table", "--quick", "--results", str(fs[fault])] + ["--dry-run"] * dry_run
    assert_one_line(*run_cli(capsys, *argv), message)
    assert not (fs["root"] / "runs").exists()


def test_a_damaged_results_file_and_npz_are_one_line(capsys, tmp_path):
    import sqlite3

    db = tmp_path / "full.sqlite"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE t (x)")
    con.executemany("INSERT INTO t VALUES (?)", [(i,) for i in range(5000)])
    con.commit()
    con.close()
    cut = tmp_path / "cut.sqlite"
    cut.write_bytes(db.read_bytes()[:5000])
    assert_one_line(*run_cli(capsys, "report", "--results", str(cut)), "damaged", "not a skycache")
    sc = Scenario.preset("reference", T=2.0)
    good = Solution.initial(sc).save(tmp_path / "s.npz", sc)
    (tmp_path / "cut.npz").write_bytes(good.read_bytes()[:300])
    assert_one_line(*run_cli(capsys, "evaluate", str(tmp_path / "cut.npz")), "truncated or damaged")


def test_reading_a_results_file_never_turns_an_empty_file_into_one(capsys, fs):
    assert_one_line(*run_cli(capsys, "report", "--results", str(fs["empty"])), "is empty")
    assert fs["empty"].stat().st_size == 0


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a chmod 000 file; the monkeypatched case covers it")
def test_an_unreadable_file_is_one_line(capsys, tmp_path):
    path = tmp_path / "locked.toml"
    path.write_text("M = 2\n")
    path.chmod(0)
    try:
        assert_one_line(*run_cli(capsys, "scenario", "show", "--scenario", str(path)), "cannot be read")
    finally:
        path.chmod(0o600)


def test_a_permission_error_while_reading_is_the_argument_s_error(tmp_path, monkeypatch):
    """Root ignores permission bits, so the PermissionError is made by hand: the code handles it."""
    path = tmp_path / "s.toml"
    path.write_text("M = 2\n")

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "open", refuse)
    with pytest.raises(errors.ScenarioError, match=r"'.*s\.toml' cannot be read \(Permission denied\)$"):
        Scenario.from_toml(path)


@pytest.mark.parametrize(
    ("call", "error", "fragment"),
    [
        (lambda fs: Scenario.from_toml(fs["binary"]), errors.ScenarioError, "is not UTF-8 text"),
        (lambda fs: Scenario.from_toml(fs["folder"]), errors.ScenarioError, "is a folder"),
        (lambda fs: Scenario.from_toml(3), errors.PathTypeError, "must be a path"),
        (lambda fs: Scenario.from_toml(""), errors.PathTypeError, "non-empty path"),
        (lambda fs: Solution.load(fs["below a file"]), errors.SolutionFileError, "lies below the file"),
        (lambda fs: Solution.load(fs["link loop"]), errors.SolutionFileError, "symbolic link loop"),
        (
            lambda fs: Scenario.preset("reference").to_toml(fs["afile"] / "x.toml"),
            errors.ScenarioError,
            "lies below the file",
        ),
        (
            lambda fs: Solution.initial(Scenario.preset("reference")).save(fs["root"] / "folder.json"),
            errors.SolutionFileError,
            "is a folder",
        ),
        (lambda fs: read_text(fs["device"], "notes"), errors.PathError, "character device"),
        (lambda fs: check_input_file(fs["empty"], "input"), errors.PathError, "is empty (0 bytes)"),
        (lambda fs: check_output_dir(fs["afile"], "out"), errors.PathError, "is a file"),
        (lambda fs: check_output_file(fs["folder"], "out"), errors.PathError, "is a folder"),
    ],
    ids=lambda x: getattr(x, "__name__", None) if isinstance(x, type) else None,
)
def test_the_api_reports_path_faults_as_skycache_errors(fs, call, error, fragment):
    with pytest.raises(error) as info:
        call(fs)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_missing_output_parents_are_created_like_mkdir_p(tmp_path):
    assert check_output_dir(tmp_path / "a" / "b", "out").is_dir()
    assert check_output_file(tmp_path / "c" / "d.sqlite", "out").parent.is_dir()


# ---------------------------------------------------------------- family 2: standard output
STDOUT_COMMANDS = [
    ["scenario", "show"],
    ["scenario", "show", "--json"],
    ["evaluate", "--initial", "--json"],
]


def _skycache(argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "skycache", *argv],
        check=False,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        **kwargs,
    )


@pytest.mark.parametrize("argv", STDOUT_COMMANDS, ids=" ".join)
def test_a_reader_that_went_away_ends_the_command_quietly(argv):
    proc = subprocess.Popen(
        [sys.executable, "-m", "skycache", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()  # the reader is gone before the first byte (`| head -0`)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == BROKEN_PIPE_EXIT and err == ""


@pytest.mark.parametrize("argv", STDOUT_COMMANDS, ids=" ".join)
def test_a_full_stdout_is_one_line_with_exit_2(argv):
    with open("/dev/full", "w") as full:
        proc = _skycache(argv, stdout=full)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("skycache: error: standard output cannot be written (No space left")


@pytest.mark.parametrize("argv", STDOUT_COMMANDS, ids=" ".join)
def test_a_closed_stdout_is_refused_before_any_work(argv):
    command = " ".join([sys.executable, "-m", "skycache", *argv])
    proc = subprocess.run(
        ["bash", "-c", f"{command} >&-"], check=False, stderr=subprocess.PIPE, text=True, timeout=120
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "standard output is closed" in proc.stderr


# ---------------------------------------------------------------- family 3: the Python API
def _api_cases():
    from skycache.bcd import BCDConfig, dts_closed_form, run_bcd
    from skycache.ga import GAConfig, run_ga, run_ga_batch
    from skycache.kernels import get_backend
    from skycache.nlp import NLPConfig, run_nlp
    from skycache.schemes import make_scheme
    from skycache.solvers import get_solver, solve

    sc = Scenario.preset("reference", T=2.0)
    sol = Solution.initial(sc)
    be = get_backend("numpy")
    arrays = (sol.q, sol.tau, sol.Pu, sol.Ps)
    wrong_kind = errors.ArgumentTypeError
    return {
        "make_scheme(str)": (
            lambda: make_scheme("reference"),
            wrong_kind,
            "scenario must be a skycache.Scenario",
        ),
        "solve(scenario)": (lambda: solve("bcd", sc), wrong_kind, "scheme must be a skycache.Scheme"),
        "solve(starts=[str])": (
            lambda: solve("bcd", make_scheme(sc), starts=["x"]),
            wrong_kind,
            "starts[0] must be",
        ),
        "solve(config=GAConfig)": (
            lambda: solve("bcd", make_scheme(sc), GAConfig()),
            errors.ConfigTypeError,
            "takes a BCDConfig",
        ),
        "get_solver(3)": (lambda: get_solver(3), errors.ConfigError, "unknown solver 3"),
        "evaluate(str)": (lambda: be.evaluate("reference", *arrays), wrong_kind, "scenario must be"),
        "evaluate(P=0)": (
            lambda: be.evaluate(sc, *(np.zeros((0, *a.shape)) for a in arrays)),
            errors.ShapeError,
            "empty leading axis",
        ),
        "evaluate(nan)": (
            lambda: be.evaluate(sc, sol.q, sol.tau * np.nan, sol.Pu, sol.Ps),
            errors.ShapeError,
            "tau holds NaN",
        ),
        "evaluate(Pu<0)": (
            lambda: be.evaluate(sc, sol.q, sol.tau, -sol.Pu, sol.Ps),
            errors.ParameterValueError,
            "Pu[0, 0] = -0.005 W is negative",
        ),
        "dts(str)": (lambda: dts_closed_form("x", sol.q, sol.Pu, sol.Ps), wrong_kind, "scenario must be"),
        "dts(bounds reversed)": (
            lambda: dts_closed_form(sc, sol.q, sol.Pu, sol.Ps, bounds=(0.9, 0.1)),
            errors.ParameterValueError,
            "bounds must satisfy 0 <= low <= high <= 1",
        ),
        "dts(q of another N)": (
            lambda: dts_closed_form(sc, np.zeros((2, 9, 3)), sol.Pu, sol.Ps),
            errors.ShapeError,
            "q has shape (2, 9, 3)",
        ),
        "dts(Ps<0)": (
            lambda: dts_closed_form(sc, sol.q, sol.Pu, -sol.Ps),
            errors.ParameterValueError,
            "Ps[0, 0]",
        ),
        "run_bcd(str)": (lambda: run_bcd("x"), wrong_kind, "scenario must be"),
        "run_ga(str)": (lambda: run_ga("x"), wrong_kind, "scenario must be"),
        "run_ga_batch([str])": (lambda: run_ga_batch(["x"]), wrong_kind, "must be a skycache"),
        "run_nlp(str)": (lambda: run_nlp("x"), wrong_kind, "scenario must be"),
        "GAConfig(population=1)": (lambda: GAConfig(population=1), errors.ConfigError, "population = 1"),
        "NLPConfig(max_iter=0)": (lambda: NLPConfig(max_iter=0), errors.ConfigError, "max_iter = 0"),
        "BCDConfig(solver_options)": (
            lambda: BCDConfig(solver_options={"no_such_setting": 1}),
            errors.ConfigError,
            "solver_options = {'no_such_setting': 1} is refused by the cvxpy solver",
        ),
        "Solution(M=0)": (
            lambda: Solution(*(np.zeros((0, *a.shape[1:])) for a in arrays)),
            errors.ShapeError,
            "M = 0 UAVs",
        ),
        "Solution(Ps<0)": (
            lambda: Solution(sol.q, sol.tau, sol.Pu, -sol.Ps),
            errors.ParameterValueError,
            "Ps[0, 0]",
        ),
        "Solution.initial(str)": (lambda: Solution.initial("reference"), wrong_kind, "scenario must be"),
        "check_matches(None)": (lambda: sol.check_matches(None), wrong_kind, "scenario must be"),
        "Scenario.from_dict(list)": (
            lambda: Scenario.from_dict([1]),
            errors.ParameterTypeError,
            "values must be a mapping",
        ),
        "Scenario.uav('a')": (
            lambda: sc.uav("a"),
            errors.ParameterTypeError,
            "UAV index m must be an integer",
        ),
        "M=0": (lambda: sc.replace(M=0), errors.ScenarioError, "'M' must be an integer >= 1"),
        "Ws below ground": (
            lambda: sc.replace(Ws=[5, 0, -1]),
            errors.ScenarioError,
            "'Ws' has height z = -1.0",
        ),
        "box below ground": (
            lambda: sc.replace(box_lo=[0, 0, -1]),
            errors.ScenarioError,
            "'box_lo' has height",
        ),
        "Wd inside the box": (
            lambda: sc.replace(Wd=[15, 0, 5]),
            errors.ScenarioError,
            "'Wd' = [15.0, 0.0, 5.0] lies inside",
        ),
        "mu > 1": (lambda: sc.replace(mu=1.5), errors.ScenarioError, "'mu' must lie in [0, 1]"),
        "eta > 1": (lambda: sc.replace(eta=2), errors.ScenarioError, "'eta' must lie in [0, 1]"),
        "B = 0": (lambda: sc.replace(B=0), errors.ScenarioError, "'B' must be > 0"),
        "sigma2 < 0": (lambda: sc.replace(sigma2=-1e-9), errors.ScenarioError, "'sigma2' must be > 0"),
        "P_WPT < 0": (lambda: sc.replace(P_WPT=-1), errors.ScenarioError, "'P_WPT' must be >= 0"),
        "T <= 0": (lambda: sc.replace(T=0), errors.ScenarioError, "'T' must be > 0"),
        "dt <= 0": (lambda: sc.replace(dt=-0.5), errors.ScenarioError, "'dt' must be > 0"),
        "Vmax <= 0": (lambda: sc.replace(Vmax=0), errors.ScenarioError, "'Vmax' must be > 0"),
        "H not a number": (
            lambda: make_scheme(sc, "2d-2uav", "high"),
            errors.ParameterTypeError,
            "H (the 2d-2uav altitude)",
        ),
    }


API_CASES = list(_api_cases())


@pytest.mark.parametrize("name", API_CASES)
def test_the_api_refuses_bad_arguments_naming_the_parameter(name):
    call, error, fragment = _api_cases()[name]
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, (ValueError, TypeError)) and isinstance(info.value, errors.SkycacheError)
    assert fragment in str(info.value) and "\n" not in str(info.value), str(info.value)


# ---------------------------------------------------------------- family 4: the option the user typed
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["solve", "--population", "1"], "--population 1: must be an even integer >= 6"),
        (["solve", "--popul", "0"], "--population 0: must be an even integer"),  # a prefix argparse took
        (["solve", "--ga-population", "7"], "--ga-population 7: must be an even integer"),
        (["solve", "--generations", "-1"], "--generations -1: must be an integer >= 0"),
        (
            ["solve", "--population", "100000000"],
            "--ga-init-max-draws 10000: must be an integer >= 100000000",
        ),
        (["solve", "--seed", "-1"], "--seed -1: must be an integer in [0, "),
        (["solve", "--algo", "bcd", "--bcd-epsilon", "-1"], "--bcd-epsilon must be a number in (0, 1)"),
        (["solve", "--algo", "bcd", "--bcd-tau-bounds", "0.9,0.1"], "--bcd-tau-bounds must be two numbers"),
        (
            ["solve", "--algo", "bcd", "--bcd-solver", "NOPE"],
            "--bcd-solver 'NOPE' is not an installed cvxpy solver",
        ),
        (
            ["solve", "--algo", "bcd", "--bcd-solver-options", "{no_such_setting = 1}"],
            "--bcd-solver-options {'no_such_setting': 1} is refused by the cvxpy solver",
        ),
        (["solve", "--algo", "best", "--best-ga-generations", "0"], "--best-ga-generations 0: must be"),
        (["solve", "--algo", "drl", "--episodes", "0"], "--episodes must be an integer >= 1"),
        (["solve", "--algo", "drl", "--drl-reward-w-29b", "-1"], "--drl-reward-w-29b"),
        (["bench", "gpu-table", "--quick", "--dry-run", "--generations", "-1"], "--generations -1: must be"),
        (["bench", "algorithms", "--quick", "--dry-run", "--population", "1"], "--population 1: must be"),
    ],
)
def test_messages_name_the_option_typed(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(capsys, *argv, *(SMALL if argv[0] == "solve" else []))
    assert_one_line(code, out, err, message)
    for internal in ("GA option", "BCD option", "DRL setting", "portfolio option", "max_generations"):
        assert internal not in err
    assert not (tmp_path / "runs").exists()
