"""``skycache solve --algo drl``: options without torch, the install hint, a tiny end-to-end run."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from skycache.drl import config as drl_config
from skycache.cli import main
from skycache.solution import Solution

HAVE_DRL = all(importlib.util.find_spec(m) is not None for m in drl_config.REQUIRED_MODULES)


def test_add_options_imports_no_torch():
    code = ("import argparse, sys; from skycache.drl import cli; p = argparse.ArgumentParser(); cli.add_options(p); "
            "a = p.parse_args(['--episodes', '7']); "
            "print(a.episodes, a.drl_actor_lr, a.drl_critic_lr, a.drl_batch, "
            "'torch' in sys.modules, 'stable_baselines3' in sys.modules, 'gymnasium' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["7", "0.0001", "0.001", "64", "False", "False", "False"]


def test_missing_extra_prints_the_install_command(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(drl_config, "REQUIRED_MODULES", {"skycache_no_such_module": "stable-baselines3"})
    rc = main(["solve", "--algo", "drl", "--quiet", "--set", "T=2", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == "skycache: error: --algo drl needs stable-baselines3: pip install 'skycache[drl]'"


def test_bad_network_option_is_a_one_line_error(tmp_path, capsys):
    if not HAVE_DRL:
        pytest.skip("the drl extra is not installed: pip install 'skycache[drl]'")
    rc = main(["solve", "--algo", "drl", "--quiet", "--drl-net", "64,x", "--out", str(tmp_path / "run")])
    assert rc == 2
    assert "--drl-net" in capsys.readouterr().err


def test_solve_writes_solution_summary_and_model(tmp_path, capsys):
    if not HAVE_DRL:
        pytest.skip("the drl extra is not installed: pip install 'skycache[drl]'")
    out = tmp_path / "run"
    rc = main(["solve", "--algo", "drl", "--quiet", "--episodes", "3", "--drl-net", "8,8",
               "--drl-learning-starts", "5", "--set", "T=2", "--seed", "1", "--out", str(out)])
    assert rc == 0
    assert (out / "drl_model.zip").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algorithm"] == "drl" and summary["info"]["episodes"] == 3
    assert summary["info"]["model_path"] == str(out / "drl_model.zip")
    assert set(summary["timings_s"]) == {"train", "inference", "total"}
    sol = Solution.load(out / "solution.npz")
    assert sol.q.shape == (2, 5, 3)
    np.testing.assert_array_equal(sol.q[:, -1], [[20, 10, 10], [20, 10, 5]])
    assert "drl (numpy/cpu)" in capsys.readouterr().out
