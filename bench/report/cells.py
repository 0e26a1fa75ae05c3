"""Stored cases into table cells: grouped by their full settings, then averaged over seeds.

A table cell (one solver, one x, one backend/device or variant) may only average cases that
differ in nothing but their seed. :func:`settings` is everything else that decides a case's
numbers; :class:`Cells` keeps cases whose settings differ inside one cell apart, under a
:data:`Label` naming what differs, so a table shows them as separate rows or curves. Quick-mode
and full cases never share a table: :func:`by_mode` splits them before one is built.

A case's number is the harness's result along the sweep (:func:`~skycache.bench.harness.warm_start.harness_rows`):
the better of its cold solve and its warm re-solves from neighbouring grid points, so a run's cell
averages, seed by seed, the best of the two; a cell holding a warm result is marked :data:`WARM_MARK`.
"""

from __future__ import annotations

import json
import math
import statistics
from collections import defaultdict
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, field
from typing import Any

from skycache.bench.harness.store import Row
from skycache.bench.harness.warm_start import from_warm, harness_rows
from skycache.bench.report.table import INFEASIBLE_MARK, MISSING, NOT_RUN, fmt, fmt_share, ratio

Setting = tuple[str, str]
"""A setting's (scope, name): scope ``case``, ``scenario`` (an override of the preset) or the solver."""
Label = tuple[tuple[Setting, str], ...]
"""The settings (with their values as JSON) that set some cases of a cell apart; ``()`` when none do."""
_COMMON_SCOPES = ("case", "scenario")
SPLIT_NOTE = (
    "Cases whose settings differ are shown apart, never averaged: the settings column names what "
    "differs (default: the solver's or the preset's own value)."
)
WARM_MARK = "ʷ"
"""Marks a throughput cell holding a warm result (of one seed at least)."""
WARM_NOTE = (
    f"{WARM_MARK}: from a warm start at a neighbouring sweep point (docs/harness.md), better than the "
    "cold solve; its time (and iterations) are the cold solve's plus the warm re-solve's."
)


def target(row: Row) -> str:
    """``backend/device`` of a row."""
    return f"{row.backend}/{row.device}"


def settings(row: Row) -> dict[Setting, str]:
    """Everything but the seed that decides a stored case's numbers, each value as canonical JSON.

    The mode (quick or full), backend/device, preset, scheme, altitude H, the scenario overrides
    of the preset and the solver settings on top of the solver's defaults (scoped by the solver).
    """
    p = row.params
    values: dict[Setting, Any] = {
        ("case", "mode"): row.mode,
        ("case", "backend/device"): target(row),
        ("case", "preset"): p["preset"],
        ("case", "scheme"): row.scheme,
        ("case", "H"): p["H"],
        **{("scenario", k): v for k, v in p["overrides"].items()},
        **{(row.algorithm, k): v for k, v in row.config.items()},
    }
    return {k: json.dumps(v, sort_keys=True) for k, v in values.items()}


def by_mode(rows: Iterable[Row]) -> list[tuple[bool, list[Row]]]:
    """``(quick, rows)`` for the full cases, then the quick ones (a mode without cases left out)."""
    rows = list(rows)
    parts = [(quick, [r for r in rows if (r.mode == "quick") == quick]) for quick in (False, True)]
    return [(quick, part) for quick, part in parts if part]


def describe(label: Label) -> str:
    """``ga max_generations=12; scenario S=1.75e+07``: what a label sets apart ("default": not set)."""
    return "; ".join(f"{setting_name(k)}={_show(json.loads(v))}" for k, v in label)


def setting_name(setting: Setting) -> str:
    """``preset``, ``scenario S``, ``ga max_generations``: a setting as the report names it."""
    scope, name = setting
    return name if scope == "case" else f"{scope} {name}"


def _show(value: Any) -> str:
    if value is None:
        return "default"
    return f"{value:g}" if isinstance(value, float) else str(value)


def case_bound(row: Row) -> float | None:
    """A stored case's relaxation upper bound [Mbit] on its total (``info["certificate"]``, attached by
    :func:`skycache.solvers.solve`); None for a case stored without one."""
    certificate = (row.info or {}).get("certificate")
    return float(sum(certificate["bound_mbit"])) if certificate else None


