"""The solver registry (skycache/solvers.py): entries, errors, one table for ``skycache solve`` and the harness;
and the harness's source fingerprint (bench/harness/fingerprint.py), which must cover each solver's own code and the kernels."""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import shutil
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from skycache import Scenario
from skycache.bench.harness import fingerprint
from skycache.bench.harness import solve_case as bench_solvers
from skycache.bench.harness.experiments import Case
from skycache.cli import build_parser, main
from skycache.cli.solve_cmd import config_from_args
from skycache.drl import config as drl_config
from skycache.errors import BackendUnavailableError, ConfigError
from skycache.schemes import make_scheme
from skycache.solution import Solution
from skycache.solvers import SOLVERS, SolverEntry, available_solvers, get_solver, solve

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"best": "skycache.portfolio"}
"""Entries whose module is not ``skycache.<name>``."""
HAVE_DRL = all(importlib.util.find_spec(m) is not None for m in drl_config.REQUIRED_MODULES)


# ---------------------------------------------------------------- the entries


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_entry_names_an_importable_config_class(name):
    entry = SOLVERS[name]
    assert entry.name == name and entry.package == PACKAGES.get(name, f"skycache.{name}")
    assert entry.description and "\n" not in entry.description
    cls = entry.config_type()
    assert dataclasses.is_dataclass(cls) and cls.__name__ == entry.config_class
    assert entry.make_config() == cls() == entry.make_config({})


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_the_cli_defaults_are_the_config_defaults(name):
    args = build_parser().parse_args(["solve", "--algo", name])
    assert config_from_args(get_solver(name), args) == get_solver(name).config_type()()


def test_the_common_seed_reaches_every_seeded_config():
    parser = build_parser()
    seeded = [
        n for n in SOLVERS if "seed" in {f.name for f in dataclasses.fields(get_solver(n).config_type())}
    ]
    assert seeded == ["ga", "nlp", "drl", "best"]
    for name in seeded:
        args = parser.parse_args(["solve", "--algo", name, "--seed", "3"])
        assert config_from_args(get_solver(name), args).seed == 3


def test_extras_are_declared_in_pyproject():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert {e.name: e.extra for e in SOLVERS.values()} == {
        "bcd": None,
        "ga": None,
        "nlp": None,
        "drl": "drl",
        "best": None,
    }
    assert all(e.extra in extras for e in SOLVERS.values() if e.extra is not None)


def test_unknown_solver_lists_the_registered_ones():
    with pytest.raises(
        ConfigError, match=r"^unknown solver 'nlpx'; available solvers: bcd, ga, nlp, drl, best$"
    ):
        get_solver("nlpx")
    with pytest.raises(ConfigError, match="unknown solver 'nlpx'"):
        solve("nlpx", make_scheme(Scenario.preset("reference")))


def test_settings_with_an_unknown_option_list_the_options():
    with pytest.raises(
        ConfigError, match=r"^BCDConfig has no option 'max_iter'; options: tau_bounds, epsilon, "
    ):
        get_solver("bcd").make_config({"max_inner": 3, "max_iter": 5})
    assert get_solver("bcd").make_config({"tau_bounds": [0.0, 1.0]}).tau_bounds == (0.0, 1.0)


def test_a_config_of_another_solver_is_refused(short_scenario):
    ga_config = get_solver("ga").make_config()
    with pytest.raises(ConfigError, match=r"^solver 'bcd' takes a BCDConfig, got GAConfig$"):
        solve("bcd", make_scheme(short_scenario), ga_config)


def test_available_solvers_import_each_solver_and_drop_what_cannot(monkeypatch):
    assert available_solvers(("bcd", "ga")) == ("bcd", "ga")
    assert ("drl" in available_solvers()) == HAVE_DRL
    monkeypatch.setattr(drl_config, "REQUIRED_MODULES", {"skycache_no_such_module": "stable-baselines3"})
    assert available_solvers() == ("bcd", "ga", "nlp", "best")
    with pytest.raises(
        BackendUnavailableError, match=r"needs stable-baselines3: pip install 'skycache\[drl\]'"
    ):
        solve("drl", make_scheme(Scenario.preset("reference", T=2.0)))


# ---------------------------------------------------------------- one table for CLI and harness

FAKE_PACKAGE = {
    "__init__.py": """
        from dataclasses import dataclass

        import numpy as np

        from skycache.kernels.numpy_backend import evaluate_solution
        from skycache.result import SolveResult
        from skycache.solution import Solution

        CALLS = []


        @dataclass(frozen=True)
        class FakeConfig:
            level: int = 1
            seed: int = 0


        def solve(scheme, config, backend="numpy", device="cpu", progress=None):
            CALLS.append((scheme, config, backend, device))
            sol = Solution.initial(scheme.scenario)
            return SolveResult(algorithm="fake", scheme=scheme.name, scenario=scheme.scenario, solution=sol,
                               evaluation=evaluate_solution(scheme.scenario, sol), history=np.zeros(1),
                               iterations=0, evaluations=1, timings={"total": 0.0}, status="done",
                               backend=backend, device=device, seed=config.seed)
        """,
}


