"""PNG plots of the report (matplotlib, Agg backend): each figure ours (solid) vs paper (dashed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from skycache.bench.figure_series import CURVE_LABELS, Series, series_title

COLORS = {
    "bcd": "tab:blue",
    "ga": "tab:red",
    "drl": "tab:green",
    "com": "tab:blue",
    "op3d": "tab:orange",
    "uav2d": "tab:purple",
}
MARKERS = ("o", "s", "^", "v", "D")
"""Markers of ours: the first series of a curve gets dots, series of other settings the next ones."""


def plot_series(
    series: dict[str, Series],
    path: Path,
    title: str,
    x_label: str,
    y_label: str,
    log_y: bool = False,
) -> Path:
    """One line per series: ours solid with dots, the paper's dashed with crosses, one colour per curve.

    Series of one curve kept apart by their settings share its colour (with other markers) and
    its paper line, drawn once; the title is marked when a series holds quick-mode cases.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    drawn: dict[str, int] = {}
    for s in series.values():
        curve = s["curve"]
        color = COLORS.get(curve)
        seen = drawn.get(curve, 0)
        ours = [(x, y) for x, y in zip(s["x"], s["ours"], strict=True) if y is not None]
        if ours:
            marker = "-" + MARKERS[seen % len(MARKERS)]
            ax.plot(*zip(*ours, strict=True), marker, color=color, ms=4, label=f"{s['label']} (ours)")
        if s["x_paper"] and not seen:
            label = f"{CURVE_LABELS.get(curve, curve)} (paper)"
            ax.plot(s["x_paper"], s["paper"], "--x", color=color, ms=5, alpha=0.8, label=label)
        drawn[curve] = seen + 1
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if log_y:
        ax.set_yscale("log")
    ax.set_title(series_title(title, series, "\n"), fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
