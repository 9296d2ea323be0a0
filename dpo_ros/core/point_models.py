"""δ-MDP estimation from exact fictitious samples: ``delta`` (L_Δ = 0, eq. 4.12) and ``linear`` (eq. 4.17)."""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from . import sorted_counts
from .abstract_mdp import AbstractMDP, CellIndex, TaskModel, fictitious_terminal
from .batch import Batch
from .grid import StateGrid
from .pairs import DEFAULT_CHUNK_PAIRS, count_pairs, merge_counts, rows_at, same_cell_pairs

# next_state(batch, state_sample, action_sample) -> fictitious next states s̃'
FictitiousNext = Callable[[Batch, np.ndarray, np.ndarray], np.ndarray]


def delta_next(batch: Batch, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """L_Δ = 0: the state change of sample j applied in state s_i."""
    return rows_at(batch.states, i) + rows_at(batch.next_states - batch.states, j)


def linear_next(a_matrix: np.ndarray) -> FictitiousNext:
    """Known dynamics matrix A: s̃' = s̃ + (s' − s) + (A − I)(s̃ − s) (eq. 4.17), i.e. A s̃ + (s' − A s).

    The second form costs one addition per pair once A s is computed per sample:
    a matrix product per pair with a 2-wide inner axis dominated the update.
    """
    a_matrix = np.asarray(a_matrix, float)

    def next_state(batch: Batch, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        moved = batch.states @ a_matrix.T
        return rows_at(moved, i) + rows_at(batch.next_states - moved, j)

    return next_state


def estimate_a_matrix(batch: Batch) -> np.ndarray:
    """Least-squares A of s' ≈ A s + B a + c over the batch (the A block of the regression on [s, a, 1]).

    Identifiable only when the actions are not a linear function of the states: under a = θ s the
    regressors are collinear, only A + Bθ is determined, and lstsq returns the least-norm split.
    """
    n, dim = batch.states.shape
    design = np.hstack([batch.states, batch.actions, np.ones((n, 1))])
    coef, *_ = np.linalg.lstsq(design, batch.next_states, rcond=None)
    return coef[:dim].T


def successor_counts(batch: Batch, grid: StateGrid, task: TaskModel, next_state: FictitiousNext,
                     chunk_pairs: int = DEFAULT_CHUNK_PAIRS, by_grid_cell: bool = False,
                     enumerate_pairs: bool = False):
    """Counts of fictitious successors per abstract action, plus summed fictitious rewards.

    Returns (index, rows, cols, counts, reward_sum, n_fictitious); reward_sum is
    None when the task has no reward function. ``cols`` are successor columns
    of the δ-MDP, or with ``by_grid_cell`` flat grid ids (``grid.n_cells`` for
    terminal), which keep apart the unvisited cells the δ-MDP lumps together.
    One-dimensional states under the delta model are counted from sorted states
    (``sorted_counts.py``) unless ``enumerate_pairs`` asks for the Σ k² pairs.
    """
    if next_state is delta_next and not enumerate_pairs and sorted_counts.applies(batch, task):
        return sorted_counts.sorted_successor_counts(batch, grid, task, by_grid_cell)
    index = CellIndex(batch, grid, task.own_rewards)
    n = len(batch)
    rows, cols, counts = [], [], []
    reward_sum = np.zeros(n) if task.reward_fn is not None else None
    rank_to_sample = np.empty(n, np.int64)
    n_cols = grid.n_cells + 1 if by_grid_cell else index.n_cells + 2
    n_fictitious = 0
    for chunk in same_cell_pairs(index.sample_cell, index.sample_cell, chunk_pairs=chunk_pairs):
        i, j = chunk.left, chunk.right
        ns = next_state(batch, i, j)
        terminal = fictitious_terminal(task, batch, j, ns)
        succ = index.outcome_ids(ns, terminal) if by_grid_cell else index.columns(ns, terminal)
        rank_to_sample[chunk.right_rank] = j
        r, c, k = count_pairs(chunk.right_rank, succ, n_cols)
        rows.append(rank_to_sample[r]), cols.append(c), counts.append(k)
        if reward_sum is not None:
            # Sequential in pair order (unlike adding a per-chunk bincount), so a cell split between
            # chunks sums its rewards exactly as in one piece.
            np.add.at(reward_sum, j, task.reward_fn(rows_at(batch.states, i), rows_at(batch.actions, j), ns))
        n_fictitious += len(i)
    rows, cols, counts = merge_counts(np.concatenate(rows), np.concatenate(cols), np.concatenate(counts), n_cols)
    return index, rows, cols, counts, reward_sum, n_fictitious


def build_point_mdp(batch: Batch, grid: StateGrid, task: TaskModel, next_state: FictitiousNext = delta_next,
                    chunk_pairs: int = DEFAULT_CHUNK_PAIRS, enumerate_pairs: bool = False) -> AbstractMDP:
    """Empirical δ-MDP of eq. 4.12 over real and fictitious samples."""
    index, rows, cols, counts, reward_sum, n_fict = successor_counts(batch, grid, task, next_state, chunk_pairs,
                                                                     enumerate_pairs=enumerate_pairs)
    per_action = index.samples_per_cell[index.sample_cell]
    prob = counts / per_action[rows]
    reward = cell_or_sample_reward(index, reward_sum, per_action)
    return AbstractMDP(cell_ids=index.cell_ids, sample_cell=index.sample_cell, reward=reward, rows=rows,
                       cols=cols, prob_low=prob, prob_high=prob, interval=False, n_fictitious=n_fict)


def cell_or_sample_reward(index: CellIndex, reward_sum: Optional[np.ndarray], per_action: np.ndarray) -> np.ndarray:
    if reward_sum is None:
        return index.action_reward
    return reward_sum / per_action
