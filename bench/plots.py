"""PNG plots of the report (matplotlib, Agg backend): each figure ours (solid) vs paper (dashed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from skycache.bench.tables import CURVE_LABELS

COLORS = {
    "bcd": "tab:blue",
    "ga": "tab:red",
    "drl": "tab:green",
    "com": "tab:blue",
    "op3d": "tab:orange",
    "uav2d": "tab:purple",
}


def plot_series(
    series: dict[str, dict[str, list]],
    path: Path,
    title: str,
    x_label: str,
    y_label: str,
    log_y: bool = False,
) -> Path:
    """One line per curve: ours solid with dots, the paper's dashed with crosses, same colour."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for curve, s in series.items():
        color = COLORS.get(curve)
        label = CURVE_LABELS.get(curve, curve)
        ours = [(x, y) for x, y in zip(s["x"], s["ours"], strict=True) if y is not None]
        if ours:
            ax.plot(*zip(*ours, strict=True), "-o", color=color, ms=4, label=f"{label} (ours)")
        ax.plot(s["x_paper"], s["paper"], "--x", color=color, ms=5, alpha=0.8, label=f"{label} (paper)")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if log_y:
        ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
