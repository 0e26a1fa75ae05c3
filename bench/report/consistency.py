"""Consistency checks: where the feasible set grows, the best stored throughput must not drop.

A *point* is one problem P1 (MODEL.md section 5) of an experiment: the scenario after its scheme
is applied (:func:`skycache.schemes.make_scheme`), what the scheme holds fixed (altitude, powers)
and the settings group of :func:`skycache.bench.report.cells.settings` that decides which cases may meet
(mode and backend/device: quick and full cases never meet). Its *best* is the largest throughput of
a case the numpy float64 reference finds feasible, over every solver, solver setting and seed.

Point B *contains* point A when every feasible solution of A is feasible for B with the same
throughput, or B's optimum provably is at least A's best. Every scenario parameter must then be
equal except these (:data:`RELAXATIONS`), each moved in its direction:

- larger ``P_WPT``, ``mu``: more harvested energy (7) in every slot, (29d) relaxed (``1 - tau >= 0``);
- larger ``E0``; smaller ``Pb``: (29d) relaxed (``tau >= 0``);
- smaller ``flight_energy_scale``, ``delta``, ``I``, ``W``, ``s``: ``E_fly`` (9) is non-negative and
  does not grow, (29d) relaxed (``P0`` grows with delta and s, ``P1`` with I and W, and the
  induced term with W through ``k2 = rho A / W``);
- larger ``Pu_max``, ``Ps_max``, ``P_max``: (29e) relaxed; larger ``Vmax``: (29f) relaxed;
  a lower ``box_lo`` and a higher ``box_hi``: the box relaxed;
- larger ``c_r``: ``c_r S`` in (29b) grows; only where ``ceil(c_r)`` is the same at both points,
  since the cache gain in (22) changes the objective at an integer;
- larger ``S``: ``c_r S`` in (29b) grows while (29c) tightens, so the feasible set is not nested.
  The value still is: per UAV (the problem splits, section 1), A's solution is feasible for B
  when its throughput reaches B's S, and otherwise any feasible solution of B beats it for that
  UAV; joining the better part per UAV gives a feasible solution of B at least as good as A's
  best. So the check holds wherever B has a feasible case (a smaller S is *not* a relaxation);
- larger ``M`` whose first UAVs keep A's start and end points: the extra UAVs add non-negative
  throughput to a feasible solution (again where B has a feasible case).

``penalty`` (the GA's fitness factor, section 6) is not part of P1 and is ignored. ``T`` and
``dt`` change N, so points of other horizons are never compared. What a scheme holds fixed
must be free at B or fixed to the same value.

Two levels are checked. *Total*: B's best total against the best total of the strongest A it
contains (one check per B, against the largest best among its contained points). *Per UAV*
(scheme containment): a UAV's problem of one scheme against another scheme's: ``2d-2uav`` moves
every start and end point to H, so Com contains it only for UAVs whose end points already lie at
z = H (UAV 2 at H = 5 m, UAV 1 at H = 10 m in the reference preset); ``3d-op`` is UAV 1 with
``c_r = 0.9``, which contains Com's UAV 1 where ``c_r <= 0.9`` (same ``ceil``). A violation
is a B whose best lies more than :data:`REL_TOL` (relative) below A's, or a B with successful
cases but none feasible while A's best solution itself is feasible for B. Each solver's own
results are checked the same way as an informational list: a heuristic may dip on its own.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycache.bench.harness.experiments import SCHEME_LABELS
from skycache.bench.harness.store import Row
from skycache.bench.report.cells import target
from skycache.bench.report.table import MISSING, Table, fmt, fmt_pct
from skycache.kernels.numpy_backend import evaluate
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.units import linear_to_db

REL_TOL = 1e-6
"""A best below the contained point's best by more than this fraction of it is a violation."""


@dataclass(frozen=True)
class Relaxation:
    """A scenario parameter whose move in one direction (``larger``) enlarges the feasible set."""

    name: str
    larger: bool
    reason: str
    carries: bool = True
    """False where A's solution need not be feasible for B (only B's optimum is known to be larger)."""


