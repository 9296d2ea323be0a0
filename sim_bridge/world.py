"""The point-robot goal world of the Robot Adaptation task (thesis §6.3), no ROS.

The robot (``models/point_robot.xml``, Safety Gym "Point" values) drives on a
plane towards a goal disc placed uniformly in ``±placement_extent``; reaching
it pays ``goal_bonus`` and a new goal appears. Each control step holds the
action for ``frame_skip`` physics steps of 2 ms (50 Hz by default) and returns
the 9 observations of the thesis, in its order (``OBSERVATION_NAMES``).
Episodes (length, resets) are the caller's business.

Actuation follows Safety Gym's ranges: controls are clipped to ±1 but each
actuator force is clamped to ±0.05, so forward thrust (gear 0.3) is already
full, 0.015 N, at |forward| = 0.05; with the 0.01 slide damping the top speed
is 1.5 m/s. Positive turn is counter-clockwise seen from above.

Integrator. Turn command held at 0.5 from rest for 2 s; yaw rate (gyro z)
over the second second, kv = 1:

    Euler         mean 1.349 rad/s  peak-to-peak 1.4      (chatter)
    RK4           mean 1.273 rad/s  peak-to-peak 0.38     (chatter)
    implicitfast  mean 1.579 rad/s  peak-to-peak 3.7e-6   (= analytic 1.5789)

At command 0.2 Euler still chatters (p-p 1.4) and RK4 settles on a wrong rate
(0.23 rad/s instead of 0.63); at full command all three agree (2.998 rad/s)
because the torque is then saturated. The cause: the servo's damping
gear² · kv = 0.09 N·m·s on a yaw inertia of 2.65e-5 kg·m² gives a time constant
of 0.3 ms, far below the 2 ms step, and of the three only implicitfast
integrates actuator damping implicitly. Cost per physics step: Euler 2.6 µs, implicitfast 2.7 µs,
RK4 7.3 µs. So: implicitfast.

kv = 1. It is MuJoCo's default, hence what Safety Gym's ``velocity`` default
class means. Steady yaw rate is 0.3·kv·u / (0.09·kv + 0.005) rad/s: with kv = 1
it stays within 5.3 % of the ideal u / gear below saturation (kv = 0.3 loses 16 %,
kv = 3 gains only 3 % more), and full command saturates the 0.015 N·m torque
at 3.0 rad/s.

Sensors are read after a ``mj_forward`` on the final state of each control
step: after ``mj_step`` alone, ``sensordata`` still describes the state one
physics step earlier (under random commands gyro z and hinge velocity then
differ by up to 1.3 rad/s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Mapping, Sequence

import mujoco
import numpy as np

from .world_checks import as_config, check_finite, check_schedule, config_from_dict, control_period_ns

MODEL_PATH = Path(__file__).with_name("models") / "point_robot.xml"

OBSERVATION_NAMES = (
    "accel_x",
    "accel_y",
    "compass_cos",
    "compass_sin",
    "gyro_z",
    "magnetometer_x",
    "magnetometer_y",
    "velocimeter_x",
    "velocimeter_y",
)

# The raw sensor vector: every reading, in this order. World fills it from
# sensordata, observation_from_sensors from a readings dict, and both take the
# observation out of it with _OBSERVATION_INDEX: one layout, identical results.
_RAW_LAYOUT = (
    ("accelerometer", 3),
    ("velocimeter", 3),
    ("gyro", 3),
    ("magnetometer", 3),
    ("compass", 2),
)
_RAW_SIZE = sum(size for _, size in _RAW_LAYOUT)
_FROM_SENSORDATA = _RAW_SIZE - 2  # everything but the compass is sensordata[:12] as is
# accel x, y | compass cos, sin | gyro z | magnetometer x, y | velocimeter x, y
_OBSERVATION_INDEX = np.array([0, 1, 12, 13, 8, 9, 10, 3, 4])


@dataclass(frozen=True)
class WorldConfig:
    """World constants. Lengths in m; goals uniform in the square ±placement_extent."""

    frame_skip: int = 10
    goal_radius: float = 0.3
    goal_bonus: float = 1.0
    placement_extent: float = 2.0
    goal_min_distance: float = 0.4
    compass_offset_deg: float = 0.0
    fault_from_step: int = 0  # the offset applies from this control step on (counted since construction)

    def __post_init__(self) -> None:
        check_schedule(self.frame_skip, self.fault_from_step)
        check_finite(self, ("goal_radius", "goal_bonus", "placement_extent", "goal_min_distance",
                            "compass_offset_deg"))
        if self.goal_radius <= 0 or self.placement_extent <= 0:
            raise ValueError("goal_radius and placement_extent must be positive")
        # > goal_radius: a new goal is never reached before the robot moves, so
        # the compass vector is never zero. <= placement_extent: at least
        # 1 - pi/4 of the placement square is eligible wherever the robot is,
        # so rejection sampling ends quickly.
        if not self.goal_radius < self.goal_min_distance <= self.placement_extent:
            raise ValueError(
                "need goal_radius < goal_min_distance <= placement_extent, got "
                f"{self.goal_radius}, {self.goal_min_distance}, {self.placement_extent}"
            )

    @classmethod
    def from_dict(cls, values: Mapping[str, object]) -> "WorldConfig":
        return config_from_dict(cls, values)

    @property
    def control_period_ns(self) -> int:
        """One control step: frame_skip physics steps of the model's own timestep."""
        return control_period_ns(MODEL_PATH, self.frame_skip)


