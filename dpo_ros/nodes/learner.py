"""The ``learner`` node: batches of deterministic experience in, validated θ updates out.

A managed (lifecycle) node. Configured, it takes in the wire; active, it
learns: a batch is ``batch.episodes`` episodes (episodic) or one segment of
``episodes × steps`` steps (continuous); then ``DPO.update`` runs in a worker
thread (the executor keeps serving), θ′ goes to the controller through
SetParameters, a rejection is recorded with its reason and the old θ stays.
With ``sim_holds`` (lockstep) the simulator holds at the end of every episode
or segment until the learner releases it (``~/reset`` or ``~/proceed``), so
the world waits during an update and a run is the offline runner's exactly;
without (realtime, continuous) the robot keeps moving under the old θ and a
batch is the first unbroken window of the new version. Inactive (paused):
no batch is counted and nothing is pushed — the robot goes on under the θ in
force and the learner keeps releasing the simulator; an update already
computed waits for reactivation. ``/diagnostics`` at 1 Hz (``health``).
It takes ``transitions`` and ``policy_updates`` from ``controller_node`` only
and the robot interface's reward topic from its publishers (or ``sim_node``, when set) only, decoded or refused
(``wire_guard``); the simulator's reset and proceed services are the interface's ``episodes``.

In shadow mode (``--shadow`` or the parameter ``shadow``) every update is computed and published on
``/learner/proposals`` with the guard's verdict (``shadow``), and nothing is pushed: the robot runs the θ it
started with, and the learner goes on from it.

Everything is persisted as it happens (``learner_progress``); a restarted
learner resumes from its run directory, sent what it missed by the
transient-local history of the topics.
"""
from __future__ import annotations

import argparse
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..interface.reward import RewardReader
from ..learning.agent import DPOAgent
from ..learning.recovery import recovery_text
from ..learning.robot_task import interface_setup
from ..learning.rollout import Rollout
from .delivery import Delivery
from .episode_assembly import rollout_arrays
from .finish import finish_run
from .health import learner_health
from .learner_parameters import declare_learner_parameters, robot_interface, run_config
from .learner_progress import LearnerProgress
from .publisher_identity import IdentifiedSubscription
from .ros_common import (DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_QOS, HISTORY_QOS, LATCHED_QOS, diagnostic_array, qos_named,
                         spin_main)
from .shadow import REASON as SHADOW_REASON, proposal_text
from .step_buffers import StepBuffers
from .theta_push import ThetaPush
from .wire import decode_policy_update, decode_reward, decode_transition
from .wire_guard import Refusals

MAX_STALE_SEGMENTS = 3
DELIVERY_TIMEOUT_S = 30.0  # discovery under a load of 14 took seconds, not tens of seconds
DRAIN_PERIOD_S = 0.02  # the hidden readers' fallback drain: the learner is off the control loop's critical path
UPDATE_NICENESS = 10
SERVICE_TYPES = {"reset": Trigger, "proceed": Trigger, "get_parameters": GetParameters,
                 "set_parameters": SetParameters}
NOTES = {"rollback": "  (rollback)", "excite": "  (excitation)"}


