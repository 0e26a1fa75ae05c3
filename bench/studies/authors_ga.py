"""The authors' pure-Python GA beside this project's ``paper`` operators engines, in one process (docs/ga.md).

The authors' code (github.com/td2510/Optimization-for-Multiple-UAV-Networks-Block-coordinate-descent-versus-Genetic-algorithm-,
``GA/Genetic_Algorithm.py``) is not part of this repository; pass the path of a checkout::

    python bench/studies/authors_ga.py --authors /tmp/authors [--generations 30] [--ours 2000] [--seed 0] [--device cuda]

Their script is a module-level program (T = 30 s, t = 0.5 s: N = 60 slots, I = 100, two UAVs, 7,000
generations, a live 3-D plot redrawn every generation). It runs here unchanged, through ``runpy``, with
three things replaced at run time and nothing edited: ``matplotlib.pyplot`` and ``mpl_toolkits.mplot3d``
are inert stand-ins while it runs (the plots are removed: no figure is built or drawn), ``random`` is
seeded, and its ``print`` (called once per generation with ``"<i> Best: <value>"``) records the wall and
CPU clocks and stops the run after ``--generations`` generations. A generation is the time between two
such lines: their crossover, mutation, the sort of the 2I parents + offspring by their pure-Python
fitness (both UAVs) and the survivor slices. The initial population (their rejection sampler) is not
timed.

Ours: the same sizes (``Scenario.preset("reference", T=30)``: N = 60, M = 2, I = 100), the paper's
operators (``GAConfig(operators="paper")``), ``run_ga`` for ``--ours`` generations on numpy, Warp CPU
and Taichi CPU (``SolveResult.info["ms_per_generation"]``, wall), then on an engine of the same case the
medians of rounds of ``run(100)``: wall and the process's CPU time per generation (all threads). The
ratios are the authors' milliseconds per generation over ours, wall against wall and CPU against CPU;
the 1-minute load average is printed with each line (a shared machine inflates wall times: compare
lines of one run).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import runpy
import sys
import tempfile
import time
import types
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ga_classic_compare import engine_times

SCRIPT = Path("GA") / "Genetic_Algorithm.py"
"""The authors' GA, relative to their checkout."""


class Inert:
    """A stand-in for any plotting object: every attribute, call and item is itself; it unpacks as one."""

    def __getattr__(self, name: str) -> Inert:
        return self

    def __call__(self, *args, **kwargs) -> Inert:
        return self

    def __getitem__(self, key) -> Inert:
        return self

    def __iter__(self) -> Iterator[Inert]:
        return iter((self,))


class Stop(Exception):
    """Raised by the recording ``print`` once the wanted generations are timed."""


@contextlib.contextmanager
def no_plots() -> Iterator[None]:
    """``matplotlib``, ``matplotlib.pyplot``, ``mpl_toolkits`` and ``mpl_toolkits.mplot3d`` as inert
    modules while the block runs (the real ones, if imported, are put back afterwards)."""
    names = ("matplotlib", "matplotlib.pyplot", "mpl_toolkits", "mpl_toolkits.mplot3d")
    saved = {n: sys.modules.get(n) for n in names}
    inert = Inert()
    fake = {n: types.ModuleType(n) for n in names}
    fake["matplotlib"].pyplot = fake["matplotlib.pyplot"]
    fake["mpl_toolkits"].mplot3d = fake["mpl_toolkits.mplot3d"]
    fake["matplotlib.pyplot"].__getattr__ = lambda name: inert
    fake["mpl_toolkits.mplot3d"].Axes3D = inert
    sys.modules.update(fake)
    try:
        yield
    finally:
        for n, module in saved.items():
            if module is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = module


def authors_generations(checkout: Path, generations: int, seed: int) -> dict:
    """Run the authors' GA for ``generations`` generations (plots removed, ``random`` seeded ``seed``):
    wall and CPU milliseconds per generation and their last printed best (the sum of both UAVs' fitness)."""
    script = checkout / SCRIPT
    if not script.is_file():
        raise SystemExit(f"--authors {checkout}: no {SCRIPT} in it (a checkout of the authors' repository)")
    marks: list[tuple[float, float, str]] = []

    def record(*args, **kwargs) -> None:
        text = " ".join(str(a) for a in args)
        if " Best: " not in text:
            return  # their "Init population ..." progress lines
        marks.append((time.perf_counter(), time.process_time(), text))
        if len(marks) > generations:
            raise Stop

    random.seed(seed)
    with tempfile.TemporaryDirectory() as cwd, no_plots(), contextlib.chdir(cwd):
        try:
            runpy.run_path(str(script), init_globals={"print": record}, run_name="authors_ga")
        except Stop:
            pass
    if len(marks) <= generations:
        raise SystemExit(
            f"the authors' GA printed {len(marks)} generation lines, fewer than {generations + 1}"
        )
    (w0, c0, _), (w1, c1, last) = marks[0], marks[generations]
    return {
        "wall_ms": 1e3 * (w1 - w0) / generations,
        "cpu_ms": 1e3 * (c1 - c0) / generations,
        "best": float(last.split("Best:")[1]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--authors", type=Path, required=True, help="a checkout of the authors' repository")
    ap.add_argument("--generations", type=int, default=30, help="generations of the authors' GA timed (30)")
    ap.add_argument("--ours", type=int, default=2000, help="generations of each of our run_ga runs (2000)")
    ap.add_argument("--backends", default="numpy,warp,taichi")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--device", choices=("cpu", "cuda"), default="cpu", help="device of the Warp and Taichi engines (cpu)"
    )
    args = ap.parse_args(argv)
    for name in ("generations", "ours"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} {getattr(args, name)}: must be an integer >= 1")

    from skycache import Scenario
    from skycache.ga import algorithm
    from skycache.ga.config import GAConfig

    theirs = authors_generations(args.authors, args.generations, args.seed)
    print(
        f"authors  pure Python  {theirs['wall_ms']:9.2f} ms/gen wall  {theirs['cpu_ms']:9.2f} ms/gen cpu  "
        f"({args.generations} generations, N = 60, I = 100, M = 2; last best {theirs['best']:.2f})  "
        f"load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    sc = Scenario.preset("reference", T=30.0)
    for backend in args.backends.split(","):
        cfg = GAConfig(operators="paper", max_generations=args.ours, history_every=100, seed=args.seed)
        device = "cpu" if backend == "numpy" else args.device
        r = algorithm.run_ga(sc, cfg, backend=backend, device=device)
        loop = r.info["ms_per_generation"]
        line = f"{backend:7s} {device:4s} paper  run_ga {loop:8.3f} ms/gen wall ({theirs['wall_ms'] / loop:6.0f}x)"
        if backend != "numpy":
            wall, cpu, _ = engine_times(backend, cfg, sc, device=device)
            line += (
                f"  run(100): wall {wall:.3f} ({theirs['wall_ms'] / wall:.0f}x) "
                f"cpu {cpu:.3f} ms/gen ({theirs['cpu_ms'] / cpu:.0f}x)"
            )
        print(
            f"{line}  {r.total_throughput / 1e6:.2f} Mbit  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
