"""The ROS graph under load: lockstep control steps per second through the three nodes, against a bare
rclpy ping-pong between two processes measured in the same run, and realtime sensor-to-command latency
over a realtime run with the learner updating.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .ros_pingpong import measure_pingpong


def lockstep_steps_per_second(domain_id: int, steps: int = 200, episodes: int = 10, record: bool = True) -> float:
    """Rate of the collection phase of the second DPO iteration over ROS (episodes × steps lockstep steps).

    Not the first: its clock starts when the learner starts, so it would include discovery and the
    learner's settling second, while the sim and controller already step the first episode without it.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "2", "--out", str(out),
               "--domain-id", str(domain_id), "--set", f"batch.steps={steps}", "--set", f"batch.episodes={episodes}",
               "--set", "reference.episodes=1"] + ([] if record else ["--no-recorder"])
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        if done.returncode:
            raise RuntimeError(f"bringup failed ({done.returncode}): {done.stderr[-2000:]}")
        state = json.loads((out / "state.json").read_text())
        return steps * episodes / state["history"]["sample_seconds"][1]


def recorder_cost(domain_id: int, pairs: int = 2) -> dict:
    """Lockstep steps/s with and without the recorder, in interleaved pairs (the machine's load drifts)."""
    rates = {"with": [], "without": []}
    for i in range(pairs):
        rates["without"].append(lockstep_steps_per_second(domain_id + 2 * i, record=False))
        rates["with"].append(lockstep_steps_per_second(domain_id + 2 * i + 1, record=True))
    with_, without = float(np.median(rates["with"])), float(np.median(rates["without"]))
    return {"with_recorder_steps_per_s": with_, "without_recorder_steps_per_s": without,
            "recorder_cost": 1 - with_ / without, "pairs": rates}


LATENCY_LINE = re.compile(r"command latency over the run: median ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms "
                          r"over (\d+) steps \((\d+) unanswered\)")


def realtime_latency(domain_id: int, steps: int = 10_000, segment: int = 400, factor: float = 1.0) -> dict:
    """The simulator's own record of sensor → command latency over a realtime bringup run of ``steps`` steps.

    Continuous batches of ``segment`` steps, so the learner updates (and pushes θ) every 8 s at 1× while the
    robot moves: the run is the realtime deployment, with the recorder on.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--out", str(out),
               "--iterations", str(-(-steps // segment)), "--mode", "realtime", "--realtime-factor", str(factor),
               "--batch-mode", "continuous", "--domain-id", str(domain_id), "--set", "batch.episodes=2",
               "--set", f"batch.steps={segment // 2}", "--set", "reference.episodes=1"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=steps * 0.02 / factor * 3 + 300)
        if done.returncode:
            raise RuntimeError(f"bringup failed ({done.returncode}): {done.stderr[-2000:]}")
        found = LATENCY_LINE.search((out / "logs" / "sim_bridge.log").read_text())
        updates = json.loads((out / "state.json").read_text())["history"]["update_seconds"]
    if found is None:
        raise RuntimeError("the simulator's log has no latency line")
    median, p99, worst, samples, unanswered = found.groups()
    return {"median_ms": float(median), "p99_ms": float(p99), "max_ms": float(worst), "samples": int(samples),
            "unanswered": int(unanswered), "updates": len(updates), "update_median_s": float(np.median(updates))}


def run(domain_id: int = 90) -> dict:
    pingpong = measure_pingpong(2000, domain_id)
    lockstep = lockstep_steps_per_second(domain_id + 1)
    latency = realtime_latency(domain_id + 2)
    recording = recorder_cost(domain_id + 3)
    print(f"ros: lockstep {lockstep:.0f} control steps/s through sim_bridge → controller → sim_bridge (+ learner) vs "
          f"bare rclpy ping-pong {pingpong:.0f} round trips/s in the same run: ratio {lockstep / pingpong:.2f}; "
          f"realtime sensor→command latency median {latency['median_ms']:.2f} ms, p99 {latency['p99_ms']:.2f} ms, "
          f"max {latency['max_ms']:.2f} ms over {latency['samples']} steps ({latency['unanswered']} unanswered) "
          f"with the learner updating {latency['updates']} times (median {latency['update_median_s']:.2f} s)",
          flush=True)
    print(f"ros: recorder cost: lockstep {recording['with_recorder_steps_per_s']:.0f} steps/s with the recorder vs "
          f"{recording['without_recorder_steps_per_s']:.0f} without (medians of {len(recording['pairs']['with'])} "
          f"interleaved pairs: {recording['pairs']}), {100 * recording['recorder_cost']:.1f} % slower", flush=True)
    return {"lockstep_steps_per_s": lockstep, "pingpong_per_s": pingpong, "ratio": lockstep / pingpong, **latency,
            **recording}
