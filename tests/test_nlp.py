"""The direct NLP solver (skycache.nlp): formulation against the reference, feasibility per scheme,
incumbent rules (never below a start, the tau LP never lowers F), polish, options."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from skycache.errors import ArgumentTypeError, BackendUnavailableError, ConfigError, SolutionFileError
from skycache.kernels.numpy_backend import evaluate, evaluate_solution
from skycache.kernels.tau_lp import tau_lp
from skycache.nlp import NLPConfig, polish, run_nlp, solve
from skycache.nlp.config import FORMULATIONS
from skycache.nlp.model import HOVER_EPS, MBIT, MJ, Layout, build_solver, p1_function, parameter_values
from skycache.nlp.solver import start_points
from skycache.nlp.starts import anchor_points, coarse_scheme, generated_paths, prolong, stop_path
from skycache.nlp.uav import UAVProblem
from skycache.scenario import Scenario
from skycache.schemes import SCHEMES, make_scheme
from skycache.solution import Solution

T_SMALL = 5.0  # N = 10 slots: every solve well under a second
FAST = NLPConfig(hover_points=2, two_phase=1)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.preset("reference", T=T_SMALL, S=20e6)


@pytest.fixture(scope="module")
def com(scenario):
    return solve(make_scheme(scenario, "com"), FAST)


# ---------------------------------------------------------------------- formulation
def test_nlp_functions_equal_the_reference(scenario):
    """f and g of the CasADi model at a random interior point equal the numpy reference's F, (29b) and (29d)."""
    rng = np.random.default_rng(3)
    sc = scenario.uav(0)
    N = sc.N
    q = rng.uniform(sc.box_lo, sc.box_hi, size=(N + 1, 3))
    tau, Pu, Ps = rng.uniform(0, 1, N), rng.uniform(0, sc.Pu_max, N), rng.uniform(0, sc.Ps_max, N)
    lay = Layout(N, "cumulative")
    f, g = (
        np.asarray(v).ravel()
        for v in p1_function(N, "cumulative")(lay.pack(q, tau, Pu, Ps), parameter_values(sc))
    )
    ev = evaluate(sc, q[None], tau[None], Pu[None], Ps[None])
    G = lay.g_slices()
    assert -f[0] == pytest.approx(ev.throughput[0] * MBIT, rel=1e-12)
    assert g[G["29b"]][0] == pytest.approx((ev.throughput[0] - ev.uplink[0]) * MBIT, rel=1e-10)
    assert g[G["29c"]][0] == pytest.approx(ev.throughput[0] * MBIT, rel=1e-12)
    np.testing.assert_allclose(g[G["speed"]], ev.D[0] ** 2, rtol=1e-12)
    spent = np.cumsum(sc.flight_energy_scale * ev.E_fly[0] + ev.E_tx[0] - ev.E_h[0]) * MJ
    # the smoothed parasitic term exceeds k3 D^3/dt^2 by at most k3 D eps^2/(2 dt^2) per slot
    slack = np.cumsum(sc.flight_energy_scale * sc.k3 * ev.D[0] * HOVER_EPS**2 / (2 * sc.dt**2)) * MJ
    assert np.all(g[G["energy"]] >= spent - 1e-12) and np.all(g[G["energy"]] <= spent + slack + 1e-12)
    np.testing.assert_allclose(g[G["power"]], (Pu + Ps) * 1e3, rtol=1e-12)


