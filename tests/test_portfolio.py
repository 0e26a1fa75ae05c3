"""The portfolio solver ``best`` (skycache/portfolio.py): stages, the per-UAV best, options, command line."""

from __future__ import annotations

import numpy as np
import pytest

from skycache.cli import build_parser
from skycache.cli.solve_cmd import config_from_args
from skycache.errors import ConfigError
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.portfolio import PortfolioConfig, seed_solvers
from skycache.portfolio import solve as portfolio_solve
from skycache.schemes import make_scheme
from skycache.solvers import get_solver, solve

CONFIG = PortfolioConfig(
    seeds=("ga", "bcd"), ga_generations=20, nlp_kinds=("two-phase",), two_phase=1, seed=2
)


@pytest.fixture(scope="module")
def run(small_scenario):
    scheme = make_scheme(small_scenario, "com")
    return scheme, solve("best", scheme, CONFIG)


def test_the_portfolio_is_at_least_each_component(run):
    scheme, best = run
    ga = solve("ga", scheme, get_solver("ga").make_config({"max_generations": 20, "seed": 2}), certify=False)
    bcd = solve("bcd", scheme, certify=False)
    nlp = solve(
        "nlp",
        scheme,
        get_solver("nlp").make_config({"kinds": ["two-phase"], "two_phase": 1, "seed": 2}),
        certify=False,
    )
    assert best.evaluation.feasible.all() and best.algorithm == "best"
    for component in (ga, bcd, nlp):
        assert component.evaluation.feasible.all()
        assert np.all(best.throughput >= component.throughput - 1e-9 * np.abs(component.throughput))
    stages = best.info["stages"]
    assert list(stages) == ["ga", "ga+polish", "bcd", "bcd+polish", "nlp"]
    # the stages are the components run alone (same settings and seed: the same numbers)
    for name, alone in (("ga", ga), ("bcd", bcd), ("nlp", nlp)):
        assert stages[name]["total_throughput_mbit"] == pytest.approx(alone.total_throughput / 1e6, rel=1e-9)
    for m in range(scheme.scenario.M):
        assert best.throughput[m] / 1e6 == pytest.approx(
            max(s["throughput_mbit"][m] for s in stages.values()), rel=1e-12
        )
        assert stages[best.info["chosen"][m]]["throughput_mbit"][m] == pytest.approx(best.throughput[m] / 1e6)


def test_the_portfolio_result_is_the_reference_evaluation_of_its_solution(run):
    scheme, best = run
    np.testing.assert_allclose(evaluate_solution(scheme.scenario, best.solution).throughput, best.throughput)
    assert best.history.shape == (5,) and np.all(np.diff(best.history) >= 0.0)
    assert best.history[-1] == pytest.approx(best.total_throughput)
    assert set(best.timings) == {"ga", "bcd", "polish", "nlp", "total"}
    assert best.timings["total"] >= sum(v for k, v in best.timings.items() if k != "total") - 1e-6
    assert best.status == "completed" and best.seed == 2 and best.info["config"] == CONFIG.to_dict()
    assert best.bound >= best.total_throughput and 0.0 < best.gap <= 1.0


def test_seeds_only_and_nlp_only_portfolios(small_scenario):
    scheme = make_scheme(small_scenario, "2d-2uav", 10.0)
    seeds_only = portfolio_solve(scheme, PortfolioConfig(seeds=("ga",), ga_generations=10, nlp_kinds=()))
    assert list(seeds_only.info["stages"]) == ["ga", "ga+polish"] and seeds_only.status == "seeds"
    nlp_only = portfolio_solve(scheme, PortfolioConfig(seeds=(), nlp_kinds=("two-phase",), two_phase=1))
    assert list(nlp_only.info["stages"]) == ["nlp"] and set(nlp_only.timings) == {"nlp", "total"}
    for result in (seeds_only, nlp_only):
        assert result.evaluation.feasible.all()
        assert np.all(result.solution.q[:, :, 2] == 10.0)  # the scheme's plane is kept


def test_the_default_seed_is_the_bcd_on_numpy_and_the_ga_on_a_device_backend(small_scenario):
    assert seed_solvers(PortfolioConfig(), "numpy") == ("bcd",)
    assert seed_solvers(PortfolioConfig(), "warp") == seed_solvers(PortfolioConfig(), "taichi") == ("ga",)
    assert seed_solvers(PortfolioConfig(seeds=("ga", "bcd")), "numpy") == ("ga", "bcd")
    assert seed_solvers(PortfolioConfig(seeds=()), "warp") == ()
    result = portfolio_solve(make_scheme(small_scenario, "3d-op"), PortfolioConfig(nlp_kinds=("line",)))
    assert (
        list(result.info["stages"]) == ["bcd", "bcd+polish", "nlp"] and result.info["config"]["seeds"] is None
    )


