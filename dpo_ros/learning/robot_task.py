"""The robot task as the learner sees it: θ's shape, the action bounds and the factory θ from the robot interface,
the batch shape from the task config. No simulator: the batches come over ROS (or from ``experiments``'
simulated robot, which adds its world to this)."""
from __future__ import annotations

import numpy as np

from ..core import LinearPolicy, TaskModel
from ..interface import InterfaceError, RobotInterface
from ..interface.reward_function import reward_model
from .agent import TaskSetup

MODES = ("episodic", "continuous")


class BatchShape:
    """What DPO asks of a task it does not simulate: the discount and the length of one rollout episode."""
    gamma = 1.0

    def __init__(self, state_dim: int, horizon: int) -> None:
        self.state_dim, self.horizon = state_dim, horizon


def theta0_of(config: dict, robot: RobotInterface) -> np.ndarray:
    """``policy.theta0`` of the task config: ``factory`` (the interface's factory policy) or a matrix."""
    value = config["policy"]["theta0"]
    if value == "factory":
        if robot.factory_theta is None:
            raise InterfaceError(robot.path, "policy.factory", "a factory policy file, as the task config's "
                                 "policy.theta0 is factory", detail="missing")
        return robot.factory_theta
    return robot.check_theta(value, "the task config's policy.theta0")


def interface_setup(config: dict, robot: RobotInterface) -> TaskSetup:
    b = config["batch"]
    if b["mode"] not in MODES:
        raise ValueError(f"batch.mode must be one of {', '.join(MODES)}, got {b['mode']!r}")
    episodes, steps = int(b["episodes"]), int(b["steps"])
    if episodes < 1 or steps < 1:
        raise ValueError(f"batch.episodes and batch.steps must be >= 1, got {episodes}, {steps}")
    episodic = b["mode"] == "episodic"
    policy = LinearPolicy(robot.observation_dim, robot.action_low, robot.action_high)
    return TaskSetup(env=BatchShape(robot.observation_dim, steps if episodic else steps * episodes), policy=policy,
                     theta0=policy.check_theta(theta0_of(config, robot)), task_model=task_model(config, robot),
                     episodes=episodes if episodic else 1, collect=None,
                     returns=lambda rollout: segment_returns(rollout, steps))


def task_model(config: dict, robot: RobotInterface) -> TaskModel:
    """What DPO knows of the robot's reward (``dpo.rewards``): nothing (``cell``: the cell's mean reward; ``own``:
    each sample's own), or the interface's declared reward function of the next state (``model``)."""
    rewards = config["dpo"].get("rewards", "cell")
    if rewards not in ("cell", "own", "model"):
        raise ValueError(f"dpo.rewards must be cell, own or model, got {rewards!r}")
    if rewards == "model":
        return TaskModel(reward_fn=reward_model(robot))
    return TaskModel(own_rewards=rewards == "own")


def segment_returns(rollout, steps: int) -> np.ndarray:
    """Undiscounted return of every ``steps``-long segment (= every episode in episodic mode)."""
    return rollout.rewards.reshape(-1, steps).sum(axis=1)
