"""drl.env: the Gymnasium environment of P1 against the numpy reference (MODEL.md sections 4-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the drl extra is not installed: pip install 'skycache[drl]'")

from gymnasium.utils.env_checker import check_env

from skycache import Scenario
from skycache.drl.config import DrlConfigError, RewardWeights
from skycache.drl.env import UavCacheEnv, project_waypoint
from skycache.kernels.numpy_backend import evaluate
from skycache.schemes import make_scheme

SMALL = Scenario.preset("reference", T=5.0)  # N = 10 slots


def run_episode(env: UavCacheEnv, actions) -> tuple[dict, float, list[np.ndarray]]:
    """Drive ``env`` with ``actions[n]``; returns (final info, return, observations)."""
    obs, _ = env.reset(seed=0)
    observations, total, info = [obs], 0.0, {}
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        total += reward
        assert not truncated
    assert terminated
    return info, total, observations


@pytest.mark.parametrize("scheme", ["com", "3d-op", "2d-2uav"])
def test_check_env_passes(scheme):
    check_env(UavCacheEnv(make_scheme(SMALL, scheme)), skip_render_check=True)


def test_spaces_match_the_paper_for_two_uavs():
    env = UavCacheEnv(Scenario.preset("reference"))
    assert env.action_space.shape == (12,)  # 6 per UAV, the paper's 12
    assert env.observation_space.shape == (13,)  # 6 M + 1
    obs, _ = env.reset()
    lo, hi = np.asarray(env.sc.box_lo), np.asarray(env.sc.box_hi)
    np.testing.assert_allclose(obs[:6], (2 * (env.sc.qI_array - lo) / (hi - lo) - 1).ravel(), rtol=1e-6)
    np.testing.assert_allclose(obs[6:], [0.0, 0.0, 0.0, 0.0, 0.0, env.sc.c_r, env.sc.c_r], rtol=1e-6)


def test_project_waypoint_hand_derived():
    q_prev, qF = np.zeros(3), np.array([2.0, 0.0, 0.0])
    target = np.array([0.0, 1.0, 0.0])
    # remaining = 2 slots of 1 m: |target - qF| = sqrt(5) > 2, so the point lies on f=(1,0,0) -> target
    # at distance 2 from qF: (1+t)^2 + t^2 = 4, t = (sqrt(7) - 1)/2
    t = (math.sqrt(7.0) - 1.0) / 2.0
    np.testing.assert_allclose(project_waypoint(q_prev, target, qF, 1.0, 2), [1 - t, t, 0.0], rtol=1e-12)
    np.testing.assert_array_equal(project_waypoint(q_prev, target, qF, 1.0, 3), target)  # reachable: kept
    np.testing.assert_array_equal(project_waypoint(np.array([1.5, 0, 0]), target, qF, 1.0, 0), qF)


def fixed_actions(N: int, M: int, tau_level: float, speed: float) -> np.ndarray:
    """A deterministic action sequence: a slow spiral with varying tau and powers."""
    n = np.arange(N)[:, None]
    m = np.arange(M)[None, :]
    a = np.empty((N, M, 6))
    a[..., 0] = speed * np.cos(0.7 * n + m)
    a[..., 1] = speed * np.sin(0.7 * n + m)
    a[..., 2] = 0.5 * speed * np.cos(1.3 * n - m)
    a[..., 3] = tau_level + 0.1 * np.sin(n + m)
    a[..., 4] = 0.8 * np.cos(0.5 * n)
    a[..., 5] = 0.6 * np.sin(0.9 * n + 2 * m)
    return a.reshape(N, 6 * M)


@pytest.mark.parametrize(
    "tau_level, speed, safety, energy_ok",
    [(-0.6, 0.05, True, True), (0.9, 1.0, False, False), (0.9, 1.0, True, True)],
)
def test_fixed_actions_reproduce_the_numpy_reference(tau_level, speed, safety, energy_ok):
    sc = Scenario.preset("reference", T=10.0, S=8e6)
    env = UavCacheEnv(sc, safety=safety)  # without the safety layer, fast flight breaks (29d)
    info, total, _ = run_episode(env, fixed_actions(sc.N, sc.M, tau_level, speed))
    sol = info["solution"]
    ev = evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    # the reported throughput is the reference evaluation of the visited Solution ...
    assert info["throughput"] == pytest.approx(float(ev.throughput.sum()), rel=1e-12)
    # ... and the environment's own running sums agree with it, slot by slot physics included
    np.testing.assert_allclose(info["delivered"], ev.throughput, rtol=1e-12)
    np.testing.assert_allclose(info["uplink"], ev.uplink, rtol=1e-12)
    np.testing.assert_array_equal(info["first_violation_29d"], ev.first_violation_29d)
    assert bool(np.all(ev.constraints["energy"])) is energy_ok
    np.testing.assert_array_equal(info["energy_margin_min"] >= 0, ev.constraints["energy"])
    np.testing.assert_array_equal(info["delivered"] <= info["uplink"] + sc.c_r * sc.S, ev.constraints["29b"])
    np.testing.assert_array_equal(info["delivered"] >= sc.S, ev.constraints["29c"])
    assert info["feasible"] == bool(np.all(ev.feasible))
    for name in ("speed", "endpoints", "box", "bounds"):
        assert ev.constraints[name].all(), name
    # the shaped return is not the throughput: penalties are subtracted
    w = RewardWeights()
    excess = np.maximum(0, ev.throughput - ev.uplink - sc.c_r * sc.S).sum()
    short = np.maximum(0, sc.S - ev.throughput).sum()
    assert total <= (ev.throughput.sum() - w.w_29b * excess - w.w_29c * short) / 1e6 + 1e-9


@pytest.mark.parametrize("scheme", ["com", "2d-2uav"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_actions_reach_qF_within_vmax(scheme, seed):
    sch = make_scheme(Scenario.preset("reference", T=3.0), scheme, 5.0)
    env = UavCacheEnv(sch)
    rng = np.random.default_rng(seed)
    # biased actions push away from qF, so the reachability projection has to act
    actions = np.clip(rng.uniform(-1, 1, (sch.scenario.N, env.action_space.shape[0])) - 0.6, -1, 1)
    info, _, observations = run_episode(env, actions)
    q = info["solution"].q
    sc = sch.scenario
    np.testing.assert_array_equal(q[:, -1], sc.qF_array)
    np.testing.assert_array_equal(q[:, 0], sc.qI_array)
    D = np.linalg.norm(np.diff(q, axis=1), axis=-1)
    assert np.all(D <= sc.step_max * (1 + 1e-12))
    assert np.all(q >= np.asarray(sc.box_lo)) and np.all(q <= np.asarray(sc.box_hi))
    if scheme == "2d-2uav":
        np.testing.assert_array_equal(q[..., 2], 5.0)
        np.testing.assert_array_equal(info["solution"].Pu, sch.Pu)
    ev = info["evaluation"]
    for name in ("speed", "endpoints", "box", "bounds"):
        assert ev.constraints[name].all(), name
    assert all(env.observation_space.contains(o) for o in observations)


def test_step_after_the_end_and_bad_weights_are_errors():
    env = UavCacheEnv(Scenario.preset("reference", T=1.0))  # N = 2; qF is exactly 2 Vmax dt away
    env.reset()
    for _ in range(2):
        env.step(np.zeros(12, dtype=np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12, dtype=np.float32))
    with pytest.raises(DrlConfigError, match="w_29b"):
        RewardWeights(w_29b=-1.0)


@pytest.mark.parametrize("base_path", ["initial", "straight"])
def test_zero_moves_follow_the_base_path(base_path):
    """v = 0: the authors' initial trajectory (MODEL.md section 8) or the straight line to qF, at full power."""
    from skycache.solution import Solution

    sc = Scenario.preset("reference", T=10.0)
    env = UavCacheEnv(sc, base_path=base_path)
    info, _, _ = run_episode(env, np.zeros((sc.N, 12)))
    q = info["solution"].q
    expected = (
        Solution.initial(sc).q
        if base_path == "initial"
        else np.stack([np.linspace(sc.qI_array[m], sc.qF_array[m], sc.N + 1) for m in range(sc.M)])
    )
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(info["solution"].Pu, sc.Pu_max)
    with pytest.raises(DrlConfigError, match="base_path"):
        UavCacheEnv(sc, base_path="line")
