"""Projection of the piecewise-constant optimum back onto the policy (thesis §4.3.4).

Targets: every sample s in cell X is paired with the optimal action of X
nearest (Euclidean) to the action the policy took in s — so the new policy
changes as little as the optimum allows.

Shifted targets (``dpo.projection_targets: shifted``): the nearest optimal
action plus the sample's own deviation from its cell's mean action,
t(s) + π(s) − π̄_X, clipped to the action box. The δ-MDP decides one action
per cell, not how the policy should vary inside a cell; the thesis's targets
are constant in a cell, so regressing them also pulls the policy's within-cell
variation to zero — a penalty on every gain the grid resolves, proportional to
the within-cell spread of the states (regression dilution of a staircase).
The learner then settles where that shrinkage balances the improvement: on
the 9 × 9 Double Integrator at θ ≈ [−0.55, −1.23] instead of near the best
linear [−0.80, −1.72] (docs/stochastic.md). Shifted targets move each cell's
mean action to the δ-MDP's choice and keep the policy's shape inside the cell,
so a policy whose cell means are optimal is a fixed point — also for the
gains on inputs the grid does not resolve, which targets defined by cell
means alone would leave free.

Regression: θ' minimises  RMSE(clip(φ(s)ᵀW(θ')) − target) + λ‖θ' − θ‖₂
(Frobenius norm on θ, RMSE over samples of the Euclidean action error) on the
clipped action the robot would execute: a saturated controller (a turn gain of
16 on a ±1 actuator) must not be dragged to the linear range just because its
targets are executed, hence in-box, actions. The loss is known in closed form
up to the clip: on each piece (the set of outputs inside the box fixed) it is
convex with an exact minimiser on the ridge path (ridge_path.py), so ``project``
descends over pieces (``project`` below). It replaced Adam with learning rate
α from θ (the thesis's gradient-based projection, bench/adam_projection.py),
which it matches or beats on every recorded batch in less time
(``python -m dpo_ros.bench update``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pairs import DEFAULT_CHUNK_PAIRS, rows_at, same_cell_pairs
from .ridge_path import Piece, minimise, solve_piece
from .sorted_nearest import nearest_in_cell_sorted

# A descent that has not settled after this many pieces keeps its lowest point so far.
MAX_PIECES = 50
# Step halvings toward a piece's minimiser before that point counts as a (local) minimum: 2⁻⁴⁰ of a step.
HALVINGS = 40
# Neighbouring pieces tried at a local minimum: the outputs nearest their bounds, toggled one at a time.
NEIGHBOURS = 4


def nearest_in_cell(query: np.ndarray, actions: np.ndarray, sample_cell: np.ndarray, candidates: np.ndarray,
                    chunk_pairs: int = DEFAULT_CHUNK_PAIRS, enumerate_pairs: bool = False) -> np.ndarray:
    """For every sample i, the index j of the candidate action of i's cell nearest (Euclidean) to
    ``query[i]``; ties in distance go to the lowest j. Every cell must hold a candidate. One-dimensional
    actions are searched in sorted order (``sorted_nearest.py``, the same answer) unless ``enumerate_pairs``."""
    if actions.shape[1] == 1 and not enumerate_pairs:
        return nearest_in_cell_sorted(query, actions, sample_cell, candidates)
    chosen = np.empty(len(query), dtype=np.int64)
    cand_index = np.flatnonzero(candidates)
    for chunk in same_cell_pairs(sample_cell, sample_cell[cand_index], right_index=cand_index,
                                 chunk_pairs=chunk_pairs):
        dist = np.sum((rows_at(actions, chunk.right) - rows_at(query, chunk.left)) ** 2, axis=1)
        best = np.minimum.reduceat(dist, chunk.segment_starts)
        seg_len = np.diff(np.append(chunk.segment_starts, len(dist)))
        is_best = dist == np.repeat(best, seg_len)
        hits = np.flatnonzero(is_best)
        segment_of_hit = np.searchsorted(chunk.segment_starts, hits, side="right") - 1
        first = hits[np.flatnonzero(np.diff(np.append(-1, segment_of_hit)))]
        chosen[chunk.left[first]] = chunk.right[first]
    return chosen


def nearest_optimal_targets(actions: np.ndarray, sample_cell: np.ndarray, optimal: np.ndarray,
                            chunk_pairs: int = DEFAULT_CHUNK_PAIRS) -> np.ndarray:
    """Target action per sample: the optimal action of its cell nearest to its own; ties to the lowest index."""
    return actions[nearest_in_cell(actions, actions, sample_cell, optimal, chunk_pairs)]


def shifted_targets(targets: np.ndarray, actions: np.ndarray, sample_cell: np.ndarray, action_low=-np.inf,
                    action_high=np.inf) -> np.ndarray:
    """targets + actions − (mean action of the sample's cell), clipped to the action box."""
    size = np.bincount(sample_cell).astype(np.float64)
    mean = np.stack([np.bincount(sample_cell, weights=actions[:, d]) for d in range(actions.shape[1])],
                    axis=1) / size[:, None]
    return np.clip(targets + actions - mean[sample_cell], action_low, action_high)


@dataclass(frozen=True)
class ProjectionResult:
    weights: np.ndarray
    rmse_before: float
    rmse_after: float
    loss_after: float
    step_norm: float
    pieces: int = 0  # pieces of the clipped loss solved (ridge_path.solve_piece calls)


def clipped_loss(features: np.ndarray, targets: np.ndarray, weights: np.ndarray, delta: np.ndarray, lam: float,
                 action_low=-np.inf, action_high=np.inf) -> tuple[float, float]:
    """(RMSE(clip(Φ(W + Δ)) − Y) + λ‖Δ‖, the RMSE): the projection's objective."""
    residual = _clip(features @ (weights + delta), action_low, action_high) - targets
    rmse = float(np.sqrt(np.sum(residual * residual) / len(features)))
    return rmse + lam * float(np.sqrt(np.sum(delta * delta))), rmse


def project(features: np.ndarray, targets: np.ndarray, weights: np.ndarray, lam: float, action_low=-np.inf,
            action_high=np.inf, max_pieces: int = MAX_PIECES) -> ProjectionResult:
    """W′ minimising RMSE(clip(ΦW′) − Y) + λ‖W′ − W‖, by descent over the pieces of the clipped loss.

    On a piece (the set of outputs inside the box fixed) the loss is convex and its minimiser exact
    (``ridge_path.solve_piece``). From a start, each step solves the current piece and moves toward its
    minimiser, halving the step until the true loss is lower (the piece's model equals the loss near the
    current point, so a lower loss exists unless that point is the piece's minimiser); it stops when no
    step lowers the loss; at such a local minimum it tries the neighbouring pieces (NEIGHBOURS). Two
    starts, both descended: W itself, and the minimiser with nothing clipped (the regression's closed
    form when no action is clipped; where outputs saturate, the point a straight-through gradient heads
    for). The lower end point is returned; ties keep W's. Deterministic.
    """
    memo = _Memo()

    def loss(delta):
        # One layout for every Δ: the key is its bytes, which do not say the layout, and a sum's rounding
        # follows the layout (the piece solves return column-major Δ, the start W's is row-major)
        delta = np.ascontiguousarray(delta)
        return memo(("loss", delta.tobytes()),
                    lambda: clipped_loss(features, targets, weights, delta, lam, action_low, action_high))

    residual = targets - features @ weights
    best, pieces = None, 1
    unclipped = solve_piece(features, residual, np.ones(residual.shape, bool), 0.0, lam)
    for start in (np.zeros_like(weights), unclipped):
        delta, value, used = _descend(features, targets, weights, residual, start, loss(start), lam, action_low,
                                      action_high, max_pieces, loss, memo)
        pieces += used
        if best is None or value[0] < best[1][0]:
            best = (delta, value)
    delta, (loss_after, rmse_after) = best
    delta = np.ascontiguousarray(delta)
    return ProjectionResult(weights=weights + delta, rmse_before=loss(np.zeros_like(weights))[1],
                            rmse_after=rmse_after, loss_after=loss_after,
                            step_norm=float(np.sqrt(np.sum(delta * delta))), pieces=pieces)


class _Memo:
    """Results of one projection's pure computations by their exact inputs: the two descents often reach
    the same piece and the same local minimum, and then repeat its solves, neighbours and losses
    (on the recorded Minigolf batches 6 of 11 and 6 of 14 solves). A repeat returns the very result."""

    def __init__(self) -> None:
        self.results = {}

    def __call__(self, key, compute):
        if key not in self.results:
            self.results[key] = compute()
        return self.results[key]


def _descend(features, targets, weights, residual, delta, value, lam, action_low, action_high, max_pieces, loss,
             memo: _Memo):
    """(Δ, its (loss, RMSE), pieces solved) of the descent from ``delta`` of loss ``value``; pieces count
    whether or not ``memo`` held their solution."""
    def piece(delta):
        raw = features @ (weights + delta)
        free = (raw > action_low) & (raw < action_high)
        return raw, free, _clipped_error(raw, free, targets, action_low, action_high)

    raw, free, constant = piece(delta)
    used = 0
    while used < max_pieces:
        used += 1
        step = memo(("piece", free.tobytes(), constant),
                    lambda: solve_piece(features, residual, free, constant, lam)) - delta
        for halving in range(HALVINGS):
            trial = loss(delta + step)
            if trial[0] < value[0]:
                break
            step = step / 2
        else:
            halving = None  # no lower point toward the piece's minimiser: a local minimum
        if halving is not None:
            delta, value = delta + step, trial
            previous, (raw, free, constant) = free, piece(delta)
            if halving > 0 or not np.array_equal(free, previous):
                continue
        # A local minimum (the minimiser of its own piece, or no descent toward it). The clip makes the
        # loss non-convex: a neighbouring piece, one output nearer its bound toggled, can hold a lower one.
        better, mask = None, free.tobytes()
        current = lambda: memo(("statistics", mask), lambda: Piece.of(features, residual, free))
        squared_error = (_clip(raw, action_low, action_high) - targets) ** 2
        for entry in _nearest_bound(raw, action_low, action_high):
            sample, output = np.unravel_index(entry, raw.shape)
            now_free = not free[sample, output]
            # A rank-one change of the piece; the output's clipped error leaves the constant when freed.
            error = squared_error[sample, output]
            toggled_constant = constant - error if now_free else constant + error
            candidate = memo(("neighbour", mask, int(entry), toggled_constant),
                             lambda: minimise(current().toggled(features, residual, sample, output, now_free),
                                              toggled_constant, lam, len(features)))
            used += 1
            trial = loss(candidate)
            if trial[0] < value[0] and (better is None or trial[0] < better[1][0]):
                better = (candidate, trial)
        if better is None:
            break
        delta, value = better
        raw, free, constant = piece(delta)
    return delta, value, used


def _nearest_bound(raw, action_low, action_high) -> np.ndarray:
    """Flat indices of the NEIGHBOURS outputs nearest a bound, nearest first (ties: lower index)."""
    gap = np.minimum(np.abs(raw - action_low), np.abs(raw - action_high)).ravel()
    if len(gap) > NEIGHBOURS:
        few = np.argpartition(gap, NEIGHBOURS - 1)[:NEIGHBOURS]
        return few[np.lexsort((few, gap[few]))]
    return np.argsort(gap, kind="stable")


def _clipped_error(raw, free, targets, action_low, action_high) -> float:
    """Squared error of the outputs outside ``free``, at their clipped values."""
    return float(np.sum(np.where(free, 0.0, _clip(raw, action_low, action_high) - targets) ** 2))


def _clip(values, low, high):
    """np.clip's definition, minimum(maximum(values, low), high), without its wrapper's cost (≈ 10 µs a
    call, ~30 calls an update)."""
    return np.minimum(np.maximum(values, low), high)
