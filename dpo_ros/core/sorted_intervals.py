"""Interval-model bounds (eqs. 4.20, 4.23–4.24) for one-dimensional states without enumerating pairs.

The box of the fictitious sample (state s_i, action j) is
[c − r, c + r] with c = s_i + Δ_j and r = L_Δ|s_i − s_j|. Over the states of
j's cell in sorted order, split at s_j, both ends move the same way:
- below s_j the lower end fl(c − r) never decreases (c rises, r falls: exact in
  floating point), above s_j the upper end fl(c + r) never decreases (both rise);
- the other end has slope 1 − L_Δ > 0 in real arithmetic, and its computed value
  is within 5u·M of the real one (u the unit roundoff, M bounds |s| + |Δ| + L_Δ·
  the states' spread), so it never decreases in floating point either when
  consecutive distinct states of a cell are more than 10u·M / (1 − L_Δ) apart
  (``GAP_FACTOR`` keeps a margin over that). Batches with closer states, or
  L_Δ ≥ 1, take the pair enumeration.
So both ends' grid coordinates are monotone on each side, and the states whose
box touches the same cells form runs, found by binary search per bin edge, as
in ``sorted_counts.py``; the task's ``next_state_breaks`` give each corner's
reward and terminal flag their own runs. Every quantity is then the same as the
pair enumeration's: lower and upper counts are integers (identical), the
pessimistic reward of a run is its corner reward × its length (identical to the
sequential sum when rewards are whole numbers, Minigolf's, and equal to rounding
otherwise). Each run's two ends are checked to give the same cells.
"""
from __future__ import annotations

import numpy as np

from .abstract_mdp import TaskModel, fictitious_terminal
from .batch import Batch
from .grid import StateGrid
from .pairs import merge_bounds, ranges, unique_keys
from .sorted_counts import constant_on_runs, first_true, runs_between, sorted_cells

GAP_FACTOR = 64.0  # × u·M / (1 − L_Δ): the closest two distinct states of a cell may be (10 is the bound)


def applies(batch: Batch, task: TaskModel, lipschitz: float) -> bool:
    """One state dimension, L_Δ < 1, declared breaks for a reward or terminal function, and no two
    distinct states of a cell closer than the rounding of the box ends could reorder."""
    plain = task.reward_fn is None and task.terminal_fn is None
    if batch.states.shape[1] != 1 or not 0 <= lipschitz < 1 or not (plain or task.next_state_breaks is not None):
        return False
    s, delta = batch.states[:, 0], (batch.next_states - batch.states)[:, 0]
    spread = float(s.max() - s.min())
    scale = float(np.abs(s).max() + np.abs(delta).max()) + lipschitz * spread
    closest = GAP_FACTOR * np.finfo(float).eps / 2 * scale / (1.0 - lipschitz)
    return _closest_distinct_gap(batch.states) > closest


def _closest_distinct_gap(states: np.ndarray) -> float:
    # Over the whole batch rather than per cell: a lower bound of the per-cell gap, and cell-free.
    gaps = np.diff(np.sort(states[:, 0]))
    gaps = gaps[gaps > 0]
    return float(gaps.min()) if len(gaps) else np.inf


def sorted_interval_counts(batch: Batch, grid: StateGrid, task: TaskModel, lipschitz: float):
    """(index, rows, cols, low counts, high counts, reward_sum, n_fictitious) as the pair enumeration of
    ``interval_model`` gives them, from the sorted states of each cell."""
    if not applies(batch, task, lipschitz):
        raise ValueError("sorted interval counting needs one state dimension, lipschitz < 1, states not "
                         "closer than rounding and, with a reward or terminal function, TaskModel.next_state_breaks")
    index, states, delta, lo, hi = sorted_cells(batch, grid, task)
    n, own = len(batch), batch.states[:, 0]

    def ends(p, q):
        """(lower, upper) box ends of state position p and action q, computed as the enumeration does."""
        centre = states[p] + delta[q]
        radius = lipschitz * np.linalg.norm((states[p] - own[q])[:, None], axis=1)
        return centre - radius, centre + radius

    def coord(x):
        return grid.coords(x[:, None])[:, 0]

    actions = np.arange(n)
    split = first_true(lo, hi, lambda p, k: states[p] >= own[k])  # first state at or above the action's own
    cuts, owners = [lo, hi, split], [actions, actions, actions]
    for seg_lo, seg_hi in ((lo, split), (split, hi)):
        q = np.flatnonzero(seg_lo < seg_hi)
        a, b = seg_lo[q], seg_hi[q]
        for side in (0, 1):  # the lower and the upper end of the box
            end = (lambda p, k, side=side, q=q: ends(p, q[k])[side])
            first, last = coord(end(a, np.arange(len(q)))), coord(end(b - 1, np.arange(len(q))))
            steps = last - first
            k_edge = np.repeat(np.arange(len(q)), steps)
            edge = np.repeat(first, steps) + ranges(steps) + 1
            cuts.append(first_true(a[k_edge], b[k_edge], lambda p, k: coord(end(p, k_edge[k])) >= edge[k]))
            owners.append(q[k_edge])
            for t in task.next_state_breaks or ():
                for strictly in (False, True):
                    past = (lambda p, k, t=t: end(p, k) > t) if strictly else (lambda p, k, t=t: end(p, k) >= t)
                    cuts.append(first_true(a, b, past))
                    owners.append(q)
    q, start, length = runs_between(owners, cuts, n)
    run_ends = (start, start + length - 1)
    c_low, c_high = (constant_on_runs(lambda p, side=side: coord(ends(p, q)[side]), run_ends, "box cells")
                     for side in (0, 1))
    terminal = [constant_on_runs(lambda p, side=side: fictitious_terminal(task, batch, q, ends(p, q)[side][:, None]),
                                 run_ends, "terminal_fn") for side in (0, 1)]
    any_terminal, all_terminal = terminal[0] | terminal[1], terminal[0] & terminal[1]
    # The successors of each run: every cell from c_low to c_high unless both corners end the episode, and
    # the sink if one does; unvisited cells share the unknown column, so a run may name it more than once.
    span = (c_high - c_low + 1) * ~all_terminal
    cell_run = np.repeat(np.arange(len(q)), span)
    ids = grid.ids_from_coords((np.repeat(c_low, span) + ranges(span))[:, None])
    sink_run = np.flatnonzero(any_terminal)
    n_cols = index.n_cells + 2
    outcome = unique_keys(np.concatenate([cell_run, sink_run]) * n_cols
                        + np.concatenate([index.columns_of_ids(ids), np.full(len(sink_run), index.n_cells)]))
    o_run, o_col = outcome // n_cols, outcome % n_cols
    single = np.bincount(o_run, minlength=len(q))[o_run] == 1
    entries = (q[o_run], o_col, length[o_run].astype(np.float64))
    rows, cols, low, high = merge_bounds(entries, tuple(x[single] for x in entries), n_cols)
    reward_sum = None
    if task.reward_fn is not None:
        def corner_reward(p):
            return np.minimum(*(np.asarray(task.reward_fn(states[p][:, None], batch.actions[q],
                                                          ends(p, q)[side][:, None])).reshape(-1) for side in (0, 1)))
        reward = constant_on_runs(corner_reward, run_ends, "reward_fn")
        reward_sum = np.bincount(q, weights=reward * length, minlength=n)
    return index, rows, cols, low, high, reward_sum, int(index.samples_per_cell[index.sample_cell].sum())
