"""The controller's acceptance test for a new θ: shape, finite values, bounded step (or an executed θ)."""
from __future__ import annotations

import hashlib
from typing import Iterable, Optional, Sequence, Union

import numpy as np


class ExecutedThetas:
    """The θ of every version a controller ran, kept as SHA-256 digests of their float64 bits.

    A rollback is recognised only when bit-identical, which the digest decides as well as the θ would; a
    digest is 32 bytes where the θ of the robot is 144, so a long deployment's record stays small.
    """

    def __init__(self, thetas: Iterable = ()) -> None:
        self.digests: set[bytes] = set()
        for theta in thetas:
            self.add(theta)

    @staticmethod
    def _digest(theta) -> bytes:
        return hashlib.sha256((np.asarray(theta, dtype=np.float64).ravel() + 0.0).tobytes()).digest()  # -0.0 → 0.0

    def add(self, theta) -> None:
        self.digests.add(self._digest(theta))

    def __contains__(self, theta) -> bool:
        return self._digest(theta) in self.digests

    def __len__(self) -> int:
        return len(self.digests)


def validate_theta(new: Sequence[float], current: np.ndarray, max_step: float,
                   executed: Union[ExecutedThetas, Iterable[np.ndarray]] = ()) -> tuple[Optional[np.ndarray], str]:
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
    known = executed if isinstance(executed, ExecutedThetas) else ExecutedThetas(executed)
    if step > max_step and theta not in known:
        return None, f"theta step {step:.6g} exceeds max_theta_step {max_step:.6g}"
    return theta, ""


def executed_versions(versions: dict, size: int) -> ExecutedThetas:
    """The θ of a run's policy-version record (``RunStore.load_versions``: version -> θ), each of ``size`` values."""
    bad = sorted(v for v, theta in versions.items() if np.asarray(theta, float).size != size)
    if bad:
        raise ValueError(f"policy versions {bad} do not have {size} values")
    return ExecutedThetas(versions.values())