def _case(algorithm: str, config: dict, scheme: str = "3d-op", seed: int = 5) -> Case:
    return Case(
        experiment="test",
        mode="quick",
        panel="p",
        x_name="T",
        x=5.0,
        algorithm=algorithm,
        variant="default",
        scheme=scheme,
        H=5.0,
        preset="reference",
        overrides={"T": 5.0, "S": 10e6},
        config=config,
        backend="numpy",
        device="cpu",
        seed=seed,
    )


def test_skycache_solve_and_the_harness_call_the_same_registered_solver(monkeypatch, tmp_path):
    package = tmp_path / "pkg" / "skc_fake_solver"
    package.mkdir(parents=True)
    for name, text in FAKE_PACKAGE.items():
        (package / name).write_text(textwrap.dedent(text))
    monkeypatch.syspath_prepend(str(tmp_path / "pkg"))
    monkeypatch.setitem(SOLVERS, "fake", SolverEntry("fake", "skc_fake_solver", "FakeConfig", "test double"))
    fake = importlib.import_module("skc_fake_solver")
    try:
        assert (
            main(
                [
                    "solve",
                    "--algo",
                    "fake",
                    "--fake-level",
                    "3",
                    "--seed",
                    "5",
                    "--scheme",
                    "3d-op",
                    "--set",
                    "T=5",
                    "--set",
                    "S=10e6",
                    "--quiet",
                    "--out",
                    str(tmp_path / "run"),
                ]
            )
            == 0
        )
        result = bench_solvers.solve_case(_case("fake", {"level": 3}))
    finally:
        sys.modules.pop("skc_fake_solver", None)
    from_cli, from_harness = fake.CALLS
    assert from_cli == from_harness
    scheme, config, backend, device = from_cli
    assert (scheme.name, scheme.scenario.M, scheme.scenario.c_r, config.level, config.seed) == (
        "3d-op",
        1,
        0.9,
        3,
        5,
    )
    assert (backend, device, result.algorithm) == ("numpy", "cpu", "fake")
    assert "fake" in bench_solvers.available_algorithms(("fake",))


def test_skycache_solve_and_the_harness_give_the_same_bcd_solution(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "solve",
                "--algo",
                "bcd",
                "--scheme",
                "com",
                "--set",
                "T=5",
                "--set",
                "S=10e6",
                "--quiet",
                "--out",
                str(out),
                "--bcd-max-outer",
                "2",
                "--bcd-max-inner",
                "3",
                "--bcd-workers",
                "1",
            ]
        )
        == 0
    )
    result = bench_solvers.solve_case(
        _case("bcd", {"max_outer": 2, "max_inner": 3, "workers": 1}, scheme="com")
    )
    from_cli = Solution.load(out / "solution.npz")
    for name in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(from_cli, name), getattr(result.solution, name))
    assert result.info["config"]["max_outer"] == 2 and result.evaluation.feasible.all()


# ---------------------------------------------------------------- source fingerprint (bench/harness/fingerprint.py)


def test_fingerprinted_files_are_the_solvers_own_the_kernels_and_the_ground():
    names = [name for name, _ in fingerprint.source_files("bcd", "numpy")]
    packages = {name.split("/")[0] for name in names}
    assert packages == {"skycache.bcd", "skycache.kernels", "skycache"}
    bcd_dir = fingerprint.source_roots("bcd")["skycache.bcd"]
    # every module of the solver but its CLI options and its memory pre-flight (which refuses before a
    # solve and computes nothing stored)
    own = {f"skycache.bcd/{p.name}" for p in bcd_dir.glob("*.py") if p.name not in ("cli.py", "limits.py")}
    assert own <= set(names)
    assert {
        "skycache.kernels/numpy_backend.py",
        "skycache/scenario.py",
        "skycache/schemes.py",
        "skycache/presets/reference.toml",
    } <= set(names)
    assert not any(
        n in names
        for n in (
            "skycache.bcd/cli.py",
            "skycache/plotting.py",
            "skycache/progress.py",
            "skycache.kernels/warp_backend.py",
            "skycache.kernels/taichi_backend.py",
        )
    )
    assert not any(n.startswith("skycache/cli/") for n in names)
    warp = {name for name, _ in fingerprint.source_files("ga", "warp")}
    assert {"skycache.ga/warp_engine.py", "skycache.kernels/warp_backend.py"} <= warp
    assert not any("taichi_" in n for n in warp) and not any(n.startswith("skycache.bcd/") for n in warp)
    assert len({fingerprint.source_fingerprint(a, "numpy") for a in ("bcd", "ga")}) == 2


