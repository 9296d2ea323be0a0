"""Deterministic policies that are linear in their parameters: a = clip(φ(s)ᵀ W(θ))."""
from __future__ import annotations

from typing import Sequence

import numpy as np


class _LinearInParameters:
    """Shared mechanics; subclasses define the features and how θ is laid out."""

    theta_shape: tuple[int, ...]

    def __init__(self, action_low: Sequence[float], action_high: Sequence[float]) -> None:
        self.action_low = np.asarray(action_low, float).reshape(-1)
        self.action_high = np.asarray(action_high, float).reshape(-1)
        if self.action_low.shape != self.action_high.shape or np.any(self.action_high < self.action_low):
            raise ValueError("action bounds must have equal length with high >= low")

    @property
    def action_dim(self) -> int:
        return len(self.action_low)

    def features(self, states: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """θ as the (m, D) matrix multiplying the features."""
        raise NotImplementedError

    def theta_from_weights(self, weights: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != self.theta_shape:
            raise ValueError(f"theta must have shape {self.theta_shape}, got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise ValueError("theta contains NaN or Inf")
        return theta

    def raw_action(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """φ(s)ᵀW summed feature by feature in a fixed order.

        A BLAS matmul may round differently depending on how many states it is
        given; the controller acts on one state at a time and must reproduce
        the batched offline computation bit for bit.
        """
        phi, weights = self.features(states), self.weights(theta)
        out = phi[..., 0:1] * weights[0]
        for k in range(1, weights.shape[0]):
            out = out + phi[..., k:k + 1] * weights[k]
        return out

    def act(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, D) clipped to the action box."""
        return np.clip(self.raw_action(theta, states), self.action_low, self.action_high)


class LinearPolicy(_LinearInParameters):
    """a = clip(θ s) with θ ∈ R^{D×N}."""

    def __init__(self, state_dim: int, action_low: Sequence[float], action_high: Sequence[float]) -> None:
        super().__init__(action_low, action_high)
        self.state_dim = int(state_dim)
        self.theta_shape = (self.action_dim, self.state_dim)

    def features(self, states: np.ndarray) -> np.ndarray:
        """(..., N) -> (..., N): the state itself."""
        states = np.asarray(states, float)
        if states.ndim == 0 or states.shape[-1] != self.state_dim:
            raise ValueError(f"states must have {self.state_dim} values in the last axis, got {states.shape}")
        return states

    def weights(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(theta, float).T

    def theta_from_weights(self, weights: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(weights.T)


class RBFPolicy(_LinearInParameters):
    """Scalar action a = clip(Σ_i θ_i exp(−(s − μ_i)² / (2σ_i²))) on a scalar state (eq. 2.20)."""

    def __init__(self, centres: Sequence[float], widths: Sequence[float], action_low: float, action_high: float) -> None:
        super().__init__([action_low], [action_high])
        self.centres = np.asarray(centres, float)
        self.widths = np.asarray(widths, float)
        if self.centres.shape != self.widths.shape or np.any(self.widths <= 0):
            raise ValueError("RBF centres and widths need equal length and positive widths")
        self.theta_shape = (len(self.centres),)

    def features(self, states: np.ndarray) -> np.ndarray:
        """(..., 1) -> (..., m) Gaussian bumps; a 1-D array is n scalar states."""
        s = np.asarray(states, float)
        if s.ndim == 1:
            s = s[:, None]
        if s.ndim == 0 or s.shape[-1] != 1:
            raise ValueError(f"RBFPolicy takes scalar states, shape (..., 1); got {s.shape}")
        return np.exp(-((s - self.centres) ** 2) / (2.0 * self.widths**2))

    def weights(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(theta, float).reshape(-1, 1)

    def theta_from_weights(self, weights: np.ndarray) -> np.ndarray:
        return weights.reshape(-1).copy()
