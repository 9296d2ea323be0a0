"""What travels on the wire: message layouts of the dpo_ros graph, as pure functions.

Topics (all stamped with the sim time of the control step they describe):

| topic | type | content |
|---|---|---|
| ``imu`` | sensor_msgs/Imu | linear_acceleration = accelerometer, angular_velocity = gyro (orientation unknown: covariance[0] = −1) |
| ``magnetic_field`` | sensor_msgs/MagneticField | magnetometer |
| ``velocity`` | geometry_msgs/Vector3Stamped | velocimeter |
| ``goal_compass`` | geometry_msgs/Vector3Stamped | x, y = cos, sin of the measured goal bearing (fault included), z = 0 |
| ``reward`` | geometry_msgs/Vector3Stamped | x = reward of the step that ended at the stamp, y = episode, z = steps done in the episode (0 at its start) |
| ``cmd`` | std_msgs/Float64MultiArray | [step, forward, turn]: the control step answered, then the actuator controls |
| ``transitions`` | std_msgs/Float64MultiArray | [step, policy version, 9 observations, 2 actions] of every policy action |
| ``policy_updates`` | std_msgs/Float64MultiArray (latched) | [version, θ row-major] of every accepted θ |

A control step k has sim time k · dt; the step index is sent as a float64,
which is exact for every index a run can reach (< 2⁵³). Standard messages only
(common_interfaces): Vector3Stamped is the closest stamped vector for the
reward/episode signal; Float64MultiArray keeps the command and transition
layouts explicit and length-checked.
"""
from __future__ import annotations

import math

import numpy as np

OBS_DIM, ACT_DIM = 9, 2
COMMAND_LENGTH = 1 + ACT_DIM
TRANSITION_LENGTH = 2 + OBS_DIM + ACT_DIM


class MalformedMessage(ValueError):
    pass


def step_to_time(step: int, dt_ns: int) -> tuple[int, int]:
    total = int(step) * int(dt_ns)
    return total // 1_000_000_000, total % 1_000_000_000


def time_to_step(sec: int, nanosec: int, dt_ns: int) -> int:
    total = int(sec) * 1_000_000_000 + int(nanosec)
    step, rest = divmod(total, int(dt_ns))
    if rest:
        raise MalformedMessage(f"stamp {sec}.{nanosec:09d} is not on the control-step grid of {dt_ns} ns")
    return step


def encode_command(step: int, action: np.ndarray) -> list[float]:
    return [float(step), *map(float, action)]


def decode_command(data) -> tuple[int, np.ndarray]:
    """(step, action) of a command; wrong length, a non-integer step or NaN/Inf raise MalformedMessage."""
    values = np.asarray(list(data), dtype=np.float64)
    if values.shape != (COMMAND_LENGTH,):
        raise MalformedMessage(f"command must have {COMMAND_LENGTH} values [step, forward, turn], got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise MalformedMessage(f"command contains NaN or Inf: {values.tolist()}")
    step = values[0]
    if step < 0 or step != math.floor(step):
        raise MalformedMessage(f"command step must be a whole number >= 0, got {step}")
    return int(step), values[1:]


def encode_transition(step: int, version: int, observation: np.ndarray, action: np.ndarray) -> list[float]:
    return [float(step), float(version), *map(float, observation), *map(float, action)]


def decode_transition(data) -> tuple[int, int, np.ndarray, np.ndarray]:
    values = np.asarray(list(data), dtype=np.float64)
    if values.shape != (TRANSITION_LENGTH,):
        raise MalformedMessage(f"transition must have {TRANSITION_LENGTH} values, got {len(values)}")
    return int(values[0]), int(values[1]), values[2:2 + OBS_DIM], values[2 + OBS_DIM:]


def encode_policy_update(version: int, theta: np.ndarray) -> list[float]:
    return [float(version), *map(float, np.asarray(theta).ravel())]
