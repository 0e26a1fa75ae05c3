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
from skycache.kernels.bound import (
    bound_cache_key,
    cache_path,
    load_cached,
    scheme_bound,
    store_cached,
    uav_bounds,
)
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


def test_the_coarse_dp_bound_is_above_the_best_stored_result_of_every_figures_point():
    """The DP alone (no box minimum) on the initial grid, multipliers searched, no refinement: a
    bound in its own right (refining only lowers it, so the default lies below it), and cheap."""
    points = figures_points()
    assert len(points) >= 60
    for preset, overrides, scheme_name, H, best_mbit in points:
        scheme = make_scheme(Scenario.preset(preset, **overrides), scheme_name, H)
        sc = scheme.scenario
        bound = sum(
            bound_dp.uav_bound_dp(sc, m, scheme.altitude, scheme.Pu, scheme.Ps, rounds=0)["bound"]
            for m in range(sc.M)
        )
        assert best_mbit * 1e6 <= bound <= best_mbit * 1e6 * 1.2, (preset, overrides, scheme_name, H)


@pytest.mark.parametrize(
    ("overrides", "scheme_name", "H"),
    [
        ({"P_WPT": 10000.0, "S": 70000000.0, "T": 20.0}, "com", 5.0),  # the reference point
        ({"P_WPT": 1000.0, "S": 20000000.0, "T": 30.0}, "com", 5.0),  # the loosest: low power
        (
            {"P_WPT": 10000.0, "P_max": 0.06, "S": 70000000.0, "T": 40.0},
            "2d-2uav",
            10.0,
        ),  # fixed plane, powers
    ],
)
def test_the_default_bound_is_above_the_best_stored_result_and_close_to_it(overrides, scheme_name, H):
    best = {(json.dumps(o, sort_keys=True), s, h): b for _, o, s, h, b in figures_points()}
    best_mbit = best[json.dumps(overrides, sort_keys=True), scheme_name, H]
    bound = scheme_bound(make_scheme(Scenario.preset("reference", **overrides), scheme_name, H)).sum()
    assert best_mbit * 1e6 <= bound <= best_mbit * 1e6 * 1.03


def test_the_default_bound_is_above_the_best_stored_result_of_every_figures_point():
    """The bound every result carries (refined DP, box minimum), not only the coarse one: at every stored
    point no solver's feasible result exceeds it (~80 s on a quiet 2-core CPU)."""
    below = []
    for preset, overrides, scheme_name, H, best_mbit in figures_points():
        bound = scheme_bound(make_scheme(Scenario.preset(preset, **overrides), scheme_name, H)).sum()
        if bound < best_mbit * 1e6:
            below.append((preset, overrides, scheme_name, H, best_mbit, bound / 1e6))
    assert not below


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


def test_piecewise_flight_energy_bound_is_tighter_than_one_piece_and_close_to_the_minimum():
    rng = np.random.default_rng(5)
    a = rng.uniform(0, SMALL.step_max, 300)
    b = np.minimum(a + rng.uniform(0, 6, 300), SMALL.step_max)
    one, many = bound_dp.flight_energy_lower(SMALL, a, b, pieces=1), bound_dp.flight_energy_lower(SMALL, a, b)
    D = a[:, None] + np.linspace(0, 1, 2001)[None] * (b - a)[:, None]
    true_min = flight_energy(SMALL, D).min(axis=1)
    assert np.all(one <= many) and np.all(many <= true_min)
    assert np.all(true_min - many <= 0.02 * true_min)  # 256 pieces: within 2 % of the minimum


def test_refine_links_only_the_new_cells_and_matches_a_fresh_partition(problem):
    part = bound_dp.Partition.grid(problem, 4.0)
    refined = bound_dp.refine(part, 0.3, 1e7, np.arange(0, len(part), 3))
    fresh = bound_dp.Partition(problem, refined.lo, refined.hi)
    np.testing.assert_array_equal(refined.adj, fresh.adj)
    np.testing.assert_array_equal(refined.E_fly, fresh.E_fly)
    np.testing.assert_array_equal(refined.cost, fresh.cost)


