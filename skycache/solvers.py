"""The one table of solvers, used by ``skycache solve`` and by the benchmark harness.

Every solver package (``skycache.ga``, ``skycache.bcd``, ``skycache.nlp``, ``skycache.drl``) exposes the same face,
``solve(scheme, config, backend, device, progress) -> SolveResult`` and a config dataclass (the
command line generates its flags from the config's fields); the portfolio ``best``
(:mod:`skycache.portfolio`) has the same face and combines them. :data:`SOLVERS` names them;
nothing here imports a solver until it is asked for, so listing the table, building the
``skycache solve`` parser or reading a config's defaults needs neither cvxpy nor torch.

:func:`solve` is the one place where every solver's result gets its certificate (the relaxation
upper bound of ``kernels/bound.py`` and the gap, throughput / bound) and, on request, the NLP
polish (:func:`polish_result`).

>>> from skycache.solvers import get_solver, solve                     # doctest: +SKIP
>>> solve("bcd", make_scheme(Scenario.preset("reference"), "com"), polish=True)    # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from skycache.arguments import require
from skycache.errors import BackendUnavailableError, ConfigError, ConfigTypeError, SolveInterrupted
from skycache.interrupt import INTERRUPTED
from skycache.kernels.bound import scheme_bound
from skycache.progress import ProgressCallback, begin_stage
from skycache.result import SolveResult
from skycache.schemes import Scheme
from skycache.solution import Solution
from skycache.solver_warnings import captured_warnings, merge, summarise


@dataclass(frozen=True)
class SolverEntry:
    """One registered solver.

    Attributes
    ----------
    name : str            what ``skycache solve --algo`` and the harness call it ("ga")
    package : str         the module with the solve face ("skycache.ga")
    config_class : str    its config dataclass, an attribute of ``package`` ("GAConfig")
    description : str     one line for ``--help`` and reports
    extra : str | None    the pip extra its dependencies come with ("drl"), None when always installed
    polished : bool       its result is already an NLP local optimum, so ``solve(polish=True)`` leaves it as is
    uses : tuple[str, ...]  the solver packages a composite solver runs (its results depend on their code)
    takes_starts : bool   its ``solve`` accepts ``starts`` (start points, e.g. a neighbouring sweep point's solution)
    backends : tuple[str, ...]  the kernels backends it computes with, the one ``--backend auto`` picks first
                          without a stored probe (:func:`skycache.cli.common.resolve_target`)
    devices : tuple[str, ...]  the devices it computes on (a backend's own devices narrow them further)
    preflight : str | None  ``"module:function"``, ``function(scheme, config)``: the check its launch makes
                          before any allocation (the GA's memory guard), which a caller may run earlier (the CLI
                          does, before it creates a run folder); raises ConfigError
    model_files : tuple[tuple[str, str], ...]  (agent, file name) of the trained model a solve saves
                          (``config.model_path``), by the config's ``agent``: the run folder's artifact
                          beside the solution
    estimate : str | None  ``"module:function"``, ``function(scheme, config, backend)``: the line ``solve
                          --dry-run`` prints of the run's estimated time and memory (its cost model or memory
                          guard); None: the solver has no cost model
    """

    name: str
    package: str
    config_class: str
    description: str
    extra: str | None = None
    polished: bool = False
    uses: tuple[str, ...] = ()
    takes_starts: bool = False
    backends: tuple[str, ...] = ("numpy", "warp", "taichi")
    devices: tuple[str, ...] = ("cpu", "cuda")
    preflight: str | None = None
    model_files: tuple[tuple[str, str], ...] = ()
    estimate: str | None = None

    def sources(self) -> tuple[str, ...]:
        """The packages whose code decides this solver's numbers: its own, or those it runs."""
        return self.uses or (self.package,)

    def module(self) -> ModuleType:
        """The solver package (importing it imports no heavy dependency)."""
        return importlib.import_module(self.package)

    def config_type(self) -> type:
        """The config dataclass."""
        return getattr(self.module(), self.config_class)

    def solve_function(self) -> Any:
        """The package's ``solve``; imports the solver and its dependencies (cvxpy, torch, ...).

        Raises
        ------
        BackendUnavailableError
            a dependency is missing (the message names the pip extra that installs it).
        """
        try:
            return self.module().solve
        except ImportError as exc:
            hint = f": pip install 'skycache[{self.extra}]'" if self.extra else ""
            raise BackendUnavailableError(f"solver {self.name!r} cannot be imported ({exc}){hint}") from None

    def check_before_launch(self, scheme: Scheme, config: Any) -> None:
        """Run the :attr:`preflight` check of a solve of ``scheme`` with ``config`` (nothing without one)."""
        if self.preflight is not None:
            module, function = self.preflight.split(":")
            getattr(importlib.import_module(module), function)(scheme, config)

    def estimate_line(self, scheme: Scheme, config: Any, backend: str) -> str:
        """The :attr:`estimate` line of a solve of ``scheme`` with ``config`` on ``backend``."""
        if self.estimate is None:
            return f"estimate: solver {self.name} has no cost model (time and memory not estimated)"
        module, function = self.estimate.split(":")
        return getattr(importlib.import_module(module), function)(scheme, config, backend)

    def model_file(self, config: Any) -> str | None:
        """The file name of the trained model a solve with ``config`` saves (:attr:`model_files`); None for none."""
        return dict(self.model_files).get(getattr(config, "agent", None))

    def make_config(self, settings: dict[str, Any] | None = None) -> Any:
        """The config with its defaults and ``settings`` (lists become tuples, as in JSON/TOML files).

        Raises
        ------
        ConfigError
            ``settings`` names an option the config does not have, or a value is out of range.
        """
        cls = self.config_type()
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(settings or {}) - set(names))
        if unknown:
            raise ConfigError(
                f"{self.config_class} has no option {unknown[0]!r}; options: {', '.join(names)}"
            )
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in (settings or {}).items()})


