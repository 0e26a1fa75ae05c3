"""The paper's DRL baseline: DDPG trained on :class:`drl.env.UavCacheEnv`, returned as a :class:`SolveResult`.

Two implementations of the same algorithm and settings (``DRLConfig.agent``): ``"lean"`` (default,
:mod:`drl.ddpg`: hand-written gradients, about twice the steps per second of SB3 on one core with
the same schedule, docs/drl.md) and ``"sb3"`` (:mod:`drl.sb3_agent`: Stable-Baselines3's DDPG). Both train after every episode, one gradient step
per environment step on average, and both are asked for their greedy action through ``predict``.

Feasibility (issue 27): the environment's safety layer (:mod:`drl.safety`) keeps (29b) and (29d) for
every action where its backup is feasible; every greedy evaluation (before training and every
``eval_every`` episodes) and, with ``repair_training``, every training episode ends with the exact tau
LP; the solver keeps the best feasible episode it sees and never reports less (:func:`choose`).

Timing: ``train`` is the training loop for all episodes (environment steps, re-evaluation of each
finished episode, the greedy evaluations, gradient steps); ``inference`` is one greedy (noise-free)
episode with the trained actor, including its tau repair and its re-evaluation by the kernels.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from skycache.drl import ddpg
from skycache.drl.config import DRLConfig, DrlUnavailableError
from skycache.drl.env import UavCacheEnv
from skycache.drl.history import Candidate, TrainingLog
from skycache.drl.safety import repair_tau
from skycache.errors import SolveInterrupted
from skycache.interrupt import INTERRUPTED, deferred_interrupt
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, Scheme, make_scheme


class Policy(Protocol):
    """What :func:`solve` needs of a trained agent: SB3's ``predict`` face and ``save``."""

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, Any]: ...

    def save(self, path: str) -> None: ...


def greedy_episode(model: Policy, env: UavCacheEnv) -> tuple[dict[str, Any], float]:
    """Run one noise-free episode with the trained actor; returns (final info, episode return)."""
    obs, _ = env.reset()
    total, done, info = 0.0, False, {}
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, _, info = env.step(action)
        total += reward
    return info, total


def snapshot(model: Any) -> Any:
    """A copy of the actor's weights of the lean or the SB3 agent (what :func:`restore` puts back)."""
    if isinstance(model, ddpg.LeanDDPG):
        return model.actor.theta.clone()
    return copy.deepcopy(model.actor.state_dict())


def restore(model: Any, weights: Any, target: bool = False) -> None:
    """Put the actor weights of :func:`snapshot` back into ``model`` (its greedy episode is then that policy's);
    with ``target``, into the actor's target network too (a rollback of training, :func:`evaluation_hook`)."""
    lean = isinstance(model, ddpg.LeanDDPG)
    for net in (model.actor, model.actor_target) if target else (model.actor,):
        if lean:
            net.theta.copy_(weights)
        else:
            net.load_state_dict(weights)


def evaluation_hook(
    eval_env: UavCacheEnv, log: TrainingLog, rollback: float = 0.0
) -> Callable[[Any, int], None]:
    """``hook(model, episodes_done)``: one greedy episode on ``eval_env`` (tau repaired), offered to ``log``.

    The greedy episode and its reference evaluation run with denormals kept (training flushes them,
    :func:`drl.ddpg.flush_denormals`); a new best keeps a snapshot of the actor. With ``rollback > 0``
    (``DRLConfig.rollback``), an evaluation that is infeasible or below ``rollback`` times the best
    evaluated policy's throughput sets the actor and its target back to that policy (the critic, the
    optimisers and the replay buffer keep what they learned); ``log.rollbacks`` counts them.
    """

    def hook(model: Any, done: int) -> None:
        flushed = torch.set_flush_denormal(False)
        try:
            info, _ = greedy_episode(model, eval_env)
        finally:
            torch.set_flush_denormal(flushed)
        better = info["feasible"] and info["throughput"] > log.policy_bits
        log.record_evaluation(done, info, snapshot(model) if better else None)
        kept = log.best_policy
        worse = not info["feasible"] or info["throughput"] < rollback * log.policy_bits
        if rollback > 0.0 and kept is not None and worse:
            restore(model, kept.policy, target=True)
            log.rollbacks.append(done)

    return hook


