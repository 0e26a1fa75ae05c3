"""Quality against the best-known point: how far each solver run stays below the best result found.

A *point* is one problem P1 of an experiment (:func:`skycache.bench.report.consistency.points`: the
scenario after its scheme, what the scheme fixes, the mode and backend/device; quick and full
cases, and cases of different backends/devices, never meet). Its *best-known* value is the
largest throughput of a case the numpy float64 reference finds feasible, over every solver,
variant and seed; infeasible cases never count.

A *run* is one solver setting: algorithm, variant and solver settings. A variant named
``<v>+warm`` (a warm-start re-solve of run ``<v>``) is the same run: per seed its value is the
better feasible throughput of the two. A run's *shortfall* at a point is
``(best-known - value) / best-known`` in %; over several seeds the report gives the mean over the
seeds with a feasible result, the best and the worst seed.

The target: BCD's and the GA's default runs each within :data:`TARGET_PCT` of the best-known value
of every point (the GA by its mean over seeds). A point where a default run lies further below,
or where none of its seeds is feasible, is a violation; paper-mode and other runs are shown, never
flagged. The relaxation gap (throughput / bound, ``info["certificate"]``) of each run is
summarised as its range over the feasible cases stored with a bound.

A point's *bound* is the smallest upper bound on its optimum stored with any of its cases (each
case's certificate bounds the same problem; :func:`point_bound`), and the best-known value's
*certified shortfall* ``100 (1 - best / bound)`` says how far from optimal it can be at most
("within 0.86 % of optimal"); the point table shows both, and the section's head their median
and worst over the points of each experiment.
"""

from __future__ import annotations

import json
import statistics
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from skycache.bench.harness.store import Row
from skycache.bench.harness.warm_start import cold_variant
from skycache.bench.report.cells import case_bound
from skycache.bench.report.consistency import Point, points
from skycache.bench.report.table import MISSING, Table, fmt, fmt_share

TARGET_PCT = 1.0
"""A default run more than this many percent below a point's best-known value is a violation."""
FLAGGED = ("bcd", "ga")
"""The algorithms whose default run is held to :data:`TARGET_PCT`."""
ORDER = ("bcd", "ga", "nlp", "best", "drl")
INFEASIBLE, FAILED = "infeasible", "failed"


@dataclass(frozen=True)
class Run:
    """One solver setting: algorithm, variant (``+warm`` removed) and settings (canonical JSON)."""

    algorithm: str
    variant: str
    config: str

    @classmethod
    def of(cls, row: Row) -> Run:
        return cls(row.algorithm, cold_variant(row), json.dumps(row.config, sort_keys=True))

    @property
    def flagged(self) -> bool:
        """True for the default runs held to the target (BCD's and the GA's)."""
        return self.algorithm in FLAGGED and self.variant == "default"

    def sort_key(self) -> tuple[int, bool, bool, str, str]:
        rank = ORDER.index(self.algorithm) if self.algorithm in ORDER else len(ORDER)
        return rank, self.variant != "default", self.variant != "paper", self.variant, self.config


def run_names(runs: Iterable[Run]) -> dict[Run, str]:
    """``BCD``, ``GA [paper]``, ``GA (max_generations=12)``: each run's name; settings are named only
    where one algorithm and variant ran with several (and then only those that differ)."""
    runs = sorted(set(runs), key=Run.sort_key)
    by_kind: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        by_kind[(r.algorithm, r.variant)].append(r)
    names = {}
    for (algorithm, variant), group in by_kind.items():
        base = algorithm.upper() if algorithm != "best" else "best"
        base += "" if variant == "default" else f" [{variant}]"
        configs = [json.loads(r.config) for r in group]
        differ = sorted({k for c in configs for k in c if len({json.dumps(d.get(k)) for d in configs}) > 1})
        for r, c in zip(group, configs, strict=True):
            extra = ", ".join(f"{k}={json.dumps(c.get(k))}" for k in differ)
            names[r] = f"{base} ({extra})" if extra else base
    return names


