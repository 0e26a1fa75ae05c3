"""The harness's experiments: a sweep (:mod:`skycache.bench.harness.sweep_file`) expanded into :class:`Case` s.

The paper's experiments are sweep files shipped with skycache (``skycache/bench/sweeps/``):

==============  ==========================================================================
``gpu-table``   BCD and GA total time at T = 20, 30, 40 (M = 2) on every backend/device given
                (default: every one available) -- the paper's "with/without GPU" table
``uav-table``   BCD and GA at T = 20 for M = 2, 4, 6, 7, 10; UAVs beyond the paper's two are
                placed by :func:`skycache.scenario.extended_endpoints`
``algorithms``  throughput, time, iterations/generations of BCD, GA (and DRL when the ``drl``
                package is importable) for T = 20..50, plus the tau-cap ablation: BCD with
                ``tau_bounds = (0, 1)`` and the GA with ``tau_max = 0.9``
``figures``     the series of the paper's figures: throughput vs T, S, P_WPT and c_r for the
                schemes Com / 3D+OP / 2D+2UAV (solved by BCD) and for BCD vs GA
``scaling``     not the paper's (:data:`EXTRA_EXPERIMENTS`): NLP, BCD, GA and ``best`` at T = 20,
                50, 100, 200 (M = 2) and M = 2, 4, 8 (T = 20): time, CPU, peak memory, throughput,
                shortfall to the bound, and the fitted exponent of time against N
==============  ==========================================================================

A user's sweep file expands by the same rules (:func:`build_cases`). ``--quick`` keeps the
structure but shrinks every case: T is replaced by :data:`QUICK_T` (S scaled by the same factor,
so the demand per second is unchanged), each axis keeps its ``quick`` values or its first
:data:`QUICK_POINTS`, and the solvers run a few iterations/generations (:data:`QUICK_CONFIG`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
from dataclasses import dataclass, field
from typing import Any

from skycache.bench.harness.sweep_file import UNIT_AXES, Axis, Panel, Sweep, SweepError, shipped_sweep
from skycache.errors import SkycacheError
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE
from skycache.solvers import get_solver

EXPERIMENTS = ("gpu-table", "uav-table", "algorithms", "figures")
"""The paper's experiments, in the order ``skycache bench all`` runs them (each a shipped sweep file)."""
EXTRA_EXPERIMENTS = ("scaling",)
"""Shipped sweeps beyond the paper's, run by name (``skycache bench scaling``) but not by ``all``:
``scaling`` (issue 24) takes hours at T = 200 s on a 2-core CPU."""
QUICK_T = (5.0, 6.0)
"""Horizons [s] that replace the published ones in ``--quick`` (position by position)."""
QUICK_POINTS = 2
QUICK_CONFIG: dict[str, dict[str, Any]] = {
    "ga": {"population": 16, "max_generations": 12},
    "bcd": {"max_outer": 1, "max_inner": 2, "workers": 1},
    "drl": {"episodes": 2, "net_arch": [16, 16]},
}
"""Solver settings of ``--quick`` (everything else: the solver's defaults, i.e. the paper's)."""
SCHEME_LABELS = {"com": "Com", "3d-op": "3D+OP", "2d-2uav": "2D+2UAV"}


class ExperimentError(SkycacheError, ValueError):
    """Unknown experiment or panel, or options that select no case."""


@dataclass(frozen=True)
class Figure:
    """One figure of the paper as the report needs it: the swept column of ``published.toml``,
    the fixed settings and the curves (published column -> (algorithm, scheme))."""

    name: str
    x_key: str
    x_label: str
    fixed: dict[str, Any]
    curves: dict[str, tuple[str, str]]
    H: float = DEFAULT_ALTITUDE


def _figures() -> dict[str, Figure]:
    return {
        p.name: Figure(p.name, p.grid[0].name, p.x_label, p.fixed, p.curves, p.H)
        for p in shipped_sweep("figures").panels
    }


FIGURES: dict[str, Figure] = _figures()
"""The paper's figures, from the panels of ``sweeps/figures.toml``."""
ABLATION: dict[str, tuple[str, dict[str, Any]]] = {
    v.algorithm: (v.name, v.config) for v in shipped_sweep("algorithms").panel("table_algorithms").variants
}
"""The tau-cap ablation of the ``algorithms`` experiment: algorithm -> (variant name, its settings)."""


