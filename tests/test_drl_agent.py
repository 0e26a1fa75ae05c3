"""drl.agent: DDPG (lean and SB3) on the P1 environment — determinism, learning, timings, saved model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the drl extra is not installed: pip install 'skycache[drl]'")

import torch

from skycache import Scenario
from skycache.drl.agent import choose, evaluation_hook, greedy_episode, run_drl
from skycache.drl.config import DRLConfig, DrlConfigError
from skycache.drl.ddpg import LeanDDPG
from skycache.drl.env import UavCacheEnv
from skycache.drl.history import Candidate, TrainingLog
from skycache.drl.sb3_agent import TwoRateDDPG
from skycache.kernels.numpy_backend import evaluate

# T = 5 s (N = 10) with a small demand, so (29b)/(29c) are within reach, and a tiny network with a
# larger actor step (1e-3) so that 80 episodes teach what matters most here: a random policy flies
# fast and the k3 D^3 term of eq. (9) drains (29d). (Checked for seeds 0-5 of the lean agent: every
# greedy return beats the random bound below; seed 0 by about 150.)
EASY = Scenario.preset("reference", T=5.0, S=5e6, c_r=1.0)
TINY = DRLConfig(episodes=80, net_arch=(32, 32), learning_starts=50, actor_lr=1e-3, seed=0)
EPISODES = TINY.episodes


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    path = tmp_path_factory.mktemp("drl") / "model.pt"
    config = dataclasses.replace(TINY, model_path=str(path))
    calls = []
    result = run_drl(EASY, config, progress=lambda done, total, best: calls.append((done, total, best)))
    return result, calls, path


def random_returns(sc: Scenario, episodes: int, seed: int) -> np.ndarray:
    env = UavCacheEnv(sc)
    rng = np.random.default_rng(seed)
    returns = []
    for _ in range(episodes):
        env.reset()
        total, done = 0.0, False
        while not done:
            _, reward, done, _, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            total += reward
        returns.append(total)
    return np.asarray(returns)


def test_result_is_the_reference_evaluation_of_the_greedy_episode(trained):
    result, calls, _ = trained
    sol = result.solution
    ev = evaluate(result.scenario, sol.q, sol.tau, sol.Pu, sol.Ps)
    assert result.total_throughput == pytest.approx(float(ev.throughput.sum()), rel=1e-12)
    assert result.status == ("episodes" if bool(np.all(ev.feasible)) else "infeasible")
    if result.info["source"] == "final policy":
        assert result.info["greedy_throughput_mbit"] == pytest.approx(
            float(ev.throughput.sum()) / 1e6, rel=1e-12
        )
        assert result.info["greedy_feasible"] == bool(np.all(ev.feasible))
    assert set(result.timings) == {"train", "inference", "total"}
    assert result.timings["total"] >= result.timings["train"] + result.timings["inference"]
    assert result.info["episodes"] == result.iterations == EPISODES
    assert result.info["steps"] == EPISODES * EASY.N
    assert result.info["agent"] == "lean"
    assert result.info["gradient_steps"] == EPISODES * EASY.N - TINY.learning_starts
    assert result.info["steps_per_s"] == pytest.approx(result.info["steps"] / result.timings["train"])
    assert [c[0] for c in calls] == list(range(1, EPISODES + 1)) and {c[1] for c in calls} == {EPISODES}
    assert len(result.history) == EPISODES and np.all(np.diff(result.history) >= 0)
    assert result.history[-1] == calls[-1][2]


def test_saved_model_replays_the_greedy_episode(trained):
    """The saved model is the kept policy (the final actor or the best evaluated one): its greedy episode,
    tau repaired, is the one reported as the policy's, and the result when the result came from it."""
    result, _, path = trained
    info, _ = greedy_episode(LeanDDPG.load(path), UavCacheEnv(EASY, repair=True))
    assert info["throughput"] / 1e6 == result.info["policy_throughput_mbit"]
    if result.info["source"] == result.info["policy_source"]:
        np.testing.assert_array_equal(info["solution"].q, result.solution.q)
        np.testing.assert_array_equal(info["solution"].tau, result.solution.tau)


def test_result_is_never_below_the_best_feasible_episode_seen():
    config = dataclasses.replace(TINY, episodes=40, eval_every=5)
    result = run_drl(EASY, config)
    seen = result.history[-1]
    assert seen > 0.0  # some training episode or evaluation was feasible
    best_evaluation = max(
        (e["throughput_mbit"] for e in result.info["evaluations"] if e["feasible"]), default=0
    )
    assert [e["episodes"] for e in result.info["evaluations"]] == list(range(0, 41, 5))
    assert seen >= best_evaluation * 1e6
    assert result.status == "episodes" and bool(result.evaluation.feasible.all())
    assert result.total_throughput >= seen * (1 - 1e-9)
    assert result.info["best_feasible_mbit"] * 1e6 >= seen


