"""``skycache solve --algo drl``: options without torch, the install hint, DRLConfig checks, tiny end-to-end runs."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from skycache.cli import main
from skycache.drl import config as drl_config
from skycache.errors import ConfigError
from skycache.solution import Solution

HAVE_DRL = all(importlib.util.find_spec(m) is not None for m in drl_config.REQUIRED_MODULES)


def test_drl_options_are_listed_without_importing_torch():
    code = (
        "import contextlib, io, sys\n"
        "from skycache.cli import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        "    main(['solve', '--help'])\n"
        "print(all(f in out.getvalue() for f in ('--drl-agent', '--drl-actor-lr', '--drl-critic-lr')), "
        "'torch' in sys.modules, 'stable_baselines3' in sys.modules, 'gymnasium' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["True", "False", "False", "False"]


def test_missing_extra_prints_the_install_command(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(drl_config, "REQUIRED_MODULES", {"skycache_no_such_module": "stable-baselines3"})
    rc = main(["solve", "--algo", "drl", "--quiet", "--set", "T=2", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == "skycache: error: --algo drl needs stable-baselines3: pip install 'skycache[drl]'"


def test_bad_network_option_is_a_one_line_error(tmp_path, capsys):
    if not HAVE_DRL:
        pytest.skip("the drl extra is not installed: pip install 'skycache[drl]'")
    rc = main(["solve", "--algo", "drl", "--quiet", "--drl-net-arch", "64,x", "--out", str(tmp_path / "run")])
    assert rc == 2
    assert "--drl-net-arch" in capsys.readouterr().err


@pytest.mark.parametrize(("agent", "model"), [("lean", "drl_model.pt"), ("sb3", "drl_model.zip")])
def test_solve_writes_solution_summary_and_model(tmp_path, capsys, agent, model):
    if not HAVE_DRL:
        pytest.skip("the drl extra is not installed: pip install 'skycache[drl]'")
    out = tmp_path / "run"
    rc = main(
        [
            "solve",
            "--algo",
            "drl",
            "--quiet",
            "--episodes",
            "3",
            "--drl-net-arch",
            "8,8",
            "--drl-agent",
            agent,
            "--drl-learning-starts",
            "5",
            "--set",
            "T=2",
            "--seed",
            "1",
            "--out",
            str(out),
        ]
    )
    assert (out / model).is_file()
    summary = json.loads((out / "summary.json").read_text())
    # T = 2 s cannot deliver S = 70 Mbit (29c): the result says so, and the CLI exits 3 for it
    assert (summary["status"], rc) in {("episodes", 0), ("infeasible", 3)}
    assert summary["algorithm"] == "drl" and summary["info"]["episodes"] == 3
    assert summary["info"]["model_path"] == str(out / model)
    assert summary["info"]["agent"] == agent
    assert set(summary["timings_s"]) == {"train", "inference", "total"}
    sol = Solution.load(out / "solution.npz")
    assert sol.q.shape == (2, 5, 3)
    np.testing.assert_array_equal(sol.q[:, -1], [[20, 10, 10], [20, 10, 5]])
    printed = capsys.readouterr().out
    assert printed.startswith("drl") and "numpy/cpu" in printed


NAN, INF = math.nan, math.inf
BAD = {
    "episodes": [
        (0, "an integer >= 1"),
        (2.0, "an integer >= 1"),
        ("10", "an integer"),
        (None, "an integer"),
        (True, "an integer"),
    ],
    "actor_lr": [
        (0.0, "a number in (0, 1]"),
        (1.5, "(0, 1]"),
        (NAN, "(0, 1]"),
        (INF, "(0, 1]"),
        ("1e-4", "(0, 1]"),
        (None, "(0, 1]"),
        (True, "(0, 1]"),
    ],
    "critic_lr": [(0.0, "a number in (0, 1]"), (-1e-3, "(0, 1]"), (NAN, "(0, 1]")],
    "batch_size": [(0, "an integer >= 1"), (64.0, "an integer"), (False, "an integer")],
    "gamma": [(0.0, "a number in (0, 1]"), (1.01, "(0, 1]"), (NAN, "(0, 1]"), ("0.99", "(0, 1]")],
    "polyak": [(0.0, "a number in (0, 1]"), (2.0, "(0, 1]"), (INF, "(0, 1]"), (None, "(0, 1]")],
    "net_arch": [
        ((), "a non-empty sequence of hidden-layer widths, integers >= 1"),
        ((64, 0), "integers >= 1"),
        ((64.0, 32), "integers >= 1"),
        ((True, 8), "integers >= 1"),
        ("400,300", "hidden-layer widths"),
        (64, "hidden-layer widths"),
        (None, "hidden-layer widths"),
    ],
    "noise_sigma": [(-0.1, "a finite number >= 0"), (NAN, ">= 0"), (INF, ">= 0"), ("0.1", ">= 0")],
    "noise_final": [(-0.5, "a finite number >= 0"), (NAN, ">= 0"), ("0.2", ">= 0")],
    "lr_final": [(0.0, "a number in (0, 1]"), (1.5, "(0, 1]"), (INF, "(0, 1]")],
    "eval_every": [(0, "an integer >= 1"), (2.5, "an integer"), (None, "an integer")],
    "rollback": [(-0.1, "a number in [0, 1]"), (1.5, "[0, 1]"), (NAN, "[0, 1]"), ("0.9", "[0, 1]")],
    "repair_training": [(1, "true or false"), ("yes", "true or false"), (None, "true or false")],
    "action_l2": [(-1.0, "a finite number >= 0 or None"), (NAN, ">= 0"), ("1", ">= 0")],
    "learning_starts": [(-1, "an integer >= 0"), (1.5, "an integer >= 0"), (None, "an integer")],
    "buffer_size": [(0, "an integer >= 1"), (1e6, "an integer >= 1")],
    "seed": [
        (-1, "an integer in [0, 4294967295]"),
        (2**32, "[0, 4294967295]"),
        (1.0, "an integer"),
        (None, "an integer"),
        (True, "an integer"),
    ],
    "torch_threads": [(0, "an integer >= 1"), ("1", "an integer")],
    "torch_device": [("tpu", "one of cpu, cuda"), (None, "one of cpu, cuda"), ("cuda:0", "one of cpu, cuda")],
    "agent": [("torch", "one of lean, sb3"), (None, "one of lean, sb3"), ("SB3", "one of lean, sb3")],
    "base_path": [("line", "one of initial, straight"), (None, "one of initial, straight")],
    "model_path": [(3, "a file path (str or Path) or None"), ("", "a file path")],
    "reward": [
        (3, "RewardWeights or a mapping of w_29d, w_29b, w_29c"),
        ({"w_29e": 1.0}, "has no weight 'w_29e'"),
        ({"w_29b": -1.0}, "reward weight w_29b must be a finite number >= 0"),
    ],
}
"""DRLConfig setting -> (bad value, part of the expected message); every setting has some."""


def test_every_drl_setting_has_bad_value_cases():
    assert set(BAD) == {f.name for f in dataclasses.fields(drl_config.DRLConfig)}


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [(name, value, message) for name, cases in BAD.items() for value, message in cases],
    ids=lambda x: repr(x)[:30],
)
def test_bad_setting_is_a_one_line_config_error_naming_it(name, value, message):
    with pytest.raises(ConfigError) as info:
        drl_config.DRLConfig(**{name: value})
    text = str(info.value)
    assert isinstance(info.value, drl_config.DrlConfigError) and isinstance(info.value, ValueError)
    assert message in text and "\n" not in text
    assert text.startswith((f"DRL setting {name} ", "reward weight w_29b "))


@pytest.mark.parametrize("value", [-1.0, NAN, INF, "2", None, True])
@pytest.mark.parametrize("name", ["w_29d", "w_29b", "w_29c"])
def test_bad_reward_weight_is_a_config_error(name, value):
    with pytest.raises(ConfigError, match=f"^reward weight {name} must be a finite number >= 0, got "):
        drl_config.RewardWeights(**{name: value})


def test_numpy_scalars_are_accepted_and_stored_as_plain_python_values(tmp_path):
    c = drl_config.DRLConfig(
        episodes=np.int64(3),
        actor_lr=np.float32(0.5),
        gamma=np.float64(0.9),
        net_arch=[np.int32(16), 8],
        seed=np.uint32(7),
        learning_starts=np.int8(0),
        model_path=tmp_path / "m.zip",
        reward={"w_29d": np.float64(1.5)},
    )
    assert (c.episodes, c.actor_lr, c.gamma, c.net_arch, c.seed, c.learning_starts) == (
        3,
        0.5,
        0.9,
        (16, 8),
        7,
        0,
    )
    assert [type(v) for v in (c.episodes, c.actor_lr, c.gamma, c.seed, *c.net_arch)] == [
        int,
        float,
        float,
        int,
        int,
        int,
    ]
    assert c.model_path == str(tmp_path / "m.zip")
    assert c.reward == drl_config.RewardWeights(w_29d=1.5) and type(c.reward.w_29d) is float
    assert json.loads(json.dumps(c.to_dict()))["net_arch"] == [16, 8]


def test_out_of_range_option_exits_2_before_training(tmp_path, capsys):
    rc = main(["solve", "--algo", "drl", "--quiet", "--drl-gamma", "nan", "--out", str(tmp_path / "run")])
    assert rc == 2 and not (tmp_path / "run").exists()
    assert capsys.readouterr().err == "skycache: error: --drl-gamma must be a number in (0, 1], got nan\n"
