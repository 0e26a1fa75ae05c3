"""Sweep files: a harness experiment written as TOML (docs/harness.md, section "Sweep files").

A sweep is one or more *panels*. A panel is a grid over scenario parameters (every combination of
its axes' values, first axis outermost), solved at each point by each of its algorithms under each
of its schemes, for each seed, plus its named *variants* (one algorithm with extra solver
settings). A panel with ``warm_start`` (default true) also solves again, from a grid neighbour's
solution, the BCD/NLP points that solution beats (:mod:`skycache.bench.harness.warm_start`). The paper's
experiments ship as sweep files (``skycache/bench/sweeps/*.toml``); a user's file has the same
format. :func:`load_sweep` checks every key and the form of every value: a problem is one
:class:`SweepError` line naming the file, the table, the key and what is allowed.
What needs the base scenario or a solver (parameter ranges, solver option values) is checked, in
the same form, when the cases are built (:func:`skycache.bench.harness.experiments.build_cases`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from skycache.bench.harness.published import published
from skycache.errors import SkycacheError
from skycache.paths import read_text
from skycache.scenario import Scenario
from skycache.schemes import DEFAULT_ALTITUDE, SCHEMES
from skycache.solvers import SOLVERS, get_solver
from skycache.units import db_to_linear


class SweepError(SkycacheError, ValueError):
    """A sweep file is missing, not TOML, or has an unknown key or a bad value."""


def _mbit_to_bit(x: float) -> float:
    return x * 1e6


UNIT_AXES: dict[str, tuple[str, Callable[[float], float]]] = {
    "P_WPT_dB": ("P_WPT", db_to_linear),
    "S_Mbit": ("S", _mbit_to_bit),
}
"""Parameters given in other units: name -> (scenario field, conversion to SI). P_WPT in dB is
dBW (40 dB = 1e4 W); S in Mbit."""
SCALAR_FIELDS = {f.name: f.type for f in dataclasses.fields(Scenario) if str(f.type) in ("int", "float")}
"""Scenario fields a grid may sweep (numbers); vector fields (qI, Ws, ...) may only be fixed."""
FIELDS = tuple(f.name for f in dataclasses.fields(Scenario))
TARGET_USES = ("all", "first")
DEFAULT_TARGETS = ("available", "available-cuda")
"""Besides ``"BACKEND/DEVICE"``: every available pair; the CUDA ones when a GPU is visible, else every one."""
SWEEP_KEYS = ("name", "description", "targets", "default_targets", "preset", "panels")
PANEL_KEYS = (
    "name",
    "grid",
    "fixed",
    "algorithms",
    "schemes",
    "H",
    "seeds",
    "config",
    "variants",
    "timed",
    "thin",
    "replace_T",
    "curves",
    "x_label",
    "warm_start",
)
"""Keys of a panel; every one but ``name`` may also stand at the top level as the panels' default."""
VARIANT_KEYS = ("algorithm", "name", "config")
AXIS_KEYS = ("values", "published", "quick")
SHIPPED = "sweeps"
"""Folder of the package ``skycache.bench`` holding the shipped sweep files."""