def test_choose_prefers_a_feasible_training_episode_to_an_infeasible_policy():
    """choose(): an infeasible greedy episode loses to the best feasible training episode, repaired by the LP."""
    sc = EASY
    env = UavCacheEnv(sc)
    rng = np.random.default_rng(0)
    infos = []
    for _ in range(30):
        env.reset()
        done = False
        while not done:
            _, _, done, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        infos.append(info)
    feasible = [i for i in infos if i["feasible"]]
    short = [i for i in infos if not i["feasible"]]
    assert feasible and short
    best = max(feasible, key=lambda i: i["throughput"])
    policy = Candidate(short[0]["throughput"], short[0]["solution"], "final policy")
    chosen = choose(sc, policy, Candidate(best["throughput"], best["solution"], "training episode 3"))
    assert chosen.source == "training episode 3"
    ev = evaluate(sc, chosen.solution.q, chosen.solution.tau, chosen.solution.Pu, chosen.solution.Ps)
    assert bool(ev.feasible.all()) and float(ev.throughput.sum()) >= best["throughput"]


@pytest.mark.parametrize("rollback", [0.0, 0.9])
def test_rollback_sets_actor_and_target_back_to_the_best_evaluated_policy(rollback):
    """An evaluation that breaks (29c) (every action at -1: no power, tau = 0, nothing delivered) sets the
    actor and its target back to the kept policy when ``rollback > 0``, and leaves them when it is 0."""
    env = UavCacheEnv(EASY, repair=True)
    agent = LeanDDPG(env.observation_space.shape[0], env.action_space.shape[0], TINY, 100)
    log = TrainingLog(1, None)
    hook = evaluation_hook(env, log, rollback)
    hook(agent, 0)
    kept = log.best_policy
    assert kept is not None and kept.source == "evaluation after episode 0"  # the untrained actor is feasible
    agent.actor.W[-1].zero_()
    agent.actor.b[-1].fill_(-10.0)
    broken = agent.actor.theta.clone()
    hook(agent, 1)
    assert log.evaluations[-1][1:] == (0.0, False)
    if rollback > 0.0:
        assert log.rollbacks == [1]
        assert torch.equal(agent.actor.theta, kept.policy) and torch.equal(
            agent.actor_target.theta, kept.policy
        )
        assert greedy_episode(agent, env)[0]["throughput"] == kept.throughput
    else:
        assert log.rollbacks == [] and torch.equal(agent.actor.theta, broken)


def test_same_seed_same_result():
    short = dataclasses.replace(TINY, episodes=10, seed=7)
    first, again = run_drl(EASY, short), run_drl(EASY, short)
    for name in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(again.solution, name), getattr(first.solution, name))
    np.testing.assert_array_equal(again.history, first.history)
    assert again.info["greedy_return"] == first.info["greedy_return"]
    other = run_drl(EASY, dataclasses.replace(short, seed=8))
    assert not np.array_equal(other.solution.tau, first.solution.tau)


def test_greedy_policy_beats_random_policy(trained):
    result, _, _ = trained
    random = random_returns(EASY, 20, seed=0)
    # the random policy flies fast and pays (29d); 80 episodes teach the greedy policy not to
    assert result.info["greedy_return"] > random.mean() + 3 * random.std() / np.sqrt(random.size)


def test_sb3_agent_reports_the_reference_evaluation_and_the_papers_learning_rates(tmp_path):
    path = tmp_path / "model.zip"
    config = dataclasses.replace(TINY, episodes=4, learning_starts=15, agent="sb3", model_path=str(path))
    result = run_drl(EASY, config)
    sol = result.solution
    ev = evaluate(result.scenario, sol.q, sol.tau, sol.Pu, sol.Ps)
    assert result.total_throughput == pytest.approx(float(ev.throughput.sum()), rel=1e-12)
    assert (result.info["agent"], result.info["episodes"], result.info["steps"]) == ("sb3", 4, 4 * EASY.N)
    model = TwoRateDDPG.load(path)
    # after each episode that ends past learning_starts (episodes 2-4), one gradient step per step of it
    assert model._n_updates == result.info["gradient_steps"] == 3 * EASY.N
    assert [g["lr"] for g in model.actor.optimizer.param_groups] == [TINY.actor_lr]
    assert [g["lr"] for g in model.critic.optimizer.param_groups] == [TINY.critic_lr]
    info, _ = greedy_episode(model, UavCacheEnv(EASY, repair=True))
    assert info["throughput"] / 1e6 == result.info["policy_throughput_mbit"]
    if result.info["source"] == result.info["policy_source"]:
        np.testing.assert_array_equal(info["solution"].q, sol.q)
    # the defaults are the paper's; SB3 alone would give the critic the actor's rate
    model = TwoRateDDPG(
        "MlpPolicy",
        UavCacheEnv(EASY),
        learning_rate=1e-4,
        critic_learning_rate=1e-3,
        learning_starts=0,
        batch_size=8,
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=12)
    assert model.actor.optimizer.param_groups[0]["lr"] == DRLConfig().actor_lr == 1e-4
    assert model.critic.optimizer.param_groups[0]["lr"] == DRLConfig().critic_lr == 1e-3


def test_bad_settings_are_one_line_errors():
    with pytest.raises(DrlConfigError, match="episodes"):
        DRLConfig(episodes=0)
    with pytest.raises(DrlConfigError, match="critic_lr"):
        DRLConfig(critic_lr=0.0)
    with pytest.raises(DrlConfigError, match="net_arch"):
        DRLConfig(net_arch=())
    with pytest.raises(DrlConfigError, match="torch_device 'cuda' needs agent 'sb3'"):
        DRLConfig(torch_device="cuda")
