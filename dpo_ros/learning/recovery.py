"""Recovery: how much of the return a fault took away a learner has won back.

recovery = (R − R_post) / (R_pre − R_post), with R_pre and R_post the starting
policy's return without and with the fault. It is defined only when the fault
measurably changes that return: when the two references are closer than their
combined standard error (a run without a fault, or a harmless one) the ratio is
noise over noise, and what matters is the return against the pre-fault level.
"""
from __future__ import annotations

import math
from typing import Optional


def fault_gap(references: dict) -> tuple[float, float]:
    """(R_pre − R_post, the standard error of that difference; 0 where the references carry none)."""
    gap = references["prefault_return"] - references["postfault_return"]
    ses = [references.get(k, 0.0) for k in ("prefault_se", "postfault_se")]
    return gap, math.sqrt(sum(0.0 if math.isnan(s) else s * s for s in ses))


def recovery(value: float, references: dict) -> tuple[Optional[float], str]:
    """(recovery of ``value``, "") or (None, why it is undefined)."""
    gap, se = fault_gap(references)
    if not gap > se:
        return None, (f"undefined: the fault changes the starting policy's return by {gap:.3g}, not more than the "
                      f"standard error {se:.3g} of that difference; compare the return with the pre-fault "
                      f"{references['prefault_return']:.3f} instead")
    return (value - references["postfault_return"]) / gap, ""


def recovery_text(value: float, references: dict) -> str:
    """A fixed-width recovery for progress lines: the number, or 'n/a' where it is undefined."""
    r, _ = recovery(value, references)
    return "   n/a" if r is None else f"{r:6.2f}"