GA_BACKENDS = ("warp", "taichi", "numpy")
"""The GA's order (and the portfolio's, whose GA stage runs on the call's backend): it evolves whole
populations per launch: Warp, then Taichi, as measured on the project's 2-core CPU (``best`` 39-43 s
on Warp, 56 s on Taichi; docs/ga.md, Performance), although Taichi's fitness kernel alone can be the
faster of the two: the whole generation decides, which is what ``skycache backends --probe`` measures.
The BCD and the DRL evaluate one solution at a time, where the float64 numpy reference has no launch
overhead (numpy first). The NLP computes with CasADi on the CPU; its backend only labels the result,
so only numpy is honest."""

SOLVERS: dict[str, SolverEntry] = {
    entry.name: entry
    for entry in (
        SolverEntry(
            "bcd",
            "skycache.bcd",
            "BCDConfig",
            "block coordinate descent (Algorithm 1) with cvxpy subproblems",
            takes_starts=True,
            preflight="skycache.bcd.limits:preflight",
            estimate="skycache.bcd.limits:estimate_line",
        ),
        SolverEntry(
            "ga",
            "skycache.ga",
            "GAConfig",
            "genetic algorithm of Section IV on numpy, Warp or Taichi engines",
            backends=GA_BACKENDS,
            preflight="skycache.ga.limits:preflight",
            estimate="skycache.ga.limits:estimate_line",
        ),
        SolverEntry(
            "nlp",
            "skycache.nlp",
            "NLPConfig",
            "direct NLP of P1: multi-start IPOPT (CasADi) and the exact LP for tau",
            polished=True,
            takes_starts=True,
            backends=("numpy",),
            devices=("cpu",),
            estimate="skycache.nlp.estimate:estimate_line",
        ),
        SolverEntry(
            "drl",
            "skycache.drl",
            "DRLConfig",
            "DDPG baseline (lean torch DDPG, Stable-Baselines3 optional) on a Gymnasium model of P1",
            extra="drl",
            model_files=(("lean", "drl_model.pt"), ("sb3", "drl_model.zip")),
        ),
        SolverEntry(
            "best",
            "skycache.portfolio",
            "PortfolioConfig",
            "portfolio: a GA (Warp, Taichi) or BCD (numpy) seed, polished, and a multi-start NLP; best per UAV",
            polished=True,
            uses=("skycache.ga", "skycache.bcd", "skycache.nlp"),
            backends=GA_BACKENDS,
            estimate="skycache.portfolio:estimate_line",
        ),
    )
}
"""Registered solvers by name."""