@dataclass
class Outcome:
    """One run at one point: per seed its best feasible throughput [Mbit], or why there is none."""

    run: Run
    seeds: dict[int, float | str]
    """seed -> throughput of the better of the run's feasible cases (original and ``+warm``), else
    ``"infeasible"`` (a case returned, none feasible) or ``"failed"`` (no case returned)."""

    @property
    def values(self) -> list[float]:
        return [v for v in self.seeds.values() if not isinstance(v, str)]

    @property
    def mean(self) -> float | None:
        return statistics.fmean(self.values) if self.values else None

    def status(self) -> str | None:
        """None when some seed is feasible, else ``"infeasible"`` or ``"failed"``."""
        if self.values:
            return None
        return INFEASIBLE if INFEASIBLE in self.seeds.values() else FAILED


def shortfall(best: float, value: float | None) -> float | None:
    """``(best - value) / best`` in % (0 where the best is 0 Mbit); None without a value."""
    if value is None:
        return None
    return 0.0 if best == 0.0 else 100.0 * (best - value) / best


@dataclass
class Checked:
    """A run at a point with a best-known value: its shortfalls and whether it misses the target."""

    point: Point
    outcome: Outcome
    best: float

    @property
    def mean_pct(self) -> float | None:
        return shortfall(self.best, self.outcome.mean)

    @property
    def best_seed_pct(self) -> float | None:
        return shortfall(self.best, max(self.outcome.values, default=None))

    def worst_seed(self) -> str:
        """The worst seed's shortfall, or ``infeasible``/``failed`` where a seed has no feasible case."""
        bad = [v for v in self.outcome.seeds.values() if isinstance(v, str)]
        if bad:
            return INFEASIBLE if INFEASIBLE in bad else FAILED
        return _pct(shortfall(self.best, min(self.outcome.values)))

    @property
    def violation(self) -> bool:
        """True for a flagged run whose seed mean lies more than :data:`TARGET_PCT` below, or none feasible."""
        if not self.outcome.run.flagged:
            return False
        return self.mean_pct is None or self.mean_pct > TARGET_PCT

    def to_json(self, names: dict[Run, str]) -> dict[str, Any]:
        return {
            "run": names[self.outcome.run],
            "flagged": self.outcome.run.flagged,
            "seeds": {str(s): v for s, v in sorted(self.outcome.seeds.items())},
            "mean_mbit": self.outcome.mean,
            "shortfall_mean_pct": self.mean_pct,
            "shortfall_best_seed_pct": self.best_seed_pct,
            "worst_seed": self.worst_seed(),
            "violation": self.violation,
        }


@dataclass
class Quality:
    """One experiment's points, each with its best-known value and every run there."""

    experiment: str
    points: list[Point]
    outcomes: list[dict[Run, Outcome]]
    names: dict[Run, str]

    def checked(self) -> list[Checked]:
        """Every run at every point with a best-known value."""
        return [
            Checked(p, o, p.best)
            for p, runs in zip(self.points, self.outcomes, strict=True)
            if p.best is not None
            for o in runs.values()
        ]

    def runs(self) -> list[Run]:
        return sorted(self.names, key=Run.sort_key)

    def gap_range(self, run: Run, group: tuple[str, str]) -> tuple[float, float] | None:
        """(min, max) of throughput / bound over the run's feasible cases with a bound in ``group``."""
        gaps = [
            r.throughput_mbit / b
            for p in self.points
            if p.group == group
            for r in p.rows
            if Run.of(r) == run and _feasible(r) and (b := case_bound(r))
        ]
        return (min(gaps), max(gaps)) if gaps else None

    def to_json(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "target_pct": TARGET_PCT,
            "points": [
                {
                    "where": p.where(),
                    "mode": p.group[0],
                    "backend/device": p.group[1],
                    "best_mbit": p.best,
                    "best_by": _by(p, self.names),
                    "bound_mbit": point_bound(p),
                    "certified_shortfall_pct": certified_shortfall(p),
                    "runs": [
                        Checked(p, o, p.best).to_json(self.names)
                        if p.best is not None
                        else {"run": self.names[o.run], "seeds": {str(k): v for k, v in o.seeds.items()}}
                        for o in runs.values()
                    ],
                }
                for p, runs in zip(self.points, self.outcomes, strict=True)
            ],
            "summary": _summary(self),
            "certified": certified_summary(self),
        }


