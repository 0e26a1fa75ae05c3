"""The report's tables, built from stored cases next to the published numbers.

Every "ours" number is an aggregate of rows of the results file (mean over seeds of the
successful cases); every "paper" number comes from ``published.toml``. A :class:`Table` keeps
both the formatted Markdown cells and the raw numbers (for ``results.json``).
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skycache.bench.experiments import ABLATION, FIGURES, SCHEME_LABELS
from skycache.bench.published import lookup, published
from skycache.bench.store import Row

NOT_RUN = "not run"
MISSING = "—"


@dataclass
class Agg:
    """Cases of one table cell: counts, and means over the successful ones (None when none)."""

    n: int
    ok: int
    throughput_mbit: float | None
    throughput_std: float | None
    time_s: float | None
    iterations: float | None
    feasible: bool | None
    timings: dict[str, float]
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
            "seeds": sorted({r["seed"] for r in self.rows}),
        }


@dataclass
class Table:
    """A Markdown table with its raw data."""

    title: str
    headers: list[str]
    cells: list[list[str]]
    data: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if any(INFEASIBLE_MARK in c for row in self.cells for c in row) and INFEASIBLE_NOTE not in self.notes:
            self.notes.append(INFEASIBLE_NOTE)

    def markdown(self) -> str:
        lines = [
            f"**{self.title}**",
            "",
            "| " + " | ".join(self.headers) + " |",
            "|" + "|".join("---" for _ in self.headers) + "|",
        ]
        lines += ["| " + " | ".join(row) + " |" for row in self.cells]
        lines += [""] + [f"{n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"


def aggregate(rows: Iterable[Row]) -> Agg:
    """Mean throughput, time and iterations over the successful cases of ``rows``."""
    rows = list(rows)
    good = [r for r in rows if r.ok]

    def mean(values: list[float]) -> float | None:
        values = [v for v in values if v is not None and math.isfinite(v)]
        return statistics.fmean(values) if values else None

    thr = [r["throughput_mbit"] for r in good]
    keys = sorted({k for r in good for k in (r["timings"] or {})})
    return Agg(
        n=len(rows),
        ok=len(good),
        throughput_mbit=mean(thr),
        throughput_std=statistics.stdev(thr) if len(thr) > 1 else None,
        time_s=mean([r["time_total_s"] for r in good]),
        iterations=mean([r["iterations"] for r in good]),
        feasible=all(bool(r["feasible"]) for r in good) if good else None,
        timings={k: mean([(r["timings"] or {}).get(k) for r in good]) for k in keys},
        rows=rows,
    )


def group(rows: Iterable[Row], key: Callable[[Row], Any]) -> dict[Any, Agg]:
    """Rows aggregated by ``key(row)``, in first-seen order."""
    buckets: dict[Any, list[Row]] = defaultdict(list)
    for r in rows:
        buckets[key(r)].append(r)
    return {k: aggregate(v) for k, v in buckets.items()}


def target(row: Row) -> str:
    """``backend/device`` of a row."""
    return f"{row['backend']}/{row['device']}"


# ---------------------------------------------------------------------- formatting
def fmt(x: float | None, digits: int = 2) -> str:
    return MISSING if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def fmt_s(x: float | None) -> str:
    """A time [s] with three significant digits."""
    if x is None or not math.isfinite(x):
        return MISSING
    return f"{x:.3g}" if x < 1000 else f"{x:.0f}"


def ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b not in (None, 0.0) else None


def fmt_x(r: float | None) -> str:
    return MISSING if r is None else (f"{r:.3g}×" if r < 1000 else f"{r:.0f}×")


def gap_pct(ga: float | None, bcd: float | None) -> float | None:
    """GA-over-BCD gap ``(GA - BCD) / BCD`` in %."""
    r = ratio(ga, bcd)
    return None if r is None else 100.0 * (r - 1.0)


def fmt_share(share: float | None) -> str:
    """A share in [0, 1] as a whole percentage."""
    return MISSING if share is None else f"{100 * share:.0f} %"


def fmt_pct(p: float | None) -> str:
    return MISSING if p is None else f"{p:+.1f} %"


INFEASIBLE_MARK = "†"
INFEASIBLE_NOTE = (
    f"{INFEASIBLE_MARK}: the numpy float64 reference finds the returned solution infeasible (the report's "
    "'Infeasible results' section names the constraint)."
)


def fmt_thr(agg: Agg) -> str:
    """Mean throughput [Mbit], marked when a solution fails a constraint under the float64 reference."""
    return fmt(agg.throughput_mbit) + (INFEASIBLE_MARK if agg.feasible is False else "")


def cell(agg: Agg | None, value: Callable[[Agg], str]) -> str:
    """A cell of ours: the value, "failed" when every case failed, "not run" when there is none."""
    if agg is None:
        return NOT_RUN
    if agg.ok == 0:
        return f"failed ({agg.n})"
    text = value(agg)
    return text + (f" ({agg.failed} failed)" if agg.failed else "")


def pair(paper: str, ours: str) -> str:
    return f"{paper} / {ours}"


# ---------------------------------------------------------------------- gpu-table
def gpu_table(rows: list[Row]) -> list[Table]:
    """The paper's "with/without GPU" table, one per algorithm: times per backend/device."""
    targets = list(dict.fromkeys(target(r) for r in rows))
    cells = group(rows, lambda r: (r["algorithm"], r["params"]["x"], target(r)))
    tables = []
    for algo, name in (("bcd", "BCD"), ("ga", "GA")):
        xs = sorted({r["params"]["x"] for r in rows if r["algorithm"] == algo})
        if not xs:
            continue
        headers = ["T [s]", "paper w/o GPU [s]", "paper with GPU [s]", "paper speed-up"]
        headers += [f"ours {t} [s]" for t in targets]
        headers += [
            "ours fastest",
            "paper w/o GPU / ours fastest",
            "paper with GPU / ours fastest",
            f"ours {targets[0]} / ours fastest",
            "ours throughput [Mbit]",
            "ours generations (fastest: ms/generation)" if algo == "ga" else "ours iterations",
        ]
        body, data = [], []
        for T in xs:
            cpu = lookup("table_gpu", "T", T, f"{algo}_cpu_s")
            gpu = lookup("table_gpu", "T", T, f"{algo}_gpu_s")
            aggs = {t: cells.get((algo, T, t)) for t in targets}
            times = {t: a.time_s for t, a in aggs.items() if a is not None and a.time_s is not None}
            fastest = min(times, key=times.get) if times else None
            best = times.get(fastest) if fastest else None
            first = aggs[targets[0]]
            body.append(
                [f"{T:g}", fmt_s(cpu), fmt_s(gpu), fmt_x(ratio(cpu, gpu))]
                + [cell(aggs[t], lambda a: fmt_s(a.time_s)) for t in targets]
                + [
                    fastest or MISSING,
                    fmt_x(ratio(cpu, best)),
                    fmt_x(ratio(gpu, best)),
                    fmt_x(ratio(times.get(targets[0]), best)),
                    cell(first, fmt_thr),
                    cell(first, lambda a: fmt(a.iterations, 0))
                    + (f" ({fmt(_ms_per_generation(aggs[fastest]), 3)})" if algo == "ga" and fastest else ""),
                ]
            )
            data.append(
                {
                    "T": T,
                    "paper_cpu_s": cpu,
                    "paper_gpu_s": gpu,
                    "fastest": fastest,
                    "ours": {t: (a.to_json() if a else None) for t, a in aggs.items()},
                }
            )
        notes = [
            (
                f"Times are total solver wall time (mean over seeds). The paper ran {name} on an AMD Ryzen 7 "
                "4800H (w/o GPU) and an RTX 4090 (with GPU); ours ran on the devices named in the columns."
            )
        ]
        tables.append(Table(f"{name}: running time with/without GPU (M = 2)", headers, body, data, notes))
    return tables


