"""The ``recorder`` node: the wire of a run as a rosbag2 bag (MCAP storage, metadata.yaml), what ``ros2 bag record`` does.

``ros2 bag`` is not on PyPI; the bag is written with the ``rosbags`` library
from the serialized messages exactly as they arrived (no deserialization, so
it costs one copy per message). Every message gets its receive time (wall
clock, ns), as ``ros2 bag record`` stamps it. The bag is closed (its
metadata.yaml written) when the node ends, by Ctrl-C, SIGTERM or its
launcher's death — after taking what is still queued for it (until nothing
has arrived for ``DRAIN_QUIET_S``, at most ``DRAIN_MAX_S``, well inside the
10 s bringup grants a node to stop): on a loaded machine the recorder runs
behind the graph, and the run's last steps would be missing otherwise. An existing bag is never overwritten: a resumed run
records into ``bag_1``, ``bag_2``, … beside it. The topics are the graph's own and the robot interface's
(parameter ``interface``, default: the robot-adaptation task config's): its observation topics, its command
topic, the simulator's record of executed commands and the reward topic, each with its declared type and QoS.
"""
from __future__ import annotations

import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from ..config_files import task_interface_path
from ..interface import RobotInterface, load_interface
from ..interface.commands import executed_type
from ..interface.fields import message_class
from .ros_common import CLOCK_QOS, DIAGNOSTICS_QOS, HISTORY_QOS, LATCHED_QOS, qos_named, spin_main

DRAIN_QUIET_S = 0.5
DRAIN_MAX_S = 5.0

# topic -> (type, QoS of its publisher): transient-local topics are subscribed so, to get their history too
GRAPH_TOPICS = {
    "/transitions": (Float64MultiArray, HISTORY_QOS), "/policy_updates": (Float64MultiArray, LATCHED_QOS),
    "/learner/proposals": (String, LATCHED_QOS), "/diagnostics": (DiagnosticArray, DIAGNOSTICS_QOS),
    "/clock": (Clock, CLOCK_QOS),
}


def absolute(topic: str) -> str:
    return "/" + topic.lstrip("/")


def recorded_topics(robot: RobotInterface) -> dict:
    """Every topic of a run of ``robot``: its interface's streams and the graph's own, with type and QoS."""
    qos = robot.timing.qos
    topics = {absolute(t): (message_class(robot.topic_type(t)), qos_named(qos["observations"]))
              for t in robot.observation_topics}
    command = message_class(robot.actions.type)
    topics[absolute(robot.actions.topic)] = (command, qos_named(qos["actions"]))
    if robot.actions.executed:
        topics[absolute(robot.actions.executed)] = (message_class(executed_type(robot.actions)), HISTORY_QOS)
    if robot.reward.topic:
        topics[absolute(robot.reward.topic)] = (message_class(robot.reward.type), qos_named(qos["reward"]))
    return {**topics, **GRAPH_TOPICS}


def ros_type_name(msg_type) -> str:
    """'sensor_msgs/msg/Imu' for sensor_msgs.msg.Imu, the name rosbag2 stores."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def free_bag_path(path: Path) -> Path:
    if not path.exists():
        return path
    n = 1
    while path.with_name(f"{path.name}_{n}").exists():
        n += 1
    return path.with_name(f"{path.name}_{n}")


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.declare_parameter("bag", "bag", ParameterDescriptor(description="bag directory (must not exist)"))
        self.declare_parameter("interface", str(task_interface_path()), ParameterDescriptor(
            read_only=True, description="the robot interface file whose topics are recorded"))
        topics = recorded_topics(load_interface(self.get_parameter("interface").value))
        self.path = free_bag_path(Path(self.get_parameter("bag").value))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self.counts = dict.fromkeys(topics, 0)
        for topic, (msg_type, qos) in topics.items():
            connection = self.writer.add_connection(topic, ros_type_name(msg_type), typestore=typestore)
            # KEEP_ALL: a recorder that falls behind (a loaded machine) must queue messages, not evict them
            keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=qos.reliability,
                                  durability=qos.durability)
            self.create_subscription(msg_type, topic, self._writer_for(topic, connection), keep_all, raw=True)
        self.finished, self.last_message = False, time.monotonic()
        self.get_logger().info(f"recording {len(topics)} topics to {self.path}")

    def _writer_for(self, topic: str, connection):
        def write(data: bytes) -> None:
            self.writer.write(connection, time.time_ns(), data)
            self.counts[topic] += 1
            self.last_message = time.monotonic()
        return write

    def finish_soon(self) -> None:
        """Asked to stop: keep taking messages until the queues are quiet, then end."""
        deadline = time.monotonic() + DRAIN_MAX_S
        self.create_timer(0.1, lambda: setattr(self, "finished", time.monotonic() > min(
            deadline, self.last_message + DRAIN_QUIET_S)))

    def destroy_node(self) -> None:
        self.writer.close()  # writes metadata.yaml: without it the bag does not open
        self.get_logger().info(f"bag closed: {self.path}, {sum(self.counts.values())} messages")
        super().destroy_node()


def main(args=None) -> int:
    return spin_main(lambda argv: Recorder(), args, drain_on_signal=True)


if __name__ == "__main__":
    raise SystemExit(main())
