"""Regular grid state aggregation (thesis §4.3.1), sparse: only visited cells exist."""
from __future__ import annotations

from typing import Sequence

import numpy as np

_MAX_CELLS = 2**62


class StateGrid:
    """A regular grid over R^N with ``bins[i]`` equal cells along dimension i.

    Bounds are fixed at construction or taken from the first batch passed to
    :meth:`fit` and kept afterwards. A state outside the bounds belongs to the
    nearest edge cell. Cell ids are flat row-major indices; the optional sink
    (absorbing cell for terminal states) has id ``n_cells``.
    """

    def __init__(self, bins: Sequence[int], low: Sequence[float] | None = None,
                 high: Sequence[float] | None = None, sink: bool = False) -> None:
        raw = np.asarray(bins).reshape(-1)
        if raw.size == 0 or not np.all(np.equal(np.mod(raw, 1), 0)):
            raise ValueError(f"grid bins must be whole numbers, got {raw.tolist()}")
        self.bins = raw.astype(np.int64)
        if np.any(self.bins < 1):
            raise ValueError(f"grid bins must be >= 1, got {self.bins.tolist()}")
        if float(np.prod(self.bins.astype(float))) >= _MAX_CELLS:
            raise ValueError(f"grid with bins {self.bins.tolist()} has too many cells for int64 ids")
        self.n_cells = int(np.prod(self.bins))
        self.has_sink = bool(sink)
        self.low: np.ndarray | None = None
        self.high: np.ndarray | None = None
        if (low is None) != (high is None):
            raise ValueError("give both grid low and high bounds, or neither (bounds from the first batch)")
        if low is not None:
            self.set_bounds(np.asarray(low, float), np.asarray(high, float))

    @property
    def ndim(self) -> int:
        return len(self.bins)

    @property
    def sink_id(self) -> int:
        if not self.has_sink:
            raise ValueError("this grid has no sink cell")
        return self.n_cells

    @property
    def fitted(self) -> bool:
        return self.low is not None

    def set_bounds(self, low: np.ndarray, high: np.ndarray) -> None:
        """Fix the bounds (as when a learner restores a run), replacing any from fit()."""
        low, high = low.reshape(-1), high.reshape(-1)
        if low.shape != self.bins.shape or high.shape != self.bins.shape:
            raise ValueError(f"grid bounds need {self.ndim} values each, got {low.shape} and {high.shape}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high >= low)):
            raise ValueError(f"grid bounds must be finite with high >= low, got low={low}, high={high}")
        self.low, self.high = low.copy(), high.copy()
        width = (high - low) / self.bins
        # A dimension with zero extent puts every state into its first cell.
        self._inv_width = np.divide(1.0, width, out=np.zeros_like(width), where=width > 0)
        self._max_coord = (self.bins - 1).astype(float)

    def fit(self, states: np.ndarray) -> "StateGrid":
        """Take unknown bounds from the min/max of ``states``; fixed bounds are kept."""
        if not self.fitted:
            states = np.asarray(states, float)
            self.set_bounds(states.min(axis=0), states.max(axis=0))
        return self

    def coords(self, states: np.ndarray) -> np.ndarray:
        """Integer cell coordinates (n, N), clipped to the grid (nearest edge cell)."""
        if not self.fitted:
            raise RuntimeError("StateGrid has no bounds yet: call fit() with the first batch")
        states = np.asarray(states, float)
        if states.ndim != 2 or states.shape[1] != self.ndim:
            raise ValueError(f"states must have shape (n, {self.ndim}), got {states.shape}")
        # In place, with float bounds: clipping a float array against the int64 bins took 5× longer.
        scaled = states - self.low
        scaled *= self._inv_width
        np.floor(scaled, out=scaled)
        np.clip(scaled, 0.0, self._max_coord, out=scaled)
        return scaled.astype(np.int64)

    def cells(self, states: np.ndarray) -> np.ndarray:
        """Flat cell ids (n,) int64."""
        return self.ids_from_coords(self.coords(states))

    def ids_from_coords(self, coords: np.ndarray) -> np.ndarray:
        return np.ravel_multi_index(tuple(np.asarray(coords, np.int64).T), tuple(self.bins))

    def coords_from_ids(self, ids: np.ndarray) -> np.ndarray:
        return np.stack(np.unravel_index(np.asarray(ids, np.int64), tuple(self.bins)), axis=-1)

    def coord_ranges(self, low_states: np.ndarray, high_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-dimension coordinate ranges [lo, hi] of the cells a box overlaps."""
        return self.coords(low_states), self.coords(high_states)

    def cell_bounds(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the given cells."""
        coords = self.coords_from_ids(ids)
        width = (self.high - self.low) / self.bins
        lower = self.low + coords * width
        return lower, lower + width
