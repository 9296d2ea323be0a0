"""The controller's acceptance test for a new θ: shape, finite values, bounded step (or an executed θ)."""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


def validate_theta(new: Sequence[float], current: np.ndarray, max_step: float,
                   executed: Sequence[np.ndarray] = ()) -> tuple[Optional[np.ndarray], str]:
    """(θ as the current's shape, "") if acceptable, else (None, reason).

    The step bound limits how far one update moves behaviour into the unknown; a θ bit-identical to one in
    ``executed`` (a version this controller already ran: the learner's guard rolling back) is exempt.
    """
    try:
        values = np.asarray(list(new), dtype=np.float64)
    except (TypeError, ValueError):
        return None, "theta must be a list of numbers"
    if values.size != current.size:
        return None, f"theta must have {current.size} values ({current.shape[0]}×{current.shape[1]}), got {values.size}"
    if not np.all(np.isfinite(values)):
        bad = np.flatnonzero(~np.isfinite(values)).tolist()
        return None, f"theta contains NaN or Inf at indices {bad}"
    theta = values.reshape(current.shape)
    step = float(np.max(np.abs(theta - current)))
    if step > max_step and not any(np.array_equal(theta, known) for known in executed):
        return None, f"theta step {step:.6g} exceeds max_theta_step {max_step:.6g}"
    return theta, ""
