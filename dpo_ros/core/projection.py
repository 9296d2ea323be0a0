"""Projection of the piecewise-constant optimum back onto the policy (thesis §4.3.4).

Targets: every sample s in cell X is paired with the optimal action of X
nearest (Euclidean) to the action the policy took in s — so the new policy
changes as little as the optimum allows.

Regression: θ' minimises  RMSE(φ(s)ᵀW(θ') − target) + λ‖θ' − θ‖₂  (Frobenius
norm on θ, RMSE over samples of the Euclidean action error) on the policy's
output before clipping; every target is an executed action, so it lies in the
action box. Adam with learning rate α runs a fixed number of steps from θ — the
thesis's gradient-based projection. The loss is a function of the Gram
matrix ΦᵀΦ only, so each step costs O(m²D), independent of the batch size.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pairs import DEFAULT_CHUNK_PAIRS, same_cell_pairs


def nearest_optimal_targets(actions: np.ndarray, sample_cell: np.ndarray, optimal: np.ndarray,
                            chunk_pairs: int = DEFAULT_CHUNK_PAIRS) -> np.ndarray:
    """Target action per sample; ties in distance go to the lowest sample index."""
    targets = np.empty_like(actions)
    opt_index = np.flatnonzero(optimal)
    for chunk in same_cell_pairs(sample_cell, sample_cell[opt_index], right_index=opt_index,
                                 chunk_pairs=chunk_pairs):
        dist = np.sum((actions[chunk.right] - actions[chunk.left]) ** 2, axis=1)
        best = np.minimum.reduceat(dist, chunk.segment_starts)
        seg_len = np.diff(np.append(chunk.segment_starts, len(dist)))
        is_best = dist == np.repeat(best, seg_len)
        hits = np.flatnonzero(is_best)
        segment_of_hit = np.searchsorted(chunk.segment_starts, hits, side="right") - 1
        first = hits[np.flatnonzero(np.diff(np.append(-1, segment_of_hit)))]
        targets[chunk.left[first]] = actions[chunk.right[first]]
    return targets


@dataclass(frozen=True)
class ProjectionResult:
    weights: np.ndarray
    rmse_before: float
    rmse_after: float
    loss_after: float
    step_norm: float


def project(features: np.ndarray, targets: np.ndarray, weights: np.ndarray, alpha: float, lam: float,
            steps: int) -> ProjectionResult:
    """Adam on RMSE + λ‖ΔW‖ from ΔW = 0; returns the lowest-loss iterate (deterministic)."""
    n = len(features)
    gram = features.T @ features / n
    residual = targets - features @ weights
    cross = features.T @ residual / n
    base = float(np.sum(residual**2) / n)

    def rmse(delta: np.ndarray) -> float:
        mse = np.sum(delta * (gram @ delta)) - 2.0 * np.sum(delta * cross) + base
        return float(np.sqrt(max(mse, 0.0)))

    delta = np.zeros_like(weights)
    first_moment = np.zeros_like(weights)
    second_moment = np.zeros_like(weights)
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    best_delta, best_loss = delta, rmse(delta)
    for t in range(1, steps + 1):
        err = rmse(delta)
        grad = (gram @ delta - cross) / max(err, 1e-12)
        norm = float(np.sqrt(np.sum(delta**2)))
        if norm > 0:
            grad = grad + lam * delta / norm
        first_moment = beta1 * first_moment + (1 - beta1) * grad
        second_moment = beta2 * second_moment + (1 - beta2) * grad**2
        step = alpha * (first_moment / (1 - beta1**t)) / (np.sqrt(second_moment / (1 - beta2**t)) + eps)
        delta = delta - step
        loss = rmse(delta) + lam * float(np.sqrt(np.sum(delta**2)))
        if loss < best_loss:
            best_delta, best_loss = delta, loss
    return ProjectionResult(weights=weights + best_delta, rmse_before=rmse(np.zeros_like(weights)),
                            rmse_after=rmse(best_delta), loss_after=best_loss,
                            step_norm=float(np.sqrt(np.sum(best_delta**2))))
