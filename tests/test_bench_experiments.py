"""The harness's case lists (bench/harness/experiments.py from the shipped sweep files): sizes, settings from
published.toml, identities, and the case keys of the stores written before the experiments were sweep files."""

import hashlib
import math
from pathlib import Path

import pytest

from skycache.bench.harness.experiments import (
    ABLATION,
    EXPERIMENTS,
    FIGURES,
    QUICK_T,
    ExperimentError,
    Options,
    build_cases,
)
from skycache.bench.harness.published import published, series
from skycache.bench.harness.store import ResultStore
from skycache.scenario import extended_endpoints

REPORTS = Path(__file__).parents[1] / "reports"

TARGETS = (("numpy", "cpu"), ("warp", "cpu"))


def test_gpu_table_full_covers_published_T_every_target_and_both_solvers():
    cases = build_cases("gpu-table", Options(targets=TARGETS))
    assert {(c.x, c.algorithm, c.backend) for c in cases} == {
        (T, a, b) for T in (20.0, 30.0, 40.0) for a in ("bcd", "ga") for b in ("numpy", "warp")
    }
    assert all(c.scenario().T == c.x and c.scenario().M == 2 and c.config == {} for c in cases)


def test_uav_table_places_extra_uavs_by_the_documented_rule():
    cases = build_cases("uav-table", Options())
    assert sorted({int(c.x) for c in cases}) == [2, 4, 6, 7, 10]
    for c in cases:
        sc = c.scenario()
        assert sc.M == int(c.x) and sc.T == 20.0
        qI, qF = extended_endpoints(sc.M)
        assert sc.qI_array.tolist() == qI and sc.qF_array.tolist() == qF
    sc7 = next(c for c in cases if c.x == 7).scenario()
    assert sc7.qI[6] == (0.0, 4.0, 10.0) and sc7.qF[5] == (20.0, 6.0, 5.0)  # pair 3 first, pair 2 second


def test_algorithms_has_the_tau_cap_ablation_and_seeds_only_for_stochastic_solvers():
    cases = build_cases("algorithms", Options(seeds=3, algorithms=("bcd", "ga")))
    variants = {(c.algorithm, c.variant): c.config for c in cases if c.x == 20.0 and c.seed == 0}
    assert variants == {
        ("bcd", "default"): {},
        ("ga", "default"): {},
        ("bcd", "paper"): {"acceptance": "paper"},
        ("ga", "paper"): {"operators": "paper"},
        ("bcd", "tau-0-1"): {"tau_bounds": [0.0, 1.0]},
        ("ga", "tau-max-0.9"): {"tau_max": 0.9},
    }
    assert ABLATION["ga"][1] == {"tau_max": 0.9}
    per_T = [c for c in cases if c.x == 30.0]
    assert sum(c.algorithm == "bcd" for c in per_T) == 3 and sum(c.algorithm == "ga" for c in per_T) == 9
    assert sorted({c.x for c in cases}) == series("table_algorithms", "T")


def test_figures_take_sweeps_from_published_and_fixed_settings_from_its_headers():
    cases = build_cases("figures", Options())
    pwpt = [c for c in cases if c.panel == "fig_schemes_vs_PWPT" and c.x == 30.0]
    assert {c.scheme for c in pwpt} == {"com", "3d-op", "2d-2uav"} and {c.algorithm for c in pwpt} == {
        "bcd",
        "nlp",
    }
    sc = pwpt[0].scenario()
    assert math.isclose(sc.P_WPT, 1000.0) and sc.T == 30.0 and sc.S == 20e6 and pwpt[0].H == 5.0
    t_sweep = [c for c in cases if c.panel == "fig_schemes_vs_T"]
    assert {c.H for c in t_sweep} == {10.0} and all(c.scenario().P_max == 60e-3 for c in t_sweep)
    cache = [c for c in cases if c.panel == "fig_cache"]
    assert sorted({c.scenario().c_r for c in cache}) == published()["fig_cache"]["c_r"]
    n_points = sum(len(published()[f.name][f.x_key]) * len(set(f.curves.values())) for f in FIGURES.values())
    defaults = [c for c in cases if c.variant == "default" and c.algorithm != "nlp"]
    assert len(defaults) == n_points  # one run per published point of every curve
    # the NLP beside every (point, scheme); the paper's BCD and GA beside the two-algorithm panels
    assert len([c for c in cases if c.algorithm == "nlp"]) == len(
        {(c.panel, c.x, c.scheme) for c in defaults}
    )
    paper = [c for c in cases if c.variant == "paper"]
    assert {(c.algorithm, c.x) for c in paper} == {
        (c.algorithm, c.x) for c in defaults if c.panel in {c.panel for c in paper}
    } and len(paper) == 2 * len({(c.panel, c.x) for c in paper})


