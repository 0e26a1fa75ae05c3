"""``skycache solve``: run a registered solver, write the solution, summary and (``--plot``) a figure.

Every option is checked, the backend resolved and the output folder made before any work
(:mod:`skycache.cli.run_folder`); a bad value is a one-line error with exit code 2. The solver
options are generated from the config dataclasses (:mod:`skycache.cli.config_flags`), only those
of the chosen solver are accepted. Progress goes to stderr; stdout carries the result lines only,
or, with ``--json``, one JSON document.

Ctrl-C (exit code 130): the solver stops at its next safe point and its best solution so far is
saved with ``status = "interrupted"``, evaluated by the reference like a finished one: the GA after
the generation chunk in flight, BCD before the next outer iteration (worker processes are ended;
their unfinished runs keep the start point), the NLP after the IPOPT solve in flight, DRL after the
training episode in flight (the current actor's greedy episode). A second Ctrl-C stops at once and
saves nothing (within an IPOPT solve, CasADi ends that solve instead, and the NLP saves its point
as after one Ctrl-C). A solver hands its best back by raising :class:`skycache.errors.SolveInterrupted`
carrying ``results`` (a list of its own :class:`SolveResult`); where none comes back (a second
Ctrl-C, or a portfolio interrupted in a stage, whose result is not the portfolio's), nothing is
saved and the message says so, with the best objective the progress reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from skycache.cli.common import (
    add_backend_options,
    add_scenario_options,
    add_scheme_options,
    feasibility_line,
    resolve_target,
    results_only_stdout,
    scheme_from_args,
)
from skycache.cli.config_flags import (
    ALIASES,
    add_config_flags,
    given_flags,
    name_the_flags,
    parse_value,
    settings_from_args,
)
from skycache.cli.run_folder import RunFolder, given_run_folder, new_run_folder, write_atomic_file
from skycache.errors import ConfigError, SolveInterrupted
from skycache.progress import ITERATION_UNITS, PROGRESS_UNITS, StageProgress, progress_bar
from skycache.provenance import finite_json
from skycache.result import SolveResult
from skycache.schemes import Scheme
from skycache.solver_warnings import describe
from skycache.solvers import SOLVERS, SolverEntry, attach_bound, get_solver, solve

INTERRUPTED = "interrupted"
INTERRUPTED_EXIT = 130
"""Exit code after Ctrl-C (128 + SIGINT, as a shell reports it)."""
NO_FEASIBLE_EXIT = 3
"""Exit code of a run that ends without a feasible point for every UAV (its files are written)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="optimise trajectories, DTS ratios and powers (GA, BCD, NLP, DRL, ...)",
        description="Run a solver on a scenario and write solution.npz/.json, scenario.toml and "
        "summary.json into a run folder.",
    )
    p.add_argument(
        "--algorithm",
        "--algo",
        choices=sorted(SOLVERS),
        default="ga",
        help="solver (default ga): " + "; ".join(f"{e.name}: {e.description}" for e in SOLVERS.values()),
    )
    add_scheme_options(p)
    p.add_argument(
        "--seed",
        metavar="INT",
        help="random seed of a solver that draws random numbers (default: the solver's, 0)",
    )
    p.add_argument(
        "--polish",
        action="store_true",
        help="refine the result by the NLP (exact LP for tau, then IPOPT); kept only where better",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="run folder (default: a new runs/<algorithm>-<scheme>-<YYYYmmdd-HHMMSS>-<suffix>)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace the run in an --out folder that holds one"
    )
    p.add_argument("--plot", action="store_true", help="also write trajectories.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print what would run and its estimated time and memory, then stop (solves nothing, writes nothing)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary as JSON on stdout (nothing else goes to stdout)",
    )
    add_scenario_options(p)
    add_backend_options(p)
    add_config_flags(p)
    p.epilog = "aliases: " + ", ".join(f"{a} = {t}" for a, t in ALIASES.items()) + ", --algo = --algorithm"
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Options -> config, scheme, backend, folder (every bad value fails here, before any work) -> solve -> files."""
    entry = get_solver(args.algorithm)
    config = config_from_args(entry, args)
    scheme = scheme_from_args(args)
    backend, device = resolve_target(entry.name, args.backend, args.device)
    try:
        entry.check_before_launch(scheme, config)  # the registry's pre-flight (GA: memory), before any folder
    except ConfigError as exc:
        raise name_the_flags(exc, args) from None
    if args.dry_run:
        from skycache.cli.dry_run import dry_run_lines

        print("\n".join(dry_run_lines(entry, scheme, config, backend, device)))
        return 0
    folder = (
        given_run_folder(args.out, args.overwrite) if args.out else new_run_folder(entry.name, args.scheme)
    )
    try:
        with results_only_stdout():
            result = run_solver(entry, scheme, config, backend, device, folder, args)
            paths = save(result, folder, args) if result is not None else None
    except BaseException:
        folder.discard()
        raise
    if result is None:
        folder.discard()
        return INTERRUPTED_EXIT
    report(result, folder, paths, args, backend_choice(args))
    if result.status == INTERRUPTED:
        print(
            f"skycache: interrupted after {work_text(result)}; the best solution so far is saved in "
            f"{folder.path} (status interrupted)",
            file=sys.stderr,
        )
        return INTERRUPTED_EXIT
    if not bool(np.all(result.evaluation.feasible)):
        print(
            f"skycache: no feasible point: the result in {folder.path} fails a constraint (status "
            f"{result.status}; the verdict names it); exit code {NO_FEASIBLE_EXIT}",
            file=sys.stderr,
        )
        return NO_FEASIBLE_EXIT
    return 0


def run_solver(
    entry: SolverEntry,
    scheme: Scheme,
    config,
    backend: str,
    device: str,
    folder: RunFolder,
    args: argparse.Namespace,
) -> SolveResult | None:
    """The solver's result; after Ctrl-C, the best so far where the solver hands it back (status
    "interrupted"), else None (and the message saying that nothing is saved)."""
    model = entry.model_file(config)
    if model is not None:
        config = dataclasses.replace(config, model_path=str(folder.path / model))
    report = StageProgress("", "steps")  # replaced by the drawn one below; read after Ctrl-C
    try:
        with progress_bar(
            f"{entry.name} {args.scheme} ({backend}/{device})",
            enabled=not args.quiet,
            unit=PROGRESS_UNITS.get(entry.name, "steps"),
        ) as report:
            return solve(entry.name, scheme, config, backend, device, report, polish=args.polish)
    except KeyboardInterrupt as exc:
        handed = exc.results if isinstance(exc, SolveInterrupted) else []
        partial = [r for r in handed if r.algorithm == entry.name]  # not a stage's (best)
        if partial:
            return attach_bound(partial[0], scheme)
        print(
            f"skycache: interrupted: solver {entry.name} handed back no solution, so nothing was "
            f"saved{_progress_note(report)}",
            file=sys.stderr,
        )
        return None


def config_from_args(entry: SolverEntry, args: argparse.Namespace):
    """The config of solver ``entry``: its defaults, the generated flags given and ``--seed``.

    Raises
    ------
    ConfigError
        a flag of another solver, ``--seed`` for a solver without one, or a bad value.
    """
    for flag in given_flags(args):
        owner = flag[2:].split("-", 1)[0]
        if owner != entry.name:
            raise ConfigError(
                f"{flag} is an option of solver {owner}; this run solves with {entry.name} "
                f"(--algorithm {entry.name})"
            )
    settings = settings_from_args(args).get(entry.name, {})
    if args.seed is not None:
        if "seed" not in {f.name for f in dataclasses.fields(entry.config_type())}:
            raise ConfigError(f"--seed: solver {entry.name} draws no random numbers and takes no seed")
        settings["seed"] = parse_value(int, args.seed, "--seed")
    try:
        return entry.make_config(settings)
    except ConfigError as exc:
        raise name_the_flags(exc, args) from None  # the option typed, not the dataclass field


def backend_choice(args: argparse.Namespace) -> str:
    """How the backend and device were chosen, for the summary line ("auto", or what was given)."""
    given = [f"--{name} {getattr(args, name)}" for name in ("backend", "device")]
    return ", ".join(given)


def save(result: SolveResult, folder: RunFolder, args: argparse.Namespace) -> dict[str, Path]:
    """Write the result (atomically) and, with ``--plot``, trajectories.png; with ``--overwrite``, delete
    an earlier run's files that this run did not write."""
    paths = result.save(folder.path)
    if args.plot:
        from skycache.plotting import plot_trajectories

        title = f"{result.algorithm.upper()} {result.scheme}, T = {result.scenario.T:g} s"
        paths["plot"] = write_atomic_file(
            folder.path / "trajectories.png",
            lambda tmp: plot_trajectories(
                result.scenario, result.solution, tmp, title, result.total_throughput
            ),
        )
    model = result.info.get("model_path")
    if model and Path(model).is_file():
        paths["model"] = Path(model)
    if args.overwrite:
        folder.remove_stale(paths.values())
    return paths


