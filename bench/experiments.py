"""The harness's named experiments, each a list of :class:`Case` s (one solver run each).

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
==============  ==========================================================================

Sweep values come from ``published.toml``; the fixed settings of each figure are the ones its
header states there (transcribed in :data:`FIGURES`). ``--quick`` keeps the structure but
shrinks every case: T is replaced by :data:`QUICK_T` (S scaled by the same factor, so the demand
per second is unchanged), sweeps keep their first :data:`QUICK_POINTS` values, M goes up to 3,
and the solvers run a few iterations/generations (:data:`QUICK_CONFIG`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from skycache.bench.published import published, series
from skycache.errors import SkycacheError
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE
from skycache.units import db_to_linear

EXPERIMENTS = ("gpu-table", "uav-table", "algorithms", "figures")
QUICK_T = (5.0, 6.0)
"""Horizons [s] that replace the published ones in ``--quick`` (position by position)."""
QUICK_POINTS = 2
QUICK_UAVS = (2, 3)
QUICK_CONFIG: dict[str, dict[str, Any]] = {
    "ga": {"population": 16, "max_generations": 12},
    "bcd": {"max_outer": 1, "max_inner": 2, "workers": 1},
    "drl": {"episodes": 2, "net_arch": [16, 16]},
}
"""Solver settings of ``--quick`` (everything else: the solver's defaults, i.e. the paper's)."""
ABLATION = {"bcd": ("tau-0-1", {"tau_bounds": (0.0, 1.0)}), "ga": ("tau-max-0.9", {"tau_max": 0.9})}
"""The tau-cap ablation of the ``algorithms`` experiment: variant name and configuration."""
SCHEME_LABELS = {"com": "Com", "3d-op": "3D+OP", "2d-2uav": "2D+2UAV"}


class ExperimentError(SkycacheError, ValueError):
    """Unknown experiment or figure panel, or options that select no case."""


@dataclass(frozen=True)
class Figure:
    """One figure of the paper: the swept parameter, the fixed settings and the curves.

    ``x_key`` is the column of ``published.toml`` holding the sweep; ``to_scenario`` turns one
    sweep value into scenario overrides. ``curves`` maps a published column to (algorithm, scheme).
    """

    name: str
    x_key: str
    x_label: str
    fixed: dict[str, float]
    to_scenario: Callable[[float], dict[str, float]]
    curves: dict[str, tuple[str, str]]
    H: float = DEFAULT_ALTITUDE


_ALGOS = {"bcd": ("bcd", "com"), "ga": ("ga", "com")}
_SCHEMES = {"com": ("bcd", "com"), "op3d": ("bcd", "3d-op"), "uav2d": ("bcd", "2d-2uav")}
FIGURES: dict[str, Figure] = {
    f.name: f
    for f in (
        Figure("fig_algorithms_vs_T", "T", "T [s]", {"S": 70e6, "P_WPT": 1e4}, lambda x: {"T": x}, _ALGOS),
        Figure(
            "fig_algorithms_vs_PWPT",
            "P_WPT_dB",
            "P_WPT [dB]",
            {"T": 30.0, "S": 20e6},
            lambda x: {"P_WPT": db_to_linear(x)},
            _ALGOS,
        ),
        Figure(
            "fig_schemes_vs_S",
            "S_Mbit",
            "S [Mbit]",
            {"T": 30.0, "P_WPT": 1e4},
            lambda x: {"S": x * 1e6},
            _SCHEMES,
            H=5.0,
        ),
        Figure(
            "fig_schemes_vs_PWPT",
            "P_WPT_dB",
            "P_WPT [dB]",
            {"T": 30.0, "S": 20e6},
            lambda x: {"P_WPT": db_to_linear(x)},
            _SCHEMES,
            H=5.0,
        ),
        Figure(
            "fig_schemes_vs_T",
            "T",
            "T [s]",
            {"S": 70e6, "P_WPT": 1e4, "P_max": 60e-3},
            lambda x: {"T": x},
            _SCHEMES,
            H=10.0,
        ),
        Figure(
            "fig_cache",
            "c_r",
            "cache ratio c_r",
            {"T": 20.0, "S": 70e6, "P_WPT": 1e4},
            lambda x: {"c_r": x},
            _ALGOS,
        ),
    )
}
"""The paper's figures; settings from the headers of ``published.toml`` (Com is solved by BCD:
the published Com series equals the published BCD series point for point)."""


@dataclass(frozen=True)
class Options:
    """What a harness run covers.

    ``targets`` are (backend, device) pairs: every pair for ``gpu-table``/``uav-table``, the first
    one for ``algorithms``/``figures``. ``ga_*``, ``bcd_config``, ``drl_config`` override solver settings
    of every case (recorded in each case, so the report shows them); ``panels`` restricts
    ``figures`` to some of :data:`FIGURES` and ``max_points`` thins each sweep to that many evenly
    spaced points (ends kept); ``seeds`` is the number of GA/DRL seeds (0, 1, ...).
    """

    quick: bool = False
    targets: tuple[tuple[str, str], ...] = (("numpy", "cpu"),)
    preset: str = "reference"
    seeds: int = 1
    ga_generations: int | None = None
    ga_population: int | None = None
    bcd_config: dict[str, Any] = field(default_factory=dict)
    drl_config: dict[str, Any] = field(default_factory=dict)
    panels: tuple[str, ...] = ()
    max_points: int | None = None
    algorithms: tuple[str, ...] = ("bcd", "ga", "drl")
    T_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class Case:
    """One solver run of an experiment.

    ``panel`` names the table or figure it belongs to, ``x_name``/``x`` its position there;
    ``overrides`` are the scenario parameters set on top of ``preset``; ``config`` the solver
    settings set on top of the solver's defaults.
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

    def scenario(self) -> Scenario:
        """The scenario before the scheme is applied."""
        return Scenario.preset(self.preset, **self.overrides)

    def params(self) -> dict[str, Any]:
        """The case's parameters as stored (JSON-ready)."""
        return {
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

    @property
    def solve_key(self) -> str:
        return _digest(self.solve_identity())

    @property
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
        """Short human description, e.g. ``gpu-table T=20 ga numpy/cpu seed 0``."""
        variant = "" if self.variant == "default" else f" [{self.variant}]"
        scheme = "" if self.scheme == "com" else f" {SCHEME_LABELS[self.scheme]}"
        return (
            f"{self.experiment} {self.panel} {self.x_name}={self.x:g} {self.algorithm}{variant}{scheme} "
            f"{self.backend}/{self.device} seed {self.seed}"
        )


def build_cases(experiment: str, options: Options) -> list[Case]:
    """Every case of ``experiment`` under ``options``, in run order."""
    builders = {
        "gpu-table": _gpu_table,
        "uav-table": _uav_table,
        "algorithms": _algorithms,
        "figures": _figures,
    }
    if experiment not in builders:
        raise ExperimentError(f"unknown experiment {experiment!r}; available: {', '.join(EXPERIMENTS)}")
    if not options.targets:
        raise ExperimentError("no backend/device to run on; give --backend and --device")
    cases = builders[experiment](options)
    if not cases:
        raise ExperimentError(f"experiment {experiment!r}: the options select no case")
    return cases


# ---------------------------------------------------------------------- the experiments
def _gpu_table(opt: Options) -> list[Case]:
    Ts = _horizons(opt, series("table_gpu", "T"))
    return [
        _case(
            "gpu-table",
            opt,
            "table_gpu",
            "T",
            T_shown,
            algo,
            "default",
            "com",
            DEFAULT_ALTITUDE,
            overrides,
            {},
            backend,
            device,
            seed,
        )
        for backend, device in opt.targets
        for T_shown, overrides in Ts
        for algo in _selected(opt, ("bcd", "ga"))
        for seed in _seeds(opt, algo)
    ]


def _uav_table(opt: Options) -> list[Case]:
    uavs = QUICK_UAVS if opt.quick else tuple(int(m) for m in series("table_uavs", "uavs"))
    base = _horizons(opt, [20.0])[0][1]
    return [
        _case(
            "uav-table",
            opt,
            "table_uavs",
            "M",
            float(M),
            algo,
            "default",
            "com",
            DEFAULT_ALTITUDE,
            {**base, "M": M},
            {},
            backend,
            device,
            seed,
        )
        for backend, device in opt.targets
        for M in uavs
        for algo in _selected(opt, ("bcd", "ga"))
        for seed in _seeds(opt, algo)
    ]


def _algorithms(opt: Options) -> list[Case]:
    backend, device = opt.targets[0]
    runs = [(algo, "default", {}) for algo in _selected(opt, ("bcd", "ga", "drl"))]
    runs += [(algo, *ABLATION[algo]) for algo in _selected(opt, ("bcd", "ga"))]
    return [
        _case(
            "algorithms",
            opt,
            "table_algorithms",
            "T",
            T_shown,
            algo,
            variant,
            "com",
            DEFAULT_ALTITUDE,
            overrides,
            config,
            backend,
            device,
            seed,
        )
        for T_shown, overrides in _horizons(opt, series("table_algorithms", "T"))
        for algo, variant, config in runs
        for seed in _seeds(opt, algo)
    ]


def _figures(opt: Options) -> list[Case]:
    unknown = sorted(set(opt.panels) - set(FIGURES))
    if unknown:
        raise ExperimentError(f"unknown figure {unknown[0]!r}; available: {', '.join(FIGURES)}")
    backend, device = opt.targets[0]
    cases = []
    for fig in FIGURES.values():
        if opt.panels and fig.name not in opt.panels:
            continue
        xs = [float(x) for x in published()[fig.name][fig.x_key]]
        if opt.quick:
            xs = xs[:QUICK_POINTS]
        elif opt.max_points is not None:
            xs = _thin(xs, opt.max_points)
        for i, x in enumerate(xs):
            overrides = {**fig.fixed, **fig.to_scenario(x)}
            shown = x
            if opt.quick:
                overrides = _shrink(
                    overrides, QUICK_T[min(i, len(QUICK_T) - 1)] if fig.x_key == "T" else QUICK_T[0]
                )
                shown = overrides["T"] if fig.x_key == "T" else x
            for algo, scheme in dict.fromkeys(fig.curves.values()):
                if algo not in _selected(opt, (algo,)):
                    continue
                cases += [
                    _case(
                        "figures",
                        opt,
                        fig.name,
                        fig.x_key,
                        shown,
                        algo,
                        "default",
                        scheme,
                        fig.H,
                        overrides,
                        {},
                        backend,
                        device,
                        seed,
                    )
                    for seed in _seeds(opt, algo)
                ]
    return cases


# ---------------------------------------------------------------------- helpers
def _case(
    experiment: str,
    opt: Options,
    panel: str,
    x_name: str,
    x: float,
    algo: str,
    variant: str,
    scheme: str,
    H: float,
    overrides: dict[str, Any],
    config: dict[str, Any],
    backend: str,
    device: str,
    seed: int,
) -> Case:
    return Case(
        experiment=experiment,
        mode="quick" if opt.quick else "full",
        panel=panel,
        x_name=x_name,
        x=float(x),
        algorithm=algo,
        variant=variant,
        scheme=scheme,
        H=float(H),
        preset=opt.preset,
        overrides=dict(overrides),
        config=_config(opt, algo, config),
        backend=backend,
        device=device,
        seed=seed,
    )


def _config(opt: Options, algo: str, variant_config: dict[str, Any]) -> dict[str, Any]:
    """Solver settings of a case: quick sizes, then the command-line overrides, then the variant's."""
    config: dict[str, Any] = dict(QUICK_CONFIG[algo]) if opt.quick else {}
    if algo == "ga":
        if opt.ga_generations is not None:
            config["max_generations"] = opt.ga_generations
        if opt.ga_population is not None:
            config["population"] = opt.ga_population
    config.update({"bcd": opt.bcd_config, "drl": opt.drl_config}.get(algo, {}))
    config.update(variant_config)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in sorted(config.items())}


