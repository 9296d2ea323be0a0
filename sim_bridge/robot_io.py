"""What differs between the simulated robots behind the one ``sim_bridge`` node: their world, their fault, the
messages their sensors publish, the command they take and the record of what they executed.

The node (``node.py``) keeps everything else — lockstep and realtime stepping, holds, resets, the reward topic,
/clock, the stall watchdog, /diagnostics — so both robots speak the same protocol to the learner.

* ``POINT_ROBOT``: Imu, MagneticField and two Vector3Stamped in, ``cmd_vel`` (TwistStamped, the stamp names the
  step it answers), executed commands on ``~/executed_cmd_vel``.
* ``CARTPOLE``: ros2_control's conventions — ``sensor_msgs/JointState`` on ``joint_states`` (joints ``cart``
  and ``pole``: position, velocity; as joint_state_broadcaster publishes them) and ``std_msgs/Float64MultiArray``
  on ``/cart_effort_controller/commands``, ``data[0]`` the cart force in N (as a forward_command_controller
  takes it). That command has no stamp, so in lockstep the node pairs the first command received after it
  published step k's observation with step k (``stamped`` False). Executed commands go out as JointState on
  ``~/executed_effort``: the step's stamp, joint ``cart``, effort the commanded force in N.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Float64MultiArray

from dpo_ros.nodes.ros_common import stamp
from dpo_ros.nodes.wire import MalformedMessage, decode_command, fill_command, step_to_time

from .cartpole_world import CARTPOLE_KEYS, JOINT_NAMES, NEWTONS_PER_COMMAND, CartPoleWorld
from .messages import sensor_messages
from .parameters import (CARTPOLE_FAULT, FAULT, declare_cartpole_parameters, declare_sim_parameters,
                         efficiency_problem, fault_problem)
from .world import WORLD_KEYS, World


@dataclass(frozen=True)
class RobotIO:
    name: str
    world_keys: tuple
    make_world: Callable  # (settings dict, seed) -> world
    declare: Callable  # node -> every parameter's start-up value, checked
    fault: str  # the one parameter that may change at run time
    fault_problem: Callable[[object], str]  # why a value cannot be the fault ("" if it can)
    sensors: tuple  # ((message type, topic), ...)
    sensor_messages: Callable  # (world, stamp) -> one message per sensor topic
    command: tuple  # (message type, topic)
    decode: Callable  # (msg, dt_ns) -> (step it answers or None: unstamped, action in command units)
    stamped: bool  # commands name their step; if not, lockstep pairs the first one after an observation
    executed: tuple  # (message type, topic under the node) of the record of executed commands
    executed_message: Callable  # (step, action, dt_ns) -> that record


def _point_sensor_messages(world, t) -> tuple:
    return sensor_messages(world.sensor_readings(), t)


def _point_executed(step: int, action: np.ndarray, dt_ns: int):
    return fill_command(TwistStamped(), step, action, dt_ns)


POINT_ROBOT = RobotIO(
    name="point robot", world_keys=WORLD_KEYS, make_world=lambda settings, seed: World(settings, seed=seed),
    declare=declare_sim_parameters, fault=FAULT, fault_problem=fault_problem,
    sensors=((Imu, "imu"), (MagneticField, "magnetic_field"), (Vector3Stamped, "velocity"),
             (Vector3Stamped, "goal_compass")),
    sensor_messages=_point_sensor_messages, command=(TwistStamped, "cmd_vel"), decode=decode_command, stamped=True,
    executed=(TwistStamped, "~/executed_cmd_vel"), executed_message=_point_executed)


def _joint_state(world, t) -> tuple:
    state = world.joint_state()
    msg = JointState(name=state["name"], position=state["position"], velocity=state["velocity"])
    msg.header.stamp = t
    return (msg,)


def decode_effort_command(msg, dt_ns: int) -> tuple[None, np.ndarray]:
    """(None: no stamp, [force / 10 N]) of a Float64MultiArray command for the one cart joint."""
    data = np.asarray(msg.data, dtype=np.float64)
    if data.shape != (1,):
        raise MalformedMessage(f"the cart effort command has one value (the cart force in N), got {len(data)}")
    if not np.isfinite(data[0]):
        raise MalformedMessage(f"command contains NaN or Inf: {data.tolist()}")
    return None, data / NEWTONS_PER_COMMAND


def _effort_executed(step: int, action: np.ndarray, dt_ns: int):
    msg = JointState(name=[JOINT_NAMES[0]], effort=[float(action[0]) * NEWTONS_PER_COMMAND])
    msg.header.stamp = stamp(*step_to_time(step, dt_ns))
    return msg


def effort_command(force: float) -> Float64MultiArray:
    """The controller side's message for a cart force in N (tests, tools)."""
    return Float64MultiArray(data=[float(force)])


CARTPOLE = RobotIO(
    name="cart-pole", world_keys=CARTPOLE_KEYS, make_world=lambda settings, seed: CartPoleWorld(settings, seed=seed),
    declare=declare_cartpole_parameters, fault=CARTPOLE_FAULT, fault_problem=efficiency_problem,
    sensors=((JointState, "joint_states"),), sensor_messages=_joint_state,
    command=(Float64MultiArray, "/cart_effort_controller/commands"), decode=decode_effort_command, stamped=False,
    executed=(JointState, "~/executed_effort"), executed_message=_effort_executed)

ROBOTS = {"point": POINT_ROBOT, "cartpole": CARTPOLE}
