"""The ``sim_bridge`` node: the MuJoCo world on ROS 2 (sensors out, commands in, /clock, reset).

One node for both simulated robots: what differs (world, fault, sensor messages, command, executed record) is their
``robot_io.RobotIO``; ``python -m sim_bridge.node`` runs the point robot, ``python -m sim_bridge.cartpole_node`` the
cart-pole. The protocol below is the same for both.

Modes. ``lockstep``: the world advances one control step only when the command for the current step arrives, so a
run is bit-identical to the offline runner with the same seed; with ``episode_steps`` > 0 it holds after that many
steps of an episode until the learner releases it: ``~/reset`` starts the next episode from a new start (episodic
batches), ``~/proceed`` the next segment from where the robot stands (continuous batches: the world waits while the
learner updates, so what it does then is fixed, not timing). ``realtime``: the world steps on the wall clock
(× ``realtime_factor``) with the last valid command held between steps (zero-order hold), from the first command on
(until then it repeats the first observation, as lockstep does, so the robot never runs on commands that cannot
reach it yet); with no command for ``command_timeout`` seconds (a dead controller) the robot stops (zero command),
counted and reported (WARN), until commands come again.

A malformed command (NaN/Inf, a stamp off the step grid, another frame) or one from another node than
``controller_node`` is refused (``wire_guard``: counted per source, logged, on ``/diagnostics``) and changes
nothing: the last valid command stays in force. Out-of-range controls are clipped to [−1, 1] and counted. The fault
is the dynamic parameter (the point robot's ``compass_offset_deg``, the cart-pole's ``motor_efficiency``); every
other parameter is read-only (``parameters``). Holding in lockstep, the simulator says so on ``~/holding`` for the
controller's watchdog.

No silent stall: in lockstep, waiting longer than ``wait_timeout`` seconds for the controller's command or the
learner's reset logs exactly what it waits for, reports it on ``/diagnostics`` (ERROR) and ends the node with exit
code 3 (``bringup`` exits with that reason). ``/diagnostics`` (1 Hz): steps/s, real-time factor, refused commands.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from dpo_ros.nodes.command_hold import CommandHold
from dpo_ros.nodes.health import sim_health
from dpo_ros.nodes.latency import CommandLatency
from dpo_ros.nodes.ros_common import (CLOCK_QOS, DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_QOS, HISTORY_QOS, STREAM_QOS,
                                      diagnostic_array, spin_main, stamp)
from dpo_ros.nodes.publisher_identity import IdentifiedSubscription
from dpo_ros.nodes.wire import BASE_FRAME, step_to_time
from dpo_ros.nodes.wire_guard import FOREIGN, MALFORMED, Refusals
from sim_bridge.messages import reward_message
from sim_bridge.parameters import watch_fault
from sim_bridge.robot_io import CARTPOLE, POINT_ROBOT, RobotIO

STALLED_EXIT_CODE = 3
HOLD_ANNOUNCE_S = 0.1  # lockstep: how often a hold is announced to the controller (its stale_timeout is 0.5 s)
REPUBLISH_S = 0.5  # lockstep: resend the step's observation when its command is this late (lost or unmatched)


class SimBridge(Node):
    def __init__(self, robot: RobotIO = POINT_ROBOT) -> None:
        super().__init__("sim_bridge")
        self.robot = robot
        p = robot.declare(self)
        self.mode, self.episode_steps = p["mode"], int(p["episode_steps"])
        self.realtime_factor, self.wait_timeout = p["realtime_factor"], p["wait_timeout"]
        self.controller, self.wait_for_subscribers = f"/{p['controller_node']}", int(p["wait_for_subscribers"])
        self.world = robot.make_world({k: p[k] for k in robot.world_keys}, seed=int(p["seed"]))
        self.dt_ns = self.world.config.control_period_ns
        watch_fault(self, robot.fault, robot.fault_problem, self._set_fault)

        self.sensor_pubs = [self.create_publisher(t, n, STREAM_QOS) for t, n in robot.sensors]
        self.pub_reward = self.create_publisher(Vector3Stamped, "reward", HISTORY_QOS)
        self.pub_clock = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.refusals = Refusals(self.get_logger().error)
        command_type, self.command_topic = robot.command
        self.commands = IdentifiedSubscription(self, command_type, self.command_topic, STREAM_QOS,
                                               self.refusals.guarded(
            self.command_topic, self.controller, lambda m: robot.decode(m, self.dt_ns), self._on_command,
            "drives the robot", noun=f"a {self.command_topic} command"))
        self.pub_executed = self.create_publisher(*robot.executed, HISTORY_QOS)
        self.pub_holding = self.create_publisher(Header, "~/holding", STREAM_QOS)
        self.create_service(Trigger, "~/reset", lambda request, response: self._release(response, reset=True))
        self.create_service(Trigger, "~/proceed", lambda request, response: self._release(response, reset=False))
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._report, clock=steady)
        self.create_timer(HOLD_ANNOUNCE_S, self._announce_hold, clock=steady)

        self.step = int(p["first_step"])  # control steps since the run's start; stamps are step · dt
        self.episode = int(p["first_episode"])
        self.steps_in_episode = 0
        self.hold = CommandHold(p["command_timeout"])  # realtime: the command in force (zero-order hold)
        self.commands_seen = 0
        self.unstamped_seen = False  # an unstamped command has arrived (republishing stops)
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
        self.get_logger().info(f"{self.mode} {robot.name} world, seed {p['seed']}, dt {self.dt_ns / 1e6:g} ms, "
                               f"{robot.fault} {getattr(self.world, robot.fault):g}")

    def _set_fault(self, value: float) -> None:
        setattr(self.world, self.robot.fault, value)
        self.get_logger().warn(f"{self.robot.fault} set to {value:g}")

    # -- commands ---------------------------------------------------------
    @property
    def holding(self) -> bool:
        return self.mode == "lockstep" and 0 < self.episode_steps <= self.steps_in_episode

    def _on_command(self, command: tuple[Optional[int], np.ndarray]) -> None:
        """A decoded command of the controller (``wire_guard`` refused anything else). An unstamped one (the
        cart-pole's) answers the step the node last published: the first to arrive after it takes the step."""
        step, action = command
        if step is None:
            step = self.step
            self.unstamped_seen = True
        clipped = np.clip(action, -1.0, 1.0)
        if not np.array_equal(clipped, action):
            self.clipped_commands += 1
            self.get_logger().warn(f"command {action.tolist()} clipped to {clipped.tolist()}")
        if self.mode == "realtime":
            if self.ticking is None:  # the first command: the control path is up, the clock starts
                self.ticking = self.create_timer(self.dt_ns / 1e9 / self.realtime_factor, self._realtime_tick)
            self.latency.answered(step, time.perf_counter())
            if self.hold.silent_for(time.monotonic()) is not None:
                self.get_logger().info(f"commands again from {self.controller} at step {step}: the robot moves on")
            if self.hold.offer(step, clipped, time.monotonic()):
                self._record(step, clipped)
            return
        if step != self.step or self.holding:
            return  # an answer to an older observation, or the episode is over: nothing to do
        self._record(step, clipped)
        self._advance(clipped)

    def _record(self, step: int, action: np.ndarray) -> None:
        """A command executed: the record is what ``audit --bag`` checks."""
        self.commands_seen += 1
        self.pub_executed.publish(self.robot.executed_message(step, action, self.dt_ns))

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
        step) and to nothing else on a reliable stream; the controller answers a repeated observation again.
        Unstamped commands cannot say which observation they answer, so a late answer to a repeat would take the
        next step: for them only the first observation is repeated, until a command has arrived at all."""
        late = self.ticking is None and not self.holding and time.monotonic() - self.waiting_since >= REPUBLISH_S
        if late and (self.robot.stamped or not self.unstamped_seen):
            self._publish(reward=self.last_reward)

    def _realtime_tick(self) -> None:
        now, timeouts = time.monotonic(), self.hold.timeouts
        command = self.hold.current(now)
        if self.hold.timeouts > timeouts:
            self.get_logger().warn(f"no command from {self.controller} for {self.hold.silent_for(now):.2f} s: "
                                   "stopping the robot (zero command) until commands resume")
        self._advance(command)

    def _announce_hold(self) -> None:
        """Lockstep, holding for the learner: the controller's watchdog is told the stream is held, not stale."""
        if self.holding:
            self.pub_holding.publish(Header(stamp=stamp(*step_to_time(self.step, self.dt_ns)), frame_id=BASE_FRAME))

    # -- stepping ---------------------------------------------------------
    def _advance(self, command: np.ndarray) -> None:
        self.waiting_since = time.monotonic()
        _, reward, _ = self.world.step(command)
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
        return (f"waited {waited:.1f} s for the command of step {self.step} on {self.command_topic} from "
                f"{self.controller} ({self.commands_seen} commands executed, {self.refusals.total(FOREIGN)} foreign and "
                f"{self.refusals.total(MALFORMED)} malformed refused)")

    def _report(self) -> None:
        now = time.monotonic()
        elapsed, steps = now - self.reported_at, self.step - self.reported_step
        self.reported_at, self.reported_step = now, self.step
        waiting_for = self._waiting_for()
        health = sim_health(mode=self.mode, step=self.step, steps_per_s=steps / elapsed,
                            realtime_factor=steps * self.dt_ns / 1e9 / elapsed, target_factor=self.realtime_factor,
                            rejected_commands=self.refusals.total(MALFORMED),
                            foreign_commands=self.refusals.total(FOREIGN), waiting_for=waiting_for,
                            latency_s=self.latency.since_last_report(), latency_summary=self.latency.summary(),
                            dt_s=self.dt_ns / 1e9, command_timeouts=self.hold.timeouts,
                            timed_out=self.hold.silent_for(now) if self.ticking is not None else None,
                            refused=self.refusals.values())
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
        for pub, msg in zip(self.sensor_pubs, self.robot.sensor_messages(self.world, t)):
            pub.publish(msg)
        self.pub_reward.publish(reward_message(t, reward, self.episode, self.steps_in_episode))
        self.pub_clock.publish(Clock(clock=t))

    def destroy_node(self) -> None:
        if self.mode == "realtime":
            print(f"command latency over the run: {self.latency.summary()}", flush=True)  # the node's log
        super().destroy_node()


def main(args=None) -> int:
    return spin_main(lambda argv: SimBridge(), args)


def cartpole_main(args=None) -> int:
    """The cart-pole behind the same node (``python -m sim_bridge.cartpole_node``)."""
    return spin_main(lambda argv: SimBridge(CARTPOLE), args)


if __name__ == "__main__":
    raise SystemExit(main())