@pytest.mark.parametrize("E0", [0.0, 0.7])
def test_banded_rows_are_the_cumulative_rows_at_the_implied_battery_states(scenario, E0):
    """At the battery states a point implies, the banded energy rows vanish, e_n = E0 - (cumulative row n)
    and every other row and the objective are the cumulative formulation's."""
    rng = np.random.default_rng(5)
    sc = scenario.uav(1).replace(E0=E0)
    N, p = sc.N, parameter_values(sc)
    q = rng.uniform(sc.box_lo, sc.box_hi, size=(N + 1, 3))
    tau, Pu, Ps = rng.uniform(0, 1, N), rng.uniform(0, sc.Pu_max, N), rng.uniform(0, sc.Ps_max, N)
    banded, cumulative = Layout(N, "banded"), Layout(N, "cumulative")
    x = banded.pack(q, tau, Pu, Ps, p)
    f_b, g_b = (np.asarray(v).ravel() for v in p1_function(N, "banded")(x, p))
    f_c, g_c = (
        np.asarray(v).ravel() for v in p1_function(N, "cumulative")(cumulative.pack(q, tau, Pu, Ps), p)
    )
    G = banded.g_slices()
    assert f_b[0] == f_c[0]
    np.testing.assert_allclose(g_b[G["energy"]], 0.0, atol=1e-9)
    e = (x * banded.scale)[banded.e]  # the states in mJ
    np.testing.assert_allclose(e, E0 * MJ - g_c[G["energy"]], rtol=1e-12, atol=1e-9)
    for name in ("speed", "29b", "29c", "power"):
        np.testing.assert_array_equal(g_b[G[name]], g_c[G[name]])
    for part, value in zip(banded.unpack(x), (q, tau, Pu, Ps)):
        np.testing.assert_allclose(part, value, rtol=1e-15)


@pytest.mark.parametrize(
    ("preset", "overrides"), [("reference", {"S": 20e6}), ("paper", {"E0": 20.0, "S": 5e6})]
)
@pytest.mark.parametrize("name", SCHEMES)
def test_banded_and_cumulative_formulations_share_their_optimum(preset, overrides, name):
    """IPOPT's answer in one formulation is a local optimum of the other: started there, the other
    returns the same objective and point to IPOPT's tolerance (every preset and scheme; the paper
    preset with E0 = 20 J, as with E0 = 0 it is infeasible in slot 1)."""
    scheme = make_scheme(Scenario.preset(preset, T=T_SMALL, **overrides), name, 5.0)
    problems = {form: UAVProblem(scheme, 0, NLPConfig(formulation=form)) for form in FORMULATIONS}
    start = start_points(scheme, 0, NLPConfig(kinds=("two-phase",), two_phase=1), problems["banded"], [])[0][
        1
    ]
    for form, other in (("banded", "cumulative"), ("cumulative", "banded")):
        point, info = problems[form].nlp(start)
        again, info_again = problems[other].nlp(point)
        assert info["status"] == info_again["status"] == "Solve_Succeeded"
        assert info_again["objective_mbit"] == pytest.approx(info["objective_mbit"], rel=1e-6)
        assert point.judged(problems[form].sc).feasible and again.judged(problems[other].sc).feasible
        assert again.F == pytest.approx(point.F, rel=1e-6)


@pytest.mark.parametrize("budget", [None, 60.0])
def test_worker_processes_give_the_result_of_one_process(scenario, budget):
    """UAVs solved side by side in forked workers give the same point, records and history as one
    process, bit for bit (each UAV's starts run in order in one process), with and without a budget."""
    scheme = make_scheme(scenario, "com")
    one, two = (solve(scheme, dataclasses.replace(FAST, workers=w, time_budget_s=budget)) for w in (1, 2))
    assert (one.info["workers"], two.info["workers"]) == (1, 2)
    for name in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(one.solution, name), getattr(two.solution, name))
    np.testing.assert_array_equal(one.history, two.history)
    assert one.iterations == two.iterations and one.info["starts_solved"] == two.info["starts_solved"]
    assert [u["best_mbit"] for u in one.info["uav"]] == [u["best_mbit"] for u in two.info["uav"]]


def test_solver_is_built_once_per_N(scenario):
    """Other starts, UAVs and scenarios with the same N (and IPOPT options) reuse one built solver."""
    one_start = NLPConfig(kinds=("line",))
    solve(make_scheme(scenario, "com"), one_start)
    before = build_solver.cache_info()
    solve(make_scheme(scenario.replace(S=15e6, P_WPT=3e3), "3d-op"), one_start)
    after = build_solver.cache_info()
    assert after.misses == before.misses and after.hits > before.hits


