"""The nearest candidate action of a sample's cell, for one-dimensional actions, without pairs.

``projection.nearest_in_cell`` compares each query with every candidate of its
cell (Σ k·c pairs). With one action dimension the candidates of a cell sorted by
value make the computed distance fl((a − q)²) non-increasing up to the first
candidate at or above q and non-decreasing from there (fl(a − q) is monotone in
a, squaring monotone in its magnitude). So the candidates at the least distance
are one contiguous range of the sorted order around that position, found by two
binary searches with the exact distance, and the answer is the lowest sample
index in the range: the enumeration's choice (ties to the lowest index), bit for
bit.
"""
from __future__ import annotations

import numpy as np

from .sorted_counts import first_true


def nearest_in_cell_sorted(query: np.ndarray, actions: np.ndarray, sample_cell: np.ndarray,
                           candidates: np.ndarray) -> np.ndarray:
    """``projection.nearest_in_cell`` for actions of one dimension (same arguments, same result)."""
    cand = np.flatnonzero(candidates)
    order = np.lexsort((cand, actions[cand, 0], sample_cell[cand]))
    index, value, cell = cand[order], actions[cand[order], 0], sample_cell[cand[order]]
    n_cells = int(sample_cell.max()) + 1
    block_end = np.searchsorted(cell, np.arange(n_cells), side="right")
    block_start = np.searchsorted(cell, np.arange(n_cells), side="left")
    q = query[:, 0]
    lo, hi = block_start[sample_cell], block_end[sample_cell]
    if np.any(lo == hi):
        raise ValueError("every cell needs a candidate action")
    # First candidate at or above each query: one binary search per cell.
    above = np.empty(len(q), np.int64)
    by_cell = np.argsort(sample_cell, kind="stable")
    runs = np.flatnonzero(np.diff(sample_cell[by_cell], prepend=-1))
    for first, last in zip(runs, np.append(runs[1:], len(q))):
        members, c = by_cell[first:last], sample_cell[by_cell[first]]
        above[members] = block_start[c] + np.searchsorted(value[block_start[c]:block_end[c]], q[members])

    def distance(p, k):
        return (value[p] - q[k]) ** 2

    k_all = np.arange(len(q))
    left = np.where(above > lo, distance(np.maximum(above - 1, lo), k_all), np.inf)
    right = np.where(above < hi, distance(np.minimum(above, hi - 1), k_all), np.inf)
    least = np.minimum(left, right)
    first = first_true(lo, above, lambda p, k: distance(p, k) <= least[k])
    last = first_true(above, hi, lambda p, k: distance(p, k) > least[k])
    # Lowest sample index over each range [first, last): reduceat over interleaved bounds (a sentinel for
    # bounds at the end of the array).
    bounds = np.column_stack([first, last]).ravel()
    return np.minimum.reduceat(np.append(index, 0), bounds)[::2]
