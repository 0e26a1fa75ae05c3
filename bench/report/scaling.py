"""The report's part of the ``scaling`` experiment (``bench/sweeps/scaling.toml``, issue 24).

Per stored successful case: the solver, M, T, N (slots per UAV), solver time (``time_total_s``),
CPU seconds and peak resident memory of the solving process and of its worker processes
(``info["resources"]``, :mod:`skycache.bench.harness.peak_memory`; cases stored before it existed show
"—"), the throughput, the relaxation bound (``info["certificate"]``) and the shortfall below it.
Then, per solver, the exponent ``b`` of ``time = a N^b`` fitted by least squares on ``log time``
against ``log N`` over the ``scaling_T`` panel (M = 2; N is the only thing that changes), and a
log-log PNG of solver time against N with the fitted line per solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from skycache.bench.harness.store import Row
from skycache.bench.report.cells import case_bound
from skycache.bench.report.plots import COLORS
from skycache.bench.report.table import MISSING, Table, fmt, fmt_s

EXPERIMENT = "scaling"
T_PANEL = "scaling_T"
"""The panel whose cases differ only in N (M = 2): the one the exponent is fitted on."""
SOLVER_ORDER = ("nlp", "bcd", "ga", "best")
"""The order of the solvers in the scaling table and plot (any other after them)."""


@dataclass
class ScalingSection:
    """The scaling part of the report: Markdown, tables and the PNG written."""

    markdown: str
    tables: list[Table] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def case_numbers(row: Row) -> dict[str, Any]:
    """The numbers of one stored case (None where the case does not hold them)."""
    sc = row.scenario or {}
    T, dt = float(sc["T"]), float(sc["dt"])
    resources = (row.info or {}).get("resources") or {}
    bound = case_bound(row)
    F = row.throughput_mbit
    return {
        "panel": row.params["panel"],
        "algorithm": row.algorithm,
        "variant": row.variant,
        "M": int(sc["M"]),
        "T": T,
        "N": round(T / dt),
        "time_s": row.time_total_s,
        "cpu_s": resources.get("cpu_s"),
        "peak_rss_mib": resources.get("peak_rss_mib"),
        "children_peak_rss_mib": resources.get("children_peak_rss_mib"),
        "throughput_mbit": F,
        "bound_mbit": bound,
        "shortfall_pct": None if bound is None or F is None else 100.0 * (1.0 - F / bound),
        "feasible": bool(row.feasible),
    }


def fit_exponent(N: list[float], seconds: list[float]) -> tuple[float, float] | None:
    """``(a, b)`` of ``seconds = a N^b`` by least squares in log-log; None below two distinct N."""
    pts = [(n, s) for n, s in zip(N, seconds, strict=True) if s is not None and s > 0 and n > 0]
    if len({n for n, _ in pts}) < 2:
        return None
    x, y = np.log([n for n, _ in pts]), np.log([s for _, s in pts])
    b, log_a = np.polyfit(x, y, 1)
    return float(math.exp(log_a)), float(b)


def scaling_section(rows: list[Row], out: Path, quick: bool = False) -> ScalingSection:
    """The scaling tables (every case; the fitted exponents) and the log-log PNG in ``out``."""
    cases = [case_numbers(r) for r in rows if r.ok and r.variant == "default"]
    cases.sort(
        key=lambda c: (
            c["panel"],
            SOLVER_ORDER.index(c["algorithm"]) if c["algorithm"] in SOLVER_ORDER else 9,
            c["M"],
            c["N"],
        )
    )
    section = ScalingSection("")
    records = [
        {
            "panel": c["panel"],
            "solver": c["algorithm"],
            "M": str(c["M"]),
            "T [s]": f"{c['T']:g}",
            "N": str(c["N"]),
            "time [s]": fmt_s(c["time_s"]),
            "CPU [s]": fmt_s(c["cpu_s"]),
            "peak RSS [MiB]": fmt(c["peak_rss_mib"], 0),
            "workers' peak [MiB]": fmt(c["children_peak_rss_mib"], 0),
            "throughput [Mbit]": fmt(c["throughput_mbit"]) + ("" if c["feasible"] else " †"),
            "bound [Mbit]": fmt(c["bound_mbit"]),
            "shortfall": MISSING if c["shortfall_pct"] is None else f"{c['shortfall_pct']:.2f} %",
        }
        for c in cases
    ]
    notes = [
        (
            "Time: the solver's wall time (`time_total_s`); CPU: user + system seconds of the solving process "
            "and its worker processes during the solve (the figure to compare on a loaded machine); peak RSS: "
            "the solving process's peak resident memory during the case, workers' peak: its worker processes' "
            "(where it rose during the case; bench/harness/peak_memory.py). Shortfall: 1 - throughput / bound."
        )
    ]
    section.tables.append(Table.from_records("Scaling: every case", records, cases, notes, quick))
    fits = {}
    for solver in SOLVER_ORDER:
        mine = [c for c in cases if c["panel"] == T_PANEL and c["algorithm"] == solver]
        fits[solver] = {
            "time": fit_exponent([c["N"] for c in mine], [c["time_s"] for c in mine]),
            "cpu": fit_exponent([c["N"] for c in mine], [c["cpu_s"] for c in mine]),
            "N": [c["N"] for c in mine],
        }
    fit_records = [
        {
            "solver": s,
            "N": ", ".join(str(n) for n in f["N"]) or MISSING,
            "exponent of time": MISSING if f["time"] is None else f"{f['time'][1]:.2f}",
            "exponent of CPU": MISSING if f["cpu"] is None else f"{f['cpu'][1]:.2f}",
        }
        for s, f in fits.items()
        if f["N"]
    ]
    fit_data = [
        {
            "solver": s,
            "N": f["N"],
            "time_fit": None if f["time"] is None else {"a": f["time"][0], "b": f["time"][1]},
            "cpu_fit": None if f["cpu"] is None else {"a": f["cpu"][0], "b": f["cpu"][1]},
        }
        for s, f in fits.items()
        if f["N"]
    ]
    fit_notes = [f"`time = a N^b` fitted by least squares in log-log over the `{T_PANEL}` panel (M = 2)."]
    if fit_records:
        section.tables.append(
            Table.from_records(
                "Scaling: fitted exponent of time against N", fit_records, fit_data, fit_notes, quick
            )
        )
    md = [t.markdown() for t in section.tables]
    plotted = [c for c in cases if c["panel"] == T_PANEL and c["time_s"]]
    if plotted:
        png = plot_loglog(plotted, fits, out / f"sweep-{EXPERIMENT}-time-vs-N.png", quick)
        section.files.append(png)
        md.append(f"![solver time against N]({png.name})\n")
    section.markdown = "\n".join(md) + "\n"
    return section


def plot_loglog(
    cases: list[dict[str, Any]], fits: dict[str, dict[str, Any]], path: Path, quick: bool
) -> Path:
    """Solver time against N, log-log, dots per case and the fitted line per solver."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for solver in dict.fromkeys(c["algorithm"] for c in cases):
        mine = [c for c in cases if c["algorithm"] == solver]
        color = COLORS.get(solver)
        fit = fits.get(solver, {}).get("time")
        label = solver if fit is None else f"{solver} (b = {fit[1]:.2f})"
        ax.plot([c["N"] for c in mine], [c["time_s"] for c in mine], "o", color=color, ms=5, label=label)
        if fit is not None:
            n = np.geomspace(min(c["N"] for c in mine), max(c["N"] for c in mine), 20)
            ax.plot(n, fit[0] * n ** fit[1], "-", color=color, alpha=0.7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = sorted({c["N"] for c in cases})
    ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(ticks))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter([str(n) for n in ticks]))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("N (slots per UAV)")
    ax.set_ylabel("solver time [s]")
    ax.set_title("solver time against N, M = 2" + (" (quick mode)" if quick else ""), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
