"""The DDPG agent of Stable-Baselines3 (``DRLConfig(agent="sb3")``), with the paper's two learning rates.

Two learning rates. SB3's DDPG has one ``learning_rate`` and, in every ``train()`` call, sets it on
both the actor and the critic optimiser (``TD3.train`` -> ``_update_learning_rate``). The paper uses
1e-4 for the actor and 1e-3 for the critic, so :class:`TwoRateDDPG` (a subclass, nothing of DDPG
rewritten) overrides only ``_update_learning_rate``: the actor optimiser gets ``learning_rate``
(1e-4) and the critic optimiser ``critic_learning_rate`` (1e-3), before every gradient step.

Schedule: ``train_freq=(1, "episode"), gradient_steps=-1``: after each episode that ends past
``learning_starts``, one gradient step per step of it, the schedule of :mod:`drl.ddpg`. (SB3
counts whole episodes: ``N (E - floor(learning_starts / N))`` gradient steps in ``E`` episodes of
``N`` steps, against the lean agent's ``N E - learning_starts``.) Adam is torch's fused kernel
(``optimizer_kwargs={"fused": True}``, the same update as the default loop).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import update_learning_rate

from skycache.drl.config import DRLConfig
from skycache.drl.env import UavCacheEnv
from skycache.drl.history import TrainingLog


class TwoRateDDPG(DDPG):
    """SB3 DDPG whose critic optimiser uses its own learning rate (module docstring)."""

    def __init__(self, *args: Any, critic_learning_rate: float = 1e-3, **kwargs: Any) -> None:
        self.critic_learning_rate = critic_learning_rate
        self.lr_factor = 1.0
        """Factor on both rates: :meth:`DRLConfig.schedule`, set by :class:`EpisodeCallback` after each episode."""
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers: list[torch.optim.Optimizer] | torch.optim.Optimizer) -> None:
        """Actor optimiser: ``lr_factor`` times the ``learning_rate`` schedule; critic optimiser:
        ``lr_factor`` times ``critic_learning_rate``."""
        actor_lr = self.lr_factor * self.lr_schedule(self._current_progress_remaining)
        critic_lr = self.lr_factor * self.critic_learning_rate
        self.logger.record("train/learning_rate", actor_lr)
        self.logger.record("train/critic_learning_rate", critic_lr)
        update_learning_rate(self.actor.optimizer, actor_lr)
        update_learning_rate(self.critic.optimizer, critic_lr)


class EpisodeCallback(BaseCallback):
    """Adds up each training episode's reward and hands the finished episode to a :class:`TrainingLog`;
    sets the next episode's noise and learning-rate factor (:meth:`DRLConfig.schedule`), runs
    ``evaluate(episodes_done)`` before the first and after every ``config.eval_every``-th episode, and ends training after an
    episode once ``interrupted()`` (Ctrl-C) is true."""

    def __init__(
        self,
        log: TrainingLog,
        config: DRLConfig,
        interrupted: Callable[[], bool] = lambda: False,
        evaluate: Callable[[int], None] | None = None,
    ) -> None:
        super().__init__()
        self.log, self.config, self.interrupted, self.evaluate = log, config, interrupted, evaluate
        self._return = 0.0

    def _on_training_start(self) -> None:
        if self.evaluate is not None:
            self.evaluate(0)  # the untrained actor

    def _on_step(self) -> bool:
        self._return += float(self.locals["rewards"][0])
        if self.locals["dones"][0]:
            self.log.record(self.locals["infos"][0], self._return)
            self._return = 0.0
            done = len(self.log.throughput)
            sigma, self.model.lr_factor = self.config.schedule(min(done, self.config.episodes - 1))
            self.model.action_noise._sigma = np.full_like(self.model.action_noise._sigma, sigma)
            if self.evaluate is not None and done % self.config.eval_every == 0:
                self.evaluate(done)
            return not self.interrupted()
        return True


def build_model(env: UavCacheEnv, config: DRLConfig) -> TwoRateDDPG:
    """The SB3 DDPG agent of ``config`` on ``env`` (seeded; Gaussian exploration noise)."""
    n_act = env.action_space.shape[0]
    noise = NormalActionNoise(mean=np.zeros(n_act), sigma=config.noise_sigma * np.ones(n_act))
    return TwoRateDDPG(
        "MlpPolicy",
        env,
        learning_rate=config.actor_lr,
        critic_learning_rate=config.critic_lr,
        buffer_size=min(config.buffer_size, config.episodes * env.N),
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.polyak,
        gamma=config.gamma,
        action_noise=noise,
        train_freq=(1, "episode"),
        gradient_steps=-1,
        policy_kwargs={"net_arch": list(config.net_arch), "optimizer_kwargs": {"fused": True}},
        seed=config.seed,
        device=config.torch_device,
        verbose=0,
    )


def train(
    env: UavCacheEnv,
    config: DRLConfig,
    log: TrainingLog,
    interrupted: Callable[[], bool] = lambda: False,
    evaluate: Callable[[TwoRateDDPG, int], None] | None = None,
) -> tuple[TwoRateDDPG, int, int]:
    """Build the SB3 agent and train it for ``config.episodes`` episodes (fewer after Ctrl-C, see
    :class:`EpisodeCallback`); ``evaluate(model, episodes_done)`` every ``eval_every`` episodes;
    returns (model, steps, gradient steps)."""
    model = build_model(env, config)
    hook = None if evaluate is None else (lambda done: evaluate(model, done))
    model.learn(
        total_timesteps=config.episodes * env.N, callback=EpisodeCallback(log, config, interrupted, hook)
    )
    return model, int(model.num_timesteps), int(model._n_updates)
