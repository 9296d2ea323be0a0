"""Where the shipped YAML configuration lives: the source tree, or share/dpo_ros after an install."""
from __future__ import annotations

import os
import sys
from pathlib import Path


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
