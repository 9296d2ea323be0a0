"""Turn a resolved config into the task, policy, grid and learner of one run."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..core import DPO, DPOConfig, LinearPolicy, RBFPolicy, StateGrid, TaskModel, TransitionModelConfig
from ..tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from ..tasks.minigolf import Minigolf, MinigolfConfig


@dataclass
class TaskSetup:
    env: Any
    policy: Any
    theta0: np.ndarray
    task_model: TaskModel


def minigolf_setup(config: dict) -> TaskSetup:
    env = Minigolf(MinigolfConfig(**config["env"]))
    p = config["policy"]
    policy = RBFPolicy(p["centres"], p["widths"], env.config.action_low, env.config.action_high)
    return TaskSetup(env=env, policy=policy, theta0=np.asarray(p["theta0"], float), task_model=env.task_model())


def double_integrator_setup(config: dict) -> TaskSetup:
    env = DoubleIntegrator(DoubleIntegratorConfig(**config["env"]))
    policy = LinearPolicy(env.state_dim, env.action_low, env.action_high)
    theta0 = np.asarray(config["policy"]["theta0"], float).reshape(policy.theta_shape)
    return TaskSetup(env=env, policy=policy, theta0=theta0, task_model=env.task_model())


TASKS: dict[str, Callable[[dict], TaskSetup]] = {"minigolf": minigolf_setup,
                                                 "double-integrator": double_integrator_setup}


def task_setup(config: dict) -> TaskSetup:
    try:
        return TASKS[config["task"]](config)
    except KeyError:
        raise ValueError(f"unknown task {config['task']!r}; choose one of {', '.join(TASKS)}") from None


def make_grid(config: dict) -> StateGrid:
    g = config["grid"]
    return StateGrid(g["bins"], g.get("low"), g.get("high"), sink=g.get("sink", False))


def dpo_config(config: dict, gamma: float, horizon: int | None) -> DPOConfig:
    d = config["dpo"]
    lip_per_dim = d.get("lipschitz_per_dim")
    model = TransitionModelConfig(name=d["model"], lipschitz=d.get("lipschitz", 0.0),
                                  a_matrix=_tuple_rows(d.get("a_matrix")),
                                  lipschitz_per_dim=None if lip_per_dim is None else tuple(lip_per_dim))
    return DPOConfig(gamma=gamma, alpha=d["alpha"], lam=d["lam"], model=model, horizon=horizon,
                     epsilon=d["epsilon"], tie_tolerance=d["tie_tolerance"], projection_steps=d["projection_steps"])


def make_dpo(config: dict, setup: TaskSetup) -> DPO:
    gamma = setup.env.gamma
    horizon = setup.env.horizon if gamma >= 1 else None
    return DPO(setup.policy, setup.theta0, make_grid(config), dpo_config(config, gamma, horizon), setup.task_model)


def _tuple_rows(matrix):
    """Rows of A as nested tuples; None and the string "estimate" pass through."""
    if matrix is None or isinstance(matrix, str):
        return matrix
    return tuple(tuple(float(v) for v in row) for row in matrix)