# ---------------------------------------------------------------------- starts
def test_generated_starts_obey_speed_box_and_end_points(scenario):
    scheme = make_scheme(scenario, "com")
    cfg = NLPConfig(kinds=("initial", "line", "hover", "two-phase", "random"), random_starts=3)
    paths = generated_paths(scheme, 1, cfg)
    assert {k for k, _ in paths} == {"initial", "line", "hover", "two-phase", "random"}
    for _, q in paths:
        D = np.linalg.norm(np.diff(q, axis=0), axis=1)
        assert D.max() <= scenario.step_max
        np.testing.assert_allclose(q[0], scenario.qI[1])
        np.testing.assert_allclose(q[-1], scenario.qF[1])
        assert np.all(q >= np.asarray(scenario.box_lo)) and np.all(q <= np.asarray(scenario.box_hi))


def test_stop_path_dwells_and_refuses_unreachable_stops(scenario):
    one = scenario.uav(0)
    stop = np.array([10.0, 0.0, 3.0])
    q = stop_path(one, [stop], [])
    assert len(q) == one.N + 1
    # qI -> stop and stop -> qF are 15.78 m each (2 slots at 10 m): the stop is held for N - 4 + 1 waypoints
    assert int(np.sum(np.all(np.isclose(q, stop), axis=1))) == one.N - 4 + 1
    assert stop_path(one, [stop, stop + [0, 0, 1]], [one.N]) is None


# ---------------------------------------------------------------------- solve
@pytest.mark.parametrize("name", SCHEMES)
def test_every_scheme_feasible_by_the_reference(scenario, name):
    scheme = make_scheme(scenario, name, 5.0)
    result = solve(scheme, FAST)
    ev = evaluate_solution(scheme.scenario, result.solution)
    assert result.algorithm == "nlp" and result.scheme == name
    assert bool(ev.feasible.all()) and bool(result.evaluation.feasible.all())
    np.testing.assert_array_equal(ev.throughput, result.evaluation.throughput)
    assert np.all(ev.throughput >= scheme.scenario.S)
    assert np.all(np.diff(result.history) >= 0) and result.history[-1] == pytest.approx(
        result.total_throughput
    )
    if scheme.altitude is not None:
        np.testing.assert_array_equal(result.solution.q[:, :, 2], scheme.altitude)
        np.testing.assert_array_equal(result.solution.Pu, scheme.Pu)
        np.testing.assert_array_equal(result.solution.Ps, scheme.Ps)


def test_never_below_the_best_start_or_answer(com):
    for m, uav in enumerate(com.info["uav"]):
        seen = [s["start_mbit"] for s in uav["starts"] if s["start_feasible"]]
        seen += [s["F_mbit"] for s in uav["starts"] if s["feasible"]]
        assert com.throughput[m] * 1e-6 >= max(seen) - 1e-12


def test_a_user_start_is_kept_when_ipopt_cannot_improve_on_it(scenario, com):
    """With one IPOPT iteration per start, the result still equals the (better) user start."""
    weak = NLPConfig(kinds=("line",), powers=("pu-max",), max_iter=1, lp_tau=False)
    result = run_nlp(scenario, weak, starts=[com.solution])
    assert bool(result.evaluation.feasible.all())
    assert np.all(result.throughput >= com.throughput)
    assert [s["kind"] for s in result.info["uav"][0]["starts"]] == ["line/pu-max", "user"]


def test_tau_lp_never_lowers_F(scenario):
    sc = scenario.uav(0).replace(S=5e6)  # the authors' initial point meets (29c) only for a small S
    x0 = Solution.initial(sc)
    before = evaluate_solution(sc, x0)
    tau = tau_lp(sc, x0.q[0], x0.Pu[0], x0.Ps[0], sc.S)
    after = evaluate(sc, x0.q, tau[None], x0.Pu, x0.Ps)
    assert bool(before.feasible[0]) and bool(after.feasible[0])
    assert after.throughput[0] >= before.throughput[0]


