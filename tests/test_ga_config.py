"""GAConfig validation: every field refuses a wrong type or an out-of-range value with a one-line
ConfigError naming the option and its allowed range; numpy scalars are accepted and normalised."""

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import ConfigError, ParameterTypeError, SkycacheError
from skycache.ga import GAConfig, run_ga, run_ga_batch, solve
from skycache.ga.config import SEED_MAX, rank_slices, slices_fit
from skycache.schemes import make_scheme

SMALL = Scenario.preset("reference", T=5.0, S=10e6)
INF, NAN = float("inf"), float("nan")

BAD = [
    # (field, value, text the message must contain)
    ("population", "100", "even integer >= 6"),
    ("population", None, "even integer >= 6"),
    ("population", True, "even integer >= 6"),
    ("population", 100.0, "even integer >= 6"),
    ("population", 7, "even integer >= 6"),
    ("population", 4, "even integer >= 6"),
    ("population", -2, "even integer >= 6"),
    ("max_generations", -1, "integer >= 0"),
    ("max_generations", "10", "integer >= 0"),
    ("max_generations", 1.5, "integer >= 0"),
    ("max_generations", False, "integer >= 0"),
    ("max_generations", None, "integer >= 0"),
    ("mutation_rate", 1.5, "finite number in [0, 1]"),
    ("mutation_rate", -0.1, "finite number in [0, 1]"),
    ("mutation_rate", NAN, "finite number in [0, 1]"),
    ("mutation_rate", INF, "finite number in [0, 1]"),
    ("mutation_rate", "0.1", "finite number in [0, 1]"),
    ("mutation_rate", True, "finite number in [0, 1]"),
    ("mutation_rate", None, "finite number in [0, 1]"),
    ("selection", (0.5, 0.5), "three finite shares"),
    ("selection", "abc", "three finite shares"),
    ("selection", (0.4, 0.4, NAN), "three finite shares"),
    ("selection", (0.6, 0.6, -0.2), "three finite shares"),
    ("selection", (0.4, 0.4, 0.3), "summing to 1"),
    ("selection", None, "three finite shares"),
    ("selection", (0.5, 0.5, 0.0), "must each keep a rank"),
    ("selection", (1.0, 0.0, 0.0), "must each keep a rank"),
    ("seed", -1, f"integer in [0, {SEED_MAX}]"),
    ("seed", 2**63, f"integer in [0, {SEED_MAX}]"),
    ("seed", "0", f"integer in [0, {SEED_MAX}]"),
    ("seed", True, f"integer in [0, {SEED_MAX}]"),
    ("seed", 0.0, f"integer in [0, {SEED_MAX}]"),
    ("seed", None, f"integer in [0, {SEED_MAX}]"),
    ("stall_generations", 0, "integer >= 1 or None (off)"),
    ("stall_generations", "5", "integer >= 1 or None"),
    ("stall_generations", 2.0, "integer >= 1 or None"),
    ("stall_generations", True, "integer >= 1 or None"),
    ("time_budget_s", 0, "finite number > 0 [s] or None (off)"),
    ("time_budget_s", -1.0, "> 0 [s] or None"),
    ("time_budget_s", INF, "> 0 [s] or None"),
    ("time_budget_s", NAN, "> 0 [s] or None"),
    ("time_budget_s", "60", "> 0 [s] or None"),
    ("time_budget_s", True, "> 0 [s] or None"),
    ("history_every", 0, "integer >= 1"),
    ("history_every", None, "integer >= 1"),
    ("history_every", 2.5, "integer >= 1"),
    ("tau_max", 0.0, "finite number in (0, 1]"),
    ("tau_max", 1.5, "finite number in (0, 1]"),
    ("tau_max", NAN, "finite number in (0, 1]"),
    ("tau_max", INF, "finite number in (0, 1]"),
    ("tau_max", None, "finite number in (0, 1]"),
    ("tau_max", "1", "finite number in (0, 1]"),
    ("init_max_draws", 99, "integer >= 100 (the population)"),
    ("init_max_draws", 1e4, "integer >= 100"),
    ("init_max_draws", None, "integer >= 100"),
]


@pytest.mark.parametrize("field,value,rule", BAD, ids=[f"{f}={v!r}" for f, v, _ in BAD])
def test_bad_option_is_a_one_line_config_error_naming_it(field, value, rule):
    with pytest.raises(ConfigError) as err:
        GAConfig(**{field: value})
    message = str(err.value)
    assert message.startswith(f"GA option {'selection' if field == 'selection' else field} = ")
    assert rule in message and "\n" not in message
    assert isinstance(err.value, ValueError) and isinstance(err.value, SkycacheError)