def get_solver(name: str) -> SolverEntry:
    """The entry of solver ``name``; an unknown name raises :class:`ConfigError` listing the registered ones."""
    if not isinstance(name, str) or name not in SOLVERS:
        raise ConfigError(f"unknown solver {name!r}; available solvers: {', '.join(SOLVERS)}")
    return SOLVERS[name]


def available_solvers(candidates: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """Those of ``candidates`` (default: every registered solver) whose ``solve`` imports here.

    Importing is the only honest check (DRL needs torch, which an installation may lack); it is
    done only for the candidates asked about.
    """
    found = []
    for name in candidates if candidates is not None else tuple(SOLVERS):
        try:
            get_solver(name).solve_function()
        except BackendUnavailableError:
            continue
        found.append(name)
    return tuple(found)


def solve(
    algorithm: str,
    scheme: Scheme,
    config: Any = None,
    backend: str = "numpy",
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    *,
    certify: bool = True,
    reach: bool = False,
    polish: bool = False,
    starts: Sequence[Solution] = (),
) -> SolveResult:
    """Run solver ``algorithm`` on the applied ``scheme``: ``<package>.solve(scheme, config, backend, device, progress)``.

    ``config`` None means the solver's defaults; any other value must be its config class.
    The warnings the solve raises are captured into ``result.warnings`` (:mod:`skycache.solver_warnings`),
    not shown. ``polish`` refines the result by the NLP (:func:`polish_result`; solvers whose result is already
    an NLP local optimum, ``nlp`` and ``best``, are left as they are). ``certify`` attaches the
    relaxation bound and the gap (:func:`attach_bound`, with ``reach``). ``starts`` are further
    start points for a solver that takes them (:attr:`SolverEntry.takes_starts`: BCD, NLP), e.g. the
    solution of a neighbouring sweep point; each is repaired or discarded by the solver.

    Raises
    ------
    ConfigError
        unknown ``algorithm``, ``config`` of another class, or ``starts`` for a solver without them.
    BackendUnavailableError
        the solver's dependencies are not installed.
    """
    entry = get_solver(algorithm)
    require(scheme, Scheme, "scheme")
    for i, start in enumerate(starts):
        require(start, Solution, f"starts[{i}]")
    if starts and not entry.takes_starts:
        takers = ", ".join(s.name for s in SOLVERS.values() if s.takes_starts)
        raise ConfigError(f"solver {algorithm!r} takes no start points; solvers that do: {takers}")
    cls = entry.config_type()
    if config is None:
        config = cls()
    elif not isinstance(config, cls):
        raise ConfigTypeError(
            f"solver {algorithm!r} takes a {entry.config_class}, got {type(config).__name__}"
        )
    extra = {"starts": tuple(starts)} if starts else {}
    with captured_warnings() as caught:
        result = entry.solve_function()(scheme, config, backend, device, progress, **extra)
        if polish and not entry.polished:
            begin_stage(progress, "polish", "UAVs")
            result = polish_result(result, scheme, progress)
    result = dataclasses.replace(result, warnings=merge([result.warnings, summarise(caught)]))
    return attach_bound(result, scheme, reach) if certify else result


def attach_bound(result: SolveResult, scheme: Scheme, reach: bool = False) -> SolveResult:
    """``result`` with its certificate: ``bound``, ``uav_bounds`` and ``info["certificate"]``.

    The bound is :func:`skycache.kernels.bound.scheme_bound` of ``scheme`` (the scheme ``result``
    solved): the cell-DP bound, computed once per scheme and ``reach`` in this process and kept in
    the on-disk bound cache, so a repeated solve of the same scenario reads it back (milliseconds;
    computing it takes 0.2-4.3 s of CPU per ``figures`` point, about 0.7-1.4 s for the reference
    preset at T = 20 s, M = 2; docs/bound.md). ``info["certificate"]`` =
    ``{"bound_mbit": per-UAV list, "reach", "seconds"}`` keeps it with the result's JSON record
    (the harness stores ``info``).
    """
    t0 = time.perf_counter()
    uav = np.array(_scheme_bound(scheme, reach))
    certificate = {"bound_mbit": (uav / 1e6).tolist(), "reach": reach, "seconds": time.perf_counter() - t0}
    return dataclasses.replace(
        result, bound=float(uav.sum()), uav_bounds=uav, info={**result.info, "certificate": certificate}
    )


@functools.lru_cache(maxsize=64)
def _scheme_bound(scheme: Scheme, reach: bool) -> tuple[float, ...]:
    """:func:`scheme_bound` [bit] per UAV, cached (a scheme is a frozen, hashable value)."""
    return tuple(float(b) for b in scheme_bound(scheme, reach=reach))


def polish_result(
    result: SolveResult, scheme: Scheme, progress: ProgressCallback | None = None
) -> SolveResult:
    """``result`` refined by :func:`skycache.nlp.polish` (tau LP, then IPOPT from there), never worse.

    The polished point replaces the solver's only when the float64 reference finds it feasible and
    it is better (more throughput, or the solver's point is infeasible). The result keeps the
    solver's algorithm, settings, status and iterations; ``history`` gains the polished total,
    ``timings`` a ``polish`` entry (included in ``total``), and ``info`` records both:
    ``info["raw"]`` = the solver's own ``{"total_throughput_mbit", "throughput_mbit", "feasible",
    "time_s"}``, ``info["polish"]`` = ``{"accepted", "gain_mbit", "seconds", "status", "iterations"}``.
    """
    from skycache.nlp import NLPConfig, polish

    t0 = time.perf_counter()
    try:
        polished = polish(scheme, result.solution, NLPConfig(), result.backend, result.device, progress)
        stopped = False
    except SolveInterrupted as exc:  # Ctrl-C while polishing: the solver's result, polished as far as it got
        polished, stopped = (exc.results[0] if exc.results else None), True
    if polished is None:
        raise SolveInterrupted(
            "interrupted before the polish finished a UAV", [dataclasses.replace(result, status=INTERRUPTED)]
        ) from None
    combined = _with_polish(result, polished, time.perf_counter() - t0)
    if stopped:
        raise SolveInterrupted(
            "interrupted while polishing", [dataclasses.replace(combined, status=INTERRUPTED)]
        ) from None
    return combined


def _with_polish(result: SolveResult, polished: SolveResult, seconds: float) -> SolveResult:
    """``result`` with ``polished`` in its place where that is feasible and better; both recorded in ``info``."""
    raw_feasible = bool(np.all(result.evaluation.feasible))
    gain = polished.total_throughput - result.total_throughput
    accepted = bool(np.all(polished.evaluation.feasible)) and (gain > 0.0 or not raw_feasible)
    info = {
        **result.info,
        "raw": {
            "total_throughput_mbit": result.total_throughput / 1e6,
            "throughput_mbit": (result.throughput / 1e6).tolist(),
            "feasible": raw_feasible,
            "time_s": result.timings.get("total"),
        },
        "polish": {
            "accepted": accepted,
            "gain_mbit": gain / 1e6 if accepted else 0.0,
            "seconds": seconds,
            "status": polished.status,
            "iterations": polished.iterations,
        },
    }
    timings = {**result.timings, "polish": seconds}
    if "total" in timings:
        timings["total"] += seconds
    if not accepted:
        return dataclasses.replace(result, timings=timings, info=info)
    return dataclasses.replace(
        result,
        solution=polished.solution,
        evaluation=polished.evaluation,
        history=np.append(np.asarray(result.history, dtype=float), polished.total_throughput),
        evaluations=result.evaluations + polished.evaluations,
        timings=timings,
        info=info,
    )
