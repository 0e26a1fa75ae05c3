"""The system's parameters: one immutable, validated :class:`Scenario` (MODEL.md section 2).

All values are SI (m, s, W, J, bit, Hz). Two named presets ship as TOML data files in
``skycache/presets/``: ``reference`` (default; the conventions of the authors' code that produced
the published numbers) and ``paper`` (the model as printed). See ``docs/model.md``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from skycache.errors import ParameterTypeError, ScenarioError
from skycache.paths import read_text, write_file

EULER_GAMMA = 0.5772156649015329
"""Euler-Mascheroni constant, "E" in Lemma 1."""

PRESETS = ("reference", "paper")
MAX_EXTENDED_UAVS = 12
"""Largest M for which :func:`extended_endpoints` can place start/end points."""
MAX_SLOTS = 10_000
"""Largest number of slots N = T/dt: every solver holds arrays of N slots per UAV (and per
individual), so a mistyped T or dt must fail here, not as an allocation of terabytes."""

Vec3 = tuple[float, float, float]


def _p(unit: str, doc: str, **kw: Any) -> Any:
    """A dataclass field carrying its unit and one-line description."""
    return field(metadata={"unit": unit, "doc": doc}, **kw)


@dataclass(frozen=True)
class Scenario:
    """Every parameter of MODEL.md section 2, in SI units, validated on construction.

    Build one with :meth:`preset`, :meth:`from_toml` or :meth:`replace`; a bad value raises a
    :class:`~skycache.errors.ScenarioError` (a ``ValueError``) naming the parameter and the
    allowed range. Derived constants (section 3) are read-only properties.

    >>> sc = Scenario.preset("reference", T=30.0)
    >>> sc.N
    60
    """

    M: int = _p("-", "number of UAVs")
    T: float = _p("s", "horizon")
    dt: float = _p("s", "slot length")
    Ws: Vec3 = _p("m", "base station (source) position")
    Wd: Vec3 = _p("m", "IoT sink (destination) position")
    qI: tuple[Vec3, ...] = _p("m", "start point per UAV, (M, 3)")
    qF: tuple[Vec3, ...] = _p("m", "end point per UAV, (M, 3)")
    box_lo: Vec3 = _p("m", "flight box lower corner (z carries the minimum altitude)")
    box_hi: Vec3 = _p("m", "flight box upper corner")
    Vmax: float = _p("m/s", "maximum UAV speed, (29f)")
    alpha: float = _p("-", "path-loss exponent")
    w0: float = _p("-", "channel power gain at 1 m (linear)")
    sigma2: float = _p("W", "noise power at UAV and sink")
    B: float = _p("Hz", "bandwidth")
    eta: float = _p("-", "backscatter coefficient")
    mu: float = _p("-", "energy-harvesting efficiency")
    P_WPT: float = _p("W", "BS transmit power during energy harvesting")
    Pb: float = _p("W", "backscatter circuit power")
    Pu_max: float = _p("W", "UAV active power bound, (29e)")
    Ps_max: float = _p("W", "BS power bound, (29e)")
    P_max: float = _p("W", "bound on Pu + Ps per slot, (29e)")
    S: float = _p("bit", "data demanded per UAV, (29c)")
    c_r: float = _p("-", "cache ratio")
    cache_gain_offset: float = _p(
        "-", "cache_gain = cache_gain_offset + ceil(c_r) (factor on Pu in the sink SNR)"
    )
    rho: float = _p("kg/m^3", "air density")
    I: float = _p("-", "incremental correction factor to induced power, I(k)")
    A: float = _p("m^2", "rotor disc area")
    s: float = _p("-", "rotor solidity")
    W: float = _p("N", "aircraft weight")
    Omega: float = _p("rad/s", "blade angular velocity")
    R: float = _p("m", "rotor radius")
    delta: float = _p("-", "profile drag coefficient")
    flight_energy_scale: float = _p("-", "factor on E_fly in (29d) (reference 1e-3: the authors' mW/J mix)")
    E0: float = _p("J", "energy stored at t = 0")
    penalty: float = _p("-", "GA fitness factor when (29c) fails")

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _coerce(f.name, getattr(self, f.name), f.type))
        _validate(self)

    @classmethod
    def preset(cls, name: str = "reference", **overrides: Any) -> Scenario:
        """A named preset (``"reference"`` or ``"paper"``) with parameters overridden.

        Overriding ``M`` without ``qI``/``qF`` places the extra UAVs by :func:`extended_endpoints`.
        """
        if name not in PRESETS:
            raise ScenarioError(f"unknown preset {name!r}; available presets: {', '.join(PRESETS)}")
        values = tomllib.loads(resources.files("skycache.presets").joinpath(f"{name}.toml").read_text())
        if "M" in overrides and "qI" not in overrides and "qF" not in overrides:
            values.pop("qI")
            values.pop("qF")
        return cls.from_dict({**values, **overrides})

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Scenario:
        """Build from a flat mapping of parameter names to values (TOML/JSON style)."""
        if not isinstance(values, Mapping):
            raise ParameterTypeError(
                f"values must be a mapping of parameter names to values, got {type(values).__name__}"
            )
        values = dict(values)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ScenarioError(
                f"unknown parameter {unknown[0]!r}; known parameters: {', '.join(f.name for f in dataclasses.fields(cls))}"
            )
        missing = sorted(names - set(values) - {"qI", "qF"})
        if missing:
            raise ScenarioError(
                f"parameter {missing[0]!r} is missing (a scenario file needs all of section 2)"
            )
        if "qI" not in values or "qF" not in values:
            ext_I, ext_F = extended_endpoints(_coerce("M", values["M"], "int"))
            values.setdefault("qI", ext_I)
            values.setdefault("qF", ext_F)
        return cls(**values)

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a scenario file written by :meth:`to_toml` (or by hand: every parameter, SI).

        Raises
        ------
        ScenarioError
            the file does not exist, is a folder, empty, unreadable or not UTF-8 text
            (:func:`skycache.paths.read_text`), is not TOML, or holds a bad parameter.
        """
        text = read_text(path, "scenario file", ScenarioError, expected="a scenario TOML file")
        try:
            values = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None
        return cls.from_dict(values)

    def to_toml(self, path: str | Path) -> Path:
        """Write every parameter, with its unit as a comment (atomically); ``from_toml`` reads it back exactly."""
        return write_file(path, self.to_toml_string(), "scenario file", ScenarioError)

    def to_toml_string(self) -> str:
        """The TOML text of :meth:`to_toml`."""
        lines = ["# skycache scenario: SI units (m, s, W, J, bit, Hz); see docs/model.md"]
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            lines.append(f"{f.name} = {_toml_value(value)}  # [{f.metadata['unit']}] {f.metadata['doc']}")
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """Parameters as plain Python values (tuples become lists), JSON-ready."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some parameters changed (validated again).

        Changing ``M`` without giving ``qI``/``qF`` keeps the end points of the first UAVs as they
        are (custom ones too) and places any added UAV by :func:`extended_endpoints`.
        """
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if "M" in changes and "qI" not in changes and "qF" not in changes:
            M = _coerce("M", changes["M"], int)
            if isinstance(M, int) and M >= 1 and M != self.M:
                ext_I, ext_F = extended_endpoints(max(M, self.M)) if M > self.M else ([], [])
                values["qI"] = [*self.qI[:M], *ext_I[self.M : M]]
                values["qF"] = [*self.qF[:M], *ext_F[self.M : M]]
        values.update(changes)
        return Scenario.from_dict(values)

    def uav(self, m: int) -> Scenario:
        """UAV ``m`` alone as a one-UAV scenario (UAVs are independent given their own qI, qF; MODEL.md section 1)."""
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)):
            raise ParameterTypeError(f"UAV index m must be an integer, got {m!r}")
        if not 0 <= m < self.M:
            raise ScenarioError(f"UAV index m = {m} is out of range; allowed 0 <= m < M = {self.M}")
        return self if self.M == 1 else self.replace(M=1, qI=[self.qI[m]], qF=[self.qF[m]])

    # ------------------------------------------------------------------ derived (section 3)

    @property
    def N(self) -> int:
        """Number of slots, ``round(T/dt)``."""
        return round(self.T / self.dt)

    @property
    def theta(self) -> float:
        """``exp(-gamma) w0 / sigma2`` [1/W], Lemma 1."""
        return math.exp(-EULER_GAMMA) * self.w0 / self.sigma2

    @property
    def cache_gain(self) -> float:
        """Factor on Pu in the sink SNR (22): ``cache_gain_offset + ceil(c_r)`` (MODEL.md section 9)."""
        return self.cache_gain_offset + math.ceil(self.c_r)

    @property
    def v0(self) -> float:
        """Mean rotor induced velocity in hover, ``sqrt(W / (2 rho A))`` [m/s]."""
        return math.sqrt(self.W / (2.0 * self.rho * self.A))

    @property
    def d0(self) -> float:
        """Fuselage drag ratio, ``0.0151 / (s A)``."""
        return 0.0151 / (self.s * self.A)

    @property
    def P0(self) -> float:
        """Blade profile power in hover, ``delta/8 rho s A Omega^3 R^3`` [W], eq. (9)."""
        return self.delta / 8.0 * self.rho * self.s * self.A * self.Omega**3 * self.R**3

    @property
    def P1(self) -> float:
        """Induced power in hover, ``(1+I) W^1.5 / sqrt(2 rho A)`` [W], eq. (9)."""
        return (1.0 + self.I) * self.W**1.5 / math.sqrt(2.0 * self.rho * self.A)

    @property
    def k1(self) -> float:
        """``3 / (Omega R)^2`` [s^2/m^2], eq. (9)."""
        return 3.0 / (self.Omega * self.R) ** 2

    @property
    def k2(self) -> float:
        """``1 / (2 v0^2)`` [s^2/m^2], eq. (9)."""
        return 1.0 / (2.0 * self.v0**2)

    @property
    def k3(self) -> float:
        """``0.5 d0 rho s A`` [kg/m], eq. (9)."""
        return 0.5 * self.d0 * self.rho * self.s * self.A

    @property
    def step_max(self) -> float:
        """Longest step per slot, ``Vmax dt`` [m], (29f)."""
        return self.Vmax * self.dt

    def derived(self) -> dict[str, float]:
        """The derived constants of MODEL.md section 3 by name."""
        return {
            k: getattr(self, k)
            for k in ("N", "theta", "cache_gain", "v0", "d0", "P0", "P1", "k1", "k2", "k3")
        }

    def describe(self) -> list[tuple[str, Any, str, str]]:
        """Rows ``(name, value, unit, description)`` of every parameter."""
        return [
            (f.name, getattr(self, f.name), f.metadata["unit"], f.metadata["doc"])
            for f in dataclasses.fields(self)
        ]

    @property
    def qI_array(self) -> np.ndarray:
        """Start points as an (M, 3) float64 array [m]."""
        return np.asarray(self.qI, dtype=float)

    @property
    def qF_array(self) -> np.ndarray:
        """End points as an (M, 3) float64 array [m]."""
        return np.asarray(self.qF, dtype=float)


