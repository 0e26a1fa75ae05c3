"""``skycache solve`` for every solver family: files, the summary lines (backend chosen, the failed
constraints named), pure JSON on stdout, the run folder (checked before any work, unique, never
overwritten silently, atomic files), ``--backend/--device auto`` and the memory limits."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from skycache.cli import main, solve_cmd
from skycache.cli import run_folder as rf
from skycache.cli.common import SOLVER_BACKENDS, feasibility_line, resolve_target
from skycache.errors import BackendUnavailableError, ConfigError
from skycache.evaluation import CONSTRAINTS
from skycache.ga.limits import GA_BYTES_PER_INDIVIDUAL_SLOT, check_batch_memory
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.kernels.registry import available_backends
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.solution import Solution, SolutionFile

HAVE_DRL = all(importlib.util.find_spec(m) is not None for m in ("torch", "stable_baselines3", "gymnasium"))
SMALL = ["--set", "T=5", "--set", "S=10e6", "--quiet"]
FAMILIES = {
    "ga": ["--backend", "numpy", "--generations", "20", "--population", "20", "--seed", "2"],
    "bcd": ["--bcd-workers", "1", "--bcd-max-outer", "2", "--bcd-max-inner", "3"],
    "nlp": ["--nlp-kinds", "initial", "--nlp-max-iter", "300"],
    "best": ["--best-ga-generations", "10", "--best-nlp-kinds", "initial"],
    "drl": ["--drl-episodes", "2", "--drl-net-arch", "8,8", "--drl-learning-starts", "5"],
}
"""Small settings per solver family (a few seconds each on 2 cores)."""


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("algorithm", sorted(FAMILIES))
def test_every_family_writes_its_run_and_ends_with_the_verdict(capsys, tmp_path, algorithm):
    if algorithm == "drl" and not HAVE_DRL:
        pytest.skip("the drl extra is not installed: pip install 'skycache[drl]'")
    out_dir = tmp_path / "run"
    code, out, err = run_cli(
        capsys, "solve", "--algorithm", algorithm, *SMALL, *FAMILIES[algorithm], "--out", str(out_dir)
    )
    assert code in (0, solve_cmd.NO_FEASIBLE_EXIT), err
    lines = out.splitlines()
    backend, device = resolve_target(algorithm, "numpy" if algorithm == "ga" else "auto", "auto")
    assert lines[0].startswith(f"{algorithm} on {backend}/{device} (--backend ")
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["algorithm"] == algorithm and summary["backend"] == backend
    file = SolutionFile.read(out_dir / "solution.npz")
    ev = evaluate_solution(file.scenario, file.solution)  # the verdict is the float64 reference's
    assert lines[-1] == feasibility_line(ev)
    assert code == (0 if ev.feasible.all() else solve_cmd.NO_FEASIBLE_EXIT)  # a few DRL episodes may not be
    assert np.isclose(summary["total_throughput_mbit"], ev.throughput.sum() / 1e6, rtol=1e-12)
    expected = {"solution.npz", "solution.json", "scenario.toml", "summary.json"} | (
        {"drl_model.pt"} if algorithm == "drl" else set()
    )
    assert {p.name for p in out_dir.iterdir()} == expected
    assert lines[1] == f"wrote {out_dir}: {', '.join(sorted(expected, key=_written_order))}"


def _written_order(name: str) -> int:
    return ["solution.npz", "solution.json", "scenario.toml", "summary.json", "drl_model.pt"].index(name)


def test_the_verdict_names_every_failed_constraint():
    sc = Scenario.preset("reference")
    ev = evaluate_solution(sc, Solution.initial(sc))  # the authors' point fails 29c for both UAVs
    margins = ev.margins["29c"]
    assert feasibility_line(ev) == (
        f"feasible: no (29c fails for UAV 1, margin {margins[0]:.3g}; "
        f"29c fails for UAV 2, margin {margins[1]:.3g})"
    )
    assert all(ev.constraints[k].all() for k in CONSTRAINTS if k != "29c")
    ok = evaluate_solution(sc.replace(S=1e6), Solution.initial(sc))
    assert feasibility_line(ok) == "feasible: yes (every constraint holds for every UAV)"


def test_json_is_the_only_thing_on_stdout_with_the_auto_backend(tmp_path):
    out_dir = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "skycache",
            "solve",
            "--json",
            "--set",
            "T=5",
            "--set",
            "S=10e6",
            "--generations",
            "20",
            "--out",
            str(out_dir),
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)  # the whole of stdout is one JSON document
    backend, device = resolve_target("ga", "auto", "auto")
    assert (data["backend"], data["device"]) == (backend, device)
    assert data["run_folder"] == str(out_dir) and data["feasibility"].startswith("feasible: ")
    assert set(data["files"]) == {"npz", "json", "scenario", "summary"}
    assert "Traceback" not in proc.stderr


# ---------------------------------------------------------------- the run folder, before any work
@pytest.fixture
def no_solving(monkeypatch):
    """Fail the test if a solver is called."""

    def refuse(*args, **kwargs):
        raise AssertionError("a solver ran although the output was refused")

    monkeypatch.setattr(solve_cmd, "solve", refuse)


def test_bad_outputs_are_refused_before_any_work(capsys, tmp_path, no_solving):
    afile = tmp_path / "afile"
    afile.write_text("x")
    held = tmp_path / "held"
    held.mkdir()
    (held / "summary.json").write_text("{}")
    cases = [
        (afile, f"--out {str(afile)!r} is a file; give a folder for the results"),
        (afile / "sub", f"--out {str(afile / 'sub')!r} lies below the file {str(afile)!r}"),
        (held, f"--out {str(held)!r} already holds a run (summary.json); pass --overwrite to replace it"),
    ]
    for out_dir, message in cases:
        code, out, err = run_cli(capsys, "solve", *SMALL, "--out", str(out_dir))
        assert code == 2 and out == "" and err.count("\n") == 1 and message in err, err
    assert (held / "summary.json").read_text() == "{}"


@pytest.fixture
def read_only_folder(tmp_path):
    """An existing folder this process cannot write into: a chmod 500 one, or for root (who ignores
    permissions) sysfs's /sys/fs where the kernel refuses new files."""
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        yield locked
        locked.chmod(0o700)
        return
    try:
        os.close(os.open("/sys/fs/.skycache-probe", os.O_CREAT | os.O_WRONLY))
    except OSError:
        yield Path("/sys/fs")
        return
    pytest.skip("no folder here refuses root's writes")


