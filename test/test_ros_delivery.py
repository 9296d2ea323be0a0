"""What a node sent reaches a reader that matched late: the recorder gets every /clock tick sent before it started,
and a node waits (``Delivery``, ``flush``) until its readers have all it sent before it exits."""
import signal

import pytest
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from dpo_ros.nodes.delivery import Delivery, flush
from dpo_ros.nodes.ros_common import CLOCK_QOS, LATCHED_QOS
from ros_harness import probe_node, new_domain, start, stop
from test_ros_system import bag_messages

TICKS = 25


def test_a_recorder_started_after_the_first_ticks_records_every_tick(tmp_path):
    domain = new_domain()
    with probe_node(domain, "test_clock") as (node, spin_until):
        clock = node.create_publisher(Clock, "/clock", CLOCK_QOS)
        for tick in range(TICKS):
            msg = Clock()
            msg.clock.nanosec = tick * 20_000_000
            clock.publish(msg)
        recorder = start("dpo_ros.nodes.recorder", {"bag": tmp_path / "bag"}, domain, tmp_path / "recorder.log")
        try:
            delivered = Delivery(clock, readers=1, timeout_s=120.0)
            assert spin_until(delivered.done), "the recorder's /clock reader never matched"
        finally:
            stop(recorder)
    assert recorder.returncode == 0, (tmp_path / "recorder.log").read_text()
    with Reader(tmp_path / "bag") as reader:
        ticks = [m.clock.nanosec for m in bag_messages(reader, "/clock")]
    assert ticks == [tick * 20_000_000 for tick in range(TICKS)]


def test_delivery_waits_for_a_late_reader_to_have_every_message_and_says_when_none_comes():
    domain = new_domain()
    with probe_node(domain, "test_writer") as (writer, spin_writer):
        proposals = writer.create_publisher(String, "/proposals", LATCHED_QOS)
        for text in ("first", "second"):
            proposals.publish(String(data=text))
        delivered = Delivery(proposals, readers=1, timeout_s=120.0)
        assert not delivered.done()  # nobody has matched: the history would die with the writer
        with probe_node(domain, "test_reader") as (reader, spin_reader):
            received = []
            reader.create_subscription(String, "/proposals", lambda m: received.append(m.data), LATCHED_QOS)
            assert spin_writer(delivered.done)
            assert spin_reader(lambda: len(received) == 2) and received == ["first", "second"]
            with pytest.raises(TimeoutError, match="/proposals: matched 1 of 2 reader"):
                two = Delivery(proposals, readers=2, timeout_s=0.2)
                spin_writer(two.done, 5.0)


class Warnings:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_flush_waits_for_every_acknowledgement_and_names_a_reader_that_gives_none(tmp_path):
    # A stopped process acknowledges nothing: flush gives up on it at its deadline, says so, and once the
    # reader runs again the same messages are acknowledged
    domain = new_domain()
    with probe_node(domain, "test_writer") as (node, spin_until):
        updates = node.create_publisher(Float64MultiArray, "/policy_updates", LATCHED_QOS)
        recorder = start("dpo_ros.nodes.recorder", {"bag": tmp_path / "bag"}, domain, tmp_path / "recorder.log")
        try:
            assert spin_until(lambda: updates.get_subscription_count() == 1), "the recorder never matched"
            warned = Warnings()
            updates.publish(Float64MultiArray(data=[0.0, 1.0]))
            assert flush([updates], warned, timeout_s=60.0) == [] and warned.lines == []
            recorder.send_signal(signal.SIGSTOP)
            try:
                updates.publish(Float64MultiArray(data=[1.0, 2.0]))
                assert flush([updates], warned, timeout_s=0.5) == ["/policy_updates"]
                assert len(warned.lines) == 1 and "/policy_updates" in warned.lines[0]
            finally:
                recorder.send_signal(signal.SIGCONT)
            assert flush([updates], warned, timeout_s=60.0) == [] and len(warned.lines) == 1
        finally:
            stop(recorder)
    assert recorder.returncode == 0, (tmp_path / "recorder.log").read_text()
    with Reader(tmp_path / "bag") as reader:
        assert [list(m.data) for m in bag_messages(reader, "/policy_updates")] == [[0.0, 1.0], [1.0, 2.0]]
