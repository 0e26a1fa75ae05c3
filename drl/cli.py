"""``skycache solve --algo drl``: the DDPG baseline's options and entry point.

``add_options`` imports neither torch nor Stable-Baselines3; only ``solve`` does, after
:func:`drl.config.require_drl` has checked that the ``drl`` extra is installed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from skycache.drl.config import DRLConfig, DrlConfigError, RewardWeights, require_drl
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import Scheme

MODEL_FILE = "drl_model.zip"
"""Name of the saved SB3 model inside the output folder."""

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
                       help="device of the networks (default cpu; --device selects the kernels' device)")
    group.add_argument("--drl-threads", type=int, default=_DEFAULTS.torch_threads,
                       help=f"CPU threads for torch (default {_DEFAULTS.torch_threads})")
    for name in ("w_29d", "w_29b", "w_29c"):
        group.add_argument(f"--drl-{name.replace('_', '-')}", dest=f"drl_{name}", type=float,
                           default=getattr(_WEIGHTS, name), help=f"reward penalty weight {name} (default "
                           f"{getattr(_WEIGHTS, name):g}; docs/drl.md)")


def config_from_args(args: argparse.Namespace, model_path: Path | None) -> DRLConfig:
    """The :class:`DRLConfig` the options describe."""
    try:
        net = tuple(int(w) for w in args.drl_net.split(","))
    except ValueError:
        raise DrlConfigError(f"--drl-net must be comma-separated integers such as 400,300, got {args.drl_net!r}") \
            from None
    reward = RewardWeights(w_29d=args.drl_w_29d, w_29b=args.drl_w_29b, w_29c=args.drl_w_29c)
    return DRLConfig(episodes=args.episodes, actor_lr=args.drl_actor_lr, critic_lr=args.drl_critic_lr,
                     batch_size=args.drl_batch, gamma=args.drl_gamma, net_arch=net, noise_sigma=args.drl_noise,
                     learning_starts=args.drl_learning_starts, seed=args.seed, torch_threads=args.drl_threads,
                     torch_device=args.drl_torch_device, reward=reward,
                     model_path=str(model_path) if model_path is not None else None)


def solve(args: argparse.Namespace, scheme: Scheme, backend: str, device: str,
          progress: ProgressCallback) -> SolveResult:
    """Train on ``scheme`` and return the greedy episode; the model is saved as ``<out>/drl_model.zip``.

    When ``--out`` is not given, the default folder is chosen here (and written back to ``args.out``)
    so that the model lands next to the solution files ``skycache solve`` writes.
    """
    require_drl()
    if args.out is None:
        args.out = f"runs/drl-{args.scheme}-{time.strftime('%Y%m%d-%H%M%S')}"
    out = Path(args.out)
    config = config_from_args(args, out / MODEL_FILE)
    out.mkdir(parents=True, exist_ok=True)
    from skycache.drl.agent import train_drl

    return train_drl(scheme, config, backend, device, progress)
