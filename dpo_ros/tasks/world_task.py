"""A simulated robot as a batch-collecting task: one world, episodes one after another (episodic or continuous).

The world is a single simulation, so episodes run one after another. Episodic
mode resets the world (its own seed sequence: a new start) before each of
``episodes`` episodes of ``steps`` steps. Continuous mode never resets after
the first batch: each batch is one uninterrupted stream of episodes × steps,
what a deployed robot sees; its return is reported per ``steps``-long segment
so both modes are on the same scale. Any world with ``reset() -> obs`` and
``step(action) -> (obs, reward, info)`` and an action box of ±1 fits.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .rollout import Rollout

MODES = ("episodic", "continuous")


def world_settings(env: dict, episodes: int, steps: int) -> dict:
    """The task config's env section as world settings: ``fault_at_iteration`` K (the fault appears with
    batch K, counted from 0) becomes the world's ``fault_from_step`` K · episodes · steps."""
    world = {k: v for k, v in env.items() if k != "fault_at_iteration"}
    iteration = env.get("fault_at_iteration", 0)
    if not isinstance(iteration, int) or isinstance(iteration, bool) or iteration < 0:
        raise ValueError(f"env.fault_at_iteration must be an integer >= 0, got {iteration!r}")
    world["fault_from_step"] = iteration * episodes * steps
    return world


def task_world(config: dict) -> dict:
    """The world settings of a resolved task config (its env section and batch size)."""
    return world_settings(config["env"], config["batch"]["episodes"], config["batch"]["steps"])


class WorldTask:
    """Batches of a world's episodes (or of one continuous stream) under a behaviour; actions clipped to ±1."""

    gamma = 1.0

    def __init__(self, world, state_dim: int, action_dim: int, episodes: int, steps: int,
                 mode: str = "episodic") -> None:
        if mode not in MODES:
            raise ValueError(f"batch.mode must be one of {', '.join(MODES)}, got {mode!r}")
        if episodes < 1 or steps < 1:
            raise ValueError(f"batch.episodes and batch.steps must be >= 1, got {episodes}, {steps}")
        self.world, self.state_dim = world, state_dim
        self.mode, self.steps, self.segments = mode, steps, episodes
        self.action_low, self.action_high = -np.ones(action_dim), np.ones(action_dim)
        self._obs = None

    @property
    def horizon(self) -> int:
        """Length of one rollout episode (the whole stream in continuous mode)."""
        return self.steps if self.mode == "episodic" else self.steps * self.segments

    @property
    def episodes_per_batch(self) -> int:
        return self.segments if self.mode == "episodic" else 1

    def collect(self, behaviour: Callable[[np.ndarray, np.ndarray], np.ndarray], rng=None) -> Rollout:
        """One batch; ``behaviour(states (1, N), episode ids (1,))``. The world's seed sequence is the only
        randomness."""
        n, t_max = self.episodes_per_batch, self.horizon
        states = np.zeros((n, t_max, self.state_dim))
        next_states = np.zeros_like(states)
        raw = np.zeros((n, t_max, len(self.action_low)))
        rewards = np.zeros((n, t_max))
        for e in range(n):
            if self.mode == "episodic" or self._obs is None:
                self._obs = self.world.reset()
            episode = np.array([e])
            for t in range(t_max):
                states[e, t] = self._obs
                raw[e, t] = behaviour(self._obs[None, :], episode)[0]
                self._obs, rewards[e, t], _ = self.world.step(np.clip(raw[e, t], -1.0, 1.0))
                next_states[e, t] = self._obs
        shape = (n, t_max)
        return Rollout(states=states, raw_actions=raw, actions=np.clip(raw, -1.0, 1.0), rewards=rewards,
                       next_states=next_states, terminal=np.zeros(shape, bool), alive=np.ones(shape, bool),
                       failed=np.zeros(n, bool))

    def segment_returns(self, rollout: Rollout) -> np.ndarray:
        """Undiscounted return of every ``steps``-long segment (= every episode in episodic mode)."""
        return rollout.rewards.reshape(-1, self.steps).sum(axis=1)
