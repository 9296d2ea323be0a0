"""Recompute every command the simulator executed from a run's rosbag2 bag alone (``audit --bag``).

The bag holds what crossed the wire: the simulator's own record of each
command it executed (the interface's ``actions.executed`` topic: of the command type, or a JointState whose
efforts are an unstamped Float64MultiArray command's data: ``/sim_bridge/executed_cmd_vel`` for the point robot,
``/sim_bridge/executed_effort`` for the cart-pole), the sensor messages
it published, the controller's transitions (which policy version answered
which step) and every θ version it announced. For each executed command at
step k the audit requires the observation the controller reported at k to be
one the sensor topics carried at k (the robot interface's features of the
sensor messages stamped k, as the controller assembles them) and the command to
equal clip(θ_v s_k) × the actions' scales (as sent) for the version v it reported. A command with no
transition at its step must be zero (a hold or a safety stop). Anything else
is an action no deterministic policy of the run explains.

A bag keeps no publisher identity: messages other nodes put on the sensor
topics are in it too, so every combination of the distinct messages of a
stamp is a candidate observation; the controller acts only on the
simulator's, and messages that do not deserialize are counted and skipped.
"""
from __future__ import annotations

import itertools
from pathlib import Path
from typing import Optional

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from .config_files import task_interface_path
from .core import LinearPolicy
from .interface import RobotInterface, load_interface
from .interface.commands import CommandCodec
from .interface.observations import ObservationDecoder, finite_or_reason
from .interface.stamps import stamp_of


def read_bag(bag_dir: Path, robot: RobotInterface) -> dict:
    """Everything the audit needs; sensor values as {topic: {stamp ns: [distinct values]}}."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    decoder, codec = ObservationDecoder(robot), CommandCodec(robot.actions)
    sensors = {f"/{topic}": {} for topic in robot.observation_topics}
    executed_topic = f"/{robot.actions.executed}"
    transitions, versions, executed, counts = [], {}, [], {}
    with Reader(bag_dir) as reader:
        for connection, _, raw in reader.messages():
            topic = connection.topic
            counts[topic] = counts.get(topic, 0) + 1
            if topic not in sensors and topic not in (executed_topic, "/transitions", "/policy_updates"):
                continue
            try:
                msg = typestore.deserialize_cdr(raw, connection.msgtype)
            except SerdeError:
                counts["undecodable"] = counts.get("undecodable", 0) + 1
                continue
            if topic == executed_topic:
                executed.append((stamp_of(msg), codec.physical(msg)))
            elif topic == "/transitions":
                transitions.append(np.asarray(msg.data, dtype=np.float64))
            elif topic == "/policy_updates":
                versions.setdefault(int(msg.data[0]),
                                    np.asarray(msg.data[1:], dtype=np.float64).reshape(robot.theta_shape))
            else:
                values = decoder.values(topic[1:], msg)
                seen = sensors[topic].setdefault(stamp_of(msg), [])
                if not any(np.array_equal(v, values, equal_nan=True) for v in seen):
                    seen.append(values)
    return {"sensors": sensors, "transitions": transitions, "versions": versions, "executed": executed,
            "counts": counts}


def _carried(sensors: dict, decoder: ObservationDecoder, t_ns: int, observation: np.ndarray) -> bool:
    """Whether some combination of the sensor messages stamped ``t_ns`` assembles to ``observation``."""
    topics = list(decoder.readers)
    for combination in itertools.product(*(sensors[f"/{topic}"].get(t_ns, []) for topic in topics)):
        assembled, _ = finite_or_reason(decoder.vector(dict(zip(topics, combination))))
        if assembled is not None and np.array_equal(assembled, observation):
            return True
    return False


def audit_bag(bag_dir: Path, robot: Optional[RobotInterface] = None) -> dict:
    """The audit of a bag of ``robot`` (default: the robot-adaptation task's interface)."""
    robot = robot or load_interface(task_interface_path())
    data = read_bag(Path(bag_dir), robot)
    # The control step: every stamp of the simulator's own record is a whole number of steps.
    stamps = np.array([t for t, _ in data["executed"]], dtype=np.int64)
    dt_ns = int(np.gcd.reduce(stamps)) if stamps.size > 1 else 1
    transitions = {}
    for row in data["transitions"]:
        transitions.setdefault(int(row[0]), row)
    n = robot.observation_dim
    policy, decoder = LinearPolicy(n, robot.action_low, robot.action_high), ObservationDecoder(robot)
    codec = CommandCodec(robot.actions)  # commands compared as sent (× scale): what the wire and the record carry
    checked = mismatches = unexplained = holds = 0
    for t_ns, action in data["executed"]:
        row = transitions.get(t_ns // dt_ns)
        if row is None:
            if np.all(action == 0.0):
                holds += 1  # zero without a policy action: the controller's hold or safety stop
            else:
                unexplained += 1
            continue
        theta = data["versions"].get(int(row[1]))
        if theta is None or not _carried(data["sensors"], decoder, t_ns, row[2:2 + n]):
            unexplained += 1
            continue
        checked += 1
        if not np.array_equal(policy.act(theta, row[None, 2:2 + n])[0] * codec.scales, action):
            mismatches += 1
    counts = data["counts"]
    return {"commands_executed": len(data["executed"]), "commands_checked": checked, "mismatches": mismatches,
            "unexplained": unexplained, "holds": holds, "random_actions": mismatches + unexplained,
            "versions_recorded": len(data["versions"]),
            "cmd_vel_not_executed": counts.get(f"/{robot.actions.topic}", 0) - len(data["executed"]),
            "message_counts": counts}