def train(
    env: UavCacheEnv,
    config: DRLConfig,
    log: TrainingLog,
    interrupted: Callable[[], bool] = lambda: False,
    eval_env: UavCacheEnv | None = None,
) -> tuple[Policy, int, int]:
    """Train the agent ``config.agent`` names for ``config.episodes`` episodes, or until ``interrupted()``
    (Ctrl-C) is true after an episode; with ``eval_env``, a greedy evaluation every ``config.eval_every``
    episodes (:func:`evaluation_hook`).

    Returns (trained agent, environment steps, gradient steps).

    Training runs in :func:`drl.ddpg.flush_denormals` mode; the greedy episodes and their reference
    evaluations do not.
    """
    hook = None if eval_env is None else evaluation_hook(eval_env, log, config.rollback)
    with ddpg.flush_denormals():
        if config.agent == "sb3":
            from skycache.drl import sb3_agent

            return sb3_agent.train(env, config, log, interrupted, hook)
        capacity = min(config.buffer_size, config.episodes * env.N)
        agent = ddpg.LeanDDPG(env.observation_space.shape[0], env.action_space.shape[0], config, capacity)
        evaluate = None if hook is None else (lambda done: hook(agent, done))
        steps = ddpg.learn(env, agent, config.episodes, log.record, interrupted, evaluate)
        return agent, steps, agent.updates


def choose(sc: Scenario, policy: Candidate, best: Candidate | None) -> Candidate:
    """What :func:`solve` reports: the kept policy's greedy episode, or the best feasible episode seen if better.

    A training episode (flown with noise, its tau not yet repaired) gets the exact tau LP first
    (:func:`drl.safety.repair_tau`, never worse than its own feasible tau); every candidate is
    judged by the float64 reference, so the result is never below the best feasible episode seen.
    """
    if best is None or best is policy or best.policy is not None or best.source == policy.source:
        return policy
    fixed, ev, _ = repair_tau(sc, best.solution)
    if not bool(np.all(ev.feasible)):
        return policy
    candidate = Candidate(float(np.sum(ev.throughput)), fixed, best.source)
    feasible = bool(np.all(evaluate_solution(sc, policy.solution).feasible))
    return candidate if not feasible or candidate.throughput > policy.throughput else policy


