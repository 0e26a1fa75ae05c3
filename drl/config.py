"""Settings of the DDPG baseline and the check that its optional dependencies are installed.

This module imports neither torch nor Stable-Baselines3, so the CLI can list the DRL options
(and say how to install the extra) on a machine without them.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from skycache.errors import BackendUnavailableError, ConfigError

INSTALL_HINT = "pip install 'skycache[drl]'"
TORCH_DEVICES = ("cpu", "cuda")
BASE_PATHS = ("initial", "straight")
"""What the moves of the environment are relative to (drl.env): the authors' initial trajectory or the straight line."""
AGENTS = ("lean", "sb3")
"""DDPG implementations: the lean one of drl.ddpg (CPU) and Stable-Baselines3's."""
DEFAULT_ACTION_L2 = 100.0
"""The lean agent's default weight of ``mean(mu(s)^2)`` in the actor loss (docs/drl.md: with it the greedy
evaluations of a 120-episode run at T = 20 s stayed feasible, without it they collapsed)."""
MAX_SEED = 2**32 - 1
"""Largest seed numpy's and torch's generators both accept."""
REQUIRED_MODULES = {"torch": "torch", "stable_baselines3": "stable-baselines3", "gymnasium": "gymnasium"}
"""Import name -> PyPI name of what the ``drl`` extra installs."""


class DrlUnavailableError(BackendUnavailableError):
    """The DRL baseline needs the optional ``drl`` extra (torch, stable-baselines3, gymnasium)."""


class DrlConfigError(ConfigError):
    """A DRL setting (episodes, learning rate, network size, reward weight, ...) has a wrong type or value."""


