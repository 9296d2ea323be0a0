"""Joining the observation topics into one observation per control step: ``exact`` stamps or ``as_of``.

Both take ``add(topic, stamp_ns, values)`` for every decoded message and return ``(stamp_ns, {topic: values})``
when a control step's observation is complete, else None. Neither looks at the clock: the stamps decide.
"""
from __future__ import annotations

from typing import Optional


class ExactJoin:
    """Lockstep simulation: an observation is complete when every topic brought a message of the same stamp.

    Messages of a stamp at or before a completed one can never complete any more and are dropped, so memory stays
    bounded (at most ``max_pending`` stamps) whatever the order messages arrive in.
    """

    def __init__(self, topics: tuple[str, ...], max_pending: int = 64) -> None:
        self.topics, self.max_pending = tuple(topics), max_pending
        self.pending: dict[int, dict] = {}
        self.last_completed: Optional[int] = None
        self.problem = ""

    def add(self, topic: str, stamp_ns: int, values) -> Optional[tuple[int, dict]]:
        if topic not in self.topics:
            raise KeyError(f"unknown observation topic {topic!r}")
        if self.last_completed is not None and stamp_ns <= self.last_completed:
            return None
        slot = self.pending.setdefault(stamp_ns, {})
        slot[topic] = values
        if len(slot) < len(self.topics):
            if len(self.pending) > self.max_pending:
                del self.pending[min(self.pending)]
            return None
        for stamp in [s for s in self.pending if s <= stamp_ns]:
            del self.pending[stamp]
        self.last_completed = stamp_ns
        return stamp_ns, slot


class AsOfJoin:
    """Hardware: separate drivers never share stamps. The first message of the ``trigger`` topic in a control
    period (stamp // ``period_ns``) starts that period's step; the observation takes the newest message of every
    other topic, which must be at most ``staleness_ns[topic]`` older than the trigger. A step with a stale or
    missing topic is not complete (``problem`` says why); triggers of a period at or before the last completed
    one are dropped (one observation per control period, and a step never goes back in time).
    """

    def __init__(self, topics: tuple[str, ...], trigger: str, staleness_ns: dict, period_ns: int) -> None:
        self.topics, self.trigger, self.staleness_ns = tuple(topics), trigger, dict(staleness_ns)
        self.period_ns = int(period_ns)
        self.latest: dict[str, tuple[int, object]] = {}
        self.last_completed: Optional[int] = None
        self.problem = ""

    def add(self, topic: str, stamp_ns: int, values) -> Optional[tuple[int, dict]]:
        if topic not in self.topics:
            raise KeyError(f"unknown observation topic {topic!r}")
        if topic != self.trigger:
            if topic not in self.latest or stamp_ns >= self.latest[topic][0]:
                self.latest[topic] = (stamp_ns, values)
            return None
        if self.last_completed is not None and stamp_ns // self.period_ns <= self.last_completed // self.period_ns:
            return None
        parts = {self.trigger: values}
        for other in self.topics:
            if other == self.trigger:
                continue
            if other not in self.latest:
                self.problem = f"no {other} message yet"
                return None
            age = stamp_ns - self.latest[other][0]
            if age > self.staleness_ns[other]:
                self.problem = f"{other} is {age / 1e9:.3f} s old at the {self.trigger} stamp (limit " \
                               f"{self.staleness_ns[other] / 1e9:.3f} s)"
                return None
            parts[other] = self.latest[other][1]
        self.last_completed, self.problem = stamp_ns, ""
        return stamp_ns, parts


def make_join(interface):
    """The join the interface's ``timing.alignment`` declares, over its observation topics."""
    timing = interface.timing
    if timing.alignment == "exact":
        return ExactJoin(interface.observation_topics)
    return AsOfJoin(interface.observation_topics, timing.trigger, timing.staleness_ns, timing.control_period_ns)
