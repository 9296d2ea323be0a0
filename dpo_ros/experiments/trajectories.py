"""trajectories.png: top-down robot paths, one column per shown policy and one row per episode.

Every panel draws the recorded positions as they are (the path line's data is
``EpisodeTrace.positions``), the goals of the episode as discs of the goal
radius, numbered in the order they appeared (filled: reached; dashed: the one
the episode ended on), and the placement square of the goals.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .replay import EpisodeTrace, ShownPolicy

PANEL_INCHES = 3.4
MARGIN = 0.25  # m around the placement square and the paths


def draw_trajectories(fig, policies: Sequence[ShownPolicy], traces: Sequence[Sequence[EpisodeTrace]],
                      goal_radius: float, extent: float) -> np.ndarray:
    """Fill ``fig`` with the episodes × policies panels; returns the axes (episodes, policies)."""
    from matplotlib.patches import Circle, Rectangle

    episodes = len(traces[0])
    axes = fig.subplots(episodes, len(policies), squeeze=False, sharex=True, sharey=True)
    reach = max(extent + goal_radius, max(np.abs(t.positions).max() for column in traces for t in column))
    limit = reach + MARGIN
    for col, (policy, column) in enumerate(zip(policies, traces)):
        for row, trace in enumerate(column):
            ax = axes[row, col]
            ax.add_patch(Rectangle((-extent, -extent), 2 * extent, 2 * extent, fill=False, ls=":", ec="0.6", lw=0.8))
            goals = trace.goal_sequence()
            for number, goal in enumerate(goals, start=1):
                reached = number < len(goals)
                ax.add_patch(Circle(goal, goal_radius, fc=(0.2, 0.7, 0.2, 0.35) if reached else "none",
                                    ec="tab:green", ls="-" if reached else "--", lw=1.0))
                ax.annotate(str(number), goal, ha="center", va="center", fontsize=7, color="darkgreen")
            ax.plot(trace.positions[:, 0], trace.positions[:, 1], color="tab:red", lw=1.1, gid="path")
            ax.plot(*trace.positions[0], "o", color="k", ms=4)
            ax.plot(*trace.positions[-1], "x", color="k", ms=5)
            header = f"{policy.label}: mean return {np.mean([t.ret for t in column]):.2f}\n" if row == 0 else ""
            ax.set_title(f"{header}return {trace.ret:.2f}, goals reached: {len(goals) - 1}", fontsize=8)
            ax.set_xlim(-limit, limit)
            ax.set_ylim(-limit, limit)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            if col == 0:
                ax.set_ylabel(f"episode {row}\ny (m)", fontsize=8)
            if row == episodes - 1:
                ax.set_xlabel("x (m)", fontsize=8)
    return axes


def plot_trajectories(policies: Sequence[ShownPolicy], traces: Sequence[Sequence[EpisodeTrace]], goal_radius: float,
                      extent: float, out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = len(traces[0])
    fig = plt.figure(figsize=(PANEL_INCHES * len(policies), PANEL_INCHES * episodes + 0.6), layout="constrained")
    draw_trajectories(fig, policies, traces, goal_radius, extent)
    fig.suptitle(f"{title}\n(o start, x end; green discs: goals in order, dashed: not reached)", fontsize=9)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return Path(out)
