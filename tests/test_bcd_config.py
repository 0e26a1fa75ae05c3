"""BCDConfig: every option is checked on construction (type and range), with one-line ConfigErrors."""

from __future__ import annotations

import dataclasses
import json
import math

import cvxpy as cp
import numpy as np
import pytest

from skycache.bcd import BCDConfig
from skycache.bcd.config import CANON_BACKENDS
from skycache.cli import main
from skycache.errors import ConfigError

INSTALLED = cp.installed_solvers()
NAN, INF = math.nan, math.inf

BAD = {
    "tau_bounds": [
        ((0.5, 0.2), "two numbers (low, high) with 0 <= low <= high <= 1"),
        ((0.1,), "two numbers"),
        ((-0.1, 0.5), "0 <= low"),
        ((0.1, 1.5), "<= 1"),
        ((0.1, NAN), "two numbers"),
        ((True, 0.5), "two numbers"),
        ("ab", "two numbers"),
        (None, "two numbers"),
        ({"low": 0.1, "high": 0.9}, "two numbers"),
    ],
    "epsilon": [
        (0.0, "a number in (0, 1)"),
        (1.0, "a number in (0, 1)"),
        (NAN, "(0, 1)"),
        (INF, "(0, 1)"),
        ("1e-4", "(0, 1)"),
        (True, "(0, 1)"),
    ],
    "max_inner": [
        (0, "an integer >= 1"),
        (2.5, "an integer >= 1"),
        (np.float64(3.0), "an integer"),
        ("3", "an integer"),
        (None, "an integer"),
        (True, "an integer"),
        (INF, "an integer"),
    ],
    "max_outer": [
        (0, "an integer >= 1"),
        (-3, "an integer >= 1"),
        (False, "an integer"),
        ("10", "an integer"),
    ],
    "solver": [
        ("NOPE", f"is not an installed cvxpy solver; installed: {', '.join(INSTALLED)}"),
        (None, "is not an installed cvxpy solver"),
        (3, "is not an installed cvxpy solver"),
    ],
    "lp_solver": [
        ("NOPE", f"is not an installed cvxpy solver; installed: {', '.join(INSTALLED)}"),
        (None, "is not an installed cvxpy solver"),
    ],
    "solver_options": [
        ("max_iter=5", "a dict of keyword arguments"),
        ({1: 2}, "(str keys)"),
        (None, "a dict"),
        ({"verbose": True}, "must not set verbose"),
        ({"solver": "SCS", "max_iter": 3}, "must not set solver"),
    ],
    "canon_backend": [("FAST", f"one of {', '.join(CANON_BACKENDS)} or None"), (3, "one of CPP")],
    "dts": [("magic", "one of closed-form, lp"), (None, "one of closed-form, lp"), (1, "one of")],
    "acceptance": [("strict", "one of monotone, paper"), (None, "one of monotone, paper"), (1, "one of")],
    "starts": [
        ("all", "one of initial, structured, an integer in [1, 5] or None"),
        (0, "an integer in [1, 5]"),
        (6, "an integer in [1, 5]"),
        (True, "an integer in [1, 5]"),
        (2.0, "an integer in [1, 5]"),
        ([], "an integer in [1, 5]"),
    ],
    "power_surrogate": [("minoriser", "one of exact, paper"), (None, "one of exact, paper")],
    "workers": [
        (0, "an integer >= 1 or None"),
        (True, "an integer >= 1 or None"),
        (1.5, "an integer"),
        ("2", "an integer"),
    ],
    "stall_starts": [
        (0, "an integer >= 1 or None"),
        (True, "an integer >= 1 or None"),
        (2.0, "an integer"),
    ],
    "verbose": [
        (3, "an integer in [0, 2]"),
        (-1, "an integer in [0, 2]"),
        (True, "an integer in [0, 2]"),
        (None, "an integer in [0, 2]"),
        (1.0, "an integer in [0, 2]"),
    ],
}
"""Option -> (bad value, part of the expected message); every option of BCDConfig has some."""