@dataclass(frozen=True)
class Options:
    """What a harness run covers, on top of its sweep.

    ``targets`` are (backend, device) pairs: every pair, or the first one, as the sweep says.
    ``preset`` (None: the sweep's, else ``reference``), or the scenario file's values ``base``
    (``preset`` then only labels them), is the scenario every case starts from;
    ``scenario_overrides`` (``--set``) change it for every case. ``config`` holds solver settings
    per algorithm for every case (recorded in each case, so the report shows them). ``panels``
    restricts sweeps to some of their panels, ``max_points`` thins each axis to that many evenly
    spaced values (ends kept), ``algorithms`` restricts the solvers (None: the sweep's), ``seeds``
    (None: the sweep's, else 1) is the number of seeds 0.. of solvers that take one, and
    ``T_values`` replace the horizons of panels with ``replace_T``.
    """

    quick: bool = False
    targets: tuple[tuple[str, str], ...] = (("numpy", "cpu"),)
    preset: str | None = None
    base: dict[str, Any] | None = None
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    seeds: int | None = None
    config: dict[str, dict[str, Any]] = field(default_factory=dict)
    panels: tuple[str, ...] = ()
    max_points: int | None = None
    algorithms: tuple[str, ...] | None = None
    T_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class Case:
    """One solver run of an experiment (plain values: it pickles, so workers can receive it).

    ``panel`` names the table or figure it belongs to, ``x_name``/``x`` its position there (the
    first axis of its grid); ``overrides`` are the scenario parameters set on top of ``preset``
    (or of the scenario-file values ``base``); ``config`` the solver settings on top of the
    solver's defaults. ``point`` (every axis value, for the label) and ``timed`` (its time is a
    measurement: never solved in a batch) do not enter the case's identity.
    """

    experiment: str
    mode: str
    panel: str
    x_name: str
    x: float
    algorithm: str
    variant: str
    scheme: str
    H: float
    preset: str
    overrides: dict[str, Any]
    config: dict[str, Any]
    backend: str
    device: str
    seed: int
    base: dict[str, Any] | None = None
    point: tuple[tuple[str, float], ...] = ()
    timed: bool = False

    def scenario(self) -> Scenario:
        """The scenario before the scheme is applied (built once per case object)."""
        return self._scenario

    @functools.cached_property
    def _scenario(self) -> Scenario:
        if self.base is not None:
            return Scenario.from_dict(self.base).replace(**self.overrides)
        return Scenario.preset(self.preset, **self.overrides)

    def params(self) -> dict[str, Any]:
        """The case's parameters as stored (JSON-ready)."""
        params = {
            "panel": self.panel,
            "x_name": self.x_name,
            "x": self.x,
            "variant": self.variant,
            "scheme": self.scheme,
            "H": self.H,
            "preset": self.preset,
            "overrides": self.overrides,
            "config": self.config,
        }
        if self.base is not None:
            params["base"] = self.base
        return params

    def solve_identity(self) -> dict[str, Any]:
        """Everything that determines the solve's outcome (used to reuse a solve across experiments)."""
        return {
            "scenario": self.scenario().to_dict(),
            "scheme": self.scheme,
            "H": self.H if self.scheme == "2d-2uav" else None,
            "algorithm": self.algorithm,
            "config": self.config,
            "backend": self.backend,
            "device": self.device,
            "seed": self.seed,
        }

    @functools.cached_property
    def solve_key(self) -> str:
        return _digest(self.solve_identity())

    @functools.cached_property
    def key(self) -> str:
        """The case's identity inside its experiment."""
        return _digest(
            {
                "experiment": self.experiment,
                "mode": self.mode,
                **self.params(),
                "algorithm": self.algorithm,
                "backend": self.backend,
                "device": self.device,
                "seed": self.seed,
            }
        )

    @property
    def label(self) -> str:
        """Short human description, e.g. ``gpu-table table_gpu T=20 ga numpy/cpu seed 0``."""
        variant = "" if self.variant == "default" else f" [{self.variant}]"
        scheme = "" if self.scheme == "com" else f" {SCHEME_LABELS[self.scheme]}"
        point = self.point if len(self.point) > 1 else ((self.x_name, self.x),) if self.x_name else ()
        where = "".join(f" {name}={value:g}" for name, value in point)
        return (
            f"{self.experiment} {self.panel}{where} {self.algorithm}{variant}{scheme} "
            f"{self.backend}/{self.device} seed {self.seed}"
        )


