"""Shared builders and brute-force references for the core tests (plain loops, obviously correct)."""
from collections import defaultdict

import numpy as np

from dpo_ros.core import AbstractMDP, Batch


def make_mdp(sample_cell, reward, rows, cols, low, high=None, n_cells=None):
    """A hand-written AbstractMDP; cells are 0..K-1, sink K, unknown K+1."""
    sample_cell = np.asarray(sample_cell, np.int64)
    k = int(sample_cell.max()) + 1 if n_cells is None else n_cells
    low = np.asarray(low, float)
    high = low if high is None else np.asarray(high, float)
    return AbstractMDP(cell_ids=np.arange(k), sample_cell=sample_cell, reward=np.asarray(reward, float),
                       rows=np.asarray(rows, np.int64), cols=np.asarray(cols, np.int64), prob_low=low,
                       prob_high=high, interval=high is not low, n_fictitious=0)


def table(mdp, which="prob_low"):
    """{(abstract action, successor column): probability}."""
    return {(int(r), int(c)): float(p) for r, c, p in zip(mdp.rows, mdp.cols, getattr(mdp, which))}


def brute_force_point_mdp(batch: Batch, grid, task, next_fn=None):
    """Eq. 4.12 by loops: for action j, every state i of j's cell gives one fictitious successor."""
    cells = grid.cells(batch.states)
    visited = sorted(set(cells.tolist()))
    col_of = {c: k for k, c in enumerate(visited)}
    sink, unknown = len(visited), len(visited) + 1
    n = len(batch)
    probs = defaultdict(float)
    rewards = np.zeros(n)
    n_fict = 0
    for j in range(n):
        members = [i for i in range(n) if cells[i] == cells[j]]
        r_sum = 0.0
        for i in members:
            if next_fn is None:
                ns = batch.states[i] + (batch.next_states[j] - batch.states[j])
            else:
                ns = next_fn(batch.states[i], batch.actions[j])
            if task.terminal_fn is not None:
                term = bool(np.asarray(task.terminal_fn(ns[None]))[0])
            else:
                term = bool(batch.terminal[j])
            if term:
                col = sink
            else:
                col = col_of.get(int(grid.cells(ns[None])[0]), unknown)
            probs[(j, col)] += 1.0 / len(members)
            if task.reward_fn is not None:
                r_sum += float(np.asarray(task.reward_fn(batch.states[i][None], batch.actions[j][None], ns[None]))[0])
            n_fict += 1
        if task.reward_fn is not None:
            rewards[j] = r_sum / len(members)
        else:
            rewards[j] = np.mean(batch.rewards[cells == cells[j]])
    return dict(probs), rewards, n_fict, np.array(visited)


def random_batch(rng, n, dim, terminal_rate=0.2, spread=1.2):
    states = rng.uniform(-0.1, spread, size=(n, dim))
    # quantise a little so several samples share cells and boundary values occur
    states = np.round(states * 8) / 8
    deltas = np.round(rng.normal(0, 0.4, size=(n, dim)) * 8) / 8
    actions = rng.uniform(-1, 1, size=(n, 1))
    rewards = np.round(rng.normal(size=n), 3)
    terminal = rng.random(n) < terminal_rate
    return Batch.from_arrays(states, actions, rewards, states + deltas, terminal=terminal)