def test_every_option_has_bad_value_cases():
    assert set(BAD) == {f.name for f in dataclasses.fields(BCDConfig)}


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [(name, value, message) for name, cases in BAD.items() for value, message in cases],
    ids=lambda x: repr(x)[:30],
)
def test_bad_value_is_a_one_line_config_error_naming_the_option(name, value, message):
    with pytest.raises(ConfigError) as info:
        BCDConfig(**{name: value})
    text = str(info.value)
    assert text.startswith(f"BCD option {name} ") and message in text and "\n" not in text
    assert isinstance(info.value, ValueError)


def test_defaults_are_the_authors_settings_with_monotone_acceptance():
    c = BCDConfig()
    assert (c.tau_bounds, c.epsilon, c.max_inner, c.max_outer) == ((0.1, 0.9), None, 20, 10)
    assert c.stop_epsilon() == 1e-5 and BCDConfig(acceptance="paper").stop_epsilon() == 1e-4
    assert BCDConfig(acceptance="paper", epsilon=1e-3).stop_epsilon() == 1e-3
    assert (c.solver, c.lp_solver, c.canon_backend, c.dts, c.power_surrogate) == (
        "CLARABEL",
        "CLARABEL",
        "COO",
        "closed-form",
        "exact",
    )
    assert (c.solver_options, c.workers, c.verbose) == ({}, None, 0)
    assert (c.acceptance, c.starts) == ("monotone", None)


def test_numpy_scalars_and_lists_are_stored_as_plain_python_values():
    c = BCDConfig(
        tau_bounds=np.array([0.0, 1.0]),
        epsilon=np.float32(0.25),
        max_inner=np.int64(3),
        max_outer=np.int32(2),
        workers=np.int16(2),
        verbose=np.int8(1),
        canon_backend=None,
    )
    assert c.tau_bounds == (0.0, 1.0) and type(c.tau_bounds) is tuple
    assert all(type(x) is float for x in c.tau_bounds)
    assert type(c.epsilon) is float and c.epsilon == 0.25
    assert [type(v) for v in (c.max_inner, c.max_outer, c.workers, c.verbose)] == [int] * 4
    assert (c.max_inner, c.max_outer, c.workers, c.verbose) == (3, 2, 2, 1)
    assert BCDConfig(tau_bounds=[0.2, 0.8]).tau_bounds == (0.2, 0.8)
    # what the BCD reports as info["config"] is plain JSON
    json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(c).items()})


def test_a_solver_without_the_subproblems_cones_is_refused_listing_those_that_have_them():
    linear_only = next((s for s in ("HIGHS", "SCIPY", "OSQP") if s in INSTALLED), None)
    if linear_only is None:
        pytest.skip("no LP/QP-only cvxpy solver installed")
    with pytest.raises(
        ConfigError,
        match=f"BCD option solver = '{linear_only}' cannot solve the trajectory and "
        "power subproblems .second-order and exponential cones.; installed "
        "cvxpy solvers that can: CLARABEL",
    ):
        BCDConfig(solver=linear_only)
    assert BCDConfig(lp_solver=linear_only).lp_solver == linear_only  # an LP solver is fine for P1^tau


def test_unknown_cvxpy_solver_fails_in_the_cli_before_any_work(monkeypatch, tmp_path, capsys):
    def must_not_run(*args, **kwargs):
        raise AssertionError("the BCD started although its options are invalid")

    monkeypatch.setattr("skycache.bcd.solver.solve", must_not_run)
    out = tmp_path / "run"
    rc = main(
        ["solve", "--algo", "bcd", "--quiet", "--set", "T=5", "--out", str(out), "--bcd-solver", "NOPE"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert err == (
        f"skycache: error: --bcd-solver 'NOPE' is not an installed cvxpy solver; "
        f"installed: {', '.join(INSTALLED)}\n"
    )
