"""``skycache solve --algo drl``: the DDPG baseline's options and the :class:`DRLConfig` they describe.

Neither ``add_options`` nor ``config_from_args`` imports torch or Stable-Baselines3; the solve does,
after :func:`drl.config.require_drl` has checked that the ``drl`` extra is installed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from skycache.drl.config import AGENTS, DRLConfig, DrlConfigError, RewardWeights

MODEL_FILES = {"lean": "drl_model.pt", "sb3": "drl_model.zip"}
"""Name of the saved model inside the output folder, per agent (torch file of drl.ddpg; SB3 zip)."""

_DEFAULTS = DRLConfig()
_WEIGHTS = RewardWeights()


def add_options(group: argparse._ArgumentGroup) -> None:
    """``--episodes`` and the ``--drl-...`` options (defaults: the paper's settings)."""
    group.add_argument("--episodes", type=int, default=_DEFAULTS.episodes,
                       help=f"DRL training episodes, one horizon each (default {_DEFAULTS.episodes})")
    group.add_argument("--drl-actor-lr", type=float, default=_DEFAULTS.actor_lr,
                       help=f"actor learning rate (default {_DEFAULTS.actor_lr:g})")
    group.add_argument("--drl-critic-lr", type=float, default=_DEFAULTS.critic_lr,
                       help=f"critic learning rate (default {_DEFAULTS.critic_lr:g})")
    group.add_argument("--drl-batch", type=int, default=_DEFAULTS.batch_size,
                       help=f"replay minibatch size (default {_DEFAULTS.batch_size})")
    group.add_argument("--drl-gamma", type=float, default=_DEFAULTS.gamma,
                       help=f"discount factor (default {_DEFAULTS.gamma:g})")
    group.add_argument("--drl-net", default=",".join(map(str, _DEFAULTS.net_arch)), metavar="W1,W2,...",
                       help="hidden layer widths of actor and critic (default %(default)s)")
    group.add_argument("--drl-noise", type=float, default=_DEFAULTS.noise_sigma,
                       help=f"std of the Gaussian exploration noise in action units (default {_DEFAULTS.noise_sigma:g})")
    group.add_argument("--drl-learning-starts", type=int, default=_DEFAULTS.learning_starts,
                       help=f"random steps before the first update (default {_DEFAULTS.learning_starts})")
    group.add_argument("--drl-torch-device", default=_DEFAULTS.torch_device, choices=("cpu", "cuda"),
                       help="device of the networks (default cpu; cuda needs --drl-agent sb3; --device selects the "
                            "kernels' device)")
    group.add_argument("--drl-agent", default=_DEFAULTS.agent, choices=AGENTS,
                       help="DDPG implementation: lean (drl.ddpg, CPU) or sb3 (Stable-Baselines3) "
                            "(default %(default)s)")
    group.add_argument("--drl-threads", type=int, default=_DEFAULTS.torch_threads,
                       help=f"CPU threads for torch (default {_DEFAULTS.torch_threads})")
    for name in ("w_29d", "w_29b", "w_29c"):
        group.add_argument(f"--drl-{name.replace('_', '-')}", dest=f"drl_{name}", type=float,
                           default=getattr(_WEIGHTS, name), help=f"reward penalty weight {name} (default "
                           f"{getattr(_WEIGHTS, name):g}; docs/drl.md)")


def config_from_args(args: argparse.Namespace) -> DRLConfig:
    """The :class:`DRLConfig` the options describe; the model is saved as ``<args.out>/drl_model.pt``
    (``.zip`` for agent sb3; not saved when ``args.out`` is None)."""
    try:
        net = tuple(int(w) for w in args.drl_net.split(","))
    except ValueError:
        raise DrlConfigError(f"--drl-net must be comma-separated integers such as 400,300, got {args.drl_net!r}") \
            from None
    reward = RewardWeights(w_29d=args.drl_w_29d, w_29b=args.drl_w_29b, w_29c=args.drl_w_29c)
    return DRLConfig(episodes=args.episodes, actor_lr=args.drl_actor_lr, critic_lr=args.drl_critic_lr,
                     batch_size=args.drl_batch, gamma=args.drl_gamma, net_arch=net, noise_sigma=args.drl_noise,
                     learning_starts=args.drl_learning_starts, seed=args.seed, torch_threads=args.drl_threads,
                     torch_device=args.drl_torch_device, agent=args.drl_agent, reward=reward,
                     model_path=str(Path(args.out) / MODEL_FILES[args.drl_agent]) if args.out is not None else None)
