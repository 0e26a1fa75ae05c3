"""The paper's algorithm table (``algorithms``): DRL, BCD and GA per horizon T, paper / ours.

Throughput, time and iterations/generations per solver in "paper / ours" cells, then every
solver side by side (the paper's BCD and GA as printed, variants ``paper``, next to the improved
defaults, DRL, the NLP and the portfolio ``best``: one row per solver and T), then ours relative
to the paper, then the tau-cap ablation (:mod:`skycache.bench.report.ablation`). Quick-mode cases get
tables of ours only and no ratios to the paper. Where cases were stored with the relaxation bound
(``kernels/bound.py``), the tables show it and each solver's gap (throughput / bound): ours only,
the paper has no bound.
"""

from __future__ import annotations

from collections.abc import Callable

from skycache.bench.harness.published import lookup, published
from skycache.bench.harness.store import Row
from skycache.bench.harness.warm_start import cold_variant
from skycache.bench.report.ablation import ablation_table
from skycache.bench.report.cells import (
    Agg,
    Cells,
    bound,
    by_mode,
    case_bound,
    case_x,
    cell,
    fmt_gap,
    fmt_thr,
    throughput,
    total_time,
)
from skycache.bench.report.table import (
    MISSING,
    Table,
    fmt,
    fmt_pct,
    fmt_s,
    fmt_x,
    gap_pct,
    pair,
    paper_columns,
    ratio,
)

ALGORITHMS = ("drl", "bcd", "ga")
SIDE_BY_SIDE = (
    ("bcd", "paper", "BCD (paper)"),
    ("bcd", "default", "BCD"),
    ("ga", "paper", "GA (paper)"),
    ("ga", "default", "GA"),
    ("drl", "default", "DRL"),
    ("nlp", "default", "NLP"),
    ("best", "default", "best"),
)
"""The rows of the side-by-side table: (algorithm, variant, name), the paper's algorithms as printed
(variants ``paper``: BCD ``acceptance="paper"``, the GA ``operators="paper"``) before the improved defaults."""
PAPER_KEYS = {
    "bcd": ("bcd_throughput", ("bcd_running_s",)),
    "ga": ("ga_throughput", ("ga_running_s",)),
    "drl": ("drl_throughput", ("drl_training_s", "drl_inference_s")),
}
"""The published throughput and the time(s) whose sum is the solver's time, per algorithm."""


def algorithms_tables(rows: list[Row]) -> list[Table]:
    """The algorithm table, ours relative to the paper, and the ablation; full cases first, then quick."""
    tables = []
    for quick, part in by_mode(rows):
        tables += _algorithm_table(part, quick)
        tables.append(ablation_table(part, quick))
    return tables


def _algorithm_table(rows: list[Row], quick: bool) -> list[Table]:
    """The main table, every solver side by side and (full mode only) the ratios to the paper."""
    cells = Cells([r for r in rows if cold_variant(r) == "default"], lambda r: r.algorithm)
    show = (lambda paper, ours: ours) if quick else pair
    bounded = any(case_bound(r) is not None for r in rows)
    records, ratios, data = [], [], []
    for T in sorted({case_x(r) for r in rows}):
        p = {k: lookup("table_algorithms", "T", T, k) for k in published()["table_algorithms"] if k != "T"}
        for combo in cells.combinations(T, ALGORITHMS):
            drl, bcd, ga = (cells.get(a, T, combo) for a in ALGORITHMS)
            records.append(
                {
                    "T [s]": f"{T:g}",
                    **cells.settings_column(combo),
                    "DRL [Mbit]": show(fmt(p["drl_throughput"]), cell(drl, fmt_thr)),
                    "DRL training [s]": show(fmt_s(p["drl_training_s"]), cell(drl, _phase("train"))),
                    "DRL inference [s]": show(fmt_s(p["drl_inference_s"]), cell(drl, _phase("inference"))),
                    "BCD [Mbit]": show(fmt(p["bcd_throughput"]), cell(bcd, fmt_thr)),
                    "BCD time [s]": show(fmt_s(p["bcd_running_s"]), cell(bcd, _time)),
                    "BCD iterations": show(fmt(p["bcd_iterations"], 0), cell(bcd, _iterations)),
                    "GA [Mbit]": show(fmt(p["ga_throughput"]), cell(ga, fmt_thr)),
                    "GA time [s]": show(fmt_s(p["ga_running_s"]), cell(ga, _time)),
                    "GA generations": show(fmt(p["ga_generations"], 0), cell(ga, _iterations)),
                    **(_bound_columns((drl, bcd, ga)) if bounded else {}),
                }
            )
            ratios.append(
                {
                    "T [s]": f"{T:g}",
                    **cells.settings_column(combo),
                    "BCD throughput ours/paper": fmt_x(ratio(throughput(bcd), p["bcd_throughput"])),
                    "GA throughput ours/paper": fmt_x(ratio(throughput(ga), p["ga_throughput"])),
                    "BCD speed-up (paper time / ours)": fmt_x(ratio(p["bcd_running_s"], total_time(bcd))),
                    "GA speed-up (paper time / ours)": fmt_x(ratio(p["ga_running_s"], total_time(ga))),
                    "GA over BCD, paper": fmt_pct(gap_pct(p["ga_throughput"], p["bcd_throughput"])),
                    "GA over BCD, ours": fmt_pct(gap_pct(throughput(ga), throughput(bcd))),
                }
            )
            data.append(
                {
                    "T": T,
                    **cells.settings_data(combo),
                    **paper_columns(quick, {"paper": p}),
                    "ours": {a: (g.to_json() if g else None) for a, g in zip(ALGORITHMS, (drl, bcd, ga))},
                }
            )
    note = (
        "BCD iterations are outer+inner block updates as counted by our solver; GA "
        "generations are those run (stopping rule in the case's configuration)."
    )
    if bounded:
        note += (
            " bound: the relaxation upper bound on the optimum (kernels/bound.py); <solver> / bound: the gap, "
            "throughput / bound, a share of the optimum the solver is proven to reach at least."
        )
    title = "Total throughput and computational time: DRL, BCD, GA"
    main = Table.from_records(
        title + ("" if quick else " (each cell: paper / ours)"),
        records,
        data,
        [note, *cells.note()],
        quick,
    )
    side = _solvers_table(rows, quick)
    if quick:
        return [main, side]
    return [main, side, Table.from_records("Ours relative to the paper", ratios, [])]


