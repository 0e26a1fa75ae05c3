"""The paper's running-time tables: with/without GPU (``gpu-table``), vs the number of UAVs (``uav-table``).

One table per solver, one column per backend/device of ours next to the paper's times; cases
of differing settings get rows of their own, quick-mode cases a table without the paper's columns.
"""

from __future__ import annotations

from collections.abc import Callable

from skycache.bench.harness.published import lookup
from skycache.bench.harness.store import Row
from skycache.bench.report.cells import Agg, Cells, by_mode, cell, fmt_thr, target
from skycache.bench.report.table import MISSING, Table, fmt, fmt_s, fmt_x, paper_columns, ratio

TIMED_SOLVERS = {"bcd": "BCD", "ga": "GA"}
"""The solvers of the paper's running-time tables, by the name the tables give them."""
TableBuilder = Callable[[list[Row], str, bool], Table]


def gpu_table(rows: list[Row]) -> list[Table]:
    """The paper's "with/without GPU" table, one per solver: times per backend/device."""
    return _per_solver(rows, _gpu_table)


def uav_table(rows: list[Row]) -> list[Table]:
    """The paper's time-vs-number-of-UAVs table (T = 20), growth relative to the smallest M."""
    return _per_solver(rows, _uav_table)


def _per_solver(rows: list[Row], build: TableBuilder) -> list[Table]:
    """``build(rows, solver, quick)`` for each solver with cases, the full cases first."""
    return [
        build(part, algo, quick)
        for quick, part in by_mode(rows)
        for algo in TIMED_SOLVERS
        if any(r.algorithm == algo for r in part)
    ]


def _gpu_table(rows: list[Row], algo: str, quick: bool) -> Table:
    targets = list(dict.fromkeys(target(r) for r in rows))
    first = targets[0]
    cells = Cells([r for r in rows if r.algorithm == algo], target)
    records, data = [], []
    for T in cells.xs():
        cpu = lookup("table_gpu", "T", T, f"{algo}_cpu_s")
        gpu = lookup("table_gpu", "T", T, f"{algo}_gpu_s")
        for combo in cells.combinations(T, targets):
            aggs = {t: cells.get(t, T, combo) for t in targets}
            times = {t: a.time_s for t, a in aggs.items() if a is not None and a.time_s is not None}
            fastest = min(times, key=times.get) if times else None
            best = times.get(fastest) if fastest else None
            iterations = cell(aggs[first], lambda a: fmt(a.iterations, 0))
            if algo == "ga" and fastest:
                iterations += f" ({fmt(_ms_per_generation(aggs[fastest]), 3)})"
            paper = {
                "paper w/o GPU [s]": fmt_s(cpu),
                "paper with GPU [s]": fmt_s(gpu),
                "paper speed-up": fmt_x(ratio(cpu, gpu)),
            }
            speedup = {
                "paper w/o GPU / ours fastest": fmt_x(ratio(cpu, best)),
                "paper with GPU / ours fastest": fmt_x(ratio(gpu, best)),
            }
            records.append(
                {
                    "T [s]": f"{T:g}",
                    **cells.settings_column(combo),
                    **paper_columns(quick, paper),
                    **{f"ours {t} [s]": cell(aggs[t], lambda a: fmt_s(a.time_s)) for t in targets},
                    "ours fastest": fastest or MISSING,
                    **paper_columns(quick, speedup),
                    f"ours {first} / ours fastest": fmt_x(ratio(times.get(first), best)),
                    "ours throughput [Mbit]": cell(aggs[first], fmt_thr),
                    (
                        "ours generations (fastest: ms/generation)" if algo == "ga" else "ours iterations"
                    ): iterations,
                }
            )
            data.append(
                {
                    "T": T,
                    **cells.settings_data(combo),
                    **paper_columns(quick, {"paper_cpu_s": cpu, "paper_gpu_s": gpu}),
                    "fastest": fastest,
                    "ours": {t: (a.to_json() if a else None) for t, a in aggs.items()},
                }
            )
    name = TIMED_SOLVERS[algo]
    where = "ours ran on the devices named in the columns."
    paper_machines = f"The paper ran {name} on an AMD Ryzen 7 4800H (w/o GPU) and an RTX 4090 (with GPU); "
    notes = [
        "Times are total solver wall time (mean over seeds). "
        + (where.capitalize() if quick else paper_machines + where)
    ]
    return Table.from_records(
        f"{name}: running time with/without GPU (M = 2)", records, data, notes + cells.note(), quick
    )


def _ms_per_generation(agg: Agg) -> float | None:
    """GA loop time per generation [ms] (the loop excludes setup/JIT and initialisation)."""
    loop = agg.timings.get("loop")
    return None if loop is None or not agg.iterations else 1e3 * loop / agg.iterations


def _growth(base: Agg | None) -> Callable[[Agg], str]:
    """A cell's text: its time [s] and its growth relative to ``base`` (the smallest M)."""
    return lambda agg: f"{fmt_s(agg.time_s)} ({fmt_x(ratio(agg.time_s, base.time_s if base else None))})"


def _uav_table(rows: list[Row], algo: str, quick: bool) -> Table:
    targets = list(dict.fromkeys(target(r) for r in rows))
    mine = [r for r in rows if r.algorithm == algo]
    cells = Cells(mine, target)
    Ms = cells.xs()
    paper_base = lookup("table_uavs", "uavs", 2, f"{algo}_gpu_s")
    records, data = [], []
    for M in Ms:
        paper = lookup("table_uavs", "uavs", M, f"{algo}_gpu_s")
        for combo in cells.combinations(M, targets):
            aggs = {t: cells.get(t, M, combo) for t in targets}
            ours = {
                f"ours {t} [s] (growth vs M={Ms[0]:g})": cell(aggs[t], _growth(cells.get(t, Ms[0], combo)))
                for t in targets
            }
            records.append(
                {
                    "M": f"{M:g}",
                    **cells.settings_column(combo),
                    **paper_columns(
                        quick,
                        {
                            "paper with GPU [s]": fmt_s(paper),
                            "paper growth vs M=2": fmt_x(ratio(paper, paper_base)),
                        },
                    ),
                    **ours,
                    f"ours throughput [Mbit] ({targets[0]})": cell(aggs[targets[0]], fmt_thr),
                }
            )
            data.append(
                {
                    "M": int(M),
                    **cells.settings_data(combo),
                    **paper_columns(quick, {"paper_gpu_s": paper}),
                    "ours": {t: (a.to_json() if a else None) for t, a in aggs.items()},
                }
            )
    notes = [
        (
            "UAVs beyond the paper's two are placed by skycache.scenario.extended_endpoints: pair k "
            "flies x = 0 -> 20 m at y = 10 - 2k m, first of the pair at z = 10 m, second at z = 5 m."
        )
    ]
    Ts = sorted({r.scenario["T"] for r in mine})
    return Table.from_records(
        f"{TIMED_SOLVERS[algo]}: running time vs number of UAVs (T = {', '.join(f'{T:g}' for T in Ts)} s)",
        records,
        data,
        notes + cells.note(),
        quick,
    )