def report(
    result: SolveResult, folder: RunFolder, paths: dict[str, Path], args: argparse.Namespace, choice: str
) -> None:
    """The summary: JSON on stdout with ``--json``, else three lines ending with the feasibility verdict."""
    summary = result.summary()
    if args.json:
        print(
            finite_json(
                {
                    **summary,
                    "run_folder": str(folder.path),
                    "files": {k: str(p) for k, p in paths.items()},
                    "feasibility": feasibility_line(result.evaluation),
                }
            )
        )
        return
    warned = describe(result.warnings)
    print(
        f"{result.algorithm} on {result.backend}/{result.device} ({choice}), scheme {result.scheme}: total "
        f"throughput {summary['total_throughput_mbit']:.4f} Mbit (per UAV "
        f"{', '.join(f'{x:.3f}' for x in summary['throughput_mbit'])}){bound_text(result)}, "
        f"{work_text(result)}, status {result.status}, {result.timings.get('total', math.nan):.3f} s wall"
        + (f"; {warned}" if warned else "")
    )
    print(f"wrote {folder.path}: {', '.join(p.name for p in paths.values())}")
    print(feasibility_line(result.evaluation))


def bound_text(result: SolveResult) -> str:
    """``, bound 345.1740 Mbit: within 0.86 % of optimal (throughput / bound 0.991)``
    (:attr:`SolveResult.certified`); "" without a bound."""
    if result.bound is None:
        return ""
    return f", bound {result.bound / 1e6:.4f} Mbit: {result.certified} (throughput / bound {result.gap:.3f})"