def paper_sweep(experiment: str) -> Sweep:
    """The shipped sweep of one of the paper's :data:`EXPERIMENTS` or of :data:`EXTRA_EXPERIMENTS`."""
    if experiment not in (*EXPERIMENTS, *EXTRA_EXPERIMENTS):
        raise ExperimentError(
            f"unknown experiment {experiment!r}; available: {', '.join((*EXPERIMENTS, *EXTRA_EXPERIMENTS))}"
        )
    return shipped_sweep(experiment)


def build_cases(experiment: str | Sweep, options: Options) -> list[Case]:
    """Every case of a sweep (or of one of the paper's :data:`EXPERIMENTS`) under ``options``, in run
    order: targets, panels, grid points (first axis outermost), runs (algorithms x schemes, then
    the variants), seeds.

    Every point's scenario and every solver setting is built once here, so a bad value is a
    one-line error naming the sweep file, its table and key before anything runs.
    """
    sweep = paper_sweep(experiment) if isinstance(experiment, str) else experiment
    if not options.targets:
        raise ExperimentError("no backend/device to run on; give --backend and --device")
    targets = options.targets if sweep.targets == "all" else options.targets[:1]
    panels = selected_panels(sweep, options.panels)
    cases = [
        case
        for backend, device in targets
        for panel in panels
        for case in _panel_cases(sweep, panel, options, backend, device)
    ]
    if not cases:
        raise ExperimentError(f"experiment {sweep.name!r}: the options select no case")
    return cases


def selected_panels(sweep: Sweep, names: tuple[str, ...]) -> tuple[Panel, ...]:
    """The panels of ``sweep`` named in ``names`` (all of them when ``names`` is empty)."""
    known = [p.name for p in sweep.panels]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ExperimentError(
            f"unknown panel {unknown[0]!r} of sweep {sweep.name!r}; panels: {', '.join(known)}"
        )
    return tuple(p for p in sweep.panels if not names or p.name in names)