def _ms_per_generation(agg: Agg) -> float | None:
    """GA loop time per generation [ms] (the loop excludes setup/JIT and initialisation)."""
    loop = agg.timings.get("loop")
    return None if loop is None or not agg.iterations else 1e3 * loop / agg.iterations


# ---------------------------------------------------------------------- uav-table
def uav_table(rows: list[Row]) -> list[Table]:
    """The paper's time-vs-number-of-UAVs table (T = 20), growth relative to M = 2."""
    targets = list(dict.fromkeys(target(r) for r in rows))
    cells = group(rows, lambda r: (r["algorithm"], int(r["params"]["x"]), target(r)))
    tables = []
    for algo, name in (("bcd", "BCD"), ("ga", "GA")):
        Ms = sorted({int(r["params"]["x"]) for r in rows if r["algorithm"] == algo})
        if not Ms:
            continue
        headers = ["M", "paper with GPU [s]", "paper growth vs M=2"]
        headers += [f"ours {t} [s] (growth vs M={Ms[0]})" for t in targets]
        headers += [f"ours throughput [Mbit] ({targets[0]})"]
        paper_base = lookup("table_uavs", "uavs", 2, f"{algo}_gpu_s")
        body, data = [], []
        for M in Ms:
            paper = lookup("table_uavs", "uavs", M, f"{algo}_gpu_s")
            aggs = {t: cells.get((algo, M, t)) for t in targets}
            row = [str(M), fmt_s(paper), fmt_x(ratio(paper, paper_base))]
            for t in targets:
                base = cells.get((algo, Ms[0], t))
                row.append(
                    cell(
                        aggs[t],
                        lambda a, b=base: (
                            f"{fmt_s(a.time_s)} ({fmt_x(ratio(a.time_s, b.time_s if b else None))})"
                        ),
                    )
                )
            row.append(cell(aggs[targets[0]], fmt_thr))
            body.append(row)
            data.append(
                {
                    "M": M,
                    "paper_gpu_s": paper,
                    "ours": {t: (a.to_json() if a else None) for t, a in aggs.items()},
                }
            )
        notes = [
            (
                "UAVs beyond the paper's two are placed by skycache.scenario.extended_endpoints: pair k "
                "flies x = 0 -> 20 m at y = 10 - 2k m, first of the pair at z = 10 m, second at z = 5 m."
            )
        ]
        Ts = sorted({r["scenario"]["T"] for r in rows if r["algorithm"] == algo})
        tables.append(
            Table(
                f"{name}: running time vs number of UAVs (T = {', '.join(f'{T:g}' for T in Ts)} s)",
                headers,
                body,
                data,
                notes,
            )
        )
    return tables


