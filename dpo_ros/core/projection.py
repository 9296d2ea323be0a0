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
targets are executed, hence in-box, actions. Adam with learning rate α runs a
fixed number of steps from θ — the thesis's gradient-based projection — with a
straight-through gradient at the clip, and the lowest-loss iterate is kept.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pairs import DEFAULT_CHUNK_PAIRS, rows_at, same_cell_pairs


def nearest_in_cell(query: np.ndarray, actions: np.ndarray, sample_cell: np.ndarray, candidates: np.ndarray,
                    chunk_pairs: int = DEFAULT_CHUNK_PAIRS) -> np.ndarray:
    """For every sample i, the index j of the candidate action of i's cell nearest (Euclidean) to
    ``query[i]``; ties in distance go to the lowest j. Every cell must hold a candidate."""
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


def project(features: np.ndarray, targets: np.ndarray, weights: np.ndarray, alpha: float, lam: float,
            steps: int, action_low=-np.inf, action_high=np.inf, patience: int | None = None) -> ProjectionResult:
    """Adam on RMSE(clip(ΦW′) − Y) + λ‖W′ − W‖ from W′ = W; returns the lowest-loss iterate (deterministic).

    Stops after ``steps`` steps, or earlier once ``patience`` steps in a row
    found no lower loss: Adam then only oscillates at the scale of α.
    """
    n = len(features)
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    delta = np.zeros_like(weights)
    first_moment, second_moment = np.zeros_like(delta), np.zeros_like(delta)
    best, rmse0, best_step = None, None, 0
    for t in range(steps + 1):
        residual = np.clip(features @ (weights + delta), action_low, action_high) - targets
        rmse = float(np.sqrt(np.sum(residual * residual) / n))
        norm = float(np.sqrt(np.sum(delta * delta)))
        loss = rmse + lam * norm
        rmse0 = rmse if rmse0 is None else rmse0
        if best is None or loss < best[0]:
            best, best_step = (loss, rmse, delta), t
        if t == steps or (patience is not None and t - best_step >= patience):
            break
        # Straight-through gradient of the clip: a saturated output that misses its target
        # is pulled back as if unclipped; one that meets it has zero residual.
        grad = features.T @ residual / (n * max(rmse, 1e-12))
        if norm > 0:
            grad = grad + (lam / norm) * delta
        first_moment = beta1 * first_moment + (1 - beta1) * grad
        second_moment = beta2 * second_moment + (1 - beta2) * grad * grad
        delta = delta - (alpha / (1 - beta1 ** (t + 1))) * first_moment / (
            np.sqrt(second_moment / (1 - beta2 ** (t + 1))) + eps)
    loss, rmse, delta = best
    return ProjectionResult(weights=weights + delta, rmse_before=rmse0, rmse_after=rmse, loss_after=loss,
                            step_norm=float(np.sqrt(np.sum(delta * delta))))