def run_drl(
    scenario: Scenario,
    config: DRLConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    scheme: str = "com",
    H: float = DEFAULT_ALTITUDE,
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """:func:`solve` on ``make_scheme(scenario, scheme, H)``: ``scenario`` is the one before the scheme.

    ``scheme`` is "com", "3d-op" or "2d-2uav" (MODEL.md section 8); ``H`` the altitude [m] of 2d-2uav.
    """
    return solve(make_scheme(scenario, scheme, H), config, backend, device, progress)


def solve(
    scheme: Scheme,
    config: DRLConfig | None = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
) -> SolveResult:
    """Train DDPG on the applied ``scheme`` and return its greedy episode as a :class:`SolveResult`.

    Parameters
    ----------
    scheme : Scheme               ``make_scheme(scenario, name, H)``: the scenario to solve and what it fixes
    config : DRLConfig            settings (None: the paper's defaults, 2000 episodes); with
                                  ``model_path`` set, the trained model is saved there
    backend, device : str         kernels backend that re-evaluates each finished episode
    progress : callable           ``progress(done, total, best_bits)`` after every training episode

    Returns
    -------
    SolveResult with the reported episode's Solution (:func:`choose`: the kept policy's greedy episode,
    tau repaired by the exact LP, or a better feasible training episode), status "episodes" if the
    float64 reference finds it feasible, else "infeasible"; ``history`` = best feasible throughput
    [bit] seen (training episodes and greedy evaluations) after each episode, ``timings`` {"train", "inference", "total"} [s] and ``info``
    (episodes, steps, gradient_steps, ``steps_per_s`` = steps / train time, ``train_cpu_s`` = CPU time of the training
    process, model_path, greedy return/feasibility, training statistics, settings).

    Raises
    ------
    DrlUnavailableError
        ``config.torch_device`` is "cuda" but torch sees no CUDA device.
    SolveInterrupted
        Ctrl-C: training ended after the episode in flight; carries the result of the current
        actor's greedy episode (status "interrupted"); the model is saved as after a full run.
    """
    t0 = time.perf_counter()
    config = config or DRLConfig()
    if config.torch_device == "cuda" and not torch.cuda.is_available():
        raise DrlUnavailableError(
            f"DRL torch_device 'cuda': torch {torch.__version__} sees no CUDA device; use 'cpu'"
        )
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        env = UavCacheEnv(
            scheme, config.reward, backend, device, repair=config.repair_training, base_path=config.base_path
        )
        eval_env = UavCacheEnv(
            scheme, config.reward, backend, device, repair=True, base_path=config.base_path
        )
        log = TrainingLog(config.episodes, progress)
        t_train, cpu_train = time.perf_counter(), time.process_time()
        with deferred_interrupt() as interrupted:
            model, steps, gradient_steps = train(env, config, log, interrupted, eval_env)
        train_s, train_cpu_s = time.perf_counter() - t_train, time.process_time() - cpu_train
        t_inf = time.perf_counter()
        info, greedy_return = greedy_episode(model, eval_env)
        inference_s = time.perf_counter() - t_inf
    finally:
        torch.set_num_threads(threads)
    kept = log.best_policy
    if kept is not None and (not info["feasible"] or kept.throughput > info["throughput"]):
        restore(model, kept.policy)  # the saved model is the best evaluated policy
        policy = kept
    else:
        policy = Candidate(info["throughput"], info["solution"], "final policy")
    log.offer(info, "final policy")
    chosen = choose(scheme.scenario, policy, log.best)
    if config.model_path is not None:
        Path(config.model_path).parent.mkdir(parents=True, exist_ok=True)
        model.save(config.model_path)
    ev = evaluate_solution(scheme.scenario, chosen.solution)
    feasible = bool(np.all(ev.feasible))
    cut = len(log.throughput) < config.episodes
    result = SolveResult(
        algorithm="drl",
        scheme=scheme.name,
        scenario=scheme.scenario,
        solution=chosen.solution,
        evaluation=ev,
        history=np.asarray(log.best_history, dtype=float),
        iterations=len(log.throughput),
        evaluations=len(log.throughput) + len(log.evaluations) + 1,
        timings={"train": train_s, "inference": inference_s, "total": time.perf_counter() - t0},
        status=INTERRUPTED if cut else ("episodes" if feasible else "infeasible"),
        backend=backend,
        device=device,
        seed=config.seed,
        info={
            "episodes": len(log.throughput),
            "steps": steps,
            "gradient_steps": gradient_steps,
            "steps_per_s": steps / train_s,
            "train_cpu_s": train_cpu_s,
            "agent": config.agent,
            "model_path": config.model_path,
            "source": chosen.source,
            "policy_source": policy.source,
            "policy_throughput_mbit": float(policy.throughput / 1e6),
            "greedy_return": greedy_return,
            "greedy_feasible": bool(info["feasible"]),
            "greedy_throughput_mbit": float(info["throughput"] / 1e6),
            "greedy_raw_feasible": bool(info["raw_feasible"]),
            "evaluations": [
                {"episodes": k, "throughput_mbit": f / 1e6, "feasible": ok} for k, f, ok in log.evaluations
            ],
            "rollbacks": list(log.rollbacks),
            "feasible_training_episodes": int(np.sum(log.feasible)),
            "best_feasible_mbit": float(log.best_bits / 1e6),
            "last_training_return": log.returns[-1] if log.returns else None,
            "config": config.to_dict(),
            "torch": torch.__version__,
        },
    )
    if cut:
        raise SolveInterrupted(f"DRL interrupted after {len(log.throughput)} episodes", [result])
    return result