# ---------------------------------------------------------------------- algorithms
def algorithms_tables(rows: list[Row]) -> list[Table]:
    """The paper's algorithm table (paper / ours per cell), its ratios, and the tau-cap ablation."""
    default = [r for r in rows if r["params"]["variant"] == "default"]
    cells = group(default, lambda r: (r["algorithm"], r["params"]["x"]))
    Ts = sorted({r["params"]["x"] for r in rows})
    headers = [
        "T [s]",
        "DRL [Mbit]",
        "DRL training [s]",
        "DRL inference [s]",
        "BCD [Mbit]",
        "BCD time [s]",
        "BCD iterations",
        "GA [Mbit]",
        "GA time [s]",
        "GA generations",
    ]
    body, data, ratio_body = [], [], []
    for T in Ts:
        p = {k: lookup("table_algorithms", "T", T, k) for k in published()["table_algorithms"] if k != "T"}
        drl, bcd, ga = (cells.get((a, T)) for a in ("drl", "bcd", "ga"))
        body.append(
            [
                f"{T:g}",
                pair(fmt(p["drl_throughput"]), cell(drl, fmt_thr)),
                pair(fmt_s(p["drl_training_s"]), cell(drl, lambda a: fmt_s(a.timings.get("train")))),
                pair(fmt_s(p["drl_inference_s"]), cell(drl, lambda a: fmt_s(a.timings.get("inference")))),
                pair(fmt(p["bcd_throughput"]), cell(bcd, fmt_thr)),
                pair(fmt_s(p["bcd_running_s"]), cell(bcd, lambda a: fmt_s(a.time_s))),
                pair(fmt(p["bcd_iterations"], 0), cell(bcd, lambda a: fmt(a.iterations, 0))),
                pair(fmt(p["ga_throughput"]), cell(ga, fmt_thr)),
                pair(fmt_s(p["ga_running_s"]), cell(ga, lambda a: fmt_s(a.time_s))),
                pair(fmt(p["ga_generations"], 0), cell(ga, lambda a: fmt(a.iterations, 0))),
            ]
        )
        ratio_body.append(
            [f"{T:g}"]
            + [fmt_x(ratio(_thr(a), p[f"{n}_throughput"])) for n, a in (("bcd", bcd), ("ga", ga))]
            + [
                fmt_x(ratio(p["bcd_running_s"], _time(bcd))),
                fmt_x(ratio(p["ga_running_s"], _time(ga))),
                fmt_pct(gap_pct(p["ga_throughput"], p["bcd_throughput"])),
                fmt_pct(gap_pct(_thr(ga), _thr(bcd))),
            ]
        )
        data.append(
            {
                "T": T,
                "paper": p,
                "ours": {
                    a: (g.to_json() if g else None) for a, g in (("drl", drl), ("bcd", bcd), ("ga", ga))
                },
            }
        )
    main = Table(
        "Total throughput and computational time: DRL, BCD, GA (each cell: paper / ours)",
        headers,
        body,
        data,
        [
            (
                "BCD iterations are outer+inner block updates as counted by our solver; GA "
                "generations are those run (stopping rule in the case's configuration)."
            )
        ],
    )
    ratios = Table(
        "Ours relative to the paper",
        [
            "T [s]",
            "BCD throughput ours/paper",
            "GA throughput ours/paper",
            "BCD speed-up (paper time / ours)",
            "GA speed-up (paper time / ours)",
            "GA over BCD, paper",
            "GA over BCD, ours",
        ],
        ratio_body,
        [],
    )
    return [main, ratios, ablation_table(rows)]


