"""BCD start points: structured paths respect speed, box and end points; repair and discard rules; selection."""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.bcd import BCDConfig
from skycache.bcd.config import STRUCTURED_STARTS
from skycache.bcd.starts import (
    _slot_balance,
    harvest_pays_flight,
    hover_path,
    paced_path,
    repair,
    start_points,
    structured_path,
)
from skycache.errors import SolutionFileError
from skycache.kernels.numpy_backend import evaluate
from skycache.schemes import make_scheme

GEOMETRY = ("speed", "endpoints", "box")


def geometry_ok(sc1: Scenario, q: np.ndarray) -> bool:
    zero = np.zeros((1, sc1.N))
    ev = evaluate(sc1, q[None], zero, zero, zero)
    return all(bool(ev.constraints[k][0]) for k in GEOMETRY)


@pytest.mark.parametrize("scheme_name", ["com", "2d-2uav"])
@pytest.mark.parametrize("T", [5.0, 20.0])
def test_structured_starts_respect_speed_box_endpoints_and_can_pay_for_flight(scheme_name, T):
    scheme = make_scheme(Scenario.preset("reference", T=T), scheme_name, H=5.0)
    for m in range(scheme.scenario.M):
        sc1 = scheme.scenario.uav(m)
        for name in STRUCTURED_STARTS[1:]:
            point = structured_path(scheme, sc1, name)
            assert point is not None, name
            q, tau, Pu, Ps = point
            assert q.shape == (sc1.N + 1, 3) and tau.shape == Pu.shape == Ps.shape == (sc1.N,)
            assert geometry_ok(sc1, q) and harvest_pays_flight(sc1, q), name
            if scheme.altitude is not None:
                assert np.all(q[:, 2] == 5.0)


def test_mid_start_flies_at_full_speed_and_hovers_above_the_midpoint():
    """T = 20 (N = 40), UAV 1 from (0, 10, 10): 15.78 m to (10, 0, 3) = 2 slots of 10 m, 2 slots back to
    (20, 10, 10), so the 36 spare slots hover at the midpoint: 37 waypoints q[2..38] there."""
    scheme = make_scheme(Scenario.preset("reference"), "com")
    sc1 = scheme.scenario.uav(0)
    q = structured_path(scheme, sc1, "mid")[0]
    at_mid = np.all(np.isclose(q, [10.0, 0.0, 3.0]), axis=1)
    assert at_mid.sum() == 37 and at_mid[2:39].all()
    np.testing.assert_allclose(np.linalg.norm(q[1] - q[0]), np.sqrt(249.0) / 2)


def test_bs_sink_start_passes_the_bs_before_hovering_above_the_sink():
    sc1 = Scenario.preset("reference").uav(0)
    q = structured_path(make_scheme(sc1, "com"), sc1, "bs-sink")[0]
    at_bs = np.flatnonzero(np.all(np.isclose(q, [5.0, 0.0, 3.0]), axis=1))
    at_sink = np.flatnonzero(np.all(np.isclose(q, [15.0, 0.0, 3.0]), axis=1))
    assert at_bs.size and at_sink.size and at_bs.max() < at_sink.min() and at_sink.size > at_bs.size


def test_full_speed_legs_are_paced_where_the_harvest_cannot_pay_for_them():
    """To above the sink at full speed: two 9.67 m steps cost 0.0338 J each (flight_energy_scale 1e-3) while
    0.0372 + 0.0241 J are harvested even at tau = 0, so (29d) fails in slot 2 (-6.3 mJ). Paced, slot 1 takes
    the full 10 m step (+0.88 mJ), slot 2 the longest affordable of the 64 lengths, 56/64 of it (8.75 m,
    +1.00 mJ; 57/64 would end below zero), slot 3 the remaining 0.59 m."""
    sc1 = Scenario.preset("reference").uav(0)
    sink = np.array([15.0, 0.0, 3.0])
    fast = hover_path(sc1, [sink], [1.0])
    assert geometry_ok(sc1, fast) and not harvest_pays_flight(sc1, fast)
    q = structured_path(make_scheme(sc1, "com"), sc1, "sink")[0]
    assert geometry_ok(sc1, q) and harvest_pays_flight(sc1, q)
    D = np.linalg.norm(np.diff(q, axis=0), axis=1)
    step = sc1.step_max - 2e-6
    np.testing.assert_allclose(D[:2], [step, 56 / 64 * step])
    np.testing.assert_allclose(D[0] + D[1] + D[2], np.linalg.norm(sink - q[0]))
    assert np.all(q[3 : sc1.N - 1] == sink)
    balance = _slot_balance(sc1, q[0], q[1][None])[0]
    np.testing.assert_allclose(balance, 0.88e-3, rtol=0.01)
    longer = q[1] + 57 / 64 * step * (sink - q[1]) / np.linalg.norm(sink - q[1])
    assert (
        balance + _slot_balance(sc1, q[1], longer[None])[0]
        < 0
        <= balance + _slot_balance(sc1, q[1], q[2][None])[0]
    )


