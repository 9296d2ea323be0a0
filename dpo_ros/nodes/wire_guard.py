"""One guarded decode for every subscription of every node: what the wire brings is decoded or refused, never raised.

A message is refused when another node than the configured one published it
(``publisher_identity`` names the publisher), when its bytes do not
deserialize as the topic's type, or when its content does not decode (the
``wire`` decoders raise ``MalformedMessage``). A refused message is counted per
topic and source, logged the first time a source is refused on a topic and
then at most once per ``LOG_PERIOD_S`` with the count (a flood cannot flood the
log), reported on ``/diagnostics`` and never used. No ROS here: the nodes hand
it their logger and call the callbacks it builds from their subscriptions.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Optional

LOG_PERIOD_S = 10.0
UNNAMED = "an unnamed node"  # a publisher the graph did not name within publisher_identity.IDENTIFY_WITHIN_S
FOREIGN, MALFORMED = "foreign", "malformed"
# What a decoder may raise on content it cannot take (MalformedMessage is a ValueError; int(nan), int(inf) and
# missing fields raise the others): refused. Anything else is a bug of the node and is left to end it.
DECODE_ERRORS = (ValueError, TypeError, OverflowError, IndexError, AttributeError)


@dataclass(frozen=True)
class Undecodable:
    """Delivered in place of a message whose bytes do not deserialize as the topic's type."""
    reason: str


class Refusals:
    """Counts of refused messages per (topic, source, kind), and the throttled log of them."""

    def __init__(self, log: Callable[[str], None], clock: Callable[[], float] = time.monotonic,
                 period_s: float = LOG_PERIOD_S) -> None:
        self.log, self.clock, self.period_s = log, clock, period_s
        self.counts: dict[tuple[str, str, str], int] = {}
        self.logged_at: dict[tuple[str, str], float] = {}

    def refuse(self, topic: str, source: Optional[str], kind: str, noun: str, reason: str) -> None:
        source = source or UNNAMED
        key = (topic, source, kind)
        self.counts[key] = self.counts.get(key, 0) + 1
        now, last = self.clock(), self.logged_at.get((topic, source))
        if last is None or now - last >= self.period_s:
            self.logged_at[(topic, source)] = now
            self.log(f"refused {noun} from {source}: {reason} ({self.counts[key]} {kind} refused from it on {topic})")

    def total(self, kind: Optional[str] = None) -> int:
        return sum(n for (_, _, k), n in self.counts.items() if kind in (None, k))

    def values(self) -> dict[str, int]:
        """/diagnostics key-values, one per topic, source and kind."""
        return {f"refused on {topic} from {source} ({kind})": n for (topic, source, kind), n in sorted(self.counts.items())}

    def guarded(self, topic: str, publisher: str | tuple[str, ...], decode: Callable, use: Callable, role: str,
                noun: Optional[str] = None) -> Callable[[object, Optional[str]], None]:
        """``callback(msg, publisher_node)`` for ``IdentifiedSubscription``: ``use(decode(msg))`` for a message of
        ``publisher`` (a node, or a tuple of the allowed ones) that decodes; a refusal for anything else (``role``
        says what ``publisher`` is, in the log)."""
        noun = noun or f"a {topic} message"
        allowed = (publisher,) if isinstance(publisher, str) else tuple(publisher)
        named = " or ".join(allowed)

        def on_message(msg, source: Optional[str]) -> None:
            if source not in allowed:
                self.refuse(topic, source, FOREIGN, noun, f"only {named} {role}")
                return
            if isinstance(msg, Undecodable):
                self.refuse(topic, source, MALFORMED, noun, msg.reason)
                return
            try:
                value = decode(msg)
            except DECODE_ERRORS as err:
                self.refuse(topic, source, MALFORMED, noun, str(err))
                return
            use(value)
        return on_message