def test_a_read_only_folder_is_refused(capsys, read_only_folder, no_solving):
    code, out, err = run_cli(capsys, "solve", *SMALL, "--out", str(read_only_folder))
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"--out {str(read_only_folder)!r}: the folder is not writable (Permission denied)" in err
    assert read_only_folder.is_dir()  # an existing folder is never removed


def test_an_unwritable_folder_is_refused_and_removed_again(monkeypatch, tmp_path):
    def fail(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(rf.tempfile, "mkstemp", fail)
    with pytest.raises(
        rf.OutputError, match=r"^--out '.*/new': the folder is not writable \(Permission denied\)$"
    ):
        rf.given_run_folder(tmp_path / "new")
    assert not (tmp_path / "new").exists()


def test_overwrite_replaces_the_run_and_removes_its_stale_files(capsys, tmp_path):
    out_dir = tmp_path / "run"
    argv = ["solve", *SMALL, *FAMILIES["ga"], "--out", str(out_dir)]
    assert run_cli(capsys, *argv, "--plot")[0] == 0
    assert (out_dir / "trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    first = json.loads((out_dir / "summary.json").read_text())["provenance"]["created_at"]
    assert run_cli(capsys, *argv, "--seed", "3")[0] == 2  # held: refused without --overwrite
    assert run_cli(capsys, *argv, "--seed", "3", "--overwrite")[0] == 0
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["provenance"]["created_at"] >= first
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "scenario.toml",
        "solution.json",
        "solution.npz",
        "summary.json",
    ]  # the old plot is gone, no temp file


def test_default_run_folders_are_unique_and_made_atomically(monkeypatch, tmp_path):
    suffixes = iter(["abcd", "abcd", "ef01"])
    monkeypatch.setattr(rf.secrets, "token_hex", lambda n: next(suffixes))
    monkeypatch.setattr(rf.time, "strftime", lambda fmt: "20260101-120000")
    first = rf.new_run_folder("ga", "com", tmp_path / "runs")
    second = rf.new_run_folder("ga", "com", tmp_path / "runs")  # same second, same first suffix: retried
    assert (
        first.path.name == "ga-com-20260101-120000-abcd" and second.path.name == "ga-com-20260101-120000-ef01"
    )
    assert first.created and second.created


def test_a_failed_solve_leaves_no_empty_run_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(
        capsys, "solve", "--preset", "paper", "--set", "T=5", "--backend", "numpy", "--quiet"
    )
    assert code == 2 and "skycache: error:" in err  # the paper preset has no feasible GA start
    assert list((tmp_path / "runs").iterdir()) == []


def test_atomic_file_writes_leave_nothing_behind_on_failure(tmp_path):
    def half(path: Path) -> None:
        path.write_bytes(b"half")
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError):
        rf.write_atomic_file(tmp_path / "trajectories.png", half)
    assert list(tmp_path.iterdir()) == []
    rf.write_atomic_file(tmp_path / "x.png", lambda path: path.write_bytes(b"png"))
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"] and (tmp_path / "x.png").read_bytes() == b"png"


