"""The sample batch every DPO component consumes."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Batch:
    """Transitions (s, a, r, s') collected by one policy version.

    Rows are in collection order; ``episode`` and ``timestep`` say where each
    transition sits, so discounted returns can be recomputed from the batch.
    """

    states: np.ndarray  # (n, N)
    actions: np.ndarray  # (n, D), as executed (after clipping)
    rewards: np.ndarray  # (n,)
    next_states: np.ndarray  # (n, N)
    terminal: np.ndarray  # (n,) bool: s' ended the episode (not a horizon cut)
    episode: np.ndarray  # (n,) int64
    timestep: np.ndarray  # (n,) int64

    def __post_init__(self) -> None:
        n = len(self.rewards)
        for name in ("states", "actions", "next_states"):
            value = getattr(self, name)
            if value.ndim != 2 or value.shape[0] != n:
                raise ValueError(f"Batch.{name} must have shape (n, ·) with n={n}, got {value.shape}")
        if self.next_states.shape != self.states.shape:
            raise ValueError(f"Batch.next_states shape {self.next_states.shape} != states shape {self.states.shape}")
        for name in ("rewards", "terminal", "episode", "timestep"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"Batch.{name} must have shape ({n},), got {getattr(self, name).shape}")
        for name in ("states", "actions", "rewards", "next_states"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"Batch.{name} contains NaN or Inf")
        if n == 0:
            raise ValueError("Batch is empty")

    @classmethod
    def from_arrays(cls, states, actions, rewards, next_states, terminal=None, episode=None, timestep=None) -> "Batch":
        """Build a batch with float64/bool/int64 dtypes; missing bookkeeping defaults to one episode."""
        states = np.asarray(states, dtype=np.float64)
        n = states.shape[0]
        return cls(
            states=states,
            actions=np.asarray(actions, dtype=np.float64).reshape(n, -1),
            rewards=np.asarray(rewards, dtype=np.float64).reshape(n),
            next_states=np.asarray(next_states, dtype=np.float64),
            terminal=np.zeros(n, bool) if terminal is None else np.asarray(terminal, dtype=bool).reshape(n),
            episode=np.zeros(n, np.int64) if episode is None else np.asarray(episode, dtype=np.int64).reshape(n),
            timestep=np.arange(n, dtype=np.int64) if timestep is None else np.asarray(timestep, dtype=np.int64).reshape(n),
        )

    def __len__(self) -> int:
        return len(self.rewards)
