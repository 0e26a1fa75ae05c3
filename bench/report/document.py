"""``REPORT.md``, PNG plots and ``results.json`` from a results file (and pytest-benchmark JSON files).

Every measured number in the report is read from the results file; the only other numbers are
the paper's, from ``published.toml``. Per experiment the report uses the ``full`` cases when
there are any and the ``quick`` ones otherwise (``mode`` forces one); quick tables and figures
are marked and carry no paper numbers. The tables come from :mod:`~skycache.bench.report.runtime_tables`,
:mod:`~skycache.bench.report.algorithm_tables` and :mod:`~skycache.bench.report.figure_series`, the consistency
checks (where the feasible set grows, the best result must not drop) from :mod:`~skycache.bench.report.consistency`.
Every other stored experiment (a user's sweep file) gets a section of its own from
:mod:`~skycache.bench.report.user_sweeps`; the machine, consistency, infeasible and failed-case sections
and ``results.json`` cover every reported experiment.
"""

from __future__ import annotations

import json
import statistics
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skycache.bench.harness.experiments import EXPERIMENTS, FIGURES, SCHEME_LABELS
from skycache.bench.harness.fingerprint import source_fingerprint
from skycache.bench.harness.store import ResultStore, Row
from skycache.bench.harness.warm_start import from_warm, orphan_warm_rows
from skycache.bench.report.algorithm_tables import algorithms_tables
from skycache.bench.report.benchjson import benchmark_tables, load_benchmarks
from skycache.bench.report.consistency import (
    REL_TOL,
    RELAXATIONS,
    Consistency,
    check_consistency,
    consistency_tables,
)
from skycache.bench.report.figure_series import figure_series, runtime_series, series_table
from skycache.bench.report.plots import plot_series
from skycache.bench.report.quality import quality_json, quality_section
from skycache.bench.report.runtime_tables import gpu_table, uav_table
from skycache.bench.report.table import Table
from skycache.bench.report.user_sweeps import sweep_section
from skycache.errors import SkycacheError
from skycache.kernels.numpy_backend import evaluate
from skycache.paths import check_input_file, check_output_dir, read_text
from skycache.plotting import plot_trajectories
from skycache.provenance import utc_now
from skycache.scenario import Scenario

MODES = ("auto", "full", "quick")
FIGURE_TITLES = {
    "fig_algorithms_vs_T": ("Throughput vs horizon T: BCD vs GA (S = 70 Mbit, P_WPT = 40 dB)", "T [s]"),
    "fig_algorithms_vs_PWPT": ("Throughput vs P_WPT: BCD vs GA (T = 30 s, S = 20 Mbit)", "P_WPT [dB]"),
    "fig_schemes_vs_S": ("Throughput vs demand S: schemes (T = 30 s, P_WPT = 40 dB, H = 5 m)", "S [Mbit]"),
    "fig_schemes_vs_PWPT": ("Throughput vs P_WPT: schemes (T = 30 s, S = 20 Mbit, H = 5 m)", "P_WPT [dB]"),
    "fig_schemes_vs_T": ("Throughput vs horizon T: schemes (S = 70 Mbit, P_max = 60 mW, H = 10 m)", "T [s]"),
    "fig_cache": ("Throughput vs cache ratio c_r: BCD vs GA (T = 20 s, S = 70 Mbit)", "c_r"),
}


class ReportError(SkycacheError, ValueError):
    """Nothing to report (empty results file and no benchmark file), or a bad report option."""


@dataclass
class Report:
    """What :func:`write_report` produced."""

    out: Path
    files: list[Path] = field(default_factory=list)
    tables: dict[str, list[Table]] = field(default_factory=dict)
    consistency: list[Consistency] = field(default_factory=list)
    orphans: int = 0
    """Warm rows left out (:func:`~skycache.bench.harness.warm_start.orphan_warm_rows`)."""


