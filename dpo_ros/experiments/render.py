"""The tables and figures of docs/results.md, rendered from a reproduction directory's summary.json files.

``render_all(OUT)`` writes ``OUT/tables/<block>.md`` for every block whose runs are there, and
``OUT/figures/*.png`` under the names docs/results.md shows; ``update_docs`` puts those tables between the
``<!-- reproduce:<block> -->`` … ``<!-- /reproduce:<block> -->`` markers of a markdown file (the prose
around them stays) and copies the figures beside it. Every row names the commit and date that produced it.
"""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np

from .plots import load_summaries

MINIGOLF_LABELS = {
    "dpo": "**dpo** (L_Δ = 0, shifted targets)", "dpo-interval": "**dpo-interval** (L_Δ = 0.3, shifted targets)",
    "dpo-nearest": "dpo, thesis's targets (`dpo-nearest`)",
    "dpo-interval-nearest": "dpo-interval, thesis's targets",
    "reinforce": "reinforce (α 0.05, log σ −2)", "reinforce-star": "reinforce* (α 0.005, log σ −3)"}
# the thesis authors' published results (mean return over iterations[, failures per batch]) for comparison
THESIS_MINIGOLF = {"dpo": "−1.595, 0", "dpo-interval": "−1.607, 1.79", "reinforce": "−1.681, 8.09",
                   "reinforce-star": "−2.279, 1.76"}
DI_LABELS = {"dpo-3x3": "dpo 3 × 3", "dpo-5x5": "dpo 5 × 5", "dpo-9x9": "dpo 9 × 9", "dpo-13x13": "dpo 13 × 13",
             "pgpe": "pgpe", "nearest-9x9": "dpo-nearest 9 × 9 (thesis's targets)"}
THESIS_DI = {"dpo-3x3": "−3.38", "dpo-5x5": "−1.83", "dpo-9x9": "−1.63", "dpo-13x13": "−1.70", "pgpe": "−1.509"}
THESIS_ROBOT = {"dpo-thesis, 20°": "3.88", "pgpe, 20°": "4.22"}
MINIGOLF_OPTIMUM = -0.4536  # references.minigolf_optimal_return (dynamic programming; checked in the tests)


def _produced(summary: dict, fallback: dict) -> str:
    stamp = summary.get("provenance", fallback)
    return f"{stamp.get('commit', 'unknown')}, {stamp.get('date', 'unknown')}"


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header: list[str], rows: list[list]) -> str:
    return "\n".join([_row(header), "|" + "---|" * len(header), *map(_row, rows)]) + "\n"


def _minus(x: float, spec: str = ".3f") -> str:
    """A number as docs/results.md prints it: a real minus sign."""
    return format(x, spec).replace("-", "−")


def _seed_range(curves: np.ndarray) -> str:
    per_seed = curves.mean(axis=1)
    return f"{_minus(per_seed.min())} … {_minus(per_seed.max())}" if len(per_seed) > 1 else "1 seed"


def _runs(root: Path, names) -> dict[str, dict]:
    return {n: load_summaries([root / n])[0] for n in names if (root / n / "summary.json").is_file()}


def minigolf_table(out: Path, stamp: dict) -> str | None:
    from .reproduce import MINIGOLF_RUNS

    runs = _runs(out / "minigolf", [n for n, _, _ in MINIGOLF_RUNS])
    if not runs:
        return None
    rows = []
    for name, s in runs.items():
        m, fails = s["summary"], np.asarray(s["curves"]["failures"])
        rows.append([MINIGOLF_LABELS[name], f"{len(s['seeds'])} × {s['iterations']}",
                     _minus(m["return_mean_over_iterations"]), _minus(m["return_final"]),
                     f"{m['failures_per_batch_mean']:.3f}", f"{int((fails > 0).sum())} / {fails.size}",
                     f"{m['random_actions']:,}", f"{s['timing']['update_seconds_median'] * 1000:.0f} ms",
                     THESIS_MINIGOLF.get(name, ""), _produced(s, stamp)])
    return _table(["algorithm", "seeds × iterations", "mean return over iterations", "final return (last 10)",
                   "failures per batch (mean)", "batches with a failure", "random actions", "update, median",
                   "thesis (mean return, failures/batch)", "commit, date"], rows)


