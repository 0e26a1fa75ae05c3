"""The warnings a solve raises (cvxpy's "Solution may be inaccurate", IPOPT's, a library's), captured
and summarised with the result instead of printed raw, with a source line, on stderr.

A summary is a list of ``{"category", "message", "count"}``, one entry per distinct category and
message, in the order first seen (:attr:`skycache.result.SolveResult.warnings`, ``summary.json``
``warnings``). Deprecation warnings are left to Python's own filters (hidden by default).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

MESSAGE_CHARS = 160
"""A message is cut to this many characters in the one-line description."""


@contextmanager
def captured_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Within: every warning (each occurrence, not once per source line) is appended to the yielded
    list and not shown; deprecation warnings follow the filters in force outside."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=PendingDeprecationWarning)
        yield caught


def summarise(caught: Iterable[warnings.WarningMessage]) -> list[dict]:
    """``[{"category", "message", "count"}]`` of the distinct warnings in ``caught``."""
    return merge([[{"category": w.category.__name__, "message": str(w.message), "count": 1}] for w in caught])


def merge(summaries: Iterable[Iterable[dict]]) -> list[dict]:
    """Several summaries as one: the counts of the same category and message added."""
    out: dict[tuple[str, str], dict] = {}
    for summary in summaries:
        for w in summary:
            key = (w["category"], w["message"])
            if key in out:
                out[key]["count"] += int(w["count"])
            else:
                out[key] = {"category": w["category"], "message": w["message"], "count": int(w["count"])}
    return list(out.values())


def describe(summary: list[dict]) -> str:
    """One line: ``2 solver warnings: 2 x UserWarning "Solution may be inaccurate. ..."``; "" for none."""
    if not summary:
        return ""
    total = sum(w["count"] for w in summary)
    parts = [f'{w["count"]} x {w["category"]} "{_cut(w["message"])}"' for w in summary]
    return f"{total} solver warning{'s' if total != 1 else ''}: {'; '.join(parts)}"


def _cut(message: str) -> str:
    line = " ".join(message.split())
    return line if len(line) <= MESSAGE_CHARS else line[: MESSAGE_CHARS - 3] + "..."
