"""The harness's case lists (bench/experiments.py): sizes, settings from published.toml, identities."""

import math

import pytest

from skycache.bench.experiments import ABLATION, FIGURES, QUICK_T, ExperimentError, Options, build_cases
from skycache.bench.published import published, series
from skycache.scenario import extended_endpoints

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
        ("bcd", "tau-0-1"): {"tau_bounds": [0.0, 1.0]},
        ("ga", "tau-max-0.9"): {"tau_max": 0.9},
    }
    assert ABLATION["ga"][1] == {"tau_max": 0.9}
    per_T = [c for c in cases if c.x == 30.0]
    assert sum(c.algorithm == "bcd" for c in per_T) == 2 and sum(c.algorithm == "ga" for c in per_T) == 6
    assert sorted({c.x for c in cases}) == series("table_algorithms", "T")


def test_figures_take_sweeps_from_published_and_fixed_settings_from_its_headers():
    cases = build_cases("figures", Options())
    pwpt = [c for c in cases if c.panel == "fig_schemes_vs_PWPT" and c.x == 30.0]
    assert {c.scheme for c in pwpt} == {"com", "3d-op", "2d-2uav"} and {c.algorithm for c in pwpt} == {"bcd"}
    sc = pwpt[0].scenario()
    assert math.isclose(sc.P_WPT, 1000.0) and sc.T == 30.0 and sc.S == 20e6 and pwpt[0].H == 5.0
    t_sweep = [c for c in cases if c.panel == "fig_schemes_vs_T"]
    assert {c.H for c in t_sweep} == {10.0} and all(c.scenario().P_max == 60e-3 for c in t_sweep)
    cache = [c for c in cases if c.panel == "fig_cache"]
    assert sorted({c.scenario().c_r for c in cache}) == published()["fig_cache"]["c_r"]
    n_points = sum(len(published()[f.name][f.x_key]) * len(set(f.curves.values())) for f in FIGURES.values())
    assert len(cases) == n_points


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
    # T = 20..50 with S = 70 Mbit, P_WPT = 40 dB is the reference scenario in both: BCD and GA each
    assert len(shared) == 2 * 4


def test_overrides_from_the_command_line_are_part_of_the_case():
    cases = build_cases(
        "gpu-table", Options(ga_generations=500, bcd_config={"max_outer": 3}, T_values=(25.0,))
    )
    assert {c.x for c in cases} == {25.0}
    assert {c.algorithm: c.config for c in cases} == {"bcd": {"max_outer": 3}, "ga": {"max_generations": 500}}


@pytest.mark.parametrize(
    ("experiment", "options", "message"),
    [
        ("nope", Options(), "unknown experiment 'nope'"),
        ("figures", Options(panels=("fig_x",)), "unknown figure 'fig_x'"),
        ("gpu-table", Options(targets=()), "no backend/device"),
        ("gpu-table", Options(algorithms=("drl",)), "select no case"),
    ],
)
def test_bad_experiment_options_raise_one_line_errors(experiment, options, message):
    with pytest.raises(ExperimentError, match=message):
        build_cases(experiment, options)
