"""What a node sent reaches a reader that matched late: the recorder gets every /clock tick sent before it started,
and a node waits (``Delivery``) until its readers have all it sent before it exits."""
import pytest
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from dpo_ros.nodes.delivery import Delivery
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
