"""Tables of pytest-benchmark `--benchmark-json` files (groups kernels, ga, bcd, end-to-end)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from skycache.bench.report.table import MISSING, Table, fmt_s
from skycache.errors import SkycacheError
from skycache.paths import read_text

SHOWN_EXTRA = (
    "backend",
    "device",
    "device_name",
    "M",
    "N",
    "T",
    "P",
    "population",
    "generations",
    "slot_evals_per_s",
    "throughput_mbit",
)
"""``extra_info`` keys shown as columns when present (nested ``scenario`` sizes are flattened)."""


class BenchmarkFileError(SkycacheError, ValueError):
    """A ``--benchmarks`` file is missing or is not pytest-benchmark JSON."""


def load_benchmarks(path: str | Path) -> dict[str, Any]:
    """Read a pytest-benchmark JSON file, checking it has a ``benchmarks`` list."""
    text = read_text(path, "benchmark file", BenchmarkFileError, expected="a pytest --benchmark-json file")
    path = Path(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BenchmarkFileError(f"benchmark file {str(path)!r} is not JSON: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("benchmarks"), list):
        raise BenchmarkFileError(
            f"benchmark file {str(path)!r} has no 'benchmarks' list (use pytest --benchmark-json)"
        )
    return data


def benchmark_tables(data: dict[str, Any], source: str) -> list[Table]:
    """One table per benchmark group: mean / stddev / min / rounds and the recorded sizes."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for bench in data["benchmarks"]:
        groups.setdefault(bench.get("group") or "(no group)", []).append(bench)
    machine = data.get("machine_info", {})
    where = " ".join(str(machine.get(k, "")) for k in ("node", "processor")).strip() or "unknown machine"
    cpu = (machine.get("cpu") or {}).get("brand_raw")
    tables = []
    for name, benches in groups.items():
        extra_keys = [k for k in SHOWN_EXTRA if any(k in _flat_extra(b) for b in benches)]
        headers = ["benchmark", "mean [s]", "stddev [s]", "min [s]", "rounds"] + extra_keys
        cells, rows = [], []
        for b in benches:
            stats = b.get("stats", {})
            extra = _flat_extra(b)
            cells.append(
                [
                    f"`{b.get('name', '?')}`",
                    fmt_s(stats.get("mean")),
                    fmt_s(stats.get("stddev")),
                    fmt_s(stats.get("min")),
                    str(stats.get("rounds", MISSING)),
                ]
                + [_show(extra.get(k)) for k in extra_keys]
            )
            rows.append(
                {
                    "name": b.get("name"),
                    "group": name,
                    "params": b.get("params"),
                    "stats": {k: stats.get(k) for k in ("mean", "stddev", "min", "max", "median", "rounds")},
                    "extra_info": b.get("extra_info", {}),
                }
            )
        notes = [f"From `{source}` ({data.get('datetime', 'no date')}, {where}{', ' + cpu if cpu else ''})."]
        tables.append(Table(f"pytest-benchmark group `{name}`", headers, cells, rows, notes))
    return tables


def _flat_extra(bench: dict[str, Any]) -> dict[str, Any]:
    extra = dict(bench.get("extra_info") or {})
    scenario = extra.pop("scenario", None)
    if isinstance(scenario, dict):
        for k, v in scenario.items():
            extra.setdefault(k, v)
    return extra


def _show(value: Any) -> str:
    if value is None:
        return MISSING
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
