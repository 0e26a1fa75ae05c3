"""The series behind the paper's figures (``figures``), ours next to the published ones, and their tables.

A series is one curve of a figure: ``{"curve", "label", "quick", "x", "ours", "gap", "infeasible",
"warm", "x_paper", "paper"}``; ``gap`` is ours / the relaxation bound at each x (None where the cases
were stored without a bound), shown as a column of its own in the figure's table; ``warm`` lists the
x whose value holds a warm result (the better of a point's cold and warm solves,
:class:`~skycache.bench.report.cells.Cells`), marked in the table. Cases of one curve
whose settings differ become curves of their own (labelled with what differs); quick-mode cases
become curves without the paper's series.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from skycache.bench.harness.experiments import FIGURES, SCHEME_LABELS
from skycache.bench.harness.published import published
from skycache.bench.harness.store import Row
from skycache.bench.report.cells import (
    WARM_MARK,
    WARM_NOTE,
    Agg,
    Cells,
    Label,
    by_mode,
    describe,
    throughput,
    total_time,
)
from skycache.bench.report.table import (
    INFEASIBLE_MARK,
    NOT_RUN,
    QUICK_MARK,
    QUICK_NOTE,
    Table,
    fmt,
    fmt_s,
    fmt_share,
    pair,
)

Series = dict[str, Any]
CURVE_LABELS = {
    "bcd": "BCD",
    "ga": "GA",
    "drl": "DRL",
    **{k: SCHEME_LABELS[v[1]] for k, v in FIGURES["fig_schemes_vs_S"].curves.items()},
}


def figure_series(rows: list[Row], name: str) -> dict[str, Series]:
    """Ours and the published series of one figure, by curve (throughput [Mbit])."""
    fig = FIGURES[name]
    pub = {k: [float(v) for v in values] for k, values in published()[name].items()}
    mine = [r for r in rows if r.params["panel"] == name]
    curves = {curve: (family, pub[fig.x_key], pub[curve]) for curve, family in fig.curves.items()}
    out = _series(mine, lambda r: (r.algorithm, r.scheme), curves, throughput)
    if "drl" in pub and any(r.mode != "quick" for r in mine):
        out["drl"] = _entry("drl", (), False, pub[fig.x_key], pub["drl"])
    return out


def runtime_series(rows: list[Row]) -> dict[str, Series]:
    """Running time [s] vs T (the paper's CPU runtime figure) from the ``fig_algorithms_vs_T`` cases."""
    pub = {k: [float(v) for v in values] for k, values in published()["fig_runtime_vs_T"].items()}
    mine = [r for r in rows if r.params["panel"] == "fig_algorithms_vs_T"]
    curves = {algo: (algo, pub["T"], pub[f"{algo}_s"]) for algo in ("bcd", "ga")}
    return _series(mine, lambda r: r.algorithm, curves, total_time)


def _series(
    rows: list[Row],
    family: Callable[[Row], Any],
    curves: dict[str, tuple[Any, list[float], list[float]]],
    value: Callable[[Agg | None], float | None],
) -> dict[str, Series]:
    """One series per curve, label and mode; ``curves`` maps a curve to (family, paper x, paper y)."""
    out: dict[str, Series] = {}
    for quick, part in by_mode(rows):
        cells = Cells(part, family)
        for curve, (fam, x_paper, paper) in curves.items():
            for label in cells.labels(fam) or [()]:
                aggs = {x: cells.get(fam, x, label) for x in cells.xs()}
                aggs = {x: a for x, a in aggs.items() if a is not None}
                s = _entry(curve, label, quick, [] if quick else x_paper, [] if quick else paper)
                s["x"] = list(aggs)
                s["ours"] = [value(a) for a in aggs.values()]
                s["gap"] = [a.gap for a in aggs.values()]
                s["infeasible"] = [x for x, a in aggs.items() if a.feasible is False]
                s["warm"] = [x for x, a in aggs.items() if a.warm]
                key = curve + (f" [{describe(label)}]" if label else "") + (" (quick)" if quick else "")
                out[key] = s
    return out


def _entry(curve: str, label: Label, quick: bool, x_paper: list[float], paper: list[float]) -> Series:
    """An empty series of ``curve`` under ``label`` (ours filled in by the caller)."""
    text = CURVE_LABELS.get(curve, curve) + (f" ({describe(label)})" if label else "")
    return {
        "curve": curve,
        "label": text,
        "quick": quick,
        "settings": describe(label),
        "x": [],
        "ours": [],
        "gap": [],
        "infeasible": [],
        "warm": [],
        "x_paper": x_paper,
        "paper": paper,
    }


def series_title(title: str, series: dict[str, Series], sep: str = " ") -> str:
    """A figure's title, marked (after ``sep``) when it shows quick-mode cases."""
    return title + (sep + QUICK_MARK if any(s["quick"] for s in series.values()) else "")


def series_table(
    title: str, x_label: str, series: dict[str, Series], digits: int = 2, seconds: bool = False
) -> Table:
    """A figure's numbers as a table: one row per x, "paper / ours" per curve ("ours" for quick ones).

    A throughput curve with cases stored with a bound gets a gap column (ours / bound) next to it;
    ours is marked where it fails a constraint (throughput only) and where it holds a warm result.
    """
    xs = sorted({x for s in series.values() for x in (*s["x"], *s["x_paper"])})
    show = fmt_s if seconds else (lambda v: fmt(v, digits))
    gapped = {
        key for key, s in series.items() if not seconds and any(g is not None for g in s.get("gap", ()))
    }
    body, data = [], []
    for x in xs:
        row = [f"{x:g}"]
        entry: dict[str, Any] = {"x": x}
        for key, s in series.items():
            o = _at(s["x"], s["ours"], x)
            bad = not seconds and x in s["infeasible"]
            warm = x in s["warm"]
            marks = (INFEASIBLE_MARK if bad else "") + (WARM_MARK if warm else "")
            ours = show(o) + marks if s["x"] else NOT_RUN
            entry[key] = {"ours": o, "ours_feasible": None if o is None else not bad, "ours_warm": warm}
            if s["quick"]:
                row.append(ours)
            else:
                p = _at(s["x_paper"], s["paper"], x)
                row.append(pair(show(p), ours))
                entry[key] = {"paper": p, **entry[key]}
            if key in gapped:
                g = _at(s["x"], s["gap"], x)
                row.append(fmt_share(g, 1))
                entry[key]["gap"] = g
        body.append(row)
        data.append(entry)
    headers = [x_label]
    for key, s in series.items():
        headers.append(f"{s['label']} " + ("ours (quick)" if s["quick"] else "paper / ours"))
        if key in gapped:
            headers.append(f"{s['label']} / bound")
    quick = any(s["quick"] for s in series.values())
    notes = [QUICK_NOTE] if quick else []
    if gapped:
        notes.append(
            "<curve> / bound: ours / the relaxation upper bound on the optimum (kernels/bound.py), "
            "a share of the optimum the solution is proven to reach at least."
        )
    if any(s["warm"] for s in series.values()):
        notes.append(WARM_NOTE)
    return Table(series_title(title, series), headers, body, data, notes)


def _at(xs: list[float], ys: list[Any], x: float) -> Any:
    for xv, yv in zip(xs, ys, strict=False):
        if abs(xv - x) < 1e-9:
            return yv
    return None
