"""``skycache evaluate``: throughput, every constraint with its margin, and the total."""

from __future__ import annotations

import argparse
import json

from skycache.kernels import CONSTRAINTS, get_backend
from skycache.cli.common import add_backend_options, add_scenario_options, scenario_from_args
from skycache.errors import SolutionFileError
from skycache.solution import Solution


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a solution file (or the authors' initial point)")
    p.add_argument("solution", nargs="?", help="solution file (.npz or .json, as written by skycache)")
    p.add_argument("--initial", action="store_true", help="evaluate the authors' initial point (MODEL.md section 8)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_scenario_options(p)
    add_backend_options(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args)
    if args.initial == bool(args.solution):
        raise SolutionFileError("give either a solution file or --initial (exactly one)")
    sol = Solution.initial(sc) if args.initial else Solution.load(args.solution, sc)
    ev = get_backend(args.backend, args.device).evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    if args.json:
        print(json.dumps(ev.summary(), indent=2))
        return 0
    print(f"backend {ev.backend} ({ev.dtype}); M = {sc.M}, N = {sc.N}; margins are normalised slacks, "
          f"ok when >= -{ev.tol:g}")
    for m in range(sc.M):
        print(f"UAV {m + 1}: throughput {ev.throughput[m] / 1e6:10.4f} Mbit   fitness {ev.fitness[m] / 1e6:10.4f} Mbit"
              f"   feasible {bool(ev.feasible[m])}")
        for k in CONSTRAINTS:
            extra = ""
            if k == "energy" and ev.first_violation_29d[m] > 0:
                extra = f"  (first violated in slot {int(ev.first_violation_29d[m])})"
            print(f"    {k:<10} {'ok  ' if ev.constraints[k][m] else 'FAIL'}  margin {ev.margins[k][m]: .6g}{extra}")
    print(f"total throughput {ev.throughput.sum() / 1e6:.4f} Mbit; all feasible: {bool(ev.feasible.all())}")
    return 0
