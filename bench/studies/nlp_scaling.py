"""The NLP's cost against the horizon at two commits, in one run: the fitted exponent before and after a change.

Issue 24's target: the exponent ``b`` of ``time = a N^b`` fitted by least squares on ``log time`` against
``log N`` (N = 2T slots, reference preset, scheme Com, M = 2, ``NLPConfig()`` defaults) from T = 20 to
200 s. Each commit's tree is made importable by :func:`~skycache.bench.studies.engine_commits.importable_tree`
(a plain worktree on ``PYTHONPATH`` would import ``nlp/`` from the editable checkout), and every solve runs in
a fresh process of its own. The processes alternate between the commits at each T, so both see the same
machine load::

    python bench/studies/nlp_scaling.py --base 85c219c [--head HEAD] [--T 20,30,40,50,100,200] [--workers 1]

Per solve: total throughput [Mbit], the solver's wall time, the CPU seconds of the solving process and its
worker processes (user + system, ``getrusage`` of self and children: what a loaded machine inflates less),
IPOPT iterations, starts solved, the share of the NLP's time per start and the 1-minute load average; the
bound's shortfall once per T (head only). Then the fitted exponents of wall and CPU time per commit.
Compare lines of the same run only.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from skycache.bench.studies.engine_commits import importable_tree


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its reaped children (the NLP's worker processes)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def worker(T: float, workers: int | None, bound: bool) -> None:
    """Solve the reference preset at horizon ``T`` with the NLP this process imports; one JSON line."""
    from skycache import Scenario
    from skycache.nlp import NLPConfig, solve
    from skycache.schemes import make_scheme

    scheme = make_scheme(Scenario.preset("reference", T=T), "com")
    config = NLPConfig() if workers is None else NLPConfig(workers=workers)
    cpu0, wall0 = cpu_seconds(), time.perf_counter()
    result = solve(scheme, config)
    wall, cpu = time.perf_counter() - wall0, cpu_seconds() - cpu0
    line = {
        "T": T,
        "N": scheme.scenario.N,
        "mbit": result.total_throughput / 1e6,
        "feasible": bool(result.evaluation.feasible.all()),
        "wall_s": wall,
        "cpu_s": cpu,
        "iterations": result.iterations,
        "starts": [len(u["starts"]) for u in result.info["uav"]],
        "uav_cpu_s": [u["cpu_s"] for u in result.info["uav"]],
        "timings": result.timings,
        "load_1min": os.getloadavg()[0],
        "nlp_file": str(Path(sys.modules[solve.__module__].__file__).resolve()),
    }
    if bound:
        from skycache.kernels.bound import scheme_bound

        line["shortfall_pct"] = 100.0 * (1.0 - result.total_throughput / float(scheme_bound(scheme).sum()))
    print(json.dumps(line), flush=True)


def exponent(N: list[int], seconds: list[float]) -> float:
    """Least-squares slope of ``log seconds`` against ``log N``."""
    return float(np.polyfit(np.log(N), np.log(seconds), 1)[0])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", help="the commit before the change (omit to measure --head alone)")
    ap.add_argument("--head", default="HEAD", help="the commit after it (default HEAD)")
    ap.add_argument("--T", default="20,30,40,50,100,200", help="horizons [s], comma-separated")
    ap.add_argument("--workers", type=int, default=None, help="NLPConfig.workers (default: the solver's)")
    ap.add_argument("--worker", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--bound", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(args.worker, args.workers, args.bound)
        return
    horizons = [float(t) for t in args.T.split(",")]
    commits = [c for c in (args.base, args.head) if c]
    rows: dict[str, list[dict]] = {c: [] for c in commits}
    with tempfile.TemporaryDirectory(prefix="nlp-scaling-") as tmp:
        trees = {c: importable_tree(c, Path(tmp) / c.replace("/", "_")) for c in commits}
        for T in horizons:
            for commit, pkg in trees.items():
                cmd = [sys.executable, "-P", __file__, "--worker", str(T)]
                cmd += [] if args.workers is None else ["--workers", str(args.workers)]
                cmd += ["--bound"] if commit == args.head else []
                env = dict(os.environ, PYTHONPATH=str(pkg))
                out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
                row = json.loads(next(line for line in out.splitlines() if line.startswith("{")))
                rows[commit].append(row)
                print(commit, json.dumps(row), flush=True)
    for commit, r in rows.items():
        N = [x["N"] for x in r]

        def joined(key: str, fmt: str, r: list[dict] = r) -> str:
            return " / ".join(format(x[key], fmt) for x in r)

        print(
            f"{commit:10s} T = {joined('T', 'g')} s: wall {joined('wall_s', '.2f')} s, CPU {joined('cpu_s', '.2f')} s, "
            f"{joined('mbit', '.4f')} Mbit, load {min(x['load_1min'] for x in r):.1f}-"
            f"{max(x['load_1min'] for x in r):.1f}; fitted exponent: wall "
            f"{exponent(N, [x['wall_s'] for x in r]):.2f}, CPU {exponent(N, [x['cpu_s'] for x in r]):.2f}"
        )


if __name__ == "__main__":
    main()
