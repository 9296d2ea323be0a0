"""The fault suite's table (faults.md), figure (faults.png) and model calibration (calibration.png)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _num(value, spec=".2f") -> str:
    return "–" if value is None else format(value, spec)


def fault_label(row: dict) -> str:
    """A row's fault as the table and figure name it: degrees for the compass, the parameter otherwise."""
    key = row.get("fault_key", "compass_offset_deg")
    return f"{row['offset']:g}°" if key == "compass_offset_deg" else f"{key} {row['offset']:g}"


def _incumbent(row: dict) -> str:
    if "incumbent" not in row:
        return "–"
    return f"{row['incumbent']:.3f} ({row['seeds_incumbent_below_prefault']})"


def _excitation(row: dict) -> str:
    """Batches run at excitation design points over all seeds, and the return they cost against their centres
    (– for rows of runs without excitation)."""
    if row.get("excitation_segments") is None:
        return "–"
    return f"{row['excitation_segments']} ({row['excitation_spent']:.2f})"


def markdown_table(rows: list[dict]) -> str:
    # rows of faults.json files written before commits were recorded have no "commit" column
    produced = all("commit" in r for r in rows)
    lines = ["| algo | mode | fault | recovery (95 % CI) | mean over iterations | final | pre-fault | post-fault "
             "(SE) | lowest batch | worst seed final | seeds below fault | incumbent (seeds below pre-fault) | "
             "rollbacks | excitation batches (return spent) | random actions |" + (" commit, date |" if produced else ""),
             "|---" * 15 + "|" + ("---|" if produced else "")]
    for r in rows:
        ci = "" if r["recovery_ci"] is None else f" ({r['recovery_ci'][0]:.2f}–{r['recovery_ci'][1]:.2f})"
        rec = _num(r["recovery"]) + ci if r["recovery"] is not None else \
            f"n/a (final − pre-fault {r['final_minus_prefault']:+.3f})"
        lines.append(f"| {r['algo']} | {r['mode']} | {fault_label(r)} | {rec} | {r['mean_over_iterations']:.3f} | "
                     f"{r['final']:.3f} | {r['prefault']:.3f} | {r['postfault']:.3f} ({r['postfault_se']:.3f}) | "
                     f"{r['lowest_batch']:.3f} | {r['worst_seed_final']:.3f} | {r['seeds_below_fault']} | "
                     f"{_incumbent(r)} | {r['rollbacks']} | {_excitation(r)} | {r['random_actions']:,} |"
                     + (f" {r['commit']}, {r['date']} |" if produced else ""))
    return "\n".join(lines) + "\n"


def plot_suite(rows: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    offsets = sorted({r["offset"] for r in rows})
    series = sorted({(r["algo"], r["mode"]) for r in rows})
    cols = min(3, 1 + len(offsets))
    rows_n = -(-(1 + len(offsets)) // cols)
    fig, grid = plt.subplots(rows_n, cols, figsize=(5.0 * cols, 3.8 * rows_n), squeeze=False)
    axes = list(grid.flat)
    for ax in axes[1 + len(offsets):]:
        ax.set_visible(False)
    ax = axes[0]
    for k, (algo, mode) in enumerate(series):
        pts = [r for r in rows if (r["algo"], r["mode"]) == (algo, mode) and r["recovery"] is not None]
        x = np.array([r["offset"] for r in pts]) + (k - (len(series) - 1) / 2) * 1.2
        y = np.array([r["recovery"] for r in pts])
        err = np.array([[r["recovery"] - r["recovery_ci"][0], r["recovery_ci"][1] - r["recovery"]] for r in pts]).T
        ax.errorbar(x, y, yerr=err if len(pts) else None, fmt="o", capsize=3, label=f"{algo}, {mode}")
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.axhline(0.0, color="r", ls=":", lw=0.8)
    ax.set_xlabel(rows[0].get("fault_key", "compass_offset_deg").replace("_deg", " (°)").replace("_", " "))
    ax.set_ylabel("recovery (mean over seeds, 95 % CI)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    for ax, offset in zip(axes[1:], offsets):
        for algo, mode in series:
            for r in rows:
                if (r["algo"], r["mode"], r["offset"]) == (algo, mode, offset):
                    line, = ax.plot(np.arange(1, len(r["mean_curve"]) + 1), r["mean_curve"], lw=1.1,
                                    label=f"{algo}, {mode}")
                    ax.axhline(r["postfault"], color=line.get_color(), ls=":", lw=0.8)
                    ax.axhline(r["prefault"], color=line.get_color(), ls="--", lw=0.8)
        ax.set_title(f"{fault_label({**rows[0], 'offset': offset})} (dashed: pre-fault, dotted: post-fault)",
                     fontsize=8)
        ax.set_xlabel("iteration")
        ax.set_ylabel("return per 200 steps (mean over seeds)", fontsize=7)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_calibration(results: dict[str, list[dict]], out: Path) -> Path:
    """One panel per run with predictions: the δ-MDP's predicted change of the return against the realised."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .faults import calibration_pairs

    runs = {name: calibration_pairs(res) for name, res in results.items()}
    runs = {name: pr for name, pr in runs.items() if len(pr[0])}
    if not runs:
        return out
    cols = min(4, len(runs))
    rows = -(-len(runs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), squeeze=False)
    for ax, (name, (predicted, realised)) in zip(axes.flat, runs.items()):
        ax.scatter(predicted, realised, s=4, alpha=0.4)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        corr = np.corrcoef(predicted, realised)[0, 1] if len(predicted) > 2 else float("nan")
        ax.set_title(f"{name}: r = {corr:.2f}", fontsize=8)
        ax.set_xlabel("predicted change (δ-MDP)", fontsize=7)
        ax.set_ylabel("realised change (next batch)", fontsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(runs):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_report(rows: list[dict], out: Path, results: dict[str, list[dict]]) -> None:
    (out / "faults.md").write_text(markdown_table(rows))
    plot_suite(rows, out / "faults.png")
    plot_calibration(results, out / "calibration.png")
    print(markdown_table(rows), end="", flush=True)
    print(f"-> {out / 'faults.json'}, {out / 'faults.md'}, {out / 'faults.png'}, {out / 'calibration.png'}",
          flush=True)
