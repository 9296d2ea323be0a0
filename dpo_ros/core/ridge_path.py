"""The projection's regression on one piece of the clipped loss, solved exactly.

On a piece (a fixed set of outputs inside the action box) the loss of Δ is

    f(Δ) = √((C + Σ_d ‖M_d (r_d − Φ Δ_d)‖²) / n) + λ‖Δ‖

with r = Y − ΦW the residuals of the unclipped outputs, M_d the rows whose
output d is inside the box and C the squared errors of the clipped outputs,
which do not move on the piece. f is convex (the norm of an affine map plus a
norm). Where Δ ≠ 0 its gradient vanishes iff

    (Φᵀ M_d Φ + μ I) Δ_d = Φᵀ M_d r_d   for every d,  with  μ = λ √(n q) / ‖Δ‖,

q the squared error: the minimiser is the point of the ridge path Δ(μ) where
h(μ) = μ‖Δ(μ)‖ − λ√(n q(μ)) changes sign, a scalar root search. With the
eigendecomposition Φᵀ M_d Φ = V diag(s) Vᵀ and g = Vᵀ Φᵀ M_d r_d,
Δ_d(μ) = V (g / (s + μ)) and q(μ) = q_LS + Σ g² μ² / (s (s + μ)²), q_LS the
least-squares error (μ = 0) computed from its residual (not as ‖r‖² − Σ g²/s, which
cancels where the fit is nearly exact). The Gram matrices rather than an SVD of
the masked features: the same answer to the precision the loss is compared at,
at a tenth of the time (LAPACK's SVD of a 2000 × 9 stack takes ~2 ms, the
product and eigh ~0.1 ms).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

# Eigenvalues of a Gram matrix below this fraction of its largest are rounding: their directions are dropped.
_RCOND = 1e3 * np.finfo(float).eps


@dataclass(frozen=True)
class Piece:
    """A piece's sufficient statistics: per output d, Φᵀ M_d Φ, Φᵀ M_d r_d, and ‖M r‖² over all outputs."""

    gram: np.ndarray  # (D, m, m)
    moment: np.ndarray  # (D, m)
    squares: float

    @classmethod
    def of(cls, features: np.ndarray, residual: np.ndarray, free: np.ndarray) -> "Piece":
        """``residual`` (n, D) = Y − ΦW, ``free`` (n, D) the outputs inside the box."""
        m, outputs = features.shape[1], free.shape[1]
        gram, moment = np.empty((outputs, m, m)), np.empty((outputs, m))
        for d in range(outputs):  # D is 1 or 2 here: a loop is cheaper than a (D, n, m) mask
            rows, r = features[free[:, d]], residual[free[:, d], d]
            gram[d], moment[d] = rows.T @ rows, rows.T @ r
        r = residual[free]
        return cls(gram, moment, float(r @ r))

    def toggled(self, features: np.ndarray, residual: np.ndarray, sample: int, output: int, now_free: bool):
        """The piece with output ``output`` of ``sample`` freed (or clipped): a rank-one change."""
        sign = 1.0 if now_free else -1.0
        phi, r = features[sample], residual[sample, output]
        gram, moment = self.gram.copy(), self.moment.copy()
        gram[output] += sign * np.outer(phi, phi)
        moment[output] += sign * r * phi
        return Piece(gram, moment, self.squares + sign * r * r)


def solve_piece(features: np.ndarray, residual: np.ndarray, free: np.ndarray, constant: float,
                lam: float) -> np.ndarray:
    """The Δ (m, D) minimising f above: ``residual`` (n, D) = Y − ΦW, ``free`` (n, D) the outputs
    inside the box, ``constant`` the squared error of the others. The least-squares error comes from
    its residual, exact where the fit is."""
    def least_error(least: np.ndarray) -> float:
        fit = (residual - features @ least) * free
        return float(np.vdot(fit, fit))

    return minimise(Piece.of(features, residual, free), constant, lam, len(features), least_error)


def minimise(piece: Piece, constant: float, lam: float, n: int, least_error=None) -> np.ndarray:
    """The Δ (m, D) minimising f on ``piece``. ``least_error(Δ_LS)``: ‖M(r − ΦΔ_LS)‖² from the data; without
    it, ‖M r‖² − Σ g²/s, which cancels to rounding where the fit is nearly exact (fine for a candidate
    that is judged on the true loss afterwards)."""
    outputs, m = piece.moment.shape
    s, v = np.linalg.eigh(piece.gram)
    keep = s > _RCOND * max(float(s.max(initial=0.0)), 0.0)
    g = (np.einsum("dmk,dm->dk", v, piece.moment) * keep).ravel()
    s = np.where(keep, s, 1.0).ravel()  # a dropped direction has g = 0: any positive s leaves it out

    def delta(mu: float) -> np.ndarray:
        return np.einsum("dmk,dk->md", v, (g / (s + mu)).reshape(outputs, m))

    least = delta(0.0)
    if lam == 0:
        return least  # least squares, least norm
    q_zero = constant + piece.squares
    # h(∞) = ‖Φᵀ M r‖ − λ√(n q(0)): not positive iff Δ = 0 is the minimiser (0 is in f's subgradient there).
    if np.sqrt(g @ g) <= lam * np.sqrt(n * q_zero):
        return np.zeros((m, outputs))
    q_least = constant + (least_error(least) if least_error else max(piece.squares - g @ (g / s), 0.0))
    inverse_s = 1.0 / s

    def h(mu: float) -> float:
        # numpy for the vectors, then floats: the same IEEE double operations as numpy's scalars (sqrt
        # correctly rounded in both), without their overhead in the root search's ~16 calls a piece.
        step = g / (s + mu)
        squares = step * step
        norm, weighted = float(squares.sum()), float(squares @ inverse_s)
        return mu * math.sqrt(norm) - lam * math.sqrt(n * (q_least + mu * mu * weighted))

    return delta(_ridge_root(h, float(s.max())))


def _ridge_root(h, scale: float) -> float:
    """The μ ≥ 0 where h changes sign, given that h(μ) > 0 for large μ."""
    high = scale
    while h(high) <= 0:
        high *= 4.0
    low = high
    while h(low) >= 0:  # h < 0 below the root; where none is found the fit is exact as μ → 0
        low /= 4.0
        if low < scale * 1e-300:
            return 0.0
    return brentq(h, low, high, xtol=np.finfo(float).tiny, rtol=4 * np.finfo(float).eps)
