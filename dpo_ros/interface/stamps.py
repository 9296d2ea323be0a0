"""Control steps as stamps: step k is sim time k · dt, every stamped message of step k carries it."""
from __future__ import annotations


class MalformedMessage(ValueError):
    """Content of a message that no node may act on."""


def step_to_time(step: int, dt_ns: int) -> tuple[int, int]:
    total = int(step) * int(dt_ns)
    return total // 1_000_000_000, total % 1_000_000_000


def time_to_step(sec: int, nanosec: int, dt_ns: int) -> int:
    total = int(sec) * 1_000_000_000 + int(nanosec)
    step, rest = divmod(total, int(dt_ns))
    if rest:
        raise MalformedMessage(f"stamp {sec}.{nanosec:09d} is not on the control-step grid of {dt_ns} ns")
    return step


def stamp_of(msg) -> int:
    """``header.stamp`` of a stamped message, in ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
