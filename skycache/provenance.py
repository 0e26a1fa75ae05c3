"""Where a result file came from, and how it is written so that nothing in it is lost or misread.

- :func:`provenance`: versions (Python, skycache, numpy and the compute/solver packages this process
  imported, plus the git commit of a source checkout), the machine, the command line and the time.
- :func:`installed_versions`: what a benchmark records, every installed package of the same list.
- :func:`utc_now`: the one clock of stored rows, records and report headers.
- :func:`write_atomic`: a file appears complete or not at all (temporary file, then ``os.replace``).
- :func:`finite_json`: strict JSON text; NaN and infinity become ``null`` and are listed explicitly.

>>> text = finite_json({"F": [1.0, float("nan")]})
>>> "NaN" in text, '"non_finite"' in text
(False, True)
"""

from __future__ import annotations

import datetime as _dt
import functools
import importlib.metadata
import json
import math
import os
import platform
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

IMPORTED_PACKAGES = {
    "warp": "warp-lang",
    "taichi": "taichi",
    "cvxpy": "cvxpy",
    "clarabel": "clarabel",
    "highspy": "highspy",
    "casadi": "casadi",
    "torch": "torch",
    "stable_baselines3": "stable-baselines3",
}
"""Module -> distribution of the packages whose version is recorded when this process imported them."""


def provenance() -> dict[str, Any]:
    """The provenance record of a file written now (JSON-ready).

    Keys: ``versions`` (name -> version; ``git`` is the commit of the checkout, ``+dirty`` with
    local changes, absent outside git), ``machine``, ``command`` (``sys.argv``), ``created_at`` (UTC).
    """
    return {
        "versions": versions(),
        "machine": machine_info(),
        "command": list(sys.argv),
        "created_at": utc_now(),
    }


def utc_now(readable: bool = False) -> str:
    """The time now in UTC: ISO 8601 to the second (``2026-12-22T04:15:23+00:00``), the form every
    stored row and provenance record uses; ``readable`` gives ``2026-12-22 04:15 UTC`` for report headers.
    """
    now = _dt.datetime.now(_dt.UTC)
    return now.strftime("%Y-%m-%d %H:%M UTC") if readable else now.isoformat(timespec="seconds")


def versions() -> dict[str, str]:
    """Python, skycache, numpy, every package of :data:`IMPORTED_PACKAGES` imported so far, and git."""
    out = {
        "python": platform.python_version(),
        "skycache": _distribution_version("skycache"),
        "numpy": np.__version__,
    }
    for module, dist in IMPORTED_PACKAGES.items():
        if module in sys.modules:
            out[dist] = _distribution_version(dist, sys.modules[module])
    commit = git_commit()
    if commit:
        out["git"] = commit
    return out


def installed_versions(*extra: str) -> dict[str, str]:
    """Python, skycache, numpy, the installed version of every distribution of :data:`IMPORTED_PACKAGES`
    whether imported or not (absent ones are left out), of the distributions ``extra`` (a measurement's
    tools, e.g. ``pytest-benchmark``), and git: what a benchmark records, so that a number can be traced
    to the packages it could have used.
    """
    out = {"python": platform.python_version()}
    for dist in ("skycache", "numpy", *IMPORTED_PACKAGES.values(), *extra):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    commit = git_commit()
    if commit:
        out["git"] = commit
    return out


def _distribution_version(dist: str, module: Any = None) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return str(getattr(module, "__version__", "unknown"))


@functools.cache
def git_commit() -> str | None:
    """Short commit of the skycache source checkout (``+dirty`` with local changes), None outside one.

    Only a checkout whose top level holds this package's folder counts, so an installed copy that
    happens to lie inside some other repository records no commit.
    """
    root = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != root:
            return None
        sha = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty else sha


@functools.cache
def machine_info() -> dict[str, Any]:
    """Host name, CPU model, usable cores, memory [GiB], OS and architecture of this machine."""
    info: dict[str, Any] = {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "arch": platform.machine(),
    }
    mem = memory_gib()
    if mem is not None:
        info["memory_gib"] = mem
    return info


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def memory_gib() -> float | None:
    """Total memory [GiB] (``/proc/meminfo``), None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                return round(int(line.split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


# ---------------------------------------------------------------------- writing
def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    A reader sees either the previous file or the complete new one, never a partial write (an
    interrupted write leaves no temporary file behind).
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide the file from the user's group
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def finite_json(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (no ``NaN``/``Infinity`` tokens).

    Each non-finite float becomes ``null``; when there is any and ``obj`` is a dict, a top-level
    ``"non_finite"`` object maps its location (e.g. ``"constraints.29b.margin[0]"``) to ``"nan"``,
    ``"inf"`` or ``"-inf"``, so a missing number is never silent. NumPy scalars and arrays become
    plain JSON values.
    """
    found: dict[str, str] = {}
    clean = _finite(obj, "", found)
    if found and isinstance(clean, dict):
        clean["non_finite"] = found
    return json.dumps(clean, indent=indent, allow_nan=False)


def _finite(value: Any, where: str, found: dict[str, str]) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, dict):
        return {str(k): _finite(v, f"{where}.{k}" if where else str(k), found) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v, f"{where}[{i}]", found) for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        found[where] = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return None
    return value