def test_final_lp_is_accepted_only_when_it_raises_F(com):
    for m, uav in enumerate(com.info["uav"]):
        lp = uav["lp"]
        assert lp["accepted"] == (lp["F_lp_mbit"] is not None and lp["F_lp_mbit"] > lp["F_before_mbit"])
        assert com.throughput[m] * 1e-6 >= lp["F_before_mbit"]


def test_polish_never_lowers_a_feasible_solution(scenario):
    sc = scenario.replace(S=5e6)  # the authors' initial point meets (29c) only for a small S
    x0 = Solution.initial(sc)
    result = polish(make_scheme(sc, "com"), x0, NLPConfig())
    before = evaluate_solution(sc, x0)
    assert bool(before.feasible.all()) and bool(result.evaluation.feasible.all())
    assert np.all(result.throughput >= before.throughput)
    assert result.info["polish"] and result.info["given_mbit"] == pytest.approx(
        (before.throughput / 1e6).tolist()
    )


def test_time_budget_stops_after_one_start_per_uav(scenario):
    result = solve(make_scheme(scenario, "com"), NLPConfig(time_budget_s=1e-6))
    assert result.info["starts_solved"] == [1, 1] and result.status == "time_budget"
    assert bool(result.evaluation.feasible.all())


def test_progress_reports_every_start(scenario):
    calls = []
    result = solve(make_scheme(scenario, "3d-op"), FAST, progress=lambda d, t, b: calls.append((d, t, b)))
    assert [c[0] for c in calls] == list(range(1, result.info["starts_solved"][0] + 1))
    assert calls[-1][2] <= result.total_throughput


# ---------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": True}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"tol": "1e-8"}, "tol"),
        ({"tol": 0.0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"kinds": "hover"}, "kinds"),
        ({"kinds": ("hover", "spiral")}, "kinds"),
        ({"kinds": ()}, "kinds"),
        ({"kinds": ("line", "line")}, "kinds"),
        ({"hover_points": 0}, "hover_points"),
        ({"print_level": 13}, "print_level"),
        ({"margin": -1e-9}, "margin"),
        ({"lp_tau": 1}, "lp_tau"),
        ({"seed": -1}, "seed"),
        ({"time_budget_s": 0}, "time_budget_s"),
        ({"max_starts": 0}, "max_starts"),
        ({"mu_init": 0.0}, "mu_init"),
        ({"mu_init": 2.0}, "mu_init"),
        ({"mu_init": "small"}, "mu_init"),
        ({"workers": 0}, "workers"),
        ({"workers": 1.5}, "workers"),
        ({"coarse_slots": 1}, "coarse_slots"),
        ({"coarse_slots": 20.0}, "coarse_slots"),
        ({"coarse_slots": True}, "coarse_slots"),
    ],
)
def test_config_errors_name_the_option(kwargs, match):
    with pytest.raises(ConfigError, match=f"NLP option {match} ") as info:
        NLPConfig(**kwargs)
    assert "\n" not in str(info.value)


def test_config_accepts_numpy_scalars():
    cfg = NLPConfig(
        max_iter=np.int64(50),
        tol=np.float32(1e-6),
        seed=np.uint8(3),
        lp_tau=np.bool_(False),
        time_budget_s=np.int32(5),
    )
    assert type(cfg.max_iter) is int and type(cfg.tol) is float and type(cfg.seed) is int
    assert cfg.lp_tau is False and cfg.time_budget_s == 5.0


def test_bad_backend_and_mismatched_start_are_refused(scenario):
    scheme = make_scheme(scenario, "com")
    with pytest.raises(BackendUnavailableError, match="unknown backend"):
        solve(scheme, FAST, backend="fortran")
    other = Solution.initial(scenario.replace(T=2 * T_SMALL))
    with pytest.raises(SolutionFileError, match="start 0"):
        solve(scheme, FAST, starts=[other])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda sch, sol: polish("x", sol), "scheme must be a skycache.Scheme"),
        (lambda sch, sol: polish(sch, "sol"), "solution must be a skycache.Solution"),
        (lambda sch, sol: polish(sch, sol, {"tol": 1e-6}), "config must be a skycache.NLPConfig"),
        (lambda sch, sol: solve("x"), "scheme must be a skycache.Scheme"),
        (lambda sch, sol: solve(sch, starts=[sol.q]), r"starts\[0\] must be a skycache.Solution"),
    ],
    ids=["polish(str)", "polish(scheme, str)", "polish(config=dict)", "solve(str)", "solve(starts=[array])"],
)
def test_arguments_of_the_wrong_kind_are_a_type_error_naming_the_parameter(scenario, call, match):
    scheme = make_scheme(scenario, "com")
    with pytest.raises(ArgumentTypeError, match=match) as caught:
        call(scheme, Solution.initial(scenario))
    assert isinstance(caught.value, TypeError)


