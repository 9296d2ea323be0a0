"""The ROS graph under load: lockstep control steps per second through the three nodes, against a bare
rclpy ping-pong between two processes measured in the same run, and realtime sensor-to-command latency.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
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


def realtime_latency(domain_id: int, seconds: float = 10.0) -> dict:
    """Wall time from a sensor message of step k reaching a probe to the command for step k reaching it."""
    from dpo_ros.bringup import ros_environment

    from dpo_ros.lifecycle_manager import bring_up
    from dpo_ros.ros_client import session

    env = ros_environment(domain_id)
    py = [sys.executable, "-m"]
    procs = [subprocess.Popen(py + ["dpo_ros.nodes.controller", "--ros-args", "-p", "use_sim_time:=true"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    with session(domain_id, "bench_lifecycle_manager") as manager:
        bring_up(manager, ["/controller"], timeout=30.0)
    procs.append(subprocess.Popen(py + ["sim_bridge.node", "--ros-args", "-p", "mode:=realtime", "-p",
                                        "compass_offset_deg:=20.0"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL))
    try:
        return _probe_latency(domain_id, seconds)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(10)


def _probe_latency(domain_id: int, seconds: float) -> dict:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor

    from dpo_ros.nodes.ros_common import STREAM_QOS

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node("latency_probe", context=context)
    seen, latency = {}, []

    def stamp_step(msg) -> int:
        return (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // 20_000_000

    def on_sensor(msg):
        seen[stamp_step(msg)] = time.perf_counter()

    def on_command(msg):
        step = stamp_step(msg)
        if step in seen:
            latency.append(time.perf_counter() - seen.pop(step))

    node.create_subscription(Vector3Stamped, "goal_compass", on_sensor, STREAM_QOS)
    node.create_subscription(TwistStamped, "cmd_vel", on_command, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    start = time.monotonic()
    while time.monotonic() - start < seconds + 5 and len(latency) < seconds * 50:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    ms = np.asarray(latency[10:]) * 1000  # the first steps include discovery
    return {"samples": len(ms), "median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99))}


def run(domain_id: int = 90) -> dict:
    pingpong = measure_pingpong(2000, domain_id)
    lockstep = lockstep_steps_per_second(domain_id + 1)
    latency = realtime_latency(domain_id + 2)
    recording = recorder_cost(domain_id + 3)
    print(f"ros: lockstep {lockstep:.0f} control steps/s through sim_bridge → controller → sim_bridge (+ learner) vs "
          f"bare rclpy ping-pong {pingpong:.0f} round trips/s in the same run: ratio {lockstep / pingpong:.2f}; "
          f"realtime sensor→command latency median {latency['median_ms']:.2f} ms, p99 {latency['p99_ms']:.2f} ms "
          f"({latency['samples']} steps)", flush=True)
    print(f"ros: recorder cost: lockstep {recording['with_recorder_steps_per_s']:.0f} steps/s with the recorder vs "
          f"{recording['without_recorder_steps_per_s']:.0f} without (medians of {len(recording['pairs']['with'])} "
          f"interleaved pairs: {recording['pairs']}), {100 * recording['recorder_cost']:.1f} % slower", flush=True)
    return {"lockstep_steps_per_s": lockstep, "pingpong_per_s": pingpong, "ratio": lockstep / pingpong, **latency,
            **recording}
