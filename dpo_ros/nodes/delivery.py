"""A node's last messages reach their readers before it exits.

A transient-local writer's history dies with it: a reader that matches after the
node has gone gets nothing. A node whose run ends soon after it started (a short
shadow run lives about two seconds) could exit before the recorder's reader has
even been discovered, and the bag then held none of its proposals.
"""
from __future__ import annotations

import time

from rclpy.duration import Duration

NO_WAIT = Duration(seconds=0)


class Delivery:
    """Polled until ``done()``: ``readers`` readers have matched ``publisher`` and acknowledged all it sent.

    ``done()`` raises ``TimeoutError`` after ``timeout_s`` — a lost message is an error, never silent.
    """

    def __init__(self, publisher, readers: int, timeout_s: float, now=time.monotonic) -> None:
        self.publisher, self.readers, self.now = publisher, int(readers), now
        self.deadline = now() + timeout_s

    def done(self) -> bool:
        matched = self.publisher.get_subscription_count()
        if matched >= self.readers and self.publisher.wait_for_all_acked(NO_WAIT):
            return True
        if self.now() > self.deadline:
            state = "matched but did not acknowledge every message" if matched >= self.readers else \
                f"matched {matched} of {self.readers} reader(s)"
            raise TimeoutError(f"{self.publisher.topic_name}: {state} in time; what it sent may be lost")
        return False