@dataclass
class Agg:
    """Cases of one table cell: counts, and means over the successful ones (None when none).

    ``bound_mbit`` and ``gap`` (throughput / bound, per case) are means over the successful cases
    stored with a bound; None when there is none. ``warm`` counts the successful cases whose result
    comes from a warm case (:func:`~skycache.bench.harness.warm_start.from_warm`).
    """

    n: int
    ok: int
    throughput_mbit: float | None
    throughput_std: float | None
    time_s: float | None
    iterations: float | None
    feasible: bool | None
    timings: dict[str, float]
    bound_mbit: float | None
    gap: float | None
    warm: int
    rows: list[Row] = field(repr=False)

    @property
    def failed(self) -> int:
        return self.n - self.ok

    def to_json(self) -> dict[str, Any]:
        return {
            "cases": self.n,
            "ok": self.ok,
            "throughput_mbit": self.throughput_mbit,
            "throughput_std_mbit": self.throughput_std,
            "time_s": self.time_s,
            "iterations": self.iterations,
            "feasible": self.feasible,
            "timings_s": self.timings,
            "bound_mbit": self.bound_mbit,
            "gap": self.gap,
            "shortfall_pct": None if self.gap is None else 100 * (1 - self.gap),
            "seeds": sorted({r.seed for r in self.rows}),
            "warm_seeds": sorted({r.seed for r in self.rows if r.ok and from_warm(r)}),
        }


def aggregate(rows: Iterable[Row]) -> Agg:
    """Mean throughput, time and iterations over the successful cases of ``rows`` (one cell's
    :func:`~skycache.bench.harness.warm_start.harness_rows`: a cold case and its warm cases in one row)."""
    rows = list(rows)
    good = [r for r in rows if r.ok]

    def mean(values: list[float | None]) -> float | None:
        values = [v for v in values if v is not None and math.isfinite(v)]
        return statistics.fmean(values) if values else None

    thr = [r.throughput_mbit for r in good]
    keys = sorted({k for r in good for k in (r.timings or {})})
    bounded = [(r.throughput_mbit, case_bound(r)) for r in good if case_bound(r) is not None]
    return Agg(
        n=len(rows),
        ok=len(good),
        throughput_mbit=mean(thr),
        throughput_std=statistics.stdev(thr) if len(thr) > 1 else None,
        time_s=mean([r.time_total_s for r in good]),
        iterations=mean([r.iterations for r in good]),
        feasible=all(bool(r.feasible) for r in good) if good else None,
        timings={k: mean([(r.timings or {}).get(k) for r in good]) for k in keys},
        bound_mbit=mean([b for _, b in bounded]),
        gap=mean([ratio(f, b) for f, b in bounded]),
        warm=sum(from_warm(r) for r in good),
        rows=rows,
    )


def case_x(row: Row) -> float:
    """A case's position on its table's or figure's axis (T, M, S, P_WPT or c_r)."""
    return float(row.params["x"])


