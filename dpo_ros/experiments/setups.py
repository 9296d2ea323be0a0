"""Turn a resolved config into the task, policy, grid and learner of one run."""
from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Callable

import numpy as np
import yaml

from ..config_files import config_dir, config_interface_path
from ..core import LinearPolicy, RBFPolicy
from ..interface import load_interface
from ..learning.agent import TaskSetup, dpo_config, make_dpo, make_grid  # noqa: F401 (the experiments' names)
from ..learning.robot_task import interface_setup
from ..tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from ..tasks.minigolf import Minigolf, MinigolfConfig
from ..tasks.robot import RobotAdaptation
from ..tasks.rollout import rollout

FACTORY_POLICY_FILE = "robot_factory_policy.yaml"


def minigolf_setup(config: dict, seed: int) -> TaskSetup:
    env = Minigolf(MinigolfConfig(**config["env"]))
    p = config["policy"]
    policy = RBFPolicy(p["centres"], p["widths"], env.config.action_low, env.config.action_high)
    episodes = config["batch"]["episodes"]
    return TaskSetup(env=env, policy=policy, theta0=np.asarray(p["theta0"], float), task_model=env.task_model(),
                     episodes=episodes, collect=lambda behaviour, rng: rollout(env, behaviour, episodes, rng),
                     returns=lambda ro: ro.discounted_returns(env.gamma))


def double_integrator_setup(config: dict, seed: int) -> TaskSetup:
    env = DoubleIntegrator(DoubleIntegratorConfig(**config["env"]))
    policy = LinearPolicy(env.state_dim, env.action_low, env.action_high)
    theta0 = np.asarray(config["policy"]["theta0"], float).reshape(policy.theta_shape)
    episodes = config["batch"]["episodes"]
    return TaskSetup(env=env, policy=policy, theta0=theta0, task_model=env.task_model(), episodes=episodes,
                     collect=lambda behaviour, rng: rollout(env, behaviour, episodes, rng),
                     returns=lambda ro: ro.discounted_returns(env.gamma))


def load_factory_theta() -> np.ndarray:
    with open(config_dir() / FACTORY_POLICY_FILE) as fh:
        return np.asarray(yaml.safe_load(fh)["theta"], float)


def robot_setup(config: dict, seed: int) -> TaskSetup:
    """The learner's view of the robot (its interface file) with the simulated world that collects the batches."""
    b = config["batch"]
    shared = interface_setup(config, load_interface(config_interface_path(config)))
    env = RobotAdaptation(config["env"], seed, b["episodes"], b["steps"], b["mode"])
    return replace(shared, env=env, collect=lambda behaviour, rng: env.collect(behaviour),
                   references=partial(robot_references, config, seed, shared.theta0),
                   evaluate=partial(robot_incumbent_return, config, seed))


def robot_references(config: dict, seed: int, theta: np.ndarray) -> dict:
    """The starting policy's return without and with the configured fault on this seed's episodes, collected
    the way the batches are (episodic, or one continuous stream), each with its standard error."""
    refs = {}
    for phase, offset in (("prefault", 0.0), ("postfault", config["env"]["compass_offset_deg"])):
        refs[f"{phase}_return"], refs[f"{phase}_se"] = _robot_return(config, seed, theta, offset)
    return refs


def robot_incumbent_return(config: dict, seed: int, theta: np.ndarray) -> dict:
    """``theta``'s return with the fault on the references' episodes: paired with the pre-fault reference (the
    same start states), so θ0 scores exactly the post-fault reference."""
    mean, se = _robot_return(config, seed, theta, config["env"]["compass_offset_deg"])
    return {"return": mean, "se": se}


def _robot_return(config: dict, seed: int, theta: np.ndarray, offset: float) -> tuple[float, float]:
    from .references import robot_policy_returns

    episodes, steps = config["reference"]["episodes"], config["batch"]["steps"]
    world = {k: v for k, v in config["env"].items() if k != "fault_at_iteration"}  # each phase from the start
    returns = robot_policy_returns(theta, {**world, "compass_offset_deg": offset}, seed, episodes, steps,
                                   config["batch"]["mode"] == "continuous")
    return float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else float("nan")


TASKS: dict[str, Callable[[dict, int], TaskSetup]] = {"minigolf": minigolf_setup, "double-integrator": double_integrator_setup,
                                                      "robot-adaptation": robot_setup}


def task_setup(config: dict, seed: int = 0) -> TaskSetup:
    try:
        make = TASKS[config["task"]]
    except KeyError:
        raise ValueError(f"unknown task {config['task']!r}; choose one of {', '.join(TASKS)}") from None
    return make(config, seed)