def _solvers_table(rows: list[Row], quick: bool) -> Table:
    """Every solver of :data:`SIDE_BY_SIDE` per T: the published number of its algorithm, ours (mean ± std
    over seeds), the time and the gap to the bound; "—" where a solver has no case."""
    families = [(a, v) for a, v, _ in SIDE_BY_SIDE]
    cells = Cells([r for r in rows if (r.algorithm, cold_variant(r)) in families], _family)
    bounded = any(case_bound(r) is not None for r in rows)
    records, data = [], []
    for T in sorted({case_x(r) for r in rows}):
        for combo in cells.combinations(T, families):
            ours = {}
            for algorithm, variant, name in SIDE_BY_SIDE:
                agg = cells.get((algorithm, variant), T, combo)
                paper_thr, paper_time = _paper(algorithm, T)
                records.append(
                    {
                        "T [s]": f"{T:g}",
                        **cells.settings_column(combo),
                        "solver": name,
                        **paper_columns(quick, {"paper [Mbit]": fmt(paper_thr)}),
                        "ours [Mbit]": _cell(agg, _spread),
                        **paper_columns(quick, {"ours / paper": fmt_x(ratio(throughput(agg), paper_thr))}),
                        **paper_columns(quick, {"paper time [s]": fmt_s(paper_time)}),
                        "time [s]": _cell(agg, _time),
                        **({"ours / bound": _cell(agg, fmt_gap)} if bounded else {}),
                    }
                )
                ours[f"{algorithm}_{variant}"] = agg.to_json() if agg else None
            data.append({"T": T, **cells.settings_data(combo), "ours": ours})
    note = (
        'BCD (paper): Algorithm 1 as printed (acceptance = "paper": any admissible update is accepted, '
        "from the authors' initial point); GA (paper): the operators of the paper's Section IV (operators = "
        '"paper"); BCD, GA: the improved defaults (monotone acceptance over several starts; sep-CMA-ES '
        "operators). ours: mean ± standard deviation over the seeds where several are stored; —: no case stored."
    )
    if not quick:
        note += " paper: the published number of the solver's algorithm; DRL's paper time is training + inference."
    if bounded:
        note += " ours / bound: the mean gap, throughput / relaxation bound (kernels/bound.py)."
    return Table.from_records(
        "Every solver side by side: the paper's BCD and GA and the improved ones, DRL, NLP, best",
        records,
        data,
        [note, *cells.note()],
        quick,
    )


def _family(row: Row) -> tuple[str, str]:
    return row.algorithm, row.params["variant"]


def _paper(algorithm: str, T: float) -> tuple[float | None, float | None]:
    """The published throughput [Mbit] and time [s] of ``algorithm`` at ``T`` (None: not in the paper)."""
    if algorithm not in PAPER_KEYS:
        return None, None
    thr_key, time_keys = PAPER_KEYS[algorithm]
    times = [lookup("table_algorithms", "T", T, k) for k in time_keys]
    return lookup("table_algorithms", "T", T, thr_key), None if None in times else sum(times)


def _cell(agg: Agg | None, value: Callable[[Agg], str]) -> str:
    """:func:`cell`, with "—" for a solver without a case."""
    return MISSING if agg is None else cell(agg, value)


def _spread(agg: Agg) -> str:
    """Mean throughput, with ``± std (n seeds)`` where several successful cases are averaged."""
    if agg.throughput_std is None:
        return fmt_thr(agg)
    mark = fmt_thr(agg).removeprefix(fmt(agg.throughput_mbit))
    return f"{fmt(agg.throughput_mbit)} ± {fmt(agg.throughput_std)}{mark} ({agg.ok} seeds)"


def _bound_columns(aggs: tuple[Agg | None, ...]) -> dict[str, str]:
    """The row's bound [Mbit] (its cases share the scenario, so the first one stored with a bound) and
    each solver's gap, throughput / bound."""
    row_bound = next((b for b in map(bound, aggs) if b is not None), None)
    return {
        "bound [Mbit]": fmt(row_bound),
        **{f"{a.upper()} / bound": cell(agg, fmt_gap) for a, agg in zip(ALGORITHMS, aggs, strict=True)},
    }


def _time(agg: Agg) -> str:
    return fmt_s(agg.time_s)


def _iterations(agg: Agg) -> str:
    return fmt(agg.iterations, 0)


def _phase(name: str) -> Callable[[Agg], str]:
    """The mean time [s] of one phase of the solver's time split (DRL: ``train``, ``inference``)."""
    return lambda agg: fmt_s(agg.timings.get(name))