# ---------------------------------------------------------------- backend and device
def test_auto_takes_the_fastest_installed_backend_of_each_solver(monkeypatch):
    from skycache.kernels import registry

    installed = available_backends()
    expect_ga = next(b for b in SOLVER_BACKENDS["ga"] if b in installed)
    monkeypatch.setattr(registry, "cuda_present", lambda: False)
    assert resolve_target("ga", "auto", "auto") == (expect_ga, "cpu")
    assert resolve_target("bcd", "auto", "auto") == ("numpy", "cpu")
    assert resolve_target("nlp", "auto", "auto") == ("numpy", "cpu")
    assert resolve_target("ga", "numpy", "auto") == ("numpy", "cpu")
    monkeypatch.setattr(registry, "cuda_present", lambda: True)
    assert resolve_target("ga", "auto", "auto") == (expect_ga, "cuda" if expect_ga != "numpy" else "cpu")
    assert resolve_target("bcd", "auto", "auto") == ("numpy", "cpu")
    assert resolve_target("ga", "auto", "cpu") == (expect_ga, "cpu")
    monkeypatch.setattr(registry, "available_backends", lambda: ["numpy"])
    assert resolve_target("ga", "auto", "auto") == ("numpy", "cpu")
    with pytest.raises(BackendUnavailableError, match=r"^--device cuda: none of warp, taichi is installed"):
        resolve_target("ga", "auto", "cuda")


