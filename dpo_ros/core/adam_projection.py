"""The thesis's gradient projection, Adam on the clipped loss from θ (``dpo.projection: adam``).

Its step budget pulls toward θ beyond λ, which the robot's settings were tuned
with; the bench and the tests also hold the exact ``projection.project``
against it (same loss, same batch, same run)."""
from __future__ import annotations

import numpy as np

from .projection import ProjectionResult


def project_adam(features: np.ndarray, targets: np.ndarray, weights: np.ndarray, alpha: float, lam: float,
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
