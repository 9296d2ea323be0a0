"""A declared reward (the interface's ``reward.function``) computed from the features, vectorised over samples.

The learner's reward model of fictitious samples (``dpo.rewards: model``) is this, both offline and over ROS: it
needs nothing but the interface file, so a robot whose reward is a known function of what it observes gives DPO
that function instead of each cell's mean observed reward. Each is a function of the observation that ends the
step (the next state):

* ``negative_quadratic``: −Σ_i w_i (f_i − target_i)² (``weights``, ``targets``; undeclared weights are 0);
* ``saturated_quadratic``: −min(cap, Σ_i (f_i / scale_i)²) over the features given a ``scale`` (the cart-pole's
  balance reward: bounded, so one fallen pole does not outweigh a batch).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .schema import InterfaceError, RobotInterface


def declared_reward(interface: RobotInterface) -> Callable[[np.ndarray], np.ndarray]:
    """``features (n, observation_dim) -> rewards (n,)`` of the interface's declared reward function."""
    reward = interface.reward
    if reward.function == "negative_quadratic":
        weights, targets = np.asarray(reward.weights, np.float64), np.asarray(reward.targets, np.float64)
        return lambda features: -(((np.asarray(features, np.float64) - targets) ** 2) @ weights)
    if reward.function == "saturated_quadratic":
        # Only the scaled features enter the sum, in their declared order (a fixed order: bit-identical sums).
        columns = np.flatnonzero(np.asarray(reward.scales) > 0)
        scales = np.asarray(reward.scales, np.float64)[columns]
        cap = reward.cap
        return lambda features: -np.minimum(
            cap, ((np.asarray(features, np.float64)[:, columns] / scales) ** 2).sum(axis=1))
    raise InterfaceError(interface.path, "reward.function", "a declared reward function, as the task config's "
                         "dpo.rewards is model", detail="the interface declares a reward topic only")


def reward_model(interface: RobotInterface) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """The declared reward as DPO's ``TaskModel.reward_fn(states, actions, next_states)``."""
    reward = declared_reward(interface)
    return lambda states, actions, next_states: reward(next_states)