@pytest.mark.parametrize(
    ("algorithm", "backend", "device", "message"),
    [
        (
            "ga",
            "numpy",
            "cuda",
            (
                "--device cuda: the numpy backend runs on the CPU only; solver ga computes on "
                "CUDA with --backend warp or taichi"
            ),
        ),
        (
            "nlp",
            "auto",
            "cuda",
            ("--device cuda: the numpy backend runs on the CPU only; solver nlp computes on the CPU only"),
        ),
        ("nlp", "warp", "auto", "solver nlp computes with numpy only, not --backend warp"),
        ("ga", "jax", "auto", "unknown backend 'jax'; available backends: auto, numpy, warp, taichi"),
        ("ga", "auto", "tpu", "unknown device 'tpu'; allowed devices: auto, cpu, cuda"),
    ],
)
def test_a_backend_or_device_the_solver_cannot_use_is_refused(algorithm, backend, device, message):
    with pytest.raises(BackendUnavailableError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        resolve_target(algorithm, backend, device)


def test_cuda_without_a_gpu_is_refused(monkeypatch):
    from skycache.kernels import registry

    monkeypatch.setattr(registry, "cuda_present", lambda: False)
    with pytest.raises(BackendUnavailableError, match=r"^--device cuda: no CUDA GPU is visible here"):
        resolve_target("ga", "warp", "cuda")


# ---------------------------------------------------------------- memory limits
def test_ga_populations_beyond_the_available_memory_are_refused():
    scheme = make_scheme(Scenario.preset("reference"), "com")  # M = 2, N = 40
    need = GA_BYTES_PER_INDIVIDUAL_SLOT * 2 * 1000 * 40
    check_batch_memory(
        scheme.scenario.M, 1000, scheme.scenario.N, available=need, subject="--ga-population 1000:"
    )
    with pytest.raises(
        ConfigError,
        match=r"^--ga-population 1000: B = 2 populations x I = 1000 individuals x "
        r"N = 40 slots need about 0\.0522 GiB .*more than the 0\.0522 GiB",
    ):
        check_batch_memory(
            scheme.scenario.M, 1000, scheme.scenario.N, available=need - 1, subject="--ga-population 1000:"
        )


def test_bcd_memory_model_meets_the_measured_peaks_and_refuses_beyond_the_available_memory():
    from skycache.bcd.limits import preflight, process_bytes

    # one BCD process, reports/cpu-2026-12-22/scaling (N = 400: measured after the model was fitted)
    measured_mib = {40: 320, 100: 1454, 200: 5453, 400: 21462}
    for N, mib in measured_mib.items():
        assert process_bytes(N) / 2**20 == pytest.approx(mib, rel=0.012)
    scheme = make_scheme(Scenario.preset("reference", T=200.0), "com")  # N = 400
    need = process_bytes(400)
    preflight(scheme, None, available=need)
    with pytest.raises(
        ConfigError, match=r"^BCD at N = 400 slots \(T = 200 s, dt = 0\.5 s\) needs about 21 GiB "
    ):
        preflight(scheme, None, available=need - 1)


def test_a_bcd_horizon_beyond_the_available_memory_is_a_one_line_error(capsys, no_solving, monkeypatch):
    from skycache.bcd import limits

    monkeypatch.setattr(limits, "available_memory", lambda: 2**30)  # 1 GiB: N = 400 needs ~21 GiB
    code, out, err = run_cli(capsys, "solve", "--algo", "bcd", "--set", "T=200", "--quiet")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "BCD at N = 400 slots (T = 200 s, dt = 0.5 s) needs about 21 GiB" in err and "--algo nlp" in err


def test_every_solver_entry_gives_its_dry_run_estimate_line():
    from skycache.bcd.limits import process_bytes
    from skycache.cli.dry_run import dry_run_lines
    from skycache.solvers import SOLVERS

    scheme = make_scheme(Scenario.preset("reference", T=200.0), "com")  # N = 400
    lines = {
        name: dry_run_lines(entry, scheme, entry.make_config(), entry.backends[0], "cpu")
        for name, entry in SOLVERS.items()
    }
    for name, (run, estimate, *_) in lines.items():
        assert run.startswith(f"would run: {name} on ") and "N = 400 slots" in run
        assert estimate.startswith("estimate: ")
    assert lines["bcd"][1] == (
        f"estimate: peak memory ~{process_bytes(400) / 2**20:.0f} MiB (cvxpy's subproblems at N = 400 slots, "
        "bcd/limits.py); time not estimated"
    )
    assert (
        lines["ga"][1].startswith("estimate: peak memory ~")
        and "2 populations x 100 individuals" in lines["ga"][1]
    )
    assert "s of CPU on one core" in lines["nlp"][1] and "s of CPU on one core" in lines["best"][1]
    assert lines["drl"][1] == "estimate: solver drl has no cost model (time and memory not estimated)"


def test_a_huge_population_is_a_one_line_error_not_an_allocation(capsys, no_solving):
    code, out, err = run_cli(
        capsys, "solve", "--ga-population", "1e9", "--ga-init-max-draws", "1e9", "--quiet"
    )
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--ga-population 1000000000: B = 2 populations x I = 1000000000 individuals x N = 40 slots" in err


def test_report_writes_under_runs_by_default(capsys, monkeypatch):
    from skycache.bench.report import document as report

    calls = []
    monkeypatch.setattr(
        report, "write_report", lambda *a: calls.append(a) or SimpleNamespace(files=[], out=a[1])
    )
    assert main(["report"]) == 0
    assert calls[0][1].startswith("runs/report-") and capsys.readouterr().out.startswith(
        "wrote 0 files into runs/"
    )
