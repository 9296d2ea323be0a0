"""Double Integrator (thesis §6.2): a unit mass on a line pushed towards the origin, with Gaussian noise.

s = (position, velocity), s' = clip(A s + B a + ε) with A = [[1, τ], [0, 1]],
B = [0, τ/m]ᵀ, ε ~ N(0, ν² I); states and actions are clipped to [−1, 1].
Reward −(sᵀQs + r a²) of the *current* state s and the *executed* action a
(eq. 6.3 writes R(s) with the action of that step). No terminal states.

Stochastic tasks draw their noise from the generator they were last reset
with: ``step(states, actions)`` keeps the signature of the deterministic
tasks, and one seed still fixes a whole rollout.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


from ..core import TaskModel
from .episodic import EpisodicTask


@dataclass(frozen=True)
class DoubleIntegratorConfig:
    tau: float = 1.0
    mass: float = 1.0
    noise_std: float = 0.1
    q: tuple = (1.0, 0.0)  # diagonal of Q
    r: float = 0.1
    bound: float = 1.0  # states and actions live in [−bound, bound]
    horizon: int = 20
    gamma: float = 0.95

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", tuple(float(v) for v in self.q))  # YAML gives a list; configs compare equal


class DoubleIntegrator(EpisodicTask):
    state_dim = 2

    def __init__(self, config: DoubleIntegratorConfig | None = None) -> None:
        self.config = config or DoubleIntegratorConfig()
        c = self.config
        self.a_matrix = np.array([[1.0, c.tau], [0.0, 1.0]])
        self.b_matrix = np.array([[0.0], [c.tau / c.mass]])
        self.q_diag = np.asarray(c.q, float).reshape(2)
        self.action_low = np.array([-c.bound])
        self.action_high = np.array([c.bound])
        self._rng: Optional[np.random.Generator] = None

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n start states uniform in [−bound, bound]²; ``rng`` also drives the noise of later steps."""
        self._rng = rng
        return self.config.bound * (2.0 * rng.random((n, 2)) - 1.0)

    def mean_next_state(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """A s + B a, before noise and clipping."""
        return states @ self.a_matrix.T + actions @ self.b_matrix.T

    def reward(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        # einsum, not matmul: DPO scores millions of fictitious pairs, and a 2-wide matmul is slow
        return -(np.einsum("...i,i->...", states * states, self.q_diag)
                 + self.config.r * np.einsum("...i,...i->...", actions, actions))

    def step(self, states: np.ndarray, actions: np.ndarray):
        """(next_states, rewards, terminal, executed_actions) for a batch of masses."""
        if self._rng is None:
            raise RuntimeError("DoubleIntegrator.step before reset(n, rng): the noise has no generator")
        bound = self.config.bound
        executed = np.clip(actions, self.action_low, self.action_high)
        noise = self.config.noise_std * self._rng.standard_normal(states.shape)
        nxt = np.clip(self.mean_next_state(states, executed) + noise, -bound, bound)
        return nxt, self.reward(states, executed), np.zeros(len(states), bool), executed

    def failed(self, next_states: np.ndarray) -> np.ndarray:
        return np.zeros(len(next_states), bool)

    def task_model(self) -> TaskModel:
        """Known reward of a fictitious sample (s̃, a); nothing is terminal."""
        return TaskModel(reward_fn=lambda s, a, s2: self.reward(s, a),
                         terminal_fn=lambda s2: np.zeros(len(s2), bool))
