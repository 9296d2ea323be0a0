"""The learner's buffers of what the wire delivered, by control step, and the records cut from them.

Transitions (step, policy version, observation, action) come from the
controller, rewards (stamped with the step they end, with the episode or
segment index and the step within it) from the simulator. Both topics keep a
transient-local history, so a restarted learner is sent what it missed and
the buffers fill in any order; a record is cut only once it is complete.
"""
from __future__ import annotations

from typing import Optional

from .episode_assembly import assemble


class StepBuffers:
    def __init__(self) -> None:
        self.transitions: dict[int, tuple] = {}
        self.rewards: dict[int, tuple] = {}
        self.starts: dict[int, int] = {}  # episode or segment -> control step of its first observation
        self.fresh = True  # data arrived since the last look

    def add_transition(self, step: int, version: int, obs, action) -> None:
        self.transitions[step] = (version, obs, action)
        self.fresh = True

    def add_reward(self, step: int, reward: float, segment: int, step_in_segment: int) -> None:
        self.rewards[step] = (reward, segment, step_in_segment)
        if step_in_segment == 0:
            self.starts[segment] = step
        self.fresh = True

    def take_fresh(self) -> bool:
        """Whether anything arrived since the last call."""
        fresh, self.fresh = self.fresh, False
        return fresh

    def segment(self, segment: int, steps: int) -> Optional[tuple[int, dict]]:
        """(first step, record) of a whole segment of ``steps`` steps, or None until it is complete."""
        start = self.starts.get(segment)
        record = None if start is None else assemble(self.transitions, self.rewards, start, steps)
        return None if record is None else (start, record)

    def window(self, version: int, steps: int) -> Optional[tuple[int, dict]]:
        """(first step, record) of the first ``steps`` consecutive steps run by ``version``, or None yet."""
        usable = sorted(k for k, t in self.transitions.items() if t[0] == version)
        if len(usable) < steps + 1:
            return None
        record = assemble(self.transitions, self.rewards, usable[0], steps)
        return None if record is None else (usable[0], record)

    def holding_at(self, steps: int) -> Optional[int]:
        """The segment at whose end the simulator holds (its last reward is the segment's last), else None."""
        if not self.rewards:
            return None
        _, segment, step_in_segment = self.rewards[max(self.rewards)]
        return segment if step_in_segment >= steps else None

    def latest_step(self) -> int:
        return max([*self.transitions, *self.rewards], default=-1)

    def latest_segment(self) -> int:
        return max(self.starts, default=-1)

    def forget_before(self, step: int) -> None:
        for buffer in (self.transitions, self.rewards):
            for k in [k for k in buffer if k < step]:
                del buffer[k]