def _horizons(opt: Options, published_T: list[float]) -> list[tuple[float, dict[str, Any]]]:
    """(T shown in the table, scenario overrides) per row; ``--quick`` or ``T_values`` replace T."""
    if opt.T_values:
        return [(T, {"T": T}) for T in opt.T_values]
    if not opt.quick:
        return [(T, {"T": T}) for T in published_T]
    S = Scenario.preset(opt.preset).S
    rows = []
    for i, T_full in enumerate(published_T[:QUICK_POINTS]):
        overrides = _shrink({"T": T_full, "S": S}, QUICK_T[min(i, len(QUICK_T) - 1)])
        rows.append((overrides["T"], overrides))
    return rows


def _thin(xs: list[float], n: int) -> list[float]:
    """``n`` evenly spaced entries of ``xs`` (first and last kept); all of them when ``n >= len(xs)``."""
    if n < 2:
        raise ExperimentError(f"--max-points must be >= 2 (a sweep needs both ends), got {n}")
    if n >= len(xs):
        return xs
    return [xs[round(i * (len(xs) - 1) / (n - 1))] for i in range(n)]


def _shrink(overrides: dict[str, Any], T_quick: float) -> dict[str, Any]:
    """Replace T by ``T_quick`` and scale S by the same factor (same demand per second)."""
    T_full = float(overrides["T"])
    out = dict(overrides)
    out["T"] = T_quick
    if "S" in out:
        out["S"] = float(out["S"]) * T_quick / T_full
    return out


def _selected(opt: Options, algos: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(a for a in algos if a in opt.algorithms)


def _seeds(opt: Options, algo: str) -> range:
    """BCD is deterministic: one run; the GA and DRL run ``opt.seeds`` seeds."""
    return range(1) if algo == "bcd" else range(opt.seeds)


def _digest(payload: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]
