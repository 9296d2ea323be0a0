"""Vectorised enumeration of same-cell sample pairs.

Every δ-MDP estimator pairs each visited state s̃ of a cell with each action
taken anywhere in that cell; the cost is Σ_cells k², so the pairs are built
with array arithmetic, in bounded chunks, never with a Python loop per sample.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

DEFAULT_CHUNK_PAIRS = 1 << 21


@dataclass(frozen=True)
class PairChunk:
    """Pairs (left[p], right[p]) of sample indices that share a cell.

    Pairs are ordered left-major: all partners of one left sample are
    contiguous, in increasing right-sample order. ``segment_starts`` indexes
    the first pair of each left sample in the chunk.
    """

    left: np.ndarray
    right: np.ndarray
    segment_starts: np.ndarray
    right_rank: np.ndarray  # position of the right sample in cell-sorted order: compact within a chunk


def _groups(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    order = np.argsort(cells, kind="stable")
    uniq, starts, counts = np.unique(cells[order], return_index=True, return_counts=True)
    return order, uniq, np.stack([starts, counts], axis=1)


def same_cell_pairs(left_cells: np.ndarray, right_cells: np.ndarray, left_index: np.ndarray | None = None,
                    right_index: np.ndarray | None = None,
                    chunk_pairs: int = DEFAULT_CHUNK_PAIRS) -> Iterator[PairChunk]:
    """Yield all (l, r) with left_cells[l] == right_cells[r], in chunks of about ``chunk_pairs`` pairs.

    A chunk holds whole left samples, each with all its right partners; a cell
    with more pairs than the budget is split between chunks by its left samples
    (a coarse grid can put thousands of samples in one cell: 7,633² pairs are
    58 M, several GB at once). ``left_index``/``right_index`` map positions to
    sample ids (default: identity). Cells present on the left but absent on the
    right produce no pairs.
    """
    left_index = np.arange(len(left_cells)) if left_index is None else np.asarray(left_index)
    right_index = np.arange(len(right_cells)) if right_index is None else np.asarray(right_index)
    l_order, l_cells, l_groups = _groups(np.asarray(left_cells))
    r_order, r_cells, r_groups = _groups(np.asarray(right_cells))
    common, l_pos, r_pos = np.intersect1d(l_cells, r_cells, assume_unique=True, return_indices=True)
    l_start, l_count = l_groups[l_pos, 0], l_groups[l_pos, 1]
    r_start, r_count = r_groups[r_pos, 0], r_groups[r_pos, 1]
    # Work units: runs of at most `per_unit` left samples of one cell.
    per_unit = np.minimum(l_count, np.maximum(1, chunk_pairs // r_count))
    n_units = -(-l_count // per_unit)
    unit_cell = np.repeat(np.arange(len(common)), n_units)
    unit_rank = ranges(n_units)
    offset = unit_rank * per_unit[unit_cell]
    u_count = np.minimum(per_unit[unit_cell], l_count[unit_cell] - offset)
    u_start, u_r_start, u_r_count = l_start[unit_cell] + offset, r_start[unit_cell], r_count[unit_cell]
    n_pairs = u_count * u_r_count
    cumulative = np.cumsum(n_pairs)
    first = 0
    while first < len(n_pairs):
        # Whole units per chunk, at least one even if it alone exceeds the budget (one left sample's partners).
        budget_end = (cumulative[first - 1] if first else 0) + chunk_pairs
        last = max(first + 1, int(np.searchsorted(cumulative, budget_end, side="right")))
        sl = slice(first, last)
        yield _chunk(l_order, r_order, u_start[sl], u_count[sl], u_r_start[sl], u_r_count[sl], n_pairs[sl],
                     left_index, right_index)
        first = last


def _chunk(l_order, r_order, l_start, l_count, r_start, r_count, n_pairs, left_index, right_index) -> PairChunk:
    # One block per left sample: all right samples of its cell, in order (repeats, no integer division).
    cell = np.repeat(np.arange(len(n_pairs)), l_count)
    left_pos = l_start[cell] + ranges(l_count)
    width = r_count[cell]
    block_start = np.cumsum(width) - width
    right_rank = np.repeat(r_start[cell] - block_start, width) + np.arange(int(width.sum()))
    left = np.repeat(left_index[l_order[left_pos]], width)
    right = right_index[r_order[right_rank]]
    return PairChunk(left=left, right=right, segment_starts=block_start, right_rank=right_rank)


def ranges(lengths: np.ndarray) -> np.ndarray:
    """0..n−1 for each n in ``lengths``, concatenated."""
    return np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)


def rows_at(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """values[index] for the per-pair gathers: np.take along axis 0 is 2-3× faster than fancy
    indexing of (n, d) rows with tens of millions of indices, with identical output."""
    return np.take(values, index, axis=0)


def count_pairs(rows: np.ndarray, cols: np.ndarray, n_cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique (row, col) pairs with their multiplicity, sorted by row then col."""
    keys = rows.astype(np.int64) * n_cols + cols
    lo, hi = (int(keys.min()), int(keys.max())) if len(keys) else (0, -1)
    if hi - lo < 8 * len(keys) + 1024:
        # Dense counting is O(n) when the key range is compact, as it is per cell chunk.
        counts = np.bincount(keys - lo, minlength=hi - lo + 1)
        uniq = np.flatnonzero(counts)
        counts, uniq = counts[uniq], uniq + lo
    else:
        uniq, counts = np.unique(keys, return_counts=True)
    return uniq // n_cols, uniq % n_cols, counts.astype(np.float64)


def merge_counts(rows: np.ndarray, cols: np.ndarray, counts: np.ndarray, n_cols: int):
    """Sum the counts of equal (row, col) entries — a cell split between chunks yields one per chunk —
    and sort by row then col."""
    keys, inverse = unique_keys(rows.astype(np.int64) * n_cols + cols, inverse=True)
    return keys // n_cols, keys % n_cols, np.bincount(inverse, weights=counts, minlength=len(keys))


def unique_keys(keys: np.ndarray, inverse: bool = False):
    """np.unique of int64 keys (sorted), optionally with the inverse, by a sort: numpy 2's np.unique takes
    a hash path for plain integer keys that measured 15× slower on 40 k keys of a Minigolf batch."""
    if inverse:
        order = np.argsort(keys, kind="stable")
        ordered = keys[order]
    else:
        ordered = np.sort(keys)
    new = np.empty(len(ordered), bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    if not inverse:
        return ordered[new]
    position = np.empty(len(keys), np.int64)
    position[order] = np.cumsum(new) - 1
    return ordered[new], position


def merge_bounds(high: tuple, low: tuple, n_cols: int):
    """(rows, cols, low counts, high counts) of an interval model from its (rows, cols, counts) entries for
    the upper bound (every successor a box touches) and the lower one (a subset: boxes inside one successor),
    merged and sorted by row then col; the lower counts are 0 where no box lies inside that successor."""
    rows, cols, high_counts = merge_counts(*high, n_cols)
    low_rows, low_cols, low_counts = merge_counts(*low, n_cols)
    low = np.zeros_like(high_counts)
    low[np.searchsorted(rows * n_cols + cols, low_rows * n_cols + low_cols)] = low_counts
    return rows, cols, low, high_counts