def _thr(a: Agg | None) -> float | None:
    return a.throughput_mbit if a is not None else None


def _time(a: Agg | None) -> float | None:
    return a.time_s if a is not None else None


def ablation_table(rows: list[Row]) -> Table:
    """Does the published GA-over-BCD gap come from BCD's tau cap? (ablation of issue 6, item 5)."""
    cells = group(rows, lambda r: (r["algorithm"], r["params"]["variant"], r["params"]["x"]))
    bcd_var, ga_var = ABLATION["bcd"][0], ABLATION["ga"][0]
    Ts = sorted({r["params"]["x"] for r in rows})
    headers = [
        "T [s]",
        "BCD tau in [0.1, 0.9] [Mbit]",
        "BCD tau in [0, 1] [Mbit]",
        "GA tau <= 1 [Mbit]",
        "GA tau <= 0.9 [Mbit]",
        "gap paper",
        "gap ours (paper's caps)",
        "gap ours, both capped at 0.9",
        "gap ours, both uncapped",
        "BCD slots at tau cap",
        "GA slots with tau > 0.9",
    ]
    body, data = [], []
    for T in Ts:
        b09, b01 = cells.get(("bcd", "default", T)), cells.get(("bcd", bcd_var, T))
        g1, g09 = cells.get(("ga", "default", T)), cells.get(("ga", ga_var, T))
        paper = gap_pct(
            lookup("table_algorithms", "T", T, "ga_throughput"),
            lookup("table_algorithms", "T", T, "bcd_throughput"),
        )
        gaps = {
            "paper": paper,
            "ours_default": gap_pct(_thr(g1), _thr(b09)),
            "ours_capped": gap_pct(_thr(g09), _thr(b09)),
            "ours_uncapped": gap_pct(_thr(g1), _thr(b01)),
        }
        at_cap = _tau_share(b09, lambda tau: (tau >= 0.9 - 1e-9) | (tau <= 0.1 + 1e-9))
        ga_high = _tau_share(g1, lambda tau: tau > 0.9 + 1e-9)
        body.append(
            [f"{T:g}"]
            + [cell(a, fmt_thr) for a in (b09, b01, g1, g09)]
            + [fmt_pct(gaps[k]) for k in ("paper", "ours_default", "ours_capped", "ours_uncapped")]
            + [fmt_share(at_cap), fmt_share(ga_high)]
        )
        data.append(
            {
                "T": T,
                "gaps_pct": gaps,
                "cap_effect_pct": {
                    "bcd_lifted": gap_pct(_thr(b01), _thr(b09)),
                    "ga_capped": gap_pct(_thr(g09), _thr(g1)),
                },
                "bcd_share_at_safeguard_bound": at_cap,
                "ga_share_tau_above_0.9": ga_high,
                "ours": {
                    k: (a.to_json() if a else None)
                    for k, a in (
                        ("bcd_default", b09),
                        ("bcd_tau_0_1", b01),
                        ("ga_default", g1),
                        ("ga_tau_max_0.9", g09),
                    )
                },
            }
        )
    return Table(
        "Ablation: the tau cap and the GA-over-BCD gap", headers, body, data, [ablation_verdict(data)]
    )


