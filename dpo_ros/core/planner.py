"""Value iteration on the δ-MDP (thesis §4.3.3), exact or pessimistic interval (§2.4.1), and the
evaluation of a given cell-level policy by the same backups."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .abstract_mdp import AbstractMDP


@dataclass(frozen=True)
class PlanResult:
    values: np.ndarray  # (K,) V(X); the pessimistic lower value for interval models
    q: np.ndarray  # (n,) Q(X(j), a_j)
    optimal: np.ndarray  # (n,) bool: a_j is within the tie tolerance of the best action of its cell
    sweeps: int
    converged: bool


class _CellMax:
    """max over the actions of each cell, via one stable sort done once."""

    def __init__(self, sample_cell: np.ndarray, n_cells: int) -> None:
        self.order = np.argsort(sample_cell, kind="stable")
        self.starts = np.searchsorted(sample_cell[self.order], np.arange(n_cells))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        return np.maximum.reduceat(q[self.order], self.starts)


def pessimistic_probabilities(mdp: AbstractMDP, successor_values: np.ndarray) -> np.ndarray:
    """The member of the interval set that puts most mass on the worst successors (eq. 2.29).

    Successors are visited in increasing value; each gets its upper bound
    until the lower bounds of the rest exhaust the remaining mass. Ties in
    value are ordered by column, so the result is deterministic.
    """
    order = np.lexsort((mdp.cols, successor_values[mdp.cols], mdp.rows))
    rows, low, high = mdp.rows[order], mdp.prob_low[order], mdp.prob_high[order]
    slack_total = 1.0 - np.bincount(rows, weights=low, minlength=mdp.n_actions)
    room = high - low
    before = np.cumsum(room) - room
    row_start = np.searchsorted(rows, rows, side="left")
    before = before - before[row_start]
    extra = np.clip(slack_total[rows] - before, 0.0, room)
    prob = np.empty_like(low)
    prob[order] = low + extra
    return prob


def _backups(mdp: AbstractMDP, gamma: float, epsilon: float, horizon: Optional[int], max_sweeps: int,
             cell_value) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Bellman backups from V = 0 with V(X) = cell_value(Q); returns (V, Q, sweeps, converged).

    With ``horizon`` exactly that many backups (finite horizon, needed for γ = 1), otherwise until the
    max-norm change is below ``epsilon`` (eq. 4.13). The sink is absorbing with value 0; all unknown cells
    are absorbing at the lowest known value; interval models take the pessimistic member each sweep.
    """
    if not 0 < gamma <= 1:
        raise ValueError(f"gamma must be in (0, 1], got {gamma}")
    if horizon is None and gamma >= 1:
        raise ValueError("gamma = 1 needs a finite planning horizon")
    k = mdp.n_cells
    values = np.zeros(k)
    successor = np.zeros(k + 2)
    prob = mdp.prob_low
    limit = horizon if horizon is not None else max_sweeps
    converged = horizon is not None
    sweeps = 0
    q = mdp.reward.copy()
    for sweeps in range(1, limit + 1):
        successor[:k] = values
        successor[k + 1] = values.min()
        if mdp.interval:
            prob = pessimistic_probabilities(mdp, successor)
        q = mdp.reward + gamma * np.bincount(mdp.rows, weights=prob * successor[mdp.cols], minlength=mdp.n_actions)
        new_values = cell_value(q)
        change = np.max(np.abs(new_values - values))
        values = new_values
        if horizon is None and change < epsilon:
            converged = True
            break
    return values, q, sweeps, converged


def plan(mdp: AbstractMDP, gamma: float, epsilon: float, tie_tolerance: float, horizon: Optional[int] = None,
         max_sweeps: int = 100_000) -> PlanResult:
    """Solve the δ-MDP restricted to the actions seen in each cell (V(X) = max of its actions' Q)."""
    values, q, sweeps, converged = _backups(mdp, gamma, epsilon, horizon, max_sweeps,
                                            _CellMax(mdp.sample_cell, mdp.n_cells))
    optimal = q >= values[mdp.sample_cell] - tie_tolerance
    return PlanResult(values=values, q=q, optimal=optimal, sweeps=sweeps, converged=converged)


def evaluate_policy(mdp: AbstractMDP, action_weights: np.ndarray, gamma: float, epsilon: float,
                    horizon: Optional[int] = None, max_sweeps: int = 100_000) -> np.ndarray:
    """V(X) of the cell-level policy that takes abstract action j with probability ``action_weights[j]``
    in X(j) (weights summing to 1 in every cell), by the same backups as ``plan``."""
    k = mdp.n_cells

    def cell_mean(q: np.ndarray) -> np.ndarray:
        return np.bincount(mdp.sample_cell, weights=action_weights * q, minlength=k)

    return _backups(mdp, gamma, epsilon, horizon, max_sweeps, cell_mean)[0]
