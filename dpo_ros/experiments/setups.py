"""Turn a resolved config into the task, policy, grid and learner of one run."""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Any, Callable

import numpy as np
import yaml

from ..config_files import config_dir, config_interface_path
from ..core import LinearPolicy, RBFPolicy
from ..interface import load_interface
from ..learning.agent import TaskSetup, dpo_config, make_dpo, make_grid  # noqa: F401 (the experiments' names)
from ..learning.robot_task import interface_setup
from ..tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from ..tasks.minigolf import Minigolf, MinigolfConfig
from ..tasks.cartpole import CartPoleAdaptation
from ..tasks.robot import RobotAdaptation
from ..tasks.rollout import rollout

FACTORY_POLICY_FILE = "robot_factory_policy.yaml"
CARTPOLE_FACTORY_POLICY_FILE = "cartpole_factory_policy.yaml"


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


@dataclass(frozen=True)
class SimulatedRobot:
    """What a simulated robot's task needs besides its config: its task class, its world and its fault."""

    task: Callable[..., Any]  # (env section, seed, episodes, steps, mode) -> a world_task.WorldTask
    world: Callable[..., Any]  # (world settings, seed) -> a world with reset and step
    fault_key: str  # the env key of the fault's size
    healthy: float  # that key's value without the fault
    factory_file: str  # the shipped θ0 under config/
    world_keys: tuple  # the world's constants: what an env section may set besides the task's own keys
    world_config: Callable[..., Any]  # the world's constants' class (``from_dict``, ``control_period_ns``)
    node: str  # the module of its ROS simulator node (``python -m``)


def _robots() -> dict[str, SimulatedRobot]:
    from sim_bridge.cartpole_world import CARTPOLE_KEYS, CartPoleConfig, CartPoleWorld
    from sim_bridge.world import WORLD_KEYS, World, WorldConfig

    return {"robot-adaptation": SimulatedRobot(RobotAdaptation, World, "compass_offset_deg", 0.0, FACTORY_POLICY_FILE,
                                               WORLD_KEYS, WorldConfig, "sim_bridge.node"),
            "cartpole-adaptation": SimulatedRobot(CartPoleAdaptation, CartPoleWorld, "motor_efficiency", 1.0,
                                                  CARTPOLE_FACTORY_POLICY_FILE, CARTPOLE_KEYS, CartPoleConfig,
                                                  "sim_bridge.cartpole_node")}


def simulated_robot(task: str) -> SimulatedRobot:
    robots = _robots()
    if task not in robots:
        raise ValueError(f"{task!r} is no simulated-robot task; those are {', '.join(robots)}")
    return robots[task]


def load_factory_theta(file: str = FACTORY_POLICY_FILE) -> np.ndarray:
    with open(config_dir() / file) as fh:
        return np.asarray(yaml.safe_load(fh)["theta"], float)


def robot_setup(config: dict, seed: int) -> TaskSetup:
    """The learner's view of the robot (its interface file) with the simulated world that collects the batches."""
    robot, b = simulated_robot(config["task"]), config["batch"]
    shared = interface_setup(config, load_interface(config_interface_path(config)))
    env = robot.task(config["env"], seed, b["episodes"], b["steps"], b["mode"])
    return replace(shared, env=env, collect=lambda behaviour, rng: env.collect(behaviour),
                   references=partial(robot_references, config, seed, shared.theta0),
                   evaluate=partial(robot_incumbent_return, config, seed))


def robot_references(config: dict, seed: int, theta: np.ndarray) -> dict:
    """The starting policy's return without and with the configured fault on this seed's episodes, collected
    the way the batches are (episodic, or one continuous stream), each with its standard error."""
    robot = simulated_robot(config["task"])
    refs = {}
    for phase, fault in (("prefault", robot.healthy), ("postfault", config["env"][robot.fault_key])):
        refs[f"{phase}_return"], refs[f"{phase}_se"] = _robot_return(config, seed, theta, fault)
    return refs


def robot_incumbent_return(config: dict, seed: int, theta: np.ndarray) -> dict:
    """``theta``'s return with the fault on the references' episodes: paired with the pre-fault reference (the
    same start states), so θ0 scores exactly the post-fault reference."""
    mean, se = _robot_return(config, seed, theta, config["env"][simulated_robot(config["task"]).fault_key])
    return {"return": mean, "se": se}


def _robot_return(config: dict, seed: int, theta: np.ndarray, fault: float) -> tuple[float, float]:
    from .references import robot_policy_returns

    robot = simulated_robot(config["task"])
    episodes, steps = config["reference"]["episodes"], config["batch"]["steps"]
    world = {k: v for k, v in config["env"].items() if k != "fault_at_iteration"}  # each phase from the start
    returns = robot_policy_returns(theta, {**world, robot.fault_key: fault}, seed, episodes, steps,
                                   config["batch"]["mode"] == "continuous", robot.world)
    return float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else float("nan")


TASKS: dict[str, Callable[[dict, int], TaskSetup]] = {"minigolf": minigolf_setup, "double-integrator": double_integrator_setup,
                                                      "robot-adaptation": robot_setup, "cartpole-adaptation": robot_setup}


def task_setup(config: dict, seed: int = 0) -> TaskSetup:
    try:
        make = TASKS[config["task"]]
    except KeyError:
        raise ValueError(f"unknown task {config['task']!r}; choose one of {', '.join(TASKS)}") from None
    return make(config, seed)
