"""The paper's DRL baseline: Stable-Baselines3 DDPG trained on :class:`drl.env.UavCacheEnv`.

Two learning rates. SB3's DDPG has one ``learning_rate`` and, in every ``train()`` call, sets it on
both the actor and the critic optimiser (``TD3.train`` -> ``_update_learning_rate``). The paper uses
1e-4 for the actor and 1e-3 for the critic, so :class:`TwoRateDDPG` (a subclass, nothing of DDPG
rewritten) overrides only ``_update_learning_rate``: the actor optimiser gets ``learning_rate``
(1e-4) and the critic optimiser ``critic_learning_rate`` (1e-3), before every gradient step.

Timing: ``train`` is ``model.learn`` for all episodes (environment steps, re-evaluation of each
finished episode, gradient steps); ``inference`` is one greedy (noise-free) episode with the
trained actor, including its final re-evaluation by the kernels.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import update_learning_rate

from skycache.drl.config import DRLConfig, DrlUnavailableError
from skycache.drl.env import UavCacheEnv
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme


class TwoRateDDPG(DDPG):
    """SB3 DDPG whose critic optimiser uses its own learning rate (module docstring)."""

    def __init__(self, *args: Any, critic_learning_rate: float = 1e-3, **kwargs: Any) -> None:
        self.critic_learning_rate = critic_learning_rate
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers: list[torch.optim.Optimizer] | torch.optim.Optimizer) -> None:
        """Actor optimiser: the ``learning_rate`` schedule; critic optimiser: ``critic_learning_rate``."""
        actor_lr = self.lr_schedule(self._current_progress_remaining)
        self.logger.record("train/learning_rate", actor_lr)
        self.logger.record("train/critic_learning_rate", self.critic_learning_rate)
        update_learning_rate(self.actor.optimizer, actor_lr)
        update_learning_rate(self.critic.optimizer, self.critic_learning_rate)


class EpisodeCallback(BaseCallback):
    """Records every finished training episode and reports it as ``progress(done, total, best_bits)``.

    ``best_bits`` is the best kernels-evaluated total throughput of a *feasible* training episode
    so far (0 while none was feasible).
    """

    def __init__(self, episodes: int, progress: ProgressCallback | None) -> None:
        super().__init__()
        self.episodes, self.progress = episodes, progress
        self.throughput: list[float] = []
        self.feasible: list[bool] = []
        self.returns: list[float] = []
        self.best_history: list[float] = []
        self._return = 0.0

    def _on_step(self) -> bool:
        self._return += float(self.locals["rewards"][0])
        if self.locals["dones"][0]:
            info = self.locals["infos"][0]
            self.throughput.append(info["throughput"])
            self.feasible.append(info["feasible"])
            self.returns.append(self._return)
            self._return = 0.0
            best = max([t for t, f in zip(self.throughput, self.feasible) if f], default=0.0)
            self.best_history.append(best)
            if self.progress is not None:
                self.progress(len(self.throughput), self.episodes, best)
        return True


def build_model(env: UavCacheEnv, config: DRLConfig) -> TwoRateDDPG:
    """The DDPG agent of ``config`` on ``env`` (seeded; Gaussian exploration noise)."""
    n_act = env.action_space.shape[0]
    noise = NormalActionNoise(mean=np.zeros(n_act), sigma=config.noise_sigma * np.ones(n_act))
    return TwoRateDDPG(
        "MlpPolicy", env, learning_rate=config.actor_lr, critic_learning_rate=config.critic_lr,
        buffer_size=min(config.buffer_size, config.episodes * env.N), learning_starts=config.learning_starts,
        batch_size=config.batch_size, tau=config.polyak, gamma=config.gamma, action_noise=noise,
        policy_kwargs={"net_arch": list(config.net_arch)}, seed=config.seed, device=config.torch_device, verbose=0,
    )


def greedy_episode(model: DDPG, env: UavCacheEnv) -> tuple[dict[str, Any], float]:
    """Run one noise-free episode with the trained actor; returns (final info, episode return)."""
    obs, _ = env.reset()
    total, done, info = 0.0, False, {}
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, _, info = env.step(action)
        total += reward
    return info, total


def run_drl(scenario: Scenario, config: DRLConfig | None = None, backend: str = "numpy", device: str = "cpu",
            scheme: str = "com", H: float = DEFAULT_ALTITUDE, progress: ProgressCallback | None = None) -> SolveResult:
    """Train DDPG on ``scenario`` under ``scheme`` and return its greedy episode as a :class:`SolveResult`.

    Parameters
    ----------
    scenario : Scenario
    config : DRLConfig            settings (None: the paper's defaults, 2000 episodes)
    backend, device : str         kernels backend that re-evaluates each finished episode
    scheme, H                     scheme of MODEL.md section 8 and its altitude [m] (``2d-2uav``)
    progress : callable           ``progress(done, total, best_bits)`` after every training episode

    Returns
    -------
    SolveResult with the greedy episode's Solution, ``history`` = best feasible training-episode
    throughput [bit] after each episode, ``timings`` {"train", "inference", "total"} [s] and ``info``
    (episodes, steps, model_path, greedy return/feasibility, training statistics, settings).
    """
    return train_drl(make_scheme(scenario, scheme, H), config, backend, device, progress)


def train_drl(sch: Scheme, config: DRLConfig | None = None, backend: str = "numpy", device: str = "cpu",
              progress: ProgressCallback | None = None) -> SolveResult:
    """:func:`run_drl` for a scheme already applied (what ``skycache solve`` passes)."""
    t0 = time.perf_counter()
    config = config or DRLConfig()
    if config.torch_device == "cuda" and not torch.cuda.is_available():
        raise DrlUnavailableError(f"DRL torch_device 'cuda': torch {torch.__version__} sees no CUDA device; use 'cpu'")
    torch.set_num_threads(config.torch_threads)
    env = UavCacheEnv(sch, config.reward, backend, device)
    model = build_model(env, config)
    callback = EpisodeCallback(config.episodes, progress)
    t_train = time.perf_counter()
    model.learn(total_timesteps=config.episodes * env.N, callback=callback)
    train_s = time.perf_counter() - t_train
    eval_env = UavCacheEnv(sch, config.reward, backend, device)
    t_inf = time.perf_counter()
    info, greedy_return = greedy_episode(model, eval_env)
    inference_s = time.perf_counter() - t_inf
    if config.model_path is not None:
        model.save(config.model_path)
    ev = info["evaluation"]
    n_feasible = int(np.sum(callback.feasible))
    return SolveResult(
        algorithm="drl", scheme=sch.name, scenario=sch.scenario, solution=info["solution"],
        evaluation=evaluate_solution(sch.scenario, info["solution"]),
        history=np.asarray(callback.best_history, dtype=float), iterations=len(callback.throughput),
        evaluations=len(callback.throughput) + 1,
        timings={"train": train_s, "inference": inference_s, "total": time.perf_counter() - t0},
        status="episodes", backend=backend, device=device, seed=config.seed,
        info={"episodes": len(callback.throughput), "steps": int(model.num_timesteps),
              "model_path": config.model_path, "greedy_return": greedy_return,
              "greedy_feasible": bool(np.all(ev.feasible)),
              "greedy_throughput_mbit": float(np.sum(ev.throughput) / 1e6),
              "feasible_training_episodes": n_feasible,
              "best_feasible_training_mbit": float(max(callback.best_history, default=0.0) / 1e6),
              "last_training_return": callback.returns[-1] if callback.returns else None,
              "config": config.to_dict(), "torch": torch.__version__},
    )