def double_integrator_table(out: Path, stamp: dict) -> str | None:
    from .references import task_references

    root = out / "double-integrator"
    runs = _runs(root, DI_LABELS)
    if not runs:
        return None
    evaluation = json.loads((root / "evaluation.json").read_text()) if (root / "evaluation.json").is_file() else {}
    best = task_references(next(iter(runs.values()))["config"])["best linear policy"][0]
    rows = []
    for name, s in runs.items():
        m, returns = s["summary"], np.asarray(s["curves"]["return"])
        final = evaluation.get(name, {}).get("final_policy_per_seed")
        policy = "–" if final is None else _minus(float(np.mean(final)))
        below = "–" if final is None else f"{100 * (best - np.mean(final)) / abs(best):.1f} %"
        update = "–" if name == "pgpe" else f"{s['timing']['update_seconds_median']:.1f} s"
        failed = "–" if name == "pgpe" else m["model_failed_cells"]
        rows.append([DI_LABELS[name], f"{len(s['seeds'])} × {s['iterations']}",
                     f"{_minus(m['return_mean_over_iterations'])} ({_seed_range(returns)})", _minus(m["return_final"]),
                     policy, below, f"{m['random_actions']:,}", failed, update, THESIS_DI.get(name, ""),
                     _produced(s, stamp)])
    episodes = next(iter(evaluation.values()), {}).get("episodes")
    note = f"\n(final policy: each seed's final θ on {episodes:,} test episodes; best linear {_minus(best)})\n" \
        if episodes else ""
    return _table(["run", "seeds × iterations", "mean return over iterations (per seed)", "final (last 10 batches)",
                   "final policy", "below the best linear", "random actions", "MLE cells failed",
                   "update, median", "thesis authors (mean over iterations)", "commit, date"], rows) + note


def fault_suite_table(out: Path) -> str | None:
    from .fault_report import markdown_table

    parts = []
    for sub, title in (("suite", ""), ("suite-midrun", "\nThe fault at iteration 20 (`--set env.fault_at_iteration=20`):\n\n")):
        path = out / "robot" / sub / "faults.json"
        if path.is_file():
            parts.append(title + markdown_table(json.loads(path.read_text())["rows"]))
    return "".join(parts) or None


def cartpole_table(out: Path) -> str | None:
    from .fault_report import markdown_table

    path = out / "cartpole" / "suite" / "faults.json"
    return markdown_table(json.loads(path.read_text())["rows"]) if path.is_file() else None


def robot_thesis_table(out: Path, stamp: dict) -> str | None:
    """The thesis settings against PGPE; PGPE's rows are the fault suite's runs of the same configs."""
    paths = {"dpo-thesis, 20°": out / "robot" / "thesis" / "dpo-thesis-20",
             "pgpe, 20°": out / "robot" / "suite" / "runs" / "pgpe-episodic-20",
             "dpo-thesis, −35°": out / "robot" / "thesis" / "dpo-thesis--35",
             "pgpe, −35°": out / "robot" / "suite" / "runs" / "pgpe-episodic--35"}
    runs = {label: load_summaries([d])[0] for label, d in paths.items() if (d / "summary.json").is_file()}
    if not runs:
        return None
    rows = []
    for label, s in runs.items():
        m, returns = s["summary"], np.asarray(s["curves"]["return"])
        recovery = "–" if m.get("recovery") is None else f"{m['recovery']:.2f}"
        rows.append([label, f"{len(s['seeds'])} × {s['iterations']}", f"{m['return_mean_over_iterations']:.3f}",
                     f"{m['return_final']:.3f}", recovery, f"{returns.mean(axis=0).min():.3f}",
                     f"{returns.min():.3f}",
                     f"{s['reference']['prefault_return']:.3f} / {s['reference']['postfault_return']:.3f}",
                     f"{m['random_actions']:,}", THESIS_ROBOT.get(label, "–"), _produced(s, stamp)])
    return _table(["run", "seeds × iterations", "mean return over iterations", "final (last 10)", "recovery",
                   "lowest batch (mean over seeds)", "worst single batch", "pre- / post-fault", "random actions",
                   "thesis (mean over iterations)", "commit, date"], rows)


