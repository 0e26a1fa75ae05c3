"""GA runs on the numpy engine: elitism, reproducibility, batching, result checks, errors, CLI."""

import json

import numpy as np
import pytest

from skycache import Scenario
from skycache.cli import main
from skycache.errors import InfeasibleError
from skycache.ga.algorithm import run_ga, run_ga_batch
from skycache.ga.config import GAConfig

SMALL = Scenario.preset("reference", T=5.0, S=10e6)  # N = 10, demand reachable in few generations
CFG = GAConfig(population=20, max_generations=40, history_every=2, seed=3)


@pytest.fixture(scope="module")
def result():
    return run_ga(SMALL, CFG)


def test_best_fitness_never_decreases(result):
    assert len(result.history) == CFG.max_generations // CFG.history_every + 1
    assert result.info["history_generations"][-1] == CFG.max_generations
    assert np.all(np.diff(result.history) >= 0)
    assert result.history[-1] > result.history[0]  # it does optimise


def test_best_solution_is_feasible_and_fitness_is_reproduced(result):
    ev = result.evaluation
    assert ev.feasible.all()
    np.testing.assert_allclose(ev.fitness / 1e6, result.info["best_fitness_mbit"], rtol=1e-4)
    np.testing.assert_allclose(ev.fitness / 1e6, result.info["engine_best_fitness_mbit"], rtol=1e-4)
    np.testing.assert_allclose(ev.fitness.sum(), result.history[-1], rtol=1e-4)
    assert result.status == "max_generations" and result.iterations == CFG.max_generations
    assert (
        result.evaluations == sum(result.info["init_draws"]) + CFG.population * CFG.max_generations * SMALL.M
    )
    assert set(result.timings) == {"setup", "init", "loop", "total"}


def test_same_seed_same_result(result):
    again = run_ga(SMALL, CFG)
    assert np.array_equal(again.solution.q, result.solution.q)
    assert np.array_equal(again.solution.tau, result.solution.tau)
    assert np.array_equal(again.history, result.history)
    other = run_ga(SMALL, GAConfig(population=20, max_generations=40, history_every=2, seed=4))
    assert not np.array_equal(other.solution.q, result.solution.q)


def test_batch_equals_separate_runs():
    scenarios = [SMALL, SMALL.replace(P_WPT=3e3)]
    seeds = [1, 5]
    cfg = GAConfig(population=20, max_generations=12, history_every=3, stall_generations=6)
    batch = run_ga_batch(scenarios, cfg, seeds)
    assert len(batch) == 4 and batch[0].info["batch_populations"] == 4 * SMALL.M
    for k, sc in enumerate(scenarios):
        for j, s in enumerate(seeds):
            one = run_ga(
                sc, GAConfig(population=20, max_generations=12, history_every=3, stall_generations=6, seed=s)
            )
            got = batch[2 * k + j]
            assert got.seed == s and got.iterations == one.iterations and got.status == one.status
            assert np.array_equal(got.history, one.history)
            for name in ("q", "tau", "Pu", "Ps"):
                assert np.array_equal(getattr(got.solution, name), getattr(one.solution, name))


def test_stall_stops_early():
    r = run_ga(
        SMALL, GAConfig(population=20, max_generations=2000, history_every=5, stall_generations=10, seed=0)
    )
    assert r.status == "stall" and r.iterations < 2000
    assert r.history[-1] == r.history[-3]  # 10 generations = 2 samples without gain


@pytest.mark.parametrize("scheme,M", [("3d-op", 1), ("2d-2uav", 2)])
def test_schemes(scheme, M):
    r = run_ga(SMALL, GAConfig(population=20, max_generations=10), scheme=scheme, H=5.0)
    assert r.solution.M == M and r.scheme == scheme
    assert all(r.info["hard_constraints_ok"])
    if scheme == "2d-2uav":
        assert np.all(r.solution.q[..., 2] == 5.0) and np.all(r.solution.Pu == 5e-3)
    else:
        assert r.scenario.c_r == 0.9


def test_tau_max_caps_tau():
    r = run_ga(SMALL, GAConfig(population=20, max_generations=10, tau_max=0.9))
    assert r.solution.tau.max() <= 0.9


def test_paper_preset_is_infeasible_with_a_clear_message():
    with pytest.raises(InfeasibleError, match=r"energy.*slot 1"):
        run_ga(
            Scenario.preset("paper", T=5.0), GAConfig(population=20, max_generations=5, init_max_draws=400)
        )


def test_cli_solve_ga(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "solve",
            "--algo",
            "ga",
            "--generations",
            "6",
            "--population",
            "20",
            "--quiet",
            "--set",
            "T=5",
            "--set",
            "S=1e7",
            "--seed",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algorithm"] == "ga" and summary["iterations"] == 6 and summary["seed"] == 2
    assert main(["solve", "--population", "7", "--quiet", "--out", str(out)]) == 2
    assert "population" in capsys.readouterr().err
    for ops in ("paper", "sbx"):
        assert (
            main(
                [
                    "solve",
                    "--algo",
                    "ga",
                    "--backend",
                    "numpy",
                    "--generations",
                    "3",
                    "--population",
                    "12",
                    "--quiet",
                    "--set",
                    "T=5",
                    "--set",
                    "S=1e7",
                    "--ga-operators",
                    ops,
                    "--out",
                    str(tmp_path / ops),
                ]
            )
            == 0
        )
    assert main(["solve", "--ga-operators", "cma", "--quiet", "--out", str(out)]) == 2
    assert "--ga-operators 'cma': must be one of" in capsys.readouterr().err


def test_time_budget_stops_at_the_first_sample():
    r = run_ga(SMALL, GAConfig(population=20, max_generations=1000, history_every=4, time_budget_s=1e-9))
    assert r.status == "time_budget" and r.iterations == 4 and len(r.history) == 2
