"""The relaxation bound (kernels/bound.py): a hand-derived case, agreement with a dense grid, and
validity against feasible points (the authors' initial point, the NLP's answer)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skycache.kernels.bound import (
    ADMITTED_SLACK,
    max_rate_mix,
    rate_mix,
    relaxation_bound,
    scheme_bound,
    uav_bound,
    uav_bounds,
)
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.nlp import NLPConfig, solve
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.solution import Solution


@pytest.fixture(scope="module")
def small() -> Scenario:
    return Scenario.preset("reference", T=5.0, S=5e6)


def test_hand_derived_bound_when_29b_cannot_bind():
    """eta = 0 and c_r S huge: lambda = 0, Rd depends on ddu only, largest at (15, 0, 3) right above the
    sink (ddu = 3 m, the box floor): bound = N dt B log2(1 + theta cache_gain Pu_max / 3^alpha) per UAV."""
    sc = Scenario.preset("reference", T=5.0, eta=0.0, c_r=1.0, S=1e12)
    per_uav = 10 * 0.5 * 1e6 * math.log2(1 + sc.theta * 2 * 5e-3 / 3.0**2.2) * ADMITTED_SLACK
    out = uav_bound(sc)
    assert out["lambda"] == 0.0
    assert out["bound"] == pytest.approx(per_uav, rel=1e-7) and out["bound"] >= per_uav / ADMITTED_SLACK
    assert relaxation_bound(sc) == pytest.approx(2 * per_uav, rel=1e-7)


@pytest.mark.parametrize("lam", [0.0, 0.3, 0.47, 0.8, 1.0])
def test_certified_max_is_above_a_dense_grid_and_close_to_it(small, lam):
    lo, hi = np.asarray(small.box_lo), np.asarray(small.box_hi)
    grid = np.stack(
        np.meshgrid(*[np.linspace(a, b, k) for a, b, k in zip(lo, hi, (201, 101, 71))], indexing="ij"),
        axis=-1,
    ).reshape(-1, 3)
    values = rate_mix(
        small,
        lam,
        np.linalg.norm(grid - small.Ws, axis=1),
        np.linalg.norm(grid - small.Wd, axis=1),
        small.Pu_max,
        small.Ps_max,
    )
    upper, lower, at = max_rate_mix(small, lam, lo, hi, small.Pu_max, small.Ps_max, rtol=1e-9)
    assert upper >= values.max() and upper >= lower
    assert upper - lower <= 1e-9 * lower
    assert upper <= values.max() * (1 + 1e-3)  # a 0.1 m grid already comes within 0.1 %
    assert np.all(at >= lo) and np.all(at <= hi)


def test_bound_is_above_every_feasible_point(small):
    x0 = Solution.initial(small)
    initial = evaluate_solution(small, x0)
    result = solve(make_scheme(small, "com"), NLPConfig(hover_points=2, two_phase=1))
    plain, reach = uav_bounds(small), uav_bounds(small, reach=True)
    assert bool(initial.feasible.all()) and bool(result.evaluation.feasible.all())
    assert np.all(plain == plain[0])  # end points are dropped: one value for all UAVs
    assert np.all(reach <= plain) and np.all(reach > plain[0] * 0.5)
    assert np.all(result.throughput <= reach) and np.all(initial.throughput <= reach)


def test_scheme_bounds_shrink_with_what_the_scheme_fixes(small):
    """2d-2uav fixes the altitude (a plane inside the box) and the powers (at most their bounds): lower bound."""
    com = scheme_bound(make_scheme(small, "com"))
    flat = scheme_bound(make_scheme(small, "2d-2uav", 10.0))
    assert np.all(flat < com)
    result = solve(make_scheme(small, "2d-2uav", 10.0), NLPConfig(hover_points=2, two_phase=1))
    assert np.all(result.throughput <= flat)