RELAXATIONS = {
    r.name: r
    for r in (
        Relaxation("P_WPT", True, "harvested energy (7) grows: (29d)"),
        Relaxation("mu", True, "harvested energy (7) grows: (29d)"),
        Relaxation("E0", True, "stored energy: (29d)"),
        Relaxation("Pb", False, "radio energy: (29d)"),
        Relaxation("flight_energy_scale", False, "flight energy: (29d)"),
        Relaxation("delta", False, "flight energy (9): (29d)"),
        Relaxation("I", False, "flight energy (9): (29d)"),
        Relaxation("W", False, "flight energy (9): (29d)"),
        Relaxation("s", False, "flight energy (9): (29d)"),
        Relaxation("Pu_max", True, "power bound (29e)"),
        Relaxation("Ps_max", True, "power bound (29e)"),
        Relaxation("P_max", True, "power bound (29e)"),
        Relaxation("Vmax", True, "speed bound (29f)"),
        Relaxation("box_lo", False, "flight box"),
        Relaxation("box_hi", True, "flight box"),
        Relaxation("c_r", True, "c_r S in (29b) grows, at the same ceil(c_r) (the cache gain of (22))"),
        Relaxation(
            "S",
            True,
            "c_r S in (29b) grows, (29c) tightens: per UAV, B's optimum is at least A's best",
            carries=False,
        ),
        Relaxation("M", True, "A's UAVs first, unchanged: the extra UAVs add throughput", carries=False),
    )
}
"""Every scenario parameter that may differ between a point and one it contains, by name."""
IGNORED = ("penalty",)
"""Scenario parameters that are not part of problem P1."""
FIXED = ("altitude", "Pu", "Ps")
"""What a scheme may hold fixed (:class:`skycache.schemes.Scheme`)."""
TOTAL, PER_UAV, PER_SOLVER = "total", "per UAV", "per solver"


@dataclass(frozen=True)
class Change:
    """One way a point differs from the point it contains: ``name`` from ``smaller`` to ``larger``."""

    name: str
    smaller: Any
    larger: Any

    def text(self) -> str:
        if self.name in FIXED:
            return f"{self.name} {_show(self.name, self.smaller)} → free"
        return f"{self.name} {_show(self.name, self.smaller)} → {_show(self.name, self.larger)}"


@dataclass
class Point:
    """One problem: its scenario, what is fixed, and its stored cases.

    A per-UAV point (``scheme`` set) is one UAV's problem under one scheme; ``uavs`` are the UAVs
    (0-based) of that scheme's cases that pose it (both UAVs of ``2d-2uav`` when their end points
    coincide once moved to H).
    """

    group: tuple[str, str]
    scenario: dict[str, Any]
    fixed: dict[str, float | None]
    scheme: str | None = None
    uavs: set[int] = field(default_factory=set)
    rows: list[Row] = field(default_factory=list)
    values: list[tuple[float, Row, int | None]] = field(default_factory=list)
    """(throughput [Mbit], case, its UAV for a per-UAV point) of every feasible case."""

    @property
    def best(self) -> float | None:
        return max((v for v, _, _ in self.values), default=None)

    def best_rows(self) -> list[Row]:
        """The feasible cases whose throughput is the best (within :data:`REL_TOL`)."""
        return list({id(r): r for r, _ in self._best()}.values())

    def _best(self) -> list[tuple[Row, int | None]]:
        """(case, UAV) of the best values, best first."""
        best = self.best
        ranked = sorted(self.values, key=lambda e: -e[0])
        return [] if best is None else [(r, m) for v, r, m in ranked if v >= best - REL_TOL * abs(best)]

    def witness(self, scenario: dict[str, Any]) -> tuple[bool, float] | None:
        """The best stored solution evaluated by the numpy float64 reference under ``scenario``.

        (feasible, throughput [Mbit]); None when no best case has its solution stored.
        """
        for r, m in self._best():
            sol = r.solution
            if sol is None:
                continue
            part = slice(None) if m is None else slice(m, m + 1)
            ev = evaluate(
                Scenario.from_dict(scenario), sol.q[part], sol.tau[part], sol.Pu[part], sol.Ps[part]
            )
            return bool(np.all(ev.feasible)), float(np.sum(ev.throughput)) / 1e6
        return None

    def solved(self) -> bool:
        """True when some solver returned here (a point of failed cases only is not checked)."""
        return any(r.ok for r in self.rows)

    def where(self) -> str:
        """``Com: fig_schemes_vs_PWPT P_WPT_dB=38; ...``: the schemes, UAV and sweep positions."""
        schemes = sorted({r.scheme for r in self.rows}) if self.scheme is None else [self.scheme]
        who = "/".join(SCHEME_LABELS.get(s, s) for s in schemes)
        if self.uavs:
            who = f"UAV {_uavs(self.uavs)} of {who}"
        places = dict.fromkeys(
            f"{r.params['panel']} {r.params['x_name']}={r.params['x']:g}" for r in self.rows
        )
        return f"{who}: {'; '.join(places)}"