def test_numpy_scalars_are_accepted_and_stored_as_python_numbers():
    cfg = GAConfig(
        population=np.int64(20),
        max_generations=np.int32(3),
        mutation_rate=np.float32(0.25),
        selection=np.array([0.4, 0.4, 0.2]),
        seed=np.uint64(SEED_MAX),
        stall_generations=np.int16(4),
        time_budget_s=np.float64(2.5),
        history_every=np.int8(1),
        tau_max=np.float16(0.5),
        init_max_draws=np.int64(200),
    )
    assert (
        cfg.population == 20
        and type(cfg.population) is int
        and type(cfg.seed) is int
        and cfg.seed == SEED_MAX
    )
    assert type(cfg.mutation_rate) is float and cfg.mutation_rate == 0.25 and cfg.tau_max == 0.5
    assert cfg.selection == (0.4, 0.4, 0.2) and all(type(s) is float for s in cfg.selection)
    assert cfg.mutants == 5 and GAConfig(time_budget_s=3).time_budget_s == 3.0


def test_smallest_population_for_the_paper_split_is_6_and_it_runs():
    """I = 4 leaves the worst slice empty (round(.4 I) = 2 twice), I = 6 keeps ranks 0-1, 4-5, 10-11."""
    assert not slices_fit(4, (0.4, 0.4, 0.2)) and slices_fit(6, (0.4, 0.4, 0.2))
    assert [list(r) for r in rank_slices(6, (0.4, 0.4, 0.2))] == [[0, 1], [4, 5], [10, 11]]
    r = run_ga(SMALL, GAConfig(population=6, max_generations=4, history_every=2))
    assert r.iterations == 4 and r.evaluation.feasible.shape == (SMALL.M,)
    assert np.all(np.diff(r.history) >= 0)


def test_smallest_population_follows_the_split():
    # round(0.01 I) >= 1 needs 0.01 I > 0.5 (Python rounds half to even: round(0.5) = 0), so I >= 52
    with pytest.raises(ConfigError, match=r"population = 50: must be an even integer >= 52"):
        GAConfig(population=50, selection=(0.01, 0.01, 0.98))
    assert GAConfig(population=52, selection=(0.01, 0.01, 0.98), init_max_draws=52).population == 52


def test_largest_seed_runs_and_batch_seeds_are_checked_too():
    r = run_ga(SMALL, GAConfig(population=6, max_generations=0, seed=SEED_MAX))
    assert r.seed == SEED_MAX and r.iterations == 0
    with pytest.raises(ConfigError, match=r"GA option seeds\[1\] = -3: must be an integer in \[0, "):
        run_ga_batch([SMALL], GAConfig(population=6, max_generations=0), seeds=[0, -3])
    with pytest.raises(ConfigError, match=r"seeds\[0\] = 9223372036854775808"):
        run_ga_batch([SMALL], GAConfig(population=6, max_generations=0), seeds=[2**63])


def test_solve_refuses_what_is_not_a_config_or_a_scheme():
    with pytest.raises(ConfigError, match="must be a skycache.ga.GAConfig"):
        solve(make_scheme(SMALL), {"population": 20})
    with pytest.raises(ParameterTypeError, match="make_scheme"):
        solve(SMALL, GAConfig(population=6, max_generations=0))


def test_cli_options_make_the_config():
    from skycache.cli import build_parser
    from skycache.cli.solve_cmd import config_from_args
    from skycache.solvers import get_solver

    def config(*flags: str) -> GAConfig:
        return config_from_args(
            get_solver("ga"), build_parser().parse_args(["solve", "--algo", "ga", *flags])
        )

    cfg = config(
        "--generations",
        "7",
        "--population",
        "12",
        "--ga-stall-generations",
        "3",
        "--ga-time-budget-s",
        "9.5",
        "--ga-tau-max",
        "0.9",
        "--ga-history-every",
        "2",
        "--seed",
        "5",
    )
    assert cfg == GAConfig(
        population=12,
        max_generations=7,
        seed=5,
        stall_generations=3,
        time_budget_s=9.5,
        tau_max=0.9,
        history_every=2,
    )
    assert config() == GAConfig()
    with pytest.raises(ConfigError, match=r"^--ga-population 5: must be an even integer >= 6"):
        config("--population", "5")


def test_a_batch_larger_than_the_memory_is_refused_before_any_allocation():
    from skycache.ga.limits import batch_bytes, check_batch_memory

    assert batch_bytes(2, 100, 40) == 700 * 2 * 100 * 40
    check_batch_memory(2, 100, 40, available=batch_bytes(2, 100, 40))
    with pytest.raises(
        ConfigError, match=r"^GA batch of B = 10000 populations x I = 100 individuals x N = 40 slots"
    ):
        check_batch_memory(10_000, 100, 40, available=2**30)
