"""Batched episodes of a vectorised task, padded to the horizon."""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..learning.rollout import Rollout


def rollout(env, behaviour: Callable[[np.ndarray, np.ndarray], np.ndarray], n_episodes: int,
            rng: np.random.Generator) -> Rollout:
    """Run n_episodes in lockstep; ``behaviour(states (E', N), episodes (E',)) -> actions (E', D)``
    for the E' episodes still running (per-episode behaviours such as PGPE's use the ids).

    Finished episodes are not stepped again; their padded entries are zero,
    masked by ``alive``.
    """
    horizon = env.horizon
    state = env.reset(n_episodes, rng)
    dim_a = len(env.action_low)
    shape = (n_episodes, horizon)
    out = {k: np.zeros(shape + (state.shape[1],)) for k in ("states", "next_states")}
    raw = np.zeros(shape + (dim_a,))
    executed = np.zeros(shape + (dim_a,))
    rewards = np.zeros(shape)
    terminal = np.zeros(shape, bool)
    alive = np.zeros(shape, bool)
    failed = np.zeros(n_episodes, bool)
    running = np.ones(n_episodes, bool)
    for t in range(horizon):
        idx = np.flatnonzero(running)
        if len(idx) == 0:
            break
        s = state[idx]
        a = behaviour(s, idx)
        nxt, r, term, a_exec = env.step(s, a)
        out["states"][idx, t], out["next_states"][idx, t] = s, nxt
        raw[idx, t], executed[idx, t], rewards[idx, t], terminal[idx, t], alive[idx, t] = a, a_exec, r, term, True
        failed[idx] |= env.failed(nxt)
        state[idx] = nxt
        running[idx] = ~term
    return Rollout(states=out["states"], raw_actions=raw, actions=executed, rewards=rewards,
                   next_states=out["next_states"], terminal=terminal, alive=alive, failed=failed)
