"""What travels on the wire: message layouts of the dpo_ros graph, as pure functions.

Topics (all stamped with the sim time of the control step they describe):

| topic | type | content |
|---|---|---|
| ``imu`` | sensor_msgs/Imu | linear_acceleration = accelerometer, angular_velocity = gyro (orientation unknown: covariance[0] = −1) |
| ``magnetic_field`` | sensor_msgs/MagneticField | magnetometer |
| ``velocity`` | geometry_msgs/Vector3Stamped | velocimeter |
| ``goal_compass`` | geometry_msgs/Vector3Stamped | x, y = cos, sin of the measured goal bearing (fault included), z = 0 |
| ``reward`` | geometry_msgs/Vector3Stamped | x = reward of the step that ended at the stamp, y = episode, z = steps done in the episode (0 at its start) |
| ``cmd_vel`` | geometry_msgs/TwistStamped | twist.linear.x = forward, twist.angular.z = turn (actuator controls in [−1, 1]); header.stamp = the control step answered, header.frame_id = ``base_link``; the other four twist components are 0 |
| ``transitions`` | std_msgs/Float64MultiArray | [step, policy version, N observations, D actions] of every policy action (N, D: the robot interface's) |
| ``policy_updates`` | std_msgs/Float64MultiArray (latched) | [version, θ row-major] of every accepted θ |
| ``sim_bridge/holding`` | std_msgs/Header | while the lockstep simulator holds for the learner, every 0.1 s: stamp = the step it holds at |

A control step k has sim time k · dt; the step index is sent as a float64,
which is exact for every index a run can reach (< 2⁵³). Standard messages only
(common_interfaces): TwistStamped is what every ROS 2 mobile base takes, and its
stamp names the observation a command answers (lockstep needs that);
Vector3Stamped is the closest stamped vector for the reward/episode signal;
Float64MultiArray keeps the transition layout explicit and length-checked.
Every stamped message is in the robot's base frame ``base_link``.
"""
from __future__ import annotations

import numpy as np

# Re-exported: the simulator and the tests take the step arithmetic from here.
from ..interface.stamps import MalformedMessage, step_to_time, time_to_step  # noqa: F401

BASE_FRAME = "base_link"


def fill_command(msg, step: int, action: np.ndarray, dt_ns: int):
    """Write [forward, turn] for control step ``step`` into a geometry_msgs/TwistStamped and return it."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = step_to_time(step, dt_ns)
    msg.header.frame_id = BASE_FRAME
    msg.twist.linear.x, msg.twist.angular.z = float(action[0]), float(action[1])
    return msg


def decode_command(msg, dt_ns: int) -> tuple[int, np.ndarray]:
    """(step, [forward, turn]) of a TwistStamped command; anything the robot cannot execute raises MalformedMessage.

    The stamp must be a control step (≥ 0, on the dt grid), the frame ``base_link``, every component finite,
    and the four the robot has no actuator for (linear.y/z, angular.x/y) zero.
    """
    stamp, twist = msg.header.stamp, msg.twist
    if msg.header.frame_id != BASE_FRAME:
        raise MalformedMessage(f"command frame_id must be {BASE_FRAME!r}, got {msg.header.frame_id!r}")
    step = time_to_step(stamp.sec, stamp.nanosec, dt_ns)
    if step < 0:
        raise MalformedMessage(f"command stamp must be a control step >= 0, got step {step}")
    values = np.array([twist.linear.x, twist.angular.z, twist.linear.y, twist.linear.z, twist.angular.x,
                       twist.angular.y], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise MalformedMessage(f"command contains NaN or Inf: {values[:2].tolist()}")
    if np.any(values[2:] != 0.0):
        raise MalformedMessage("command moves only forward (linear.x) and turns (angular.z); linear.y/z and "
                               f"angular.x/y must be 0, got {values[2:].tolist()}")
    return step, values[:2]


def encode_transition(step: int, version: int, observation: np.ndarray, action: np.ndarray) -> list[float]:
    return [float(step), float(version), *map(float, observation), *map(float, action)]


def _count(value: float, what: str) -> int:
    """A step, version or episode index sent as a float64: a whole number >= 0, else MalformedMessage."""
    if not (np.isfinite(value) and value >= 0 and value == np.floor(value)):
        raise MalformedMessage(f"{what} must be a whole number >= 0, got {value!r}")
    return int(value)


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise MalformedMessage(f"{what} contains NaN or Inf at indices {np.flatnonzero(~np.isfinite(values)).tolist()}")
    return values


def decode_transition(data, observation_dim: int, action_dim: int) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(step, version, observation, action) of a transition of a robot with these dimensions; anything else
    raises MalformedMessage."""
    values = np.asarray(list(data), dtype=np.float64)
    length = 2 + observation_dim + action_dim
    if values.shape != (length,):
        raise MalformedMessage(f"transition must have {length} values, got {len(values)}")
    _finite(values, "transition")
    return (_count(values[0], "transition step"), _count(values[1], "transition version"),
            values[2:2 + observation_dim], values[2 + observation_dim:])


def _vector_xyz(msg) -> tuple[float, float, float]:
    return msg.vector.x, msg.vector.y, msg.vector.z


def decode_reward(msg, dt_ns: int, read=_vector_xyz) -> tuple[int, float, int, int]:
    """(step, reward, episode, step in the episode) of a stamped reward message whose numbers ``read`` takes out
    (default: the Vector3Stamped layout above; ``interface.reward.RewardReader`` for the interface's); anything
    else raises MalformedMessage."""
    step = time_to_step(msg.header.stamp.sec, msg.header.stamp.nanosec, dt_ns)
    value, episode, steps = read(msg)
    reward = float(_finite(np.array([value]), "reward")[0])
    return step, reward, _count(episode, "reward episode"), _count(steps, "reward step in episode")


def encode_policy_update(version: int, theta: np.ndarray) -> list[float]:
    return [float(version), *map(float, np.asarray(theta).ravel())]


def decode_policy_update(data, theta_size: int) -> tuple[int, np.ndarray]:
    """(version, θ flat) of a policy announcement; anything else raises MalformedMessage."""
    values = np.asarray(list(data), dtype=np.float64)
    if values.shape != (1 + theta_size,):
        raise MalformedMessage(f"policy update must have {1 + theta_size} values, got {len(values)}")
    return _count(values[0], "policy version"), _finite(values[1:], "policy update θ")
