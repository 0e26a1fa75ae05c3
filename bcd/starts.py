r"""Start points of the BCD: the authors' initial point, structured paths and user starts, per UAV.

BCD from one start ends in one local optimum of P1, so :func:`bcd.solve` may run Algorithm 1 from
several starts and keep the best result per UAV (the UAVs are independent, MODEL.md section 1).

Structured starts are paths flown at (just under) full speed between *hover points*, with the
spare slots spent hovering there; where the harvest cannot pay for full-speed legs, every slot's
step is the longest the energy balance (29d) affords so far (:func:`paced_path`). The radio
variables start as the authors' (tau 0.5, Ps 16 dBm, Pu 5 mW), and the first DTS block replaces tau:

- ``mid``: a single hover point above the midpoint of Ws and Wd at the lowest altitude;
- ``bs-sink``: pass the base station (hover point above Ws at the lowest altitude, a
  :data:`BS_SHARE` of the spare slots), then hover above the sink Wd at the lowest altitude;
- ``bs``: a single hover point above Ws at the lowest altitude;
- ``sink``: a single hover point above Wd at the lowest altitude.

``BCDConfig.starts`` selects them (:data:`~bcd.config.STRUCTURED_STARTS`, in this order after "initial").

Every start is checked before use (:func:`repair`): waypoints clipped into the flight box, end
points set (29g), tau into [0, 1], powers into (29e), a scheme's fixed altitude and powers applied;
a start whose steps still exceed ``Vmax dt`` (29f) is discarded. The authors' initial point is
used as given (Algorithm 1 as printed).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from skycache.bcd.config import BCDConfig
from skycache.bcd.subproblems import LENGTH_MARGIN
from skycache.bcd.uav import Point, assemble_q, clip_powers
from skycache.kernels.numpy_backend import distances, evaluate, flight_energy, harvested_energy
from skycache.scenario import Scenario
from skycache.schemes import Scheme
from skycache.solution import Solution

PACE_STEPS = 64
"""Candidate step lengths per slot of a paced leg: ``Vmax dt`` times k/PACE_STEPS, k = PACE_STEPS..1."""
PACE_PASSES = 8
"""Rounds of a paced path's hover split (the hovers change the energy balance and so the legs' slots)."""
BS_SHARE = 0.25
"""Share of the spare slots a ``bs-sink`` start hovers above the base station."""


def start_points(
    scheme: Scheme,
    config: BCDConfig,
    initial: Solution | None = None,
    user: list[Solution] | tuple[Solution, ...] = (),
) -> tuple[list[list[tuple[str, Point]]], list[dict]]:
    """Per UAV the named start points of a run, and the starts discarded (``{uav, start, reason}``).

    ``initial`` replaces the authors' initial point; ``user`` starts (named ``user-0``, ``user-1``,
    ...) are solutions of the scheme's scenario (``SolutionFileError`` when M or N differ).
    """
    sc = scheme.scenario
    x0 = _fix_scheme(scheme, (initial or Solution.initial(sc)).check_matches(sc, "initial solution"))
    users = [_fix_scheme(scheme, u.check_matches(sc, f"start {i}")) for i, u in enumerate(user)]
    points: list[list[tuple[str, Point]]] = []
    discarded: list[dict] = []
    for m in range(sc.M):
        sc1 = sc.uav(m)
        mine: list[tuple[str, Point]] = [("initial", _uav_point(x0, m))]
        candidates = [(name, structured_path(scheme, sc1, name)) for name in config.start_names()[1:]]
        candidates += [(f"user-{i}", _uav_point(u, m)) for i, u in enumerate(users)]
        for name, point in candidates:
            fixed, reason = repair(scheme, sc1, point)
            if fixed is None:
                discarded.append({"uav": m, "start": name, "reason": reason})
            else:
                mine.append((name, fixed))
        points.append(mine)
    return points, discarded


def structured_path(scheme: Scheme, sc1: Scenario, name: str) -> Point | None:
    """The structured start ``name`` (one of ``STRUCTURED_STARTS`` but "initial") for the one-UAV scenario ``sc1``.

    Its legs are flown at full speed (:func:`hover_path`) where the harvest pays for that, else
    paced slot by slot (:func:`paced_path`); None when neither exists (horizon too short to reach
    the hover points, or (29d) fails even at tau = 0).
    """
    z = sc1.box_lo[2] if scheme.altitude is None else scheme.altitude
    over = lambda W: np.clip([W[0], W[1], z], sc1.box_lo, sc1.box_hi)  # the hover point above W
    Ws, Wd = np.asarray(sc1.Ws, dtype=float), np.asarray(sc1.Wd, dtype=float)
    hover = {
        "bs-sink": ([over(Ws), over(Wd)], [BS_SHARE, 1.0 - BS_SHARE]),
        "sink": ([over(Wd)], [1.0]),
        "mid": ([over(0.5 * (Ws + Wd))], [1.0]),
        "bs": ([over(Ws)], [1.0]),
    }
    points, shares = hover[name]
    q = hover_path(sc1, points, shares)
    if q is None:
        return None
    if not harvest_pays_flight(sc1, q):
        q = paced_path(sc1, points, shares)
        if q is None or not harvest_pays_flight(sc1, q):
            return None
    x0 = Solution.initial(sc1)
    return q, x0.tau[0], x0.Pu[0], x0.Ps[0]


def harvest_pays_flight(sc1: Scenario, q: np.ndarray) -> bool:
    """Whether (29d) can hold on path ``q``: it holds with tau = 0 (all harvest, no radio energy)."""
    zero = np.zeros((1, sc1.N))
    return bool(evaluate(sc1, q[None], zero, zero, zero).constraints["energy"][0])


def hover_path(sc1: Scenario, points: list[np.ndarray], shares: list[float]) -> np.ndarray | None:
    """Waypoints ``(N+1, 3)``: qI -> points[0] -> ... -> qF in straight legs at just under Vmax,
    hovering ``shares[k]`` of the spare slots at ``points[k]`` (the rounding remainder at the last).

    None when the legs need more than N slots.
    """
    stops = [sc1.qI_array[0], *points, sc1.qF_array[0]]
    legs = [max(1, math.ceil(np.linalg.norm(b - a) / _step(sc1))) for a, b in itertools.pairwise(stops)]
    spare = sc1.N - sum(legs)
    if spare < 0:
        return None
    holds = _split(spare, shares)
    path = [stops[0]]
    for k, (a, b) in enumerate(itertools.pairwise(stops)):
        path += list(a + np.linspace(0.0, 1.0, legs[k] + 1)[1:, None] * (b - a))
        if k < len(points):
            path += [b] * holds[k]
    return np.array(path)


def paced_path(sc1: Scenario, points: list[np.ndarray], shares: list[float]) -> np.ndarray | None:
    """Waypoints ``(N+1, 3)`` like :func:`hover_path`, but every leg paced by the energy it has:
    each slot's step is the longest (of :data:`PACE_STEPS` lengths up to Vmax dt) after which the
    balance of (29d) at tau = 0 (all harvest, no radio energy) stays >= 0.

    The hovers' harvest changes the balance and so how many slots the later legs take, which
    changes the spare slots to hover: the split is repeated (at most :data:`PACE_PASSES` rounds)
    until it is stable. None when a slot has no affordable step, the legs need more than N slots
    or the split does not settle.
    """
    stops = [sc1.qI_array[0], *points, sc1.qF_array[0]]
    holds = [0] * len(points)
    for _ in range(PACE_PASSES):
        path = _paced_walk(sc1, stops, holds)
        if path is None:
            return None
        spare = sc1.N - (len(path) - 1 - sum(holds))
        if spare < 0:
            return None
        split = _split(spare, shares)
        if split == holds:
            return np.array(path)
        holds = split
    return None


def _paced_walk(sc1: Scenario, stops: list[np.ndarray], holds: list[int]) -> list[np.ndarray] | None:
    """Waypoints from stops[0] through the stops, hovering ``holds[k]`` slots at stop k+1, each step
    the longest affordable one (:func:`paced_path`); None when a slot has none or N slots do not suffice."""
    fractions = np.arange(PACE_STEPS, 0, -1) / PACE_STEPS
    path, balance = [stops[0]], sc1.E0
    for k, (a, b) in enumerate(itertools.pairwise(stops)):
        p = a
        while np.linalg.norm(b - p) > 0.0:
            if len(path) > sc1.N:
                return None
            length = np.linalg.norm(b - p)
            d = np.minimum(fractions * _step(sc1), length)
            ends = p + d[:, None] / length * (b - p)
            ends[d >= length] = b
            gain = balance + _slot_balance(sc1, p, ends)
            ok = np.flatnonzero(gain >= 0.0)
            if ok.size == 0:
                return None
            p, balance = ends[ok[0]], gain[ok[0]]
            path.append(p)
        if k < len(holds):
            hover = _slot_balance(sc1, b, b[None])[0]
            for _ in range(holds[k]):
                balance += hover
                if balance < 0.0:
                    return None
                path.append(b)
    return path


def _slot_balance(sc1: Scenario, p: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Harvest minus flight energy [J] of one slot from ``p`` to each of ``ends (K, 3)`` at tau = 0 ((7), (9), (29d))."""
    dsu, _ = distances(sc1, ends)
    D = np.linalg.norm(ends - p, axis=1)
    return harvested_energy(sc1, np.zeros(len(ends)), dsu) - sc1.flight_energy_scale * flight_energy(sc1, D)


