"""``skycache bench EXPERIMENT``: run the paper's runtime tables and figures into a results file.

Every finished case is written to the SQLite results file at once; running the same command
again skips what is there, so an interrupted run resumes (docs/harness.md).
"""

from __future__ import annotations

import argparse

from skycache.errors import BackendUnavailableError

ALL = "all"
DEFAULT_RESULTS = "runs/bench-results.sqlite"


def register(sub: argparse._SubParsersAction) -> None:
    from skycache.bench.experiments import EXPERIMENTS, FIGURES

    p = sub.add_parser("bench", help="run the paper's tables and figures (harness) into a results file")
    p.add_argument(
        "experiment", choices=(*EXPERIMENTS, ALL), help="experiment to run (all: every one in turn)"
    )
    p.add_argument(
        "--quick", action="store_true", help="tiny sizes (CI): T = 5-6 s, 2 sweep points, few iterations"
    )
    p.add_argument(
        "--results",
        default=DEFAULT_RESULTS,
        metavar="FILE",
        help=f"SQLite results file, created or resumed (default {DEFAULT_RESULTS})",
    )
    p.add_argument(
        "--backend",
        action="append",
        metavar="NAME",
        help="compute backend(s), repeatable or comma-separated (default: every available one for "
        "gpu-table/uav-table, numpy for algorithms/figures)",
    )
    p.add_argument(
        "--device",
        action="append",
        metavar="DEV",
        help="device(s): cpu, cuda; repeatable or comma-separated (default: every visible one)",
    )
    p.add_argument("--preset", default="reference", help="scenario preset (default reference)")
    p.add_argument("--seeds", type=int, default=1, help="GA/DRL seeds per case: 0..SEEDS-1 (default 1)")
    p.add_argument(
        "--T",
        dest="T_values",
        type=float,
        action="append",
        metavar="T",
        help="horizon(s) [s] replacing the published ones in the T-indexed tables (repeatable)",
    )
    p.add_argument(
        "--figure",
        dest="panels",
        action="append",
        choices=sorted(FIGURES),
        metavar="NAME",
        help=f"restrict 'figures' to these panels (repeatable): {', '.join(FIGURES)}",
    )
    p.add_argument(
        "--max-points",
        type=int,
        metavar="N",
        help="thin every figure sweep to N evenly spaced points (ends kept)",
    )
    p.add_argument(
        "--algorithm",
        dest="algorithms",
        action="append",
        choices=("bcd", "ga", "drl"),
        help="restrict to these solvers (repeatable; default every available one)",
    )
    p.add_argument("--ga-generations", type=int, metavar="G", help="GA generation limit for every GA case")
    p.add_argument("--ga-population", type=int, metavar="I", help="GA population for every GA case")
    p.add_argument("--drl-episodes", type=int, metavar="E", help="DRL training episodes for every DRL case")
    p.add_argument("--bcd-max-outer", type=int, metavar="K", help="BCD outer (power) iteration cap")
    p.add_argument(
        "--bcd-max-inner", type=int, metavar="K", help="BCD inner (DTS + trajectory) iteration cap"
    )
    p.add_argument("--retry-failed", action="store_true", help="run stored failed cases again")
    p.add_argument(
        "--rerun-stale",
        action="store_true",
        help="re-solve stored cases whose solver code (solver package, kernels, model) has changed since",
    )
    p.add_argument(
        "--no-reuse",
        action="store_true",
        help="solve every case even when another experiment stored the identical solve",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from skycache.bench.experiments import EXPERIMENTS
    from skycache.bench.harness import run_experiment
    from skycache.bench.store import ResultStore

    names = EXPERIMENTS if args.experiment == ALL else (args.experiment,)
    store = ResultStore(args.results)
    try:
        for name in names:
            log = run_experiment(
                name,
                _options(args, name),
                store,
                retry_failed=args.retry_failed,
                rerun_stale=args.rerun_stale,
                reuse=not args.no_reuse,
                show_progress=not args.quiet,
            )
            print(
                f"{name}: {log.total} cases: {len(log.solved)} solved, {len(log.reused)} reused, "
                f"{len(log.skipped)} already stored, {len(log.failed)} failed ({log.seconds:.1f} s) "
                f"-> {args.results}"
            )
    finally:
        store.close()
    return 0


def _options(args: argparse.Namespace, experiment: str):
    """The harness :class:`~bench.experiments.Options` for one experiment of this command."""
    from skycache.bench.experiments import Options
    from skycache.bench.solvers import available_algorithms

    wanted = tuple(args.algorithms or ("bcd", "ga", "drl"))
    if experiment != "algorithms":
        wanted = tuple(a for a in wanted if a != "drl")
    algorithms = available_algorithms(wanted)
    missing = sorted(set(wanted) - set(algorithms) - {"drl"})
    if missing and args.algorithms:
        raise BackendUnavailableError(
            f"solver {missing[0]!r} is not installed; available: {', '.join(algorithms)}"
        )
    bcd = {
        k: v
        for k, v in (("max_outer", args.bcd_max_outer), ("max_inner", args.bcd_max_inner))
        if v is not None
    }
    extra = {"episodes": args.drl_episodes} if args.drl_episodes is not None else {}
    return Options(
        quick=args.quick,
        targets=tuple(_targets(args, experiment)),
        preset=args.preset,
        seeds=args.seeds,
        ga_generations=args.ga_generations,
        ga_population=args.ga_population,
        bcd_config=bcd,
        drl_config=extra,
        panels=tuple(args.panels or ()),
        max_points=args.max_points,
        algorithms=algorithms,
        T_values=tuple(args.T_values or ()),
    )


def _targets(args: argparse.Namespace, experiment: str) -> list[tuple[str, str]]:
    """(backend, device) pairs: the ones asked for (checked), else the experiment's default."""
    from skycache.bench.solvers import available_targets
    from skycache.kernels.registry import get_backend

    backends = _split(args.backend)
    devices = _split(args.device)
    if backends and devices:
        pairs = [(b, d) for b in backends for d in devices]
        for b, d in pairs:
            get_backend(b, d)  # raises BackendUnavailableError naming what is available
        return pairs
    if backends or devices:
        pairs = available_targets(tuple(backends), tuple(devices or ("cpu", "cuda")))
        if not pairs:
            raise BackendUnavailableError(
                f"no available backend/device matches --backend {','.join(backends) or '*'} "
                f"--device {','.join(devices) or '*'}; available: "
                f"{', '.join(f'{b}/{d}' for b, d in available_targets())}"
            )
        return pairs
    if experiment in ("algorithms", "figures"):
        return [("numpy", "cpu")]
    pairs = available_targets()
    if experiment == "uav-table" and any(d == "cuda" for _, d in pairs):
        pairs = [(b, d) for b, d in pairs if d == "cuda"]
    return pairs


def _split(values: list[str] | None) -> list[str]:
    return [v.strip() for item in values or () for v in item.split(",") if v.strip()]
