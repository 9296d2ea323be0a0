"""Figures of chapter 6 from summary.json files: mean curves with 95 % bootstrapped bands."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .config import resolve_config

BOOTSTRAP_SAMPLES = 2000


def bootstrap_band(curves: np.ndarray, level: float = 0.95, samples: int = BOOTSTRAP_SAMPLES):
    """Mean over seeds (rows) and a percentile bootstrap interval per iteration."""
    rng = np.random.default_rng(0)  # fixed: the same summaries always give the same figure
    picks = rng.integers(0, len(curves), size=(samples, len(curves)))
    means = curves[picks].mean(axis=1)
    tail = (1 - level) / 2 * 100
    return curves.mean(axis=0), np.percentile(means, tail, axis=0), np.percentile(means, 100 - tail, axis=0)


def load_summaries(dirs: Sequence[Path]) -> list[dict]:
    out = []
    for d in dirs:
        path = Path(d) / "summary.json" if Path(d).is_dir() else Path(d)
        with open(path) as fh:
            out.append(json.load(fh))
    return out


def label_of(summary: dict) -> str:
    cfg = summary["config"]
    label = summary["algo"]
    if not label.startswith("dpo"):
        return label
    if "grid" in cfg and 1 < len(cfg["grid"]["bins"]) <= 3:
        label = f"{label} {'×'.join(map(str, cfg['grid']['bins']))}"
    # Runs from before the option existed used the thesis's targets; say so where today's preset differs.
    targets = cfg["dpo"].get("projection_targets", "nearest")
    if targets != resolve_config(cfg["task"], summary["algo"])["dpo"]["projection_targets"]:
        label += f", {targets} targets"
    return label


def plot_curves(ax, summaries: list[dict], key: str) -> None:
    for s in summaries:
        curves = np.asarray(s["curves"][key], float)
        mean, lo, hi = bootstrap_band(curves)
        x = np.arange(1, len(mean) + 1)
        line, = ax.plot(x, mean, label=label_of(s), lw=1.2)
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0)
    ax.set_xlabel("iteration")
    ax.grid(alpha=0.3)


def summary_references(summaries: list[dict]) -> dict:
    """Reference lines of the task (e.g. the best linear policy) and of the summaries (the robot's θ0 returns)."""
    from .references import task_references

    ref = next((s["reference"] for s in summaries if "reference" in s), {})
    lines = task_references(summaries[0]["config"])
    if "prefault_return" in ref:
        lines["θ0 before the fault"] = (ref["prefault_return"], "--", "k")
    if "postfault_return" in ref:
        lines["θ0 after the fault"] = (ref["postfault_return"], ":", "r")
    return lines


def plot_learning_figure(dirs: Sequence[Path], out: Path, references: Optional[dict] = None,
                         title: Optional[str] = None) -> Path:
    """Return per iteration (left) and, when the task counts them, failures per batch (right).

    ``references`` maps a label to (value, line style, colour), drawn as horizontal lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summaries = load_summaries(dirs)
    references = {**summary_references(summaries), **(references or {})}
    with_failures = any(np.asarray(s["curves"].get("failures", [[0]])).any() or s["task"] == "minigolf"
                        for s in summaries)
    fig, axes = plt.subplots(1, 2 if with_failures else 1, figsize=(11 if with_failures else 6.5, 4.2),
                             squeeze=False)
    ax = axes[0, 0]
    plot_curves(ax, summaries, "return")
    for name, (value, style, colour) in references.items():
        ax.axhline(value, ls=style, color=colour, lw=1, label=f"{name} ({value:.2f})")
    gamma = summaries[0]["config"].get("env", {}).get("gamma")
    ax.set_ylabel(f"average return (γ = {gamma})" if gamma is not None else "average return")
    ax.legend(fontsize=8)
    if with_failures:
        plot_curves(axes[0, 1], summaries, "failures")
        axes[0, 1].set_ylabel(f"failures per batch of {summaries[0]['config']['batch']['episodes']}")
    counts = sorted({len(s["seeds"]) for s in summaries})
    seeds = str(counts[0]) if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    fig.suptitle(title or f"{summaries[0]['task']}: mean over {seeds} seeds, 95 % bootstrapped confidence bands",
                 fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_visitation(summary_dir: Path, out: Path) -> Path:
    """Figures 6.4–6.7: visit shares of grid cells projected on two state dimensions, first and last batch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = load_summaries([summary_dir])[0]
    if "visitation" not in summary:
        raise ValueError(f"{summary_dir} has no visitation record (only DPO runs with report.visitation_dims)")
    dims = summary["config"]["report"]["visitation_dims"]
    names = [f"state {d}" for d in dims]
    if summary["task"] == "robot-adaptation":
        from sim_bridge.world import OBSERVATION_NAMES

        names = [OBSERVATION_NAMES[d] for d in dims]
    panels = [("first", "first iteration"), ("last", f"iteration {summary['iterations']}")]
    fig, axes = plt.subplots(1, len(panels), figsize=(10, 4.4))
    for ax, (key, title) in zip(axes, panels):
        grid = np.asarray(summary["visitation"][key])
        image = ax.imshow(grid, cmap="viridis", vmin=0, vmax=1, origin="upper")
        for (i, j), v in np.ndenumerate(grid):
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w" if v < 0.5 else "k", fontsize=8)
        ax.set_title(title)
        ax.set_ylabel(f"{names[0]} bin")
        ax.set_xlabel(f"{names[1]} bin")
    fig.colorbar(image, ax=axes, shrink=0.8, label="share of visits")
    fig.suptitle(f"{summary['task']}: visited cells of {summary['algo']}, mean over {len(summary['seeds'])} seeds",
                 fontsize=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
