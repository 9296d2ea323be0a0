"""What a finished ROS run leaves in its directory: summary.json and audit.json (bringup adds the figures)."""
from __future__ import annotations

from ..audit import audit_run
from ..interface import RobotInterface
from ..learning.summary import summarise, write_json_atomic
from .run_store import RunStore


def finish_run(store: RunStore, config: dict, history: dict, references: dict, robot: RobotInterface,
               refused: dict | None = None) -> dict:
    """``refused``: what the learner's subscriptions refused over the run, per topic, source and kind (the
    /diagnostics key-values), kept in summary.json: its last /diagnostics may never reach anyone."""
    iterations = len(history["return"])
    result = {"seed": config["seed"], "thetas": history["thetas"], "visitation": history["visitation"],
              "references": references, "guard": history.get("guard", []),
              "excitation": history.get("excitation"),
              "calibration": history.get("calibration", []),
              "curves": {"return": history["return"], "failures": [0] * iterations,
                         "update_seconds": history["update_seconds"], "sample_seconds": history["sample_seconds"],
                         "random_actions": [0] * iterations, "model_failed_cells": [0] * iterations}}
    summary = summarise(config, [result])
    audit = audit_run(store.root, robot)
    summary["summary"]["random_actions"] = audit["random_actions"]
    summary["audit"] = audit
    summary["refused"] = dict(refused or {})
    write_json_atomic(store.root / "summary.json", summary)
    write_json_atomic(store.root / "audit.json", audit)
    write_json_atomic(store.root / f"thetas_seed{config['seed']}.json", history["thetas"])
    return summary