def demo_table(out: Path, manifest: dict) -> str | None:
    path = out / "demo" / "summary.json"
    if not path.is_file():
        return None
    s = json.loads(path.read_text())
    m, audit, part = s["summary"], s["audit"], manifest["parts"].get("demo", {})
    offline = out / "robot" / "suite" / "runs" / "dpo-episodic-20" / "thetas_seed0.json"
    theta = (out / "demo" / "thetas_seed0.json").read_bytes()
    same = "–" if not offline.is_file() else ("byte-identical" if offline.read_bytes() == theta else "differs")
    recovery = "–" if m.get("recovery") is None else f"{m['recovery']:.2f}"
    seconds = f"{part['seconds']:.0f} s" if "seconds" in part else "–"
    return _table(["run", "iterations", "wall time (bringup, set-up included)", "final (last 10)",
                   "pre- / post-fault (seed 0)", "recovery", "rollbacks", "audit: commands, mismatches, random actions",
                   "θ file against the offline suite's seed 0", "commit, date"],
                  [[f"`bringup robot-adaptation`, seed {s['seeds'][0]}", s["iterations"], seconds,
                    f"{m['return_final']:.3f}",
                    f"{s['reference']['prefault_return']:.3f} / {s['reference']['postfault_return']:.3f}", recovery,
                    m["rollbacks"], f"{audit['commands_checked']:,}, {audit['mismatches']}, {audit['random_actions']}",
                    same, _produced(s, part)]])


def cost_table(manifest: dict) -> str | None:
    parts = manifest["parts"]
    if not parts:
        return None
    rows = [[f"`{name}`", f"{p['seconds'] / 60:.1f} min", manifest["scale"], f"{p['commit']}, {p['date']}"]
            for name, p in parts.items()]
    total = sum(p["seconds"] for p in parts.values())
    return _table(["part", "wall time", "scale", "commit, date"], rows + [["total", f"{total / 60:.1f} min", "", ""]])


def render_figures(out: Path) -> list[Path]:
    from .fault_report import plot_calibration, plot_suite
    from .faults import run_name
    from .plots import plot_learning_figure, plot_visitation
    from .runner import load_seed_results
    from .show import show_run

    figures, made = out / "figures", []
    figures.mkdir(parents=True, exist_ok=True)
    mg = [out / "minigolf" / n for n in ("dpo", "dpo-interval", "dpo-nearest", "reinforce", "reinforce-star")]
    if all((d / "summary.json").is_file() for d in mg):
        made.append(plot_learning_figure(mg, figures / "minigolf.png", references={
            "optimal deterministic policy": (MINIGOLF_OPTIMUM, "-.", "0.4")}))
    di = [out / "double-integrator" / n for n in ("dpo-3x3", "dpo-5x5", "dpo-9x9", "dpo-13x13", "nearest-9x9", "pgpe")]
    di = [d for d in di if (d / "summary.json").is_file()]
    if di:
        made.append(plot_learning_figure(di, figures / "double_integrator.png"))
    suite = out / "robot" / "suite"
    if (suite / "faults.json").is_file():
        rows = json.loads((suite / "faults.json").read_text())["rows"]
        made.append(plot_suite(rows, figures / "fault_suite.png"))
        results = {}
        for row in rows:  # in the suite's order, as its own calibration.png
            run = suite / "runs" / run_name(row["algo"], row["mode"], row["offset"])
            stored = load_summaries([run])[0]
            done = load_seed_results(stored["config"], stored["seeds"], run)
            results[run.name] = [done[s] for s in stored["seeds"]]
        made.append(plot_calibration(results, figures / "fault_calibration.png"))
        for offset, name in (("20", "robot_trajectories.png"), ("-35", "robot_trajectories_m35.png")):
            run = suite / "runs" / f"dpo-episodic-{offset}"
            if (run / "summary.json").is_file():
                made.append(show_run(run, 0, None, 3, False, str(figures / name))[0])
    thesis = [out / "robot" / "thesis" / "dpo-thesis-20", suite / "runs" / "pgpe-episodic-20"]
    if all((d / "summary.json").is_file() for d in thesis):
        made.append(plot_learning_figure(thesis, figures / "robot_adaptation.png"))
        made.append(plot_visitation(thesis[0], figures / "robot_adaptation_visitation.png"))
    if (out / "demo" / "figure.png").is_file():
        made.append(Path(shutil.copyfile(out / "demo" / "figure.png", figures / "ros_demo_default.png")))
    return [Path(p) for p in made]


