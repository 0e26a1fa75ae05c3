"""The exception tree of skycache.

Every error a user can cause is a :class:`SkycacheError`; each also derives from the builtin
exception a Python user would expect (``ValueError`` for a bad value, ``TypeError`` for a value
of the wrong kind), so ``except ValueError`` keeps working. Messages are one line: what failed,
what is allowed, and a hint where one helps. The CLI prints them on stderr and exits with 2.
"""

from __future__ import annotations


class SkycacheError(Exception):
    """Base class of every error skycache raises on purpose."""


class ScenarioError(SkycacheError, ValueError):
    """A scenario parameter is unknown, out of range or inconsistent with the others."""


class ConfigError(SkycacheError, ValueError):
    """A solver option (GAConfig, BCDConfig, DRLConfig, ...) has a wrong type or an out-of-range value."""


class ConfigTypeError(ConfigError, TypeError):
    """A solver's config is an object of another class (a ``ConfigError`` and a ``TypeError``)."""


class ParameterTypeError(SkycacheError, TypeError):
    """A scenario parameter or option has a non-numeric (or otherwise wrong-kind) value."""


class ShapeError(SkycacheError, ValueError):
    """An array has the wrong shape, or holds NaN/inf, for the scenario it is used with."""


class SolutionFileError(SkycacheError, ValueError):
    """A solution file is missing, unreadable, or does not match the scenario's M and N."""


class PathError(SkycacheError, ValueError):
    """A file or folder argument does not exist, is of the wrong kind (a folder where a file is
    expected, a path below a regular file, a link loop), cannot be read or written, or is not text
    (:mod:`skycache.paths`)."""


class PathTypeError(SkycacheError, TypeError):
    """A file or folder argument is not a path at all (not a str or ``os.PathLike``, or empty)."""


class OutputError(PathError):
    """An output path cannot take the results (a file, unwritable, or holding a run not to be overwritten)."""


class OutputStreamError(SkycacheError, OSError):
    """Standard output cannot be written (closed, or the disk/device behind it is full)."""


class ParameterValueError(SkycacheError, ValueError):
    """An argument of a public function is out of range or inconsistent with the others."""


class ArgumentTypeError(SkycacheError, TypeError):
    """An argument of a public function is of the wrong kind (not a Scenario, Scheme, Solution, ...)."""


class BackendUnavailableError(SkycacheError, RuntimeError):
    """The requested compute backend or device is not installed or not visible."""


class SolverFailedError(SkycacheError, RuntimeError):
    """A convex solver call failed or returned a status other than optimal."""


class InfeasibleError(SkycacheError, ValueError):
    """The scenario admits no feasible point for the requested operation."""


class SolveInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped a solver at a safe point: ``results`` holds its best so far (status
    "interrupted"), each evaluated by the float64 reference like a finished result. A
    ``KeyboardInterrupt`` (not a :class:`SkycacheError`), so a caller that does not look for the
    results stops as before."""

    def __init__(self, message: str, results: list) -> None:
        super().__init__(message)
        self.results = results
