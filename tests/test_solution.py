"""Solution shapes, the authors' initial point (MODEL.md section 8), file round trips with the embedded
scenario and provenance, atomic writes and strict JSON."""

import importlib.metadata
import json
import os
import platform
import socket
import sys
import types

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.errors import ShapeError, SolutionFileError
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.provenance import (
    IMPORTED_PACKAGES,
    finite_json,
    installed_versions,
    utc_now,
    versions,
    write_atomic,
)
from skycache.result import SolveResult
from skycache.solution import ARRAYS, SolutionFile
from skycache.units import dbm_to_w


def test_initial_point_is_two_segments_through_the_midpoint():
    sc = Scenario.preset("reference")
    sol = Solution.initial(sc)
    assert sol.q.shape == (2, 41, 3) and sol.tau.shape == (2, 40)
    np.testing.assert_allclose(sol.q[:, 0], sc.qI_array)
    np.testing.assert_allclose(sol.q[:, -1], sc.qF_array)
    np.testing.assert_allclose(sol.q[:, 20], [[10.0, 0.0, 5.0]] * 2)  # (Ws + Wd)/2 at 5 m
    # waypoints 0..20 equally spaced on the first segment: step = ||(10,-10,-5)||/20 = 15/20 m for UAV 1
    np.testing.assert_allclose(np.linalg.norm(np.diff(sol.q[0, :21], axis=0), axis=1), 0.75)
    assert np.all(sol.tau == 0.5) and np.all(sol.Pu == 5e-3)
    np.testing.assert_allclose(sol.Ps, dbm_to_w(16.0))  # 16 dBm = 39.81 mW, Pu + Ps < 60 mW


def test_initial_point_is_clipped_to_bounds():
    sc = Scenario.preset("reference", P_max=0.03, Pu_max=0.002)
    sol = Solution.initial(sc)
    assert np.all(sol.Pu == 0.002)
    np.testing.assert_allclose(sol.Ps, 0.028)  # min(Ps_max, P_max - Pu)


def test_shape_and_finite_checks():
    sol = Solution.initial(Scenario.preset())
    with pytest.raises(ShapeError, match=r"tau has shape \(2, 39\); expected \(M, N\) = \(2, 40\)"):
        Solution(sol.q, sol.tau[:, :-1], sol.Pu, sol.Ps)
    bad = sol.Ps.copy()
    bad[1, 3] = np.nan
    with pytest.raises(ShapeError, match=r"Ps holds NaN or inf \(first at index \[1, 3\]\)"):
        Solution(sol.q, sol.tau, sol.Pu, bad)
    with pytest.raises(ShapeError, match=r"q has shape \(2, 41\)"):
        Solution(sol.q[..., 0], sol.tau, sol.Pu, sol.Ps)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_file_round_trip_is_exact(tmp_path, suffix):
    sc = Scenario.preset("reference", T=10.0)
    rng = np.random.default_rng(1)
    init = Solution.initial(sc)
    sol = Solution(init.q + rng.normal(0, 0.1, init.q.shape), rng.random(init.tau.shape), init.Pu, init.Ps)
    back = Solution.load(sol.save(tmp_path / f"s{suffix}"), sc)
    for k in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(back, k), getattr(sol, k))


def test_bad_solution_files(tmp_path):
    sc = Scenario.preset("reference")
    with pytest.raises(SolutionFileError, match="does not exist"):
        Solution.load(tmp_path / "nope.npz")
    path = Solution.initial(sc.replace(T=10.0)).save(tmp_path / "short.npz")
    with pytest.raises(SolutionFileError, match=r"has M=2, N=20; the scenario needs M=2, N=40"):
        Solution.load(path, sc)
    (tmp_path / "junk.json").write_text('{"q": 1}')
    with pytest.raises(SolutionFileError, match="has no format tag; expected format 'skycache-solution-1'"):
        Solution.load(tmp_path / "junk.json")
    with pytest.raises(SolutionFileError, match="suffix must be .npz or .json"):
        Solution.initial(sc).save(tmp_path / "s.txt")
    with pytest.raises(SolutionFileError, match=r"the solution has M=2, N=40; the scenario needs M=2, N=20"):
        Solution.initial(sc).save(tmp_path / "s.npz", sc.replace(T=10.0))


def _random_solution(sc: Scenario, seed: int = 2) -> Solution:
    rng = np.random.default_rng(seed)
    init = Solution.initial(sc)
    return Solution(
        init.q + rng.normal(0, 0.1, init.q.shape),
        rng.random(init.tau.shape),
        rng.random(init.Pu.shape) * 1e-2,
        rng.random(init.Ps.shape) * 1e-2,
    )


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_file_embeds_scenario_solver_and_provenance(tmp_path, suffix, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["skycache", "solve", "--set", "c_r=0.9"])
    sc = Scenario.preset("paper", T=6.0, c_r=0.9, S=12.5e6)
    sol = _random_solution(sc)
    solver = {"algorithm": "bcd", "scheme": "com", "config": {"max_outer": 2, "tau_bounds": [0.1, 0.9]}}
    file = SolutionFile.read(sol.save(tmp_path / f"s{suffix}", sc, solver))
    assert file.scenario == sc and file.solver == solver
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(file.solution, k), getattr(sol, k))
    prov = file.provenance
    assert prov["command"] == ["skycache", "solve", "--set", "c_r=0.9"]
    assert (
        prov["versions"]["numpy"] == np.__version__
        and prov["versions"]["python"] == platform.python_version()
    )
    assert prov["machine"]["cores"] >= 1 and prov["machine"]["host"] == socket.gethostname()
    assert Solution.load(tmp_path / f"s{suffix}").N == 12  # checked against the embedded scenario