def _tau_share(agg: Agg | None, test: Callable[[np.ndarray], np.ndarray]) -> float | None:
    """Share of slots (over every UAV and seed) whose stored tau passes ``test``."""
    if agg is None:
        return None
    taus = [r["solution"].tau.ravel() for r in agg.rows if r.ok and r.get("solution") is not None]
    if not taus:
        return None
    tau = np.concatenate(taus)
    return float(np.mean(test(tau)))


def ablation_verdict(data: list[dict[str, Any]]) -> str:
    """One paragraph, computed from the ablation numbers, answering whether the gap comes from the cap.

    With a positive gap of ours: the share of it that capping the GA's tau at 0.9 removes. Without
    one: how much the cap is worth to each solver, compared with the paper's gap (size and trend in T).
    """

    def values(group: str, key: str) -> list[tuple[float, float]]:
        return [(d["T"], d[group][key]) for d in data if d.get(group, {}).get(key) is not None]

    def mean(pairs: list[tuple[float, float]]) -> float | None:
        return statistics.fmean(v for _, v in pairs) if pairs else None

    paper, ours, capped, uncapped = (
        mean(values("gaps_pct", k)) for k in ("paper", "ours_default", "ours_capped", "ours_uncapped")
    )
    if ours is None or capped is None:
        return "Verdict: not enough ablation cases finished to answer (needs GA and BCD, default and capped)."
    text = (
        f"Verdict (means over T): paper gap {fmt_pct(paper)}; our gap with the paper's caps {fmt_pct(ours)}; "
        f"with the GA also capped at tau <= 0.9 {fmt_pct(capped)}; with both uncapped {fmt_pct(uncapped)}. "
    )
    if ours > 0:
        share = (ours - capped) / ours
        level = "mostly" if share >= 0.75 else "partly" if share >= 0.25 else "not"
        return text + (
            f"Capping the GA's tau removes {100 * share:.0f} % of our gap, so the gap is {level} "
            "explained by the tau cap."
        )
    lifted, ga_cap = values("cap_effect_pct", "bcd_lifted"), values("cap_effect_pct", "ga_capped")
    text += (
        "Our GA does not beat our BCD under the paper's caps, so our runs do not reproduce the paper's gap. "
    )
    if not lifted or paper is None:
        return text
    worth = mean(lifted)
    size = (
        "about as much as"
        if abs(worth - paper) <= 0.3 * abs(paper)
        else "more than"
        if worth > paper
        else "less than"
    )
    text += (
        f"The cap is worth {fmt_pct(worth)} to BCD (tau_bounds (0, 1) vs (0.1, 0.9), "
        f"{fmt_pct(min(v for _, v in lifted))} to {fmt_pct(max(v for _, v in lifted))} over T)"
        + (f" and {fmt_pct(mean(ga_cap))} to the GA (tau <= 0.9 vs <= 1)" if ga_cap else "")
        + f": {size} the paper's gap, "
        + (
            "so the cap alone is too small to produce it. "
            if size == "less than"
            else "so holding BCD at the safeguard while the GA's tau is free is enough for a gap that size. "
        )
    )
    paper_trend, worth_trend = _trend(values("gaps_pct", "paper")), _trend(lifted)
    if paper_trend and worth_trend:
        text += f"Over T the paper's gap {paper_trend} while the cap's worth to BCD {worth_trend}" + (
            ", so the cap alone does not explain its trend." if paper_trend != worth_trend else "."
        )
    return text


