"""Joins the four sensor topics into the 9-value observation, by exact stamp."""
from __future__ import annotations

from typing import Optional

import numpy as np

from sim_bridge.world import observation_from_sensors

SENSOR_KEYS = ("accelerometer", "gyro", "magnetometer", "velocimeter", "compass")
# The Imu message carries two readings; the assembler waits for four messages per step.
MESSAGES = {"imu": ("accelerometer", "gyro"), "magnetic_field": ("magnetometer",), "velocity": ("velocimeter",),
            "goal_compass": ("compass",)}


def readings_of(source: str, msg) -> dict:
    """The sensor readings one message of ``source`` carries (any object with the ROS field names)."""
    vector = lambda v: np.array([v.x, v.y, v.z], dtype=np.float64)  # noqa: E731
    if source == "imu":
        return {"accelerometer": vector(msg.linear_acceleration), "gyro": vector(msg.angular_velocity)}
    if source == "magnetic_field":
        return {"magnetometer": vector(msg.magnetic_field)}
    if source == "velocity":
        return {"velocimeter": vector(msg.vector)}
    if source == "goal_compass":
        return {"compass": vector(msg.vector)[:2]}
    raise KeyError(f"unknown sensor source {source!r}")


class ObservationAssembler:
    """Collects readings per stamp; an observation is complete when every sensor of that stamp arrived.

    Readings of older stamps than a completed one can never complete any more
    and are dropped, so memory stays bounded whatever the message order.
    """

    def __init__(self, max_pending: int = 64) -> None:
        self.pending: dict[int, dict] = {}
        self.max_pending = max_pending
        self.last_completed: Optional[int] = None

    def add(self, source: str, stamp_ns: int, readings: dict) -> Optional[tuple[int, dict]]:
        """Add one message's readings; returns (stamp_ns, all readings) when that stamp is complete."""
        if source not in MESSAGES:
            raise KeyError(f"unknown sensor source {source!r}")
        if self.last_completed is not None and stamp_ns <= self.last_completed:
            return None
        slot = self.pending.setdefault(stamp_ns, {})
        slot.update({key: readings[key] for key in MESSAGES[source]})
        if len(slot) < len(SENSOR_KEYS):
            if len(self.pending) > self.max_pending:
                del self.pending[min(self.pending)]
            return None
        del self.pending[stamp_ns]
        for old in [s for s in self.pending if s < stamp_ns]:
            del self.pending[old]
        self.last_completed = stamp_ns
        return stamp_ns, slot


def observation_or_none(readings: dict) -> tuple[Optional[np.ndarray], str]:
    """The observation, or None with the reason when a reading is NaN/Inf or malformed."""
    try:
        return observation_from_sensors(readings), ""
    except ValueError as err:
        return None, str(err)
