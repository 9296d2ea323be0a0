"""The estimated δ-MDP: visited cells, one abstract action per real sample, sparse successors."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .batch import Batch
from .grid import StateGrid

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
TerminalFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TaskModel:
    """What DPO may know about a task besides the samples.

    ``reward_fn(states, actions, next_states)`` evaluates rewards of fictitious
    samples; without it the reward of a cell is the mean observed reward of its
    states, whatever the action (thesis §6.3). ``terminal_fn(next_states)``
    says which fictitious next states end the episode; without it a fictitious
    sample inherits the terminal flag of the real sample it was made from.
    ``next_state_breaks`` (one-dimensional states only): the values of s̃′ at
    which ``reward_fn`` or ``terminal_fn`` may change, both depending on a
    fictitious sample only through s̃′ and constant between consecutive breaks;
    declaring them lets the delta model count without enumerating pairs
    (``sorted_counts.py``).
    """

    reward_fn: Optional[RewardFn] = None
    terminal_fn: Optional[TerminalFn] = None
    # Without reward_fn: the reward of abstract action j is the real sample's own r_j (L_Δ = 0 applied to the
    # reward as to the transition) instead of the mean reward of its cell.
    own_rewards: bool = False
    next_state_breaks: Optional[tuple] = None


@dataclass(frozen=True)
class AbstractMDP:
    """δ-MDP over the K visited cells.

    Abstract action j is the action of real sample j, available in the cell of
    sample j (the restricted action set of §4.3.3). Successor columns are cell
    indices 0..K-1, ``K`` for the absorbing sink and ``K+1`` for every cell no
    sample started in ("unknown", valued at the lowest known value).
    """

    cell_ids: np.ndarray  # (K,) flat grid ids of visited cells, sorted
    sample_cell: np.ndarray  # (n,) index of each sample's cell in cell_ids
    reward: np.ndarray  # (n,) R(X, a_j); a pessimistic (lower) value for interval models
    rows: np.ndarray  # (T,) abstract action of each successor entry, sorted
    cols: np.ndarray  # (T,) successor column
    prob_low: np.ndarray  # (T,)
    prob_high: np.ndarray  # (T,) equal to prob_low for point models
    interval: bool
    n_fictitious: int
    diagnostics: dict = field(default_factory=dict)  # estimator-specific report (e.g. the MLE's)

    @property
    def n_cells(self) -> int:
        return len(self.cell_ids)

    @property
    def sink_col(self) -> int:
        return self.n_cells

    @property
    def unknown_col(self) -> int:
        return self.n_cells + 1

    @property
    def n_actions(self) -> int:
        return len(self.sample_cell)


class CellIndex:
    """Maps states of a batch to visited-cell indices and successor columns."""

    def __init__(self, batch: Batch, grid: StateGrid, own_rewards: bool = False) -> None:
        self.grid = grid
        flat = grid.cells(batch.states)
        self.cell_ids, self.sample_cell = np.unique(flat, return_inverse=True)
        self.samples_per_cell = np.bincount(self.sample_cell, minlength=len(self.cell_ids)).astype(np.float64)
        mean_cell_reward = np.bincount(self.sample_cell, weights=batch.rewards,
                                       minlength=len(self.cell_ids)) / self.samples_per_cell
        # R(X, a_j) without a reward function (TaskModel.own_rewards)
        self.action_reward = batch.rewards.copy() if own_rewards else mean_cell_reward[self.sample_cell]

    @property
    def n_cells(self) -> int:
        return len(self.cell_ids)

    def columns_of_ids(self, flat_ids: np.ndarray) -> np.ndarray:
        """Successor column of grid cells: their index if visited, else the unknown column."""
        pos = np.searchsorted(self.cell_ids, flat_ids)
        pos_clipped = np.minimum(pos, self.n_cells - 1)
        known = self.cell_ids[pos_clipped] == flat_ids
        return np.where(known, pos_clipped, self.n_cells + 1)

    def outcome_ids(self, states: np.ndarray, terminal: np.ndarray) -> np.ndarray:
        """Flat grid ids of successors, visited or not, with ``grid.n_cells`` for terminal ones."""
        return np.where(terminal, self.grid.n_cells, self.grid.cells(states))

    def columns(self, states: np.ndarray, terminal: np.ndarray) -> np.ndarray:
        cols = self.columns_of_ids(self.grid.cells(states))
        if np.any(terminal):
            if not self.grid.has_sink:
                raise ValueError("terminal transitions need a grid with a sink cell (grid.sink: true)")
            cols = np.where(terminal, self.n_cells, cols)
        return cols


def fictitious_terminal(task: TaskModel, batch: Batch, source: np.ndarray, next_states: np.ndarray) -> np.ndarray:
    if task.terminal_fn is not None:
        return np.asarray(task.terminal_fn(next_states), dtype=bool).reshape(len(source))
    return batch.terminal[source]