def test_run_folder_reads_its_npz_first_then_its_json(tmp_path, short_scenario):
    sc = short_scenario
    sol = _random_solution(sc)
    sol.save(tmp_path / "solution.json", sc)
    assert SolutionFile.read(tmp_path).path == tmp_path / "solution.json"
    sol.save(tmp_path / "solution.npz", sc)
    assert SolutionFile.read(tmp_path).path == tmp_path / "solution.npz"
    np.testing.assert_array_equal(Solution.load(tmp_path).q, sol.q)
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        SolutionFileError, match=r"run folder '.*empty' holds neither solution.npz nor solution.json"
    ):
        Solution.load(tmp_path / "empty")


def test_solve_result_save_writes_four_files_with_provenance(tmp_path):
    sc = Scenario.preset("reference", T=5.0, c_r=0.9)
    sol = Solution.initial(sc)
    result = SolveResult(
        algorithm="ga",
        scheme="com",
        scenario=sc,
        solution=sol,
        evaluation=evaluate_solution(sc, sol),
        history=np.array([1e6, 2e6]),
        iterations=2,
        evaluations=40,
        timings={"total": float("nan")},
        status="max_generations",
        seed=3,
        info={"config": {"population": 16}},
    )
    paths = result.save(tmp_path / "run")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "scenario.toml",
        "solution.json",
        "solution.npz",
        "summary.json",
    ]  # no temporary file left
    assert Scenario.from_toml(paths["scenario"]) == sc
    text = paths["summary"].read_text()
    summary = json.loads(text, parse_constant=_no_constant)
    assert summary["timings_s"]["total"] is None and summary["non_finite"] == {"timings_s.total": "nan"}
    assert summary["scenario"] == sc.to_dict() and summary["solver"]["config"] == {"population": 16}
    assert summary["solver"]["seed"] == 3 and summary["provenance"]["versions"]["numpy"] == np.__version__
    assert summary["total_throughput_mbit"] == pytest.approx(
        evaluate_solution(sc, sol).throughput.sum() / 1e6
    )
    for name in ("npz", "json"):
        file = SolutionFile.read(paths[name])
        assert (
            file.scenario == sc
            and file.solver["algorithm"] == "ga"
            and file.solver["config"] == {"population": 16}
        )


def _no_constant(token):
    raise AssertionError(f"non-standard JSON token {token}")


def test_finite_json_reports_every_non_finite_value():
    text = finite_json(
        {"a": [1.0, float("inf")], "b": {"c": np.float64("nan")}, "d": np.array([-np.inf, 2.0])}
    )
    data = json.loads(text, parse_constant=_no_constant)
    assert data == {
        "a": [1.0, None],
        "b": {"c": None},
        "d": [None, 2.0],
        "non_finite": {"a[1]": "inf", "b.c": "nan", "d[0]": "-inf"},
    }
    assert "non_finite" not in json.loads(finite_json({"x": 1.5}))


def test_an_interrupted_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = write_atomic(tmp_path / "summary.json", "old")
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # as open() would create it, not mkstemp's 0600

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(path, "new")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_versions_name_the_compute_packages_only_once_imported(monkeypatch):
    monkeypatch.delitem(sys.modules, "taichi", raising=False)
    assert "taichi" not in versions()
    fake = types.ModuleType("taichi")
    fake.__version__ = "9.9"
    monkeypatch.setitem(sys.modules, "taichi", fake)
    try:
        expected = importlib.metadata.version("taichi")  # the installed distribution wins over __version__
    except importlib.metadata.PackageNotFoundError:
        expected = "9.9"
    assert versions()["taichi"] == expected


def test_utc_now_is_iso_to_the_second_or_readable_to_the_minute():
    import datetime as dt

    before = dt.datetime.now(dt.UTC).replace(microsecond=0)
    stamp = dt.datetime.fromisoformat(utc_now())
    after = dt.datetime.now(dt.UTC)
    assert stamp.utcoffset() == dt.timedelta(0) and stamp.microsecond == 0 and before <= stamp <= after
    readable = dt.datetime.strptime(utc_now(readable=True), "%Y-%m-%d %H:%M UTC").replace(tzinfo=dt.UTC)
    assert before.replace(second=0) <= readable <= after


def test_benchmarks_record_every_installed_compute_package_from_the_one_list():
    from skycache.bench.harness.measured_on import TOOLS, package_versions

    def installed(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    recorded = package_versions()
    for dist in ("skycache", "numpy", *IMPORTED_PACKAGES.values(), *TOOLS):
        assert recorded.get(dist) == installed(dist), dist
    assert {"casadi", "clarabel", "highspy", "cvxpy", "warp-lang", "taichi", "torch"} <= set(
        IMPORTED_PACKAGES.values()
    )
    assert recorded["python"] == platform.python_version() and installed_versions() == {
        k: v for k, v in recorded.items() if k not in TOOLS
    }
