"""The retired classic Warp and Taichi GA engines against today's device engine, in one process (docs/ga.md).

The classic engines (a generation as a sequence of launches) were deleted from ``ga/`` after commit
:data:`CLASSIC_COMMIT`; this script loads their three files from that commit (``git show``) as modules of
their own and times them beside today's engines, interleaved, on the same scenario::

    python bench/studies/ga_classic_compare.py [--generations 2000] [--backends warp,taichi] [--operators sep-cma,paper]

Reference preset (T = 20 s, N = 40, M = 2), I = 100, ``history_every = 100``; each line is
``SolveResult.info["ms_per_generation"]`` of a ``run_ga`` (the loop's wall time over the generations), the
best total throughput, and then, on an engine of the same case, the medians over ``--rounds`` rounds of
``run(100)`` of the wall time and of the process's CPU time per generation (all threads: the work, which
a loaded machine does not inflate as it does the wall time) and the least wall time of a round, with the
1-minute load average after the case (timings on a shared machine are noisy: compare lines of the same
run only).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CLASSIC_COMMIT = "b564289"
"""The last commit with ``ga/warp_engine.py`` and ``ga/taichi_engine.py`` as classic engines."""
PUBLIC_HOOKS = {"alloc": "allocate", "upload": "upload", "download": "download"}
"""The device layer's array hooks the classic files call by their old private names (public since 0ca79a8)."""
CLASSES = {"warp": "WarpEngine", "taichi": "TaichiEngine"}
ROUNDS = 7
"""Timed rounds of ``run(100)`` per case (after one warm-up round)."""


def load(name: str, path: Path):
    """Module ``name`` executed from ``path``."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def classic_engines(backends: list[str], folder: Path) -> dict[str, tuple[str, str]]:
    """``ga.algorithm.ENGINES`` entries of the classic engines: their files from :data:`CLASSIC_COMMIT`,
    each importing the classic ``ga.device_engine`` in place of today's while it loads."""
    for stem in ("device_engine", *(f"{b}_engine" for b in backends)):
        text = subprocess.run(
            ["git", "show", f"{CLASSIC_COMMIT}:ga/{stem}.py"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        for old, new in PUBLIC_HOOKS.items():
            text = text.replace(f"._{old}(", f".{new}(")
        (folder / f"classic_{stem}.py").write_text(text)
    import skycache.ga.device_engine as today

    sys.modules["skycache.ga.device_engine"] = load(
        "classic_device_engine", folder / "classic_device_engine.py"
    )
    try:
        for b in backends:
            load(f"classic_{b}_engine", folder / f"classic_{b}_engine.py")
    finally:
        sys.modules["skycache.ga.device_engine"] = today
    return {b: (f"classic_{b}_engine", CLASSES[b]) for b in backends}


def engine_times(
    backend: str, config, scenario, rounds: int = ROUNDS, device: str = "cpu"
) -> tuple[float, float, float]:
    """Median wall, median CPU and least wall milliseconds per generation of ``rounds`` rounds of
    ``run(100)`` on ``device`` (the least wall: the round that found the most free cores on a shared
    machine; on CUDA the CPU time is the host's, waiting for the device included)."""
    import time

    import numpy as np

    from skycache.ga.algorithm import make_engine
    from skycache.ga.batch import build_batch

    engine = make_engine(backend, build_batch([scenario], [0], "com", 5.0, config.tau_max), config, device)
    engine.initialise()
    engine.run(100)
    engine.synchronize()
    wall, cpu = [], []
    for _ in range(rounds):
        w0, c0 = time.perf_counter(), time.process_time()
        engine.run(100)
        engine.synchronize()
        wall.append(10.0 * (time.perf_counter() - w0))
        cpu.append(10.0 * (time.process_time() - c0))
    return float(np.median(wall)), float(np.median(cpu)), float(np.min(wall))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=2000)
    ap.add_argument("--backends", default="warp,taichi")
    ap.add_argument("--operators", default="sep-cma,paper")
    ap.add_argument("--rounds", type=int, default=ROUNDS, help=f"rounds of run(100) per case ({ROUNDS})")
    args = ap.parse_args(argv)
    from skycache import Scenario
    from skycache.ga import algorithm
    from skycache.ga.config import GAConfig

    backends = args.backends.split(",")
    sc, today = Scenario.preset("reference"), dict(algorithm.ENGINES)
    with tempfile.TemporaryDirectory() as tmp:
        classic = classic_engines(backends, Path(tmp))
        for backend in backends:
            for ops in args.operators.split(","):
                for name, entry in (("classic", classic[backend]), ("today", today[backend])):
                    algorithm.ENGINES[backend] = entry
                    cfg = GAConfig(operators=ops, max_generations=args.generations, history_every=100)
                    r = algorithm.run_ga(sc, cfg, backend=backend)
                    wall, cpu, least = engine_times(backend, cfg, sc, args.rounds)
                    print(
                        f"{backend:7s} {ops:8s} {name:8s} {r.info['ms_per_generation']:8.3f} ms/gen  "
                        f"{r.total_throughput / 1e6:.4f} Mbit  run(100): wall {wall:.3f} (least {least:.3f}) "
                        f"cpu {cpu:.3f} ms/gen  load {os.getloadavg()[0]:.1f}",
                        flush=True,
                    )
    algorithm.ENGINES.update(today)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
