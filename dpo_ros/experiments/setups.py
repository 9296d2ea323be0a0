"""Turn a resolved config into the task, policy, grid and learner of one run."""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any, Callable, Optional

import numpy as np
import yaml

from ..config_files import config_dir
from ..core import DPO, DPOConfig, LinearPolicy, RBFPolicy, StateGrid, TaskModel, TransitionModelConfig
from ..tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from ..tasks.minigolf import Minigolf, MinigolfConfig
from ..tasks.cartpole import CartPoleAdaptation
from ..tasks.robot import RobotAdaptation
from ..tasks.rollout import Rollout, rollout

FACTORY_POLICY_FILE = "robot_factory_policy.yaml"
CARTPOLE_FACTORY_POLICY_FILE = "cartpole_factory_policy.yaml"


@dataclass
class TaskSetup:
    env: Any
    policy: Any
    theta0: np.ndarray
    task_model: TaskModel
    episodes: int  # episodes per batch, as the behaviour sees them
    collect: Callable[[Callable, np.random.Generator], Rollout]
    returns: Callable[[Rollout], np.ndarray]  # the per-episode returns a summary reports
    references: Optional[Callable[[], dict]] = None  # task-specific reference returns for this seed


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
    reward_model: Optional[Callable[[dict], Callable]] = None  # env section -> reward_fn(s, a, s') (dpo.rewards: model)


def cartpole_reward_model(env: dict) -> Callable:
    """The cart-pole world's own reward as a function of the fictitious next state (it depends on nothing else)."""
    from sim_bridge.cartpole_world import CartPoleConfig, balance_reward

    defaults = CartPoleConfig()
    scales = (env.get("position_scale", defaults.position_scale), env.get("angle_scale", defaults.angle_scale))
    return lambda states, actions, next_states: balance_reward(next_states, *scales)


def _robots() -> dict[str, SimulatedRobot]:
    from sim_bridge.cartpole_world import CARTPOLE_KEYS, CartPoleWorld
    from sim_bridge.world import WORLD_KEYS, World

    return {"robot-adaptation": SimulatedRobot(RobotAdaptation, World, "compass_offset_deg", 0.0, FACTORY_POLICY_FILE,
                                               WORLD_KEYS),
            "cartpole-adaptation": SimulatedRobot(CartPoleAdaptation, CartPoleWorld, "motor_efficiency", 1.0,
                                                  CARTPOLE_FACTORY_POLICY_FILE, CARTPOLE_KEYS, cartpole_reward_model)}


def simulated_robot(task: str) -> SimulatedRobot:
    robots = _robots()
    if task not in robots:
        raise ValueError(f"{task!r} is no simulated-robot task; those are {', '.join(robots)}")
    return robots[task]


def load_factory_theta(file: str = FACTORY_POLICY_FILE) -> np.ndarray:
    with open(config_dir() / file) as fh:
        return np.asarray(yaml.safe_load(fh)["theta"], float)


def robot_theta0(value, file: str = FACTORY_POLICY_FILE) -> np.ndarray:
    return load_factory_theta(file) if value == "factory" else np.asarray(value, float)


def robot_setup(config: dict, seed: int) -> TaskSetup:
    robot = simulated_robot(config["task"])
    b = config["batch"]
    env = robot.task(config["env"], seed, b["episodes"], b["steps"], b["mode"])
    policy = LinearPolicy(env.state_dim, env.action_low, env.action_high)
    theta0 = robot_theta0(config["policy"]["theta0"], robot.factory_file)
    return TaskSetup(env=env, policy=policy, theta0=policy.check_theta(theta0),
                     task_model=robot_task_model(robot, config),
                     episodes=env.episodes_per_batch, collect=lambda behaviour, rng: env.collect(behaviour),
                     returns=env.segment_returns, references=partial(robot_references, config, seed, theta0))