def work_text(result: SolveResult) -> str:
    """The work done in the solver's own units (``8 outer BCD iterations``); per stage for the
    portfolio (``GA seed: 10000 generations, ...``), never a sum across units."""
    stages = result.info.get("stages") if result.algorithm == "best" else None
    if not isinstance(stages, dict):
        unit = ITERATION_UNITS.get(result.algorithm, "iterations")
        starts = f"{result.evaluations} starts, " if result.algorithm == "nlp" else ""
        return f"{starts}{result.iterations} {unit}"
    parts = []
    for name, stage in stages.items():
        seed, _, polished = name.partition("+")
        label = f"polish of the {seed.upper()} seed" if polished else STAGE_LABELS.get(name, name)
        nlp = stage.get("iterations_unit") == ITERATION_UNITS["nlp"]
        starts = f"{stage.get('evaluations')} starts, " if nlp and not polished else ""
        parts.append(
            f"{label}: {starts}{stage.get('iterations')} {stage.get('iterations_unit', 'iterations')}"
        )
    return "; ".join(parts)


STAGE_LABELS = {"ga": "GA seed", "bcd": "BCD seed", "nlp": "NLP"}
"""The portfolio's stage names (``info["stages"]``) as the summary line writes them."""


def _progress_note(report: StageProgress) -> str:
    if not report.done:
        return ""
    stage = f"{report.stage_name} " if report.stage_name else "step "
    return (
        f" (its progress had reached {stage}{report.done} of {report.total} {report.unit}, "
        f"best {report.best / 1e6:.4f} Mbit)"
    )
