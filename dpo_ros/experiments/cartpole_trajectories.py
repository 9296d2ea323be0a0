"""cartpole_trajectories.png: cart position and pole angle over time, one column per replayed episode.

Each panel draws the three shown policies (factory θ without the fault, factory θ with it, the learnt θ with
it) from the same start, as the recorded observations are (the lines' data is ``record_observations``'s);
the dotted lines in the angle row are the fall bound (a caught pole restarts from a new start).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .replay import ShownPolicy

ROWS = ((0, "cart position (m)"), (2, "pole angle (rad)"))
COLOURS = ("tab:green", "tab:red", "tab:blue")


def draw_cartpole_trajectories(fig, policies: Sequence[ShownPolicy], observations: Sequence[np.ndarray], dt: float,
                               fall_angle: float) -> np.ndarray:
    """Fill ``fig`` with the (reading × episode) panels; returns the axes."""
    episodes = observations[0].shape[0]
    axes = fig.subplots(len(ROWS), episodes, squeeze=False, sharex=True, sharey="row")
    time = np.arange(observations[0].shape[1]) * dt
    for col in range(episodes):
        for row, (index, label) in enumerate(ROWS):
            ax = axes[row, col]
            for policy, states, colour in zip(policies, observations, COLOURS):
                ax.plot(time, states[col, :, index], color=colour, lw=1.0, label=policy.label, gid="trace")
            if index == 2:
                for bound in (-fall_angle, fall_angle):
                    ax.axhline(bound, color="0.5", ls=":", lw=0.8)
            ax.axhline(0.0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if col == 0:
                ax.set_ylabel(label, fontsize=8)
            if row == len(ROWS) - 1:
                ax.set_xlabel("time (s)", fontsize=8)
        axes[0, col].set_title(f"episode {col}", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    return axes


def plot_cartpole_trajectories(policies: Sequence[ShownPolicy], observations: Sequence[np.ndarray], dt: float,
                               fall_angle: float, returns: Sequence[float], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = observations[0].shape[0]
    fig = plt.figure(figsize=(3.6 * episodes + 0.6, 5.2), layout="constrained")
    draw_cartpole_trajectories(fig, policies, observations, dt, fall_angle)
    means = ", ".join(f"{p.label}: {r:.2f}" for p, r in zip(policies, returns))
    fig.suptitle(f"{title}\nmean return per episode: {means}", fontsize=9)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return Path(out)
