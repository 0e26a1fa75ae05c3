"""The paper's deep-reinforcement-learning baseline: a Gymnasium environment of P1 and a DDPG agent.

A solver package beside ``ga/`` and ``bcd/`` (docs/drl.md says why). It needs the optional
``drl`` extra (torch, stable-baselines3, gymnasium): ``pip install 'skycache[drl]'``. The agent is
the lean DDPG of :mod:`drl.ddpg` (default) or Stable-Baselines3's (``DRLConfig(agent="sb3")``).
``import skycache.drl`` and :mod:`drl.config` work without it; ``drl.solve``, ``drl.run_drl`` and
``drl.UavCacheEnv`` are imported on first use and raise :class:`drl.config.DrlUnavailableError` when
the extra is missing.

>>> from skycache.drl import DRLConfig, run_drl, solve                            # doctest: +SKIP
>>> result = solve(make_scheme(Scenario.preset("reference"), "com"), DRLConfig(episodes=2000))  # doctest: +SKIP
>>> result = run_drl(Scenario.preset("reference"), DRLConfig(episodes=200), scheme="3d-op")     # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import Any

from skycache.drl.config import DRLConfig, DrlConfigError, DrlUnavailableError, RewardWeights, require_drl

_LAZY = {"run_drl": "skycache.drl.agent", "solve": "skycache.drl.agent", "UavCacheEnv": "skycache.drl.env"}

__all__ = [
    "DRLConfig",
    "DrlConfigError",
    "DrlUnavailableError",
    "RewardWeights",
    "UavCacheEnv",
    "require_drl",
    "run_drl",
    "solve",
]


def __getattr__(name: str) -> Any:
    """Import the torch/SB3-dependent parts on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'skycache.drl' has no attribute {name!r}")
    require_drl()
    return getattr(importlib.import_module(_LAZY[name]), name)
