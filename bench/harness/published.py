"""The paper's published numbers, shipped as package data (``skycache/data/published.toml``).

The file is a verbatim copy of the numbers of the paper's tables and of the series behind its
figures (the authors' plotting scripts); throughput in Mbit, times in s. It is the only place
the report takes a number from that the harness did not measure.
"""

from __future__ import annotations

import functools
import tomllib
from importlib import resources
from typing import Any


@functools.cache
def published() -> dict[str, Any]:
    """Every table of ``published.toml`` by name (``table_gpu``, ``fig_cache``, ...)."""
    return tomllib.loads(resources.files("skycache").joinpath("data/published.toml").read_text())


def series(table: str, key: str) -> list[float]:
    """One published column, e.g. ``series("table_gpu", "bcd_cpu_s")``."""
    return [float(v) for v in published()[table][key]]


def lookup(table: str, x_key: str, x: float, key: str) -> float | None:
    """The published value of ``key`` at ``x_key == x`` (None where the paper has no such point)."""
    data = published()[table]
    for xv, yv in zip(data[x_key], data.get(key, []), strict=False):
        if abs(float(xv) - float(x)) < 1e-9:
            return float(yv)
    return None
