"""Minigolf (thesis §6.1): putt a ball into a hole on a course whose friction grows with distance."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


from ..core import TaskModel
from .episodic import EpisodicTask

GRAVITY = 9.81


@dataclass(frozen=True)
class MinigolfConfig:
    friction_low: float = 0.131
    friction_high: float = 0.19
    s_min: float = 0.0
    s_max: float = 20.0
    action_low: float = 1e-5
    action_high: float = 5.0
    hole_depth: float = 4.0  # a ball stopping within this distance past the hole drops in
    goal_reward: float = 0.0
    failure_reward: float = -100.0
    step_reward: float = -1.0
    horizon: int = 20
    gamma: float = 0.99


class Minigolf(EpisodicTask):
    """Vectorised over a batch of balls; the transition is deterministic, only the start is random."""

    state_dim = 1

    def __init__(self, config: MinigolfConfig | None = None) -> None:
        self.config = config or MinigolfConfig()
        self.action_low = np.array([self.config.action_low])
        self.action_high = np.array([self.config.action_high])

    def friction(self, s: np.ndarray) -> np.ndarray:
        c = self.config
        return c.friction_low + (c.friction_high - c.friction_low) / (c.s_max - c.s_min) * s

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n start distances uniform in (0, s_max]."""
        return (self.config.s_max * (1.0 - rng.random(n))).reshape(n, 1)

    def next_state(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """s' = s − a t + ½ d t² with t = a/d, d = 5/7 · friction(s) · g, i.e. s − a²/(2d)."""
        a = np.clip(actions, self.config.action_low, self.config.action_high)
        decel = 5.0 / 7.0 * self.friction(states) * GRAVITY
        return np.minimum(states - a**2 / (2.0 * decel), self.config.s_max)

    def reward(self, next_states: np.ndarray) -> np.ndarray:
        c = self.config
        s = next_states[..., 0]
        return np.where(s > 0, c.step_reward, np.where(s >= -c.hole_depth, c.goal_reward, c.failure_reward))

    def terminal(self, next_states: np.ndarray) -> np.ndarray:
        return next_states[..., 0] <= 0

    def failed(self, next_states: np.ndarray) -> np.ndarray:
        return next_states[..., 0] < -self.config.hole_depth

    def step(self, states: np.ndarray, actions: np.ndarray):
        """(next_states, rewards, terminal, executed_actions) for a batch of balls."""
        executed = np.clip(actions, self.action_low, self.action_high)
        nxt = self.next_state(states, executed)
        return nxt, self.reward(nxt), self.terminal(nxt), executed

    def task_model(self) -> TaskModel:
        """The reward is a known function of the next state, so DPO can score fictitious samples; it and
        the terminal flag change only at the hole's far edge and at the hole."""
        return TaskModel(reward_fn=lambda s, a, s2: self.reward(s2), terminal_fn=self.terminal,
                         next_state_breaks=(-self.config.hole_depth, 0.0))
