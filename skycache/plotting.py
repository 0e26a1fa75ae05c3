"""Matplotlib figures (Agg backend, PNG files): 3-D trajectories of a solution."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from skycache.scenario import Scenario
from skycache.solution import Solution


def plot_trajectories(scenario: Scenario, solution: Solution, path: str | Path, title: str = "") -> Path:
    """3-D waypoints of every UAV with Ws (BS), Wd (sink), starts and ends marked; writes a PNG."""
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    for m in range(solution.M):
        q = solution.q[m]
        ax.plot(q[:, 0], q[:, 1], q[:, 2], marker=".", ms=3, lw=1.2, label=f"UAV {m + 1}")
    starts, ends = scenario.qI_array, scenario.qF_array
    ax.scatter(*starts.T, marker="o", s=40, c="green", label="start qI")
    ax.scatter(*ends.T, marker="s", s=40, c="red", label="end qF")
    for label, point, marker in (("BS Ws", scenario.Ws, "^"), ("sink Wd", scenario.Wd, "v")):
        ax.scatter(*np.asarray(point)[:, None], marker=marker, s=80, c="black")
        ax.text(*point, f" {label}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_xlim(scenario.box_lo[0], scenario.box_hi[0])
    ax.set_ylim(scenario.box_lo[1], scenario.box_hi[1])
    ax.set_zlim(0.0, scenario.box_hi[2])
    ax.set_title(title or f"trajectories, M = {solution.M}, T = {scenario.T:g} s")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