def test_paced_path_is_none_where_not_even_hovering_is_paid_for():
    """P_WPT = 1 W harvests 3.7e-5 J a slot above the BS at tau = 0, less than the 1.6e-4 J of one hover slot."""
    sc1 = Scenario.preset("reference", P_WPT=1.0).uav(0)
    assert paced_path(sc1, [np.array([5.0, 0.0, 3.0])], [1.0]) is None
    assert structured_path(make_scheme(sc1, "com"), sc1, "bs") is None


def test_too_short_a_horizon_has_no_structured_start():
    sc1 = Scenario.preset("reference", T=1.0).uav(0)  # N = 2: 10 m to the midpoint and back is 31.6 m
    assert hover_path(sc1, [np.array([10.0, 0.0, 3.0])], [1.0]) is None
    points, discarded = start_points(make_scheme(sc1, "com"), BCDConfig(starts=3))
    assert [name for name, _ in points[0]] == ["initial"]
    assert [d["start"] for d in discarded] == ["mid", "bs-sink"]
    assert all("no path reaches its hover points" in d["reason"] for d in discarded)


def test_repair_clips_into_the_box_and_bounds_and_discards_a_too_long_step():
    scheme = make_scheme(Scenario.preset("reference", T=5.0), "com")
    sc1 = scheme.scenario.uav(0)
    x0 = Solution.initial(sc1)
    q = x0.q[0].copy()
    q[3, 2] = 50.0  # above the box: clipped to 10 m
    q[0] = [1.0, 1.0, 1.0]  # wrong start point: set to qI
    (q_r, tau_r, Pu_r, Ps_r), reason = repair(
        scheme, sc1, (q, np.full(sc1.N, 1.5), np.full(sc1.N, 1.0), np.full(sc1.N, -1.0))
    )
    assert reason == "" and geometry_ok(sc1, q_r) and q_r[3, 2] == 10.0
    np.testing.assert_array_equal(q_r[0], sc1.qI_array[0])
    assert np.all(tau_r == 1.0) and np.all(Pu_r == sc1.Pu_max) and np.all(Ps_r == 0.0)
    jump = x0.q[0].copy()
    jump[1] = [20.0, 0.0, 3.0]  # sqrt(549) = 23.43 m in slot 1 > Vmax dt = 10 m
    fixed, reason = repair(scheme, sc1, (jump, x0.tau[0], x0.Pu[0], x0.Ps[0]))
    assert fixed is None and reason.startswith("step 1 is 23.43 m > Vmax dt = 10 m")


def test_start_points_per_uav_with_a_user_start_and_the_scheme_applied():
    scheme = make_scheme(Scenario.preset("reference", T=5.0), "2d-2uav", H=10.0)
    user = Solution.initial(scheme.scenario)
    points, discarded = start_points(scheme, BCDConfig(starts="structured"), user=[user])
    assert discarded == []
    for per_uav in points:
        assert [name for name, _ in per_uav] == [*STRUCTURED_STARTS, "user-0"]
        for _, (q, _, Pu, Ps) in per_uav:
            assert np.all(q[:, 2] == 10.0) and np.all(Pu == scheme.Pu) and np.all(Ps == scheme.Ps)
    with pytest.raises(SolutionFileError, match="start 0 has M=2, N=20; the scenario needs M=2, N=10"):
        start_points(scheme, BCDConfig(), user=[Solution.initial(Scenario.preset("reference", T=10.0))])


def test_start_selection_by_option():
    assert BCDConfig().start_names() == ("initial", "mid", "bs-sink", "bs")
    assert BCDConfig(acceptance="paper").start_names() == ("initial",)
    assert BCDConfig(acceptance="paper", starts="structured").start_names() == STRUCTURED_STARTS
    assert BCDConfig(starts="initial").start_names() == ("initial",)
    assert BCDConfig(starts=np.int64(3)).start_names() == STRUCTURED_STARTS[:3]
