"""The factory policy: PGPE on the fault-free world, before deployment, where random search is allowed."""
from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
import yaml

from sim_bridge.goal_seeking import goal_seeking_theta

from .config import resolve_config
from .references import robot_policy_return
from .runner import run_seed

VALIDATION_SEED = 999  # picks the checkpoint; episodes disjoint from training and evaluation
EVALUATION_SEED = 1000  # the reported returns; episodes disjoint from the training seed's


def train_factory_policy(seed: int, assignments=(), iterations: int | None = None) -> dict:
    config = resolve_config("robot-adaptation", "pgpe", assignments)
    f = config["factory"]
    config["iterations"] = iterations or f["iterations"]
    config["env"]["compass_offset_deg"] = 0.0
    config["pgpe"].update(sigma0=f["sigma0"], alpha=f["alpha"])
    start = goal_seeking_theta()
    config["policy"]["theta0"] = start.tolist()
    result = run_seed(config, seed)
    world, steps, episodes = config["env"], config["batch"]["steps"], f["evaluation_episodes"]
    # PGPE's mean ρ wanders with its noisy steps: keep the checkpoint that validates best.
    checkpoints = result["thetas"][:: f["checkpoint_every"]] + [result["thetas"][-1]]
    scores = [robot_policy_return(np.asarray(t), world, VALIDATION_SEED, f["validation_episodes"], steps)
              for t in checkpoints]
    best = int(np.argmax(scores))
    theta = np.asarray(checkpoints[best])
    return {
        "theta": theta.round(6).tolist(),
        "return": robot_policy_return(theta, world, EVALUATION_SEED, episodes, steps),
        "goal_seeking_return": robot_policy_return(start, world, EVALUATION_SEED, episodes, steps),
        "evaluation": f"{episodes} episodes × {steps} steps of World(seed={EVALUATION_SEED}), no fault",
        "training": {"seed": seed, "iterations": config["iterations"], "sigma0": f["sigma0"], "alpha": f["alpha"],
                     "start": "sim_bridge.goal_seeking.goal_seeking_theta()",
                     "checkpoint_iteration": min(best * f["checkpoint_every"], config["iterations"]),
                     "validation_return": round(scores[best], 4),
                     "batch": f"{config['batch']['episodes']} × {config['batch']['steps']}"},
        "curve": [round(r, 4) for r in result["curves"]["return"]],
    }


def write_factory_policy(result: dict, out: Path, command: str) -> None:
    doc = {"command": command, "created": datetime.date.today().isoformat(), **result}
    with open(out, "w") as fh:
        fh.write("# Pre-fault robot policy, trained with PGPE on the fault-free world (see 'command').\n")
        yaml.safe_dump(doc, fh, sort_keys=False, width=120)
