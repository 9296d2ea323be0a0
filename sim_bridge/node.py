"""The ``sim_bridge`` node: the MuJoCo world on ROS 2 (sensors out, commands in, /clock, reset).

Modes. ``lockstep``: the world advances one control step only when the
command for the current step arrives, so a run is bit-identical to the offline
runner with the same seed; with ``episode_steps`` > 0 it holds after that many
steps of an episode until the learner releases it: ``~/reset`` starts the next
episode from a new start (episodic batches), ``~/proceed`` the next segment
from where the robot stands (continuous batches: the world waits while the
learner updates, so what it does then is fixed, not timing).
``realtime``: the world steps on the wall clock (× ``realtime_factor``) with
the last valid command held between steps (zero-order hold), from the first
command on (until then it repeats the first observation, as lockstep does, so
the robot never runs on commands that cannot reach it yet).

A malformed command (wrong length, NaN/Inf, a step that is not a whole number)
is rejected with its reason logged and changes nothing: the last valid command
stays in force. Out-of-range controls are clipped to [−1, 1] and counted.
The compass fault is the dynamic parameter ``compass_offset_deg``.

No silent stall: in lockstep, waiting longer than ``wait_timeout`` seconds
for the controller's command or the learner's reset logs exactly what it
waits for, reports it on ``/diagnostics`` (ERROR) and ends the node with exit
code 3 (``bringup`` exits with that reason). ``/diagnostics`` (1 Hz): steps/s,
real-time factor, refused commands.
"""
from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, MagneticField
from std_srvs.srv import Trigger

from dpo_ros.nodes.health import sim_health
from dpo_ros.nodes.latency import CommandLatency
from dpo_ros.nodes.ros_common import (DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_QOS, HISTORY_QOS, STREAM_QOS,
                                      diagnostic_array, spin_main, stamp)
from dpo_ros.nodes.publisher_identity import IdentifiedSubscription
from dpo_ros.nodes.wire import MalformedMessage, decode_command, fill_command, step_to_time
from sim_bridge.messages import reward_message, sensor_messages
from sim_bridge.world import WORLD_KEYS, World, WorldConfig

MODES = ("lockstep", "realtime")
STALLED_EXIT_CODE = 3
REPUBLISH_S = 0.5  # lockstep: resend the step's observation when its command is this late (lost or unmatched)


