"""The tau-cap ablation of ``algorithms``: does the published GA-over-BCD gap come from BCD's tau cap?

BCD with the paper's safeguard tau in [0.1, 0.9] and with tau in [0, 1], the GA with tau <= 1 and
tau <= 0.9 (:data:`skycache.bench.harness.experiments.ABLATION`): the GA-over-BCD gap under each pairing,
the share of slots at the caps (from the stored solutions) and a verdict computed from them.
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import numpy as np

from skycache.bench.harness.experiments import ABLATION
from skycache.bench.harness.published import lookup
from skycache.bench.harness.store import Row
from skycache.bench.report.cells import Agg, Cells, Label, cell, describe, fmt_thr, throughput
from skycache.bench.report.table import Table, fmt_pct, fmt_share, gap_pct, paper_columns

VARIANTS = (
    ("bcd", "default"),
    ("bcd", ABLATION["bcd"][0]),
    ("ga", "default"),
    ("ga", ABLATION["ga"][0]),
)
"""The ablation's four columns: BCD tau in [0.1, 0.9] and in [0, 1], the GA tau <= 1 and <= 0.9."""
OURS_KEYS = ("bcd_default", "bcd_tau_0_1", "ga_default", "ga_tau_max_0.9")
"""The same four in ``results.json``."""


def ablation_table(rows: list[Row], quick: bool = False) -> Table:
    """The ablation table of one mode's cases, with one verdict per settings row group."""
    cells = Cells(rows, lambda r: (r.algorithm, r.params["variant"]))
    records, data = [], []
    verdict_groups: dict[Label, list[dict[str, Any]]] = defaultdict(list)
    for T in cells.xs():
        paper = gap_pct(
            lookup("table_algorithms", "T", T, "ga_throughput"),
            lookup("table_algorithms", "T", T, "bcd_throughput"),
        )
        for combo in cells.combinations(T, VARIANTS):
            b09, b01, g1, g09 = (cells.get(v, T, combo) for v in VARIANTS)
            gaps = {
                **paper_columns(quick, {"paper": paper}),
                "ours_default": gap_pct(throughput(g1), throughput(b09)),
                "ours_capped": gap_pct(throughput(g09), throughput(b09)),
                "ours_uncapped": gap_pct(throughput(g1), throughput(b01)),
            }
            at_cap = _tau_share(b09, lambda tau: (tau >= 0.9 - 1e-9) | (tau <= 0.1 + 1e-9))
            ga_high = _tau_share(g1, lambda tau: tau > 0.9 + 1e-9)
            records.append(
                {
                    "T [s]": f"{T:g}",
                    **cells.settings_column(combo),
                    "BCD tau in [0.1, 0.9] [Mbit]": cell(b09, fmt_thr),
                    "BCD tau in [0, 1] [Mbit]": cell(b01, fmt_thr),
                    "GA tau <= 1 [Mbit]": cell(g1, fmt_thr),
                    "GA tau <= 0.9 [Mbit]": cell(g09, fmt_thr),
                    **paper_columns(quick, {"gap paper": fmt_pct(paper)}),
                    "gap ours (paper's caps)": fmt_pct(gaps["ours_default"]),
                    "gap ours, both capped at 0.9": fmt_pct(gaps["ours_capped"]),
                    "gap ours, both uncapped": fmt_pct(gaps["ours_uncapped"]),
                    "BCD slots at tau cap": fmt_share(at_cap),
                    "GA slots with tau > 0.9": fmt_share(ga_high),
                }
            )
            entry = {
                "T": T,
                **cells.settings_data(combo),
                "gaps_pct": gaps,
                "cap_effect_pct": {
                    "bcd_lifted": gap_pct(throughput(b01), throughput(b09)),
                    "ga_capped": gap_pct(throughput(g09), throughput(g1)),
                },
                "bcd_share_at_safeguard_bound": at_cap,
                "ga_share_tau_above_0.9": ga_high,
                "ours": {
                    k: (a.to_json() if a else None)
                    for k, a in zip(OURS_KEYS, (b09, b01, g1, g09), strict=True)
                },
            }
            data.append(entry)
            verdict_groups[combo].append(entry)
    verdicts = [
        (f"{describe(combo)}: " if combo else "") + ablation_verdict(entries)
        for combo, entries in verdict_groups.items()
    ]
    return Table.from_records(
        "Ablation: the tau cap and the GA-over-BCD gap", records, data, verdicts + cells.note(), quick
    )


def _tau_share(agg: Agg | None, test: Callable[[np.ndarray], np.ndarray]) -> float | None:
    """Share of slots (over every UAV and seed) whose stored tau passes ``test``."""
    if agg is None:
        return None
    taus = [r.solution.tau.ravel() for r in agg.rows if r.ok and r.solution is not None]
    if not taus:
        return None
    return float(np.mean(test(np.concatenate(taus))))


def ablation_verdict(data: list[dict[str, Any]]) -> str:
    """One paragraph, computed from the ablation numbers, answering whether the gap comes from the cap.

    With a positive gap of ours: the share of it that capping the GA's tau at 0.9 removes. Without
    one: how much the cap is worth to each solver, compared with the paper's gap (size and trend in T).
    Entries without a paper gap (quick mode) leave the paper out.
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
        "Verdict (means over T): "
        + ("" if paper is None else f"paper gap {fmt_pct(paper)}; ")
        + f"our gap with the paper's caps {fmt_pct(ours)}; "
        f"with the GA also capped at tau <= 0.9 {fmt_pct(capped)}; with both uncapped {fmt_pct(uncapped)}. "
    )
    if ours > 0:
        share = (ours - capped) / ours
        level = "mostly" if share >= 0.75 else "partly" if share >= 0.25 else "not"
        return text + (
            f"Capping the GA's tau removes {100 * share:.0f} % of our gap, so the gap is {level} "
            "explained by the tau cap."
        )
    text += "Our GA does not beat our BCD under the paper's caps"
    lifted, ga_cap = values("cap_effect_pct", "bcd_lifted"), values("cap_effect_pct", "ga_capped")
    if paper is None:
        return text + "."
    text += ", so our runs do not reproduce the paper's gap. "
    if not lifted:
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
