"""Realtime command latency as the simulator sees it: from publishing step k's observation to receiving the
controller's command for step k, in wall time. A command later than one control step means the robot ran a
step on the previous command (zero-order hold)."""
from __future__ import annotations

import numpy as np

UNANSWERED_AFTER = 50  # steps: a published step older than this without a command is counted unanswered


class CommandLatency:
    def __init__(self) -> None:
        self.sent: dict[int, float] = {}
        self.seconds: list[float] = []
        self.unanswered = 0
        self.reported = 0  # samples already covered by an earlier report

    def published(self, step: int, now: float) -> None:
        self.sent.setdefault(step, now)  # a repeated observation keeps its first time
        stale = [k for k in self.sent if k < step - UNANSWERED_AFTER]
        for k in stale:
            del self.sent[k]
        self.unanswered += len(stale)

    def answered(self, step: int, now: float) -> None:
        sent = self.sent.pop(step, None)
        if sent is not None:
            self.seconds.append(now - sent)

    def since_last_report(self) -> np.ndarray:
        recent = np.asarray(self.seconds[self.reported:])
        self.reported = len(self.seconds)
        return recent

    def summary(self) -> str:
        if not self.seconds:
            return "no command answered yet"
        ms = np.asarray(self.seconds) * 1000
        return (f"median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms over "
                f"{ms.size} steps ({self.unanswered} unanswered)")