def test_a_spent_time_budget_still_solves_one_start_per_uav(small_scenario):
    scheme = make_scheme(small_scenario, "com")
    result = portfolio_solve(
        scheme, PortfolioConfig(seeds=(), nlp_kinds=("two-phase",), two_phase=3, time_budget_s=1e-6)
    )
    assert result.status == "time_budget" and result.evaluation.feasible.all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"seeds": ("drl",)},
            r"^portfolio option seeds = \('drl',\): must be a list of distinct names from ga, bcd or None \(by backend\)$",
        ),
        ({"seeds": ("ga", "ga")}, "option seeds"),
        ({"seeds": "ga"}, "option seeds"),
        (
            {"nlp_kinds": ("spiral",)},
            r"option nlp_kinds = \('spiral',\): .* from initial, line, hover, two-phase",
        ),
        ({"seeds": (), "nlp_kinds": ()}, "seeds and nlp_kinds are both empty"),
        ({"ga_generations": 0}, r"^portfolio option ga_generations = 0: must be an integer >= 1$"),
        ({"ga_generations": True}, "option ga_generations"),
        ({"hover_points": 2.0}, "option hover_points"),
        ({"two_phase": 0}, "option two_phase"),
        ({"seed": -1}, r"option seed = -1: must be an integer in \[0, 9223372036854775807\]"),
        (
            {"time_budget_s": 0.0},
            r"^portfolio option time_budget_s = 0.0: must be a finite number > 0 \[s\] or None",
        ),
        ({"time_budget_s": float("nan")}, "option time_budget_s"),
        ({"time_budget_s": True}, "option time_budget_s"),
    ],
)
def test_bad_options_raise_a_config_error_naming_them(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        PortfolioConfig(**kwargs)


def test_numpy_scalars_and_lists_are_accepted():
    config = PortfolioConfig(seeds=["bcd"], ga_generations=np.int64(7), time_budget_s=np.float32(2.5))
    assert config.seeds == ("bcd",) and type(config.ga_generations) is int and config.time_budget_s == 2.5
    assert get_solver("best").make_config({"seeds": ["ga", "bcd"]}).seeds == ("ga", "bcd")


def test_the_command_line_flags_build_the_config():
    args = build_parser().parse_args(
        [
            "solve",
            "--algo",
            "best",
            "--best-seeds",
            "bcd,ga",
            "--best-nlp-kinds",
            "two-phase,line",
            "--best-ga-generations",
            "50",
            "--best-time-budget-s",
            "30",
            "--seed",
            "4",
        ]
    )
    assert config_from_args(get_solver("best"), args) == PortfolioConfig(
        seeds=("bcd", "ga"), ga_generations=50, nlp_kinds=("two-phase", "line"), seed=4, time_budget_s=30.0
    )
    with pytest.raises(ConfigError, match="--best-seeds"):
        config_from_args(
            get_solver("best"),
            build_parser().parse_args(["solve", "--algo", "best", "--best-seeds", "ga,nlp"]),
        )


def test_the_ga_seed_stops_when_it_stops_paying(small_scenario):
    """The GA stage stops once its best total fitness gained no more than ga_stall_rtol over
    ga_stall_generations generations; without the rule it runs every generation."""
    scheme = make_scheme(small_scenario, "com")
    kwargs = {"seeds": ("ga",), "ga_generations": 3000, "nlp_kinds": (), "seed": 1}
    stalled = portfolio_solve(scheme, PortfolioConfig(ga_stall_generations=50, ga_stall_rtol=1e-2, **kwargs))
    assert stalled.info["stages"]["ga"]["iterations"] < 3000
    ga = solve(
        "ga",
        scheme,
        get_solver("ga").make_config(
            {"max_generations": 3000, "seed": 1, "stall_generations": 50, "stall_rtol": 1e-2}
        ),
        certify=False,
    )
    assert ga.status == "stall" and ga.iterations == stalled.info["stages"]["ga"]["iterations"]
    history = np.asarray(ga.history)
    gens = np.asarray(ga.info["history_generations"])
    last = gens[-1]
    # no gain above 1 % within the last 50 generations
    window = history[gens >= last - 50]
    assert window[-1] <= window[0] * (1 + 1e-2)
    with pytest.raises(ConfigError, match="option ga_stall_rtol"):
        PortfolioConfig(ga_stall_rtol=-1.0)
    with pytest.raises(ConfigError, match="option ga_stall_generations"):
        PortfolioConfig(ga_stall_generations=0)


def test_the_estimate_names_each_stage(small_scenario):
    from skycache.portfolio import estimate

    est = estimate(make_scheme(small_scenario, "com"), PortfolioConfig(), "warp")
    assert "GA seed <= 10000 generations" in est.detail and "NLP:" in est.detail and est.seconds > 0
    assert (
        "BCD seed (not estimated)"
        in estimate(make_scheme(small_scenario, "com"), PortfolioConfig(), "numpy").detail
    )
