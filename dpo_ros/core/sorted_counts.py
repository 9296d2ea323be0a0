"""Delta-model successor counts for one-dimensional states without enumerating pairs.

With one state dimension and the delta model (eq. 4.12) the fictitious
successors of action j are s̃′ = s_i + Δ_j over the states s_i of j's cell.
Floating-point addition, the grid's scaling, floor and clip are all monotone,
so over the cell's states in sorted order the successor's grid coordinate never
decreases: the states landing in each successor cell form one run, found by a
binary search per bin edge — O(k log k) per cell instead of k² pairs. Rewards
and terminal flags come from the task at one representative per run; that is
exact when the task declares the values of s̃′ where they may change
(``TaskModel.next_state_breaks``), each break getting a run of its own for
states landing exactly on it. Counts are identical to the enumeration; reward
sums are count × reward per run, identical to the enumeration's sequential sum
whenever the rewards are whole numbers (Minigolf's are) and equal to rounding
otherwise.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from .abstract_mdp import CellIndex, TaskModel
from .batch import Batch
from .grid import StateGrid
from .pairs import merge_counts, ranges, unique_keys

# Multiple of the unit roundoff bounding how far the smallest state that passes a threshold lies from
# threshold − Δ (a few roundings each of the edge's position, of the subtraction and of s + Δ; 64 for margin).
WINDOW_ROUNDING = 64.0


def applies(batch: Batch, task: TaskModel) -> bool:
    """One state dimension, and a reward/terminal function (if any) whose breaks are declared."""
    plain = task.reward_fn is None and task.terminal_fn is None
    return batch.states.shape[1] == 1 and (plain or task.next_state_breaks is not None)


def first_true(lo: np.ndarray, hi: np.ndarray, predicate: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """Per query q, the smallest p in [lo[q], hi[q]) with predicate(p, q) true (hi[q] if none), for a
    predicate that is monotone (false then true) in p: all queries bisected together, log₂ k rounds."""
    lo, hi = lo.copy(), hi.copy()
    active = np.flatnonzero(lo < hi)
    while len(active):
        mid = (lo[active] + hi[active]) // 2
        true = predicate(mid, active)
        hi[active] = np.where(true, mid, hi[active])
        lo[active] = np.where(true, lo[active], mid + 1)
        active = active[lo[active] < hi[active]]
    return lo


class SortedCells(NamedTuple):
    index: CellIndex
    states: np.ndarray  # (n,) the batch's states sorted by cell, then value
    delta: np.ndarray  # (n,) s′ − s of each sample, as delta_next computes it
    lo: np.ndarray  # (n,) each sample's cell as the positions [lo, hi) of ``states``
    hi: np.ndarray


def sorted_cells(batch: Batch, grid: StateGrid, task: TaskModel) -> SortedCells:
    index = CellIndex(batch, grid, task.own_rewards)
    size = index.samples_per_cell.astype(np.int64)
    lo = (np.cumsum(size) - size)[index.sample_cell]
    return SortedCells(index, batch.states[np.lexsort((batch.states[:, 0], index.sample_cell)), 0],
                       (batch.next_states - batch.states)[:, 0], lo, lo + size[index.sample_cell])


def runs_between(owners: list, cuts: list, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(owner, start, length) of the runs between each owner's consecutive distinct cut positions (0…n)."""
    keys = unique_keys(np.concatenate(owners) * (n + 1) + np.concatenate(cuts))
    q, start = keys // (n + 1), keys % (n + 1)
    run = np.flatnonzero(q[1:] == q[:-1])  # consecutive (distinct, so non-empty) boundaries of one owner
    return q[run], start[run], start[run + 1] - start[run]


def _window(states: np.ndarray, lo: np.ndarray, hi: np.ndarray, below: np.ndarray, above: np.ndarray):
    """Per query q, the positions [left, right) of [lo[q], hi[q]) — a block of ``states`` sorted in
    itself — holding the states in [below[q], above[q]]: one binary search per run of queries on the same
    block, so queries grouped by block take one per block."""
    left, right = np.empty_like(lo), np.empty_like(lo)
    runs = np.flatnonzero(np.diff(lo, prepend=-1))
    for first, last in zip(runs, np.append(runs[1:], len(lo))):
        start, block = lo[first], states[lo[first]:hi[first]]
        left[first:last] = start + np.searchsorted(block, below[first:last], side="left")
        right[first:last] = start + np.searchsorted(block, above[first:last], side="right")
    return left, right


