"""The fault suite: every (algorithm, batch mode, fault size) on the same seeds, one row each.

The fault size is the task's fault parameter (``setups.SimulatedRobot.fault_key``): the point robot's compass
offset in degrees (``--offsets``), the cart-pole's motor efficiency (``--task cartpole-adaptation --faults 0.6``;
``--faults`` and ``--offsets`` are one option). ``python -m dpo_ros.experiments faults --algos dpo pgpe --offsets
-35 -20 0 20 35 --modes episodic continuous --seeds 10 --out DIR`` runs each combination into
``DIR/runs/<algo>-<mode>-<offset>`` (resumable: finished seeds are kept there),
then writes ``DIR/faults.json`` (the rows below), ``DIR/faults.md`` and
``DIR/faults.png`` and, for DPO, ``DIR/calibration.png`` (predicted against
realised return changes of every update). PGPE draws one θ per episode; a continuous stream has no
episodes to give each draw, so PGPE runs only in episodic mode.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from .config import resolve_with_options
from .recovery import recovery
from .runner import excitation_totals, load_seed_results, run_experiment, write_json_atomic
from .setups import simulated_robot

BOOTSTRAP_SAMPLES = 2000
EPISODIC_ONLY = ("pgpe",)


def combinations(algos, modes, offsets) -> list[tuple[str, str, float]]:
    return [(a, m, float(o)) for a in algos for m in modes for o in offsets
            if m == "episodic" or a not in EPISODIC_ONLY]


def run_name(algo: str, mode: str, offset: float) -> str:
    return f"{algo}-{mode}-{offset:g}"


def suite_config(algo: str, mode: str, offset: float, sets: list[str], iterations: Optional[int],
                 task: str = "robot-adaptation") -> dict:
    key = simulated_robot(task).fault_key
    option = "--offsets" if key == "compass_offset_deg" else "--faults"  # the name the user most likely typed
    return resolve_with_options(task, algo, sets, {
        "batch.mode": ("--modes", mode), f"env.{key}": (option, offset),
        "iterations": ("--iterations", iterations)})



def bootstrap_ci(values: np.ndarray, level: float = 0.95) -> list[float]:
    """Percentile bootstrap interval of the mean over seeds (fixed generator: the same rows, the same CI)."""
    rng = np.random.default_rng(0)
    means = values[rng.integers(0, len(values), size=(BOOTSTRAP_SAMPLES, len(values)))].mean(axis=1)
    tail = (1 - level) / 2 * 100
    return [float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))]


def calibration_pairs(results: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(predicted, realised) return changes of every update that has a next batch, over all seeds: what the
    δ-MDP predicted θ' would gain over the batch's θ, and what the next batch scored over this one."""
    predicted, realised = [], []
    for r in results:
        returns = r["curves"]["return"]
        for c in r.get("calibration", []):
            if c["iteration"] + 1 < len(returns):
                predicted.append(c["predicted_after"] - c["predicted_before"])
                realised.append(returns[c["iteration"] + 1] - returns[c["iteration"]])
    return np.array(predicted), np.array(realised)


