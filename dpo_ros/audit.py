"""``python -m dpo_ros.audit RUN_DIR`` (or ``--bag RUN_DIR/bag``): recompute every command from its observation and θ.

With ``--bag`` it checks the simulator's record of what it executed, from
the rosbag2 bag alone (``bag_audit``); without, the episodes the learner stored.

Invariant 1 of the design: every command the controller sent equals
clip(θ_v s) for the policy version v it reported. The audit reads the
episodes the learner stored and the θ of every version the controller
announced, recomputes each action and counts mismatches (must be 0) and
actions that no recorded deterministic θ explains — the only way a random
action could have been executed (must be 0). Versions the learner deployed as points of its excitation
design (``adaptation/excitation.py``: decision ``excite``, a θ no earlier version had) are counted apart,
with their commands: they are explained as clip(θ_v s) like every other version, none is a random action.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Optional

import numpy as np

from .config_files import config_interface_path, task_interface_path
from .core import LinearPolicy
from .interface import RobotInterface, load_interface
from .nodes.run_store import RunStore, read_json


def excitation_versions(store: RunStore, versions: dict[int, np.ndarray]) -> set[int]:
    """Versions first deployed by an ``excite`` decision of the learner (its θ records), not a re-deployment."""
    found = set()
    for path in sorted((store.root / "thetas").glob("[0-9]*.json")):
        record = read_json(path)
        version = record["version"]
        if record.get("decision") == "excite" and record["accepted"] and version in versions and not any(
                np.array_equal(versions[version], versions[v]) for v in versions if v < version):
            found.add(version)
    return found


def audit_run(run_dir: Path, robot: Optional[RobotInterface] = None) -> dict:
    """The audit of a run of ``robot`` (default: the robot-adaptation task's interface)."""
    robot = robot or load_interface(task_interface_path())
    store = RunStore(Path(run_dir))
    versions = {v: np.asarray(theta, float).reshape(robot.theta_shape) for v, theta in store.load_versions().items()}
    excitation = excitation_versions(store, versions)
    policy = LinearPolicy(robot.observation_dim, robot.action_low, robot.action_high)
    checked = mismatches = unexplained = excitation_commands = 0
    worst = 0.0
    for _, _, record in store.all_episodes():
        have = record["versions"] >= 0
        for version in np.unique(record["versions"][have]):
            rows = have & (record["versions"] == version)
            if int(version) not in versions:
                unexplained += int(rows.sum())
                continue
            expected = policy.act(versions[int(version)], record["observations"][rows])
            actual = record["actions"][rows]
            differ = ~np.all(expected == actual, axis=1)
            mismatches += int(differ.sum())
            checked += int(rows.sum())
            excitation_commands += int(rows.sum()) if int(version) in excitation else 0
            worst = max(worst, float(np.max(np.abs(expected - actual))))
    return {"commands_checked": checked, "mismatches": mismatches, "unexplained_versions": unexplained,
            "random_actions": mismatches + unexplained, "max_abs_difference": worst,
            "versions_recorded": len(versions), "excitation_versions": len(excitation),
            "excitation_commands": excitation_commands}


def run_interface(run_dir: Optional[Path]) -> Optional[Path]:
    """The interface file the config of the run in ``run_dir`` names (a bag's run: its parent), if it has one."""
    config = RunStore(run_dir).load_config() if run_dir is not None else None
    return config_interface_path(config) if config else None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.audit", description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", nargs="?")
    parser.add_argument("--bag", help="a run's rosbag2 bag directory (RUN_DIR/bag): audit what the simulator executed")
    parser.add_argument("--interface", help="the robot interface file (default: the one the run's config names, "
                        "else the robot-adaptation task's)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir) if args.run_dir else Path(args.bag).parent if args.bag else None
    robot = load_interface(args.interface or run_interface(run_dir) or task_interface_path())
    if args.bag:
        return _report_bag(Path(args.bag), robot)
    if args.run_dir is None:
        parser.error("give RUN_DIR or --bag BAG_DIR")
    if not (Path(args.run_dir) / "policy_versions.json").exists():
        print(f"error: {args.run_dir} is not a dpo_ros ROS run directory (no policy_versions.json)", file=sys.stderr)
        return 2
    result = audit_run(Path(args.run_dir), robot)
    print(json.dumps(result, indent=1))
    print(f"{result['commands_checked']} commands recomputed: {result['mismatches']} mismatches, "
          f"{result['random_actions']} actions drawn at random; {result['excitation_commands']} of them by "
          f"{result['excitation_versions']} excitation version(s)")
    return 0 if result["random_actions"] == 0 else 1


def _report_bag(bag: Path, robot: RobotInterface) -> int:
    if not (bag / "metadata.yaml").exists():
        print(f"error: {bag} is not a rosbag2 bag (no metadata.yaml)", file=sys.stderr)
        return 2
    from .bag_audit import audit_bag

    result = audit_bag(bag, robot)
    print(json.dumps(result, indent=1))
    print(f"{result['commands_executed']} executed commands: {result['commands_checked']} recomputed, "
          f"{result['holds']} holds, {result['mismatches']} mismatches, {result['random_actions']} actions no "
          "policy of the run explains")
    return 0 if result["random_actions"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
