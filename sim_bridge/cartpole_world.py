"""The cart-pole world of the cartpole-adaptation task, no ROS.

The robot (``models/cartpole.xml``: the classic benchmark's cart 1.0 kg, pole
0.1 kg × 1.0 m, 10 N per unit of command) balances its pole upright on a
2 × 2.4 m rail. Each control step holds the action for ``frame_skip`` physics
steps of 2 ms (50 Hz by default, the benchmark's 20 ms) and returns the four
joint readings (``OBSERVATION_NAMES``): cart position (m), cart velocity
(m/s), pole angle (rad, 0 upright, positive towards +x), pole angular
velocity (rad/s) — what ``sensor_msgs/JointState`` carries for the joints
``cart`` and ``pole``. The action, in [−1, 1], is the cart force / 10 N.

The fault is the cart motor's efficiency: it delivers ``motor_efficiency`` of
the commanded force (1: healthy; the task's fault is 0.6), from control step
``fault_from_step`` on (counted since construction, as the point robot's).

Randomness is the world's own seeded generator, never the learner's:

* perturbed starts: ``reset`` draws each of the four readings uniformly in
  ±``start_*``;
* pushes: every ``push_period`` control steps since the reset (0: none) the
  pole's angular velocity changes at once by a draw uniform in
  ±``push_speed`` rad/s — a tap on the pole, at fixed, documented times, so
  a robot that runs on (continuous batches) always has something to balance
  against. A push happens after the step's physics, so the observation of
  that step already shows it.

Reward of a step: ``−min(1, q)`` with q = (x / position_scale)² +
(φ / angle_scale)² of the state reached: 0 upright over the rail's centre,
negative as the pole leans or the cart strays, −1 at worst (the saturation
bounds the cost of a fallen pole or a cart at the end of the rail). It
depends on the observation only; velocities and force are not charged, so a
stronger push that brings the pole back sooner earns more.

Integrator implicitfast, as the point robot's (no velocity servo here, so any
of MuJoCo's would do; one choice for both worlds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Mapping, Sequence

import mujoco
import numpy as np

from .world_checks import as_config, check_finite, check_schedule, config_from_dict, control_period_ns

MODEL_PATH = Path(__file__).with_name("models") / "cartpole.xml"
JOINT_NAMES = ("cart", "pole")
OBSERVATION_NAMES = ("cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity")
NEWTONS_PER_COMMAND = 10.0  # the cart force of a full command (models/cartpole.xml's ctrlrange)


@dataclass(frozen=True)
class CartPoleConfig:
    """World constants. Lengths in m, angles in rad, speeds per second."""

    frame_skip: int = 10
    motor_efficiency: float = 1.0  # share of the commanded force the motor delivers (the fault: < 1)
    fault_from_step: int = 0  # the efficiency applies from this control step on (counted since construction)
    start_position: float = 0.5
    start_velocity: float = 0.5
    start_angle: float = 0.15
    start_angular_velocity: float = 0.5
    push_period: int = 100  # control steps between pushes (0: never)
    push_speed: float = 1.0
    fall_angle: float = 0.8  # a pole leaning further (rad, ≈ 46°) is caught and stood up at a new start
    position_scale: float = 1.0
    angle_scale: float = 0.2

    def __post_init__(self) -> None:
        check_schedule(self.frame_skip, self.fault_from_step)
        numbers = [f.name for f in fields(self) if f.type == "float"]
        check_finite(self, numbers)
        if not 0.0 <= self.motor_efficiency <= 1.0:
            raise ValueError(f"motor_efficiency must be in [0, 1], got {self.motor_efficiency}")
        negative = [n for n in numbers if getattr(self, n) < 0]
        if negative:
            raise ValueError(f"{', '.join(negative)} must be >= 0")
        if self.position_scale <= 0 or self.angle_scale <= 0 or self.fall_angle <= 0:
            raise ValueError("position_scale, angle_scale and fall_angle must be > 0")
        if not isinstance(self.push_period, int) or isinstance(self.push_period, bool) or self.push_period < 0:
            raise ValueError(f"push_period must be an integer >= 0, got {self.push_period!r}")

    @classmethod
    def from_dict(cls, values: Mapping[str, object]) -> "CartPoleConfig":
        return config_from_dict(cls, values)

    @property
    def control_period_ns(self) -> int:
        return control_period_ns(MODEL_PATH, self.frame_skip)


CARTPOLE_KEYS = tuple(f.name for f in fields(CartPoleConfig))


def balance_reward(states: np.ndarray, position_scale: float, angle_scale: float) -> np.ndarray:
    """−min(1, (x / position_scale)² + (φ / angle_scale)²) of each state (n, 4): the world's reward of the step
    that reached it, and what a learner that knows the reward evaluates for fictitious states."""
    states = np.asarray(states, dtype=np.float64)
    q = (states[:, 0] / position_scale) ** 2 + (states[:, 2] / angle_scale) ** 2
    return -np.minimum(1.0, q)


def _command(action) -> tuple[float, bool]:
    """Validate an action; return it clipped to [-1, 1] and whether it was clipped."""
    try:
        values = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action must be numeric, got {action!r}") from error
    if values.shape != (1,):
        raise ValueError(f"action must have shape (1,) = (cart force / {NEWTONS_PER_COMMAND:g} N,), got {values.shape}")
    command = float(values[0])
    if not math.isfinite(command):
        raise ValueError(f"action must be finite, got {values}")
    return min(max(command, -1.0), 1.0), abs(command) > 1.0


class CartPoleWorld:
    """Cart-pole balancing; ``reset`` then ``step`` until the caller stops."""

    observation_names = OBSERVATION_NAMES

    def __init__(self, config: CartPoleConfig | Mapping[str, object] | None = None, seed: int = 0):
        self.config = config = as_config(CartPoleConfig, config)
        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.data = mujoco.MjData(self.model)
        self._rng = np.random.default_rng(seed)
        self._ready = False
        self.motor_efficiency = config.motor_efficiency if config.fault_from_step == 0 else 1.0
        self._steps = 0  # control steps since construction: the fault schedule's clock
        self._steps_since_reset = 0
        self.falls = 0  # poles caught since construction

    @property
    def motor_efficiency(self) -> float:
        return self._efficiency

    @motor_efficiency.setter
    def motor_efficiency(self, share: float) -> None:
        share = float(share)
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"motor_efficiency must be in [0, 1], got {share}")
        self._efficiency = share

    def observation(self) -> np.ndarray:
        qpos, qvel = self.data.qpos, self.data.qvel
        return np.array([qpos[0], qvel[0], qpos[1], qvel[1]])

    def joint_state(self) -> dict:
        """What JointState carries: names, positions, velocities (fresh lists) and the sim time."""
        return {"name": list(JOINT_NAMES), "position": self.data.qpos[:2].tolist(),
                "velocity": self.data.qvel[:2].tolist(), "time": self.data.time}

    def set_state(self, observation) -> None:
        """Put the cart and pole at ``observation`` (the four readings), as the start of an episode."""
        mujoco.mj_resetData(self.model, self.data)
        x, v, angle, omega = np.asarray(observation, dtype=np.float64)
        self.data.qpos[:] = x, angle
        self.data.qvel[:] = v, omega
        mujoco.mj_forward(self.model, self.data)
        self._steps_since_reset = 0
        self._ready = True

    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """A perturbed start; returns the observation. ``seed`` as ``World.reset``'s: World(seed=s).reset() ==
        reset(seed=s)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._perturbed_start()
        return self.observation()

    def _perturbed_start(self) -> None:
        c = self.config
        spread = np.array([c.start_position, c.start_velocity, c.start_angle, c.start_angular_velocity])
        self.set_state(self._rng.uniform(-spread, spread))

    def step(self, action) -> tuple[np.ndarray, float, dict]:
        """Hold the command, clipped to [-1, 1], times the motor's efficiency, for frame_skip physics steps.

        Returns the observation, the reward and info: force (N, delivered), pushed (the push of this step in
        rad/s, 0 without), fell (the pole was caught: the observation is the new start), clipped.
        """
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        command, clipped = _command(action)
        # The commanded force first, as a command in N over ROS is (its command / 10 N × 10 N is that force again),
        # then the share of it the motor delivers.
        force = command * NEWTONS_PER_COMMAND * self._efficiency
        self.data.ctrl[0] = force
        mujoco.mj_step(self.model, self.data, self.config.frame_skip)
        self._steps += 1
        self._steps_since_reset += 1
        if self._steps == self.config.fault_from_step:  # the scheduled fault appears
            self.motor_efficiency = self.config.motor_efficiency
        pushed = 0.0
        period = self.config.push_period
        if period and self._steps_since_reset % period == 0:
            pushed = float(self._rng.uniform(-self.config.push_speed, self.config.push_speed))
            self.data.qvel[1] += pushed
            mujoco.mj_forward(self.model, self.data)
        reached = self.observation()
        reward = self.reward(reached)
        fell = abs(reached[2]) > self.config.fall_angle
        if fell:
            self.falls += 1
            self._perturbed_start()
        info = {"force": force, "pushed": pushed, "fell": fell,
                "clipped": clipped}
        return self.observation(), reward, info

    def reward(self, obs: np.ndarray) -> float:
        return float(balance_reward(obs[None, :], self.config.position_scale, self.config.angle_scale)[0])
