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

import numpy as np
from scipy.optimize import brentq

# Eigenvalues of a Gram matrix below this fraction of its largest are rounding: their directions are dropped.
_RCOND = 1e3 * np.finfo(float).eps


def solve_piece(features: np.ndarray, residual: np.ndarray, free: np.ndarray, constant: float,
                lam: float) -> np.ndarray:
    """The Δ (m, D) minimising f above: ``residual`` (n, D) = Y − ΦW, ``free`` (n, D) the outputs
    inside the box, ``constant`` the squared error of the others."""
    n, m = features.shape
    r = residual * free
    gram, moment = np.empty((free.shape[1], m, m)), np.empty((free.shape[1], m))
    for d in range(free.shape[1]):  # D is 1 or 2 here: a loop is cheaper than a (D, n, m) mask
        rows = features[free[:, d]]
        gram[d], moment[d] = rows.T @ rows, rows.T @ r[free[:, d], d]
    s, v = np.linalg.eigh(gram)
    keep = s > _RCOND * max(float(s.max(initial=0.0)), 0.0)
    g = (np.einsum("dmk,dm->dk", v, moment) * keep).ravel()
    s = np.where(keep, s, 1.0).ravel()  # a dropped direction has g = 0: any positive s leaves it out

    def delta(mu: float) -> np.ndarray:
        return np.einsum("dmk,dk->md", v, (g / (s + mu)).reshape(v.shape[0], m))

    least = delta(0.0)
    fit = r - (features @ least) * free
    q_least = float(constant + np.vdot(fit, fit))
    if lam == 0:
        return least  # least squares, least norm
    q_zero = float(constant + np.vdot(r, r))
    # h(∞) = ‖Φᵀ M r‖ − λ√(n q(0)): not positive iff Δ = 0 is the minimiser (0 is in f's subgradient there).
    if np.sqrt(g @ g) <= lam * np.sqrt(n * q_zero):
        return np.zeros((m, free.shape[1]))
    inverse_s = 1.0 / s

    def h(mu: float) -> float:
        step = g / (s + mu)
        squares = step * step
        return mu * np.sqrt(squares.sum()) - lam * np.sqrt(n * (q_least + mu * mu * (squares @ inverse_s)))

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