def _step(sc1: Scenario) -> float:
    """The longest step a structured path takes: just under ``Vmax dt`` (29f)."""
    return sc1.step_max - 2 * LENGTH_MARGIN


def _split(spare: int, shares: list[float]) -> list[int]:
    """``spare`` slots split by ``shares``, the rounding remainder to the last."""
    holds = [math.floor(s * spare) for s in shares]
    holds[-1] += spare - sum(holds)
    return holds


def repair(scheme: Scheme, sc1: Scenario, point: Point | None) -> tuple[Point | None, str]:
    """``point`` made to respect the box, (29g), (29h), (29e) and the scheme; None (and why) if (29f) fails."""
    if point is None:
        return None, "no path reaches its hover points in N slots with (29d) held at tau = 0"
    q, tau, Pu, Ps = (np.array(x, dtype=float) for x in point)
    q = assemble_q(sc1, q, scheme.altitude)
    D = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if np.any(D > sc1.step_max):
        n = int(np.argmax(D > sc1.step_max)) + 1
        return None, f"step {n} is {D[n - 1]:.4g} m > Vmax dt = {sc1.step_max:.4g} m (29f)"
    if scheme.fixed_powers:
        Pu, Ps = np.full_like(Pu, scheme.Pu), np.full_like(Ps, scheme.Ps)
    return (q, np.clip(tau, 0.0, 1.0), *clip_powers(sc1, Pu, Ps)), ""


def _fix_scheme(scheme: Scheme, x: Solution) -> Solution:
    """2d-2uav moves a start to z = H and fixes its powers; other schemes keep it."""
    if scheme.altitude is None:
        return x
    q = x.q.copy()
    q[:, :, 2] = scheme.altitude
    return Solution(q=q, tau=x.tau, Pu=np.full_like(x.Pu, scheme.Pu), Ps=np.full_like(x.Ps, scheme.Ps))


def _uav_point(x: Solution, m: int) -> Point:
    return x.q[m], x.tau[m], x.Pu[m], x.Ps[m]