def select_rows(rows: list[Row], mode: str) -> tuple[list[Row], str]:
    """The rows of one experiment in ``mode`` (auto: full when present, else quick)."""
    if mode not in MODES:
        raise ReportError(f"report mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "auto":
        mode = "full" if any(r.mode == "full" for r in rows) else "quick"
    return [r for r in rows if r.mode == mode], mode


def write_report(
    results: str | Path | None,
    out: str | Path,
    mode: str = "auto",
    benchmarks: list[str | Path] = (),
    notes: str | Path | None = None,
    experiments: Sequence[str] = (),
) -> Report:
    """Write ``REPORT.md``, the PNGs and ``results.json`` into ``out`` and return what was written.

    ``notes`` is a Markdown file placed under the heading (e.g. what a run reduced and why).
    ``experiments`` restricts the report to these stored experiments (empty: every one): the
    paper's first, in :data:`EXPERIMENTS` order, then the others (user sweeps) by name.
    """
    out = check_output_dir(out, "report folder", ReportError, create=False)
    report = Report(out)
    by_exp: dict[str, tuple[list[Row], str]] = {}
    runs: list[dict[str, Any]] = []
    notes_text = (
        None if notes is None else read_text(notes, "notes file", ReportError, expected="a Markdown file")
    )
    if results is not None:
        try:
            check_input_file(results, "results file", ReportError, empty_ok=True)
        except ReportError as exc:
            hint = " (run `skycache bench` first)" if str(exc).endswith("does not exist") else ""
            raise ReportError(f"{exc}{hint}") from None
        store = ResultStore(results, create=False)  # reading never turns a file into a results file
        try:
            for name in _chosen(store.experiments(), experiments, results):
                rows, used = select_rows(store.rows(name, with_solution=True), mode)
                orphans = {r.id for r in orphan_warm_rows(rows)}
                report.orphans += len(orphans)
                rows = [r for r in rows if r.id not in orphans]
                if rows:
                    by_exp[name] = (rows, used)
            runs = [r for r in store.runs() if not experiments or r["experiment"] in experiments]
        finally:
            store.close()
    elif experiments:
        raise ReportError("--experiment needs a results file (--results)")
    bench_data = [(str(p), load_benchmarks(p)) for p in benchmarks]
    if not by_exp and not bench_data:
        raise ReportError(f"nothing to report: no cases in {str(results)!r} and no --benchmarks file")
    check_output_dir(out, "report folder", ReportError)

    md = [
        f"# skycache benchmark report\n\nGenerated {utc_now(readable=True)} from `{results}`"
        + (f" and {len(bench_data)} pytest-benchmark file(s)" if bench_data else "")
        + ".\n"
    ]
    if notes is not None:
        md.append(notes_text.rstrip() + "\n")
    md.append(_machine_section(by_exp, report.orphans))
    md.append(_runs_section(runs))
    sections = {
        "gpu-table": ("Running time with / without GPU", gpu_table),
        "uav-table": ("Running time vs number of UAVs", uav_table),
        "algorithms": (
            "Algorithms: DRL, BCD, GA, NLP and the portfolio, paper-mode beside improved, and the tau-cap ablation",
            algorithms_tables,
        ),
    }
    for name, (heading, build) in sections.items():
        if name not in by_exp:
            continue
        rows, used = by_exp[name]
        report.tables[name] = build(rows)
        md.append(f"## {heading} (`{name}`, {used} mode)\n\n{_settings(rows)}\n")
        md += [t.markdown() for t in report.tables[name]]
        md.append(_trajectory_section(report, name, rows))
    if "figures" in by_exp:
        md.append(_figures_section(report, *by_exp["figures"]))
    for name, (rows, used) in by_exp.items():
        if name not in EXPERIMENTS:
            md.append(_sweep_section(report, name, rows, used, runs))
    if by_exp:
        md.append(quality_section([r for rows, _ in by_exp.values() for r in rows]))
        md.append(_consistency_section(report, by_exp))
    md.append(_infeasible_section([r for rows, _ in by_exp.values() for r in rows]))
    failures = [r for rows, _ in by_exp.values() for r in rows if not r.ok]
    if failures:
        md.append("## Failed cases\n\n" + "\n".join(f"- {r.label}: `{r.error}`" for r in failures) + "\n")
    if bench_data:
        md.append("## Micro-benchmarks (pytest-benchmark)\n")
        report.tables["benchmarks"] = [t for src, data in bench_data for t in benchmark_tables(data, src)]
        md += [t.markdown() for t in report.tables["benchmarks"]]

    path = out / "REPORT.md"
    path.write_text("\n".join(md))
    report.files.append(path)
    report.files.append(_write_json(out / "results.json", results, by_exp, report))
    return report


def _chosen(stored: list[str], wanted: Sequence[str], results: Any) -> list[str]:
    """The experiments to report, the paper's first: ``wanted`` (each must be stored), else every one."""
    missing = [n for n in wanted if n not in stored]
    if missing:
        raise ReportError(
            f"--experiment {missing[0]!r}: no case of it in {str(results)!r}; stored: {', '.join(stored) or 'none'}"
        )
    names = [n for n in stored if not wanted or n in wanted]
    return [n for n in EXPERIMENTS if n in names] + sorted(n for n in names if n not in EXPERIMENTS)


# ---------------------------------------------------------------------- sections
def _sweep_section(report: Report, name: str, rows: list[Row], used: str, runs: list[dict[str, Any]]) -> str:
    """A user sweep: its description, a table per panel and a PNG per panel of one or two axes."""
    section = sweep_section(name, rows, runs, report.out)
    report.tables[name] = section.tables
    report.files += section.files
    return f"## Sweep `{name}` ({used} mode)\n\n{_settings(rows)}\n\n{section.markdown}"


def _machine_section(by_exp: dict[str, tuple[list[Row], str]], orphans: int = 0) -> str:
    rows = [r for rs, _ in by_exp.values() for r in rs]
    if not rows:
        return ""
    lines = ["## Machine, devices, versions\n"]
    for m in _distinct({k: v for k, v in r.machine.items() if k != "load_avg_1min"} for r in rows):
        lines.append(
            f"- machine: {m.get('cpu')}, {m.get('cores')} usable cores, {m.get('memory_gib', '?')} GiB, "
            f"{m.get('os')} {m.get('arch')}"
        )
    loads = sorted(r.machine["load_avg_1min"] for r in rows if r.machine.get("load_avg_1min") is not None)
    if loads:
        lines.append(
            f"- 1-minute load average when a case finished: median {statistics.median(loads):.1f}, range "
            f"{loads[0]:.1f}-{loads[-1]:.1f} (on {rows[0].machine.get('cores', '?')} cores; a load above "
            "the core count means the cases shared the CPU with other work and their times are inflated)"
        )
    for (b, d, name), n in Counter((r.backend, r.device, r.device_name) for r in rows).items():
        lines.append(f"- device `{b}/{d}`: {name} ({n} cases)")
    for v in _distinct(r.versions for r in rows):
        lines.append("- versions: " + ", ".join(f"{k} {val}" for k, val in sorted(v.items())))
    sources = Counter((r.algorithm, r.backend, r.source) for r in rows)
    lines.append(
        "- solver source fingerprints (bench.harness.fingerprint.source_fingerprint): "
        + ", ".join(f"{a}/{b} `{s}` ({n} cases)" for (a, b, s), n in sorted(sources.items(), key=str))
    )
    stale = sum(n for (a, b, s), n in sources.items() if s != source_fingerprint(a, b))
    lines.append(
        f"- {stale} of {len(rows)} cases were solved by solver code that differs from the code installed now "
        "(`skycache bench ... --rerun-stale` re-solves them)"
        if stale
        else "- every case was solved by the solver code installed now"
    )
    if orphans:
        lines.append(
            f"- {orphans} warm re-solve(s) of earlier solver code left out: their cold cases were re-solved "
            "by the code above and its warm pass did not repeat them (bench.harness.warm_start.orphan_warm_rows)"
        )
    originals = [r for r in rows if r.reused_from is None and r.ok]
    started = min((r.started_at for r in rows if r.started_at), default="?")
    finished = max((r.finished_at for r in rows if r.finished_at), default="?")
    lines.append(
        f"- cases: {len(rows)} ({sum(r.ok for r in rows)} ok, {sum(not r.ok for r in rows)} failed, "
        f"{sum(r.reused_from is not None for r in rows)} reused from another experiment); "
        f"solver time {sum(r.time_total_s or 0 for r in originals):.0f} s; "
        f"run from {started} to {finished} (UTC)"
    )
    for name, (rs, used) in by_exp.items():
        lines.append(f"- `{name}`: {len(rs)} cases, {used} mode")
    return "\n".join(lines) + "\n"


def _infeasible_section(rows: list[Row]) -> str:
    """Cases whose returned solution fails a constraint under the numpy float64 reference, and which."""
    bad = [r for r in rows if r.ok and not r.feasible and r.solution is not None]
    if not bad:
        return ""
    lines = [
        "## Infeasible results\n",
        "Solutions the numpy float64 reference (docs/model.md section 5, tol 1e-9) finds infeasible; "
        + "their throughput is marked † in the tables.\n",
    ]
    for r in bad:
        sol = r.solution
        ev = evaluate(Scenario.from_dict(r.scenario), sol.q, sol.tau, sol.Pu, sol.Ps)
        broken = [
            f"{name} (UAV {', '.join(str(m + 1) for m in np.flatnonzero(~ok))}, worst margin "
            f"{float(np.min(ev.margins[name])):.3g})"
            for name, ok in ev.constraints.items()
            if not np.all(ok)
        ]
        lines.append(f"- {r.label}: {'; '.join(broken)}")
    return "\n".join(lines) + "\n"


def _consistency_section(report: Report, by_exp: dict[str, tuple[list[Row], str]]) -> str:
    """Where one point's feasible set contains another's, the best stored throughput must not drop."""
    report.consistency = [check_consistency(name, rows) for name, (rows, _) in by_exp.items()]
    tables = consistency_tables(report.consistency)
    report.tables["consistency"] = tables
    moves: dict[str, list[str]] = {}
    for name, r in RELAXATIONS.items():
        moves.setdefault(r.reason, []).append(f"{'larger' if r.larger else 'smaller'} {name}")
    md = [
        "## Consistency checks\n",
        (
            "A point is one problem: the scenario after its scheme, what the scheme fixes (altitude, "
            "powers), the mode and backend/device. Its best is the largest throughput of a feasible case "
            "over every solver, setting and seed. Point B contains point A when B fixes nothing A leaves "
            "free and their scenarios differ only by these moves (T and dt never: N changes; a smaller S "
            "is no relaxation):\n"
        ),
        *[f"- {', '.join(names)}: {reason}" for reason, names in moves.items()],
        "",
        (
            "Each point is checked against the point it contains with the largest best, in total and per "
            "UAV across schemes (2D+2UAV in Com only for UAVs whose end points lie at z = H; Com's UAV 1 "
            f"in 3D+OP where c_r <= 0.9). A violation is a best more than {REL_TOL:g} (relative) below the "
            "contained point's; the last column evaluates the contained point's best solution at the "
            "containing point (numpy float64 reference). Checks that ran:\n"
        ),
    ]
    for c in report.consistency:
        _, used = by_exp[c.experiment]
        if not c.checks:
            md.append(f"- `{c.experiment}` ({used} mode): no point contains another (T is never compared)")
            continue
        md.append(
            f"- `{c.experiment}` ({used} mode): {sum(c.checks.values())} pairs of points compared; "
            f"violations: {len(c.violations)}; per-solver dips (informational): {len(c.per_solver)}"
        )
        md += [f"  - {k}: {n}" for k, n in sorted(c.checks.items())]
    if not any(c.violations for c in report.consistency):
        md.append("\nNo check failed: no best result drops where the feasible set grows.")
    md.append("")
    md += [t.markdown() for t in tables]
    return "\n".join(md)


def _runs_section(runs: list[dict[str, Any]]) -> str:
    """The harness invocations logged in the results file, with their duration."""
    if not runs:
        return ""
    lines = [
        "Harness runs logged in the results file:\n",
        "| experiment | started (UTC) | wall time [s] | solved | reused | already stored | failed |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        c = r["counts"]
        lines.append(
            f"| {r['experiment']} | {r['started_at']} | {r['seconds']:.0f} | {c['solved']} | {c['reused']} | "
            f"{c['skipped']} | {c['failed']} |"
        )
    return "\n".join(lines) + "\n"


def _settings(rows: list[Row]) -> str:
    """The solver settings the cases used (everything else: the solver's defaults)."""
    seen = Counter(
        (r.algorithm, r.params["variant"], json.dumps(r.config, sort_keys=True))
        for r in rows
        if not from_warm(r)
    )
    parts = [
        f"{a}{'' if v == 'default' else ' [' + v + ']'}: {c if c != '{}' else 'defaults'} ({n} cases)"
        for (a, v, c), n in seen.items()
    ]
    presets = {r.params["preset"] for r in rows}
    return (
        f"Preset {', '.join(sorted(presets))}. Solver settings on top of the defaults: "
        + "; ".join(parts)
        + "."
    )


def _figures_section(report: Report, rows: list[Row], used: str) -> str:
    quick = used == "quick"
    lines = "Ours only (quick mode: no paper series)." if quick else "Ours solid, the paper's dashed."
    md = [
        (
            f"## Figures (`figures`, {used} mode)\n\n{_settings(rows)}\n{lines} "
            "Com / 3D+OP / 2D+2UAV are solved by BCD (the paper's Com series equals its BCD series).\n"
        )
    ]
    tables = []
    for name in FIGURES:
        if not any(r.params["panel"] == name for r in rows):
            continue
        title, x_label = FIGURE_TITLES[name]
        series = figure_series(rows, name)
        png = plot_series(series, report.out / f"{name}.png", title, x_label, "total throughput [Mbit]")
        report.files.append(png)
        table = series_table(title, x_label, series)
        tables.append(table)
        md += [table.markdown(), f"![{name}]({png.name})\n"]
        if name == "fig_algorithms_vs_T":
            rt = runtime_series(rows)
            png = plot_series(
                rt,
                report.out / "fig_runtime_vs_T.png",
                "Running time vs T" + ("" if quick else " (paper: CPU)"),
                x_label,
                "running time [s]",
                log_y=True,
            )
            report.files.append(png)
            table = series_table(
                "Running time vs T" + ("" if quick else " (paper: MATLAB/CVX and Python on a Ryzen 7 4800H)"),
                x_label,
                rt,
                seconds=True,
            )
            tables.append(table)
            md += [table.markdown(), f"![fig_runtime_vs_T]({png.name})\n"]
    md.append(_trajectory_section(report, "figures", rows))
    report.tables["figures"] = tables
    return "\n".join(md)


def _trajectory_section(report: Report, experiment: str, rows: list[Row]) -> str:
    """3-D trajectories of representative cases: the smallest T (or largest M), first seed, each curve."""
    chosen = _trajectory_cases(experiment, rows)
    if not chosen:
        return ""
    md = ["Trajectories (3-D):\n"]
    for r in chosen:
        scenario = Scenario.from_dict(r.scenario)
        variant = "" if r.params["variant"] == "default" else f"-{r.params['variant']}"
        stem = (
            f"traj-{experiment}-{r.params['panel']}-{r.algorithm}{variant}-{r.scheme}-"
            f"{r.params['x_name']}{r.params['x']:g}-{r.backend}-{r.device}"
        ).replace(".", "p")
        title = (
            f"{r.algorithm.upper()}{variant} {SCHEME_LABELS[r.scheme]}, {r.params['x_name']} = "
            f"{r.params['x']:g}: {r.throughput_mbit:.2f} Mbit"
        )
        png = plot_trajectories(scenario, r.solution, report.out / f"{stem}.png", title)
        report.files.append(png)
        md.append(f"![{stem}]({png.name})")
    return "\n".join(md) + "\n"


def _trajectory_cases(experiment: str, rows: list[Row]) -> list[Row]:
    ok = [r for r in rows if r.ok and r.solution is not None and r.seed == min(x.seed for x in rows)]
    if experiment == "figures":
        ok = [r for r in ok if r.params["panel"] == "fig_schemes_vs_T"] or ok
    if not ok:
        return []
    first_target = (ok[0].backend, ok[0].device)
    ok = [r for r in ok if (r.backend, r.device) == first_target]
    pick = max if experiment == "uav-table" else min
    x = pick(r.params["x"] for r in ok)
    chosen: dict[tuple[str, str, str], Row] = {}
    for r in ok:
        if r.params["x"] == x:
            chosen.setdefault((r.algorithm, r.params["variant"], r.scheme), r)
    return list(chosen.values())


# ---------------------------------------------------------------------- results.json
def _write_json(path: Path, results: Any, by_exp: dict[str, tuple[list[Row], str]], report: Report) -> Path:
    payload: dict[str, Any] = {
        "generated_at": utc_now(readable=True),
        "results_file": str(results) if results else None,
        "experiments": {},
        "tables": {},
        "orphan_warm_rows_left_out": report.orphans,
    }
    for name, (rows, used) in by_exp.items():
        payload["experiments"][name] = {"mode": used, "cases": [_row_json(r) for r in rows]}
    payload["consistency"] = {c.experiment: c.to_json() for c in report.consistency}
    payload["quality"] = quality_json([r for rows, _ in by_exp.values() for r in rows])
    for name, tables in report.tables.items():
        payload["tables"][name] = [
            {"title": t.title, "headers": t.headers, "cells": t.cells, "data": t.data, "notes": t.notes}
            for t in tables
        ]
    path.write_text(json.dumps(payload, indent=1, default=_json_default))
    return path


def _row_json(r: Row) -> dict[str, Any]:
    """A stored case without its bulk (solution arrays, objective history, long entries of ``info``).

    The full record stays in the results file.
    """
    skip = {"solution", "history_mbit", "scenario", "info"}
    info = {k: v for k, v in (r.info or {}).items() if len(json.dumps(v, default=str)) <= 600}
    return {
        "id": r.id,
        **{k: v for k, v in r.columns().items() if k not in skip},
        "info": info,
        "scenario": {k: r.scenario[k] for k in ("M", "T", "dt", "S", "P_WPT", "P_max", "c_r", "alpha")},
    }


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def _distinct(items: Any) -> list[dict[str, Any]]:
    seen, out = set(), []
    for item in items:
        key = json.dumps(item, sort_keys=True)
        if key not in seen:
            seen.add(key)
            out.append(item)
    return out
