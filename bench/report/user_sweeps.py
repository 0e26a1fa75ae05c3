"""The report's sections of user sweeps: every stored experiment that is not one of the paper's.

Per panel of the sweep, one table (a row per grid point with every axis's value, per run --
algorithm, variant, scheme -- the throughput, mean ± standard deviation over the seeds where a
run has several, † where the numpy float64 reference finds a solution infeasible, ʷ where it holds
a warm result, and the mean total time) and, for grids of one or two axes, one PNG: throughput over
the first axis, a line per run (and per value of the second axis), error bars of one standard
deviation over the seeds. A run's number at a point is, seed by seed, the harness's result along
the sweep (:func:`~skycache.bench.harness.warm_start.harness_rows`): the better of the cold case and its
warm cases, whose time is the cold solve's plus the warm re-solve's; a warm case is never a run of
its own.

Everything comes from the stored cases. A case's grid point is read from its label
(:attr:`skycache.bench.harness.experiments.Case.label` names every axis value); the first axis's value
is its exact stored ``x``. The sweep file itself is not stored: its description (and axis label)
is shown when the command line logged with the experiment's latest run names a sweep file that
still exists and still names this experiment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skycache.bench.harness.experiments import EXTRA_EXPERIMENTS, SCHEME_LABELS
from skycache.bench.harness.store import Row
from skycache.bench.harness.sweep_file import Sweep, SweepError, load_sweep, shipped_sweep
from skycache.bench.harness.warm_start import harness_rows
from skycache.bench.report.cells import Agg, Cells, case_x, cell, describe, marks
from skycache.bench.report.plots import plot_series
from skycache.bench.report.scaling import EXPERIMENT as SCALING
from skycache.bench.report.scaling import scaling_section
from skycache.bench.report.table import MISSING, Table, fmt, fmt_s

Point = tuple[tuple[str, float], ...]
"""A grid point: (axis name, value) for every axis of the panel, first axis first."""
Run = tuple[str, str, str]
"""A run of a panel: (algorithm, variant, scheme)."""
QUICK_NOTE = (
    "Quick mode (`--quick`): T is 5 or 6 s (S scaled by the same factor), each axis keeps its quick "
    "values, and the solvers run a few iterations."
)
SPREAD_NOTE = "Throughput: mean ± sample standard deviation over the seeds of a run, where it has several."
PLOT_AXES = 2
"""Panels with at most this many axes get a PNG; the others a table only."""


@dataclass
class SweepSection:
    """One user sweep's part of the report: its Markdown, its tables and the PNGs written."""

    markdown: str
    tables: list[Table] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def sweep_section(name: str, rows: list[Row], runs: list[dict[str, Any]], out: Path) -> SweepSection:
    """The body of experiment ``name``'s section (below its heading): description, then per panel
    its table and, for grids of up to :data:`PLOT_AXES` axes, its PNG in ``out``."""
    sweep = logged_sweep(name, runs)
    quick = rows[0].mode == "quick"
    md = [
        f"{_sentence(sweep.description)}Sweep file `{sweep.path}` (named by the logged command line; "
        "read now).\n"
        if sweep is not None
        else "The sweep file is not found (the results file stores no sweep file): rendered from the cases.\n"
    ]
    section = SweepSection("")
    for panel in dict.fromkeys(r.params["panel"] for r in rows):
        part = harness_rows(r for r in rows if r.params["panel"] == panel)
        x_label = _x_label(sweep, panel, part)
        table, cells = panel_table(name, panel, part, x_label, quick)
        section.tables.append(table)
        md.append(table.markdown())
        axes = _axes(part)
        if 1 <= len(axes) <= PLOT_AXES:
            series = panel_series(part, cells)
            stem = f"sweep-{name}-{panel}".replace(" ", "_").replace("/", "_")
            png = plot_series(series, out / f"{stem}.png", table.title, x_label, "total throughput [Mbit]")
            section.files.append(png)
            md.append(f"![{stem}]({png.name})\n")
    if name == SCALING:
        scaling = scaling_section(rows, out, quick)
        section.tables += scaling.tables
        section.files += scaling.files
        md.append(scaling.markdown)
    section.markdown = "\n".join(md) + "\n"
    return section


def logged_sweep(name: str, runs: list[dict[str, Any]]) -> Sweep | None:
    """The sweep file named on the command line of ``name``'s latest logged run (``skycache bench
    sweep FILE.toml``), when it still exists and still names ``name``; the shipped sweep of one of
    :data:`~skycache.bench.harness.experiments.EXTRA_EXPERIMENTS` run by name; None otherwise."""
    for run in reversed([r for r in runs if r["experiment"] == name]):
        command = [str(a) for a in run["options"].get("command") or []]
        if "sweep" not in command:
            if name in EXTRA_EXPERIMENTS:
                return shipped_sweep(name)
            continue
        for arg in command[command.index("sweep") + 1 :]:
            if not arg.endswith(".toml") or not Path(arg).is_file():
                continue
            try:
                sweep = load_sweep(arg)
            except (SweepError, UnicodeDecodeError):
                continue
            if sweep.name == name:
                return sweep
    return None


def case_point(row: Row) -> Point:
    """Every axis value of a stored case's grid point, first axis first (its exact ``x``).

    Read from the label ``EXPERIMENT PANEL NAME=VALUE ... ALGORITHM ...``; a one-axis grid's
    label names its axis too, a grid without axes none.
    """
    p = row.params
    head = f"{row.experiment} {p['panel']}"
    point: list[tuple[str, float]] = []
    if row.label.startswith(head):
        for token in row.label[len(head) :].split():
            axis, eq, value = token.partition("=")
            if not eq:
                break
            point.append((axis, float(value)))
    if p["x_name"] and (not point or point[0][0] != p["x_name"]):
        point = [(p["x_name"], case_x(row))]
    if point:
        point[0] = (point[0][0], case_x(row))
    return tuple(point)


