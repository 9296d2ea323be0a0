"""Recompute every command the simulator executed from a run's rosbag2 bag alone (``audit --bag``).

The bag holds what crossed the wire: the simulator's own record of each
command it executed (``/sim_bridge/executed_cmd_vel``), the sensor messages
it published, the controller's transitions (which policy version answered
which step) and every θ version it announced. For each executed command at
step k the audit assembles the observation of step k from the sensor topics
(``observation_from_sensors``, as the controller does) and requires the
command to equal clip(θ_v s_k) for the version v the controller reported at
k — and the controller's reported observation to equal s_k. A command with no
transition at its step must be zero (a hold or a safety stop). Anything else
is an action no deterministic policy of the run explains.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from .core import LinearPolicy
from .nodes.observation_assembler import MESSAGES, observation_or_none, readings_of

EXECUTED = "/sim_bridge/executed_cmd_vel"


def _stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_bag(bag_dir: Path) -> dict:
    """Everything the audit needs, keyed by stamp (ns): first message per stamp, as the controller takes it."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    sensors = {source: {} for source in MESSAGES}
    transitions, versions, executed, counts = [], {}, [], {}
    with Reader(bag_dir) as reader:
        for connection, _, raw in reader.messages():
            topic = connection.topic
            counts[topic] = counts.get(topic, 0) + 1
            if topic.lstrip("/") not in sensors and topic not in (EXECUTED, "/transitions", "/policy_updates"):
                continue
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            if topic == EXECUTED:
                executed.append((_stamp_ns(msg), np.array([msg.twist.linear.x, msg.twist.angular.z])))
            elif topic == "/transitions":
                transitions.append(np.asarray(msg.data, dtype=np.float64))
            elif topic == "/policy_updates":
                versions.setdefault(int(msg.data[0]), np.asarray(msg.data[1:], dtype=np.float64).reshape(2, 9))
            else:
                sensors[topic.lstrip("/")].setdefault(_stamp_ns(msg), readings_of(topic.lstrip("/"), msg))
    return {"sensors": sensors, "transitions": transitions, "versions": versions, "executed": executed,
            "counts": counts}


def audit_bag(bag_dir: Path) -> dict:
    data = read_bag(Path(bag_dir))
    stamps = np.array(sorted(set().union(*data["sensors"].values())), dtype=np.int64)
    dt_ns = int(np.gcd.reduce(stamps)) if stamps.size > 1 else 1  # every stamp is a whole number of steps
    transitions = {}
    for row in data["transitions"]:
        transitions.setdefault(int(row[0]), row)
    policy = LinearPolicy(9, -np.ones(2), np.ones(2))
    checked = mismatches = unexplained = holds = 0
    for t_ns, action in data["executed"]:
        readings = {}
        for source in MESSAGES:
            readings.update(data["sensors"][source].get(t_ns, {}))
        observation, _ = observation_or_none(readings)
        row = transitions.get(t_ns // dt_ns)
        if row is None:
            if np.all(action == 0.0):
                holds += 1  # zero without a policy action: the controller's hold or safety stop
            else:
                unexplained += 1
            continue
        theta = data["versions"].get(int(row[1]))
        if observation is None or theta is None:
            unexplained += 1
            continue
        checked += 1
        expected = policy.act(theta, observation[None, :])[0]
        if not (np.array_equal(expected, action) and np.array_equal(row[2:11], observation)):
            mismatches += 1
    counts = data["counts"]
    return {"commands_executed": len(data["executed"]), "commands_checked": checked, "mismatches": mismatches,
            "unexplained": unexplained, "holds": holds, "random_actions": mismatches + unexplained,
            "versions_recorded": len(data["versions"]),
            "cmd_vel_not_executed": counts.get("/cmd_vel", 0) - len(data["executed"]), "message_counts": counts}
