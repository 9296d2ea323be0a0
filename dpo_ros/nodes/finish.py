"""What a finished ROS run leaves in its directory: summary.json, audit.json and the Figure 6.3 plot."""
from __future__ import annotations

import numpy as np

from ..audit import audit_run
from ..experiments.plots import plot_learning_figure
from ..experiments.runner import summarise, write_json_atomic
from ..experiments.setups import robot_incumbent_return
from .run_store import RunStore


def finish_run(store: RunStore, config: dict, history: dict, references: dict) -> dict:
    iterations = len(history["return"])
    result = {"seed": config["seed"], "thetas": history["thetas"], "visitation": history["visitation"],
              "references": references, "guard": history.get("guard", []),
              "excitation": history.get("excitation"),
              "calibration": history.get("calibration", []),
              "curves": {"return": history["return"], "failures": [0] * iterations,
                         "update_seconds": history["update_seconds"], "sample_seconds": history["sample_seconds"],
                         "random_actions": [0] * iterations, "model_failed_cells": [0] * iterations}}
    if config.get("guard", {}).get("enabled"):  # the run ended on the guard's incumbent: measured afresh
        result["incumbent"] = robot_incumbent_return(config, config["seed"], np.asarray(history["thetas"][-1]))
    summary = summarise(config, [result])
    audit = audit_run(store.root)
    summary["summary"]["random_actions"] = audit["random_actions"]
    summary["audit"] = audit
    write_json_atomic(store.root / "summary.json", summary)
    write_json_atomic(store.root / "audit.json", audit)
    write_json_atomic(store.root / f"thetas_seed{config['seed']}.json", history["thetas"])
    plot_learning_figure([store.root], store.root / "figure.png",
                         title=f"{config['task']} over ROS 2, seed {config['seed']}")
    return summary
