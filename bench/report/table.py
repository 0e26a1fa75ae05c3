"""The report's table type and the text of its numbers.

A :class:`Table` keeps both the formatted Markdown cells and the raw numbers (for
``results.json``). The formatters turn a number (or None: nothing to show) into cell text;
:func:`paper_columns` and :data:`QUICK_MARK` keep quick-mode cases away from the paper's numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

NOT_RUN = "not run"
MISSING = "—"
INFEASIBLE_MARK = "†"
INFEASIBLE_NOTE = (
    f"{INFEASIBLE_MARK}: the numpy float64 reference finds the returned solution infeasible (the report's "
    "'Infeasible results' section names the constraint)."
)
QUICK_MARK = "[quick mode: not comparable with the paper]"
"""Appended to the title of every table and figure built from ``--quick`` cases."""
QUICK_NOTE = (
    "Quick mode (`skycache bench --quick`): shortened horizons and sweeps and a few solver iterations, so "
    "the paper's numbers are left out: these cases do not solve the paper's problems."
)


@dataclass
class Table:
    """A Markdown table with the raw numbers behind it (``data``, for ``results.json``)."""

    title: str
    headers: list[str]
    cells: list[list[str]]
    data: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if any(INFEASIBLE_MARK in c for row in self.cells for c in row) and INFEASIBLE_NOTE not in self.notes:
            self.notes.append(INFEASIBLE_NOTE)

    @classmethod
    def from_records(
        cls,
        title: str,
        records: list[dict[str, str]],
        data: list[dict[str, Any]],
        notes: list[str] | None = None,
        quick: bool = False,
    ) -> Table:
        """A table whose rows are ``{header: cell text}`` records, all with the same headers.

        ``quick`` marks the title (:data:`QUICK_MARK`) and adds :data:`QUICK_NOTE`.
        """
        headers = list(records[0]) if records else []
        if any(list(r) != headers for r in records):
            raise ValueError(f"table {title!r}: every row needs the headers {headers}")
        notes = list(notes or []) + ([QUICK_NOTE] if quick else [])
        title += f" {QUICK_MARK}" if quick else ""
        return cls(title, headers, [list(r.values()) for r in records], data, notes)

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


def paper_columns(quick: bool, columns: dict[str, Any]) -> dict[str, Any]:
    """``columns`` (the paper's numbers, or ours against them), or nothing for quick-mode cases."""
    return {} if quick else columns


def pair(paper: str, ours: str) -> str:
    """A "paper / ours" cell."""
    return f"{paper} / {ours}"


def fmt(x: float | None, digits: int = 2) -> str:
    return MISSING if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def fmt_s(x: float | None) -> str:
    """A time [s] with three significant digits."""
    if x is None or not math.isfinite(x):
        return MISSING
    return f"{x:.3g}" if x < 1000 else f"{x:.0f}"


def fmt_x(r: float | None) -> str:
    """A ratio, e.g. a speed-up: ``3.46×``."""
    return MISSING if r is None else (f"{r:.3g}×" if r < 1000 else f"{r:.0f}×")


def fmt_share(share: float | None, digits: int = 0) -> str:
    """A share in [0, 1] as a percentage (whole by default), e.g. a gap to the bound: ``96.7 %``."""
    return MISSING if share is None else f"{100 * share:.{digits}f} %"


def fmt_pct(p: float | None) -> str:
    """A signed percentage, e.g. a gap: ``+11.4 %``."""
    return MISSING if p is None else f"{p:+.1f} %"


def ratio(a: float | None, b: float | None) -> float | None:
    """``a / b``, None when either is missing or ``b`` is 0."""
    return a / b if a is not None and b not in (None, 0.0) else None


def gap_pct(ga: float | None, bcd: float | None) -> float | None:
    """GA-over-BCD gap ``(GA - BCD) / BCD`` in %."""
    r = ratio(ga, bcd)
    return None if r is None else 100.0 * (r - 1.0)
