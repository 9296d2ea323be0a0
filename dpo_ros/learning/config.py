"""Experiment configuration: one YAML per task, algorithm presets, and ``--set`` overrides."""
from __future__ import annotations

import copy
from typing import Any, Iterable, Mapping, Optional

import yaml

from ..config_files import task_config_path


class ConfigError(ValueError):
    pass


def load_task_config(task: str) -> dict:
    with open(task_config_path(task)) as fh:
        return yaml.safe_load(fh)


def set_key(config: dict, dotted: str, value: Any) -> None:
    """Replace an existing key; a key that does not exist is an error naming it."""
    parts = dotted.split(".")
    node = config
    for depth, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"unknown config key {'.'.join(parts[:depth + 1])!r} (in {dotted!r})")
        node = node[part]
    if not isinstance(node, dict) or parts[-1] not in node:
        raise ConfigError(f"unknown config key {dotted!r}")
    if isinstance(node[parts[-1]], dict):
        raise ConfigError(f"config key {dotted!r} is a section; set one of its keys: {', '.join(node[parts[-1]])}")
    node[parts[-1]] = _as_type_of(node[parts[-1]], value)


def _as_type_of(current: Any, value: Any) -> Any:
    """YAML reads ``-35`` as an int: for a key whose value is a float it stays a float, so a ROS parameter
    declared as a double (the simulator's ``compass_offset_deg``) is not handed an integer."""
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def parse_assignment(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise ConfigError(f"--set takes section.key=value, got {text!r}")
    key, raw = text.split("=", 1)
    return key.strip(), yaml.safe_load(raw)


def resolve_config(task: str, algo: str, assignments: Iterable[str] = ()) -> dict:
    """Task defaults, then the algorithm's preset, then the user's ``--set`` values."""
    base = load_task_config(task)
    presets = base.pop("algorithms")
    if algo not in presets:
        raise ConfigError(f"unknown algorithm {algo!r} for task {task!r}; choose one of {', '.join(presets)}")
    config = copy.deepcopy(base)
    config["algo"] = algo
    for key, value in (presets[algo] or {}).items():
        set_key(config, key, value)
    for text in assignments:
        set_key(config, *parse_assignment(text))
    return config


def resolve_with_options(task: str, algo: str, assignments: Iterable[str],
                         options: Mapping[str, tuple[str, Optional[Any]]], set_name: str = "--set") -> dict:
    """``resolve_config``, then the options that were given on top: ``options`` maps a config key to
    (the option's name, its value or None when it was not given). A given option and a ``set_name``
    assignment of the same key with another value are an error naming both, never a silent winner."""
    assignments = list(assignments)
    assigned = {}
    for text in assignments:
        key, value = parse_assignment(text)
        assigned[key] = (text, value)
    config = resolve_config(task, algo, assignments)
    for key, (name, value) in options.items():
        if value is None:
            continue
        if key in assigned and assigned[key][1] != value:
            raise ConfigError(f"{name} {value} conflicts with {set_name} {assigned[key][0]}: give one of them")
        set_key(config, key, value)
    return config