def test_out_of_reach_demand_reports_infeasible_with_the_best_penalised_point(scenario):
    """S = 70 Mbit in 5 s exceeds the relaxation bound: no point meets (29c); the best GA-fitness point is kept."""
    result = solve(make_scheme(scenario.replace(S=70e6), "3d-op"), FAST)
    ev = result.evaluation
    assert result.status == "infeasible" and not bool(ev.feasible.any())
    assert not bool(ev.constraints["29c"].any())
    assert all(
        bool(ev.constraints[k].all()) for k in ("speed", "endpoints", "box", "bounds", "energy", "29b")
    )
    assert ev.fitness[0] == pytest.approx(scenario.penalty * ev.throughput[0])


def test_cli_options_build_the_config():
    from skycache.cli import build_parser
    from skycache.cli.solve_cmd import config_from_args
    from skycache.solvers import get_solver

    def config(*flags: str) -> NLPConfig:
        return config_from_args(
            get_solver("nlp"), build_parser().parse_args(["solve", "--algo", "nlp", *flags])
        )

    cfg = config(
        "--nlp-kinds",
        "hover,random",
        "--nlp-random-starts",
        "4",
        "--nlp-max-iter",
        "200",
        "--no-nlp-lp-tau",
        "--seed",
        "7",
    )
    assert cfg == NLPConfig(kinds=("hover", "random"), random_starts=4, max_iter=200, lp_tau=False, seed=7)
    assert config() == NLPConfig()
    with pytest.raises(ConfigError, match="kinds"):
        config("--nlp-kinds", "hover,spiral")


def test_result_saves_as_strict_json(com, tmp_path):
    import json

    paths = com.save(tmp_path)
    summary = json.loads(paths["summary"].read_text())
    assert summary["algorithm"] == "nlp" and summary["solver"]["config"]["kinds"] == list(FAST.kinds)
    assert summary["total_throughput_mbit"] == pytest.approx(com.total_throughput / 1e6)


# ---------------------------------------------------------------------- starts that stop paying, estimate
def test_starts_stop_after_stall_starts_that_did_not_pay(scenario):
    """With stall_starts = 1 a UAV stops at its first start that did not raise the incumbent by more
    than stall_rtol: every earlier start paid, and the last one solved did not."""
    config = NLPConfig(kinds=("hover",), hover_points=5, stall_starts=1)
    result = solve(make_scheme(scenario, "com"), config)
    for uav in result.info["uav"]:
        best, paid = 0.0, []
        for s in uav["starts"]:
            F = max(
                [best]
                + [s[k] for k, ok in (("start_mbit", "start_feasible"), ("F_mbit", "feasible")) if s[ok]]
            )
            paid.append(F > best * (1 + config.stall_rtol))
            best = F
        assert all(paid[:-1])
        if uav["stopped"] == "stalled":
            assert not paid[-1] and len(paid) < 5 * len(config.powers)
        else:
            assert len(paid) == 5 * len(config.powers)
    assert result.status in ("stalled", "completed") and bool(result.evaluation.feasible.all())