@pytest.fixture()
def copied_sources(tmp_path, monkeypatch):
    """The fingerprinted folders of ``bcd`` copied to tmp_path, and source_roots pointed at the copies."""
    roots = fingerprint.source_roots("bcd")
    original = fingerprint.digest_files(fingerprint.source_files("bcd", "numpy"))
    copies = {}
    for package, root in roots.items():
        copies[package] = tmp_path / package
        shutil.copytree(root, copies[package], ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(fingerprint, "source_roots", lambda algorithm: copies)
    return copies, original


def _digest() -> str:
    return fingerprint.digest_files(fingerprint.source_files("bcd", "numpy"))


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def test_fingerprint_follows_code_in_the_kernels_the_solver_and_the_ground(copied_sources):
    copies, original = copied_sources
    assert _digest() == original  # names are package paths: the location does not count
    for package, file in (
        ("skycache.kernels", "numpy_backend.py"),
        ("skycache.bcd", "uav.py"),
        ("skycache", "scenario.py"),
    ):
        path = copies[package] / file
        before = path.read_text()
        _append(path, "\nFINGERPRINT_PROBE = 1\n")
        assert _digest() != original, f"{package}/{file}"
        path.write_text(before)
        assert _digest() == original


def test_fingerprint_ignores_docstrings_comments_and_modules_that_cannot_change_numbers(copied_sources):
    copies, original = copied_sources
    kernel = copies["skycache.kernels"] / "numpy_backend.py"
    text = kernel.read_text()
    first_line = ast.get_docstring(ast.parse(text), clean=False).splitlines()[0]
    assert first_line in text
    kernel.write_text(
        text.replace(first_line, first_line + " Reworded.", 1)
        + '\n\n# a comment\n"""A bare string statement, as an attribute docstring is."""\n'
    )
    (copies["skycache.bcd"] / "cli.py").write_text("CLI_ONLY = 1\n")  # a cli module never counts
    _append(copies["skycache"] / "plotting.py", "\nPLOT_ONLY = 1\n")
    assert _digest() == original


def test_editing_one_backends_code_marks_only_that_backends_results_stale(tmp_path, monkeypatch):
    """The fingerprint follows the import graph: the Taichi GA engine counts for GA solves on Taichi
    only, the Warp kernels for solves on Warp only, the ground (scenario) for every solve."""
    copies = {}
    for package, root in fingerprint.source_roots("best").items():  # ga, bcd, nlp, kernels, ground
        copies[package] = tmp_path / package
        shutil.copytree(root, copies[package], ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(fingerprint, "source_roots", lambda algorithm: copies)
    pairs = [(a, b) for a in ("ga", "bcd", "best") for b in ("numpy", "warp", "taichi")]

    def digests() -> dict[tuple[str, str], str]:
        return {pair: fingerprint.digest_files(fingerprint.source_files(*pair)) for pair in pairs}

    original = digests()
    for package, file, stale in (
        ("skycache.ga", "taichi_engine.py", {("ga", "taichi"), ("best", "taichi")}),
        ("skycache.kernels", "warp_backend.py", {(a, "warp") for a in ("ga", "bcd", "best")}),
        ("skycache", "scenario.py", set(pairs)),
    ):
        path = copies[package] / file
        before = path.read_text()
        _append(path, "\nFINGERPRINT_PROBE = 1\n")
        now = digests()
        assert {pair for pair in pairs if now[pair] != original[pair]} == stale, f"{package}/{file}"
        path.write_text(before)
    assert digests() == original


# ---------------------------------------------------------------- capabilities of a registry entry
def test_an_entry_says_its_backends_devices_preflight_and_artifacts(monkeypatch):
    from skycache.ga import limits
    from skycache.ga.config import GAConfig

    nlp, ga, drl, bcd = (get_solver(n) for n in ("nlp", "ga", "drl", "bcd"))
    assert (nlp.backends, nlp.devices) == (("numpy",), ("cpu",))
    assert set(ga.backends) == {"numpy", "warp", "taichi"} and set(ga.devices) == {"cpu", "cuda"}
    assert drl.model_file(drl_config.DRLConfig(agent="sb3")) == "drl_model.zip"
    assert drl.model_file(drl_config.DRLConfig()) == "drl_model.pt" and bcd.model_file(None) is None
    scheme = make_scheme(Scenario.preset("reference"), "com")
    monkeypatch.setattr(limits, "available_memory", lambda: 2**20)  # 1 MiB free: any GA batch is refused
    with pytest.raises(ConfigError, match=r"^GA option population = 100: B = 2 populations x I = 100"):
        ga.check_before_launch(scheme, GAConfig(population=100))
    bcd.check_before_launch(scheme, None)  # N = 40: ~0.3 GiB, far below any machine's memory
    from skycache.bcd import limits as bcd_limits

    monkeypatch.setattr(bcd_limits, "available_memory", lambda: 2**20)
    with pytest.raises(ConfigError, match=r"^BCD at N = 40 slots \(T = 20 s, dt = 0\.5 s\) needs about"):
        bcd.check_before_launch(scheme, None)
    assert nlp.preflight is None  # the NLP's memory is linear in N: nothing to refuse