def test_the_stationary_shortcut_bounds_the_full_dp_from_above_and_is_tight():
    """Plain N-step recursion against :func:`bound_dp._propagate` on the T = 20 s problem, where the
    best paths settle after a few steps (hover or a two-cell cycle) and the rest is extrapolated."""
    sc = Scenario.preset("reference", T=20.0)
    p = bound_dp.slot_problem(sc, 0)
    part = bound_dp.Partition.grid(p, 2.5)
    part = bound_dp.refine(part, 0.24, 1.1e7, np.arange(0, len(part), 2))
    lam, nu = 0.24, 1.1e7
    phi = bound_dp._cell_scores(p, lam, nu, part.lo, part.hi)[0]
    costm = np.where(part.adj, nu * sc.flight_energy_scale * part.E_fly, np.inf)
    V0 = np.where(part.from_start, phi - nu * sc.flight_energy_scale * part.E_start, -np.inf)
    V, plain = V0, []
    for _ in range(sc.N - 2):
        V = phi + np.max(V[:, None] - costm, axis=0)
        plain.append(V)
    last, fast = bound_dp._propagate(V0, phi, costm, sc.N - 2)
    assert len(fast) == sc.N - 2 and np.array_equal(last, fast[-1])
    for exact, short in zip(plain, fast):
        fin = np.isfinite(exact)
        np.testing.assert_array_equal(fin, np.isfinite(short))
        assert np.all(short[fin] >= exact[fin] - 1e-12 * np.abs(exact[fin]))
        assert np.all(short[fin] <= exact[fin] + 1e-9 * np.abs(exact[fin]))


def test_checkpoint_multipliers_give_subgradients_and_reduce_to_the_total_balance():
    """g is convex in (lambda, nu_1..nu_K) on a fixed partition and cell_path's grad is a
    subgradient; with the early multipliers at 0, g is the single (29d)-sum bound's."""
    p1 = bound_dp.slot_problem(SMALL, 0, checkpoints=())
    pk = bound_dp.slot_problem(SMALL, 0, checkpoints=(3, 6, 10, 12))
    assert pk.checkpoints == (3, 6, 10)
    part1, partk = bound_dp.Partition.grid(p1, 3.0), bound_dp.Partition.grid(pk, 3.0)
    g1 = bound_dp.cell_path(part1, 0.4, 2e7)[0]
    assert bound_dp.cell_path(partk, 0.4, [0.0, 0.0, 2e7])[0] == pytest.approx(g1, rel=1e-12)
    rng = np.random.default_rng(6)
    points = [(rng.uniform(0, 1), rng.uniform(0, 5e7, 3)) for _ in range(8)]
    evaluated = [bound_dp.cell_path(partk, lam, nu)[:2] for lam, nu in points]
    for (lam_x, nu_x), (g_x, grad) in zip(points, evaluated):
        for (lam_y, nu_y), (g_y, _) in zip(points, evaluated):
            step = np.concatenate([[lam_y - lam_x], nu_y - nu_x])
            assert g_y >= g_x + grad @ step - 1e-7 * abs(g_x)


def test_the_checkpointed_bound_is_above_feasible_points():
    out = bound_dp.uav_bound_dp(SMALL, 0, checkpoints=(2, 5), rounds=1)
    assert len(out["nu"]) == 3 and all(v >= 0 for v in out["nu"])
    feasible = random_feasible(SMALL, np.random.default_rng(7), 1000)
    assert len(feasible) >= 20 and np.all(feasible[:, 0] <= out["bound"])


# ---------------------------------------------------------------------- disk cache
CHEAP = {"rounds": 0}


