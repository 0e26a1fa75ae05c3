"""A candidate solution of P1 — trajectories, DTS ratios and powers — with checks and file I/O.

Solution files (``.npz``/``.json``) embed the scenario they solve and their provenance; reading one
checks everything and reports a malformed file in one line (``docs/files.md``).
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skycache.arguments import require
from skycache.errors import ParameterValueError, ShapeError, SkycacheError, SolutionFileError
from skycache.evaluation import NEGATIVE_POWER_TOL
from skycache.paths import as_path, check_input_dir, check_input_file, check_output_file
from skycache.provenance import finite_json, provenance, write_atomic
from skycache.scenario import Scenario
from skycache.units import dbm_to_w

INITIAL_ALTITUDE = 5.0
"""Altitude [m] of the midpoint of the authors' initial trajectory (MODEL.md section 8)."""
INITIAL_TAU = 0.5
INITIAL_PS_DBM = 16.0
INITIAL_PU = 5e-3


def check_array(name: str, value: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as float64 of exactly ``shape`` with finite entries, else a :class:`ShapeError`."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ShapeError(f"{name} has shape {arr.shape}; expected {what} = {shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(
            f"{name} holds NaN or inf (first at index {np.argwhere(~np.isfinite(arr))[0].tolist()})"
        )
    return arr


@dataclass(frozen=True)
class Solution:
    """Waypoints ``q (M, N+1, 3)`` [m] and per-slot ``tau``, ``Pu``, ``Ps`` ``(M, N)`` (tau in [0,1], powers [W]).

    ``tau`` is the transmit fraction of each slot (MODEL.md section 9); slot n flies q[n-1] -> q[n].
    """

    q: np.ndarray
    tau: np.ndarray
    Pu: np.ndarray
    Ps: np.ndarray

    def __post_init__(self) -> None:
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 3 or q.shape[2] != 3 or q.shape[1] < 2:
            raise ShapeError(f"q has shape {q.shape}; expected (M, N+1, 3) with N >= 1")
        M, N = q.shape[0], q.shape[1] - 1
        if M < 1:
            raise ShapeError(f"q has shape {q.shape}: M = 0 UAVs; a solution needs M >= 1")
        object.__setattr__(self, "q", check_array("q", q, (M, N + 1, 3), "(M, N+1, 3)"))
        for name in ("tau", "Pu", "Ps"):
            object.__setattr__(self, name, check_array(name, getattr(self, name), (M, N), "(M, N)"))
        for name in ("Pu", "Ps"):
            arr = getattr(self, name)
            low = arr < -NEGATIVE_POWER_TOL
            if np.any(low):
                at = tuple(int(i) for i in np.argwhere(low)[0])
                raise ParameterValueError(
                    f"{name}{list(at)} = {arr[at]:g} W is negative; powers must be >= 0 (29e; the rates "
                    "(21), (22) are undefined below 0)"
                )

    @property
    def M(self) -> int:
        """Number of UAVs."""
        return self.q.shape[0]

    @property
    def N(self) -> int:
        """Number of slots."""
        return self.q.shape[1] - 1

    def check_matches(self, scenario: Scenario, source: str = "solution") -> Solution:
        """Raise :class:`SolutionFileError` unless M and N equal the scenario's; returns self."""
        require(scenario, Scenario, "scenario")
        if (self.M, self.N) != (scenario.M, scenario.N):
            raise SolutionFileError(
                f"{source} has M={self.M}, N={self.N}; the scenario needs M={scenario.M}, "
                f"N={scenario.N} (T={scenario.T} s, dt={scenario.dt} s)"
            )
        return self

    @classmethod
    def initial(cls, scenario: Scenario) -> Solution:
        """The authors' initial point (MODEL.md section 8), clipped to the scenario's bounds.

        Two straight segments per UAV, start -> midpoint of Ws and Wd at 5 m altitude -> end, with
        N+1 waypoints (the first floor(N/2) slots on the first segment); tau = 0.5, Ps = 16 dBm,
        Pu = 5 mW, then Pu <= Pu_max, Ps <= min(Ps_max, P_max - Pu).
        """
        N, M = require(scenario, Scenario, "scenario").N, scenario.M
        mid = 0.5 * (np.asarray(scenario.Ws) + np.asarray(scenario.Wd))
        mid[2] = INITIAL_ALTITUDE
        mid = np.clip(mid, scenario.box_lo, scenario.box_hi)
        half = N // 2
        q = np.empty((M, N + 1, 3))
        for m in range(M):
            start, end = scenario.qI_array[m], scenario.qF_array[m]
            q[m, : half + 1] = start + np.linspace(0.0, 1.0, half + 1)[:, None] * (mid - start)
            q[m, half:] = mid + np.linspace(0.0, 1.0, N - half + 1)[:, None] * (end - mid)
        Pu = min(INITIAL_PU, scenario.Pu_max)
        Ps = max(0.0, min(dbm_to_w(INITIAL_PS_DBM), scenario.Ps_max, scenario.P_max - Pu))
        tau = np.full((M, N), INITIAL_TAU)
        return cls(q=q, tau=tau, Pu=np.full((M, N), Pu), Ps=np.full((M, N), Ps))

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | Path, scenario: Scenario | None = None, solver: dict | None = None) -> Path:
        """Write ``.npz`` (binary) or ``.json`` (text), by suffix; both exact (float64), written atomically.

        The file carries the format tag, the arrays, the scenario they solve (when given: ``evaluate``
        then needs no scenario options), the solver's description (when given) and the provenance of
        :func:`skycache.provenance.provenance`. Layout: ``docs/files.md``.
        """
        path = as_path(path, "solution file")
        if path.suffix not in SUFFIXES:
            raise SolutionFileError(f"solution file {str(path)!r}: suffix must be .npz or .json")
        if scenario is not None:
            require(scenario, Scenario, "scenario")
            self.check_matches(scenario, "the solution")
        check_output_file(path, "solution file", SolutionFileError)
        meta = {
            "scenario": scenario.to_dict() if scenario is not None else None,
            "solver": solver,
            "provenance": provenance(),
        }
        meta = {k: v for k, v in meta.items() if v is not None}
        arrays = {k: getattr(self, k) for k in ARRAYS}
        if path.suffix == ".npz":
            buf = io.BytesIO()
            np.savez(
                buf,
                format=np.array(FORMAT),
                **arrays,
                **{k: np.array(finite_json(v, indent=None)) for k, v in meta.items()},
            )
            return _write(path, buf.getvalue())
        payload = {
            "format": FORMAT,
            "M": self.M,
            "N": self.N,
            **{k: v.tolist() for k, v in arrays.items()},
            **meta,
        }
        return _write(path, finite_json(payload, indent=None))

    @classmethod
    def load(cls, path: str | Path, scenario: Scenario | None = None) -> Solution:
        """Read a solution file or run folder (:meth:`SolutionFile.read`); check M and N against ``scenario``.

        Without ``scenario`` the file's embedded scenario (if any) has been checked already.
        """
        file = SolutionFile.read(path)
        if scenario is None:
            return file.solution
        return file.solution.check_matches(scenario, f"solution file {str(file.path)!r}")


FORMAT = "skycache-solution-1"
"""Format tag of every solution file (``format`` key of the JSON, ``format`` entry of the npz)."""
ARRAYS = ("q", "tau", "Pu", "Ps")
META = ("scenario", "solver", "provenance")
"""Optional entries: the embedded scenario (flat parameter mapping), the solver, the provenance."""
SUFFIXES = (".npz", ".json")
EXPECTED = "a .npz or .json solution file written by skycache, or a run folder"
RUN_FILES = ("solution.npz", "solution.json")
"""What a run folder of ``skycache solve`` holds, in the order a folder is read."""
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_JSON_KINDS = {
    list: "array",
    str: "string",
    int: "number",
    float: "number",
    bool: "boolean",
    type(None): "null",
}


@dataclass(frozen=True)
class SolutionFile:
    """A solution file as read: the solution, its embedded scenario (None in files without one) and metadata."""

    path: Path
    solution: Solution
    scenario: Scenario | None
    solver: dict
    provenance: dict

    @classmethod
    def read(cls, path: str | Path) -> SolutionFile:
        """Read ``path``: a ``.npz``/``.json`` written by :meth:`Solution.save`, or a run folder holding one.

        Every malformed file raises one :class:`SolutionFileError` naming the file and what is wrong
        (empty, truncated, not a zip/JSON, wrong top-level type, missing or wrong format tag, missing
        array, wrong shape, NaN, negative power, invalid embedded scenario). Pickled data is never loaded.
        """
        path = _resolve(path)
        try:
            size = path.stat().st_size
            raw = (_read_npz if path.suffix == ".npz" else _read_json)(path, size)
        except OSError as exc:
            raise _bad(path, f"cannot be read ({exc.strerror or exc})") from None
        return _parse(path, raw)


def _write(path: Path, data: bytes | str) -> Path:
    try:
        return write_atomic(path, data)
    except OSError as exc:
        raise _bad(path, f"cannot be written ({exc.strerror or exc})") from None


def _bad(path: Path, what: str) -> SolutionFileError:
    return SolutionFileError(f"solution file {str(path)!r} {what}")


def _resolve(path: str | Path) -> Path:
    """The solution file of ``path``: itself, or the first of :data:`RUN_FILES` in a run folder
    (checked by :mod:`skycache.paths`: not below a file, no link loop, readable, not empty)."""
    path = as_path(path, "solution file")
    if path.is_dir():
        check_input_dir(path, "run folder", SolutionFileError)
        for name in RUN_FILES:
            if (path / name).exists() or (path / name).is_symlink():
                return check_input_file(path / name, "solution file", SolutionFileError, empty_ok=True)
        raise SolutionFileError(f"run folder {str(path)!r} holds neither {' nor '.join(RUN_FILES)}")
    check_input_file(path, "solution file", SolutionFileError, empty_ok=True, expected=EXPECTED)
    if path.suffix not in SUFFIXES:
        raise SolutionFileError(f"solution file {str(path)!r}: suffix must be .npz or .json")
    return path


def _read_npz(path: Path, size: int) -> dict[str, Any]:
    """The entries of an ``.npz`` (arrays as arrays, the string entries as str), never unpickling."""
    if size == 0:
        raise _bad(path, "is empty (0 bytes)")
    with path.open("rb") as fh:
        head = fh.read(8)
    if head[:4] not in _ZIP_MAGIC:
        kind = (
            "a single .npy array"
            if head.startswith(b"\x93NUMPY")
            else f"not a zip archive (it starts with {head!r})"
        )
        raise _bad(path, f"is not an .npz archive: it is {kind}")
    raw: dict[str, Any] = {}
    try:
        with np.load(path, allow_pickle=False) as data:
            for name in data.files:
                if name in ("format", *ARRAYS, *META):
                    raw[name] = _npz_entry(path, data, name)
    except SolutionFileError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise _bad(path, f"is truncated or damaged ({_no_pickle_advice(exc)})") from None
    for name in ("format", *META):
        if name in raw:
            value = raw[name]
            if value.dtype.kind != "U" or value.ndim != 0:
                raise _bad(
                    path,
                    f"has a {name!r} entry of dtype {value.dtype} and shape {value.shape}; "
                    "expected one string",
                )
            raw[name] = str(value)
    for name in META:
        if name in raw:
            try:
                raw[name] = json.loads(raw[name])
            except json.JSONDecodeError as exc:
                raise _bad(
                    path, f"has a {name!r} entry that is not valid JSON ({exc.msg} at character {exc.pos})"
                ) from None
    return raw


def _npz_entry(path: Path, data: Any, name: str) -> np.ndarray:
    try:
        return data[name]
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as exc:
        raise _bad(path, f"has an unreadable entry {name!r} ({_no_pickle_advice(exc)})") from None


def _no_pickle_advice(exc: Exception) -> str:
    """The error text, except numpy's advice to allow pickles, which skycache never follows."""
    text = str(exc)
    if "pickle" in text.lower() or "object arrays" in text.lower():
        return "it holds pickled Python objects, which skycache never loads"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _read_json(path: Path, size: int) -> dict[str, Any]:
    if size == 0:
        raise _bad(path, "is empty (0 bytes)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise _bad(path, "is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise _bad(path, f"is not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    if not isinstance(data, dict):
        raise _bad(
            path,
            f"holds a JSON {_JSON_KINDS.get(type(data), type(data).__name__)}; expected an object "
            f"with the keys format, {', '.join(ARRAYS)}",
        )
    return data


def _parse(path: Path, raw: dict[str, Any]) -> SolutionFile:
    """Check the entries of a file and build the :class:`SolutionFile`."""
    fmt = raw.get("format")
    if fmt is None:
        raise _bad(path, f"has no format tag; expected format {FORMAT!r} (not a skycache solution file?)")
    if fmt != FORMAT:
        raise _bad(path, f"has format {fmt!r}; this skycache reads format {FORMAT!r}")
    missing = [k for k in ARRAYS if k not in raw]
    if missing:
        raise _bad(
            path,
            f"lacks the array{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(a solution holds {', '.join(ARRAYS)})",
        )
    for name in META:
        if name in raw and not isinstance(raw[name], dict):
            raise _bad(
                path,
                f"has a {name!r} entry of JSON type {_JSON_KINDS.get(type(raw[name]), '?')}; "
                "expected an object",
            )
    scenario = None
    if "scenario" in raw:
        try:
            scenario = Scenario.from_dict(raw["scenario"])
        except SkycacheError as exc:
            raise _bad(path, f"embeds an invalid scenario: {exc}") from None
    arrays = {}
    for name in ARRAYS:
        try:
            arrays[name] = np.asarray(raw[name], dtype=float)
        except (TypeError, ValueError):
            raise _bad(path, f"has a non-numeric or ragged array {name!r}") from None
    M, N, source = _sizes(path, raw, scenario, arrays["q"])
    for name, shape, what in (
        ("q", (M, N + 1, 3), "(M, N+1, 3)"),
        ("tau", (M, N), "(M, N)"),
        ("Pu", (M, N), "(M, N)"),
        ("Ps", (M, N), "(M, N)"),
    ):
        arr = arrays[name]
        if arr.shape != shape:
            raise _bad(
                path,
                f"has array {name!r} of shape {arr.shape}; expected {what} = {shape} "
                f"(M = {M}, N = {N} from {source})",
            )
        if not np.all(np.isfinite(arr)):
            raise _bad(
                path,
                f"has NaN or inf in {name!r} (first at index {np.argwhere(~np.isfinite(arr))[0].tolist()})",
            )
    for name in ("Pu", "Ps"):
        if np.any(arrays[name] < 0.0):
            at = np.argwhere(arrays[name] < 0.0)[0]
            raise _bad(
                path,
                f"has a negative power {name}[{', '.join(map(str, at))}] = {arrays[name][tuple(at)]:g} W; "
                "powers must be >= 0 (29e; the rates (21), (22) are undefined below 0)",
            )
    return SolutionFile(path, Solution(**arrays), scenario, raw.get("solver", {}), raw.get("provenance", {}))


def _sizes(path: Path, raw: dict[str, Any], scenario: Scenario | None, q: np.ndarray) -> tuple[int, int, str]:
    """(M, N, where they come from): the embedded scenario, else the file's M and N, else q's shape."""
    stated = (raw.get("M"), raw.get("N"))
    if stated != (None, None) and not all(
        isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in stated
    ):
        raise _bad(path, f"has M = {stated[0]!r}, N = {stated[1]!r}; expected two integers >= 1")
    if scenario is not None:
        if stated != (None, None) and stated != (scenario.M, scenario.N):
            raise _bad(
                path,
                f"says M = {stated[0]}, N = {stated[1]}; its embedded scenario has "
                f"M = {scenario.M}, N = {scenario.N}",
            )
        return scenario.M, scenario.N, "its embedded scenario"
    if stated != (None, None):
        return stated[0], stated[1], "its M and N"
    if q.ndim != 3 or q.shape[2] != 3 or q.shape[1] < 2:
        raise _bad(path, f"has array 'q' of shape {q.shape}; expected (M, N+1, 3) with N >= 1")
    return q.shape[0], q.shape[1] - 1, "q"
