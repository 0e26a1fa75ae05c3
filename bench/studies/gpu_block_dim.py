"""The device GA engines' GPU block size (lanes per population) against ms per generation, at B = 2 and
B = 1000 populations, for each backend and device operator set (docs/ga.md, "On the GPU").

    python bench/studies/gpu_block_dim.py [--block-dims 64,128,256,512] [--device cuda] [--big-b 1000]

Paper scale (``reference``, T = 20 s: N = 40, I = 100, M = 2). Per case: an engine with the given
``block_dim``, one warm-up ``run(10)`` (the JIT compile), then ms per generation of ``run(10)`` calls,
the driver's pattern (:func:`gpu_measure.timed`). One line per case, and a JSON list with ``--json``.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from gpu_measure import timed

from skycache import Scenario
from skycache.ga.algorithm import ENGINES
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig


def engine(backend: str, operators: str, seeds: list[int], block_dim: int, device: str):
    """An initialised engine of ``backend`` with ``block_dim`` lanes per population."""
    import importlib

    batch = build_batch([Scenario.preset("reference", T=20.0)], seeds, "com", 5.0, 1.0)
    module, cls = ENGINES[backend]
    ga = getattr(importlib.import_module(module), cls)(
        batch, GAConfig(operators=operators), device, block_dim=block_dim
    )
    ga.initialise()
    return ga


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--block-dims", default="64,128,256,512")
    ap.add_argument("--backends", default="warp,taichi")
    ap.add_argument("--operators", default="paper,sep-cma")
    ap.add_argument("--device", default="cuda")
    ap.add_argument(
        "--big-b", type=int, default=1000, help="populations of the big batch (1000: 500 seeds x M = 2)"
    )
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)
    rows = []
    for backend in args.backends.split(","):
        for operators in args.operators.split(","):
            for block_dim in map(int, args.block_dims.split(",")):
                row = {"backend": backend, "operators": operators, "block_dim": block_dim}
                try:
                    small = engine(backend, operators, [0], block_dim, args.device)
                except RuntimeError as err:  # a block the kernel's registers or shared tiles cannot fill
                    rows.append(row | {"error": str(err).splitlines()[0]})
                    print(
                        f"{backend:6s} {operators:7s} block_dim {block_dim:4d}: not launched: {rows[-1]['error']}"
                    )
                    continue
                ms2 = timed(small, 10, 50)
                seeds = max(1, args.big_b // small.batch.B)
                del small
                big = engine(backend, operators, list(range(seeds)), block_dim, args.device)
                big_B, ms_big = big.batch.B, timed(big, 10, 5)
                del big
                gc.collect()
                rows.append(row | {"ms_B2": ms2, "ms_big": ms_big, "big_B": big_B, "ratio": ms_big / ms2})
                print(
                    f"{backend:6s} {operators:7s} block_dim {block_dim:4d}: B = 2 {ms2:.4f} ms/gen, "
                    f"B = {big_B} {ms_big:.4f} ms/gen ({ms_big / ms2:.2f}x)",
                    flush=True,
                )
                if args.json:
                    args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