# ---------------------------------------------------------------------- placement rule
def extended_endpoints(M: int) -> tuple[list[list[float]], list[list[float]]]:
    """Start and end points for M UAVs, extending the paper's two.

    UAVs are placed in pairs: pair k (UAVs 2k+1 and 2k+2, k = 0, 1, ...) flies from
    x = 0 to x = 20 m at y = 10 - 2k m, the first of the pair at z = 10 m and the second at
    z = 5 m. Pair 0 is exactly the paper's UAV 1 and UAV 2. Valid up to M = 12 (y >= 0).
    """
    if M > MAX_EXTENDED_UAVS:
        raise ScenarioError(
            f"M = {M}: the built-in placement rule covers M <= {MAX_EXTENDED_UAVS}; give qI and qF explicitly"
        )
    qI, qF = [], []
    for m in range(M):
        y, z = 10.0 - 2.0 * (m // 2), (10.0 if m % 2 == 0 else 5.0)
        qI.append([0.0, y, z])
        qF.append([20.0, y, z])
    return qI, qF


# ---------------------------------------------------------------------- validation
_POSITIVE = ("T", "dt", "Vmax", "alpha", "w0", "sigma2", "B", "rho", "A", "s", "W", "Omega", "R")
_NONNEGATIVE = (
    "P_WPT",
    "Pb",
    "Pu_max",
    "Ps_max",
    "P_max",
    "S",
    "I",
    "delta",
    "flight_energy_scale",
    "E0",
    "cache_gain_offset",
)
_UNIT_INTERVAL = ("c_r", "mu", "eta", "penalty")


def _coerce(name: str, value: Any, annotation: Any) -> Any:
    """Turn a raw value into the field's type, or raise naming the parameter."""
    kind = str(annotation)
    if name == "M":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ParameterTypeError(f"parameter 'M' must be an integer >= 1, got {value!r}")
        if not math.isfinite(value) or not float(value).is_integer() or value < 1:
            raise ScenarioError(f"parameter 'M' must be an integer >= 1, got {value!r}")
        return int(value)
    if kind.startswith("tuple[Vec3"):
        arr = _numeric_array(name, value)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ScenarioError(
                f"parameter {name!r} must be a list of 3-D points (M, 3), got shape {arr.shape}"
            )
        return tuple(tuple(float(x) for x in row) for row in arr)
    if kind == "Vec3":
        arr = _numeric_array(name, value)
        if arr.shape != (3,):
            raise ScenarioError(f"parameter {name!r} must be a 3-D point [x, y, z], got shape {arr.shape}")
        return tuple(float(x) for x in arr)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterTypeError(f"parameter {name!r} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"parameter {name!r} must be finite, got {value}")
    return value


def _numeric_array(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterTypeError(f"parameter {name!r} must hold numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"parameter {name!r} must be finite, got {value!r}")
    return arr


def _validate(sc: Scenario) -> None:
    for name in _POSITIVE:
        if getattr(sc, name) <= 0:
            raise ScenarioError(f"parameter {name!r} must be > 0, got {getattr(sc, name)}")
    for name in _NONNEGATIVE:
        if getattr(sc, name) < 0:
            raise ScenarioError(f"parameter {name!r} must be >= 0, got {getattr(sc, name)}")
    for name in _UNIT_INTERVAL:
        if not 0.0 <= getattr(sc, name) <= 1.0:
            raise ScenarioError(f"parameter {name!r} must lie in [0, 1], got {getattr(sc, name)}")
    ratio = sc.T / sc.dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ScenarioError(
            f"T/dt must be a positive integer (the number of slots N), got T={sc.T}, dt={sc.dt}"
        )
    if round(ratio) > MAX_SLOTS:
        raise ScenarioError(
            f"the number of slots N = T/dt = {ratio:.6g} (T={sc.T}, dt={sc.dt}) exceeds "
            f"{MAX_SLOTS}; raise dt or lower T"
        )
    lo, hi = np.asarray(sc.box_lo), np.asarray(sc.box_hi)
    if np.any(lo >= hi):
        raise ScenarioError(f"flight box: box_lo {sc.box_lo} must be below box_hi {sc.box_hi} in every axis")
    for name in ("Ws", "Wd", "box_lo"):
        if getattr(sc, name)[2] < 0:
            raise ScenarioError(
                f"parameter {name!r} has height z = {getattr(sc, name)[2]} m; heights must be >= 0 (the ground is z = 0)"
            )
    for name in ("Ws", "Wd"):
        node = np.asarray(getattr(sc, name))
        if np.all((node >= lo) & (node <= hi)):
            raise ScenarioError(
                f"parameter {name!r} = {list(getattr(sc, name))} lies inside the flight box "
                f"[{lo.tolist()}, {hi.tolist()}]: a UAV could reach distance 0, where the rates (21), (22) "
                "and the harvested energy (7) are infinite; put the ground nodes below the box floor box_lo z"
            )
    for name in ("qI", "qF"):
        pts = np.asarray(getattr(sc, name))
        if len(pts) != sc.M:
            raise ScenarioError(f"parameter {name!r} has {len(pts)} points; expected M = {sc.M}")
        outside = np.flatnonzero(np.any((pts < lo) | (pts > hi), axis=1))
        if outside.size:
            m = int(outside[0])
            raise ScenarioError(
                f"{name}[{m}] = {pts[m].tolist()} lies outside the flight box [{lo.tolist()}, {hi.tolist()}]"
            )
    reach = np.linalg.norm(np.asarray(sc.qF) - np.asarray(sc.qI), axis=1)
    far = np.flatnonzero(reach > sc.Vmax * sc.T * (1 + 1e-12))
    if far.size:
        m = int(far[0])
        raise ScenarioError(
            f"UAV {m}: end point qF is {reach[m]:.3f} m from its start, farther than Vmax*T = {sc.Vmax * sc.T:.3f} m"
        )


def _toml_value(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value
