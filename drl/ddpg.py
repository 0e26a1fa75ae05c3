"""DDPG written lean in torch: the maths of Stable-Baselines3's DDPG at a fraction of its per-step cost.

Stable-Baselines3's DDPG is its TD3 with one critic, ``policy_delay = 1`` and no target-policy
noise. One gradient step on a minibatch ``(s, a, r, done, s')`` of ``batch_size`` transitions is

1. critic: ``y = r + gamma (1 - done) Q'(s', mu'(s'))`` with the target networks, then one Adam step
   (learning rate ``critic_lr``) on ``mean((Q(s, a) - y)^2)``;
2. actor: one Adam step (``actor_lr``) on ``-mean(Q(s, mu(s))) + action_l2 mean(mu(s)^2)`` with the
   critic just updated (``DRLConfig.actor_penalty``, default 100: the action penalty of OpenAI's HER
   DDPG; with ``action_l2 = 0`` this is SB3's loss);
3. targets: ``theta' <- (1 - polyak) theta' + polyak theta`` for actor and critic.

:class:`LeanDDPG` does exactly these steps with hand-written gradients (:class:`drl.mlp.FlatMlp`),
torch's fused Adam kernel on one flat parameter vector per network, and one ``lerp_`` per target.
Networks, initialisation, Adam settings (betas 0.9/0.999, eps 1e-8), replay sampling (uniform,
with replacement), Gaussian exploration noise added to the actor's action and clipped to [-1, 1],
and uniform random actions for the first ``learning_starts`` steps are SB3's.

Training schedule (:func:`learn`): an episode is flown with the current actor, stored, and then
followed by one gradient step for each of its steps past ``learning_starts``, i.e. SB3's
``train_freq=(1, "episode"), gradient_steps=-1``. The number of gradient steps, ``max(0, steps -
learning_starts)``, equals that of SB3's default (one after every step past ``learning_starts``);
only their timing within an episode differs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skycache.drl.config import DRLConfig
from skycache.drl.env import UavCacheEnv
from skycache.drl.mlp import FlatMlp
from skycache.drl.replay import ReplayBuffer

BETAS = (0.9, 0.999)
"""Adam's moment decay rates (torch's and SB3's defaults)."""
EPS = 1e-8
"""Adam's denominator floor (torch's and SB3's default)."""

NETWORKS = ("actor", "critic", "actor_target", "critic_target")
"""The networks :meth:`LeanDDPG.save` writes."""

EpisodeHook = Callable[[dict[str, Any], float], None]
"""``hook(final_info, episode_return)``, called after every training episode (and its gradient steps)."""
EvaluationHook = Callable[[int], None]
"""``evaluate(episodes_done)``, called every ``config.eval_every`` episodes (after the episode's hook)."""


class FlatAdam:
    """Adam on one :class:`~drl.mlp.FlatMlp`'s flat parameter vector, ``torch.optim.Adam``'s update.

    One call of torch's fused Adam kernel (``torch._fused_adam_``, the one ``torch.optim.Adam(fused=True)``
    runs) per step, without the optimizer's per-call bookkeeping; ``tests/test_drl_ddpg.py`` checks
    it against ``torch.optim.Adam`` step by step.
    """

    def __init__(self, net: FlatMlp, lr: float) -> None:
        self.lr = lr
        self.params, self.grads = [net.theta], [net.grad]
        self.exp_avg, self.exp_avg_sq = [torch.zeros_like(net.theta)], [torch.zeros_like(net.theta)]
        self.steps = [torch.zeros((), dtype=torch.float32)]

    def step(self) -> None:
        """One Adam step with the gradient in ``net.grad``."""
        self.steps[0].add_(1.0)
        torch._fused_adam_(
            self.params,
            self.grads,
            self.exp_avg,
            self.exp_avg_sq,
            [],
            self.steps,
            lr=self.lr,
            beta1=BETAS[0],
            beta2=BETAS[1],
            weight_decay=0.0,
            eps=EPS,
            amsgrad=False,
            maximize=False,
        )