def suite_row(algo: str, mode: str, offset: float, results: list[dict], tail: int = 10,
              fault_key: str = "compass_offset_deg") -> dict:
    """The fault-suite statistics of one combination from its seeds' results."""
    returns = np.array([r["curves"]["return"] for r in results])
    refs = [r["references"] for r in results]
    finals = returns[:, -tail:].mean(axis=1)
    post = np.array([f["postfault_return"] for f in refs])
    post_se = np.array([f["postfault_se"] for f in refs])
    pre = np.array([f["prefault_return"] for f in refs])
    per_seed = [recovery(final, f)[0] for final, f in zip(finals, refs)]
    defined = all(r is not None for r in per_seed)
    rec = np.array(per_seed, float) if defined else None
    lowest = returns.mean(axis=0).min()
    row = {
        "algo": algo, "mode": mode, "offset": offset, "fault_key": fault_key, "seeds": [r["seed"] for r in results],
        "iterations": int(returns.shape[1]),
        "recovery": float(rec.mean()) if defined else None,
        "recovery_ci": bootstrap_ci(rec) if defined else None,
        "recovery_per_seed": [None if r is None else float(r) for r in per_seed],
        "mean_over_iterations": float(returns.mean()), "final": float(finals.mean()),
        "prefault": float(pre.mean()), "postfault": float(post.mean()), "postfault_se": float(post_se.mean()),
        "lowest_batch": float(lowest), "worst_seed_final": float(finals.min()),
        # never worse than the fault: each seed's last batches against its own post-fault return − 1 SE
        "seeds_below_fault": int(np.sum(finals < post - post_se)),
        "lowest_batch_below_fault": bool(lowest < post.mean() - post_se.mean()),
        "final_minus_prefault": float((finals - pre).mean()),
        "seeds_below_prefault": int(np.sum(finals < pre - np.array([f["prefault_se"] for f in refs]))),
        "rollbacks": int(sum(e["decision"] == "rollback" for r in results for e in r.get("guard", []))),
        "random_actions": int(sum(sum(r["curves"]["random_actions"]) for r in results)),
        **excitation_totals(results),
        "mean_curve": returns.mean(axis=0).tolist(),
    }
    if all("return" in r.get("incumbent", {}) for r in results):  # DPO with the guard: the run ends on it
        incumbent = np.array([r["incumbent"]["return"] for r in results])
        per_seed_inc = [recovery(value, f)[0] for value, f in zip(incumbent, refs)]
        row.update({
            "incumbent": float(incumbent.mean()),
            "incumbent_recovery": None if None in per_seed_inc else float(np.mean(per_seed_inc)),
            "incumbent_minus_prefault": float((incumbent - pre).mean()),
            "seeds_incumbent_below_prefault": int(np.sum(incumbent < pre - np.array([f["prefault_se"] for f in refs]))),
            "incumbent_per_seed": incumbent.tolist(),
            "promotions_confirmed": int(sum(r["incumbent"].get("confirmed", 0) for r in results))})
    predicted, realised = calibration_pairs(results)
    if len(predicted) > 2:
        row["calibration"] = {"updates": int(len(predicted)), "predicted_gain_mean": float(predicted.mean()),
                              "realised_gain_mean": float(realised.mean()),
                              "correlation": float(np.corrcoef(predicted, realised)[0, 1])}
    return row


def run_suite(algos, modes, offsets, seeds: list[int], out: Path, sets=(), iterations=None,
              workers: Optional[int] = None, cluster=None, task: str = "robot-adaptation") -> list[dict]:
    """Run (or resume) every combination, then write faults.json, faults.md and faults.png."""
    from .fault_report import write_report

    combos = combinations(algos, modes, offsets)
    skipped = [a for a in algos if a in EPISODIC_ONLY and "continuous" in modes]
    if skipped:
        print(f"{', '.join(skipped)}: episodic only (one θ drawn per episode; a continuous stream has none)",
              flush=True)
    rows, results = [], {}
    for n, (algo, mode, offset) in enumerate(combos, 1):
        config = suite_config(algo, mode, offset, sets, iterations, task)
        run_dir = out / "runs" / run_name(algo, mode, offset)
        print(f"[{n}/{len(combos)}] {run_name(algo, mode, offset)}", flush=True)
        summary = run_experiment(config, seeds, run_dir, workers=workers, resume=True, cluster=cluster)
        done = load_seed_results(config, seeds, run_dir)
        results[run_name(algo, mode, offset)] = [done[s] for s in seeds]
        rows.append({**suite_row(algo, mode, offset, results[run_name(algo, mode, offset)],
                                 fault_key=simulated_robot(task).fault_key),
                     "commit": summary["provenance"]["commit"], "date": summary["provenance"]["date"]})
        write_json_atomic(out / "faults.json", {"rows": rows, "sets": list(sets)})
    write_report(rows, out, results)
    return rows