def _trend(pairs: list[tuple[float, float]]) -> str | None:
    """ "grows" or "shrinks": the sign of the least-squares slope of value vs T (None for < 2 points)."""
    if len(pairs) < 2:
        return None
    T, v = np.array(pairs, dtype=float).T
    slope = np.polyfit(T, v, 1)[0]
    return "grows" if slope > 0 else "shrinks"


# ---------------------------------------------------------------------- figures
CURVE_LABELS = {
    "bcd": "BCD",
    "ga": "GA",
    "drl": "DRL",
    **{k: SCHEME_LABELS[v[1]] for k, v in FIGURES["fig_schemes_vs_S"].curves.items()},
}


def figure_series(rows: list[Row], name: str) -> dict[str, dict[str, list[float | None]]]:
    """Ours and published series of one figure: ``{curve: {"x", "ours", "paper"}}``."""
    fig = FIGURES[name]
    pub = published()[name]
    mine = [r for r in rows if r["params"]["panel"] == name]
    cells = group(mine, lambda r: (r["algorithm"], r["scheme"], r["params"]["x"]))
    out = {}
    for curve, (algo, scheme) in fig.curves.items():
        xs = sorted({x for a, sch, x in cells if (a, sch) == (algo, scheme)})
        out[curve] = {
            "x_paper": [float(x) for x in pub[fig.x_key]],
            "paper": [float(v) for v in pub[curve]],
            "x": xs,
            "ours": [_thr(cells.get((algo, scheme, x))) for x in xs],
            "infeasible": [x for x in xs if cells[(algo, scheme, x)].feasible is False],
        }
    if "drl" in pub:
        out["drl"] = {
            "x_paper": [float(x) for x in pub[fig.x_key]],
            "paper": [float(v) for v in pub["drl"]],
            "x": [],
            "ours": [],
        }
    return out


def runtime_series(rows: list[Row]) -> dict[str, dict[str, list[float | None]]]:
    """Running time vs T (the paper's CPU runtime figure) from the ``fig_algorithms_vs_T`` cases."""
    pub = published()["fig_runtime_vs_T"]
    mine = [r for r in rows if r["params"]["panel"] == "fig_algorithms_vs_T"]
    cells = group(mine, lambda r: (r["algorithm"], r["params"]["x"]))
    out = {}
    for algo in ("bcd", "ga"):
        xs = sorted({x for a, x in cells if a == algo})
        out[algo] = {
            "x_paper": [float(x) for x in pub["T"]],
            "paper": [float(v) for v in pub[f"{algo}_s"]],
            "x": xs,
            "ours": [_time(cells.get((algo, x))) for x in xs],
        }
    return out


def series_table(
    title: str, x_label: str, series: dict[str, dict[str, list]], digits: int = 2, seconds: bool = False
) -> Table:
    """A figure's numbers as a table: one row per x, "paper / ours" per curve."""
    xs = sorted(
        {*[x for s in series.values() for x in s["x"]], *[x for s in series.values() for x in s["x_paper"]]}
    )
    show = fmt_s if seconds else (lambda v: fmt(v, digits))
    body, data = [], []
    for x in xs:
        row = [f"{x:g}"]
        entry: dict[str, Any] = {"x": x}
        for curve, s in series.items():
            p = _at(s["x_paper"], s["paper"], x)
            o = _at(s["x"], s["ours"], x)
            bad = not seconds and x in s.get("infeasible", ())
            row.append(pair(show(p), show(o) + (INFEASIBLE_MARK if bad else "") if s["x"] else NOT_RUN))
            entry[curve] = {"paper": p, "ours": o, "ours_feasible": None if o is None else not bad}
        body.append(row)
        data.append(entry)
    headers = [x_label] + [f"{CURVE_LABELS.get(c, c)} paper / ours" for c in series]
    return Table(title, headers, body, data)


def _at(xs: list[float], ys: list[Any], x: float) -> Any:
    for xv, yv in zip(xs, ys, strict=False):
        if abs(xv - x) < 1e-9:
            return yv
    return None