def panel_table(
    experiment: str, panel: str, rows: list[Row], x_label: str, quick: bool
) -> tuple[Table, Cells]:
    """A panel's table: a row per grid point (and setting), per run throughput and time; ``rows``
    are the panel's :func:`~skycache.bench.harness.warm_start.harness_rows`."""
    runs = _runs(rows)
    schemes = len({r.scheme for r in rows}) > 1
    cells = Cells(rows, _family)
    axes = _axes(rows)
    rests = sorted({case_point(r)[1:] for r in rows}, key=lambda rest: [v for _, v in rest])
    records, data = [], []
    for x in cells.xs():
        for rest in rests:
            families = [(rest, run) for run in runs]
            if not any(cells.labels(f, x) for f in families):
                continue
            for combo in cells.combinations(x, families):
                values = dict(((axes[0], x), *rest)) if axes else {}
                record = {
                    **(
                        {(x_label if i == 0 else a): _show(values.get(a)) for i, a in enumerate(axes)}
                        if axes
                        else {"point": "single point"}
                    ),
                    **cells.settings_column(combo),
                }
                entry: dict[str, Any] = {"point": values, **cells.settings_data(combo), "runs": {}}
                for run in runs:
                    agg = cells.get((rest, run), x, combo)
                    text = run_label(run, schemes)
                    record[f"{text} [Mbit]"] = cell(agg, fmt_spread)
                    record[f"{text} time [s]"] = cell(agg, lambda a: fmt_s(a.time_s))
                    entry["runs"][text] = None if agg is None else agg.to_json()
                records.append(record)
                data.append(entry)
    seeds = ", ".join(
        f"{run_label(run, schemes)} {len({r.seed for r in rows if _run(r) == run})}" for run in runs
    )
    notes = [*cells.note(), SPREAD_NOTE + f" Seeds per run: {seeds}.", *([QUICK_NOTE] if quick else [])]
    title = f"{experiment}: {panel}" + (" (quick mode)" if quick else "")
    return Table.from_records(title, records, data, notes), cells


def panel_series(rows: list[Row], cells: Cells) -> dict[str, dict[str, Any]]:
    """The plot's series of a panel: one per run, value of the second axis and setting, over the
    first axis (the ``Series`` form of :mod:`~skycache.bench.report.figure_series`, ours only)."""
    schemes = len({r.scheme for r in rows}) > 1
    rests = sorted({case_point(r)[1:] for r in rows}, key=lambda rest: [v for _, v in rest])
    out: dict[str, dict[str, Any]] = {}
    for run in _runs(rows):
        for rest in rests:
            for label in cells.labels((rest, run)):
                aggs = {x: cells.get((rest, run), x, label) for x in cells.xs()}
                aggs = {x: a for x, a in aggs.items() if a is not None and a.ok}
                if not aggs:
                    continue
                text = ", ".join(
                    [run_label(run, schemes), *(f"{a} = {_show(v)}" for a, v in rest)]
                    + ([describe(label)] if label else [])
                )
                out[text] = {
                    "curve": run[0],
                    "label": text,
                    "quick": False,
                    "settings": describe(label),
                    "x": list(aggs),
                    "ours": [a.throughput_mbit for a in aggs.values()],
                    "std": [a.throughput_std for a in aggs.values()],
                    "gap": [a.gap for a in aggs.values()],
                    "infeasible": [x for x, a in aggs.items() if a.feasible is False],
                    "warm": [x for x, a in aggs.items() if a.warm],
                    "x_paper": [],
                    "paper": [],
                }
    return out


def run_label(run: Run, schemes: bool) -> str:
    """``GA [paper] 3D+OP``: a run as its column names it (the scheme only where a panel has several)."""
    algorithm, variant, scheme = run
    return (
        algorithm.upper()
        + ("" if variant == "default" else f" [{variant}]")
        + (f" {SCHEME_LABELS.get(scheme, scheme)}" if schemes else "")
    )


def fmt_spread(agg: Agg) -> str:
    """Mean throughput [Mbit], ``± std`` over several seeds, then its marks (:func:`~skycache.bench.report.cells.marks`)."""
    spread = "" if agg.throughput_std is None else f" ± {fmt(agg.throughput_std)}"
    return fmt(agg.throughput_mbit) + spread + marks(agg)


def _run(row: Row) -> Run:
    return (row.algorithm, row.params["variant"], row.scheme)


def _family(row: Row) -> tuple[Point, Run]:
    """A table cell's family: the grid point beyond the first axis, and the run."""
    return (case_point(row)[1:], _run(row))


def _runs(rows: Sequence[Row]) -> list[Run]:
    return list(dict.fromkeys(_run(r) for r in rows))


def _axes(rows: Sequence[Row]) -> list[str]:
    """The panel's axis names, first axis first (a union over its cases)."""
    return list(dict.fromkeys(a for r in rows for a, _ in case_point(r)))


def _x_label(sweep: Sweep | None, panel: str, rows: list[Row]) -> str:
    """The panel's ``x_label`` from the sweep file when found, else the first axis's name."""
    if sweep is not None and panel in {p.name for p in sweep.panels} and sweep.panel(panel).x_label:
        return sweep.panel(panel).x_label
    axes = _axes(rows)
    return axes[0] if axes else ""


def _show(value: float | None) -> str:
    return MISSING if value is None else f"{value:g}"


def _sentence(text: str) -> str:
    """``text`` as a sentence followed by a space ("" for no text)."""
    text = text.strip()
    return "" if not text else text + ("" if text[-1] in ".!?" else ".") + " "
