"""Bounded δ-MDP for L_Δ > 0 (eqs. 4.20, 4.23–4.24).

Each fictitious next state is only known to lie in a hyper-rectangle of
half-width L_Δ‖s − s̃‖ around s̃ + Δ(s, a). A fictitious sample whose box lies
in one successor counts toward that successor's lower probability; it counts
toward the upper probability of every successor its box touches.

Reward and termination of a box are taken at its corners: the sink is a
possible successor when any corner is terminal, the grid cells only when not
all corners are, and the reward is the lowest corner reward (risk-averse, exact
for rewards monotone along each axis such as Minigolf's).
"""
from __future__ import annotations

from itertools import product

import numpy as np

from . import sorted_intervals
from .abstract_mdp import AbstractMDP, CellIndex, TaskModel, fictitious_terminal
from .batch import Batch
from .grid import StateGrid
from .pairs import DEFAULT_CHUNK_PAIRS, count_pairs, merge_bounds, rows_at, same_cell_pairs
from .point_models import cell_or_sample_reward, delta_next

MAX_OUTCOMES = 50_000_000


def build_interval_mdp(batch: Batch, grid: StateGrid, task: TaskModel, lipschitz: float,
                       chunk_pairs: int = DEFAULT_CHUNK_PAIRS, enumerate_pairs: bool = False) -> AbstractMDP:
    """One-dimensional batches are counted from sorted states (``sorted_intervals.py``) unless they fall
    outside its conditions or ``enumerate_pairs`` asks for the Σ k² pairs (the tests' and bench's reference)."""
    if lipschitz < 0:
        raise ValueError(f"interval model needs lipschitz >= 0, got {lipschitz}")
    if not enumerate_pairs and sorted_intervals.applies(batch, task, lipschitz):
        counted = sorted_intervals.sorted_interval_counts(batch, grid, task, lipschitz)
    else:
        counted = _pair_counts(batch, grid, task, lipschitz, chunk_pairs)
    index, rows, cols, low, high, reward_sum, n_fictitious = counted
    per_action = index.samples_per_cell[index.sample_cell]
    return AbstractMDP(cell_ids=index.cell_ids, sample_cell=index.sample_cell,
                       reward=cell_or_sample_reward(index, reward_sum, per_action), rows=rows, cols=cols,
                       prob_low=low / per_action[rows], prob_high=high / per_action[rows], interval=True,
                       n_fictitious=n_fictitious)


def _pair_counts(batch: Batch, grid: StateGrid, task: TaskModel, lipschitz: float, chunk_pairs: int):
    """(index, rows, cols, low counts, high counts, reward_sum, n_fictitious) over every same-cell pair."""
    index = CellIndex(batch, grid, task.own_rewards)
    n, n_cols = len(batch), index.n_cells + 2
    low_parts, high_parts = [], []
    reward_sum = np.zeros(n) if task.reward_fn is not None else None
    rank_to_sample = np.empty(n, np.int64)
    n_fictitious = 0
    for chunk in same_cell_pairs(index.sample_cell, index.sample_cell, chunk_pairs=chunk_pairs):
        i, j = chunk.left, chunk.right
        rank_to_sample[chunk.right_rank] = j
        centre = delta_next(batch, i, j)
        radius = lipschitz * np.linalg.norm(rows_at(batch.states, i) - rows_at(batch.states, j), axis=1)[:, None]
        pair, cols, corner_reward = _box_outcomes(batch, grid, index, task, i, j, centre - radius, centre + radius)
        keys = np.unique(pair * n_cols + cols)  # a successor counts once per fictitious sample
        pair, cols = keys // n_cols, keys % n_cols
        single = np.bincount(pair, minlength=len(i))[pair] == 1
        rank = chunk.right_rank[pair]
        high_parts.append(count_pairs(rank, cols, n_cols))
        low_parts.append(count_pairs(rank[single], cols[single], n_cols))
        for part in (high_parts[-1], low_parts[-1]):
            part[0][:] = rank_to_sample[part[0]]
        if reward_sum is not None:
            np.add.at(reward_sum, j, corner_reward)  # sequential: chunking cannot change the sum (point_models)
        n_fictitious += len(i)
    rows, cols, low, high = merge_bounds(tuple(np.concatenate(x) for x in zip(*high_parts)),
                                         tuple(np.concatenate(x) for x in zip(*low_parts)), n_cols)
    return index, rows, cols, low, high, reward_sum, n_fictitious


def _box_outcomes(batch, grid, index, task, i, j, lower, upper):
    """(pair, column) entries for every successor a box may reach, and its pessimistic reward."""
    corners = [np.where(np.array(choice, bool), upper, lower) for choice in product((0, 1), repeat=grid.ndim)]
    terminal = np.stack([fictitious_terminal(task, batch, j, c) for c in corners])
    any_terminal, all_terminal = terminal.any(axis=0), terminal.all(axis=0)
    corner_reward = None
    if task.reward_fn is not None:
        corner_reward = np.min([task.reward_fn(rows_at(batch.states, i), rows_at(batch.actions, j), c) for c in corners], axis=0)
    c_low, c_high = grid.coord_ranges(lower, upper)
    span = c_high - c_low
    n_out = np.prod(span + 1, axis=1) * ~all_terminal + any_terminal
    if n_out.sum() > MAX_OUTCOMES:
        raise ValueError(f"interval boxes touch {int(n_out.sum())} cells; lower lipschitz or use a coarser grid")
    pairs, cols = [np.flatnonzero(any_terminal)], [np.full(int(any_terminal.sum()), index.n_cells)]
    for offset in product(*(range(int(s) + 1) for s in span.max(axis=0))):
        hit = np.flatnonzero(np.all(span >= offset, axis=1) & ~all_terminal)
        pairs.append(hit)
        cols.append(index.columns_of_ids(grid.ids_from_coords(c_low[hit] + np.asarray(offset))))
    return np.concatenate(pairs), np.concatenate(cols), corner_reward
