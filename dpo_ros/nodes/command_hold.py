"""The realtime simulator's zero-order hold: the newest command stays in force, until commands stop coming.

Mobile-base drivers time ``cmd_vel`` out (ros2_control's diff_drive_controller:
``cmd_vel_timeout``, 0.5 s): past ``timeout_s`` wall seconds without a command
the robot is stopped (zero command) instead of driving on the last one forever;
the next command puts the robot back under the controller.
"""
from __future__ import annotations

from typing import Optional

import numpy as np


class CommandHold:
    def __init__(self, timeout_s: float, size: int = 2) -> None:
        self.timeout_s = timeout_s
        self.command, self.step = np.zeros(size), -1
        self.received_at: Optional[float] = None  # no command yet: the robot has not started
        self.stopped = False
        self.timeouts = 0  # times the commands stopped coming for longer than the timeout

    def offer(self, step: int, action: np.ndarray, now: float) -> bool:
        """Put the command for ``step`` in force unless it answers an older step than the one in force."""
        if step < self.step:
            return False  # an older answer arriving late changes nothing
        self.command, self.step, self.received_at, self.stopped = action, step, now, False
        return True

    def current(self, now: float) -> np.ndarray:
        """The command to execute now: the one in force, or zero once it is older than the timeout."""
        if not self.stopped and self.received_at is not None and now - self.received_at > self.timeout_s:
            self.stopped, self.timeouts = True, self.timeouts + 1
        return np.zeros_like(self.command) if self.stopped else self.command

    def silent_for(self, now: float) -> Optional[float]:
        """Seconds since the last command while the robot is stopped for want of one, else None."""
        return now - self.received_at if self.stopped else None
