"""``skycache bench EXPERIMENT`` / ``skycache bench sweep FILE``: run a sweep into a results file.

The paper's runtime tables and figures are sweeps shipped with skycache; a user's sweep file
(TOML, docs/harness.md "Sweep files") runs the same way. Every finished case is written to the
SQLite results file at once; running the same command again skips what is there, so an
interrupted run resumes, and several processes may share one file. Cases run in this process,
on ``--jobs N`` local processes or on a Dask cluster (``--cluster``, ``$SKYCACHE_CLUSTER``).
Options are checked, and every case's scenario and solver settings built, before the file is
opened or a worker started; the exit status is 1 when any case failed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from skycache.cli.common import add_scenario_options, parse_override
from skycache.errors import BackendUnavailableError, ConfigError, SkycacheError

ALL = "all"
SWEEP = "sweep"
DEFAULT_RESULTS = "runs/bench-results.sqlite"
FAILED_EXIT = 1
"""Exit status of a run in which any case failed (bad input is 2, like every subcommand)."""


def register(sub: argparse._SubParsersAction) -> None:
    from skycache.bench.harness.executors import CLUSTER_ENV
    from skycache.bench.harness.experiments import EXPERIMENTS, EXTRA_EXPERIMENTS
    from skycache.bench.harness.runner import DEFAULT_RETRIES

    p = sub.add_parser(
        "bench", help="run the paper's tables and figures, or a sweep file, into a results file"
    )
    p.add_argument(
        "experiment",
        choices=(*EXPERIMENTS, *EXTRA_EXPERIMENTS, ALL, SWEEP),
        help="a paper experiment, all of them in turn, a shipped sweep beyond the paper (scaling: not in "
        "'all'), or 'sweep FILE' (a sweep file of your own)",
    )
    p.add_argument("sweep_file", nargs="?", metavar="FILE", help="with 'sweep': the sweep file (TOML)")
    add_scenario_options(p)
    p.set_defaults(preset=None)  # not given: the sweep's preset, else reference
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
        help="compute backend(s), repeatable or comma-separated (default: the sweep's, e.g. every "
        "available one for gpu-table/uav-table, numpy for algorithms/figures)",
    )
    p.add_argument(
        "--device",
        action="append",
        metavar="DEV",
        help="device(s): cpu, cuda; repeatable or comma-separated (default: every visible one)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        help="seeds per case of solvers that take one: 0..SEEDS-1 (default: the sweep's, else 1)",
    )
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
        "--panel",
        dest="panels",
        action="append",
        metavar="NAME",
        help="run only these panels of the sweeps that have them (repeatable), e.g. fig_cache",
    )
    p.add_argument(
        "--max-points",
        type=int,
        metavar="N",
        help="thin every sweep axis to N evenly spaced points (ends kept)",
    )
    p.add_argument(
        "--algorithm",
        dest="algorithms",
        action="append",
        metavar="NAME",
        help="restrict to these solvers (repeatable; default every available one of the sweep)",
    )
    add_solver_options(p)
    run_group = p.add_argument_group("where cases run")
    where = run_group.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, metavar="N", help="N local worker processes (spawned)")
    where.add_argument(
        "--cluster",
        metavar="SPEC",
        help=f"a Dask cluster: local:N (a LocalCluster of N processes) or tcp://HOST:PORT "
        f"(a running scheduler; default ${CLUSTER_ENV}); needs skycache[cluster]",
    )
    run_group.add_argument(
        "--ga-batch",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="solve GA cases sharing N and settings in one batched run (default: on for CUDA cases, off on CPU)",
    )
    run_group.add_argument(
        "--retries",
        type=int,
        default=DEFAULT_RETRIES,
        metavar="N",
        help=f"runs again, alone, a case whose worker died, N times before storing it as failed "
        f"(default {DEFAULT_RETRIES})",
    )
    run_group.add_argument(
        "--warm-start",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="after the cold cases, solve BCD/NLP sweep points again from a grid neighbour's better "
        "solution (default: each panel's warm_start key, true unless the sweep file says false; "
        "off with --quick)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="list the cases, which are stored and an estimate from stored timings; run nothing",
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


def add_solver_options(p: argparse.ArgumentParser) -> None:
    """The solver-settings flags, generated from the config dataclasses like those of ``skycache solve``
    (:mod:`skycache.cli.config_flags`; the seed is ``--seeds``); :func:`solver_settings` reads them."""
    from skycache.cli.config_flags import add_config_flags

    add_config_flags(p, title="{name} settings (for every {name} case; {config})")


def solver_settings(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Solver settings per algorithm from the flags of :func:`add_solver_options` (only those given).

    Raises
    ------
    ConfigError
        a value that cannot be read, or settings of a solver that ``--algorithm`` leaves out.
    """
    from skycache.cli.config_flags import given_flags, settings_from_args

    settings = settings_from_args(args)
    for algorithm in settings:
        if args.algorithms and algorithm not in args.algorithms:
            raise ConfigError(
                f"{given_flags(args, algorithm)[0]} sets solver {algorithm}, which --algorithm "
                f"{','.join(args.algorithms)} leaves out"
            )
    return settings


