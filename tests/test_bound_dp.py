"""The cell dynamic-programme bound (kernels/bound_dp.py): each piece bounds what it claims, the DP is
an exact longest path, refining never raises it, and it lies above every feasible point (random
ones, the NLP's and its neighbours, and the best stored result of every ``figures`` point)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from skycache.cli import main
from skycache.kernels import bound_dp
from skycache.kernels.bound import scheme_bound, uav_bounds
from skycache.kernels.numpy_backend import evaluate, evaluate_solution, flight_energy
from skycache.nlp import NLPConfig, solve
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.solution import Solution

SMALL = Scenario.preset("reference", T=5.0, S=5e6)
RESULTS = Path(__file__).resolve().parents[1] / "reports" / "cpu-2026-12-15" / "results.json"


@pytest.fixture(scope="module")
def problem() -> bound_dp.SlotProblem:
    return bound_dp.slot_problem(SMALL, 0)


def test_cell_scores_bound_every_point_of_the_cell(problem):
    rng = np.random.default_rng(0)
    part = bound_dp.Partition.grid(problem, 3.0)
    Ws, Wd = np.asarray(SMALL.Ws), np.asarray(SMALL.Wd)
    for lam, nu in [(0.0, 0.0), (0.3, 1e7), (1.0, 3e6), (0.7, 1e9)]:
        upper = bound_dp._cell_scores(problem, lam, nu, part.lo, part.hi)[0]
        u = rng.random((len(part), 50, 3))
        pts = part.lo[:, None] + u * (part.hi - part.lo)[:, None]
        ds, dd = np.linalg.norm(pts - Ws, axis=-1), np.linalg.norm(pts - Wd, axis=-1)
        at_points = bound_dp.slot_scores(problem, lam, nu, ds, dd)[0]
        assert np.all(at_points <= upper[:, None])
        assert np.all(at_points.max(axis=1) >= upper - 0.5 * np.abs(upper))  # and not far above them


def test_cell_score_is_the_slot_lagrangian_maximised_over_tau_and_pu(problem):
    """At a point, phi equals max over a fine (tau, Pu) grid of tau A + (1 - tau) H (up to the grid)."""
    sc, lam, nu = SMALL, 0.4, 2e8
    ds, dd = np.array([6.0]), np.array([4.0])
    phi = bound_dp.slot_scores(problem, lam, nu, ds, dd)[0][0]
    Pu = np.linspace(0.0, problem.Pu_hi, 20001)
    dsa, dda = 6.0**sc.alpha, 4.0**sc.alpha
    Rd = sc.B * np.log2(1 + sc.theta * (sc.eta * sc.w0 * problem.Ps / (dsa * dda) + sc.cache_gain * Pu / dda))
    Ru = sc.B * np.log2(1 + sc.theta * problem.Ps / dsa)
    A = sc.dt * ((1 - lam) * Rd + lam * Ru - nu * (sc.Pb + Pu))
    H = nu * sc.mu * sc.dt * sc.w0 * sc.P_WPT / dsa
    grid = max(A.max(), H)
    assert grid <= phi <= grid + 1e-6 * abs(grid)


def test_flight_energy_lower_bound_holds_on_each_interval():
    rng = np.random.default_rng(1)
    a = rng.uniform(0, SMALL.step_max, 500)
    b = np.minimum(a + rng.uniform(0, 3, 500), SMALL.step_max)
    low = bound_dp.flight_energy_lower(SMALL, a, b)
    D = a[:, None] + rng.random((500, 40)) * (b - a)[:, None]
    assert np.all(flight_energy(SMALL, D) >= low[:, None])


def test_the_dp_is_the_longest_cell_path(problem):
    """Brute force over every cell path of a coarse partition with N = 4 slots."""
    sc = SMALL.replace(T=2.0)
    p = bound_dp.slot_problem(sc, 0)
    part = bound_dp.Partition.grid(p, 6.0)
    lam, nu = 0.3, 5e6
    g, _, path = bound_dp.cell_path(part, lam, nu)
    phi = bound_dp._cell_scores(p, lam, nu, part.lo, part.hi)[0]
    phi_F = bound_dp._cell_scores(p, lam, nu, part.end_lo, part.end_hi)[0][0]
    w = nu * sc.flight_energy_scale
    best = -np.inf
    for c in itertools.product(range(len(part)), repeat=sc.N - 1):
        ok = (
            part.from_start[c[0]]
            and part.to_end[c[-1]]
            and all(part.adj[x, y] for x, y in itertools.pairwise(c))
        )
        if ok:
            v = phi[list(c)].sum() - w * (
                part.E_start[c[0]]
                + sum(part.E_fly[x, y] for x, y in itertools.pairwise(c))
                + part.E_end[c[-1]]
            )
            best = max(best, v)
    const = lam * p.rhs_29b + nu * p.rhs_29d + phi_F
    assert g == pytest.approx(const + best, rel=1e-12)
    assert len(path) == sc.N - 1


def test_refining_never_raises_the_bound(problem):
    rng = np.random.default_rng(2)
    part = bound_dp.Partition.grid(problem, 4.0)
    points = [(0.0, 0.0), (0.2, 1e7), (0.6, 4e7), (1.0, 1e6)]
    before = [bound_dp.cell_path(part, lam, nu)[0] for lam, nu in points]
    for _ in range(4):
        cells = rng.choice(len(part), size=min(10, len(part)), replace=False)
        part = bound_dp.refine(part, *points[rng.integers(len(points))], cells)
        after = [bound_dp.cell_path(part, lam, nu)[0] for lam, nu in points]
        assert all(a <= b * (1 + 1e-12) for a, b in zip(after, before))
        before = after
    history = bound_dp.uav_bound_dp(SMALL, 0)["history"]
    assert all(b <= a for a, b in itertools.pairwise(history))


def random_feasible(sc: Scenario, rng: np.random.Generator, count: int) -> list:
    """Slow random paths from start to end (bumps that vanish at both ends), small random tau, random
    powers; the float64 reference keeps the feasible ones."""
    N, lo, hi = sc.N, np.asarray(sc.box_lo), np.asarray(sc.box_hi)
    s = np.linspace(0, 1, N + 1)
    line = sc.qI_array[None, :, None] + (sc.qF_array - sc.qI_array)[None, :, None] * s[None, None, :, None]
    bump = np.sin(np.pi * s)[None, None, :, None] * rng.uniform(-6, 6, (count, sc.M, 1, 3))
    q = np.clip(line + bump, lo, hi)
    tau = rng.uniform(0.1, 0.7, (count, sc.M, N))
    Pu = rng.uniform(0.0, sc.Pu_max, (count, sc.M, N))
    Ps = rng.uniform(0.0, sc.Ps_max, (count, sc.M, N))
    ev = evaluate(sc, q, tau, Pu, Ps)
    return ev.throughput[ev.feasible.all(axis=1)]


def test_the_bound_is_above_random_feasible_points_and_the_nlp_neighbourhood():
    bound = scheme_bound(make_scheme(SMALL, "com"))
    assert np.all(bound <= uav_bounds(SMALL))  # never looser than the box relaxation
    feasible = random_feasible(SMALL, np.random.default_rng(3), 2000)
    assert len(feasible) >= 50
    assert np.all(feasible <= bound)
    result = solve(make_scheme(SMALL, "com"), NLPConfig(hover_points=2, two_phase=1))
    assert result.evaluation.feasible.all() and np.all(result.throughput <= bound)
    rng = np.random.default_rng(4)
    sol = result.solution
    for _ in range(20):  # feasible points around the NLP's (the closest to the bound we have)
        near = Solution(q=sol.q, tau=sol.tau * rng.uniform(0.98, 1.0, sol.tau.shape), Pu=sol.Pu, Ps=sol.Ps)
        ev = evaluate_solution(SMALL, near)
        assert np.all(ev.throughput[ev.feasible] <= bound[ev.feasible])
    assert np.all(result.throughput >= 0.9 * bound)  # and it is not vacuous


def figures_points() -> list[tuple[str, dict, str, float, float]]:
    """``(preset, overrides, scheme, H, best feasible Mbit)`` of every stored ``figures`` point."""
    if not RESULTS.exists():
        pytest.skip(f"{RESULTS} is not there")
    best: dict = {}
    for case in json.loads(RESULTS.read_text())["experiments"]["figures"]["cases"]:
        p = case["params"]
        if case["status"] == "ok" and case["feasible"]:
            key = (p["preset"], json.dumps(p["overrides"], sort_keys=True), p["scheme"], float(p["H"]))
            best[key] = max(best.get(key, 0.0), case["throughput_mbit"])
    return [(k[0], json.loads(k[1]), k[2], k[3], v) for k, v in sorted(best.items())]


def test_the_bound_is_above_the_best_stored_result_of_every_figures_point():
    """With a short refinement (one round; the default refines further, which only lowers it)."""
    points = figures_points()
    assert len(points) >= 60
    for preset, overrides, scheme, H, best_mbit in points:
        sc = Scenario.preset(preset, **overrides)
        bound = scheme_bound(make_scheme(sc, scheme, H), dp_options={"rounds": 1, "max_cells": 300}).sum()
        assert best_mbit * 1e6 <= bound, (preset, overrides, scheme, H)


def test_the_default_bound_is_above_the_best_result_at_t20():
    best = max(b for _, o, s, _, b in figures_points() if s == "com" and o.get("T") == 20.0 and len(o) == 3)
    bound = scheme_bound(make_scheme(Scenario.preset("reference", T=20.0), "com")).sum()
    assert best * 1e6 <= bound <= best * 1e6 * 1.05


def test_bound_command_prints_json_and_rejects_a_bad_altitude(capsys):
    assert main(["bound", "--set", "T=5", "--set", "S=5e6", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    expected = scheme_bound(make_scheme(SMALL, "com"))
    assert record["bound_mbit"] == pytest.approx(expected.sum() / 1e6, rel=1e-12)
    assert record["uav_bound_mbit"] == pytest.approx((expected / 1e6).tolist(), rel=1e-12)
    assert record["method"] == "dp" and record["M"] == 2
    assert main(["bound", "--scheme", "2d-2uav", "--altitude", "99"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "altitude H = 99.0 m" in err
