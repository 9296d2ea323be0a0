"""A run's summary.json from its seeds' results, written atomically: the offline runner's and the ROS learner's."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .recovery import recovery


def summarise(config: dict, results: list[dict]) -> dict:
    returns = np.array([r["curves"]["return"] for r in results])
    failures = np.array([r["curves"]["failures"] for r in results])
    tail = min(10, returns.shape[1])
    summary = {
        "task": config["task"], "algo": config["algo"], "seeds": [r["seed"] for r in results],
        "iterations": config["iterations"], "config": config,
        "curves": {"return": returns.tolist(), "failures": failures.tolist()},
        "summary": {
            "return_mean_over_iterations": float(returns.mean()),
            "return_final": float(returns[:, -tail:].mean()),
            "return_worst_batch": float(returns.min()),
            "failures_total": int(failures.sum()),
            "failures_per_batch_mean": float(failures.mean()),
            "random_actions": int(sum(sum(r["curves"]["random_actions"]) for r in results)),
            # cells where the transition model fell back to its empirical estimate (mle solver failures)
            "model_failed_cells": int(sum(sum(r["curves"]["model_failed_cells"]) for r in results)),
            # the adaptation loop's guard (DPO with a guard section): rollbacks to the best executed θ
            "rollbacks": int(sum(e["decision"] == "rollback" for r in results for e in r.get("guard", []))),
            **excitation_totals(results),
            # cells whose rows came from an "almost solved" MLE answer within the bounds (mle_model.py);
            # seed files written before the count existed, and ROS runs (delta model), have no such curve
            "model_inaccurate_cells": int(sum(sum(r["curves"].get("model_inaccurate_cells", []))
                                              for r in results)),
        },
        "theta_final": [r["thetas"][-1] for r in results],
        "timing": {
            "update_seconds_median": float(np.median([r["curves"]["update_seconds"] for r in results])),
            "sample_seconds_median": float(np.median([r["curves"]["sample_seconds"] for r in results])),
        },
    }
    if results[0]["references"]:
        keys = results[0]["references"]
        summary["reference"] = {k: float(np.mean([r["references"][k] for r in results])) for k in keys}
        summary["reference_per_seed"] = [r["references"] for r in results]
        final = summary["summary"]["return_final"]
        summary["summary"]["recovery"], note = recovery(final, summary["reference"])
        if note:
            summary["summary"]["recovery_note"] = note
        summary["summary"]["final_minus_prefault"] = final - summary["reference"]["prefault_return"]
        if all("return" in r.get("incumbent", {}) for r in results):
            add_incumbent(summary, [r["incumbent"] for r in results])
    if all("incumbent" in r for r in results):
        summary["incumbent_per_seed"] = [r["incumbent"] for r in results]
    if results[0]["visitation"]:
        summary["visitation"] = {k: np.mean([r["visitation"][k] for r in results], axis=0).tolist()
                                 for k in results[0]["visitation"]}
    return summary


def add_incumbent(summary: dict, measured: list[dict]) -> None:
    """The final incumbent's return (mean over seeds of each seed's fresh measurement) against the references."""
    incumbent = float(np.mean([m["return"] for m in measured]))
    summary["summary"]["incumbent_return"] = incumbent
    summary["summary"]["incumbent_recovery"] = recovery(incumbent, summary["reference"])[0]
    summary["summary"]["incumbent_minus_prefault"] = incumbent - summary["reference"]["prefault_return"]


def excitation_totals(results: list[dict]) -> dict:
    """Batches run at excitation design points and the return they cost against their centres, over seeds
    (empty for runs without excitation)."""
    counts = [r["excitation"] for r in results if r.get("excitation")]
    if not counts:
        return {}
    return {"excitation_segments": int(sum(c["segments"] for c in counts)),
            "excitation_spent": float(sum(c["spent"] for c in counts)),
            "excitation_rounds": int(sum(c["rounds"] for c in counts))}


def write_json_atomic(path: Path, data) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