def require_drl() -> None:
    """Raise :class:`DrlUnavailableError` (one line, with the install command) unless the extra is installed."""
    missing = [pypi for module, pypi in REQUIRED_MODULES.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise DrlUnavailableError(f"--algo drl needs {', '.join(missing)}: {INSTALL_HINT}")


@dataclass(frozen=True)
class RewardWeights:
    """Penalty weights of the shaped reward (docstring of :mod:`drl.env`).

    w_29d : Mbit per ``E_unit`` by which a slot deepens the cumulative energy deficit (29d)
    w_29b : Mbit per Mbit by which the delivered data exceeds uplink plus cache, at the end (29b)
    w_29c : Mbit per Mbit of demand ``S`` not delivered, at the end (29c)

    A weight above 1 makes a violation cost more than the throughput it buys. Each must be a
    finite number >= 0 (:class:`DrlConfigError` otherwise).
    """

    w_29d: float = 10.0
    w_29b: float = 2.0
    w_29c: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(
                self,
                f.name,
                _real(
                    f"reward weight {f.name}",
                    getattr(self, f.name),
                    "a finite number >= 0",
                    lambda x: x >= 0.0,
                ),
            )


@dataclass(frozen=True)
class DRLConfig:
    """DDPG settings. Defaults are the paper's where it gives them (episodes, learning rates, batch).

    A wrong type or value raises a one-line :class:`DrlConfigError` (a
    :class:`~skycache.errors.ConfigError`) naming the setting and its allowed range. Numbers may be
    Python or numpy scalars (stored as ``int``/``float``); bools, strings, None (where not listed),
    NaN and inf are rejected.

    episodes : int >= 1       training episodes (one episode = one horizon of N slots); paper 2000
    actor_lr, critic_lr       in (0, 1]: Adam learning rates of actor and critic; paper 1e-4 / 1e-3
    batch_size : int >= 1     replay minibatch; paper 64
    gamma : float in (0, 1]   discount factor (SB3 default 0.99)
    polyak : float in (0, 1]  soft target update coefficient (SB3's ``tau``, renamed: tau is the DTS ratio)
    net_arch : tuple[int]     hidden layers of actor and critic, widths >= 1 (the paper gives none; 128, 128 trains
                              2.5x faster than SB3's DDPG default 400, 300 and learned as well, docs/drl.md)
    noise_sigma : float >= 0  std of the Gaussian exploration noise, in action units ([-1, 1]), at the first episode
    noise_final : float >= 0  exploration noise of the last episode as a fraction of noise_sigma; linear in
                              between (0.2 with noise_sigma 0.1: 0.1 -> 0.02, exploitation late in training)
    lr_final : float in (0, 1]  learning rates of the last episode as a fraction of actor_lr and critic_lr;
                              linear in between (1: the paper's constant rates)
    action_l2 : float | None >= 0  weight of ``mean(mu(s)^2)`` in the actor loss (the lean agent's; 0 is SB3's
                              DDPG loss); None: 100 for agent lean (keeps the actor off tanh saturation,
                              docs/drl.md), 0 for sb3 (which takes no other value)
    repair_training : bool    end every training episode with the exact tau LP too (drl.safety.repair_tau):
                              its last reward is the repaired episode's (docs/drl.md); costs one LP per UAV
                              and episode
    eval_every : int >= 1     a noise-free greedy episode (tau repaired by the exact LP) every this many
                              episodes; the best feasible one is kept with its policy (docs/drl.md)
    rollback : float in [0, 1]  after a greedy evaluation that is infeasible or below ``rollback`` times the
                              best evaluated policy's throughput, the actor and its target are set back to
                              that policy (docs/drl.md, "Steady learning"); 0: never
    learning_starts : int >= 0  environment steps collected before the first gradient step
    buffer_size : int >= 1    replay capacity [transitions]
    seed : int in [0, 2^32-1] seeds torch, numpy, the action space and the noise
    torch_threads : int >= 1  CPU threads torch may use (1 keeps runs reproducible and polite)
    torch_device : str        where the networks live ("cpu" or "cuda"; cuda needs agent "sb3");
                              kernels have their own device
    agent : str               DDPG implementation: "lean" (drl.ddpg, default) or "sb3" (Stable-Baselines3)
    base_path : str           what an action's move is relative to: "initial" (the authors' initial
                              trajectory, docs/model.md section 8) or "straight" (the straight line
                              to qF)
    model_path : str | None   where to save the trained model (.zip); None: not saved
    reward : RewardWeights    penalty weights of the shaped reward (a mapping of them is converted)
    """

    episodes: int = 2000
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    batch_size: int = 64
    gamma: float = 0.99
    polyak: float = 0.005
    net_arch: tuple[int, ...] = (128, 128)
    noise_sigma: float = 0.1
    noise_final: float = 0.2
    lr_final: float = 1.0
    eval_every: int = 25
    rollback: float = 0.0
    repair_training: bool = True
    action_l2: float | None = None
    learning_starts: int = 100
    buffer_size: int = 1_000_000
    seed: int = 0
    torch_threads: int = 1
    torch_device: str = "cpu"
    agent: str = "lean"
    base_path: str = "initial"
    model_path: str | None = None
    reward: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        unit = "a number in (0, 1]"
        values = {
            "episodes": _integer("episodes", self.episodes, 1),
            "actor_lr": _real("DRL setting actor_lr", self.actor_lr, unit, _unit_interval),
            "critic_lr": _real("DRL setting critic_lr", self.critic_lr, unit, _unit_interval),
            "batch_size": _integer("batch_size", self.batch_size, 1),
            "gamma": _real("DRL setting gamma", self.gamma, unit, _unit_interval),
            "polyak": _real("DRL setting polyak", self.polyak, unit, _unit_interval),
            "net_arch": _widths(self.net_arch),
            "noise_sigma": _real(
                "DRL setting noise_sigma", self.noise_sigma, "a finite number >= 0", lambda x: x >= 0.0
            ),
            "noise_final": _real(
                "DRL setting noise_final", self.noise_final, "a finite number >= 0", lambda x: x >= 0.0
            ),
            "lr_final": _real("DRL setting lr_final", self.lr_final, unit, _unit_interval),
            "eval_every": _integer("eval_every", self.eval_every, 1),
            "rollback": _real(
                "DRL setting rollback", self.rollback, "a number in [0, 1]", lambda x: 0.0 <= x <= 1.0
            ),
            "repair_training": _flag("repair_training", self.repair_training),
            "action_l2": None
            if self.action_l2 is None
            else _real(
                "DRL setting action_l2", self.action_l2, "a finite number >= 0 or None", lambda x: x >= 0.0
            ),
            "learning_starts": _integer("learning_starts", self.learning_starts, 0),
            "buffer_size": _integer("buffer_size", self.buffer_size, 1),
            "seed": _integer("seed", self.seed, 0, MAX_SEED),
            "torch_threads": _integer("torch_threads", self.torch_threads, 1),
            "torch_device": _torch_device(self.torch_device),
            "agent": _agent(self.agent, self.torch_device, self.action_l2),
            "base_path": base_path(self.base_path),
            "model_path": _model_path(self.model_path),
            "reward": _reward(self.reward),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)  # frozen: store the coerced value

    @property
    def actor_penalty(self) -> float:
        """The ``action_l2`` in effect: the setting, or the agent's default where it is None."""
        if self.action_l2 is not None:
            return self.action_l2
        return DEFAULT_ACTION_L2 if self.agent == "lean" else 0.0

    def schedule(self, episode: int) -> tuple[float, float]:
        """``(noise std, learning-rate factor)`` of training episode ``episode`` (0-based).

        Both move linearly from the first episode's ``noise_sigma`` and 1 to the last episode's
        ``noise_sigma * noise_final`` and ``lr_final``; a one-episode training uses the first values.
        """
        x = episode / (self.episodes - 1) if self.episodes > 1 else 0.0
        return (
            self.noise_sigma * (1.0 + (self.noise_final - 1.0) * x),
            1.0 + (self.lr_final - 1.0) * x,
        )

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


def _bad(name: str, rule: str, value: Any) -> DrlConfigError:
    return DrlConfigError(f"{name} must be {rule}, got {value!r}")


def _flag(name: str, value: Any) -> bool:
    """DRL setting ``name`` as a ``bool`` (Python or numpy bool only)."""
    if not isinstance(value, (bool, np.bool_)):
        raise _bad(f"DRL setting {name}", "true or false", value)
    return bool(value)


def _unit_interval(x: float) -> bool:
    return 0.0 < x <= 1.0


def _integer(name: str, value: Any, low: int, high: int | None = None) -> int:
    """DRL setting ``name`` as an ``int`` in [low, high] (Python or numpy integer, not bool)."""
    rule = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _bad(f"DRL setting {name}", rule, value)
    if value < low or (high is not None and value > high):
        raise _bad(f"DRL setting {name}", rule, value)
    return int(value)


def _real(label: str, value: Any, rule: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a finite ``float`` for which ``ok`` holds (Python or numpy real, not bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _bad(label, rule, value)
    if not math.isfinite(value) or not ok(float(value)):
        raise _bad(label, rule, value)
    return float(value)


def _widths(value: Any) -> tuple[int, ...]:
    rule = "a non-empty sequence of hidden-layer widths, integers >= 1"
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (tuple, list)) or not value:
        raise _bad("DRL setting net_arch", rule, value)
    if any(isinstance(w, bool) or not isinstance(w, (int, np.integer)) or w < 1 for w in value):
        raise _bad("DRL setting net_arch", rule, value)
    return tuple(int(w) for w in value)


def _torch_device(value: Any) -> str:
    if not isinstance(value, str) or value not in TORCH_DEVICES:
        raise _bad("DRL setting torch_device", f"one of {', '.join(TORCH_DEVICES)}", value)
    return value


def base_path(value: Any) -> str:
    """``value`` if it names a base path of the environment's moves (:data:`BASE_PATHS`), else DrlConfigError."""
    if not isinstance(value, str) or value not in BASE_PATHS:
        raise _bad("DRL setting base_path", f"one of {', '.join(BASE_PATHS)}", value)
    return value


def _agent(value: Any, torch_device: Any, action_l2: Any = 0.0) -> str:
    if not isinstance(value, str) or value not in AGENTS:
        raise _bad("DRL setting agent", f"one of {', '.join(AGENTS)}", value)
    if value == "sb3" and action_l2 is not None and action_l2 != 0.0:
        raise DrlConfigError(
            "DRL setting action_l2 is an option of agent 'lean'; agent 'sb3' needs action_l2 0"
        )
    if value == "lean" and torch_device == "cuda":
        raise DrlConfigError(
            "DRL setting agent 'lean' runs on the CPU; torch_device 'cuda' needs agent 'sb3'"
        )
    return value


def _model_path(value: Any) -> str | None:
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)) or not os.fspath(value):
        raise _bad("DRL setting model_path", "a file path (str or Path) or None", value)
    return os.fspath(value)


def _reward(value: Any) -> RewardWeights:
    """``value`` as :class:`RewardWeights`; a mapping (from a JSON/TOML experiment file) is converted."""
    if isinstance(value, RewardWeights):
        return value
    names = [f.name for f in fields(RewardWeights)]
    if not isinstance(value, Mapping):
        raise _bad("DRL setting reward", f"RewardWeights or a mapping of {', '.join(names)}", value)
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise DrlConfigError(f"DRL setting reward has no weight {unknown[0]!r}; weights: {', '.join(names)}")
    return RewardWeights(**value)