def point_bound(point: Point) -> float | None:
    """The smallest bound [Mbit] stored with ``point``'s cases (feasible or not: every one bounds
    the point's optimum, so the smallest is the tightest proof); None when none has one."""
    return min((b for r in point.rows if (b := case_bound(r))), default=None)


def certified_shortfall(point: Point) -> float | None:
    """``100 (1 - best-known / bound)`` [%]: no feasible point of the problem lies further above
    the best-known value (:func:`point_bound`); None without a best-known value or a bound."""
    bound = point_bound(point)
    if point.best is None or not bound:
        return None
    return 100.0 * (1.0 - point.best / bound)


def certified_text(pct: float | None) -> str:
    """``within 0.86 % of optimal`` (``-`` without one; a negative one says the bound is broken)."""
    if pct is None:
        return MISSING
    return f"within {pct:.2f} % of optimal" if pct >= 0 else f"{-pct:.2f} % above the bound (check the bound)"


def certified_summary(q: Quality) -> dict[str, Any]:
    """Per experiment: how many points have a best-known value and a bound, and the median and
    worst certified shortfall of their best-known values."""
    pcts = [s for p in q.points if (s := certified_shortfall(p)) is not None]
    return {
        "points_with_bound": len(pcts),
        "points": sum(p.best is not None for p in q.points),
        "certified_shortfall_median_pct": statistics.median(pcts) if pcts else None,
        "certified_shortfall_worst_pct": max(pcts, default=None),
    }


def _feasible(row: Row) -> bool:
    return row.ok and bool(row.feasible) and row.throughput_mbit is not None


def outcomes(point: Point) -> dict[Run, Outcome]:
    """Every run at ``point``, seed by seed (the ``+warm`` re-solve merged into its run)."""
    found: dict[Run, dict[int, float | str]] = defaultdict(dict)
    for r in point.rows:
        seeds = found[Run.of(r)]
        old = seeds.get(r.seed)
        if _feasible(r):
            value = float(r.throughput_mbit)
            seeds[r.seed] = max(old, value) if isinstance(old, float) else value
        elif not isinstance(old, float):
            seeds[r.seed] = INFEASIBLE if r.ok or old == INFEASIBLE else FAILED
    return {run: Outcome(run, seeds) for run, seeds in sorted(found.items(), key=lambda kv: kv[0].sort_key())}


def check_quality(experiment: str, rows: Iterable[Row]) -> Quality:
    """The best-known value of every point of one experiment and each run's outcome there."""
    pts = points(list(rows), per_uav=False)
    per_point = [outcomes(p) for p in pts]
    names = run_names(run for runs in per_point for run in runs)
    return Quality(experiment, pts, per_point, names)


def by_experiment(rows: Iterable[Row]) -> list[Quality]:
    """:func:`check_quality` of every experiment among ``rows``, in first-seen order."""
    parts: dict[str, list[Row]] = defaultdict(list)
    for r in rows:
        parts[r.experiment].append(r)
    return [check_quality(name, part) for name, part in parts.items()]


def _summary(q: Quality) -> list[dict[str, Any]]:
    """Per settings group and run: points checked, within the target, violations, shortfalls, gap range."""
    out = []
    checked = q.checked()
    for group in dict.fromkeys(p.group for p in q.points):
        for run in q.runs():
            mine = [c for c in checked if c.point.group == group and c.outcome.run == run]
            gap = q.gap_range(run, group)
            if not mine and gap is None:
                continue
            pcts = [c.mean_pct for c in mine if c.mean_pct is not None]
            out.append(
                {
                    "experiment": q.experiment,
                    "mode": group[0],
                    "backend/device": group[1],
                    "run": q.names[run],
                    "flagged": run.flagged,
                    "points_checked": len(mine),
                    "within_target": sum(p <= TARGET_PCT for p in pcts),
                    "without_feasible": sum(c.mean_pct is None for c in mine),
                    "violations": sum(c.violation for c in mine),
                    "shortfall_median_pct": statistics.median(pcts) if pcts else None,
                    "shortfall_worst_pct": max(pcts, default=None),
                    "gap_min": gap[0] if gap else None,
                    "gap_max": gap[1] if gap else None,
                }
            )
    return out


