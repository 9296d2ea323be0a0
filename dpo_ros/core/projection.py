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
    n, (m, d) = len(features), weights.shape
    # Column-stacked ΔW: the loss is a quadratic form in kron(I_D, ΦᵀΦ/n) under a square root.
    hessian = np.kron(np.eye(d), features.T @ features / n)
    residual = targets - features @ weights
    cross = (features.T @ residual / n).T.reshape(-1)
    base = float(np.sum(residual**2) / n)
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    x = np.zeros(m * d)
    first_moment, second_moment = np.zeros_like(x), np.zeros_like(x)
    rmse0 = np.sqrt(base)
    best_x, best_loss, best_rmse = x, rmse0, rmse0
    for t in range(1, steps + 1):
        hx = hessian @ x
        rmse = np.sqrt(max(x @ hx - 2.0 * (cross @ x) + base, 0.0))
        norm = np.sqrt(x @ x)
        loss = rmse + lam * norm
        if loss < best_loss:
            best_x, best_loss, best_rmse = x, loss, rmse
        grad = (hx - cross) / max(rmse, 1e-12)
        if norm > 0:
            grad += (lam / norm) * x
        first_moment = beta1 * first_moment + (1 - beta1) * grad
        second_moment = beta2 * second_moment + (1 - beta2) * grad * grad
        x = x - (alpha / (1 - beta1**t)) * first_moment / (np.sqrt(second_moment / (1 - beta2**t)) + eps)
    hx = hessian @ x
    rmse = np.sqrt(max(x @ hx - 2.0 * (cross @ x) + base, 0.0))
    if rmse + lam * np.sqrt(x @ x) < best_loss:
        best_x, best_loss, best_rmse = x, rmse + lam * np.sqrt(x @ x), rmse
    delta = best_x.reshape(d, m).T
    return ProjectionResult(weights=weights + delta, rmse_before=float(rmse0), rmse_after=float(best_rmse),
                            loss_after=float(best_loss), step_norm=float(np.sqrt(best_x @ best_x)))
