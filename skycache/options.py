"""Checks of solver options (the config dataclasses of the solvers), with one-line messages.

Every check accepts Python and numpy scalars (never ``bool`` where a number is meant) and raises
:class:`~skycache.errors.ConfigError` as ``"<SOLVER> option <name> = <value>: <rule>"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from skycache.errors import ConfigError


def refuse(solver: str, name: str, value: Any, rule: str) -> ConfigError:
    """The one-line error of option ``name`` of ``solver`` ("GA", "NLP"): its value and the rule it breaks."""
    return ConfigError(f"{solver} option {name} = {value!r}: {rule}")


def integer(solver: str, name: str, value: Any, low: int, high: int | None = None, hint: str = "") -> int:
    """``value`` as an ``int`` if it is an integer (Python or numpy, not bool) in ``[low, high]``."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise refuse(solver, name, value, f"must be an integer {span}{hint}")
    return int(value)


def number(
    solver: str,
    name: str,
    value: Any,
    low: float,
    high: float = math.inf,
    hint: str = "",
    open_low: bool = False,
) -> float:
    """``value`` as a ``float`` if it is a finite real (Python or numpy, not bool) from ``low``
    (excluded when ``open_low``) to ``high``."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    x = float(value) if ok else math.nan
    if not (math.isfinite(x) and (x > low if open_low else x >= low) and x <= high):
        span = (
            ("> " if open_low else ">= ") + f"{low:g}"
            if high == math.inf
            else f"in {'(' if open_low else '['}{low:g}, {high:g}]"
        )
        raise refuse(solver, name, value, f"must be a finite number {span}{hint}")
    return x