def run(args: argparse.Namespace) -> int:
    from skycache.bench.harness.executors import make_executor
    from skycache.bench.harness.experiments import build_cases, panels_of
    from skycache.bench.harness.runner import run_experiment
    from skycache.bench.harness.solve_case import make_config
    from skycache.bench.harness.store import ResultsFileError, ResultStore
    from skycache.cli.config_flags import name_the_flags
    from skycache.paths import check_output_file

    # a folder, a path below a file, a link loop, an unwritable file: refused before any work
    check_output_file(args.results, "--results", ResultsFileError, create_parents=False)
    if args.seeds is not None and args.seeds < 1:  # range(seeds) would silently drop every seeded case
        raise ConfigError(f"--seeds must be an integer >= 1 (GA/DRL seeds 0..SEEDS-1), got {args.seeds}")
    if args.retries < 0:
        raise ConfigError(f"--retries must be an integer >= 0, got {args.retries}")
    sweeps = _sweeps(args)
    panels = panels_of(sweeps, tuple(args.panels or ()))
    plans = [(sweep, _options(args, sweep, panels[sweep.name])) for sweep in sweeps]
    cases = {}
    try:
        for sweep, options in plans:
            cases[sweep.name] = build_cases(sweep, options)  # raises when the options select no case
            for case in cases[sweep.name]:
                try:  # a bad scenario value or solver setting fails here, before any solve
                    case.scenario()
                    make_config(case.algorithm, case.config, case.seed)
                except SkycacheError as exc:
                    raise type(exc)(f"case {case.label}: {exc}") from None
    except ConfigError as exc:  # the option typed where a flag set the value (a sweep file's key stays)
        raise name_the_flags(exc, args, only_given=True) from None
    if args.dry_run:
        return _dry_run(args, plans, cases)
    failed = 0
    with make_executor(args.jobs, args.cluster) as executor:
        store = ResultStore(args.results)
        try:
            for sweep, options in plans:
                log = run_experiment(
                    sweep,
                    options,
                    store,
                    retry_failed=args.retry_failed,
                    rerun_stale=args.rerun_stale,
                    reuse=not args.no_reuse,
                    show_progress=not args.quiet,
                    executor=executor,
                    ga_batch=args.ga_batch,
                    retries=args.retries,
                    warm_start=args.warm_start,
                )
                failed += len(log.failed)
                warm = f" ({len(log.warm)} of them warm-started)" if log.warm else ""
                print(
                    f"{sweep.name}: {log.total} cases{warm}: {len(log.solved)} solved, {len(log.reused)} "
                    f"reused, {len(log.skipped)} already stored, {len(log.claimed)} running in another "
                    f"process, {len(log.failed)} failed ({log.seconds:.1f} s) -> {args.results}"
                )
        finally:
            store.close()
    if failed:
        print(
            f"skycache: {failed} case{'s' * (failed > 1)} failed (stored with their errors; "
            "`skycache report` lists them, --retry-failed runs them again)",
            file=sys.stderr,
        )
        return FAILED_EXIT
    return 0