class LeanDDPG:
    """Actor, critic, their targets and optimisers, and the replay buffer (module docstring).

    Parameters
    ----------
    obs_dim, act_dim : int
    config : DRLConfig   network widths, learning rates, batch, gamma, polyak, seed
    capacity : int       replay buffer size [transitions]
    """

    def __init__(self, obs_dim: int, act_dim: int, config: DRLConfig, capacity: int) -> None:
        self.obs_dim, self.act_dim, self.config = obs_dim, act_dim, config
        generator = torch.Generator().manual_seed(config.seed)
        hidden = list(config.net_arch)
        self.actor = FlatMlp([obs_dim, *hidden, act_dim], True, generator)
        self.critic = FlatMlp([obs_dim + act_dim, *hidden, 1], False, generator)
        self.actor_target = FlatMlp.from_state(self.actor.state())
        self.critic_target = FlatMlp.from_state(self.critic.state())
        self.actor_optimizer = FlatAdam(self.actor, config.actor_lr)
        self.critic_optimizer = FlatAdam(self.critic, config.critic_lr)
        self.buffer = ReplayBuffer(capacity, obs_dim, act_dim)
        self.updates = 0
        B, width = config.batch_size, obs_dim + act_dim
        self._d_actor_loss = torch.full((B, 1), -1.0 / B)
        # preallocated per-update tensors: critic inputs [s' | mu'(s')] and [s | mu(s)], target, dLoss/dQ
        self._sa_next, self._s_pi = torch.empty(B, width), torch.empty(B, width)
        self._l2 = config.actor_penalty
        self._y, self._dq = torch.empty(B, 1), torch.empty(B, 1)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The actor's action ``mu(obs)`` (float32, in [-1, 1]) for one observation."""
        return self.actor.forward(torch.from_numpy(obs.reshape(1, -1)))[-1][0].numpy()

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """``(mu(obs), None)``: Stable-Baselines3's ``predict`` face, so one greedy loop serves both agents."""
        return self.act(np.asarray(obs, dtype=np.float32)), None

    def update(self, index: torch.Tensor) -> None:
        """One gradient step of critic, actor and targets on the minibatch of buffer rows ``index`` (module docstring)."""
        self.update_rows(self.discounted(self.buffer.gather(index)))

    def discounted(self, rows: torch.Tensor) -> torch.Tensor:
        """``rows`` (gathered buffer rows, a copy) with the ``done`` column turned into ``gamma (1 - done)``, in place."""
        col = rows[..., self.obs_dim + self.act_dim + 1]
        col.mul_(-self.config.gamma).add_(self.config.gamma)
        return rows

    def update_rows(self, rows: torch.Tensor) -> None:
        """One gradient step on the minibatch ``rows`` of :meth:`discounted` (``batch_size`` rows).

        The critic inputs are written into preallocated tensors (no ``torch.cat``), the target
        ``y = r + gamma (1 - done) Q'`` is one ``addcmul`` into its own buffer.
        """
        config, o = self.config, self.obs_dim
        s, _, r, disc, s_next, s_a = self.buffer.split(rows)
        sa_next, s_pi = self._sa_next, self._s_pi
        sa_next[:, :o].copy_(s_next)
        sa_next[:, o:].copy_(self.actor_target.forward(s_next)[-1])
        q_next = self.critic_target.forward(sa_next)[-1]
        y = torch.addcmul(r, disc, q_next, out=self._y)
        acts = self.critic.forward(s_a)
        dq = torch.sub(acts[-1], y, out=self._dq).mul_(2.0 / len(rows))  # d mean((Q - y)^2) / dQ
        self.critic.backward(acts, dq)
        self.critic_optimizer.step()
        self.critic_target.theta.lerp_(self.critic.theta, config.polyak)  # while theta is in cache
        s_pi[:, :o].copy_(s)
        pi = self.actor.forward(s_pi[:, :o])
        s_pi[:, o:].copy_(pi[-1])
        acts = self.critic.forward(s_pi)
        d_a = self.critic.backward(
            acts, self._d_actor_loss, weight_grads=False, input_grad=True, input_from=o
        )
        if self._l2 > 0.0:  # + action_l2 mean(mu(s)^2): keeps the tanh outputs off saturation
            d_a.add_(pi[-1], alpha=2.0 * self._l2 / pi[-1].numel())
        self.actor.backward(pi, d_a)  # d -mean(Q(s, mu(s))) / d theta_mu
        self.actor_optimizer.step()
        self.actor_target.theta.lerp_(self.actor.theta, config.polyak)
        self.updates += 1

    def save(self, path: str | Path) -> None:
        """Write the four networks and the settings to ``path`` (``torch.save``)."""
        torch.save(
            {
                "obs_dim": self.obs_dim,
                "act_dim": self.act_dim,
                "config": self.config.to_dict(),
                "capacity": self.buffer.capacity,
                "networks": {name: getattr(self, name).state() for name in NETWORKS},
            },
            path,
        )

    @classmethod
    def load(cls, path: str | Path) -> LeanDDPG:
        """The agent :meth:`save` wrote (networks and settings; the replay buffer starts empty)."""
        state = torch.load(path, weights_only=True)
        agent = cls(state["obs_dim"], state["act_dim"], DRLConfig(**state["config"]), state["capacity"])
        for name in NETWORKS:
            getattr(agent, name).theta.copy_(state["networks"][name]["theta"])
        return agent


