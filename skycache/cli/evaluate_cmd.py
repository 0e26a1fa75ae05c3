"""``skycache evaluate``: throughput, every constraint with its margin, and the total.

A solution file (or the run folder holding one) is evaluated under the scenario embedded in it;
``--preset``/``--scenario`` replace that scenario and ``--set`` changes it, each with a one-line
warning on stderr. Without an embedded scenario the options choose it (default: preset reference).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from skycache.cli.common import (
    AUTO,
    add_backend_options,
    add_scenario_options,
    parse_override,
    results_only_stdout,
    scenario_from_args,
)
from skycache.errors import SolutionFileError
from skycache.kernels import CONSTRAINTS, get_backend
from skycache.provenance import finite_json
from skycache.scenario import Scenario
from skycache.solution import Solution, SolutionFile

DEFAULT_PRESET = "reference"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="evaluate a solution file or run folder (or the authors' initial point)"
    )
    p.add_argument(
        "solution",
        nargs="?",
        help="solution file (.npz or .json, as written by skycache) or a run folder of `skycache solve`",
    )
    p.add_argument(
        "--initial", action="store_true", help="evaluate the authors' initial point (docs/model.md section 8)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output (strict JSON)")
    add_scenario_options(p)
    add_backend_options(p, auto=False)
    p.set_defaults(handler=run, preset=None)  # None: no --preset given (the embedded scenario stays)


def run(args: argparse.Namespace) -> int:
    if args.initial == bool(args.solution):
        raise SolutionFileError("give either a solution file or --initial (exactly one)")
    if args.initial:
        sc, source = _scenario_from_options(args), "options"
        sol = Solution.initial(sc)
    else:
        file = SolutionFile.read(args.solution)
        sc, source = _scenario_for(file, args)
        sol = file.solution.check_matches(sc, f"solution file {str(file.path)!r}")
    with results_only_stdout(), np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ev = get_backend(*_target(args)).evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)  # non-finite: below
    bad = np.flatnonzero(~np.isfinite(ev.throughput))
    if bad.size:
        m = int(bad[0])
        raise SolutionFileError(
            f"the model gives UAV {m + 1} a non-finite throughput ({ev.throughput[m]}): the solution's values overflow "
            f"{ev.dtype} (bounds margin {ev.margins['bounds'][m]:.3g}, box margin {ev.margins['box'][m]:.3g})"
        )
    if args.json:
        print(finite_json({**ev.summary(), "scenario_source": source, "M": sc.M, "N": sc.N, "T": sc.T}))
        return 0
    print(
        f"backend {ev.backend} ({ev.dtype}); M = {sc.M}, N = {sc.N}; scenario: {source}; margins are normalised "
        f"slacks, ok when >= -{ev.tol:g}"
    )
    for m in range(sc.M):
        print(
            f"UAV {m + 1}: throughput {ev.throughput[m] / 1e6:10.4f} Mbit   fitness {ev.fitness[m] / 1e6:10.4f} Mbit"
            f"   feasible {bool(ev.feasible[m])}"
        )
        for k in CONSTRAINTS:
            extra = ""
            if k == "energy" and ev.first_violation_29d[m] > 0:
                extra = f"  (first violated in slot {int(ev.first_violation_29d[m])})"
            print(
                f"    {k:<10} {'ok  ' if ev.constraints[k][m] else 'FAIL'}  margin {ev.margins[k][m]: .6g}{extra}"
            )
    print(f"total throughput {ev.throughput.sum() / 1e6:.4f} Mbit; all feasible: {bool(ev.feasible.all())}")
    return 0


def _target(args: argparse.Namespace) -> tuple[str, str]:
    """``--backend``/``--device``; ``auto`` (e.g. from $SKYCACHE_BACKEND) is the float64 numpy reference on the CPU."""
    return ("numpy" if args.backend == AUTO else args.backend, "cpu" if args.device == AUTO else args.device)


def _scenario_from_options(args: argparse.Namespace) -> Scenario:
    return scenario_from_args(argparse.Namespace(**{**vars(args), "preset": args.preset or DEFAULT_PRESET}))


def _scenario_for(file: SolutionFile, args: argparse.Namespace) -> tuple[Scenario, str]:
    """The scenario to evaluate ``file`` under, and a phrase saying where it came from.

    The embedded one unless options are given: ``--preset``/``--scenario`` replace it, ``--set``
    changes it; either way one warning line goes to stderr.
    """
    where = f"embedded in {str(file.path)!r}"
    flags = [f"--preset {args.preset}"] * bool(args.preset) + [f"--scenario {args.scenario}"] * bool(
        args.scenario
    )
    flags += [f"--set {text}" for text in args.overrides]
    if file.scenario is None:
        return _scenario_from_options(args), " ".join(flags) or f"preset {DEFAULT_PRESET} (none embedded)"
    if not flags:
        return file.scenario, where
    print(
        f"skycache: warning: {' '.join(flags)} {'replaces' if args.preset or args.scenario else 'changes'} "
        f"the scenario {where}",
        file=sys.stderr,
    )
    if args.preset or args.scenario:
        return _scenario_from_options(args), " ".join(flags)
    return file.scenario.replace(
        **dict(parse_override(t) for t in args.overrides)
    ), f"{where}, {' '.join(flags)}"
