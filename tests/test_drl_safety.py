"""drl.safety: the safety layer keeps (29b) and (29d) for every action; the tau repair; all against the float64 reference."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the drl extra is not installed: pip install 'skycache[drl]'")

from skycache import Scenario
from skycache.drl.env import UavCacheEnv
from skycache.drl.safety import feasible_without_29c, repair_tau
from skycache.kernels.numpy_backend import distances, evaluate, flight_energy, harvested_energy
from skycache.schemes import make_scheme

SCHEMES = ("com", "3d-op", "2d-2uav")
PAPER_E0 = 60.0
"""[J] stored at t = 0 so that the paper preset's backup (flight costs ~0.2 J a slot, harvest ~0.02 J) fits."""


def random_episode(env: UavCacheEnv, seed: int) -> dict:
    """One episode of biased uniform actions (the bias pushes the UAVs off the straight path, tau high)."""
    rng = np.random.default_rng(seed)
    env.reset()
    bias = rng.uniform(-1.0, 1.0, env.action_space.shape)
    done, info = False, {}
    while not done:
        _, _, done, _, info = env.step(np.clip(bias + rng.uniform(-1.0, 1.0, env.action_space.shape), -1, 1))
    return info


def reference(sc: Scenario, sol):
    return evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize(
    ("preset", "T", "E0"),
    [
        ("reference", 5.0, 0.0),
        ("reference", 20.0, 0.0),
        ("reference", 50.0, 0.0),
        ("paper", 10.0, PAPER_E0),
        ("paper", 30.0, PAPER_E0),
    ],
)
def test_random_actions_through_the_layer_break_nothing_but_29c(scheme, preset, T, E0):
    sc = Scenario.preset(preset, T=T, E0=E0)
    env = UavCacheEnv(make_scheme(sc, scheme, 5.0))
    for seed in range(12):
        info = random_episode(env, seed)
        assert info["guaranteed"].all()
        ev = reference(env.sc, info["solution"])
        ok = feasible_without_29c(ev)
        assert ok.all(), (seed, {k: v.tolist() for k, v in ev.margins.items()})
        # the environment's own (29d) flag agrees with the reference
        np.testing.assert_array_equal(info["first_violation_29d"], ev.first_violation_29d)


def test_without_the_layer_the_same_actions_break_29d():
    """The check above can fail: the same random actions with the projection only break (29d) or (29b)."""
    sc = Scenario.preset("reference", T=20.0)
    env = UavCacheEnv(sc, safety=False)
    broken = [
        not feasible_without_29c(reference(sc, random_episode(env, seed)["solution"])).all()
        for seed in range(12)
    ]
    assert sum(broken) >= 6


def test_paper_preset_without_stored_energy_is_not_guaranteed():
    """E0 = 0 with the paper's flight energy: the backup breaks (29d) in slot 1, and the env says so."""
    env = UavCacheEnv(Scenario.preset("paper", T=5.0))
    info = random_episode(env, 0)
    assert not info["guaranteed"].any()
    assert not reference(env.sc, info["solution"]).constraints["energy"].any()


def test_reserve_is_the_deficit_of_the_backup_path():
    """R(qI, N) equals the worst cumulative (29d) deficit of the straight, harvesting backup path, by the reference."""
    sc = Scenario.preset("paper", T=5.0).uav(0)
    env = UavCacheEnv(sc)
    p, qF, N = tuple(sc.qI_array[0]), tuple(sc.qF_array[0]), sc.N
    q = np.linspace(sc.qI_array[0], sc.qF_array[0], N + 1)
    dsu, _ = distances(sc, q[1:])
    D = np.linalg.norm(np.diff(q, axis=0), axis=-1)
    margin = np.cumsum(harvested_energy(sc, np.zeros(N), dsu) - sc.flight_energy_scale * flight_energy(sc, D))
    expected = max(0.0, -float(margin.min()))
    assert expected > 0.0
    assert env.layer.reserve(p, qF, N) == pytest.approx(expected, rel=1e-12)
    assert env.layer.reserve(qF, qF, 0) == 0.0


def test_29b_clip_binds_exactly_at_the_cache_bound():
    """Full tau and Pu, no BS power (Ru = 0): the (29b) clip keeps sum tau dt (Rd - Ru) at c_r S, not above."""
    sc = Scenario.preset("reference", T=20.0, c_r=0.1, S=20e6)
    env = UavCacheEnv(sc)
    env.reset()
    done, info = False, {}
    action = np.tile(np.array([0.0, 0.0, 0.0, 1.0, 1.0, -1.0], dtype=np.float32), sc.M)
    while not done:
        _, _, done, _, info = env.step(action)
    ev = reference(sc, info["solution"])
    excess = ev.throughput - ev.uplink
    assert ev.constraints["29b"].all()
    np.testing.assert_allclose(excess, sc.c_r * sc.S, rtol=1e-9)
    assert (info["solution"].tau < 1.0).any()


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("T", [5.0, 20.0])
def test_repaired_random_episodes_are_feasible_where_the_demand_is_within_reach(scheme, T):
    sc = Scenario.preset("reference", T=T, S=2e6)
    env = UavCacheEnv(make_scheme(sc, scheme, 5.0), repair=True)
    for seed in range(6):
        info = random_episode(env, seed)
        ev = reference(env.sc, info["solution"])
        assert info["feasible"] and bool(ev.feasible.all()), seed
        assert info["throughput"] == pytest.approx(float(ev.throughput.sum()), rel=1e-12)
        if info["raw_feasible"]:  # the LP optimum is never below a feasible tau of the same path
            assert info["throughput"] >= info["raw_throughput"]


def test_repair_keeps_a_better_feasible_tau_and_improves_a_short_one():
    """An episode short of S by (29c) becomes feasible when the LP can deliver S on its path."""
    sc = Scenario.preset("reference", T=20.0, S=30e6)
    env = UavCacheEnv(sc)
    env.reset()
    done, info = False, {}
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    action[3::6] = -0.8  # tau = 0.1: far too little delivered
    while not done:
        _, _, done, _, info = env.step(action)
    before = reference(sc, info["solution"])
    assert not before.constraints["29c"].any()
    fixed, ev, taken = repair_tau(sc, info["solution"])
    assert all(taken) and bool(ev.feasible.all())
    np.testing.assert_array_equal(fixed.q, info["solution"].q)
    assert float(ev.throughput.sum()) > float(before.throughput.sum())


def test_repaired_episode_reward_is_that_of_the_repaired_tau():
    """repair=True: the same actions earn the raw return plus the LP's gain and the (29c) shortfall it removes."""
    sc = Scenario.preset("reference", T=20.0, S=30e6)
    action = np.zeros(12, dtype=np.float32)
    action[3::6] = -0.8  # tau = 0.1: short of S, which the LP repairs
    returns, infos = [], []
    for repair in (False, True):
        env = UavCacheEnv(sc, repair=repair)
        env.reset()
        total, done, info = 0.0, False, {}
        while not done:
            _, reward, done, _, info = env.step(action)
            total += reward
        returns.append(total)
        infos.append(info)
    raw, fixed = infos
    assert fixed["feasible"] and not raw["feasible"] and fixed["raw_throughput"] == raw["throughput"]
    short_raw = float(np.maximum(0.0, sc.S - raw["evaluation"].throughput).sum())
    gain = (fixed["throughput"] - raw["throughput"] + 2.0 * short_raw) / 1e6  # w_29c = 2; no shortfall left
    assert returns[1] == pytest.approx(returns[0] + gain, rel=1e-12)