# ---------------------------------------------------------------------- the report's section
def quality_json(rows: Iterable[Row]) -> dict[str, Any]:
    """``results.json``'s ``quality``: per experiment its points, runs, shortfalls and summary."""
    return {q.experiment: q.to_json() for q in by_experiment(rows)}


def quality_tables(results: list[Quality]) -> list[Table]:
    """The summary per run, the violations, then each experiment's shortfall per point and run."""
    summary = [s for q in results for s in _summary(q)]
    tables = [
        Table.from_records(
            "Quality against the best-known point: summary per run",
            [_summary_record(s) for s in summary],
            summary,
            [
                (
                    f"target: BCD's and the GA's default runs within {TARGET_PCT:g} % of every point's "
                    "best-known value (the GA by its mean over seeds); other runs are shown, not flagged. "
                    "within: points where the run's mean lies at most that far below; no feasible case: "
                    "points where none of its seeds is feasible (a violation for a default run); gap: "
                    "throughput / relaxation bound over the run's feasible cases stored with one."
                )
            ],
        )
    ]
    bad = [(q, c) for q in results for c in q.checked() if c.violation]
    if bad:
        tables.append(
            Table.from_records(
                f"Points where a default run lies more than {TARGET_PCT:g} % below the best-known value",
                [_violation_record(q, c) for q, c in bad],
                [{"experiment": q.experiment, **c.to_json(q.names)} for q, c in bad],
            )
        )
    tables += [_point_table(q) for q in results if any(p.best is not None for p in q.points)]
    return tables


def quality_section(rows: Iterable[Row]) -> str:
    """The report's section "Quality against the best-known point" (Markdown)."""
    results = by_experiment(rows)
    if not results:
        return ""
    md = [
        "## Quality against the best-known point\n",
        (
            "A point is one problem of an experiment: the scenario after its scheme, what the scheme fixes, "
            "the mode and backend/device (cases of other backends/devices or modes never meet). Its best-known "
            "value is the largest throughput of a case the numpy float64 reference finds feasible, over every "
            "solver, variant and seed. A run's shortfall there is (best-known - its throughput) / best-known; "
            "a `+warm` re-solve counts as its run (per seed the better of the two). Over several seeds the "
            "mean over the feasible seeds is the run's value; the worst seed is shown beside it.\n"
        ),
    ]
    for q in results:
        flagged = [s for s in _summary(q) if s["flagged"]]
        certified = certified_summary(q)
        if certified["points_with_bound"]:
            md.append(
                f"- `{q.experiment}`: the best-known values are within "
                f"{certified['certified_shortfall_median_pct']:.2f} % of optimal at the median, "
                f"{certified['certified_shortfall_worst_pct']:.2f} % at worst, over the "
                f"{certified['points_with_bound']} of {certified['points']} points with a bound "
                "(certified: 100 (1 - best-known / bound))"
            )
        if not flagged:
            md.append(f"- `{q.experiment}`: no default BCD or GA run")
            continue
        md.append(
            f"- `{q.experiment}`: "
            + "; ".join(
                f"{s['run']} ({s['mode']}, {s['backend/device']}): {s['points_checked']} points checked, "
                f"{s['within_target']} within {TARGET_PCT:g} %, {s['violations']} violations"
                for s in flagged
            )
        )
    md.append("")
    md += [t.markdown() for t in quality_tables(results)]
    return "\n".join(md)


