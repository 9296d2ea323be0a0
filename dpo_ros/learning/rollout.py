"""``Rollout``: a batch of episodes as per-episode arrays, whoever collected it (a task offline, the ROS wire)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Batch


@dataclass(frozen=True)
class Rollout:
    """Per-episode arrays (E, T, ·); ``alive[e, t]`` is True where step t of episode e happened."""

    states: np.ndarray
    raw_actions: np.ndarray  # what the behaviour policy asked for
    actions: np.ndarray  # what was executed (clipped)
    rewards: np.ndarray
    next_states: np.ndarray
    terminal: np.ndarray
    alive: np.ndarray
    failed: np.ndarray  # (E,) bool

    def discounted_returns(self, gamma: float) -> np.ndarray:
        discount = gamma ** np.arange(self.rewards.shape[1])
        return np.sum(np.where(self.alive, self.rewards, 0.0) * discount, axis=1)

    def to_batch(self) -> Batch:
        e, t = np.nonzero(self.alive)  # row-major: episode by episode, in time order
        return Batch(states=self.states[e, t], actions=self.actions[e, t], rewards=self.rewards[e, t],
                     next_states=self.next_states[e, t], terminal=self.terminal[e, t],
                     episode=e.astype(np.int64), timestep=t.astype(np.int64))
