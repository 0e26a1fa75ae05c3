"""Options of the direct NLP solver: :class:`NLPConfig`."""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

from skycache import options

START_KINDS = ("initial", "line", "hover", "two-phase", "random")
"""Generated start families (``nlp.starts``); user starts are passed to ``solve`` separately."""
SEED_MAX = 2**63 - 1
STATUSES = ("completed", "time_budget", "max_starts", "infeasible")
"""Why a run stopped: every start solved, the wall-time budget ran out, the start cap was hit, or
no start gave a point feasible by the reference."""


@dataclass(frozen=True)
class NLPConfig:
    """Settings of the multi-start IPOPT solver; invalid values raise :class:`~skycache.errors.ConfigError`.

    numpy scalars are accepted and stored as Python ``int``/``float``.

    Attributes
    ----------
    kinds : tuple of str           start families, in the order they are solved (:data:`START_KINDS`)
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
    """

    kinds: tuple[str, ...] = ("initial", "line", "hover", "two-phase")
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

    def __post_init__(self) -> None:
        def put(name: str, value) -> None:
            object.__setattr__(self, name, value)

        put("kinds", start_kinds(self.kinds))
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

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["kinds"] = list(self.kinds)
        return d


# ---------------------------------------------------------------------- option checks
refuse = functools.partial(options.refuse, "NLP")
integer = functools.partial(options.integer, "NLP")
number = functools.partial(options.number, "NLP")


def start_kinds(value) -> tuple[str, ...]:
    """A non-empty sequence of distinct names from :data:`START_KINDS`."""
    rule = f"must be a non-empty list of distinct start kinds from {', '.join(START_KINDS)}"
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)) or not value:
        raise refuse("kinds", value, rule)
    if any(not isinstance(k, str) or k not in START_KINDS for k in value) or len(set(value)) != len(value):
        raise refuse("kinds", value, rule)
    return tuple(value)