def test_the_barrier_start_keeps_the_start_that_reaches_the_t40_optimum():
    """Reference preset, T = 40 s, UAV 1: IPOPT from the 15 %-dwell two-phase start with Pu = Pu_max
    reaches the stored 2026-12-15 optimum 331.2968 Mbit (reports/cpu-2026-12-15) with mu_init 1e-3,
    the default (in metres and mJ IPOPT's own 0.1 lost it; in the decision vector's units of today
    both reach it: docs/nlp.md, "The barrier's start" and "Units of the decision vector"); the start
    on the N = 80 slots themselves, without coarse to fine."""
    scheme = make_scheme(Scenario.preset("reference", T=40.0), "com")
    config = NLPConfig(kinds=("two-phase",), two_phase=1, powers=("pu-max",), coarse_slots=None)
    problem = UAVProblem(scheme, 0, config)
    kind, start = start_points(scheme, 0, config, problem, [])[0]
    point, _ = problem.repaired(problem.nlp(start)[0])
    assert kind == "two-phase/pu-max" and point.feasible
    assert point.F * 1e-6 >= 331.2968 * (1 - 1e-6)


def test_the_start_families_take_turns_each_most_productive_path_first(scenario):
    """The families take turns in the order of kinds (each reaches the stall rule early), each
    keeping its own order: the 15 %-dwell two-phase path and the hover point a quarter of the way
    from Ws to Wd first (docs/nlp.md, "Start order")."""
    scheme = make_scheme(scenario, "com")
    assert NLPConfig().kinds == ("line", "hover", "two-phase", "initial")
    config = NLPConfig(kinds=("two-phase", "hover", "line"), two_phase=2, hover_points=5)
    paths = generated_paths(scheme, 0, config)
    assert [k for k, _ in paths] == ["two-phase", "hover", "line", "two-phase", *["hover"] * 4]
    for kind in config.kinds:  # each family keeps its own order
        alone = generated_paths(scheme, 0, NLPConfig(kinds=(kind,), two_phase=2, hover_points=5))
        mine = [q for k, q in paths if k == kind]
        assert len(mine) == len(alone) and all(
            np.array_equal(a, q) for a, (_, q) in zip(mine, alone, strict=True)
        )
    Ws, Wd = anchor_points(scheme)
    N = scenario.N
    first_tp, second_tp = (q for k, q in paths if k == "two-phase")
    assert [int(np.all(np.isclose(q, Ws), axis=1).sum()) for q in (first_tp, second_tp)] == [
        max(1, round(0.15 * N)) + 1,  # the slot that reaches Ws, then the dwell
        max(1, round(0.05 * N)) + 1,
    ]
    stops = [Ws + f * (Wd - Ws) for f in (0.25, 0.0, 0.5, 0.75, 1.0)]
    hovers = [q for k, q in paths if k == "hover"]
    for q, stop in zip(hovers, stops, strict=True):
        assert np.all(np.isclose(q, stop), axis=1).sum() > N // 2


def test_every_path_is_started_with_every_power_split(scenario):
    scheme = make_scheme(scenario, "com")
    config = NLPConfig(kinds=("line", "two-phase"), two_phase=2, stall_starts=None)
    problem = UAVProblem(scheme, 0, config)
    starts = start_points(scheme, 0, config, problem, [])
    assert [k for k, _ in starts] == [
        f"{p}/{s}" for p in ("line", "two-phase", "two-phase") for s in config.powers
    ]
    by_split = {k.split("/")[1]: p for k, p in starts[:2]}
    assert np.all(by_split["pu-max"].Pu == scenario.Pu_max) and np.all(by_split["ps-only"].Pu == 0.0)
    assert np.all(by_split["ps-only"].Ps == min(scenario.Ps_max, scenario.P_max))
    fixed = make_scheme(scenario, "2d-2uav", 5.0)
    assert [k for k, _ in start_points(fixed, 0, config, UAVProblem(fixed, 0, config), [])][:1] == [
        "line/fixed"
    ]


