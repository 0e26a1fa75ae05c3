"""Checks of the arguments of public functions: the right kind of object, named by its parameter.

A value of the wrong kind where a :class:`~skycache.scenario.Scenario`, a
:class:`~skycache.schemes.Scheme`, a :class:`~skycache.solution.Solution` or a config dataclass is
expected raises :class:`~skycache.errors.ArgumentTypeError` (a ``TypeError``) naming the parameter
and how to make the right object, never an ``AttributeError`` from deep inside a solver.
"""

from __future__ import annotations

from typing import Any, TypeVar

from skycache.errors import ArgumentTypeError

T = TypeVar("T")

HOW = {
    "Scenario": "Scenario.preset(...), Scenario.from_toml(...)",
    "Scheme": "skycache.schemes.make_scheme(scenario, 'com')",
    "Solution": "Solution.initial(scenario), Solution.load(path)",
}
"""How to make an object of each public class, for the message."""


def require(value: Any, cls: type[T], name: str) -> T:
    """``value`` if it is a ``cls``, else an :class:`ArgumentTypeError` naming parameter ``name``."""
    if not isinstance(value, cls):
        how = HOW.get(cls.__name__)
        raise ArgumentTypeError(
            f"{name} must be a {cls.__module__.split('.')[0]}.{cls.__name__}"
            f"{f' ({how})' if how else ''}, got {type(value).__name__}"
            + (f" {value!r}" if isinstance(value, (str, int, float)) and len(repr(value)) < 40 else "")
        )
    return value
