"""Matplotlib figures (Agg backend, PNG files): 3-D trajectories of a solution."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from skycache.scenario import Scenario
from skycache.solution import Solution


def plot_trajectories(
    scenario: Scenario, solution: Solution, path: str | Path, title: str = "", throughput: float | None = None
) -> Path:
    """:func:`trajectory_figure` written as a PNG to ``path``."""
    fig = trajectory_figure(scenario, solution, title, throughput)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def trajectory_figure(
    scenario: Scenario, solution: Solution, title: str = "", throughput: float | None = None
) -> Figure:
    """3-D waypoints of every UAV with Ws (BS), Wd (sink), starts and ends marked, in the flight box.

    The axes span the scenario's box (``box_lo`` to ``box_hi``; z from the minimum altitude, not 0; a
    ground station below it is marked on the box's floor with its height in the label);
    the title is ``title`` (default: M and T) followed by ``throughput``, the total (29a) [bit], where given.
    """
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    for m in range(solution.M):
        q = solution.q[m]
        ax.plot(q[:, 0], q[:, 1], q[:, 2], marker=".", ms=3, lw=1.2, label=f"UAV {m + 1}")
    starts, ends = scenario.qI_array, scenario.qF_array
    ax.scatter(*starts.T, marker="o", s=40, c="green", label="start qI")
    ax.scatter(*ends.T, marker="s", s=40, c="red", label="end qF")
    floor = scenario.box_lo[2]
    for label, point, marker in (("BS Ws", scenario.Ws, "^"), ("sink Wd", scenario.Wd, "v")):
        x, y, z = point
        if z < floor:  # a ground station below the box: marked on the box's floor, its height named
            label, z = f"{label} (z = {point[2]:g} m)", floor
        ax.scatter([x], [y], [z], marker=marker, s=80, c="black")
        ax.text(x, y, z, f" {label}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_xlim(scenario.box_lo[0], scenario.box_hi[0])
    ax.set_ylim(scenario.box_lo[1], scenario.box_hi[1])
    ax.set_zlim(scenario.box_lo[2], scenario.box_hi[2])
    title = title or f"trajectories, M = {solution.M}, T = {scenario.T:g} s"
    ax.set_title(title if throughput is None else f"{title}: {throughput / 1e6:.2f} Mbit")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig
