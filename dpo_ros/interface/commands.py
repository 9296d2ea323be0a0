"""The command message of a policy action, per the interface's ``actions`` (and back, for the audit).

Each action i is written as ``action[i] * scale_i`` to its field: ``twist.linear.x``-style fields of
``geometry_msgs/TwistStamped`` or ``Twist``, ``data[i]`` of ``std_msgs/Float64MultiArray`` (ros2_control's
forward command controllers). A TwistStamped command carries the control step it answers as its stamp and the
declared frame_id; the other two types carry no stamp, so a lockstep simulator pairs a command with the step by
order: exactly one command per completed observation.
"""
from __future__ import annotations

import numpy as np

from .fields import field_writer, has_stamp, message_class, number_reader
from .stamps import step_to_time


def executed_type(actions) -> str:
    """The message type of a simulator's record of executed commands (``actions.executed``): the command type
    when it is stamped, a ``sensor_msgs/JointState`` (stamp and efforts) for an unstamped Float64MultiArray."""
    return "sensor_msgs/JointState" if actions.type == "std_msgs/Float64MultiArray" else actions.type


class CommandCodec:
    def __init__(self, actions) -> None:
        self.cls = message_class(actions.type)
        self.stamped, self.frame_id = has_stamp(self.cls), actions.frame_id
        self.scales = np.array([a.scale for a in actions.fields], np.float64)
        self.array = actions.type == "std_msgs/Float64MultiArray"
        if self.array:
            self.order = [int(a.field[len("data["):-1]) for a in actions.fields]
        else:
            self.writers = [field_writer(self.cls, a.field) for a in actions.fields]
            self.readers = [number_reader(self.cls, a.field) for a in actions.fields]

    def encode(self, step: int, action: np.ndarray, dt_ns: int):
        """The message commanding ``action`` (policy units) at control step ``step``."""
        msg = self.cls()
        if self.stamped:
            msg.header.stamp.sec, msg.header.stamp.nanosec = step_to_time(step, dt_ns)
            msg.header.frame_id = self.frame_id
        physical = np.asarray(action, np.float64) * self.scales
        if self.array:
            data = np.empty(len(self.order), np.float64)
            data[self.order] = physical
            msg.data = data.tolist()
        else:
            for write, value in zip(self.writers, physical):
                write(msg, float(value))
        return msg

    def decode(self, msg) -> np.ndarray:
        """The action (policy units) a command message carries: its fields divided by their scales."""
        return self.physical(msg) / self.scales

    def physical(self, msg) -> np.ndarray:
        """The values (physical units, in the actions' order) a command message carries, or a simulator's record
        of an executed unstamped command: a ``sensor_msgs/JointState`` whose ``effort[i]`` is ``data[i]``."""
        if self.array:
            data = np.asarray(msg.effort if hasattr(msg, "effort") else msg.data, np.float64)
            if data.shape != self.scales.shape:
                raise ValueError(f"command has {data.size} values, the interface declares {self.scales.size}")
            return data[self.order]
        return np.array([read(msg) for read in self.readers], np.float64)
