"""What every MuJoCo world's constants share: a control period of whole physics steps, a fault schedule, finite
numbers, construction from a dict that names unknown keys."""
from __future__ import annotations

import functools
import math
from dataclasses import fields
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np


def is_count(value) -> bool:
    """An integer (numpy's too), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_schedule(frame_skip, fault_from_step) -> None:
    """frame_skip >= 1 physics steps per control step; the fault from control step ``fault_from_step`` >= 0 on."""
    if not is_count(frame_skip):
        raise ValueError(f"frame_skip must be an integer, got {frame_skip!r}")
    if frame_skip < 1:
        raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
    if not is_count(fault_from_step) or fault_from_step < 0:
        raise ValueError(f"fault_from_step must be an integer >= 0, got {fault_from_step!r}")


def check_finite(config, names) -> None:
    for name in names:
        value = getattr(config, name)
        number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
        if not number or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")


def config_from_dict(cls, values: Mapping[str, object]):
    """``cls(**values)``, an unknown key an error that names it."""
    unknown = set(values) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {sorted(unknown)}")
    return cls(**values)


def as_config(cls, config):
    """``config`` as a ``cls``: the defaults for None, a dict's keys checked (``config_from_dict``)."""
    if config is None:
        return cls()
    return config if isinstance(config, cls) else config_from_dict(cls, config)


@functools.cache
def model_timestep(model_path: Path) -> float:
    """The physics step of an MJCF model in seconds (its <option timestep>)."""
    return float(mujoco.MjModel.from_xml_path(str(model_path)).opt.timestep)


def control_period_ns(model_path: Path, frame_skip: int) -> int:
    """One control step: frame_skip physics steps of the model's own timestep."""
    return int(round(model_timestep(model_path) * frame_skip * 1e9))