def test_lazy_starts_get_the_eager_starts_tau_when_taken(scenario):
    """solve's starts are lazy: tau is left None and filled in when the start is taken, the same LP
    answer as computed up front; the user's starts keep their own tau."""
    scheme = make_scheme(scenario, "com")
    config = NLPConfig(kinds=("line", "two-phase"), two_phase=1)
    problem = UAVProblem(scheme, 0, config)
    user = [Solution.initial(scenario)]
    eager = start_points(scheme, 0, config, problem, user)
    lazy = start_points(scheme, 0, config, problem, user, lazy=True)
    assert [k for k, _ in lazy] == [k for k, _ in eager]
    assert all(p.tau is None for k, p in lazy if k != "user") and lazy[-1][1].tau is not None
    for (_, a), (_, b) in zip(eager, lazy, strict=True):
        assert problem.completed(b) is b and np.array_equal(a.tau, b.tau)


def test_the_estimate_counts_every_start_and_grows_with_N(scenario):
    from skycache.nlp.estimate import estimate, start_seconds

    scheme = make_scheme(scenario, "com")
    full = estimate(scheme, NLPConfig())
    one = estimate(scheme, NLPConfig(max_starts=1))
    n_paths = len(generated_paths(scheme, 0, NLPConfig()))
    assert f"{2 * 2 * n_paths} IPOPT starts" in full.detail and "2 IPOPT starts" in one.detail
    assert full.seconds > one.seconds > 0 and full.peak_bytes == one.peak_bytes > 0
    longer = estimate(make_scheme(scenario.replace(T=20 * T_SMALL), "com"), NLPConfig())
    assert longer.seconds > full.seconds and longer.peak_bytes > full.peak_bytes
    assert start_seconds(400, "cumulative") > start_seconds(400, "banded")