def robot_task_model(robot: SimulatedRobot, config: dict) -> TaskModel:
    """What DPO knows of the robot's reward: nothing (``cell``: the cell's mean reward; ``own``: each sample's
    own), or the world's reward function of the next state (``model``, robots that declare one)."""
    rewards = config["dpo"].get("rewards", "cell")
    if rewards == "model" and robot.reward_model is not None:
        return TaskModel(reward_fn=robot.reward_model(config["env"]))
    if rewards not in ("cell", "own"):
        known = "cell, own or model" if robot.reward_model is not None else "cell or own"
        raise ValueError(f"dpo.rewards must be {known} for {config['task']}, got {rewards!r}")
    return TaskModel(own_rewards=rewards == "own")


def robot_references(config: dict, seed: int, theta: np.ndarray) -> dict:
    """The starting policy's return without and with the configured fault on this seed's episodes, collected
    the way the batches are (episodic, or one continuous stream), each with its standard error."""
    from .references import robot_policy_returns

    robot = simulated_robot(config["task"])
    episodes, steps = config["reference"]["episodes"], config["batch"]["steps"]
    continuous = config["batch"]["mode"] == "continuous"
    world = {k: v for k, v in config["env"].items() if k != "fault_at_iteration"}  # each phase from the start
    refs = {}
    for phase, fault in (("prefault", robot.healthy), ("postfault", world[robot.fault_key])):
        returns = robot_policy_returns(theta, {**world, robot.fault_key: fault}, seed, episodes, steps, continuous,
                                       robot.world)
        refs[f"{phase}_return"] = float(returns.mean())
        refs[f"{phase}_se"] = float(returns.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else float("nan")
    return refs


TASKS: dict[str, Callable[[dict, int], TaskSetup]] = {"minigolf": minigolf_setup, "double-integrator": double_integrator_setup,
                                                      "robot-adaptation": robot_setup, "cartpole-adaptation": robot_setup}


def task_setup(config: dict, seed: int = 0) -> TaskSetup:
    try:
        make = TASKS[config["task"]]
    except KeyError:
        raise ValueError(f"unknown task {config['task']!r}; choose one of {', '.join(TASKS)}") from None
    return make(config, seed)


def make_grid(config: dict) -> StateGrid:
    g = config["grid"]
    return StateGrid(g["bins"], g.get("low"), g.get("high"), sink=g.get("sink", False))


def dpo_config(config: dict, gamma: float, horizon: int | None) -> DPOConfig:
    d = config["dpo"]
    lip_per_dim = d.get("lipschitz_per_dim")
    model = TransitionModelConfig(name=d["model"], lipschitz=d.get("lipschitz", 0.0),
                                  a_matrix=_tuple_rows(d.get("a_matrix")),
                                  lipschitz_per_dim=None if lip_per_dim is None else tuple(lip_per_dim),
                                  solver_workers=d.get("solver_workers", 1))
    return DPOConfig(gamma=gamma, alpha=d["alpha"], lam=d["lam"], model=model, horizon=horizon,
                     epsilon=d["epsilon"], tie_tolerance=d["tie_tolerance"], projection_steps=d["projection_steps"],
                     projection_patience=d["projection_patience"], projection_targets=d["projection_targets"],
                     predict=d.get("predict", False), max_step=d.get("max_step"),
                     projection=d.get("projection", "exact"))


def make_dpo(config: dict, setup: TaskSetup) -> DPO:
    gamma = setup.env.gamma
    horizon = config["dpo"].get("horizon") or (setup.env.horizon if gamma >= 1 else None)
    return DPO(setup.policy, setup.theta0, make_grid(config), dpo_config(config, gamma, horizon), setup.task_model)


def _tuple_rows(matrix):
    """Rows of A as nested tuples; None and the string "estimate" pass through."""
    if matrix is None or isinstance(matrix, str):
        return matrix
    return tuple(tuple(float(v) for v in row) for row in matrix)