def test_quick_shrinks_T_and_scales_S_with_it():
    cases = build_cases("figures", Options(quick=True, panels=("fig_schemes_vs_S",)))
    assert {c.scenario().T for c in cases} == {QUICK_T[0]}
    by_x = {c.x: c.scenario().S for c in cases}
    assert by_x == pytest.approx({20.0: 20e6 * QUICK_T[0] / 30.0, 30.0: 30e6 * QUICK_T[0] / 30.0})
    quick_ga = next(c for c in build_cases("gpu-table", Options(quick=True)) if c.algorithm == "ga")
    assert quick_ga.config["max_generations"] < 100 and quick_ga.scenario().S == pytest.approx(70e6 * 5 / 20)


def test_case_keys_are_unique_and_solve_keys_shared_by_identical_solves():
    alg = build_cases("algorithms", Options(algorithms=("bcd", "ga")))
    fig = build_cases("figures", Options(panels=("fig_algorithms_vs_T",)))
    for cases in (alg, fig):
        assert len({c.key for c in cases}) == len(cases)
    shared = {c.solve_key for c in alg} & {c.solve_key for c in fig}
    # T = 20..50 with S = 70 Mbit, P_WPT = 40 dB is the reference scenario in both: BCD and GA each,
    # default and paper operators
    assert len(shared) == 2 * 2 * 4


def test_overrides_from_the_command_line_are_part_of_the_case():
    cases = build_cases(
        "gpu-table",
        Options(config={"ga": {"max_generations": 500}, "bcd": {"max_outer": 3}}, T_values=(25.0,)),
    )
    assert {c.x for c in cases} == {25.0}
    assert {c.algorithm: c.config for c in cases} == {"bcd": {"max_outer": 3}, "ga": {"max_generations": 500}}


@pytest.mark.parametrize(
    ("experiment", "options", "message"),
    [
        ("nope", Options(), "unknown experiment 'nope'"),
        (
            "figures",
            Options(panels=("fig_x",)),
            "unknown panel 'fig_x' of sweep 'figures'; panels: fig_algorithms_vs_T",
        ),
        ("gpu-table", Options(targets=()), "no backend/device"),
        ("gpu-table", Options(algorithms=("drl",)), "select no case"),
    ],
)
def test_bad_experiment_options_raise_one_line_errors(experiment, options, message):
    with pytest.raises(ExperimentError, match=message):
        build_cases(experiment, options)