def render_tables(out: Path) -> dict[str, str]:
    manifest = json.loads((out / "reproduce.json").read_text())
    stamps = {name: manifest["parts"].get(name, {}) for name in ("minigolf", "double-integrator", "robot-thesis")}
    tables = {"minigolf": minigolf_table(out, stamps["minigolf"]),
              "double-integrator": double_integrator_table(out, stamps["double-integrator"]),
              "fault-suite": fault_suite_table(out), "robot-thesis": robot_thesis_table(out, stamps["robot-thesis"]),
              "cartpole": cartpole_table(out), "ros-demo": demo_table(out, manifest), "cost": cost_table(manifest)}
    return {name: text for name, text in tables.items() if text is not None}


def render_all(out: Path) -> list[Path]:
    (out / "tables").mkdir(exist_ok=True)
    written = []
    for name, text in render_tables(out).items():
        path = out / "tables" / f"{name}.md"
        path.write_text(text)
        written.append(path)
    return written + render_figures(out)


def replace_blocks(text: str, tables: dict[str, str]) -> tuple[str, list[str]]:
    """``text`` with the body of every ``<!-- reproduce:NAME -->`` block that ``tables`` has replaced."""
    replaced = []

    def body(match: re.Match) -> str:
        name = match.group(1)
        if name not in tables:
            return match.group(0)
        replaced.append(name)
        return f"<!-- reproduce:{name} -->\n{tables[name]}<!-- /reproduce:{name} -->"

    return re.sub(r"<!-- reproduce:([\w-]+) -->\n.*?<!-- /reproduce:\1 -->", body, text, flags=re.S), replaced


def update_docs(out: Path, doc: Path, parts: list[str] | None = None) -> list[str]:
    """Rewrite the generated blocks of ``doc`` from ``out``'s tables and copy its figures to ``doc``'s
    ``figures/``: those of the finished parts (of ``parts`` when given); a smoke reproduction is refused."""
    manifest = json.loads((out / "reproduce.json").read_text())
    if manifest["scale"] != "full":
        raise ValueError(f"{out} is a --scale {manifest['scale']} reproduction; only --scale full goes into {doc}")
    finished = {name for name, p in manifest["parts"].items() if p.get("done")}
    chosen = finished if parts is None else finished & set(parts)

    def wanted(part: str | None) -> bool:
        return part is None or part in chosen

    tables = {name: (out / "tables" / f"{name}.md").read_text() for name, part in BLOCK_PARTS.items()
              if (out / "tables" / f"{name}.md").is_file() and wanted(part)}
    text, replaced = replace_blocks(doc.read_text(), tables)
    doc.write_text(text)
    for figure, part in FIGURE_PARTS.items():
        source = out / "figures" / figure
        if source.is_file() and wanted(part):
            shutil.copyfile(source, doc.parent / "figures" / figure)
    return replaced


# which part each block and figure comes from (None: the reproduction as a whole)
BLOCK_PARTS = {"minigolf": "minigolf", "double-integrator": "double-integrator", "fault-suite": "fault-suite",
               "robot-thesis": "robot-thesis", "ros-demo": "demo", "cost": None}
FIGURE_PARTS = {"minigolf.png": "minigolf", "double_integrator.png": "double-integrator",
                "fault_suite.png": "fault-suite", "fault_calibration.png": "fault-suite",
                "robot_trajectories.png": "fault-suite", "robot_trajectories_m35.png": "fault-suite",
                "robot_adaptation.png": "robot-thesis", "robot_adaptation_visitation.png": "robot-thesis",
                "ros_demo_default.png": "demo"}
