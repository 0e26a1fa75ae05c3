"""drl.ddpg, drl.mlp, drl.replay: the lean DDPG against autograd, torch's Adam and SB3's DDPG update."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the drl extra is not installed: pip install 'skycache[drl]'")
pytest.importorskip("stable_baselines3", reason="the drl extra is not installed: pip install 'skycache[drl]'")

from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skycache import Scenario
from skycache.drl.config import DRLConfig, DrlConfigError
from skycache.drl.ddpg import FlatAdam, LeanDDPG, learn
from skycache.drl.env import UavCacheEnv
from skycache.drl.mlp import FlatMlp
from skycache.drl.replay import ReplayBuffer
from skycache.drl.sb3_agent import TwoRateDDPG

OBS, ACT, B = 13, 12, 16


def autograd_copy(net: FlatMlp) -> tuple[torch.nn.Sequential, list[torch.nn.Linear]]:
    """The same network as ``torch.nn`` layers (for autograd)."""
    layers: list[torch.nn.Module] = []
    linears = []
    for W, b in zip(net.W, net.b):
        lin = torch.nn.Linear(W.shape[1], W.shape[0])
        with torch.no_grad():
            lin.weight.copy_(W)
            lin.bias.copy_(b)
        linears.append(lin)
        layers += [lin, torch.nn.ReLU()]
    layers[-1] = torch.nn.Tanh() if net.tanh_output else torch.nn.Identity()
    return torch.nn.Sequential(*layers), linears


@pytest.mark.parametrize("tanh_output", [True, False])
def test_flat_mlp_gradients_are_autograds(tanh_output):
    net = FlatMlp([7, 20, 15, 3], tanh_output, torch.Generator().manual_seed(1))
    model, linears = autograd_copy(net)
    x = torch.randn(B, 7, generator=torch.Generator().manual_seed(2), requires_grad=True)
    weights = torch.randn(B, 3, generator=torch.Generator().manual_seed(3))
    loss = (model(x) * weights).sum()  # dLoss/dy = weights
    loss.backward()
    acts = net.forward(x.detach())
    torch.testing.assert_close(acts[-1], model(x).detach(), rtol=1e-6, atol=1e-6)
    dx = net.backward(acts, weights, input_grad=True)
    torch.testing.assert_close(dx, x.grad, rtol=1e-5, atol=1e-6)
    for lin, gW, gb in zip(linears, net.gW, net.gb):
        torch.testing.assert_close(gW, lin.weight.grad, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(gb, lin.bias.grad, rtol=1e-5, atol=1e-6)
    before = net.grad.clone()
    assert net.backward(net.forward(x.detach()), weights, weight_grads=False) is None
    torch.testing.assert_close(net.grad, before, rtol=0, atol=0)  # left alone


def test_flat_adam_is_torch_adam():
    net = FlatMlp([5, 8, 2], True, torch.Generator().manual_seed(0))
    reference = net.theta.clone().requires_grad_()
    ours, theirs = FlatAdam(net, lr=1e-2), torch.optim.Adam([reference], lr=1e-2, foreach=False)
    gen = torch.Generator().manual_seed(4)
    for _ in range(5):
        g = torch.randn(net.theta.shape, generator=gen)
        net.grad.copy_(g)
        reference.grad = g.clone()
        ours.step()
        theirs.step()
    torch.testing.assert_close(net.theta, reference.detach(), rtol=1e-6, atol=1e-7)
    assert not torch.equal(net.theta, FlatMlp([5, 8, 2], True, torch.Generator().manual_seed(0)).theta)


def sb3_twin(agent: LeanDDPG, env: UavCacheEnv) -> TwoRateDDPG:
    """SB3's DDPG with the lean agent's settings and weights (actor, critic and both targets)."""
    c = agent.config
    model = TwoRateDDPG(
        "MlpPolicy",
        env,
        learning_rate=c.actor_lr,
        critic_learning_rate=c.critic_lr,
        batch_size=c.batch_size,
        tau=c.polyak,
        gamma=c.gamma,
        learning_starts=0,
        policy_kwargs={"net_arch": list(c.net_arch)},
        seed=0,
        device="cpu",
    )
    model.set_logger(Logger(None, []))
    pairs = (
        (model.actor.mu, agent.actor),
        (model.actor_target.mu, agent.actor_target),
        (model.critic.qf0, agent.critic),
        (model.critic_target.qf0, agent.critic_target),
    )
    with torch.no_grad():
        for seq, net in pairs:
            for lin, W, b in zip([m for m in seq if isinstance(m, torch.nn.Linear)], net.W, net.b):
                lin.weight.copy_(W)
                lin.bias.copy_(b)
    return model


def sb3_parameters(model: TwoRateDDPG) -> list[torch.Tensor]:
    return [
        torch.cat([p.detach().ravel() for p in seq.parameters()])
        for seq in (model.actor.mu, model.actor_target.mu, model.critic.qf0, model.critic_target.qf0)
    ]


def test_lean_update_is_sb3s_ddpg_train_step():
    env = UavCacheEnv(Scenario.preset("reference", T=5.0))
    config = DRLConfig(
        net_arch=(24, 16), batch_size=B, actor_lr=1e-3, critic_lr=1e-2, polyak=0.1, gamma=0.9, action_l2=0.0
    )  # action_l2 0: SB3's actor loss
    agent = LeanDDPG(OBS, ACT, config, capacity=40)
    rng = np.random.default_rng(0)
    for _ in range(4):
        agent.buffer.add_episode(
            rng.normal(size=(11, OBS)).astype(np.float32),
            rng.uniform(-1, 1, (10, ACT)).astype(np.float32),
            rng.normal(size=10).astype(np.float32),
            terminated=True,
        )
    model = sb3_twin(agent, env)
    for step in range(3):
        index = torch.from_numpy(rng.integers(0, 40, B))
        s, a, r, done, s_next, _ = agent.buffer.sample(index)
        batch = ReplayBufferSamples(
            observations=s.clone(),
            actions=a.clone(),
            next_observations=s_next.clone(),
            dones=done.clone(),
            rewards=r.clone(),
        )
        model.replay_buffer.sample = lambda *_, batch=batch, **__: batch
        model.train(gradient_steps=1, batch_size=B)
        agent.update(index)
        for theirs, net in zip(
            sb3_parameters(model), (agent.actor, agent.actor_target, agent.critic, agent.critic_target)
        ):
            torch.testing.assert_close(net.theta, theirs, rtol=1e-5, atol=1e-6, msg=f"step {step}")
    assert agent.updates == model._n_updates == 3
    assert float(done.sum()) > 0  # some terminal transitions took part: their y is r alone


def test_learn_takes_one_gradient_step_per_step_past_learning_starts():
    env = UavCacheEnv(Scenario.preset("reference", T=5.0))  # N = 10
    config = DRLConfig(episodes=4, net_arch=(8,), batch_size=B, learning_starts=15)
    agent = LeanDDPG(OBS, ACT, config, capacity=40)
    returns = []
    steps = learn(env, agent, config.episodes, lambda info, ret: returns.append((info["throughput"], ret)))
    assert steps == 40 and agent.updates == 40 - 15 and len(returns) == 4
    rows = agent.buffer.rows
    o, a = OBS, ACT
    np.testing.assert_array_equal(
        rows[:, o + a + 1], np.tile([0.0] * 9 + [1.0], 4)
    )  # done at each episode end
    for k in range(40):
        if (k + 1) % 10:  # s' of k is s of k + 1
            np.testing.assert_array_equal(rows[k, o + a + 2 :], rows[k + 1, :o])
    assert np.all(np.abs(rows[:, o : o + a]) <= 1.0)
    # the returns are those of the stored rewards
    np.testing.assert_allclose(
        [ret for _, ret in returns], rows[:, o + a].reshape(4, 10).sum(axis=1), rtol=1e-6
    )


def test_replay_buffer_overwrites_the_oldest_transitions():
    buf = ReplayBuffer(capacity=25, obs_dim=2, act_dim=1)
    for episode in range(3):
        obs = np.arange(11, dtype=np.float32)[:, None].repeat(2, 1) + 100 * episode
        buf.add_episode(
            obs, np.full((10, 1), episode, dtype=np.float32), np.arange(10, dtype=np.float32), True
        )
    assert (buf.size, buf.pos) == (25, 5)
    np.testing.assert_array_equal(buf.rows[:5, 0], [205, 206, 207, 208, 209])  # episode 2's last five ...
    np.testing.assert_array_equal(buf.rows[5:10, 0], [5, 6, 7, 8, 9])  # ... after episode 0's last five
    np.testing.assert_array_equal(buf.rows[5:, 2], [0] * 5 + [1] * 10 + [2] * 5)
    s, a, r, done, s_next, s_a = buf.sample(torch.tensor([4, 5]))
    np.testing.assert_array_equal(s.numpy(), [[209, 209], [5, 5]])
    np.testing.assert_array_equal(s_next.numpy(), [[210, 210], [6, 6]])
    np.testing.assert_array_equal(done.numpy().ravel(), [1.0, 0.0])
    np.testing.assert_array_equal(s_a.numpy(), [[209, 209, 2], [5, 5, 0]])
    np.testing.assert_array_equal(r.numpy().ravel(), [9, 5])
    assert a.shape == (2, 1)


def test_action_l2_adds_its_gradient_to_the_actor_loss():
    """action_l2: the actor gradient of an update is autograd's of -mean(Q(s, mu(s))) + action_l2 mean(mu(s)^2)."""
    config = DRLConfig(net_arch=(24, 16), batch_size=B, action_l2=0.7)
    agent = LeanDDPG(OBS, ACT, config, capacity=40)
    rng = np.random.default_rng(1)
    for _ in range(4):
        agent.buffer.add_episode(
            rng.normal(size=(11, OBS)).astype(np.float32),
            rng.uniform(-1, 1, (10, ACT)).astype(np.float32),
            rng.normal(size=10).astype(np.float32),
            terminated=True,
        )
    actor, actor_linears = autograd_copy(agent.actor)
    index = torch.from_numpy(rng.integers(0, 40, B))
    agent.update(index)
    critic, _ = autograd_copy(agent.critic)  # the actor loss uses the critic just updated
    s = agent.buffer.sample(index)[0].clone()
    mu = actor(s)
    loss = -critic(torch.cat([s, mu], 1)).mean() + config.action_l2 * (mu * mu).mean()
    loss.backward()
    for lin, gW, gb in zip(actor_linears, agent.actor.gW, agent.actor.gb):
        torch.testing.assert_close(gW, lin.weight.grad, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(gb, lin.bias.grad, rtol=1e-4, atol=1e-6)
    with pytest.raises(DrlConfigError, match="action_l2"):
        DRLConfig(agent="sb3", action_l2=0.1)
    assert DRLConfig().actor_penalty == 100.0 and DRLConfig(agent="sb3").actor_penalty == 0.0
