"""Start points of the multi-start NLP, per UAV: trajectories built from hover stops.

Every generated start is a path that obeys the speed limit (29f), the box and the end points (29g):
it flies straight at just under ``Vmax`` between its stops, dwells at them, and reaches ``qF``
exactly at slot N. Families (``NLPConfig.kinds``):

- ``initial``: the authors' initial path (:meth:`Solution.initial`, MODEL.md section 8);
- ``line``: the straight line ``qI -> qF`` at constant speed;
- ``hover``: one hover point, evenly spaced on the segment from Ws to Wd moved into the box
  (at the lowest altitude: both rates (21), (22) fall with the distances to Ws and Wd);
- ``two-phase``: pass over the BS (uplink (21) and harvest (7) are largest there), then hover
  near the sink, where (22) is largest; the BS dwell is varied;
- ``random``: one hover point drawn uniformly in the box (``NLPConfig.seed``).

Each path is tried with each power split of ``NLPConfig.powers`` (:func:`start_powers`; a scheme's
fixed powers otherwise); tau is set by the caller.

Coarse to fine (``NLPConfig.coarse_slots``): the same families are generated on a coarse grid of the
same horizon (:func:`coarse_scheme`), each is solved there, and its answer is carried to the N slots
of the problem by :func:`prolong`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from skycache.nlp.config import NLPConfig
from skycache.scenario import Scenario
from skycache.schemes import Scheme
from skycache.solution import Solution

SPEED_FRACTION = 1.0 - 1e-6
"""Generated paths fly at this fraction of Vmax, strictly inside (29f)."""
TWO_PHASE_DWELL = (0.15, 0.05, 0.3, 0.45, 0.6)
"""Fractions of the horizon spent over the BS by the ``two-phase`` starts (the first ``two_phase`` of them,
in this order: 15 % gave the best point most often, docs/nlp.md "Start order")."""
HOVER_FIRST = 0.25
"""The ``hover`` starts run nearest this fraction of the way from Ws to Wd first (docs/nlp.md "Start order")."""


def stop_path(sc: Scenario, stops: list[np.ndarray], dwell: list[int]) -> np.ndarray | None:
    """Waypoints ``(N+1, 3)`` of one UAV visiting ``stops`` in order, or None if N slots cannot reach them.

    The UAV flies straight between ``qI``, the stops and ``qF`` in as few slots as the speed limit
    allows, dwells ``dwell[k]`` slots at stop ``k`` (one entry per stop but the last) and spends
    every remaining slot at the last stop.
    """
    N, step = sc.N, sc.step_max * SPEED_FRACTION
    points = [sc.qI_array[0], *stops, sc.qF_array[0]]
    legs = [
        max(1, math.ceil(np.linalg.norm(b - a) / step)) if np.linalg.norm(b - a) > 0 else 0
        for a, b in itertools.pairwise(points)
    ]
    rest = N - sum(legs) - sum(dwell)
    if rest < 0:
        return None
    waits = [*dwell, rest]
    q = [points[0]]
    for k, n_leg in enumerate(legs):
        a, b = points[k], points[k + 1]
        q += [a + (b - a) * (i / n_leg) for i in range(1, n_leg + 1)]
        if k < len(waits):
            q += [b] * waits[k]
    return np.clip(np.asarray(q), sc.box_lo, sc.box_hi)


def anchor_points(scheme: Scheme) -> tuple[np.ndarray, np.ndarray]:
    """Ws and Wd moved into the flight box (at the scheme's altitude when it fixes one)."""
    sc = scheme.scenario
    pts = []
    for W in (sc.Ws, sc.Wd):
        p = np.clip(np.asarray(W, dtype=float), sc.box_lo, sc.box_hi)
        if scheme.altitude is not None:
            p[2] = scheme.altitude
        pts.append(p)
    return pts[0], pts[1]


def start_powers(scheme: Scheme, N: int, names: tuple[str, ...]) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(name, Pu, Ps)`` (N,) [W] of each power split in ``names`` (:data:`START_POWERS`); a scheme
    with fixed powers has one, ``("fixed", Pu, Ps)``.

    ``pu-max``: ``Pu = Pu_max``, ``Ps = min(Ps_max, P_max - Pu)``; ``ps-only``: ``Pu = 0``,
    ``Ps = min(Ps_max, P_max)``. Pu costs the UAV's battery (E_tx in (29d)) and Ps does not, so
    where harvesting binds the optimum can have Pu = 0 (reference preset, T = 20 s), elsewhere
    Pu_max (T = 40 s): neither split's start reaches the best optimum everywhere.
    """
    sc = scheme.scenario
    if scheme.fixed_powers:
        return [("fixed", np.full(N, scheme.Pu), np.full(N, scheme.Ps))]
    Pu = min(sc.Pu_max, sc.P_max)
    splits = {
        "pu-max": (np.full(N, Pu), np.full(N, max(0.0, min(sc.Ps_max, sc.P_max - Pu)))),
        "ps-only": (np.zeros(N), np.full(N, min(sc.Ps_max, sc.P_max))),
    }
    return [(name, *splits[name]) for name in names]


def generated_paths(scheme: Scheme, m: int, config: NLPConfig) -> list[tuple[str, np.ndarray]]:
    """``(kind, q (N+1, 3))`` of UAV ``m``'s generated starts, the families taking turns: the first path
    of each kind in the order of ``config.kinds``, then the second of each, and so on, each family's
    most productive path first (so that the stall rule reaches every family early; docs/nlp.md
    "Start order")."""
    families = [[p for p in _family(scheme, m, config, kind) if p[1] is not None] for kind in config.kinds]
    return [path for turn in itertools.zip_longest(*families) for path in turn if path is not None]


def _family(scheme: Scheme, m: int, config: NLPConfig, kind: str) -> list[tuple[str, np.ndarray | None]]:
    """The paths of one start ``kind`` of UAV ``m`` (None where the horizon cannot reach a stop)."""
    sc, one = scheme.scenario, scheme.scenario.uav(m)
    N = sc.N
    Ws, Wd = anchor_points(scheme)
    rng = np.random.default_rng([config.seed, m])
    out: list[tuple[str, np.ndarray | None]] = []
    if kind == "initial":
        q = Solution.initial(sc).q[m]
        if scheme.altitude is not None:
            q = q.copy()
            q[:, 2] = scheme.altitude
        out.append((kind, q))
    elif kind == "line":
        out.append(
            (
                kind,
                one.qI_array[0] + np.linspace(0.0, 1.0, N + 1)[:, None] * (one.qF_array[0] - one.qI_array[0]),
            )
        )
    elif kind == "hover":
        fractions = np.linspace(0.0, 1.0, config.hover_points) if config.hover_points > 1 else np.array([1.0])
        for f in sorted(fractions, key=lambda f: (abs(f - HOVER_FIRST), f)):
            out.append((kind, stop_path(one, [Ws + f * (Wd - Ws)], [])))
    elif kind == "two-phase":
        for frac in (
            TWO_PHASE_DWELL[: config.two_phase]
            if config.two_phase <= len(TWO_PHASE_DWELL)
            else np.linspace(0.05, 0.6, config.two_phase)
        ):
            out.append((kind, stop_path(one, [Ws, Wd], [max(1, round(frac * N))])))
    elif kind == "random":
        lo, hi = np.asarray(sc.box_lo, dtype=float), np.asarray(sc.box_hi, dtype=float)
        for _ in range(config.random_starts):
            p = rng.uniform(lo, hi)
            if scheme.altitude is not None:
                p[2] = scheme.altitude
            out.append((kind, stop_path(one, [p], [])))
    return out


def coarse_scheme(scheme: Scheme, slots: int) -> Scheme:
    """``scheme`` on a grid of ``slots`` slots over the same horizon (``dt = T / slots``), all else equal."""
    sc = scheme.scenario
    return dataclasses.replace(scheme, scenario=dataclasses.replace(sc, dt=sc.T / slots))


def prolong(
    q: np.ndarray, Pu: np.ndarray, Ps: np.ndarray, T: float, N: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A one-UAV path ``q (Nc+1, 3)`` and powers ``(Nc,)`` of ``Nc`` slots over horizon ``T`` carried to N slots.

    The waypoints are the coarse path, linear in time, at the N + 1 fine slot boundaries (the end
    points stay; a fine step is at most the coarse step it lies in scaled by the slot ratio, so (29f)
    holds at ``Vmax dt`` when it held at ``Vmax T / Nc``; the box, convex, holds); each fine slot takes
    the powers of the coarse slot holding its midpoint. tau is left to the caller (the exact LP).
    """
    Nc = len(Pu)
    t_coarse, t_fine = np.linspace(0.0, T, Nc + 1), np.linspace(0.0, T, N + 1)
    fine_q = np.stack([np.interp(t_fine, t_coarse, q[:, k]) for k in range(3)], axis=1)
    fine_q[0], fine_q[-1] = q[0], q[-1]
    slot = np.minimum(((np.arange(N) + 0.5) * Nc / N).astype(int), Nc - 1)
    return fine_q, Pu[slot].copy(), Ps[slot].copy()