class Learner(LifecycleNode):
    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__("learner")
        declare_learner_parameters(self, options.run_dir or "")
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        store, self.config = run_config(self)
        self.shadow = bool(options.shadow or value("shadow"))
        b = self.config["batch"]
        self.episodic, self.held = b["mode"] == "episodic", b["mode"] == "episodic" or value("sim_holds")
        self.segments_per_batch = int(b["episodes"]) if self.episodic else 1
        self.segment_steps = int(b["steps"]) * (1 if self.episodic else int(b["episodes"]))
        self.robot = robot_interface(self, self.config)
        self.setup = interface_setup(self.config, self.robot)
        self._load(store)
        dt = self.get_parameter_or("dt").value
        self.dt_ns = self.robot.timing.control_period_ns if dt is None else int(round(dt * 1e9))
        self.controller, sim = f"/{value('controller_node')}", value("sim_node")
        self.reward = RewardReader(self.robot)
        self.rewarders = (f"/{sim}",) if sim else tuple(f"/{n}" for n in self.robot.publishers[self.reward.topic])
        episodes = self.robot.episodes
        self.refusals = Refusals(self.get_logger().error)
        self.service_names = {name: f"{self.controller}/{name}" for name in ("get_parameters", "set_parameters")}
        for name, service in (("reset", episodes.reset), ("proceed", episodes.proceed)):
            if sim or service:
                self.service_names[name] = f"/{sim}/{name}" if sim else f"/{service}"
        release = "reset" if self.episodic else "proceed"
        if self.held and release not in self.service_names:
            raise ValueError(f"batches the simulator holds are released by its {release} service: the interface "
                             f"{self.robot.path} declares no episodes.{release}")
        # Realtime, the updates yield the cores to the control loop (the robot moves meanwhile); in lockstep the
        # world waits for them, so they run at full priority (niced, they took 2.9× as long under a load of 6).
        niceness = 0 if value("sim_holds") else UPDATE_NICENESS
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dpo_update", initializer=lambda:
                                       os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), niceness))
        self.buffers, self.pending, self.phase = StepBuffers(), None, "unconfigured"
        self.active = self.paused = self.started = False  # started: active once since configured
        self.exit_code, self.finished, self.stale, self.released, self.computed = 0, False, 0, -1, None
        self.rejected, self.update_seconds, self.settle_seconds = None, None, value("settle_seconds")
        self.proposal_readers = value("proposal_readers")
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.pub_proposals = self.create_publisher(String, "~/proposals", LATCHED_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._report, clock=Clock(clock_type=ClockType.STEADY_TIME))
        p = self.progress
        self.get_logger().info(f"run {store.root}: iteration {p.iteration}/{self.config['iterations']}, policy "
                               f"version {p.version}, {len(p.batch)} segment(s) of this batch stored; unconfigured")

    def _load(self, store) -> None:
        """The agent and the run's progress as stored: at start, and after a cleanup (as a restart would)."""
        self.agent = DPOAgent(self.config, self.setup)
        self.progress = LearnerProgress(store, self.agent, self.setup, self.config)

    # -- lifecycle --------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        b, size = self.buffers, self.agent.theta.size
        actions, observations = self.agent.theta.shape
        self.wire = [IdentifiedSubscription(self, msg_type, topic, qos, self.refusals.guarded(
            topic, publisher, decode, use, "feeds the learner"), drain_period_s=DRAIN_PERIOD_S)
            for msg_type, topic, qos, publisher, decode, use in (
                (Float64MultiArray, "transitions", HISTORY_QOS, self.controller,
                 lambda m: decode_transition(m.data, observations, actions),
                 lambda t: b.add_transition(*t)),
                (self.reward.cls, self.reward.topic, qos_named(self.robot.timing.qos["reward"]), self.rewarders,
                 lambda m: decode_reward(m, self.dt_ns, self.reward), lambda r: b.add_reward(*r)),
                (Float64MultiArray, "policy_updates", LATCHED_QOS, self.controller,
                 lambda m: decode_policy_update(m.data, size), lambda v: self.progress.add_version(*v)))]
        # Service calls are asynchronous and polled by the tick: the single-threaded executor never blocks.
        self.clients_ = {name: self.create_client(SERVICE_TYPES[name], service)
                         for name, service in self.service_names.items()}
        self.settle_until, self.batch_started = time.monotonic() + self.settle_seconds, time.monotonic()
        self.phase = "settling"
        self.ticker = self.create_timer(0.005, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for subscription in self.wire:
            subscription.destroy()
        for client in self.clients_.values():
            self.destroy_client(client)
        self.destroy_timer(self.ticker)
        self.pool.submit(lambda: None).result()  # an update in flight ends; it is dropped with the rest
        self._load(self.progress.store)
        self.phase, self.pending, self.computed, self.buffers = "unconfigured", None, None, StepBuffers()
        self.paused = self.started = False
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = self.started = True  # the tick resumes a paused run
        self.get_logger().info(f"active: learning from iteration {self.progress.iteration}")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.get_logger().warn("inactive: learning paused (no batch counted, no update pushed)")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.finished = True
        return TransitionCallbackReturn.SUCCESS

    # -- the state machine ---------------------------------------------------
    def _tick(self) -> None:
        if self.phase == "delivering":
            return self._deliver()
        if self.phase in ("done", "unconfigured") or self.phase == "settling" and time.monotonic() < self.settle_until:
            return
        if self.phase == "settling":
            self.phase = "collecting"
            if len(self.progress.batch) >= self.segments_per_batch:
                self._start_update()
            return
        if self.pending is not None and not self.pending.done():
            return
        if not self.active and not self.started:
            return  # configured, never active yet: the world holds for it and nothing it sent is dropped
        if not self.active and self.phase in ("collecting", "paused", "updating"):
            self._pause()
        elif self.paused and self.phase in ("collecting", "paused"):  # a release may have been under way
            self._resume()
        else:
            {"collecting": self._collect, "updating": self._finish_update, "pushing": self._finish_push,
             "releasing": self._finish_release}[self.phase]()

    def _pause(self) -> None:
        """Inactive: an update computed is kept for later; the simulator is released, what it sends dropped."""
        if self.phase == "updating":
            self.computed, self.pending = self.pending, None
        self.phase, self.paused = "paused", True
        self._release_if_holding(any_segment=True)
        self.buffers.forget_before(self.buffers.latest_step())

    def _resume(self) -> None:
        """Active again: what ran while paused is not counted; the batch goes on with what comes next."""
        self.progress.next_segment = max(self.progress.next_segment, self.buffers.latest_segment() + 1)
        self.buffers.forget_before(self.buffers.latest_step() + (0 if self.held else 1))  # keep a hold in sight
        self.phase, self.buffers.fresh, self.paused = "collecting", True, False
        if self.computed is not None:
            self.phase, self.pending, self.computed = "updating", self.computed, None

    def _collect(self) -> None:
        if not self.buffers.take_fresh():
            return
        p = self.progress
        if not self.held:
            found = self.buffers.window(p.version, self.segment_steps)
        else:
            found = self.buffers.segment(p.next_segment, self.segment_steps)
            if found is None:
                self._release_if_holding(any_segment=False)
                return
            p.next_segment += 1
        if found is None:
            return
        start, record = found
        self.buffers.forget_before(start + self.segment_steps)  # the last step stays: it shows a hold
        ran = p.other_versions(record)
        if ran is not None:
            self.stale += 1
            self.get_logger().error(f"segment from step {start} was run by policy version(s) {ran}, expected "
                                    f"{p.version}: not used, collecting another")
            if self.stale >= MAX_STALE_SEGMENTS:
                self.get_logger().fatal(f"{self.stale} segments in a row ran another policy version than the "
                                        "controller accepted: stopping (is a second learner running?)")
                self.exit_code, self.finished = 1, True
            else:
                p.save()
                self._release()
            return
        self.stale = 0
        p.store_segment(p.next_segment - 1 if self.held else start, record)
        if len(p.batch) >= self.segments_per_batch:
            self._start_update()
        else:
            self._release()

    def _release_if_holding(self, any_segment: bool) -> None:
        """Release a simulator that holds at a segment's end: after a restart, a pause, or while paused."""
        held = self.buffers.holding_at(self.segment_steps) if self.held else None
        if held is not None and held > self.released and (any_segment or held == self.progress.next_segment - 1):
            self._release()

    def _release(self) -> None:
        """The next episode (reset) or segment (proceed) of the simulator; a running one is left to run."""
        held = self.buffers.holding_at(self.segment_steps)
        if not self.held or not self.episodic and held is None:
            self.phase = "collecting"
            return
        client = self.clients_["reset" if self.episodic else "proceed"]
        if not client.service_is_ready():
            self.buffers.fresh = True  # look again on the next tick
            return
        self.released = self.buffers.latest_segment() if held is None else held
        self.phase, self.pending = "releasing", client.call_async(Trigger.Request())

    def _finish_release(self) -> None:
        result, self.pending = self.pending.result(), None
        if not result.success:
            self.get_logger().error(f"sim release failed: {result.message}")
        self.phase = "collecting"

    def _start_update(self) -> None:
        records = [self.progress.batch[k] for k in sorted(self.progress.batch)]
        self.rollout = Rollout(**rollout_arrays(records))
        self.collected = time.monotonic() - self.batch_started
        self.theta_before = self.agent.theta.copy()
        self.phase, self.pending = "updating", self.pool.submit(self._update, self.rollout)

    def _update(self, rollout: Rollout) -> float:
        start = time.perf_counter()
        self.agent.learn(rollout)
        return time.perf_counter() - start

    def _finish_update(self) -> None:
        self.update_seconds, self.pending = self.pending.result(), None
        self.proposed = self.agent.theta.copy()
        if self.shadow:
            p, step = self.progress, self.agent.last_step
            self.pub_proposals.publish(String(data=proposal_text(
                p.iteration, p.version, step.decision, step.reason, float(np.mean(self.setup.returns(self.rollout))),
                self.theta_before, self.proposed)))
            self._record(accepted=False, reason=SHADOW_REASON)
            return
        if np.array_equal(self.proposed, self.theta_before):
            self._record(accepted=False, reason="unchanged: the update kept θ, nothing to push")
            return
        self.push = ThetaPush(self.clients_["get_parameters"], self.clients_["set_parameters"], self.proposed)
        self.phase, self.pending = "pushing", self.push.future

    def _finish_push(self) -> None:
        outcome, self.pending = self.push.advance(), self.push.future
        if outcome is not None:
            self.pending = None
            self._record(*outcome)

    def _record(self, accepted: bool, reason: str) -> None:
        p, step = self.progress, self.agent.last_step
        changed = not np.array_equal(self.proposed, self.theta_before)
        p.record(self.rollout, step, self.theta_before, self.proposed, accepted, reason, self.update_seconds,
                 self.collected, refuser="shadow mode" if self.shadow else "the controller")
        refused_here = changed and not accepted and not self.shadow
        self.rejected = f"{step.decision} refused: {reason}" if refused_here else None
        if self.rejected:
            self.get_logger().error(f"controller rejected θ of iteration {p.iteration - 1} ({step.decision}): "
                                    f"{reason}; θ in force stays, and the guard knows")
        if step.decision in ("rollback", "kept") or step.reason:
            self.get_logger().warn(f"iteration {p.iteration - 1}: {step.decision}: {step.reason}")
        note = f"  (shadow: {step.decision})" if self.shadow else "  (rejected)" if self.rejected else NOTES.get(
            step.decision, "" if accepted else "  (unchanged)")
        print(p.progress_line(note), flush=True)
        self.batch_started = time.monotonic()
        if p.done:
            self.phase = "done"
            finish_run(p.store, self.config, p.history, p.references(), self.robot, self.refusals.values())
            self.get_logger().info(f"run complete: {p.store.root}")
            self.phase, self.delivery = "delivering", Delivery(self.pub_proposals, self.proposal_readers,
                                                               DELIVERY_TIMEOUT_S)
            return
        self._release()

    def _deliver(self) -> None:
        """The run is complete; it ends once the proposals' readers (the recorder) have all of them."""
        try:
            if not self.delivery.done():
                return
        except TimeoutError as error:
            self.get_logger().error(str(error))
            self.exit_code = 1
        self.phase, self.finished = "done", True

    def _report(self) -> None:
        p, guard = self.progress, self.agent.loop.guard
        last = p.last_return()
        health = learner_health(
            state="active" if self.active else "inactive" if self.phase != "unconfigured" else "unconfigured",
            phase=self.phase, iteration=p.iteration, iterations=self.config["iterations"], last_return=last,
            recovery="n/a" if last is None or p.references() is None else recovery_text(last, p.references()),
            guard="off" if guard is None else guard.status(), update_seconds=self.update_seconds,
            rejected=self.rejected, stale_segments=self.stale, refused=self.refusals.values())
        self.pub_diagnostics.publish(diagnostic_array([health], self.get_clock().now().to_msg()))


def main(args=None) -> int:
    def make(argv):
        parser = argparse.ArgumentParser(prog="learner", description=__doc__.split("\n\n")[0])
        parser.add_argument("--run-dir", help="run directory (same as the run_dir parameter)")
        parser.add_argument("--shadow", action="store_true", help="shadow mode (same as the shadow parameter)")
        return Learner(parser.parse_args(argv[1:]))

    return spin_main(make, args)


if __name__ == "__main__":
    raise SystemExit(main())