class SimBridge(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        world_defaults = WorldConfig()
        self.declare_parameter("seed", 0, ParameterDescriptor(description="world seed (goal and yaw sequence)"))
        self.declare_parameter("mode", "lockstep", ParameterDescriptor(description="lockstep | realtime"))
        self.declare_parameter("realtime_factor", 1.0, ParameterDescriptor(description="realtime: sim speed-up"))
        self.declare_parameter("episode_steps", 0, ParameterDescriptor(
            description="lockstep: hold after this many steps of an episode or segment until ~/reset or "
                        "~/proceed (0: never hold)"))
        self.declare_parameter("wait_timeout", 60.0, ParameterDescriptor(
            description="lockstep: wall seconds to wait for a command or a reset before giving up (0: forever)"))
        self.declare_parameter("controller_node", "controller", ParameterDescriptor(
            description="the only node whose cmd_vel commands are executed"))
        self.declare_parameter("wait_for_subscribers", 0, ParameterDescriptor(
            description="subscribers every sensor topic must have before the first observation"))
        self.declare_parameter("first_episode", 0, ParameterDescriptor(read_only=True, description=(
            "index of the first episode, and its first step, for a run that goes on after a restart")))
        self.declare_parameter("first_step", 0, ParameterDescriptor(read_only=True))
        for name in WORLD_KEYS:
            # Only the fault may change at run time; the other constants shape the world when it is built.
            descriptor = (ParameterDescriptor(
                description="goal-compass fault in degrees (counter-clockwise); may change at run time")
                if name == "compass_offset_deg" else ParameterDescriptor(read_only=True))
            self.declare_parameter(name, getattr(world_defaults, name), descriptor)
        p = {name: self.get_parameter(name).value for name in
             ("seed", "mode", "realtime_factor", "episode_steps", *WORLD_KEYS, "wait_timeout", "controller_node",
              "wait_for_subscribers", "first_episode", "first_step")}
        if p["mode"] not in MODES:
            raise ValueError(f"sim_bridge mode must be one of {MODES}, got {p['mode']!r}")
        if not p["realtime_factor"] > 0:
            raise ValueError(f"realtime_factor must be > 0, got {p['realtime_factor']}")
        self.mode, self.episode_steps = p["mode"], int(p["episode_steps"])
        self.realtime_factor, self.wait_timeout = p["realtime_factor"], p["wait_timeout"]
        self.controller, self.wait_for_subscribers = f"/{p['controller_node']}", int(p["wait_for_subscribers"])
        self.world = World({k: p[k] for k in WORLD_KEYS}, seed=int(p["seed"]))
        self.dt_ns = self.world.config.control_period_ns
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.sensor_pubs = [self.create_publisher(t, n, STREAM_QOS) for t, n in (
            (Imu, "imu"), (MagneticField, "magnetic_field"), (Vector3Stamped, "velocity"),
            (Vector3Stamped, "goal_compass"))]
        self.pub_reward = self.create_publisher(Vector3Stamped, "reward", HISTORY_QOS)
        self.pub_clock = self.create_publisher(Clock, "/clock", STREAM_QOS)
        self.commands = IdentifiedSubscription(self, TwistStamped, "cmd_vel", STREAM_QOS, self._on_command)
        self.pub_executed = self.create_publisher(TwistStamped, "~/executed_cmd_vel", HISTORY_QOS)
        self.create_service(Trigger, "~/reset", lambda request, response: self._release(response, reset=True))
        self.create_service(Trigger, "~/proceed", lambda request, response: self._release(response, reset=False))
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._report, clock=RclpyClock(clock_type=ClockType.STEADY_TIME))

        self.step = int(p["first_step"])  # control steps since the run's start; stamps are step · dt
        self.episode = int(p["first_episode"])
        self.steps_in_episode = 0
        self.command, self.command_step = np.zeros(2), -1  # last valid command (zero-order hold), its step
        self.commands_seen = 0
        self.rejected_commands = 0
        self.foreign_commands = 0
        self.clipped_commands = 0
        self.waiting_since = self.reported_at = time.monotonic()  # lockstep: since the last advance or reset
        self.reported_step = 0
        self.latency = CommandLatency()
        self.ticking = None  # realtime: the wall-clock timer, started by the first command (lockstep: never)
        self.finished, self.exit_code = False, 0
        # A run going on after a restart cannot replay its world (goal draws depend on the path driven): its
        # episodes from then on come from their own seed sequence, [seed, first_episode].
        self.world.reset(seed=[int(p["seed"]), self.episode] if self.episode else None)
        self._startup_timer = self.create_timer(0.02, self._start_when_subscribed)
        self.get_logger().info(f"{self.mode} world, seed {p['seed']}, dt {self.dt_ns / 1e6:g} ms, "
                               f"compass offset {self.world.compass_offset_deg:g}°")

    # -- parameters -------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == "compass_offset_deg":
                value = param.value
                if not isinstance(value, (int, float)) or not math.isfinite(value):
                    return SetParametersResult(successful=False, reason="compass_offset_deg must be a finite number")
        for param in params:
            if param.name == "compass_offset_deg":
                self.world.compass_offset_deg = float(param.value)  # between steps: callbacks are serialised
                self.get_logger().warn(f"compass offset set to {float(param.value):g}°")
        return SetParametersResult(successful=True)

    # -- commands ---------------------------------------------------------
    @property
    def holding(self) -> bool:
        return self.mode == "lockstep" and 0 < self.episode_steps <= self.steps_in_episode

    def _on_command(self, msg: TwistStamped, publisher) -> None:
        if publisher != self.controller:
            self.foreign_commands += 1
            self.get_logger().error(f"refused a cmd_vel command from {publisher or 'an unnamed node'}: only "
                                    f"{self.controller} drives the robot ({self.foreign_commands} refused)",
                                    throttle_duration_sec=1.0)
            return
        try:
            step, action = decode_command(msg, self.dt_ns)
        except MalformedMessage as err:
            self.rejected_commands += 1
            self.get_logger().error(f"rejected command: {err}; keeping {self.command.tolist()}")
            return
        clipped = np.clip(action, -1.0, 1.0)
        if not np.array_equal(clipped, action):
            self.clipped_commands += 1
            self.get_logger().warn(f"command {action.tolist()} clipped to {clipped.tolist()}")
        if self.mode == "realtime":
            if self.ticking is None:  # the first command: the control path is up, the clock starts
                self.ticking = self.create_timer(self.dt_ns / 1e9 / self.realtime_factor, self._realtime_tick)
            self.latency.answered(step, time.perf_counter())
            if step >= self.command_step:  # an older answer arriving late changes nothing
                self._execute(step, clipped)
            return
        if step != self.step or self.holding:
            return  # an answer to an older observation, or the episode is over: nothing to do
        self._execute(step, clipped)
        self._advance()

    def _execute(self, step: int, action: np.ndarray) -> None:
        """Put a command in force and record it: the record is what ``audit --bag`` checks."""
        self.command, self.command_step = action, step
        self.commands_seen += 1
        self.pub_executed.publish(fill_command(TwistStamped(), step, action, self.dt_ns))

    def _start_when_subscribed(self) -> None:
        """The first observation once every sensor topic has its subscribers (controller, recorder)."""
        if min(pub.get_subscription_count() for pub in self.sensor_pubs) < self.wait_for_subscribers:
            return
        self._startup_timer.cancel()
        self.waiting_since = time.monotonic()
        self._publish(reward=0.0)
        self.create_timer(REPUBLISH_S, self._republish_while_waiting)

    def _republish_while_waiting(self) -> None:
        """A command can be lost before the controller's writer has matched the simulator's reader (the first
        step) and to nothing else on a reliable stream; the controller answers a repeated observation again."""
        if self.ticking is None and not self.holding and time.monotonic() - self.waiting_since >= REPUBLISH_S:
            self._publish(reward=self.last_reward)

    def _realtime_tick(self) -> None:
        self._advance()

    # -- stepping ---------------------------------------------------------
    def _advance(self) -> None:
        self.waiting_since = time.monotonic()
        _, reward, _ = self.world.step(self.command)
        self.step += 1
        self.steps_in_episode += 1
        self._publish(reward=reward)

    def _release(self, response, reset: bool):
        """The next episode (a new start) or segment (the world as it is) at the next step stamp.

        A segment's first observation is the state the previous one held at, under a new stamp: the controller
        answers it afresh, with the θ it has taken in the meantime.
        """
        if not reset and not self.holding:
            response.success, response.message = False, f"not holding (step {self.step}): nothing to proceed from"
            return response
        self.waiting_since = time.monotonic()
        if reset:
            self.world.reset()
        self.step += 1
        self.episode += 1
        self.steps_in_episode = 0
        self._publish(reward=0.0)
        response.success = True
        response.message = f"{'episode' if reset else 'segment'} {self.episode} started at step {self.step}"
        return response

    # -- health -----------------------------------------------------------
    def _waiting_for(self) -> str:
        """What lockstep waits for, if it has waited longer than wait_timeout (else "")."""
        waited = time.monotonic() - self.waiting_since
        if self.mode != "lockstep" or not self.wait_timeout or waited <= self.wait_timeout:
            return ""
        if self.holding:
            return (f"waited {waited:.1f} s for ~/reset or ~/proceed (from the learner) at the end of episode "
                    f"{self.episode}, step {self.step}")
        return (f"waited {waited:.1f} s for the command of step {self.step} on cmd_vel from {self.controller} "
                f"({self.commands_seen} commands executed, {self.foreign_commands} foreign and "
                f"{self.rejected_commands} malformed refused)")

    def _report(self) -> None:
        now = time.monotonic()
        elapsed, steps = now - self.reported_at, self.step - self.reported_step
        self.reported_at, self.reported_step = now, self.step
        waiting_for = self._waiting_for()
        health = sim_health(mode=self.mode, step=self.step, steps_per_s=steps / elapsed,
                            realtime_factor=steps * self.dt_ns / 1e9 / elapsed, target_factor=self.realtime_factor,
                            rejected_commands=self.rejected_commands, foreign_commands=self.foreign_commands,
                            waiting_for=waiting_for, latency_s=self.latency.since_last_report(),
                            latency_summary=self.latency.summary(), dt_s=self.dt_ns / 1e9)
        self.pub_diagnostics.publish(diagnostic_array([health], self.get_clock().now().to_msg()))
        if waiting_for and self.exit_code == STALLED_EXIT_CODE:
            self.finished = True  # one period after the ERROR went out, so that it reaches its subscribers
        elif waiting_for:
            self.get_logger().fatal(f"stalled: {waiting_for}; giving up")
            self.exit_code = STALLED_EXIT_CODE

    def _publish(self, reward: float) -> None:
        self.last_reward = reward
        if self.ticking is not None:
            self.latency.published(self.step, time.perf_counter())
        t = stamp(*step_to_time(self.step, self.dt_ns))
        # Sensors first: they are the controller's critical path in lockstep; reward and clock feed the learner.
        for pub, msg in zip(self.sensor_pubs, sensor_messages(self.world.sensor_readings(), t)):
            pub.publish(msg)
        self.pub_reward.publish(reward_message(t, reward, self.episode, self.steps_in_episode))
        self.pub_clock.publish(Clock(clock=t))


    def destroy_node(self) -> None:
        if self.mode == "realtime":
            print(f"command latency over the run: {self.latency.summary()}", flush=True)  # the node's log
        super().destroy_node()


def main(args=None) -> int:
    return spin_main(lambda argv: SimBridge(), args)


if __name__ == "__main__":
    raise SystemExit(main())
