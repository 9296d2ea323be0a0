"""Best achievable returns, computed independently of DPO, to say how close a learned policy gets."""
from __future__ import annotations

import numpy as np

from ..tasks.minigolf import Minigolf


def minigolf_optimal_values(env: Minigolf, n_states: int = 4001, n_actions: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon dynamic programming on a fine state grid, over a fine action grid.

    V_h(s) = max_a R(s') + γ V_{h−1}(s') · [s' not terminal], V_0 = 0, with V
    linearly interpolated between grid states. Returns (states, V_H).
    """
    c = env.config
    states = np.linspace(c.s_max / n_states, c.s_max, n_states)
    actions = np.linspace(c.action_low, c.action_high, n_actions)
    nxt = env.next_state(states[:, None], actions[None, :])
    reward = env.reward(nxt[..., None])
    alive = ~env.terminal(nxt[..., None])
    values = np.zeros(n_states)
    for _ in range(env.horizon):
        future = np.interp(np.clip(nxt, states[0], c.s_max), states, values)
        values = np.max(reward + env.gamma * np.where(alive, future, 0.0), axis=1)
    return states, values


def minigolf_optimal_return(env: Minigolf) -> float:
    """Expected optimal return for a start uniform in (0, s_max]."""
    _, values = minigolf_optimal_values(env)
    return float(values.mean())


def robot_policy_return(theta: np.ndarray, world_config: dict, seed: int, episodes: int, steps: int) -> float:
    """Mean undiscounted return of clip(θ s) over ``episodes`` episodes of World(seed)'s reset sequence."""
    from sim_bridge.world import World

    world = World(world_config, seed=seed)
    total = 0.0
    for _ in range(episodes):
        obs = world.reset()
        for _ in range(steps):
            obs, reward, _ = world.step(np.clip(theta @ obs, -1.0, 1.0))
            total += reward
    return total / episodes
