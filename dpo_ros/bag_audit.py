"""Recompute every command the simulator executed from a run's rosbag2 bag alone (``audit --bag``).

The bag holds what crossed the wire: the simulator's own record of each
command it executed (``/sim_bridge/executed_cmd_vel``), the sensor messages
it published, the controller's transitions (which policy version answered
which step) and every θ version it announced. For each executed command at
step k the audit requires the observation the controller reported at k to be
one the sensor topics carried at k (``observation_from_sensors`` over the
sensor messages stamped k, as the controller assembles it) and the command to
equal clip(θ_v s_k) for the version v it reported. A command with no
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

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from .core import LinearPolicy
from .nodes.observation_assembler import MESSAGES, observation_or_none, readings_of

EXECUTED = "/sim_bridge/executed_cmd_vel"


def _stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_bag(bag_dir: Path) -> dict:
    """Everything the audit needs; sensor readings as {source: {stamp ns: [distinct readings]}}."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    sensors = {source: {} for source in MESSAGES}
    transitions, versions, executed, counts = [], {}, [], {}
    with Reader(bag_dir) as reader:
        for connection, _, raw in reader.messages():
            topic = connection.topic
            counts[topic] = counts.get(topic, 0) + 1
            if topic.lstrip("/") not in sensors and topic not in (EXECUTED, "/transitions", "/policy_updates"):
                continue
            try:
                msg = typestore.deserialize_cdr(raw, connection.msgtype)
            except SerdeError:
                counts["undecodable"] = counts.get("undecodable", 0) + 1
                continue
            if topic == EXECUTED:
                executed.append((_stamp_ns(msg), np.array([msg.twist.linear.x, msg.twist.angular.z])))
            elif topic == "/transitions":
                transitions.append(np.asarray(msg.data, dtype=np.float64))
            elif topic == "/policy_updates":
                versions.setdefault(int(msg.data[0]), np.asarray(msg.data[1:], dtype=np.float64).reshape(2, 9))
            else:
                readings = readings_of(topic.lstrip("/"), msg)
                seen = sensors[topic.lstrip("/")].setdefault(_stamp_ns(msg), [])
                if not any(all(np.array_equal(r[k], readings[k], equal_nan=True) for k in r) for r in seen):
                    seen.append(readings)
    return {"sensors": sensors, "transitions": transitions, "versions": versions, "executed": executed,
            "counts": counts}


def _carried(sensors: dict, t_ns: int, observation: np.ndarray) -> bool:
    """Whether some combination of the sensor messages stamped ``t_ns`` assembles to ``observation``."""
    candidates = [sensors[source].get(t_ns, []) for source in MESSAGES]
    for combination in itertools.product(*candidates):
        readings = {key: value for part in combination for key, value in part.items()}
        assembled, _ = observation_or_none(readings)
        if assembled is not None and np.array_equal(assembled, observation):
            return True
    return False


def audit_bag(bag_dir: Path) -> dict:
    data = read_bag(Path(bag_dir))
    # The control step: every stamp of the simulator's own record is a whole number of steps.
    stamps = np.array([t for t, _ in data["executed"]], dtype=np.int64)
    dt_ns = int(np.gcd.reduce(stamps)) if stamps.size > 1 else 1
    transitions = {}
    for row in data["transitions"]:
        transitions.setdefault(int(row[0]), row)
    policy = LinearPolicy(9, -np.ones(2), np.ones(2))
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
        if theta is None or not _carried(data["sensors"], t_ns, row[2:11]):
            unexplained += 1
            continue
        checked += 1
        if not np.array_equal(policy.act(theta, row[None, 2:11])[0], action):
            mismatches += 1
    counts = data["counts"]
    return {"commands_executed": len(data["executed"]), "commands_checked": checked, "mismatches": mismatches,
            "unexplained": unexplained, "holds": holds, "random_actions": mismatches + unexplained,
            "versions_recorded": len(data["versions"]),
            "cmd_vel_not_executed": counts.get("/cmd_vel", 0) - len(data["executed"]), "message_counts": counts}
