"""Where the shipped YAML configuration lives: the source tree, or share/dpo_ros after an install."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import yaml


def config_dir() -> Path:
    candidates = [Path(__file__).resolve().parents[1] / "config"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]:
        if prefix:
            candidates.append(Path(prefix) / "share" / "dpo_ros" / "config")
    for path in candidates:
        if (path / "tasks").is_dir():
            return path
    raise FileNotFoundError("dpo_ros config directory not found; looked in: " + ", ".join(map(str, candidates)))


def task_config_path(task: str) -> Path:
    path = config_dir() / "tasks" / f"{task.replace('-', '_')}.yaml"
    if not path.is_file():
        known = sorted(p.stem.replace("_", "-") for p in (config_dir() / "tasks").glob("*.yaml"))
        raise ValueError(f"unknown task {task!r}; known tasks: {', '.join(known)}")
    return path


DEFAULT_TASK = "robot-adaptation"  # the task of a node or tool given no interface file


def config_interface_path(config: dict) -> Path:
    """The robot interface file a task config names (``interface:``, relative to the config directory); a config
    stored before configs named one (2026-12-17) has the one its task's shipped config names."""
    if "interface" not in config:
        return task_interface_path(config["task"])
    return config_dir() / config["interface"]


def task_interface_path(task: str = DEFAULT_TASK) -> Path:
    """The robot interface file of a task's shipped config."""
    with open(task_config_path(task)) as fh:
        name = yaml.safe_load(fh).get("interface")
    if not name:
        raise ValueError(f"task {task!r} names no robot interface (key interface: in {task_config_path(task)})")
    return config_dir() / name