@dataclass(frozen=True)
class Violation:
    """A point whose best lies below the best of a point it contains (None: no feasible case)."""

    level: str
    experiment: str
    changes: tuple[Change, ...]
    smaller: Point
    larger: Point
    solver: str | None = None
    """The solver setting of a per-solver check (None: best over every solver)."""
    witness: tuple[bool, float] | None = None
    """The smaller point's best solution evaluated at the larger point (:meth:`Point.witness`),
    where the containment carries it over (None: not stored, or only B's optimum is known to be larger)."""

    @property
    def drop_pct(self) -> float | None:
        a, b = self.smaller.best, self.larger.best
        return None if a in (None, 0.0) or b is None else 100.0 * (b / a - 1.0)

    def to_json(self) -> dict[str, Any]:
        return {
            "level": self.level,
            "experiment": self.experiment,
            "solver": self.solver,
            "mode": self.larger.group[0],
            "backend/device": self.larger.group[1],
            "changes": [
                {"parameter": c.name, "smaller": c.smaller, "larger": c.larger} for c in self.changes
            ],
            "smaller": _point_json(self.smaller),
            "larger": _point_json(self.larger),
            "drop_pct": self.drop_pct,
            "smaller_solution_at_larger": None
            if self.witness is None
            else {"feasible": self.witness[0], "throughput_mbit": self.witness[1]},
        }


@dataclass
class Consistency:
    """The checks of one experiment: how many pairs each kind of containment compared, and the violations."""

    experiment: str
    checks: Counter[str] = field(default_factory=Counter)
    violations: list[Violation] = field(default_factory=list)
    per_solver: list[Violation] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "rel_tol": REL_TOL,
            "pairs_compared": dict(sorted(self.checks.items())),
            "violations": [v.to_json() for v in self.violations],
            "per_solver": [v.to_json() for v in self.per_solver],
        }


def check_consistency(experiment: str, rows: Iterable[Row]) -> Consistency:
    """Every check of one experiment's stored cases (both levels, then each solver's own results)."""
    rows = list(rows)
    out = Consistency(experiment)
    out.violations += _check(experiment, points(rows, per_uav=False), TOTAL, out.checks)
    out.violations += _check(experiment, points(rows, per_uav=True), PER_UAV, out.checks)
    by_solver: dict[str, list[Row]] = {}
    for r in rows:
        by_solver.setdefault(_solver_setting(r), []).append(r)
    for solver, part in by_solver.items():
        out.per_solver += _check(experiment, points(part, per_uav=False), PER_SOLVER, Counter(), solver)
    out.violations.sort(key=lambda v: (v.level != TOTAL, v.larger.where()))
    out.per_solver.sort(key=lambda v: (v.solver, v.larger.where()))
    return out


def _solver_setting(row: Row) -> str:
    """``bcd``, ``ga [tau-max-0.9] max_generations=12``: a solver with its variant and settings."""
    variant = row.params["variant"]
    config = " ".join(f"{k}={json.dumps(v)}" for k, v in sorted(row.config.items()))
    return " ".join(p for p in (row.algorithm, "" if variant == "default" else f"[{variant}]", config) if p)