def panels_of(sweeps: list[Sweep], names: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """``names`` split by sweep (a sweep none of whose panels is named runs whole); every name must be
    a panel of one of ``sweeps``."""
    known = [p.name for s in sweeps for p in s.panels]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ExperimentError(f"unknown panel {unknown[0]!r}; available: {', '.join(known)}")
    return {s.name: tuple(n for n in names if n in {p.name for p in s.panels}) for s in sweeps}


# ---------------------------------------------------------------------- one panel
def _panel_cases(sweep: Sweep, panel: Panel, opt: Options, backend: str, device: str) -> list[Case]:
    base = _base(sweep, panel, opt)
    cases = []
    runs = [(*run, _seeds(panel, opt, run[0], run[3])) for run in _runs(sweep, panel, opt)]
    for x_name, x, point, overrides in _points(sweep, panel, opt, base):
        for algo, variant, scheme, config, seeds in runs:
            cases += [
                Case(
                    experiment=sweep.name,
                    mode="quick" if opt.quick else "full",
                    panel=panel.name,
                    x_name=x_name,
                    x=x,
                    algorithm=algo,
                    variant=variant,
                    scheme=scheme,
                    H=panel.H,
                    preset=_preset_name(sweep, opt),
                    overrides=overrides,
                    config=config,
                    backend=backend,
                    device=device,
                    seed=seed,
                    base=opt.base,
                    point=point,
                    timed=panel.timed,
                )
                for seed in seeds
            ]
    return cases


def _preset_name(sweep: Sweep, opt: Options) -> str:
    """The command's preset (or scenario-file label), else the sweep's, else ``reference``."""
    return opt.preset or sweep.preset or "reference"


def _base(sweep: Sweep, panel: Panel, opt: Options) -> Scenario:
    """The scenario every point of ``panel`` starts from: preset or scenario file, ``--set``, ``fixed``."""
    clash = sorted(set(opt.scenario_overrides) & ({a.field for a in panel.grid} | set(panel.fixed)))
    if clash:
        raise ExperimentError(
            f"--set {clash[0]} conflicts with sweep {sweep.name!r}, panel {panel.name!r}, which sets {clash[0]} itself"
        )
    try:
        start = (
            Scenario.from_dict(opt.base)
            if opt.base is not None
            else Scenario.preset(_preset_name(sweep, opt))
        )
        start = start.replace(**opt.scenario_overrides) if opt.scenario_overrides else start
    except SkycacheError as exc:
        raise ExperimentError(f"the base scenario of sweep {sweep.name!r}: {exc}") from None
    for T in opt.T_values if panel.replace_T else ():
        try:
            start.replace(T=T)
        except SkycacheError as exc:
            raise ExperimentError(f"--T {T:g}: {exc}") from None
    try:
        return start.replace(**panel.fixed) if panel.fixed else start
    except SkycacheError as exc:
        raise SweepError(f"sweep file {sweep.path!r}, panel {panel.name!r}, table [fixed]: {exc}") from None


def _axes(sweep: Sweep, panel: Panel, opt: Options, base: Scenario) -> list[tuple[Axis, tuple[Any, ...]]]:
    """Each axis with the values this run uses (quick, thinned or replaced by ``--T``), each checked."""
    out = []
    for axis in panel.grid:
        if axis.name == "T" and opt.T_values and panel.replace_T:
            values: tuple[Any, ...] = tuple(float(T) for T in opt.T_values)
        elif opt.quick:
            values = axis.quick if axis.quick is not None else axis.values[:QUICK_POINTS]
        elif opt.max_points is not None and panel.thin:
            values = _thin(axis.values, opt.max_points)
        else:
            values = axis.values
        for v in values:
            try:
                base.replace(**_setting(axis, v))
            except SkycacheError as exc:
                raise SweepError(
                    f"sweep file {sweep.path!r}, panel {panel.name!r}, table [grid], key {axis.name!r}: "
                    f"value {v!r}: {exc}"
                ) from None
        out.append((axis, values))
    return out


def _points(
    sweep: Sweep, panel: Panel, opt: Options, base: Scenario
) -> list[tuple[str, float, tuple[tuple[str, float], ...], dict[str, Any]]]:
    """(x_name, x, every axis value, scenario overrides) of every grid point, first axis outermost.

    ``--T`` (where the panel has ``replace_T``) sets T, without any other change: the T axis's
    values, or T itself where T is not swept. ``--quick`` (without ``--T``) replaces the i-th T of
    a T axis by ``QUICK_T[i]`` (else T by ``QUICK_T[0]``) and scales S by the same factor.
    """
    axes = _axes(sweep, panel, opt, base)
    replace_T = bool(opt.T_values) and panel.replace_T
    fixed = dict(panel.fixed)
    if replace_T and not any(a.name == "T" for a, _ in axes):
        fixed["T"] = float(opt.T_values[0])
    points = []
    for combo in itertools.product(*[list(enumerate(values)) for _, values in axes]):
        overrides = {**opt.scenario_overrides, **fixed}
        shown = []
        for (axis, _), (_, value) in zip(axes, combo, strict=True):
            overrides.update(_setting(axis, value))
            shown.append([axis.name, float(value)])
        if opt.quick and not replace_T:
            t_index = next(
                (i for (axis, _), (i, _) in zip(axes, combo, strict=True) if axis.name == "T"), None
            )
            overrides = _shrink(overrides, base, QUICK_T[min(t_index or 0, len(QUICK_T) - 1)])
            shown = [[n, overrides["T"] if n == "T" else v] for n, v in shown]
        x_name, x = (shown[0][0], shown[0][1]) if shown else ("", 0.0)
        points.append((x_name, x, tuple((n, v) for n, v in shown), overrides))
    return points


def _setting(axis: Axis, value: Any) -> dict[str, Any]:
    """The scenario override one axis value makes (unit axes converted to SI)."""
    if axis.name in UNIT_AXES:
        target, convert = UNIT_AXES[axis.name]
        return {target: convert(float(value))}
    return {axis.name: value}


def _shrink(overrides: dict[str, Any], base: Scenario, T_quick: float) -> dict[str, Any]:
    """Replace T by ``T_quick`` and scale S by the same factor (same demand per second)."""
    T_full = float(overrides.get("T", base.T))
    out = dict(overrides)
    out["T"] = T_quick
    out["S"] = float(overrides.get("S", base.S)) * T_quick / T_full
    return out


def _thin(xs: tuple[Any, ...], n: int) -> tuple[Any, ...]:
    """``n`` evenly spaced entries of ``xs`` (first and last kept); all of them when ``n >= len(xs)``."""
    if n < 2:
        raise ExperimentError(f"--max-points must be >= 2 (a sweep needs both ends), got {n}")
    if n >= len(xs):
        return xs
    return tuple(xs[round(i * (len(xs) - 1) / (n - 1))] for i in range(n))


def _runs(sweep: Sweep, panel: Panel, opt: Options) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(algorithm, variant, scheme, solver settings): the defaults of each selected algorithm under
    each scheme, then the variants of selected algorithms. Every setting is built once here: the
    sweep file's alone first (an error names its table), then with the command's."""
    chosen = [a for a in panel.algorithms if opt.algorithms is None or a in opt.algorithms]
    where = f"sweep file {sweep.path!r}, panel {panel.name!r}, table"
    for algo in chosen:
        _check(f"{where} [config], key {algo!r}", algo, panel.config.get(algo, {}))
    for v in panel.variants:
        if v.algorithm in chosen:
            _check(
                f"{where} [[variants]] {v.name!r}, key 'config'",
                v.algorithm,
                {**panel.config.get(v.algorithm, {}), **v.config},
            )
    runs = [(a, "default", s, {}) for a in chosen for s in panel.schemes]
    runs += [
        (v.algorithm, v.name, s, v.config)
        for v in panel.variants
        if v.algorithm in chosen
        for s in panel.schemes
    ]
    out = []
    checked: set[str] = set()
    for algo, variant, scheme, extra in runs:
        config = _config(opt, panel, algo, extra)
        text = json.dumps([algo, config], sort_keys=True)
        if text not in checked:  # a setting that the solver rejects fails here, before any solve
            checked.add(text)
            get_solver(algo).make_config(config)
        out.append((algo, variant, scheme, config))
    return out


def _check(where: str, algo: str, settings: dict[str, Any]) -> None:
    try:
        get_solver(algo).make_config(settings)
    except SkycacheError as exc:
        raise SweepError(f"{where}: {exc}") from None


def _config(opt: Options, panel: Panel, algo: str, variant_config: dict[str, Any]) -> dict[str, Any]:
    """Solver settings of a case: quick sizes, the sweep's settings, the command line's, the variant's."""
    config: dict[str, Any] = dict(QUICK_CONFIG.get(algo, {})) if opt.quick else {}
    config.update(panel.config.get(algo, {}))
    config.update(opt.config.get(algo, {}))
    config.update(variant_config)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in sorted(config.items())}


def _seeds(panel: Panel, opt: Options, algo: str, config: dict[str, Any]) -> tuple[int, ...]:
    """A run whose seed cannot change its result runs once (seed 0); the others run seeds
    0..``opt.seeds``-1, else the panel's seeds, else seed 0."""
    if not _seed_matters(algo, config):
        return (0,)
    if opt.seeds is not None:
        return tuple(range(opt.seeds))
    return panel.seeds if panel.seeds is not None else (0,)


def _seed_matters(algo: str, config: dict[str, Any]) -> bool:
    """Whether the solver's settings draw random numbers: a ``seed`` option (BCD has none: it is
    deterministic), and, for the NLP, ``random_starts > 0`` (its other starts are deterministic)."""
    settings = get_solver(algo).make_config(config)
    if not any(f.name == "seed" for f in dataclasses.fields(settings)):
        return False
    return getattr(settings, "random_starts", 1) > 0


def _digest(payload: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]