def _sweeps(args: argparse.Namespace) -> list:
    """The sweeps this command runs: the paper's (one or all) or the sweep file's."""
    from skycache.bench.harness.experiments import EXPERIMENTS, paper_sweep
    from skycache.bench.harness.sweep_file import load_sweep

    if args.experiment == SWEEP:
        if not args.sweep_file:
            raise ConfigError("skycache bench sweep needs a sweep file: skycache bench sweep FILE.toml")
        return [load_sweep(args.sweep_file)]
    if args.sweep_file:
        raise ConfigError(f"a sweep file goes with 'skycache bench sweep FILE', not with {args.experiment!r}")
    return [paper_sweep(name) for name in (EXPERIMENTS if args.experiment == ALL else (args.experiment,))]


def _options(args: argparse.Namespace, sweep, panels: tuple[str, ...]):
    """The harness :class:`~bench.harness.experiments.Options` for one sweep of this command."""
    from skycache.bench.harness.experiments import Options
    from skycache.bench.harness.solve_case import available_algorithms
    from skycache.scenario import Scenario
    from skycache.solvers import get_solver

    for name in args.algorithms or ():
        get_solver(name)  # an unknown name is an error listing the registered solvers
    listed = tuple(dict.fromkeys(a for p in sweep.panels for a in p.algorithms))
    wanted = tuple(a for a in listed if not args.algorithms or a in args.algorithms)
    algorithms = available_algorithms(wanted)
    missing = [a for a in wanted if a not in algorithms and get_solver(a).extra is None]
    if missing and args.algorithms:
        raise BackendUnavailableError(
            f"solver {missing[0]!r} is not installed; available: {', '.join(algorithms)}"
        )
    base, preset = None, args.preset
    if args.scenario:
        base, preset = Scenario.from_toml(args.scenario).to_dict(), f"file {Path(args.scenario).name}"
    return Options(
        quick=args.quick,
        targets=tuple(_targets(args, sweep)),
        preset=preset,
        base=base,
        scenario_overrides=dict(parse_override(t) for t in args.overrides),
        seeds=args.seeds,
        config=solver_settings(args),
        panels=panels,
        max_points=args.max_points,
        algorithms=algorithms,
        T_values=tuple(args.T_values or ()),
    )


def _targets(args: argparse.Namespace, sweep) -> list[tuple[str, str]]:
    """(backend, device) pairs: the ones asked for (checked), else the sweep's default."""
    from skycache.bench.harness.solve_case import available_targets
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
    if sweep.default_targets not in ("available", "available-cuda"):
        backend, device = sweep.default_targets.split("/")
        return [(backend, device)]
    pairs = available_targets()
    if sweep.default_targets == "available-cuda" and any(d == "cuda" for _, d in pairs):
        pairs = [(b, d) for b, d in pairs if d == "cuda"]
    return pairs


def _dry_run(args: argparse.Namespace, plans: list, cases: dict) -> int:
    """Print the cases of every sweep, which are stored, and the estimate; write nothing."""
    from skycache.bench.harness.fingerprint import source_fingerprint
    from skycache.bench.harness.preview import plan_lines, stored_timings
    from skycache.bench.harness.store import ResultStore
    from skycache.bench.harness.warm_start import warm_enabled

    store = ResultStore(args.results, create=False) if Path(args.results).is_file() else None
    try:
        timings = stored_timings(store)
        workers = args.jobs or _local_workers(args.cluster)
        for sweep, _ in plans:
            todo = cases[sweep.name]
            warm = sum(warm_enabled(c, sweep, args.warm_start) for c in todo)
            sources = {(c.algorithm, c.backend): source_fingerprint(c.algorithm, c.backend) for c in todo}
            stored = (
                store.finished_keys(sweep.name, not args.retry_failed, sources if args.rerun_stale else None)
                if store is not None
                else set()
            )
            print("\n".join(plan_lines(sweep.name, todo, stored, timings, workers, warm)))
    finally:
        if store is not None:
            store.close()
    return 0


def _local_workers(cluster: str | None) -> int | None:
    if cluster and cluster.startswith("local:") and cluster[6:].isdigit():
        return int(cluster[6:])
    return None


def _split(values: list[str] | None) -> list[str]:
    return [v.strip() for item in values or () for v in item.split(",") if v.strip()]