def contains(a: Point, b: Point) -> tuple[Change, ...] | None:
    """How ``b`` differs from ``a`` when ``b`` contains ``a`` (module docstring); None when it does not.

    ``()``: the same problem (under two schemes).
    """
    if a.group != b.group:
        return None
    changes = []
    for name in FIXED:
        fa, fb = a.fixed[name], b.fixed[name]
        if fb is not None and fa != fb:
            return None
        if fa is not None and fb is None:
            changes.append(Change(name, fa, None))
    sa, sb = a.scenario, b.scenario
    for name in sa.keys() | sb.keys():
        if name not in sa or name not in sb:
            return None
        va, vb = sa[name], sb[name]
        if va == vb or name in IGNORED or (name in ("qI", "qF") and sa["M"] != sb["M"]):
            continue
        rel = RELAXATIONS.get(name)
        if rel is None or not _moves(rel, va, vb):
            return None
        if name == "c_r" and math.ceil(va) != math.ceil(vb):
            return None
        if name == "M" and any(sb[k][: sa["M"]] != sa[k] for k in ("qI", "qF")):
            return None
        changes.append(Change(name, va, vb))
    return tuple(sorted(changes, key=_order))


def _order(change: Change) -> tuple[int, str]:
    """What a scheme fixes first (in :data:`FIXED` order), then the scenario parameters by name."""
    return (FIXED.index(change.name) if change.name in FIXED else len(FIXED), change.name.lower())


def carried(a: Point, b: Point, changes: tuple[Change, ...]) -> bool:
    """True when the best solution of ``a`` is itself feasible for ``b`` (so ``b`` has one)."""
    if a.best is None:
        return False
    for c in changes:
        if c.name == "S":
            per_uav = [a.best] if a.scheme is not None else a.best_rows()[0].throughput_per_uav_mbit
            if min(per_uav) < c.larger / 1e6:
                return False
        elif c.name in RELAXATIONS and not RELAXATIONS[c.name].carries:
            return False
    return True


def _kind(level: str, a: Point, b: Point, changes: tuple[Change, ...]) -> str:
    """What a pair checks, e.g. ``total: P_WPT + S`` or ``per UAV: 2D+2UAV UAV 2 in Com UAV 2 (altitude)``."""
    names = " + ".join(c.name for c in changes) or "same problem"
    if level != PER_UAV:
        return f"{level}: {names}"
    return (
        f"{level}: {SCHEME_LABELS.get(a.scheme, a.scheme)} UAV {_uavs(a.uavs)} in "
        f"{SCHEME_LABELS.get(b.scheme, b.scheme)} UAV {_uavs(b.uavs)} ({names})"
    )


# ---------------------------------------------------------------------- the checks
def _check(
    experiment: str, points: list[Point], level: str, checks: Counter[str], solver: str | None = None
) -> list[Violation]:
    """Each point against the point with the largest best among those it contains."""
    found = []
    for b in points:
        inside = []
        for a in points:
            if a is b or (level == PER_UAV and a.scheme == b.scheme):
                continue
            changes = contains(a, b)
            if changes is None or a.best is None:
                continue
            checks[_kind(level, a, b, changes)] += 1
            inside.append((a, changes))
        if not inside or not b.solved():
            continue
        if b.best is None:
            inside = [(a, ch) for a, ch in inside if carried(a, b, ch)]
            if inside:
                found.append(_violation(level, experiment, *_strongest(inside), b, solver))
            continue
        a, changes = _strongest(inside)
        if b.best < a.best - REL_TOL * abs(a.best):
            found.append(_violation(level, experiment, a, changes, b, solver))
    return found


def _violation(
    level: str, experiment: str, a: Point, changes: tuple[Change, ...], b: Point, solver: str | None
) -> Violation:
    witness = a.witness(b.scenario) if carried(a, b, changes) else None
    return Violation(level, experiment, changes, a, b, solver, witness)


def _strongest(inside: list[tuple[Point, tuple[Change, ...]]]) -> tuple[Point, tuple[Change, ...]]:
    return max(inside, key=lambda t: t[0].best)