class Cells:
    """The cases of one table aggregated per cell ``(family, x)``, apart by differing settings.

    ``family(row)`` names the column group a case belongs to (a backend/device, a solver, a
    solver variant, a curve). :attr:`split` lists the settings that differ between cases of
    some cell; every case is labelled with its values of those (the ones of its own solver and
    the common ones), and only cases of one label are averaged. Warm cases join their cold
    case first (:func:`~skycache.bench.harness.warm_start.harness_rows`): never a family of their own.
    """

    def __init__(self, rows: Iterable[Row], family: Callable[[Row], Hashable]) -> None:
        rows = harness_rows(rows)
        per_cell: dict[Any, list[dict[Setting, str]]] = defaultdict(list)
        for r in rows:
            per_cell[(family(r), case_x(r))].append(settings(r))
        self.split: tuple[Setting, ...] = tuple(
            sorted(
                {
                    k
                    for group in per_cell.values()
                    for k in {k for s in group for k in s}
                    if len({s.get(k) for s in group}) > 1
                }
            )
        )
        buckets: dict[tuple[Any, float, Label], list[Row]] = defaultdict(list)
        for r in rows:
            buckets[(family(r), case_x(r), self.label(r))].append(r)
        self.aggs = {k: aggregate(v) for k, v in buckets.items()}

    def label(self, row: Row) -> Label:
        """The row's values of the split settings that concern it (``null``: the default)."""
        s = settings(row)
        return tuple(
            (k, s.get(k, "null")) for k in self.split if k[0] in _COMMON_SCOPES or k[0] == row.algorithm
        )

    def xs(self) -> list[float]:
        """Every x with a case, ascending."""
        return sorted({x for _, x, _ in self.aggs})

    def labels(self, family: Hashable, x: float | None = None) -> list[Label]:
        """The labels of ``family`` (at ``x``), in first-seen order."""
        return list(dict.fromkeys(lab for f, xv, lab in self.aggs if f == family and x in (None, xv)))

    def combinations(self, x: float, families: Iterable[Hashable]) -> list[Label]:
        """The table rows at ``x``: one label per family, agreeing on the settings they share.

        A family none of whose labels fits a row is "not run" there; each of its labels gets
        a row. Without split settings this is the single row ``[()]``.
        """
        combos: list[dict[Setting, str]] = [{}]
        for f in families:
            labels = self.labels(f, x)
            merged: list[dict[Setting, str]] = []
            used: set[Label] = set()
            for c in combos:
                fits = [lab for lab in labels if all(c.get(k, v) == v for k, v in lab)]
                merged += [{**c, **dict(lab)} for lab in fits] or [c]
                used.update(fits)
            combos = merged + [dict(lab) for lab in labels if lab not in used]
        return [tuple(sorted(c.items())) for c in combos]

    def get(self, family: Hashable, x: float, combo: Label = ()) -> Agg | None:
        """The cell of ``family`` at ``x`` whose label fits the row ``combo`` (None: not run)."""
        want = dict(combo)
        for (f, xv, lab), agg in self.aggs.items():
            if f == family and xv == x and all(want.get(k) == v for k, v in lab):
                return agg
        return None

    def settings_column(self, combo: Label) -> dict[str, str]:
        """``{"settings": ...}`` naming what sets this row apart; nothing when no setting is split."""
        return {"settings": describe(combo) or MISSING} if self.split else {}

    def settings_data(self, combo: Label) -> dict[str, dict[str, Any]]:
        """The same for ``results.json``: ``{"settings": {name: value}}`` (None: the default)."""
        return {"settings": {setting_name(k): json.loads(v) for k, v in combo}} if self.split else {}

    def note(self) -> list[str]:
        """The notes that explain the settings column and the warm mark (those the table needs)."""
        return ([SPLIT_NOTE] if self.split else []) + ([WARM_NOTE] if self.warm() else [])

    def warm(self) -> bool:
        """Whether a cell holds a warm result."""
        return any(agg.warm for agg in self.aggs.values())


def throughput(agg: Agg | None) -> float | None:
    return agg.throughput_mbit if agg is not None else None


def total_time(agg: Agg | None) -> float | None:
    return agg.time_s if agg is not None else None


def bound(agg: Agg | None) -> float | None:
    return agg.bound_mbit if agg is not None else None


def fmt_gap(agg: Agg) -> str:
    """Mean gap (throughput / bound) as a percentage with the shortfall below the bound beside it
    (``96.7 % (3.3 % short)``), "—" for cases stored without a bound."""
    if agg.gap is None:
        return fmt_share(None)
    return f"{fmt_share(agg.gap, 1)} ({100 * (1 - agg.gap):.1f} % short)"


def fmt_thr(agg: Agg) -> str:
    """Mean throughput [Mbit], marked when a solution fails a constraint under the float64 reference
    and when it holds a warm result."""
    return fmt(agg.throughput_mbit) + marks(agg)


def marks(agg: Agg) -> str:
    """A throughput cell's marks: :data:`INFEASIBLE_MARK`, then :data:`WARM_MARK` (those that apply)."""
    return (INFEASIBLE_MARK if agg.feasible is False else "") + (WARM_MARK if agg.warm else "")


def cell(agg: Agg | None, value: Callable[[Agg], str]) -> str:
    """A cell of ours: the value, "failed" when every case failed, "not run" when there is none."""
    if agg is None:
        return NOT_RUN
    if agg.ok == 0:
        return f"failed ({agg.n})"
    text = value(agg)
    return text + (f" ({agg.failed} failed)" if agg.failed else "")
