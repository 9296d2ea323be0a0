"""A node's last messages reach their readers before it exits.

A transient-local writer's history dies with it: a reader that matches after the
node has gone gets nothing. A node whose run ends soon after it started (a short
shadow run lives about two seconds) could exit before the recorder's reader has
even been discovered, and the bag then held none of its proposals.

A reliable writer also repairs a lost sample only when its periodic heartbeat (Fast DDS: every 3 s)
brings the reader's negative acknowledgement: a writer destroyed sooner takes the repair with it. A
controller cleaned up 2 s after its last policy version had been sent left a bag without that version
(a loaded machine had dropped its first copy). ``flush`` waits for the acknowledgements first.
"""
from __future__ import annotations

import time

from rclpy.duration import Duration

NO_WAIT = Duration(seconds=0)
# More than one heartbeat period (3 s): time for one negative acknowledgement and its repair
FLUSH_TIMEOUT_S = 5.0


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


def flush(publishers, logger, timeout_s: float = FLUSH_TIMEOUT_S, now=time.monotonic) -> list[str]:
    """Wait, ``timeout_s`` at most in all, until every matched reader has acknowledged all each publisher sent.

    Returns the topics still unacknowledged (a reader that is stopped or gone never acknowledges), each warned.
    """
    deadline = now() + timeout_s
    unacknowledged = [p.topic_name for p in publishers
                      if not p.wait_for_all_acked(Duration(seconds=max(0.0, deadline - now())))]
    for topic in unacknowledged:
        logger.warning(f"{topic}: a reader had not acknowledged everything within {timeout_s:g} s; "
                       "it may miss the last messages")
    return unacknowledged
