"""The simulator's command latency record: answered, repeated and unanswered steps."""
import numpy as np

from dpo_ros.nodes.latency import UNANSWERED_AFTER, CommandLatency


def test_latency_is_time_from_first_publication_to_the_answer():
    latency = CommandLatency()
    latency.published(0, 10.0)
    latency.published(0, 10.5)  # the observation repeated: its first publication counts
    latency.answered(0, 10.75)
    latency.answered(0, 11.0)  # a duplicate answer adds nothing
    latency.published(1, 11.0)
    latency.answered(1, 11.002)
    assert np.allclose(latency.seconds, [0.75, 0.002])
    assert np.allclose(latency.since_last_report(), [0.75, 0.002]) and latency.since_last_report().size == 0
    assert latency.summary().startswith("median 376.00 ms, p99 742.52 ms, max 750.00 ms over 2 steps (0 unanswered)")


def test_steps_never_answered_are_counted_and_forgotten():
    latency = CommandLatency()
    for step in range(UNANSWERED_AFTER + 5):
        latency.published(step, float(step))
    assert latency.unanswered == 4 and min(latency.sent) == 4
    latency.answered(2, 99.0)  # too late: already counted unanswered
    assert latency.seconds == [] and latency.summary() == "no command answered yet"
