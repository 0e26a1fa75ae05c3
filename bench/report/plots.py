"""PNG plots of the report (matplotlib, Agg backend): each figure ours (solid) vs paper (dashed), and the
panels of user sweeps (ours only, with error bars over seeds)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from skycache.bench.report.figure_series import CURVE_LABELS, Series, series_title

COLORS = {
    "bcd": "tab:blue",
    "ga": "tab:red",
    "drl": "tab:green",
    "nlp": "tab:brown",
    "best": "tab:gray",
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
    """One line per series: ours solid with dots, the paper's dashed with crosses, one colour per curve
    (ours labelled "(ours)" where a paper line is drawn).

    Series of one curve kept apart by their settings share its colour (with other markers) and
    its paper line, drawn once; the title is marked when a series holds quick-mode cases. A
    series with a ``std`` list (one entry per x, None: no spread) gets error bars of one standard
    deviation.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    drawn: dict[str, int] = {}
    mine = " (ours)" if any(s["x_paper"] for s in series.values()) else ""
    for s in series.values():
        curve = s["curve"]
        color = COLORS.get(curve)
        seen = drawn.get(curve, 0)
        ours = [(x, y) for x, y in zip(s["x"], s["ours"], strict=True) if y is not None]
        if ours:
            marker = "-" + MARKERS[seen % len(MARKERS)]
            xs, ys = zip(*ours, strict=True)
            label = s["label"] + mine
            std = s.get("std") or [None] * len(s["ours"])
            spread = [e or 0.0 for e, y in zip(std, s["ours"], strict=True) if y is not None]
            if any(spread):
                ax.errorbar(xs, ys, yerr=spread, fmt=marker, color=color, ms=4, capsize=3, label=label)
            else:
                ax.plot(xs, ys, marker, color=color, ms=4, label=label)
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
