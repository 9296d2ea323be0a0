"""The ``controller`` node: a = clip(θ s) on every assembled observation, θ changed only through validated parameters.

A managed (lifecycle) node with the standard ``~/change_state`` and
``~/get_state`` services. Unconfigured: no topics. Inactive (configured):
it answers every observation with a zero command (hold), which is not a
policy action and is not published as a transition. Active: the policy.
Shutting down ends the process. It acts only on sensor data published by
the interface's publishers of each topic (publisher identity, ``publisher_identity``); data from any other
node is refused and counted. ``/diagnostics`` at 1 Hz (``health``).

θ is the DOUBLE_ARRAY parameter ``theta`` (row-major ``theta_rows`` ×
``theta_cols``). Every update is checked by an on-set-parameters callback —
length, finite values, a per-update step bound ``max_theta_step`` — and a
rejected one is answered with its reason and changes nothing. An accepted θ
takes effect at the next control step under a new policy version, announced
on the latched ``policy_updates`` topic. Every policy action is published on
``transitions`` (step, version, observation, action) for the learner and the
audit. The robot is the interface file of the ``interface`` parameter (default: the robot-adaptation task
config's, ``dpo_ros.interface``): θ's shape and the factory θ, the observation topics and how they are joined
into one observation per step, the allowed publishers, the command message. If sensor data goes stale for
``stale_timeout`` wall seconds or an
observation holds NaN/Inf, the controller commands zero and says so; it
resumes when valid data returns. Those safety stops are not policy actions
and are not published as transitions. A lockstep simulator holding for the
learner announces it on ``sim_bridge/holding`` (every 0.1 s, the held step's
stamp): while announcements naming the step last observed keep coming, the
stream is held, not stale. Every subscription goes through ``wire_guard``.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64MultiArray, Header

from ..core import LinearPolicy
from ..interface.alignment import make_join
from ..interface.commands import CommandCodec
from ..interface.fields import message_class
from ..interface.observations import ObservationDecoder, finite_or_reason
from ..interface.stamps import stamp_of
from .controller_parameters import declare_controller_parameters
from .delivery import flush
from .publisher_identity import IdentifiedSubscription
from .health import controller_health
from .ros_common import (DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_QOS, HISTORY_QOS, LATCHED_QOS, STREAM_QOS,
                         diagnostic_array, qos_named, spin_main, stamp_ns)
from .run_store import read_versions
from .theta_validation import executed_versions, validate_theta
from .wire import encode_policy_update, encode_transition
from .wire_guard import FOREIGN, Refusals


class Controller(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("controller")
        self.interface = robot = declare_controller_parameters(self)
        rows, cols = robot.theta_shape
        self.policy = LinearPolicy(cols, robot.action_low, robot.action_high)
        self.hold = np.zeros(rows)
        initial, reason = validate_theta(self.get_parameter("theta").value, np.zeros((rows, cols)), np.inf)
        if initial is None:
            raise ValueError(f"initial theta rejected: {reason}")
        self.theta, self.pending, self.version = initial, None, self.get_parameter("first_version").value
        # Every version's θ: a rollback to one of them is exempt from the step bound.
        self.executed = executed_versions(self._stored_versions(), rows * cols)
        self.executed.add(initial)
        self.dt_ns = int(round(self.get_parameter("dt").value * 1e9))
        sim = self.get_parameter("sim_node").value
        self.publishers_of = {topic: (f"/{sim}",) if sim else tuple(f"/{n}" for n in names)
                              for topic, names in robot.publishers.items()}
        holding = f"{sim}/holding" if sim else robot.episodes.holding
        self.holding = None if holding is None else (f"/{holding}", self.publishers_of.get(holding, (f"/{sim}",)))
        self.decoder, self.codec = ObservationDecoder(robot), CommandCodec(robot.actions)
        # A lockstep simulator repeats an unanswered observation: the answer goes again once per repeat.
        self.repeat_topic = robot.observation_topics[-1] if robot.timing.alignment == "exact" else None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self.active = False
        self.configured = False
        self.stopped = False  # commanding zero because of stale or invalid data
        self.last_step = None  # no observation yet
        self.safety_stops = self.rejected_updates = 0
        self.refusals = Refusals(self.get_logger().error)
        self.held_until = 0.0  # monotonic time until which the simulator's last hold announcement holds
        self.last_rejection = None  # reason of the latest θ request, cleared by an accepted one
        self.finished = False  # spin_main's loop ends after the shutdown transition
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._report, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"policy version {self.version}, |θ|max {np.abs(self.theta).max():.3g}; unconfigured")

    # -- lifecycle --------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        robot, guarded = self.interface, self.refusals.guarded
        self.join = make_join(robot)
        stream = qos_named(robot.timing.qos["observations"])
        self.subscriptions_ = [IdentifiedSubscription(self, message_class(robot.topic_type(topic)), topic, stream,
                                                      guarded(topic, self.publishers_of[topic], lambda m, t=topic: (
                                                          stamp_of(m), self.decoder.values(t, m)),
                                                          lambda value, t=topic: self._add(t, *value),
                                                          "feeds the controller", noun=f"{topic} data"))
                               for topic in robot.observation_topics]
        if self.holding is not None:
            topic, publishers = self.holding
            self.subscriptions_.append(IdentifiedSubscription(self, Header, topic, STREAM_QOS, guarded(
                topic, publishers, lambda m: stamp_ns(m.stamp) // self.dt_ns, self._held_at, "feeds the controller")))
        self.pub_cmd = self.create_publisher(self.codec.cls, robot.actions.topic,
                                             qos_named(robot.timing.qos["actions"]))
        self.pub_transition = self.create_publisher(Float64MultiArray, "transitions", HISTORY_QOS)
        self.pub_update = self.create_publisher(Float64MultiArray, "policy_updates", LATCHED_QOS)
        self.pub_update.publish(Float64MultiArray(data=encode_policy_update(self.version, self.theta)))
        self.last_data = time.monotonic()
        self.last_step, self.stopped, self.last_command = None, False, None
        self.command_readers = self.get_parameter("wait_for_command_readers").value
        self.readers_matched = self.command_readers == 0
        self.watchdog = self.create_timer(0.05, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.configured = True
        self.get_logger().info("configured: inactive, holding (commanding zero)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info(f"active: policy version {self.version} drives the robot")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = self.stopped = False  # a hold commands zero anyway
        self.get_logger().warn("inactive: holding (commanding zero)")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        if self.configured:
            self._release()
        self.finished = True
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        for sub in self.subscriptions_:
            sub.destroy()
        publishers = (self.pub_cmd, self.pub_transition, self.pub_update)
        flush(publishers, self.get_logger())  # the recorder and the learner have every version and transition
        for pub in publishers:
            self.destroy_publisher(pub)
        self.destroy_timer(self.watchdog)
        self.configured = False

    # -- θ updates --------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validation only: ROS applies none of an atomic request if this rejects it, so nothing changes here."""
        for param in params:
            if param.name == "theta":
                _, reason = validate_theta(param.value, self._latest_theta(),
                                           self.get_parameter("max_theta_step").value, self.executed)
                if reason:
                    self.get_logger().error(f"rejected theta update: {reason}")
                    self.rejected_updates += 1  # bookkeeping for /diagnostics; θ itself is untouched
                    self.last_rejection = reason
                    return SetParametersResult(successful=False, reason=reason)
            elif param.name == "max_theta_step" and not (isinstance(param.value, float) and param.value > 0):
                return SetParametersResult(successful=False, reason="max_theta_step must be a float > 0")
            elif param.name == "stale_timeout" and not (isinstance(param.value, float) and param.value > 0):
                return SetParametersResult(successful=False, reason="stale_timeout must be a float > 0")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        """The effect of a request every parameter of which was accepted: the new θ waits for the next step."""
        for param in params:
            if param.name == "theta":
                self.pending, _ = validate_theta(param.value, self._latest_theta(), np.inf)
                self.last_rejection = None

    def _latest_theta(self) -> np.ndarray:
        """A second update before the next step is bounded against the first one, not the θ in force."""
        return self.pending if self.pending is not None else self.theta

    def _apply_pending(self) -> None:
        if self.pending is None:
            return
        self.theta, self.pending = self.pending, None
        self.executed.add(self.theta)
        self.version += 1
        self.pub_update.publish(Float64MultiArray(data=encode_policy_update(self.version, self.theta)))
        self.get_logger().info(f"policy version {self.version} in force")

    def _stored_versions(self) -> dict:
        path = self.get_parameter("executed_versions").value
        return read_versions(Path(path)) if path else {}

    # -- sensors ----------------------------------------------------------
    def _held_at(self, step: int) -> None:
        """The simulator holds at ``step`` (lockstep, waiting for the learner): the stream is not stale while the
        announcements go on and name the step last observed."""
        if step == self.last_step:
            self.held_until = time.monotonic() + self.get_parameter("stale_timeout").value

    def _add(self, topic: str, t_ns: int, values: tuple) -> None:
        if not self.readers_matched:  # the simulator repeats an unanswered observation: nothing is lost
            self.readers_matched = self.pub_cmd.get_subscription_count() >= self.command_readers
            if not self.readers_matched:
                return
        if topic == self.repeat_topic and self.last_command is not None and t_ns == self.last_command[0]:
            self.pub_cmd.publish(self.last_command[1])  # the simulator repeated the step: the answer was lost
            return
        complete = self.join.add(topic, t_ns, values)
        if complete is None:
            return
        t_ns, parts = complete
        step = t_ns // self.dt_ns
        self.last_data, self.last_step = time.monotonic(), step
        observation, reason = finite_or_reason(self.decoder.vector(parts))
        if observation is None:
            self._stop(step, t_ns, f"invalid sensor data at step {step}: {reason}")
            return
        if self.stopped:
            self.stopped = False
            self.get_logger().info(f"valid sensor data again at step {step}: policy resumes")
        if not self.active:
            self._command(step, t_ns, self.hold)
            return
        self._apply_pending()
        action = self.policy.act(self.theta, observation[None, :])[0]
        self._command(step, t_ns, action)
        self.pub_transition.publish(Float64MultiArray(data=encode_transition(step, self.version, observation, action)))

    # -- safety -----------------------------------------------------------
    def _stop(self, step: int, t_ns: int, why: str) -> None:
        self.safety_stops += 1
        if not self.stopped:
            self.get_logger().warn(f"{why}; commanding zero until valid data returns")
        self.stopped = True
        self._command(step, t_ns, self.hold)

    def _command(self, step: int, t_ns: int, action: np.ndarray) -> None:
        """One command per completed observation (an unstamped command is paired with its step by order)."""
        self.last_command = (t_ns, self.codec.encode(step, action, self.dt_ns))
        self.pub_cmd.publish(self.last_command[1])

    def _report(self) -> None:
        health = controller_health(
            state="active" if self.active else "inactive" if self.configured else "unconfigured",
            version=self.version, safety_stops=self.safety_stops, stopped=self.stopped,
            rejected_updates=self.rejected_updates, last_rejection=self.last_rejection,
            foreign_messages=self.refusals.total(FOREIGN), held=self._held(), refused=self.refusals.values(),
            data_age=None if self.last_step is None else time.monotonic() - self.last_data)
        self.pub_diagnostics.publish(diagnostic_array([health], self.get_clock().now().to_msg()))

    def _watchdog(self) -> None:
        idle = time.monotonic() - self.last_data
        if self.last_step is None or not self.active:
            return  # lockstep waits for the first observation; a command now would move the robot unasked
        if idle > self.get_parameter("stale_timeout").value and not self.stopped and not self._held():
            self._stop(self.last_step, self.last_step * self.dt_ns, f"no sensor data for {idle:.2f} s")

    def _held(self) -> bool:
        return time.monotonic() < self.held_until


def main(args=None) -> int:
    return spin_main(lambda argv: Controller(), args)


if __name__ == "__main__":
    raise SystemExit(main())