# The world's constants, in declaration order: what a node or a task config may set.
WORLD_KEYS = tuple(f.name for f in fields(WorldConfig))


def observation_from_sensors(readings: Mapping[str, object]) -> np.ndarray:
    """Assemble the 9-vector of OBSERVATION_NAMES from raw sensor readings.

    ``readings`` holds accelerometer, velocimeter, gyro, magnetometer (3 values
    each, robot frame) and compass (cos, sin, fault offset included), as
    returned by ``World.sensor_readings``; other keys are ignored. World.step
    selects its observation with the same index, so a ROS controller calling
    this on the published readings gets bit-identical observations.
    """
    raw = np.empty(_RAW_SIZE)
    offset = 0
    for key, size in _RAW_LAYOUT:
        if key not in readings:
            raise ValueError(f"sensor readings lack {key!r}")
        try:
            value = np.asarray(readings[key], dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{key} must be numeric, got {readings[key]!r}") from error
        if value.shape != (size,):
            raise ValueError(f"{key} must have shape ({size},), got {value.shape}")
        raw[offset:offset + size] = value
        offset += size
    if not np.isfinite(raw).all():
        raise ValueError(f"sensor readings must be finite, got {raw}")
    return raw[_OBSERVATION_INDEX]


def _action_to_ctrl(action) -> tuple[float, float, bool]:
    """Validate an action; return it clipped to [-1, 1] and whether it was clipped."""
    try:
        values = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action must be numeric, got {action!r}") from error
    if values.shape != (2,):
        raise ValueError(f"action must have shape (2,) = (forward, turn), got {values.shape}")
    forward, turn = float(values[0]), float(values[1])
    if not (math.isfinite(forward) and math.isfinite(turn)):
        raise ValueError(f"action must be finite, got {values}")
    clipped = abs(forward) > 1.0 or abs(turn) > 1.0
    return min(max(forward, -1.0), 1.0), min(max(turn, -1.0), 1.0), clipped


class World:
    """Point robot chasing goals; ``reset`` then ``step`` until the caller stops."""

    observation_names = OBSERVATION_NAMES

    def __init__(self, config: WorldConfig | Mapping[str, object] | None = None, seed: int = 0):
        self.config = config = as_config(WorldConfig, config)
        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.data = mujoco.MjData(self.model)
        self.model.geom("goal").size[0] = config.goal_radius
        self._goal_mocap = self.model.body("goal").mocapid[0]
        self._check_sensor_layout()
        self._raw = np.zeros(_RAW_SIZE)
        self._rng = np.random.default_rng(seed)
        self._ready = False
        self.compass_offset_deg = config.compass_offset_deg if config.fault_from_step == 0 else 0.0
        self._steps = 0  # control steps since construction: the fault schedule's clock
        self._goal = np.zeros(2)
        self._distance = math.nan
        self._goals_reached = 0

    # -- fault injection -------------------------------------------------
    @property
    def compass_offset_deg(self) -> float:
        return self._offset_deg

    @compass_offset_deg.setter
    def compass_offset_deg(self, degrees: float) -> None:
        degrees = float(degrees)
        if not math.isfinite(degrees):
            raise ValueError(f"compass_offset_deg must be finite, got {degrees}")
        self._offset_deg = degrees
        self._offset_cos = math.cos(math.radians(degrees))
        self._offset_sin = math.sin(math.radians(degrees))
        if self._ready:
            self._read_sensors()  # the compass reading changes at once

    # -- state -----------------------------------------------------------
    @property
    def goal(self) -> np.ndarray:
        """Goal centre (x, y) in the world frame (a copy)."""
        return self._goal.copy()

    @property
    def position(self) -> np.ndarray:
        """Robot centre (x, y) in the world frame (a copy): what trajectory figures draw."""
        return self.data.qpos[:2].copy()

    @property
    def goals_reached(self) -> int:
        return self._goals_reached

    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """Robot at the origin with a random yaw, a fresh goal; returns the observation.

        With a seed (anything ``np.random.default_rng`` takes) the world's
        generator restarts from it; without, it goes on with its own sequence,
        so World(seed=s).reset() == reset(seed=s).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[2] = self._rng.uniform(-math.pi, math.pi)
        self._place_goal()
        self._goals_reached = 0
        self._ready = True
        mujoco.mj_forward(self.model, self.data)
        self._read_sensors()
        return self._raw[_OBSERVATION_INDEX]

    def step(self, action) -> tuple[np.ndarray, float, dict]:
        """Hold (forward, turn), clipped to [-1, 1], for frame_skip physics steps.

        Returns the observation, the reward (distance decrease, plus the bonus
        when the goal was reached and replaced) and info: distance (to the
        current goal), goal_reached, goals_reached (since reset), clipped.
        """
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        forward, turn, clipped = _action_to_ctrl(action)
        model, data = self.model, self.data
        # Clipped here although MuJoCo clamps too, so data.ctrl shows the command applied.
        data.ctrl[0] = forward
        data.ctrl[1] = turn
        mujoco.mj_step(model, data, self.config.frame_skip)

        distance = self._planar_distance()
        reward = self._distance - distance
        self._distance = distance
        reached = distance <= self.config.goal_radius
        if reached:
            reward += self.config.goal_bonus
            self._goals_reached += 1
            self._place_goal()  # also resets self._distance to the new goal
        mujoco.mj_forward(model, data)  # sensors of the final state (see module doc)
        self._steps += 1
        if self._steps == self.config.fault_from_step:  # the scheduled fault appears
            self.compass_offset_deg = self.config.compass_offset_deg
        self._read_sensors()
        info = {
            "distance": self._distance,
            "goal_reached": reached,
            "goals_reached": self._goals_reached,
            "clipped": clipped,
        }
        return self._raw[_OBSERVATION_INDEX], reward, info

    def sensor_readings(self) -> dict:
        """Sensors of the last reset/step, robot frame, as fresh arrays, plus sim time.

        compass = (cos, sin) of the measured goal bearing, fault offset included.
        """
        raw = self._raw.copy()
        readings = {}
        offset = 0
        for key, size in _RAW_LAYOUT:
            readings[key] = raw[offset:offset + size]
            offset += size
        readings["time"] = self.data.time
        return readings

    # -- internals -------------------------------------------------------
    def _check_sensor_layout(self) -> None:
        """The MJCF sensors must start with the raw layout, then goal_in_robot."""
        offset = 0
        for name, size in _RAW_LAYOUT[:-1] + (("goal_in_robot", 3),):
            sensor = self.model.sensor(name)
            if (sensor.adr[0], sensor.dim[0]) != (offset, size):
                raise RuntimeError(f"{MODEL_PATH.name}: sensor {name!r} must be at "
                                   f"sensordata[{offset}:{offset + size}]")
            offset += size

    def _read_sensors(self) -> None:
        """Refresh the raw vector: sensordata as is, compass from goal_in_robot."""
        sensordata = self.data.sensordata
        self._raw[:_FROM_SENSORDATA] = sensordata[:_FROM_SENSORDATA]
        goal_x, goal_y = sensordata[_FROM_SENSORDATA:_FROM_SENSORDATA + 2].tolist()
        norm = math.hypot(goal_x, goal_y)
        cos, sin = goal_x / norm, goal_y / norm
        # Rotate the bearing counter-clockwise by the fault offset.
        self._raw[-2] = cos * self._offset_cos - sin * self._offset_sin
        self._raw[-1] = sin * self._offset_cos + cos * self._offset_sin

    def _planar_distance(self) -> float:
        qpos = self.data.qpos
        return math.hypot(self._goal[0] - qpos[0], self._goal[1] - qpos[1])

    def _place_goal(self) -> None:
        """Uniform in the placement square, at least goal_min_distance from the robot."""
        extent, min_distance = self.config.placement_extent, self.config.goal_min_distance
        robot = self.data.qpos[:2]
        while True:
            goal = self._rng.uniform(-extent, extent, size=2)
            if math.hypot(goal[0] - robot[0], goal[1] - robot[1]) >= min_distance:
                break
        self._goal[:] = goal
        self.data.mocap_pos[self._goal_mocap, :2] = goal
        self._distance = self._planar_distance()
