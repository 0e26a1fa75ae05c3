"""Options of the block coordinate descent (Algorithm 1): :class:`BCDConfig`, validated on construction."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycache.errors import ConfigError

DTS_METHODS = ("closed-form", "lp")
ACCEPTANCE_MODES = ("monotone", "paper")
"""How a block update is accepted (docs/bcd.md): never lowering F and stopping on the best point, or as printed."""
START_SETS = ("initial", "structured")
"""Named start sets: the authors' initial point alone, or every one of :data:`STRUCTURED_STARTS`."""
STRUCTURED_STARTS = ("initial", "mid", "bs-sink", "bs", "sink")
"""The start points of :mod:`bcd.starts`, in the order an integer ``starts = k`` takes them."""
DEFAULT_STARTS = 4
"""Starts per UAV under monotone acceptance when ``starts`` is None: the initial point, ``mid``,
``bs-sink`` and ``bs``; three (without ``bs``) missed the best-known result by more than 1 % at two
points of the ``figures`` experiment, 3D+OP at low P_WPT and 2D+2UAV at T = 30 s (docs/bcd.md)."""
RUN_ORDER = ("mid", "bs-sink", "bs", "initial", "sink")
"""The order in which a UAV's structured starts run when ``stall_starts`` is on (user starts before them):
the start that was best most often first. Over the 74 BCD points of the stored ``figures`` and
``algorithms`` runs (reports/cpu-2026-12-15) this order with ``stall_starts = 2`` keeps every point's
result and skips 15 % of the runs; the order ``initial`` first would stop before a better ``bs-sink`` or
``bs`` (up to 1.2 % lower with ``stall_starts = 1``) or skip nothing (2)."""
DEFAULT_STALL_STARTS = 2
"""Default of ``stall_starts``: a UAV takes no further start after two in a row that did not raise its best."""
PAPER_EPSILON = 1e-4
"""The paper's stopping tolerance of Algorithm 1 (``published.toml``): the default under paper acceptance."""
MONOTONE_EPSILON = 1e-5
"""The default stopping tolerance under monotone acceptance. The SCA steps gain little per iteration on
some paths, and 1e-4 stopped runs early: 2D+2UAV at T = 30 s (H = 10 m) ended 1.32 % below the NLP
with 1e-4, 0.08 % with 1e-5 (docs/bcd.md); the reference point at T = 20 s takes 3.8-4.0 s instead of 2.5 s."""
POWER_SURROGATES = ("exact", "paper")
CANON_BACKENDS = ("CPP", "SCIPY", "COO", "RUST")
"""cvxpy's canonicalisation backends (``cvxpy.settings.*_CANON_BACKEND``)."""
SCA_CONES = ("SOC", "ExpCone")
"""Cones of the SCA subproblems: the trajectory's path-loss powers need SOC, the power step's logs ExpCone."""
RESERVED_SOLVE_ARGUMENTS = ("solver", "verbose", "canon_backend", "warm_start")
"""``problem.solve`` arguments the BCD sets itself; ``solver_options`` may not repeat them."""