def points(rows: list[Row], per_uav: bool) -> list[Point]:
    """The distinct problems of ``rows`` (per UAV and scheme when ``per_uav``), each with its cases."""
    found: dict[str, Point] = {}
    for r in rows:
        scheme = make_scheme(Scenario.from_dict(r.scenario), r.scheme, r.params["H"])
        fixed = {"altitude": scheme.altitude, "Pu": scheme.Pu, "Ps": scheme.Ps}
        group = (r.mode, target(r))
        feasible = r.ok and bool(r.feasible) and r.throughput_mbit is not None
        parts: list[tuple[Scenario, str | None, int | None]] = (
            [(scheme.scenario.uav(m), r.scheme, m) for m in range(scheme.scenario.M)]
            if per_uav
            else [(scheme.scenario, None, None)]
        )
        for scenario, name, m in parts:
            values = scenario.to_dict()
            key = json.dumps([group, values, fixed, name], sort_keys=True)
            point = found.setdefault(key, Point(group, values, fixed, name))
            if m is not None:
                point.uavs.add(m)
            if not point.rows or point.rows[-1] is not r:
                point.rows.append(r)
            if feasible:
                value = r.throughput_mbit if m is None else r.throughput_per_uav_mbit[m]
                point.values.append((float(value), r, m))
    return list(found.values())


def _moves(rel: Relaxation, smaller: Any, larger: Any) -> bool:
    """True when ``larger`` lies in the relaxing direction of ``rel`` from ``smaller`` (every component)."""
    pairs = zip(smaller, larger, strict=True) if isinstance(smaller, list) else [(smaller, larger)]
    return all((b >= a) if rel.larger else (b <= a) for a, b in pairs)


# ---------------------------------------------------------------------- text
def _show(name: str, value: Any) -> str:
    """A parameter's value as the report writes it (P_WPT in dB, S in Mbit, powers in mW)."""
    if value is None:
        return "free"
    if name == "P_WPT":
        return f"{linear_to_db(value):.4g} dB"
    if name == "S":
        return f"{value / 1e6:.4g} Mbit"
    if name in ("Pu_max", "Ps_max", "P_max", "Pb", "Pu", "Ps"):
        return f"{value * 1e3:.4g} mW"
    if name == "altitude":
        return f"H = {value:g} m"
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:.4g}"


def _witness_text(witness: tuple[bool, float] | None) -> str:
    if witness is None:
        return MISSING
    feasible, mbit = witness
    return f"{'feasible' if feasible else 'infeasible'}, {fmt(mbit)} Mbit"


def _uavs(uavs: set[int]) -> str:
    return ", ".join(str(m + 1) for m in sorted(uavs))


def _solvers(point: Point) -> str:
    rows = point.best_rows()
    return ", ".join(dict.fromkeys(f"{_solver_setting(r)} seed {r.seed}" for r in rows)) or "no feasible case"


def _point_json(p: Point) -> dict[str, Any]:
    return {
        "where": p.where(),
        "best_mbit": p.best,
        "solvers": [
            {"case": r.id, "label": r.label, "solver": _solver_setting(r), "seed": r.seed}
            for r in p.best_rows()
        ],
        "cases": [r.id for r in p.rows],
    }


def consistency_tables(results: list[Consistency]) -> list[Table]:
    """The violations of the best-of-all checks, then each solver's own (informational)."""
    tables = []
    for title, pick in (
        ("Consistency violations: best of every solver", lambda c: c.violations),
        ("Per-solver monotonicity (informational: a solver's own results may dip)", lambda c: c.per_solver),
    ):
        found = [v for c in results for v in pick(c)]
        if not found:
            continue
        records = [
            {
                "experiment": v.experiment,
                "check": v.level if v.solver is None else f"{v.level}: {v.solver}",
                "mode, device": f"{v.larger.group[0]}, {v.larger.group[1]}",
                "change": ", ".join(c.text() for c in v.changes) or "same problem",
                "smaller feasible set": v.smaller.where(),
                "its best [Mbit] (by)": f"{fmt(v.smaller.best)} ({_solvers(v.smaller)})",
                "larger feasible set": v.larger.where(),
                "best there [Mbit] (by)": f"{fmt(v.larger.best)} ({_solvers(v.larger)})",
                "drop": fmt_pct(v.drop_pct),
                "smaller's solution at the larger set": _witness_text(v.witness),
            }
            for v in found
        ]
        tables.append(Table.from_records(title, records, [v.to_json() for v in found]))
    return tables