def test_a_repeated_bound_is_read_from_the_disk_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SKYCACHE_KERNEL_CACHE", str(tmp_path))
    scheme = make_scheme(SMALL, "com")
    first = scheme_bound(scheme, dp_options=CHEAP)
    files = list((tmp_path / "bounds").iterdir())
    assert [f.suffix for f in files] == [".json"]  # one file, no temporary left behind
    np.testing.assert_array_equal(first, scheme_bound(scheme, dp_options=CHEAP, cache=False))

    def refuse(*args, **kwargs):
        raise AssertionError("computed again")

    monkeypatch.setattr(bound_dp, "uav_bound_dp", refuse)
    np.testing.assert_array_equal(scheme_bound(scheme, dp_options=CHEAP), first)
    with pytest.raises(AssertionError, match="computed again"):  # other options: another key
        scheme_bound(scheme, dp_options={"rounds": 0, "max_cells": 200})
    with pytest.raises(AssertionError, match="computed again"):  # another scenario
        scheme_bound(make_scheme(SMALL.replace(S=6e6), "com"), dp_options=CHEAP)


@pytest.mark.parametrize(
    "damage",
    [
        b"",
        b"{not json",
        b'{"key": "another", "uav_bound_bit": [1.0, 1.0]}',
        b'{"key": "KEY", "uav_bound_bit": [1.0]}',
        b'{"key": "KEY", "uav_bound_bit": [NaN, 1.0]}',
        b'{"key": "KEY", "uav_bound_bit": ["a", 1.0]}',
        b'{"key": "KEY"}',
        b"[1, 2]",
        b"\xff\xfe\x00",
    ],
)
def test_a_damaged_cache_file_is_ignored_and_recomputed(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("SKYCACHE_KERNEL_CACHE", str(tmp_path))
    scheme = make_scheme(SMALL, "com")
    key = bound_cache_key(scheme, False, 1e-7, "dp", CHEAP)
    path = cache_path(key)
    path.parent.mkdir(parents=True)
    path.write_bytes(damage.replace(b"KEY", key.encode()))
    expected = scheme_bound(scheme, dp_options=CHEAP, cache=False)
    np.testing.assert_array_equal(scheme_bound(scheme, dp_options=CHEAP), expected)
    np.testing.assert_array_equal(load_cached(key, SMALL.M), expected)  # and the file is repaired


def test_an_unwritable_cache_still_gives_the_bound(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("SKYCACHE_KERNEL_CACHE", str(blocker))  # a file where the folder should be
    scheme = make_scheme(SMALL, "com")
    np.testing.assert_array_equal(
        scheme_bound(scheme, dp_options=CHEAP), scheme_bound(scheme, dp_options=CHEAP, cache=False)
    )
    assert not store_cached("0" * 64, np.ones(2))


def test_wide_cells_are_halved_across_their_longest_axis(problem):
    part = bound_dp.Partition.grid(problem, 8.0)  # cells up to 8 m wide
    cells = np.arange(len(part))
    extent = (part.hi - part.lo)[cells]
    compact = bound_dp.refine(part, 0.3, 1e7, cells, wide=0.0)
    children = compact.hi[-2 * len(cells) :] - compact.lo[-2 * len(cells) :]
    longest = extent.argmax(axis=1)
    halved = np.concatenate([extent, extent])
    halved[np.arange(2 * len(cells)), np.concatenate([longest, longest])] /= 2
    np.testing.assert_allclose(children, halved, rtol=1e-12)


def test_a_partition_still_paying_off_at_its_cap_is_extended_and_only_tightens():
    sc = Scenario.preset("reference", T=10.0)
    capped = bound_dp.uav_bound_dp(sc, 0, max_cells=200, extend_cells=200)
    extended = bound_dp.uav_bound_dp(sc, 0, max_cells=200, extend_cells=400)
    moved = (capped["history"][-2] - capped["history"][-1]) / capped["history"][-2]
    assert moved >= bound_dp.EXTEND_RTOL  # still paying off at 200 cells
    assert capped["cells"] <= 200 < extended["cells"] <= 400
    assert extended["history"][: len(capped["history"])] == capped["history"]  # the same run up to the cap
    assert extended["bound"] < capped["bound"]