@dataclass(frozen=True)
class BCDConfig:
    """Settings of :func:`bcd.solve`; a wrong type or value raises a one-line :class:`~skycache.errors.ConfigError`.

    Numbers may be Python or numpy scalars (stored as ``int``/``float``); bools, strings, None
    (where not listed), NaN and inf are rejected. The cvxpy solver names are checked against the
    installed solvers and the cones the subproblems need, before any work is done.

    Attributes
    ----------
    tau_bounds : (low, high)   safeguard replacements of Theorem 1 (docs/model.md section 7),
                               ``0 <= low <= high <= 1``; the authors' (0.1, 0.9); (0.0, 1.0) turns
                               the safeguard into a clip.
    epsilon : float | None     in (0, 1): relative improvement of the true objective below which the
                               inner (DTS + trajectory) and the outer (power) loops stop. None = the
                               paper's :data:`PAPER_EPSILON` under paper acceptance, else
                               :data:`MONOTONE_EPSILON` (:meth:`stop_epsilon`).
    max_inner, max_outer : int >= 1: iteration caps of the two loops (per run: one UAV from one start).
    solver : str               installed cvxpy solver with second-order and exponential cones, for the
                               trajectory and power subproblems.
    lp_solver : str            installed cvxpy solver of the DTS linear program P1^tau.
    solver_options : dict      keyword arguments (str keys) passed to ``problem.solve`` of the
                               trajectory and power subproblems.
    canon_backend : str | None cvxpy canonicalisation backend, one of :data:`CANON_BACKENDS` ("COO"
                               compiles these problems about twice as fast as cvxpy's default here;
                               None = cvxpy's choice).
    dts : "closed-form" | "lp" DTS block. "closed-form": Theorem 1; under monotone acceptance the
                               exact LP P1^tau is offered too and the better admissible tau is kept,
                               under paper acceptance the LP only repairs a tau that breaks (29b)/(29d).
                               "lp": the exact LP alone.
    acceptance : "monotone" | "paper"   "monotone": an update is accepted only if it is admissible
                               (every constraint but (29c)) and does not lower F, and the loops stop
                               when the best point so far stops improving. "paper": any admissible
                               update is accepted and the loops stop when the current point stops
                               improving (Algorithm 1 as printed; the incumbent is still returned).
    starts : "initial" | "structured" | int | None   start points per UAV (:mod:`bcd.starts`):
                               the authors' initial point only; it and every structured start; or the
                               first k of :data:`STRUCTURED_STARTS`. None = "initial" under paper
                               acceptance, else the first :data:`DEFAULT_STARTS`.
                               ``solve(..., starts=[...])`` adds user starts.
    power_surrogate : "exact" | "paper"   exact concave log in the power objective and (29c), or the
                               SCA minoriser of ln(1+z) (see docs/bcd.md).
    workers : int | None       >= 1 worker processes over the runs (UAV and start pairs); None = min(runs, cores).
    verbose : int              0 silent, 1 one line per block update, 2 also the solver's log.
    stall_starts : int | None  >= 1: under monotone acceptance a UAV's user starts run first (always),
                               then its structured ones in :data:`RUN_ORDER`, which stop after this
                               many in a row that did not raise its best run
                               (feasible first, then F by more than 1e-6 relative); None = every start,
                               in the listed order (the authors' initial point first), as under paper
                               acceptance always. Default :data:`DEFAULT_STALL_STARTS`.
    """

    tau_bounds: tuple[float, float] = (0.1, 0.9)
    epsilon: float | None = None
    max_inner: int = 20
    max_outer: int = 10
    solver: str = "CLARABEL"
    lp_solver: str = "CLARABEL"
    solver_options: dict[str, Any] = field(default_factory=dict)
    canon_backend: str | None = "COO"
    dts: str = "closed-form"
    acceptance: str = "monotone"
    starts: str | int | None = None
    power_surrogate: str = "exact"
    workers: int | None = None
    verbose: int = 0
    stall_starts: int | None = DEFAULT_STALL_STARTS

    def __post_init__(self) -> None:
        values = {
            "tau_bounds": _tau_bounds(self.tau_bounds),
            "epsilon": None
            if self.epsilon is None
            else _real("epsilon", self.epsilon, "a number in (0, 1) or None", lambda x: 0.0 < x < 1.0),
            "max_inner": _integer("max_inner", self.max_inner, 1),
            "max_outer": _integer("max_outer", self.max_outer, 1),
            "solver_options": _solver_options(self.solver_options),
            "canon_backend": None
            if self.canon_backend is None
            else _choice("canon_backend", self.canon_backend, CANON_BACKENDS, or_none=True),
            "dts": _choice("dts", self.dts, DTS_METHODS),
            "acceptance": _choice("acceptance", self.acceptance, ACCEPTANCE_MODES),
            "starts": _starts(self.starts),
            "power_surrogate": _choice("power_surrogate", self.power_surrogate, POWER_SURROGATES),
            "workers": None if self.workers is None else _integer("workers", self.workers, 1, or_none=True),
            "verbose": _integer("verbose", self.verbose, 0, high=2),
            "stall_starts": None
            if self.stall_starts is None
            else _integer("stall_starts", self.stall_starts, 1, or_none=True),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)  # frozen: store the coerced value
        _check_cvxpy_solvers(self.solver, self.lp_solver)
        _check_solver_options(self.solver, self.solver_options)

    def stop_epsilon(self) -> float:
        """The loops' stopping tolerance: ``epsilon``, or by default :data:`PAPER_EPSILON` under paper
        acceptance and :data:`MONOTONE_EPSILON` under monotone acceptance."""
        if self.epsilon is not None:
            return self.epsilon
        return PAPER_EPSILON if self.acceptance == "paper" else MONOTONE_EPSILON

    def start_names(self) -> tuple[str, ...]:
        """The structured starts of a run, the authors' initial point first (``starts`` resolved)."""
        starts = self.starts
        if starts is None:
            starts = "initial" if self.acceptance == "paper" else DEFAULT_STARTS
        if starts == "structured":
            return STRUCTURED_STARTS
        return STRUCTURED_STARTS[: 1 if starts == "initial" else starts]

    def stall(self) -> int | None:
        """``stall_starts`` under monotone acceptance; None (every start, as listed) under paper acceptance."""
        return self.stall_starts if self.acceptance == "monotone" else None

    def run_order(self, names: list[str]) -> list[str]:
        """The order in which one UAV's starts ``names`` run: as listed without the stall rule
        (:meth:`stall`), else the user starts first, as listed (they always run: the stall rule
        counts from after them), then the structured ones in :data:`RUN_ORDER`."""
        if self.stall() is None:
            return list(names)
        rank = {name: k for k, name in enumerate(RUN_ORDER)}
        return sorted(names, key=lambda n: (rank.get(n, -1), names.index(n)))

    def n_workers(self, runs: int) -> int:
        """Worker processes for ``runs`` runs (UAV and start pairs): ``workers`` if given, never above ``runs``.

        Default ``min(runs, os.cpu_count())``: on the 2-core dev machine two processes solve the
        default eight runs at T = 20 in 3.8-4.0 s against 6.4-6.6 s in one (docs/bcd.md).
        """
        workers = self.workers if self.workers is not None else os.cpu_count() or 1
        return max(1, min(runs, workers))


