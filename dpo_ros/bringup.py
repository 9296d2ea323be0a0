"""``python -m dpo_ros.bringup robot-adaptation``: the three ROS nodes as processes, no launch system.

Starts ``sim_bridge``, ``controller`` and ``learner`` with the parameters of
the resolved task config, relays the learner's progress (one line per
iteration), stops everything cleanly on completion or Ctrl-C, and leaves the
run directory with summary.json, audit.json, figure.png, trajectories.png (the
factory, faulty and final policies' paths: ``dpo_ros.experiments show``) and
the node logs.
Running it again on an unfinished run directory resumes that run.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from sim_bridge.world import WORLD_KEYS, WorldConfig

from .experiments.agents import DPO_VARIANTS
from .experiments.config import ConfigError, resolve_with_options
from .experiments.setups import robot_theta0
from .experiments.show import show_run
from .nodes.run_store import RunStore
from .tasks.robot import task_world


def build_config(args) -> dict:
    """The task config with the user's --set values; --iterations and --batch-mode only when given."""
    config = resolve_with_options("robot-adaptation", args.algo, args.set or [], {
        "iterations": ("--iterations", args.iterations), "batch.mode": ("--batch-mode", args.batch_mode)})
    config["seed"] = args.seed
    return config


def node_commands(config: dict, run_dir: Path, mode: str, realtime_factor: float) -> dict[str, list[str]]:
    py = [sys.executable, "-m"]
    episodic = config["batch"]["mode"] == "episodic"
    hold = config["batch"]["steps"] if episodic and mode == "lockstep" else 0
    settings = task_world(config)
    world = [arg for key in WORLD_KEYS for arg in ("-p", f"{key}:={json.dumps(settings[key])}")]
    theta = robot_theta0(config["policy"]["theta0"]).ravel().tolist()
    dt = WorldConfig.from_dict(settings).control_period_ns / 1e9
    return {
        "sim_bridge": py + ["sim_bridge.node", "--ros-args", "-p", f"seed:={config['seed']}", "-p", f"mode:={mode}",
                            "-p", f"episode_steps:={hold}", "-p", f"realtime_factor:={realtime_factor}", *world],
        "controller": py + ["dpo_ros.nodes.controller", "--ros-args", "-p", "use_sim_time:=true",
                            "-p", f"theta:={json.dumps(theta)}", "-p", f"dt:={dt}"],
        "learner": py + ["dpo_ros.nodes.learner", "--ros-args", "-p", "use_sim_time:=true",
                         "-p", f"run_dir:={run_dir}"],
    }


def ros_environment(domain_id: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def stop(processes: dict, timeout: float = 10.0) -> None:
    for proc in processes.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in processes.values():
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run(args) -> int:
    out = Path(args.out)
    requested = build_config(args)  # before anything is written: a bad command line leaves no run directory
    store = RunStore(out)
    config = store.load_config()
    if config is None:
        config = requested
        store.save_config(config)
    else:
        state = store.load_state() or {}
        if state.get("iteration", 0) >= config["iterations"] and (out / "summary.json").exists():
            print(f"{out} holds a finished run; nothing to do", flush=True)
            return _report(out, 0.0)
        print(f"resuming the run in {out} (its stored config wins over the command line)", flush=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    env = ros_environment(args.domain_id)
    commands = node_commands(config, out, args.mode, args.realtime_factor)
    print(f"robot-adaptation over ROS 2 ({args.mode}, {config['batch']['mode']}), seed {config['seed']}, "
          f"{config['iterations']} iterations, domain {args.domain_id} -> {out}", flush=True)
    processes = {}
    started = time.monotonic()
    try:
        for name in ("sim_bridge", "controller"):
            with open(logs / f"{name}.log", "ab") as log:
                processes[name] = subprocess.Popen(commands[name], env=env, stdout=log, stderr=subprocess.STDOUT)
        learner_log = open(logs / "learner.log", "ab")
        processes["learner"] = subprocess.Popen(commands["learner"], env=env, stdout=subprocess.PIPE,
                                                stderr=learner_log, text=True)
        for line in processes["learner"].stdout:
            print(line, end="", flush=True)
            learner_log.write(line.encode())
        code = processes["learner"].wait()
        for name in ("sim_bridge", "controller"):
            if processes[name].poll() is not None:
                print(f"error: {name} exited early with {processes[name].returncode}; see {logs / (name + '.log')}",
                      file=sys.stderr)
                code = code or 1
    except KeyboardInterrupt:
        print("\ninterrupted: stopping the nodes; run again with the same --out to resume", flush=True)
        code = 130
    finally:
        stop(processes)
    if code == 0 and (out / "summary.json").exists():
        seconds = time.monotonic() - started
        print(f"drew {show_run(out)[0]}", flush=True)
        return _report(out, seconds)
    return code


def _report(out: Path, seconds: float) -> int:
    summary = json.loads((out / "summary.json").read_text())
    s, audit = summary["summary"], summary["audit"]
    recovery = "n/a" if s["recovery"] is None else f"{s['recovery']:.2f}"
    print(f"done in {seconds:.0f} s: final return {s['return_final']:.3f}, recovery {recovery}; audit: "
          f"{audit['commands_checked']} commands, {audit['mismatches']} mismatches, {audit['random_actions']} random "
          f"actions; results in {out}: summary.json, audit.json, figure.png", flush=True)
    return 0 if audit["random_actions"] == 0 else 1


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("task", choices=["robot-adaptation"])
    parser.add_argument("--iterations", type=int, help="DPO iterations (default: the task config's iterations)")
    parser.add_argument("--out", required=True, help="run directory (an unfinished one is resumed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--algo", choices=DPO_VARIANTS, default="dpo",
                        help="DPO preset of config/tasks/robot_adaptation.yaml (default: the thesis settings)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    parser.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    parser.add_argument("--batch-mode", choices=["episodic", "continuous"],
                        help="default: the task config's batch.mode")
    parser.add_argument("--realtime-factor", type=float, default=1.0)
    parser.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100,
                        help="ROS_DOMAIN_ID of the three nodes (default: from the process id)")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