@contextmanager
def flush_denormals() -> Iterator[None]:
    """Run the block with denormal floats flushed to zero (the CPU's FTZ/DAZ mode), then switch it off again.

    Adam's moments of a weight whose gradient stays 0 (an input that is constant 0, a dead ReLU)
    decay geometrically through the denormal range (float32 below 1.2e-38), where x86 arithmetic
    is about a hundred times slower: without this mode, a gradient step of the paper-size networks
    takes 1.6x longer after the first few hundred updates. The mode is per thread and also covers
    numpy (float64 below 2.2e-308 becomes 0), so it is confined to training.
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def learn(
    env: UavCacheEnv,
    agent: LeanDDPG,
    episodes: int,
    hook: EpisodeHook | None = None,
    interrupted: Callable[[], bool] = lambda: False,
    evaluate: EvaluationHook | None = None,
) -> int:
    """Train ``agent`` for ``episodes`` episodes of ``env`` (schedule in the module docstring); returns the steps.

    Training ends early, between two episodes, once ``interrupted()`` (Ctrl-C) is true.

    The first ``learning_starts`` steps take uniform random actions, later ones ``clip(mu(s) + noise, -1, 1)``
    with ``noise ~ N(0, sigma_k^2)`` per component; numpy draws them from ``seed``. Episode ``k``'s
    ``sigma_k`` and learning-rate factor are :meth:`DRLConfig.schedule` ``(k)`` (linear from
    ``noise_sigma`` and 1 to ``noise_sigma noise_final`` and ``lr_final``); the factor scales both
    Adam rates for the gradient steps after episode ``k``. ``evaluate(0)`` runs before the first
    episode, ``evaluate(k + 1)`` after every ``eval_every``-th episode.
    """
    config, N, act_dim = agent.config, env.N, agent.act_dim
    rng = np.random.default_rng(config.seed)
    obs_log = np.empty((N + 1, agent.obs_dim), dtype=np.float32)
    actions = np.empty((N, act_dim), dtype=np.float32)
    rewards = np.empty(N, dtype=np.float32)
    steps = 0
    if evaluate is not None:
        evaluate(0)  # the untrained actor (its moves follow the environment's base path)
    for episode in range(episodes):
        if interrupted():
            break
        sigma, lr_factor = config.schedule(episode)
        agent.actor_optimizer.lr = config.actor_lr * lr_factor
        agent.critic_optimizer.lr = config.critic_lr * lr_factor
        obs_log[0], _ = env.reset()
        noise = rng.normal(0.0, sigma, (N, act_dim)).astype(np.float32)
        total, first_step, n, done, info = 0.0, steps, 0, False, {}
        while not done:
            if steps < config.learning_starts:
                actions[n] = rng.uniform(-1.0, 1.0, act_dim)
            else:
                np.clip(agent.act(obs_log[n]) + noise[n], -1.0, 1.0, out=actions[n])
            obs_log[n + 1], reward, terminated, truncated, info = env.step(actions[n])
            rewards[n] = reward
            total += reward
            done = terminated or truncated
            steps, n = steps + 1, n + 1
        agent.buffer.add_episode(obs_log[: n + 1], actions[:n], rewards[:n], terminated)
        gradient_steps = steps - max(first_step, config.learning_starts)
        if gradient_steps > 0:
            index = torch.from_numpy(rng.integers(0, agent.buffer.size, (gradient_steps, config.batch_size)))
            block = agent.discounted(
                agent.buffer.gather(index.view(-1))
            )  # every minibatch of the episode at once
            for k in range(gradient_steps):
                agent.update_rows(block[k * config.batch_size : (k + 1) * config.batch_size])
        if hook is not None:
            hook(info, total)
        if evaluate is not None and (episode + 1) % config.eval_every == 0:
            evaluate(episode + 1)
    return steps