def _starts(value: Any) -> str | int | None:
    if value is None or (isinstance(value, str) and value in START_SETS):
        return value
    if isinstance(value, str):
        raise _bad(
            "starts",
            f"one of {', '.join(START_SETS)}, an integer in [1, {len(STRUCTURED_STARTS)}] or None",
            value,
        )
    return _integer("starts", value, 1, len(STRUCTURED_STARTS), or_none=True, also=START_SETS)


def _bad(name: str, rule: str, value: Any) -> ConfigError:
    return ConfigError(f"BCD option {name} must be {rule}, got {value!r}")


def _integer(
    name: str,
    value: Any,
    low: int,
    high: int | None = None,
    or_none: bool = False,
    also: tuple[str, ...] = (),
) -> int:
    """``value`` as an ``int`` in [low, high] (Python or numpy integer, not bool); ``also`` names allowed strings."""
    rule = (
        (f"one of {', '.join(also)}, " if also else "")
        + (f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]")
        + (" or None" * or_none)
    )
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _bad(name, rule, value)
    if value < low or (high is not None and value > high):
        raise _bad(name, rule, value)
    return int(value)


def _real(name: str, value: Any, rule: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a finite ``float`` for which ``ok`` holds (Python or numpy real, not bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _bad(name, rule, value)
    if not math.isfinite(value) or not ok(float(value)):
        raise _bad(name, rule, value)
    return float(value)


def _choice(name: str, value: Any, choices: tuple[str, ...], or_none: bool = False) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _bad(name, f"one of {', '.join(choices)}" + (" or None" * or_none), value)
    return value


def _tau_bounds(value: Any) -> tuple[float, float]:
    rule = "two numbers (low, high) with 0 <= low <= high <= 1"
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2:
        raise _bad("tau_bounds", rule, value)
    lo, hi = (_real("tau_bounds", x, rule, lambda x: 0.0 <= x <= 1.0) for x in value)
    if lo > hi:
        raise _bad("tau_bounds", rule, value)
    return lo, hi


def _solver_options(value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise _bad("solver_options", "a dict of keyword arguments (str keys) for problem.solve", value)
    clash = sorted(set(value) & set(RESERVED_SOLVE_ARGUMENTS))
    if clash:
        raise ConfigError(
            f"BCD option solver_options must not set {', '.join(clash)} (set by the BCD itself; "
            f"use the options solver / lp_solver, verbose, canon_backend), got {dict(value)!r}"
        )
    return dict(value)


def _check_solver_options(solver: str, options: dict[str, Any]) -> None:
    """``options`` are accepted by ``solver``: checked by solving a one-variable problem with them,
    so an unknown or mistyped setting (the solver's own ``TypeError``/``ValueError``) is a
    :class:`ConfigError` here, naming the option, not a traceback in the first subproblem."""
    if not options:
        return
    import cvxpy as cp

    x = cp.Variable()
    try:
        cp.Problem(cp.Minimize(x), [x >= 1.0]).solve(solver=solver, **options)
    except (TypeError, ValueError, KeyError, cp.error.SolverError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(
            f"BCD option solver_options = {dict(options)!r} is refused by the cvxpy solver {solver} "
            f"({text}); see that solver's documented settings"
        ) from None


def _check_cvxpy_solvers(solver: Any, lp_solver: Any) -> None:
    """``solver`` and ``lp_solver`` are installed cvxpy solvers; ``solver`` handles :data:`SCA_CONES`."""
    import cvxpy as cp  # here, not at import: the CLI reads the defaults without cvxpy
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC, SOLVER_MAP_QP

    installed = cp.installed_solvers()
    for name, value in (("solver", solver), ("lp_solver", lp_solver)):
        if not isinstance(value, str) or value not in installed:
            raise ConfigError(
                f"BCD option {name} = {value!r} is not an installed cvxpy solver; "
                f"installed: {', '.join(installed)}"
            )
    conic = [
        s
        for s in installed
        if s in SOLVER_MAP_CONIC
        and set(SCA_CONES) <= {c.__name__ for c in SOLVER_MAP_CONIC[s].SUPPORTED_CONSTRAINTS}
    ]
    if solver not in conic:
        raise ConfigError(
            f"BCD option solver = {solver!r} cannot solve the trajectory and power subproblems "
            f"(second-order and exponential cones); installed cvxpy solvers that can: "
            f"{', '.join(conic) or 'none'}"
        )
    linear = [s for s in installed if s in SOLVER_MAP_CONIC or s in SOLVER_MAP_QP]
    if lp_solver not in linear:
        raise ConfigError(
            f"BCD option lp_solver = {lp_solver!r} cannot solve the DTS linear program; "
            f"installed cvxpy solvers that can: {', '.join(linear)}"
        )