def test_solve_dry_run_prints_the_estimate_and_writes_nothing(capsys, tmp_path):
    from skycache.cli import main

    out = tmp_path / "run"
    assert main(["solve", "--algo", "nlp", "--set", "T=200", "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "would run: nlp on numpy/cpu, scheme com, M = 2 UAVs, N = 400 slots" in text
    assert "estimate: ~" in text and "IPOPT starts" in text and "MiB" in text
    assert not out.exists()


# ---------------------------------------------------------------------- coarse to fine
COARSE = dataclasses.replace(FAST, coarse_slots=4)  # N = 10 slots solved first on 4


def test_coarse_slots_apply_from_twice_their_count():
    assert NLPConfig().coarse_for(79) is None and NLPConfig().coarse_for(80) == NLPConfig().coarse_slots == 40
    assert NLPConfig(coarse_slots=None).coarse_for(400) is None and COARSE.coarse_for(8) == 4


@pytest.mark.parametrize("Nc, N", [(4, 10), (7, 20), (40, 400), (5, 5)])
def test_prolong_keeps_the_end_points_the_speed_limit_and_the_coarse_path(Nc, N):
    """Waypoints at the fine slot boundaries lie on the coarse path (linear in time), so every fine
    step is at most the coarse speed times the fine slot; a fine slot takes the powers of the coarse
    slot holding its midpoint."""
    rng = np.random.default_rng(N)
    T, v = 20.0, 3.0  # horizon [s], coarse speed bound [m/s]
    steps = rng.normal(size=(Nc, 3))
    steps *= (v * T / Nc) * rng.uniform(0.0, 1.0, (Nc, 1)) / np.linalg.norm(steps, axis=1, keepdims=True)
    q = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    Pu, Ps = rng.uniform(size=Nc), rng.uniform(size=Nc)
    fq, fPu, fPs = prolong(q, Pu, Ps, T, N)
    assert fq.shape == (N + 1, 3) and fPu.shape == fPs.shape == (N,)
    np.testing.assert_array_equal(fq[[0, -1]], q[[0, -1]])
    assert np.linalg.norm(np.diff(fq, axis=0), axis=1).max() <= v * T / N * (1 + 1e-12)
    t = np.linspace(0.0, T, N + 1)
    k = np.minimum((t * Nc / T).astype(int), Nc - 1)  # the coarse slot each fine boundary lies in
    w = (t - k * T / Nc) / (T / Nc)
    np.testing.assert_allclose(fq, q[k] + w[:, None] * (q[k + 1] - q[k]), atol=1e-12)
    mid = ((np.arange(N) + 0.5) * Nc / N).astype(int)
    np.testing.assert_array_equal(fPu, Pu[mid])
    np.testing.assert_array_equal(fPs, Ps[mid])


def test_a_coarse_start_is_solved_on_the_coarse_grid_then_prolonged(scenario):
    """Where N >= 2 coarse_slots, the generated starts are the coarse grid's (same kinds, same order),
    prolonged; taking one solves it there (IPOPT, recorded) and prolongs the answer, whose tau is
    the exact LP's at N slots; eager and lazy starts agree; refine=False only prolongs."""
    scheme = make_scheme(scenario, "com")
    problem = UAVProblem(scheme, 0, COARSE)
    assert problem.coarse.sc.N == 4 and problem.coarse.sc.T == problem.sc.T == T_SMALL
    grid = coarse_scheme(scheme, 4)
    coarse = start_points(grid, 0, COARSE, problem.coarse, [])
    lazy = start_points(scheme, 0, COARSE, problem, [], lazy=True)
    eager = start_points(scheme, 0, COARSE, problem, [])
    assert [k for k, _ in lazy] == [k for k, _ in coarse] == [k for k, _ in eager]
    start = lazy[0][1]
    assert start.coarse is not None and start.tau is None and start.q.shape == (problem.sc.N + 1, 3)
    problem.completed(start)
    info = start.coarse_info
    assert info["N"] == 4 and info["iterations"] > 0 and start.coarse is None
    assert start.judged(problem.sc).feasible and np.array_equal(start.tau, eager[0][1].tau)
    np.testing.assert_array_equal(start.q, eager[0][1].q)
    moved, _ = problem.coarse.repaired(problem.coarse.nlp(problem.coarse.completed(coarse[0][1]))[0])
    np.testing.assert_array_equal(start.q, prolong(moved.q, moved.Pu, moved.Ps, T_SMALL, problem.sc.N)[0])
    kept = problem.completed(lazy[1][1], refine=False)
    assert kept.coarse_info is None and kept.tau is not None


def test_coarse_to_fine_solve_records_both_grids_and_keeps_the_incumbent_rules(scenario):
    """Each start's record carries its coarse solve; the result's iterations count both grids; the
    result is feasible and never below a start's or an answer's F; workers change nothing."""
    scheme = make_scheme(scenario, "com")
    one, two = (solve(scheme, dataclasses.replace(COARSE, workers=w)) for w in (1, 2))
    for m, uav in enumerate(one.info["uav"]):
        assert all(s["coarse"]["N"] == 4 and s["coarse"]["iterations"] > 0 for s in uav["starts"])
        visited = [s["F_mbit"] for s in uav["starts"] if s["feasible"]]
        visited += [s["start_mbit"] for s in uav["starts"] if s["start_feasible"]]
        assert uav["best_mbit"] >= max(visited)
    assert one.iterations == sum(
        s["iterations"] + s["coarse"]["iterations"] for u in one.info["uav"] for s in u["starts"]
    )
    assert bool(one.evaluation.feasible.all())
    for name in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(one.solution, name), getattr(two.solution, name))
    assert one.iterations == two.iterations


def test_ctrl_c_during_a_coarse_solve_leaves_out_the_solve_at_N(scenario):
    """A Ctrl-C that comes while a start is solved on the coarse grid: no IPOPT solve at N follows,
    the prolonged coarse answer is that start's answer, and no further start is taken."""
    from skycache.nlp.uav import solve_uav

    scheme = make_scheme(scenario, "com")
    problem = UAVProblem(scheme, 0, COARSE)
    starts = start_points(scheme, 0, COARSE, problem, [], lazy=True)
    calls = iter([False, True])  # before the first start: no; after its coarse solve: yes
    outcome = solve_uav(problem, 0, starts, None, interrupted=lambda: next(calls, True))
    (record,) = outcome.starts
    assert (
        record["status"] == "interrupted" and record["iterations"] == 0 and record["coarse"]["iterations"] > 0
    )
    assert outcome.stopped == "interrupted" and outcome.iterations == record["coarse"]["iterations"]
    assert outcome.best is not None and outcome.best.q.shape == (problem.sc.N + 1, 3)
