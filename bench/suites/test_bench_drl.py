"""DRL benchmarks (group ``drl``): environment steps per second of a whole DDPG training on one core.

``pytest bench/suites/test_bench_drl.py --benchmark-only [-k ...]``. Each case runs ``skycache.drl.solve``
on the reference preset (scheme com, seed 0) with the defaults (the paper's actor / critic learning
rates 1e-4 / 1e-3 and batch 64, 128-128 networks (the paper gives no size), Gaussian noise 0.1, one
gradient step per environment step past ``learning_starts``) and ``torch_threads = 1``, checks that the reported throughput is the
numpy float64 reference evaluation of the reported episode and that its status says whether it is
feasible, and records in ``extra_info``
``steps_per_s`` (steps / training wall time), ``steps_per_cpu_s`` (steps / training CPU time: the
same on an idle core, the honest figure on a shared one), steps, gradient steps and timings.

* ``test_bench_drl_training[lean-tiny]``: T = 5 s (N = 10), 20 episodes: the CI smoke case (seconds).
* ``[lean-T20]``, ``[lean-T50]``: T = 20 s and 50 s, 50 episodes; ``[sb3-T20]``: the same with SB3's DDPG.
* ``[lean-T20-400x300]``: T = 20 s with SB3's DDPG network size 400, 300 (the default before issue 27).

Target (not asserted): >= 500 steps/s with the lean agent at the defaults, so that the paper's 2000 episodes at
T = 50 s (200,000 steps) take minutes; before the lean agent, SB3's DDPG stepped by step trained
at 34-77 steps/s here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("torch", reason="the drl extra is not installed: pip install 'skycache[drl]'")

from skycache import Scenario
from skycache.bench.harness.measured_on import extra_info
from skycache.drl import DRLConfig, solve
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.schemes import make_scheme

pytestmark = pytest.mark.benchmark(group="drl")

CASES = {
    "tiny": (5.0, 20, None),
    "T20": (20.0, 50, None),
    "T50": (50.0, 50, None),
    "T20-400x300": (20.0, 50, (400, 300)),
}
"""Case id -> (horizon T [s], training episodes, hidden layers or None for the default)."""


@pytest.mark.parametrize(
    ("agent", "case"),
    [("lean", "tiny"), ("lean", "T20"), ("lean", "T50"), ("lean", "T20-400x300"), ("sb3", "T20")],
    ids=lambda x: x,
)
def test_bench_drl_training(benchmark, agent: str, case: str) -> None:
    T, episodes, net_arch = CASES[case]
    scheme = make_scheme(Scenario.preset("reference", T=T), "com")
    config = DRLConfig(episodes=episodes, seed=0, torch_threads=1, agent=agent)
    if net_arch is not None:
        config = dataclasses.replace(config, net_arch=net_arch)
    result = benchmark.pedantic(solve, args=(scheme, config), rounds=1, iterations=1)
    reference = evaluate_solution(scheme.scenario, result.solution)
    assert result.total_throughput == float(np.sum(reference.throughput))
    assert result.status == ("episodes" if bool(np.all(reference.feasible)) else "infeasible")
    steps = result.info["steps"]
    assert steps == episodes * scheme.scenario.N
    benchmark.extra_info.update(
        extra_info(
            "numpy",
            "cpu",
            scheme.scenario,
            agent=agent,
            episodes=episodes,
            steps=steps,
            gradient_steps=result.info["gradient_steps"],
            steps_per_s=result.info["steps_per_s"],
            steps_per_cpu_s=steps / result.info["train_cpu_s"],
            torch_threads=1,
            net_arch=list(config.net_arch),
            batch_size=config.batch_size,
            timings_s=result.timings,
            greedy_throughput_mbit=result.info["greedy_throughput_mbit"],
            greedy_feasible=result.info["greedy_feasible"],
            throughput_mbit=result.total_throughput / 1e6,
            feasible=bool(np.all(reference.feasible)),
            status=result.status,
            source=result.info["source"],
            target_steps_per_s=500,
        )
    )