# ---------------------------------------------------------------------- the same cases as before the sweep files
T3 = (("numpy", "cpu"), ("warp", "cpu"), ("taichi", "cuda"))
GOLDEN = {
    "full": (
        {},
        {
            "gpu-table": (6, "4d30fa55e21380c2"),
            "uav-table": (10, "e117671341e00102"),
            "algorithms": (20, "1b46b24fb8720b50"),
            "figures": (103, "98bb4f17e92bf55a"),
        },
    ),
    "full-3-targets-3-seeds": (
        {"targets": T3, "seeds": 3},
        {
            "gpu-table": (36, "99169a81436f0d70"),
            "uav-table": (60, "72141e2c05fc6bfb"),
            "algorithms": (44, "c3af46de840e9c72"),
            "figures": (137, "93f4743c8703d3fc"),
        },
    ),
    "quick": (
        {"quick": True},
        {
            "gpu-table": (4, "04cb17610f25b0a7"),
            "uav-table": (4, "ca92815eca15bb11"),
            "algorithms": (10, "36f60adcd4205bc9"),
            "figures": (30, "a38795fa6e6e620c"),
        },
    ),
    "quick-3-targets-2-seeds": (
        {"quick": True, "targets": T3, "seeds": 2},
        {
            "gpu-table": (18, "a44a4ade31ff47fc"),
            "uav-table": (18, "7c31e8a6037c4f1d"),
            "algorithms": (16, "b2af7d0a73646427"),
            "figures": (36, "d9a2540c4afcbe8f"),
        },
    ),
    "T-20-25": (
        {"T_values": (20.0, 25.0)},
        {
            "gpu-table": (4, "22ced855598ab43d"),
            "uav-table": (10, "e117671341e00102"),
            "algorithms": (10, "ec7a090ddae5c4cd"),
            "figures": (103, "98bb4f17e92bf55a"),
        },
    ),
    "quick-T-7": (
        {"quick": True, "T_values": (7.0,)},
        {
            "gpu-table": (2, "075f44840185d23c"),
            "uav-table": (4, "1df89a71745322a5"),
            "algorithms": (5, "30cb6ded51400829"),
            "figures": (30, "a38795fa6e6e620c"),
        },
    ),
    "max-points-3-panels": (
        {"max_points": 3, "panels": ("fig_cache", "fig_schemes_vs_T")},
        {"figures": (15, "78cb5616732f93b1")},
    ),
    "ga-only-settings": (
        {"algorithms": ("ga",), "config": {"ga": {"max_generations": 500, "population": 20}}, "seeds": 2},
        {
            "gpu-table": (6, "f53387990d9ee890"),
            "uav-table": (10, "7c42e4c885613fa3"),
            "algorithms": (16, "82fd7c813566332a"),
            "figures": (34, "270450cfb51d3d37"),
        },
    ),
    "bcd-drl-settings": (
        {"algorithms": ("bcd", "drl"), "config": {"bcd": {"max_outer": 3}, "drl": {"episodes": 100}}},
        {
            "gpu-table": (3, "c340ff4e1f025c07"),
            "uav-table": (5, "80633d94266fa1ad"),
            "algorithms": (12, "a375a3f31ab22d20"),
            "figures": (86, "bba97a690032efd0"),
        },
    ),
}
"""Per option set and experiment: (number of cases, SHA-1 of their keys in run order) as the Python
tables built them before the experiments became sweep files (identical keys: existing stores resume)."""
FORMER_RUNS = {
    ("bcd", "default"),
    ("ga", "default"),
    ("drl", "default"),
    ("bcd", "tau-0-1"),
    ("ga", "tau-max-0.9"),
}
"""The runs of those tables; the sweep files added the NLP, the portfolio and the paper variants."""


@pytest.mark.parametrize("name", GOLDEN)
def test_shipped_sweeps_give_the_case_keys_and_order_of_the_former_python_tables(name):
    options, expected = GOLDEN[name]
    for experiment, (count, digest) in expected.items():
        cases = build_cases(experiment, Options(**options))
        keys = [c.key for c in cases if (c.algorithm, c.variant) in FORMER_RUNS]
        assert (len(keys), hashlib.sha1(" ".join(keys).encode()).hexdigest()[:16]) == (count, digest), (
            experiment
        )


def _logged_options(logged):
    """The Options of a ``runs`` row written before the sweep files (flat GA flags, bcd/drl dicts)."""
    config = {k: v for k, v in (("bcd", logged["bcd_config"]), ("drl", logged["drl_config"])) if v}
    ga = {
        k: logged[f"ga_{f}"]
        for k, f in (("max_generations", "generations"), ("population", "population"))
        if logged[f"ga_{f}"] is not None
    }
    if ga:
        config["ga"] = ga
    return Options(
        quick=logged["quick"],
        targets=tuple(map(tuple, logged["targets"])),
        preset=logged["preset"],
        seeds=logged["seeds"],
        config=config,
        panels=tuple(logged["panels"]),
        max_points=logged["max_points"],
        algorithms=tuple(logged["algorithms"]),
        T_values=tuple(logged["T_values"]),
    )


@pytest.mark.parametrize("report", ["cpu-2026-12-14", "gpu-h100-2026-12-14"])
def test_every_case_of_the_committed_results_files_is_a_case_of_the_sweeps_under_its_logged_options(report):
    import json

    db = ResultStore(REPORTS / report / "results.sqlite.xz").db
    stored = set(db.execute("SELECT experiment, case_key FROM cases"))
    built = set()
    for experiment, options in db.execute("SELECT experiment, options FROM runs"):
        built |= {(experiment, c.key) for c in build_cases(experiment, _logged_options(json.loads(options)))}
    db.close()
    assert stored and stored <= built
    assert {e for e, _ in stored} <= set(EXPERIMENTS)


def test_the_nlp_runs_once_per_point_unless_it_draws_random_starts():
    cases = build_cases("algorithms", Options(seeds=3, algorithms=("nlp",)))
    assert {c.seed for c in cases} == {0} and len(cases) == len(series("table_algorithms", "T"))
    drawn = build_cases(
        "algorithms", Options(seeds=3, algorithms=("nlp",), config={"nlp": {"random_starts": 2}})
    )
    assert sorted({c.seed for c in drawn}) == [0, 1, 2] and len(drawn) == 3 * len(cases)