@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter (a scalar Scenario field or a :data:`UNIT_AXES` name), its values
    (in the parameter's own units) and the values ``--quick`` keeps (None: the first few)."""

    name: str
    values: tuple[float | int, ...]
    quick: tuple[float | int, ...] | None = None

    @property
    def field(self) -> str:
        """The Scenario field the axis sets."""
        return UNIT_AXES[self.name][0] if self.name in UNIT_AXES else self.name


@dataclass(frozen=True)
class Variant:
    """An extra run of one algorithm at every point, with its own name and solver settings."""

    algorithm: str
    name: str
    config: dict[str, Any]


@dataclass(frozen=True)
class Panel:
    """One grid of a sweep (a table or a figure of the paper). See the module docstring."""

    name: str
    grid: tuple[Axis, ...]
    fixed: dict[str, Any]
    algorithms: tuple[str, ...]
    schemes: tuple[str, ...] = ("com",)
    H: float = DEFAULT_ALTITUDE
    seeds: tuple[int, ...] | None = None
    config: dict[str, dict[str, Any]] = field(default_factory=dict)
    variants: tuple[Variant, ...] = ()
    timed: bool = False
    thin: bool = True
    replace_T: bool = True
    curves: dict[str, tuple[str, str]] = field(default_factory=dict)
    x_label: str = ""
    warm_start: bool = True


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: its experiment name, where it came from, its panels and targets."""

    name: str
    path: str
    panels: tuple[Panel, ...]
    description: str = ""
    targets: str = "all"
    default_targets: str = "numpy/cpu"
    preset: str | None = None

    def panel(self, name: str) -> Panel:
        for p in self.panels:
            if p.name == name:
                return p
        raise SweepError(
            f"sweep {self.name!r} has no panel {name!r}; panels: {', '.join(p.name for p in self.panels)}"
        )


def shipped_names() -> tuple[str, ...]:
    """Names of the sweep files shipped with skycache (without ``.toml``), sorted."""
    folder = resources.files("skycache.bench").joinpath(SHIPPED)
    return tuple(sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")))


@functools.cache
def shipped_sweep(name: str) -> Sweep:
    """The shipped sweep file ``skycache/bench/sweeps/<name>.toml``."""
    if name not in shipped_names():
        raise SweepError(f"no shipped sweep {name!r}; shipped: {', '.join(shipped_names())}")
    resource = resources.files("skycache.bench").joinpath(SHIPPED, f"{name}.toml")
    return parse_sweep(resource.read_text(), f"{SHIPPED}/{name}.toml", name)


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file; the experiment is named by its ``name`` key, else the file's stem."""
    text = read_text(path, "sweep file", SweepError, expected="a sweep TOML file (docs/harness.md)")
    path = Path(path)
    return parse_sweep(text, str(path), path.stem)


def parse_sweep(text: str, path: str, default_name: str) -> Sweep:
    """A :class:`Sweep` from TOML text; ``path`` is only named in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file {path!r} is not valid TOML: {exc}") from None
    top = _Where(path)
    _known(top, data, (*SWEEP_KEYS, *PANEL_KEYS[1:]))
    name = _string(top, data, "name", default_name)
    panels_raw = data.get("panels", [{}])
    if not isinstance(panels_raw, list) or not panels_raw or not all(isinstance(p, dict) for p in panels_raw):
        raise SweepError(
            f"{top.top('panels')}: must be an array of tables ([[panels]]) with at least one panel"
        )
    defaults = {k: data[k] for k in PANEL_KEYS[1:] if k in data}
    panels = []
    for i, raw in enumerate(panels_raw):
        where = top if "panels" not in data else _Where(path, f"[[panels]] #{i + 1}")
        _known(where, raw, PANEL_KEYS)
        label = _string(where, raw, "name", name if len(panels_raw) == 1 else None)
        if label is None:
            raise SweepError(f"{where.top('name')}: missing (a sweep of several panels names each one)")
        if "panels" in data:
            where = _Where(path, f"[[panels]] {label!r}")
        panels.append(_panel(where, _inherit(defaults, raw), label))
    names = [p.name for p in panels]
    if len(set(names)) != len(names):
        raise SweepError(f"{top.top('panels')}: panel names must differ, got {', '.join(names)}")
    return Sweep(
        name=name,
        path=path,
        panels=tuple(panels),
        description=_string(top, data, "description", ""),
        targets=_choice(top, data, "targets", TARGET_USES, "all"),
        default_targets=_default_targets(top, data),
        preset=_string(top, data, "preset", None),
    )


# ---------------------------------------------------------------------- one panel
def _inherit(defaults: dict[str, Any], panel: dict[str, Any]) -> dict[str, Any]:
    """The panel's keys over the top level's; tables ``fixed`` and ``config`` (per solver) are merged,
    the panel's entries winning."""
    out = {**defaults, **panel}
    for key in ("fixed", "config"):
        base, own = defaults.get(key), panel.get(key)
        if isinstance(base, dict) and isinstance(own, dict):
            out[key] = {**base, **own}
            if key == "config":
                for algo in set(base) & set(own):
                    if isinstance(base[algo], dict) and isinstance(own[algo], dict):
                        out[key][algo] = {**base[algo], **own[algo]}
    return out


def _panel(where: _Where, raw: dict[str, Any], name: str) -> Panel:
    if "algorithms" not in raw:
        raise SweepError(f"{where.top('algorithms')}: missing; allowed: a list of {', '.join(SOLVERS)}")
    algorithms = _names(where, raw, "algorithms", tuple(SOLVERS), "solver")
    config = _config(where, raw.get("config", {}))
    variants = tuple(_variant(where, i, v, config) for i, v in enumerate(_table_list(where, raw, "variants")))
    grid = _grid(where, raw.get("grid", {}))
    fixed = _fixed(where, raw.get("fixed", {}))
    for axis in grid:
        if axis.field in fixed:
            raise SweepError(
                f"{where.at('grid', axis.name)}: parameter {axis.field!r} is also in [fixed]; give it once"
            )
    return Panel(
        name=name,
        grid=grid,
        fixed=fixed,
        algorithms=algorithms,
        schemes=_names(where, raw, "schemes", SCHEMES, "scheme", ("com",)),
        H=_positive(where, raw, "H", DEFAULT_ALTITUDE),
        seeds=_seeds(where, raw.get("seeds")),
        config=config,
        variants=variants,
        timed=_flag(where, raw, "timed", False),
        thin=_flag(where, raw, "thin", True),
        replace_T=_flag(where, raw, "replace_T", True),
        curves=_curves(where, raw.get("curves", {}), algorithms),
        x_label=_string(where, raw, "x_label", grid[0].name if grid else ""),
        warm_start=_flag(where, raw, "warm_start", True),
    )


def _grid(where: _Where, raw: Any) -> tuple[Axis, ...]:
    if not isinstance(raw, dict):
        raise SweepError(f"{where.at('grid')}: must be a table of parameter = values")
    axes = []
    for name, spec in raw.items():
        if name not in SCALAR_FIELDS and name not in UNIT_AXES:
            what = (
                "is not a number parameter (give it in [fixed])" if name in FIELDS else "is not a parameter"
            )
            raise SweepError(
                f"{where.at('grid', name)}: {what}; allowed: {', '.join([*SCALAR_FIELDS, *UNIT_AXES])}"
            )
        axes.append(_axis(where, name, spec))
    fields = [a.field for a in axes]
    if len(set(fields)) != len(fields):
        raise SweepError(f"{where.at('grid')}: two axes set the same parameter ({', '.join(raw)})")
    return tuple(axes)


def _axis(where: _Where, name: str, spec: Any) -> Axis:
    at = where.at("grid", name)
    quick = None
    if isinstance(spec, dict):
        _known(where, spec, AXIS_KEYS, f"grid.{name}")
        if ("values" in spec) == ("published" in spec):
            raise SweepError(f"{at}: give exactly one of 'values' (a list) or 'published' (\"TABLE.COLUMN\")")
        values = spec["values"] if "values" in spec else _published(at, spec["published"])
        if "quick" in spec:
            quick = _numbers(f"{at}.quick", spec["quick"], name)
    else:
        values = spec
    return Axis(name, _numbers(at, values, name), quick)


def _published(at: str, ref: Any) -> list[Any]:
    tables = published()
    table, _, column = ref.partition(".") if isinstance(ref, str) else ("", "", "")
    if table not in tables:
        raise SweepError(f"{at}: published table {table!r} unknown; allowed: {', '.join(tables)}")
    if column not in tables[table] or not isinstance(tables[table][column], list):
        columns = [k for k, v in tables[table].items() if isinstance(v, list)]
        raise SweepError(
            f"{at}: published table {table!r} has no column {column!r}; allowed: {', '.join(columns)}"
        )
    return tables[table][column]


def _numbers(at: str, values: Any, name: str) -> tuple[float | int, ...]:
    """A non-empty list of distinct numbers, as the parameter's type (M: integers; all else: floats)."""
    if not isinstance(values, list) or not values:
        raise SweepError(f"{at}: must be a non-empty list of numbers, got {values!r}")
    out = tuple(_number(at, v, name) for v in values)
    if len(set(out)) != len(out):
        raise SweepError(f"{at}: values must differ, got {list(out)}")
    return out


def _number(at: str, value: Any, name: str) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepError(f"{at}: {value!r} is not a finite number")
    if str(SCALAR_FIELDS.get(name)) == "int":
        if not float(value).is_integer():
            raise SweepError(f"{at}: {value!r} is not an integer")
        return int(value)
    return float(value)


def _fixed(where: _Where, raw: Any) -> dict[str, Any]:
    """Fixed parameters in SI (unit names converted); numbers as the field's type."""
    if not isinstance(raw, dict):
        raise SweepError(f"{where.at('fixed')}: must be a table of parameter = value")
    out: dict[str, Any] = {}
    for name, value in raw.items():
        if name not in FIELDS and name not in UNIT_AXES:
            raise SweepError(
                f"{where.at('fixed', name)}: is not a parameter; allowed: {', '.join([*FIELDS, *UNIT_AXES])}"
            )
        if name in UNIT_AXES:
            target, convert = UNIT_AXES[name]
            out[target] = convert(_number(where.at("fixed", name), value, name))
        elif name in SCALAR_FIELDS:
            out[name] = _number(where.at("fixed", name), value, name)
        else:
            out[name] = value
    return out


def _config(where: _Where, raw: Any) -> dict[str, dict[str, Any]]:
    """Solver settings per algorithm (``[config.ga]``), each checked by the solver's config class."""
    if not isinstance(raw, dict):
        raise SweepError(f"{where.at('config')}: must hold one table per solver, e.g. [config.ga]")
    for algo, settings in raw.items():
        if algo not in SOLVERS:
            raise SweepError(f"{where.at('config', algo)}: is not a solver; allowed: {', '.join(SOLVERS)}")
        if not isinstance(settings, dict):
            raise SweepError(f"{where.at('config', algo)}: must be a table of option = value")
        _check_config(where.at("config", algo), algo, settings)
    return {a: dict(s) for a, s in raw.items()}


def _check_config(at: str, algo: str, settings: dict[str, Any]) -> None:
    """The option names (their values are checked by the solver's config class when the cases are
    built, :func:`skycache.bench.harness.experiments.build_cases`; reading a sweep imports no solver dependency)."""
    entry = get_solver(algo)
    names = [f.name for f in dataclasses.fields(entry.config_type())]
    unknown = [k for k in settings if k not in names]
    if unknown:
        raise SweepError(
            f"{at}: {entry.config_class} has no option {unknown[0]!r}; options: {', '.join(names)}"
        )


def _variant(where: _Where, i: int, raw: dict[str, Any], config: dict[str, dict[str, Any]]) -> Variant:
    sub = f"variants #{i + 1}"
    _known(where, raw, VARIANT_KEYS, sub)
    for key in ("algorithm", "name"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise SweepError(f"{where.at(sub, key)}: missing or not a string")
    if raw["algorithm"] not in SOLVERS:
        raise SweepError(
            f"{where.at(sub, 'algorithm')}: {raw['algorithm']!r} is not a solver; allowed: {', '.join(SOLVERS)}"
        )
    if raw["name"] == "default":
        raise SweepError(
            f"{where.at(sub, 'name')}: 'default' names the runs without a variant; choose another name"
        )
    settings = raw.get("config", {})
    if not isinstance(settings, dict):
        raise SweepError(f"{where.at(sub, 'config')}: must be a table of option = value")
    _check_config(where.at(sub, "config"), raw["algorithm"], settings)
    return Variant(raw["algorithm"], raw["name"], dict(settings))


def _curves(where: _Where, raw: Any, algorithms: tuple[str, ...]) -> dict[str, tuple[str, str]]:
    """Published column -> (algorithm, scheme): which runs the report compares with which paper series."""
    if not isinstance(raw, dict):
        raise SweepError(f"{where.at('curves')}: must be a table of COLUMN = [algorithm, scheme]")
    out = {}
    for column, pair in raw.items():
        if not (isinstance(pair, list) and len(pair) == 2 and pair[0] in algorithms and pair[1] in SCHEMES):
            raise SweepError(
                f"{where.at('curves', column)}: must be [algorithm, scheme] with algorithm in "
                f"{', '.join(algorithms)} and scheme in {', '.join(SCHEMES)}, got {pair!r}"
            )
        out[column] = (pair[0], pair[1])
    return out


def _seeds(where: _Where, raw: Any) -> tuple[int, ...] | None:
    """``seeds = R`` (0..R-1) or a list of seeds; None when not given."""
    if raw is None:
        return None
    if isinstance(raw, int) and not isinstance(raw, bool) and raw >= 1:
        return tuple(range(raw))
    if (
        isinstance(raw, list)
        and raw
        and len(set(raw)) == len(raw)
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in raw)
    ):
        return tuple(raw)
    raise SweepError(
        f"{where.top('seeds')}: must be an integer R >= 1 (seeds 0..R-1) or a list of distinct "
        f"integers >= 0, got {raw!r}"
    )


# ---------------------------------------------------------------------- small checks
@dataclass(frozen=True)
class _Where:
    """Where in a sweep file a key sits, for error messages."""

    path: str
    panel: str = ""

    def at(self, table: str, key: str | None = None) -> str:
        inside = f"{self.panel} " if self.panel else ""
        where = f"sweep file {self.path!r}, {inside}table [{table}]"
        return where if key is None else f"{where}, key {key!r}"

    def top(self, key: str) -> str:
        inside = f", {self.panel}" if self.panel else ""
        return f"sweep file {self.path!r}{inside}, key {key!r}"


def _known(where: _Where, raw: dict[str, Any], allowed: tuple[str, ...], table: str | None = None) -> None:
    unknown = [k for k in raw if k not in allowed]
    if unknown:
        at = where.at(table, unknown[0]) if table else where.top(unknown[0])
        raise SweepError(f"{at}: unknown key; allowed: {', '.join(allowed)}")


def _table_list(where: _Where, raw: dict[str, Any], key: str) -> list[dict[str, Any]]:
    value = raw.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SweepError(f"{where.top(key)}: must be an array of tables ([[{key}]])")
    return value


def _names(
    where: _Where,
    raw: dict[str, Any],
    key: str,
    allowed: tuple[str, ...],
    what: str,
    default: tuple[str, ...] = (),
) -> tuple[str, ...]:
    value = raw.get(key, list(default))
    if not isinstance(value, list) or not value:
        raise SweepError(f"{where.top(key)}: must be a non-empty list; allowed: {', '.join(allowed)}")
    for v in value:
        if v not in allowed:
            raise SweepError(f"{where.top(key)}: {v!r} is not a {what}; allowed: {', '.join(allowed)}")
    if len(set(value)) != len(value):
        raise SweepError(f"{where.top(key)}: names must differ, got {value!r}")
    return tuple(value)


def _string(where: _Where, raw: dict[str, Any], key: str, default: str | None) -> str | None:
    value = raw.get(key, default)
    if value is not None and (not isinstance(value, str) or (key == "name" and not value)):
        raise SweepError(
            f"{where.top(key)}: must be a {'non-empty ' if key == 'name' else ''}string, got {value!r}"
        )
    return value


def _choice(where: _Where, raw: dict[str, Any], key: str, allowed: tuple[str, ...], default: str) -> str:
    value = raw.get(key, default)
    if value not in allowed:
        raise SweepError(f"{where.top(key)}: {value!r} not allowed; allowed: {', '.join(allowed)}")
    return value


def _default_targets(where: _Where, raw: dict[str, Any]) -> str:
    value = raw.get("default_targets", "numpy/cpu")
    parts = value.split("/") if isinstance(value, str) else []
    if value not in DEFAULT_TARGETS and not (len(parts) == 2 and all(parts)):
        raise SweepError(
            f"{where.top('default_targets')}: {value!r} not allowed; allowed: "
            f"BACKEND/DEVICE (e.g. numpy/cpu), {', '.join(DEFAULT_TARGETS)}"
        )
    return value


def _flag(where: _Where, raw: dict[str, Any], key: str, default: bool) -> bool:
    value = raw.get(key, default)
    if not isinstance(value, bool):
        raise SweepError(f"{where.top(key)}: must be true or false, got {value!r}")
    return value


def _positive(where: _Where, raw: dict[str, Any], key: str, default: float) -> float:
    value = raw.get(key, default)
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not value > 0
        or not math.isfinite(value)
    ):
        raise SweepError(f"{where.top(key)}: must be a number > 0 [m], got {value!r}")
    return float(value)