def _summary_record(s: dict[str, Any]) -> dict[str, str]:
    gap = (
        MISSING
        if s["gap_min"] is None
        else f"{fmt_share(s['gap_min'], 1)} – {fmt_share(s['gap_max'], 1)} "
        f"({100 * (1 - s['gap_max']):.1f} – {100 * (1 - s['gap_min']):.1f} % below it)"
    )
    return {
        "experiment": s["experiment"],
        "mode, device": f"{s['mode']}, {s['backend/device']}",
        "run": s["run"],
        "target": f"≤ {TARGET_PCT:g} %" if s["flagged"] else "shown",
        "points checked": str(s["points_checked"]),
        f"within {TARGET_PCT:g} %": str(s["within_target"]),
        "no feasible case": str(s["without_feasible"]),
        "violations": str(s["violations"]) if s["flagged"] else MISSING,
        "median shortfall": _pct(s["shortfall_median_pct"]),
        "worst shortfall": _pct(s["shortfall_worst_pct"]),
        "throughput / bound (shortfall below the bound)": gap,
    }


def _violation_record(q: Quality, c: Checked) -> dict[str, str]:
    o = c.outcome
    return {
        "experiment": q.experiment,
        "mode, device": f"{c.point.group[0]}, {c.point.group[1]}",
        "point": c.point.where(),
        "best-known [Mbit] (by)": f"{fmt(c.best)} ({_by(c.point, q.names)})",
        "run": q.names[o.run],
        "seeds": str(len(o.seeds)),
        "mean [Mbit]": fmt(o.mean) if o.mean is not None else o.status() or MISSING,
        "shortfall (mean)": _pct(c.mean_pct),
        "best seed": _pct(c.best_seed_pct),
        "worst seed": c.worst_seed(),
    }


def _point_table(q: Quality) -> Table:
    """One row per point with a best-known value, one column per run: its shortfall (mean over seeds)."""
    runs = q.runs()
    records, data = [], []
    for p, outs in zip(q.points, q.outcomes, strict=True):
        if p.best is None:
            continue
        checked = {run: Checked(p, o, p.best) for run, o in outs.items()}
        records.append(
            {
                "point": p.where(),
                "mode, device": f"{p.group[0]}, {p.group[1]}",
                "best-known [Mbit] (by)": f"{fmt(p.best)} ({_by(p, q.names)})",
                "bound [Mbit]": fmt(bound) if (bound := point_bound(p)) else MISSING,
                "best-known: certified": certified_text(certified_shortfall(p)),
                **{q.names[run]: _shortfall_cell(checked.get(run)) for run in runs},
            }
        )
        data.append(
            {
                "where": p.where(),
                "best_mbit": p.best,
                "bound_mbit": bound,
                "certified_shortfall_pct": certified_shortfall(p),
                **{q.names[r]: c.to_json(q.names) for r, c in checked.items()},
            }
        )
    return Table.from_records(
        f"Shortfall against the best-known point: `{q.experiment}`",
        records,
        data,
        [
            (
                "bound: the smallest upper bound on the point's optimum stored with its cases; certified: "
                "the best-known value is at most this far below the optimum, 100 (1 - best-known / bound). "
                "Each run's cell: its shortfall below the point's best-known value (mean over seeds; with "
                f"several seeds the worst one in brackets); ✗: a default run more than {TARGET_PCT:g} % "
                f"below; {MISSING}: not run there."
            )
        ],
    )


def _shortfall_cell(c: Checked | None) -> str:
    if c is None:
        return MISSING
    text = _pct(c.mean_pct) if c.mean_pct is not None else c.outcome.status() or MISSING
    if len(c.outcome.seeds) > 1 and c.mean_pct is not None:
        text += f" (worst {c.worst_seed()})"
    return text + (" ✗" if c.violation else "")


def _by(point: Point, names: dict[Run, str]) -> str:
    """The runs (and seeds) whose feasible case reaches the point's best."""
    rows = point.best_rows()
    return ", ".join(dict.fromkeys(f"{names[Run.of(r)]} seed {r.seed}" for r in rows)) or MISSING


def _pct(p: float | None) -> str:
    return MISSING if p is None else f"{p:.2f} %"
