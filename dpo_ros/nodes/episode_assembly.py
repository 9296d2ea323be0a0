"""Turns the learner's buffers (transitions and rewards by control step) into episode records.

Step k's sample is (s_k, a_k, r_k, s_{k+1}): s_k and a_k from transition k,
r_k from the reward message stamped k+1, s_{k+1} from transition k+1 (the
controller answers the final observation of an episode too, so it exists).
A step without both transitions — the controller stopped the robot on invalid
data — is kept for the return but marked not alive, so DPO never learns from it.
"""
from __future__ import annotations

from typing import Optional

import numpy as np


def assemble(transitions: dict, rewards: dict, first_step: int, n_steps: int) -> Optional[dict]:
    """Record of steps first_step … first_step+n_steps−1, or None while any reward is still missing."""
    steps = np.arange(first_step, first_step + n_steps)
    if first_step + n_steps not in rewards or any(int(k) + 1 not in rewards for k in steps):
        return None
    if int(steps[-1]) + 1 not in transitions:
        return None  # the final observation has not arrived yet
    _, last_observation, last_action = transitions[int(steps[-1]) + 1]  # the robot's dimensions
    obs = np.full((n_steps, len(last_observation)), np.nan)
    nxt = np.full_like(obs, np.nan)
    act = np.full((n_steps, len(last_action)), np.nan)
    versions = np.full(n_steps, -1, np.int64)
    alive = np.zeros(n_steps, bool)
    for i, k in enumerate(steps.tolist()):
        if k in transitions:
            versions[i], obs[i], act[i] = transitions[k]
        if k + 1 in transitions:
            nxt[i] = transitions[k + 1][1]
        alive[i] = k in transitions and k + 1 in transitions
    reward = np.array([rewards[int(k) + 1][0] for k in steps], dtype=np.float64)
    return {"steps": steps, "versions": versions, "observations": obs, "actions": act, "rewards": reward,
            "next_observations": nxt, "alive": alive}


def rollout_arrays(records: list[dict]) -> dict:
    """Stack episode records into the (E, T, ·) arrays of tasks.rollout.Rollout."""
    def stack(key):
        return np.stack([r[key] for r in records])

    alive = stack("alive")
    # Dead steps keep finite placeholders: they are masked, but arrays stay NaN-free for Batch checks.
    obs = np.where(alive[..., None], stack("observations"), 0.0)
    return {"states": obs, "raw_actions": np.where(alive[..., None], stack("actions"), 0.0),
            "actions": np.where(alive[..., None], stack("actions"), 0.0), "rewards": stack("rewards"),
            "next_states": np.where(alive[..., None], stack("next_observations"), 0.0),
            "terminal": np.zeros(alive.shape, bool), "alive": alive, "failed": np.zeros(len(records), bool)}
