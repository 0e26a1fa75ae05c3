"""Options of the direct NLP solver: :class:`NLPConfig`."""

from __future__ import annotations

import functools
import os
import sys
from dataclasses import asdict, dataclass

import numpy as np

from skycache import options

START_KINDS = ("initial", "line", "hover", "two-phase", "random")
"""Generated start families (``nlp.starts``); user starts are passed to ``solve`` separately."""
SEED_MAX = 2**63 - 1
STATUSES = ("completed", "stalled", "time_budget", "max_starts", "infeasible")
"""Why a run stopped: every start solved, a UAV's starts stopped paying (``stall_starts``), the
wall-time budget ran out, the start cap was hit, or no start gave a point feasible by the reference."""
START_POWERS = ("pu-max", "ps-only")
"""Power splits of the generated starts (``nlp.starts.start_powers``): Pu at Pu_max, or Pu = 0 and Ps at Ps_max."""
FORMULATIONS = ("banded", "cumulative")
"""How (29d) enters the NLP (``nlp.model``): a battery state per slot (banded Jacobian, the default)
or prefix sums over the slots (dense lower-triangular Jacobian; kept to check the banded one against)."""


@dataclass(frozen=True)
class NLPConfig:
    """Settings of the multi-start IPOPT solver; invalid values raise :class:`~skycache.errors.ConfigError`.

    numpy scalars are accepted and stored as Python ``int``/``float``.

    Attributes
    ----------
    kinds : tuple of str           start families, in the order they are solved (:data:`START_KINDS`)
    powers : tuple of str          power splits each generated path is started with, in order (:data:`START_POWERS`)
    hover_points : int             ``hover`` starts: hover points evenly spaced from Ws to Wd (moved
                                   into the flight box), >= 1
    two_phase : int                ``two-phase`` starts: BS-dwell lengths tried, >= 1
    random_starts : int            ``random`` starts: hover points drawn uniformly in the box, >= 0
    max_starts : int | None        cap on starts per UAV (user starts included); None = no cap
    max_iter : int                 IPOPT iteration limit per start, >= 1
    tol : float                    IPOPT tolerance (``tol`` and ``constr_viol_tol``), in (0, 1e-2]
    print_level : int              IPOPT print level, 0 (silent) .. 12
    margin : float                 relative tightening of (29b)-(29d), (29f), (29e) in the NLP, so
                                   IPOPT's small violations stay inside the reference tolerance; [0, 1e-3]
    lp_tau : bool                  finish each UAV with the exact LP for tau at the best trajectory and powers
    seed : int                     seed of the ``random`` starts, in [0, 2**63 - 1]
    time_budget_s : float | None   wall-time budget of the start loop [s], shared evenly by the UAVs
                                   (what one leaves passes to the next); a UAV takes no new start after
                                   its share, but always solves one; None = off
    stall_starts : int | None      stop a UAV's starts after this many in a row that did not raise its
                                   incumbent F by more than ``stall_rtol`` (relative); None = off
    stall_rtol : float             the relative gain in F that counts as an improvement, >= 0
    formulation : str              how (29d) enters the NLP, one of :data:`FORMULATIONS`: "banded" (a battery
                                   state per slot, linear cost in N) or "cumulative" (prefix sums; to check against)
    mu_init : float                IPOPT's initial barrier parameter, in (0, 1]: small keeps the iterates
                                   near the (informed) start; IPOPT's own default 0.1 re-centres them
                                   (docs/nlp.md, "The barrier's start")
    coarse_slots : int | None      coarse to fine: where N >= 2 x this, each generated start is first solved
                                   on this many slots over the same horizon, then prolonged to N slots
                                   (:func:`~skycache.nlp.starts.prolong`, tau from the exact LP) and solved
                                   there; >= 2, None = off (docs/nlp.md, "Coarse to fine")
    workers : int | None           processes that solve UAVs side by side (forked from this one; each
                                   UAV's starts run in order in one process, so the result is the same
                                   for any value); None = ``min(M, cores)``, 1 = all in this process
    """

    kinds: tuple[str, ...] = ("line", "hover", "two-phase", "initial")
    powers: tuple[str, ...] = ("pu-max", "ps-only")
    hover_points: int = 5
    two_phase: int = 3
    random_starts: int = 0
    max_starts: int | None = None
    max_iter: int = 3000
    tol: float = 1e-8
    print_level: int = 0
    margin: float = 1e-8
    lp_tau: bool = True
    seed: int = 0
    time_budget_s: float | None = None
    stall_starts: int | None = 7
    stall_rtol: float = 1e-6
    formulation: str = "banded"
    mu_init: float = 1e-3
    coarse_slots: int | None = 40
    workers: int | None = None

    def __post_init__(self) -> None:
        def put(name: str, value) -> None:
            object.__setattr__(self, name, value)

        put("kinds", start_kinds(self.kinds))
        put("powers", names("powers", self.powers, START_POWERS, "power splits"))
        put("hover_points", integer("hover_points", self.hover_points, 1))
        put("two_phase", integer("two_phase", self.two_phase, 1))
        put("random_starts", integer("random_starts", self.random_starts, 0))
        if self.max_starts is not None:
            put("max_starts", integer("max_starts", self.max_starts, 1, hint=" or None (no cap)"))
        put("max_iter", integer("max_iter", self.max_iter, 1))
        put("tol", number("tol", self.tol, 0.0, 1e-2, open_low=True))
        put("print_level", integer("print_level", self.print_level, 0, 12))
        put("margin", number("margin", self.margin, 0.0, 1e-3))
        if not isinstance(self.lp_tau, (bool, np.bool_)):
            raise refuse("lp_tau", self.lp_tau, "must be True or False")
        put("lp_tau", bool(self.lp_tau))
        put("seed", integer("seed", self.seed, 0, SEED_MAX))
        if self.time_budget_s is not None:
            put(
                "time_budget_s",
                number("time_budget_s", self.time_budget_s, 0.0, open_low=True, hint=" [s] or None (off)"),
            )

        if self.stall_starts is not None:
            put("stall_starts", integer("stall_starts", self.stall_starts, 1, hint=" or None (off)"))
        put("stall_rtol", number("stall_rtol", self.stall_rtol, 0.0))
        if not isinstance(self.formulation, str) or self.formulation not in FORMULATIONS:
            raise refuse("formulation", self.formulation, f"must be one of {', '.join(FORMULATIONS)}")
        put("mu_init", number("mu_init", self.mu_init, 0.0, 1.0, open_low=True))
        if self.coarse_slots is not None:
            put("coarse_slots", integer("coarse_slots", self.coarse_slots, 2, hint=" or None (off)"))
        if self.workers is not None:
            put("workers", integer("workers", self.workers, 1, hint=" or None (one per core)"))

    def n_workers(self, uavs: int) -> int:
        """Processes for ``uavs`` UAVs: ``workers`` (default the cores), never above ``uavs``; 1 where
        processes cannot be forked (only Linux forks here: elsewhere the default start method is not
        fork, and a spawned worker would rebuild every solver)."""
        if not sys.platform.startswith("linux"):
            return 1
        workers = self.workers if self.workers is not None else os.cpu_count() or 1
        return max(1, min(uavs, workers))

    def coarse_for(self, N: int) -> int | None:
        """The coarse slot count a UAV of N slots starts on (``coarse_slots`` where N >= 2 x it), else None."""
        if self.coarse_slots is None or N < 2 * self.coarse_slots:
            return None
        return self.coarse_slots

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["kinds"] = list(self.kinds)
        d["powers"] = list(self.powers)
        return d


# ---------------------------------------------------------------------- option checks
refuse = functools.partial(options.refuse, "NLP")
integer = functools.partial(options.integer, "NLP")
number = functools.partial(options.number, "NLP")


def start_kinds(value) -> tuple[str, ...]:
    """A non-empty sequence of distinct names from :data:`START_KINDS`."""
    return names("kinds", value, START_KINDS, "start kinds")


def names(option: str, value, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    """A non-empty sequence of distinct names from ``allowed``."""
    rule = f"must be a non-empty list of distinct {what} from {', '.join(allowed)}"
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)) or not value:
        raise refuse(option, value, rule)
    if any(not isinstance(k, str) or k not in allowed for k in value) or len(set(value)) != len(value):
        raise refuse(option, value, rule)
    return tuple(value)
