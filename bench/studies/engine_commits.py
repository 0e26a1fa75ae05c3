"""One GA engine at two commits, timed in one run: before/after figures of a change (docs/ga.md, docs/kernels.md).

Each commit's tree is extracted (``git archive``) into a temporary folder laid out as an importable
``skycache`` package (the ``package-dir`` mapping of pyproject.toml: ``skycache.kernels`` is ``kernels/``,
...), and every measurement runs in a process of its own with that folder first on ``PYTHONPATH`` and its
own kernel cache. (A plain ``git worktree`` on ``PYTHONPATH`` is not enough: its ``skycache/`` has no
``kernels/`` or ``ga/`` below it, so an editable install serves those from the checkout.) The processes
alternate between the commits, ``--rounds`` times, so both see the same machine load::

    python bench/studies/engine_commits.py --base 0ca79a8 [--head HEAD] [--backend taichi] [--rounds 3]

Reference preset (T = 20 s, N = 40, M = 2), I = 100, seed 0, per operator set: ``run_ga`` of
``--generations`` (its ``SolveResult.info["ms_per_generation"]``, the loop's wall time, and the best total
throughput), then on an engine of the same case 5 rounds of ``run(100)``: the median CPU time of the
process per generation (all threads: the work, which a loaded machine inflates less than the wall time),
the median wall time, and the CPU ticks of the busiest threads during one launch of 500 generations (one
thread, or the populations spread over the cores); each line ends with the 1-minute load average. Compare lines of the same run only.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = ("kernels", "ga", "bcd", "drl", "nlp", "bench")
"""Top-level folders that pyproject.toml maps to ``skycache.<name>``."""


def importable_tree(commit: str, folder: Path) -> Path:
    """``commit``'s files under ``folder/tree`` and a ``skycache`` package of them under ``folder/pkg``."""
    tree, pkg = folder / "tree", folder / "pkg" / "skycache"
    tree.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    pkg.mkdir(parents=True)
    for entry in (tree / "skycache").iterdir():
        (pkg / entry.name).symlink_to(entry)
    for name in FOLDERS:
        (pkg / name).symlink_to(tree / name)
    return pkg.parent


def thread_ticks() -> dict[str, int]:
    """CPU ticks (user + system) of every thread of this process."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        fields = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        out[tid] = int(fields[11]) + int(fields[12])
    return out


def worker(backend: str, operators: list[str], generations: int) -> None:
    """Measure the engine this process imports; one JSON line per operator set on stdout."""
    from skycache import Scenario
    from skycache.ga import algorithm
    from skycache.ga.batch import build_batch
    from skycache.ga.config import GAConfig

    sc = Scenario.preset("reference")
    for ops in operators:
        config = GAConfig(operators=ops, max_generations=generations)
        result = algorithm.run_ga(sc, config, backend=backend, device="cpu")
        engine = algorithm.make_engine(
            backend, build_batch([sc], [0], "com", 5.0, config.tau_max), config, "cpu"
        )
        engine.initialise()
        engine.run(100)
        engine.synchronize()
        cpu, wall = [], []
        for _ in range(5):
            w, c = time.perf_counter(), time.process_time()
            engine.run(100)
            engine.synchronize()
            wall.append((time.perf_counter() - w) * 10.0)
            cpu.append((time.process_time() - c) * 10.0)
        before = thread_ticks()
        engine.run(500)  # one launch: do its populations run on one thread or on several?
        engine.synchronize()
        after = thread_ticks()
        work = [after[t] - before.get(t, 0) for t in after]
        line = {
            "operators": ops,
            "run_ga_ms_per_generation": result.info["ms_per_generation"],
            "total_mbit": float(result.evaluation.throughput.sum() / 1e6),
            "cpu_ms_per_generation": statistics.median(cpu),
            "wall_ms_per_generation": statistics.median(wall),
            "thread_ticks": sorted((w for w in work if w > 0), reverse=True)[:4],
            "load_1min": os.getloadavg()[0],
            "engine_file": str(Path(sys.modules[type(engine).__module__].__file__).resolve()),
        }
        print(json.dumps(line), flush=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", help="the commit before the change (required)")
    ap.add_argument("--head", default="HEAD", help="the commit after it (default HEAD)")
    ap.add_argument("--backend", default="taichi", choices=("numpy", "warp", "taichi"))
    ap.add_argument("--operators", default="paper,sep-cma")
    ap.add_argument("--generations", type=int, default=2000, help="generations of each run_ga")
    ap.add_argument("--rounds", type=int, default=3, help="alternating processes per commit")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    operators = args.operators.split(",")
    if args.worker:
        worker(args.backend, operators, args.generations)
        return
    if not args.base:
        ap.error("--base is required: the commit before the change, e.g. --base 0ca79a8")
    rows: dict[tuple[str, str], list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="engine-commits-") as tmp:
        trees = {c: importable_tree(c, Path(tmp) / c.replace("/", "_")) for c in (args.base, args.head)}
        for _ in range(args.rounds):
            for commit, pkg in trees.items():
                env = dict(os.environ, PYTHONPATH=str(pkg), SKYCACHE_KERNEL_CACHE=str(pkg.parent / "kernels"))
                cmd = [sys.executable, "-P", __file__, "--worker", "--backend", args.backend]
                cmd += ["--operators", args.operators, "--generations", str(args.generations)]
                out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
                for line in out.splitlines():
                    if line.startswith("{"):
                        row = json.loads(line)
                        rows.setdefault((commit, row["operators"]), []).append(row)
                        print(commit, json.dumps(row), flush=True)
    for ops in operators:
        med = {c: statistics.median(r["cpu_ms_per_generation"] for r in rows[(c, ops)]) for c in trees}
        for commit in trees:
            r = rows[(commit, ops)]
            print(
                f"{args.backend} {ops:8s} {commit:10s} CPU {med[commit]:.3f} ms/gen (median of {len(r)}), "
                f"run_ga wall {statistics.median(x['run_ga_ms_per_generation'] for x in r):.3f} ms/gen, "
                f"{r[0]['total_mbit']:.4f} Mbit, one launch's thread ticks {[x['thread_ticks'] for x in r]}, "
                f"load {min(x['load_1min'] for x in r):.1f}-{max(x['load_1min'] for x in r):.1f}"
            )
        print(
            f"{args.backend} {ops:8s} CPU time {args.base} / {args.head}: {med[args.base] / med[args.head]:.2f}x"
        )


if __name__ == "__main__":
    main()
