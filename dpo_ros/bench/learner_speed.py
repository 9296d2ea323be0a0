"""The ROS learner's update time against the same updates offline, measured in the same run.

A lockstep ``bringup`` run (default batch size) stores every batch; replaying
them through a fresh ``DPOAgent`` in this process repeats the learner's
updates exactly (the θ sequence is checked equal), so the two times are of the
same computation: what the node adds is the ratio.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..experiments.agents import DPOAgent
from ..experiments.setups import task_setup
from ..nodes.episode_assembly import rollout_arrays
from ..nodes.run_store import RunStore
from ..tasks.rollout import Rollout

PHASES = ("model", "plan", "targets", "project")


def replay_offline(run_dir: Path) -> tuple[list[float], list[dict]]:
    """Update seconds and phase times of the run's batches replayed offline; θ checked against the run's."""
    store = RunStore(run_dir)
    config = store.load_config()
    setup = task_setup(config, int(config["seed"]))
    agent = DPOAgent(config, setup)
    thetas = json.loads((run_dir / f"thetas_seed{config['seed']}.json").read_text())
    seconds, phases = [], []
    for iteration in range(config["iterations"]):
        records = [record for _, record in sorted(store.episodes(iteration).items())]
        rollout = Rollout(**rollout_arrays(records))
        start = time.perf_counter()
        agent.learn(rollout)
        seconds.append(time.perf_counter() - start)
        phases.append(agent.last_report.seconds if agent.last_report is not None else {})
        if agent.theta.tolist() != thetas[iteration + 1]:
            raise RuntimeError(f"iteration {iteration}: the offline replay's θ differs from the learner's")
    return seconds, phases


def learner_phases(run_dir: Path, iterations: int) -> list[dict]:
    records = [json.loads((run_dir / "thetas" / f"{i:04d}.json").read_text()) for i in range(iterations)]
    return [r["report"]["seconds"] if r["report"] else {} for r in records]


def phase_medians(phases: list[dict]) -> str:
    return ", ".join(f"{name} {1000 * np.median([p[name] for p in phases if name in p]):.0f}"
                     for name in PHASES if any(name in p for p in phases))


def run(domain_id: int = 72, iterations: int = 10, sets: tuple = ()) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--out", str(out), "--iterations",
               str(iterations), "--domain-id", str(domain_id), *[a for s in sets for a in ("--set", s)]]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
        if done.returncode:
            raise RuntimeError(f"bringup failed ({done.returncode}): {done.stderr[-2000:]}")
        in_node = json.loads((out / "state.json").read_text())["history"]["update_seconds"]
        node_phases = learner_phases(out, iterations)
        offline, offline_phases = replay_offline(out)
    node_ms, offline_ms = 1000 * np.median(in_node), 1000 * np.median(offline)
    print(f"learner: DPO update in the ROS learner median {node_ms:.0f} ms (phases ms: {phase_medians(node_phases)}) "
          f"vs the same {iterations} updates offline in this process {offline_ms:.0f} ms "
          f"({phase_medians(offline_phases)}): ratio {node_ms / offline_ms:.2f}; per update, node/offline "
          f"{[round(a / b, 2) for a, b in zip(in_node, offline)]}", flush=True)
    return {"node_ms": node_ms, "offline_ms": offline_ms, "ratio": node_ms / offline_ms,
            "node_seconds": in_node, "offline_seconds": offline}