def sorted_successor_counts(batch: Batch, grid: StateGrid, task: TaskModel, by_grid_cell: bool = False):
    """``successor_counts`` of the delta model (same return value) from the sorted states of each cell."""
    if not applies(batch, task):
        raise ValueError("sorted counting needs one state dimension and, with a reward or terminal function, "
                         "TaskModel.next_state_breaks")
    index, states, delta, lo, hi = sorted_cells(batch, grid, task)
    n = len(batch)
    cell = index.sample_cell

    def successor(p, q):
        return states[p] + delta[q]

    def coord(p, q):
        return grid.coords(successor(p, q)[:, None])[:, 0]

    def first_past(q, threshold, slack, predicate):
        """First position of q's cell where s + Δ_q passes ``threshold`` (known within ``slack``), by the
        exact ``predicate``: a window of the states around threshold − Δ_q, bisected (usually 0–1 rounds)."""
        guess = threshold - delta[q]
        slack = WINDOW_ROUNDING * np.finfo(float).eps * (slack + np.abs(threshold) + np.abs(delta[q]) + np.abs(guess))
        left, right = _window(states, lo[q], hi[q], guess - slack - np.finfo(float).tiny,
                              guess + slack + np.finfo(float).tiny)
        return first_true(left, right, predicate)

    # Run boundaries of each action: a bin edge wherever the coordinate steps up, and both sides of each break.
    actions = np.argsort(cell, kind="stable")  # grouped by cell, as _window wants its queries
    first_coord, last_coord = coord(lo[actions], actions), coord(hi[actions] - 1, actions)
    steps = last_coord - first_coord
    q_edge = np.repeat(actions, steps)
    edge = np.repeat(first_coord, steps) + ranges(steps) + 1
    edge_value = grid.low[0] + edge * ((grid.high[0] - grid.low[0]) / grid.bins[0])  # within rounding of the edge
    cuts = [lo[actions], hi[actions], first_past(q_edge, edge_value, abs(grid.low[0]) + abs(grid.high[0]),
                               lambda p, k: coord(p, q_edge[k]) >= edge[k])]
    owners = [actions, actions, q_edge]
    for t in task.next_state_breaks or ():
        for strictly in (False, True):
            past = (lambda p, k: successor(p, actions[k]) > t) if strictly else \
                (lambda p, k: successor(p, actions[k]) >= t)
            cuts.append(first_past(actions, np.full(n, float(t)), 0.0, past))
            owners.append(actions)
    q, start, length = runs_between(owners, cuts, n)
    ends = (start, start + length - 1)
    terminal = batch.terminal[q] if task.terminal_fn is None else constant_on_runs(
        lambda p: task.terminal_fn(successor(p, q)[:, None]), ends, "terminal_fn").astype(bool)
    first = successor(start, q)[:, None]
    succ = index.outcome_ids(first, terminal) if by_grid_cell else index.columns(first, terminal)
    n_cols = grid.n_cells + 1 if by_grid_cell else index.n_cells + 2
    rows, cols, counts = merge_counts(q, succ, length.astype(np.float64), n_cols)
    reward_sum = None
    if task.reward_fn is not None:
        reward = constant_on_runs(lambda p: task.reward_fn(states[p][:, None], batch.actions[q], successor(p, q)[:, None]),
                                  ends, "reward_fn")
        reward_sum = np.bincount(q, weights=reward * length, minlength=n)
    return index, rows, cols, counts, reward_sum, int(index.samples_per_cell[cell].sum())


def constant_on_runs(evaluate, ends, name: str) -> np.ndarray:
    """``evaluate`` at each run's first position, checked against its last: a run across a change of value
    means the declared breaks (or the monotonicity the runs rest on) are wrong, and the counts or rewards
    would silently be too."""
    at_first, at_last = (np.asarray(evaluate(p)).reshape(-1) for p in ends)
    if not np.array_equal(at_first, at_last):
        raise ValueError(f"{name} changes value within a run: TaskModel.next_state_breaks do not cover it")
    return at_first
