"""The ``learner`` node: batches of deterministic experience in, validated θ updates out.

Episodic mode: the sim holds at the end of each episode; the learner stores
the episode and starts the next through the sim's reset service. After
``batch.episodes`` episodes it runs ``DPO.update`` in a worker thread (the
executor keeps serving), pushes θ′ to the controller with SetParameters and
waits for the answer; a rejection is recorded with its reason and the old θ
stays. Continuous mode: no resets; every ``episodes × steps`` consecutive
steps of the current policy version form a batch, and steps the robot makes
under the old version while the update runs are not used.

Everything is persisted as it happens (``run_store.RunStore``). A restarted
learner resumes from its run directory: stored episodes are not collected
again, and the transitions and rewards it missed while down are replayed to
it by the transient-local history of those topics.
"""
from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sim_bridge.world import WorldConfig

from ..adaptation import step_records
from ..experiments.agents import DPO_VARIANTS, DPOAgent
from ..experiments.config import resolve_with_options
from ..experiments.recovery import recovery_text
from ..experiments.setups import robot_references, task_setup
from ..tasks.robot import task_world
from ..tasks.rollout import Rollout
from .episode_assembly import assemble, rollout_arrays
from .finish import finish_run
from .ros_common import HISTORY_QOS, LATCHED_QOS, spin_main, stamp_ns
from .run_store import RunStore, read_json, write_json
from .wire import decode_transition, time_to_step

BATCH_MODES = ("episodic", "continuous")
MAX_STALE_EPISODES = 3


class Learner(Node):
    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__("learner")
        declare = self.declare_parameter
        declare("run_dir", options.run_dir or "", ParameterDescriptor(description="run directory (required)"))
        declare("seed", 0, ParameterDescriptor(description="world seed of the run (references, summary)"))
        # No defaults: a parameter the user did not set leaves the task config's value (and `set`) alone.
        declare("iterations", Parameter.Type.INTEGER, ParameterDescriptor(description="default: the config's"))
        declare("batch_mode", Parameter.Type.STRING, ParameterDescriptor(
            description="episodic | continuous (default: the config's batch.mode)"))
        declare("algo", "dpo", ParameterDescriptor(description=f"DPO preset: {' | '.join(DPO_VARIANTS)}"))
        declare("set", [""], ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY,
                                                 description="section.key=value overrides of the task config"))
        declare("sim_node", "sim_bridge")
        declare("controller_node", "controller")
        declare("settle_seconds", 1.0, ParameterDescriptor(
            description="wall seconds to take in topic history before acting (after a restart)"))
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        if not value("run_dir"):
            raise ValueError("learner needs the run_dir parameter (or --run-dir)")
        self.store = RunStore(Path(value("run_dir")))
        self.config = self.store.load_config() or self._new_config(value)
        self.store.save_config(self.config)
        self.seed = int(self.config["seed"])
        b = self.config["batch"]
        self.mode, self.episodes_per_batch, self.steps = b["mode"], int(b["episodes"]), int(b["steps"])
        if self.mode not in BATCH_MODES:
            raise ValueError(f"batch mode must be one of {BATCH_MODES}, got {self.mode!r}")
        self.setup = task_setup(self.config, self.seed)
        self.agent = DPOAgent(self.config, self.setup)
        self.dt_ns = WorldConfig.from_dict(task_world(self.config)).control_period_ns
        self._restore()

        self.transitions: dict[int, tuple] = {}
        self.rewards: dict[int, tuple] = {}
        self.starts: dict[int, int] = {}  # episode -> control step of its first observation
        self.fresh = True  # data arrived since the last look
        self.versions = self.store.load_versions()
        self.create_subscription(Float64MultiArray, "transitions", self._on_transition, HISTORY_QOS)
        self.create_subscription(Vector3Stamped, "reward", self._on_reward, HISTORY_QOS)
        self.create_subscription(Float64MultiArray, "policy_updates", self._on_policy_update, LATCHED_QOS)
        sim, controller = value("sim_node"), value("controller_node")
        # Service calls are asynchronous and polled by the tick: the single-threaded executor never blocks.
        self.reset_client = self.create_client(Trigger, f"/{sim}/reset")
        self.set_client = self.create_client(SetParameters, f"/{controller}/set_parameters")
        self.get_client = self.create_client(GetParameters, f"/{controller}/get_parameters")
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dpo_update")
        self._references = self.pool.submit(self._load_references)  # offline sim runs, off the executor
        self.pending = None  # the outstanding future of a reset, update or parameter call
        self.phase = "settling"
        self.settle_until = time.monotonic() + value("settle_seconds")
        self.batch_started = time.monotonic()
        self.exit_code = 0
        self.finished = False
        self.stale_episodes = 0
        self.create_timer(0.005, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"run {self.store.root}: iteration {self.iteration}/{self.config['iterations']}, "
                               f"policy version {self.version}, {len(self.batch)} episode(s) of this batch stored")

    # -- configuration and resume -----------------------------------------
    def _new_config(self, value) -> dict:
        if value("algo") not in DPO_VARIANTS:
            raise ValueError(f"learner algo must be one of {', '.join(DPO_VARIANTS)} (deterministic), "
                             f"got {value('algo')!r}")
        given = lambda name: self.get_parameter_or(name).value  # noqa: E731 (None: not set)
        config = resolve_with_options("robot-adaptation", value("algo"), [s for s in value("set") if s], {
            "iterations": ("parameter iterations", given("iterations")),
            "batch.mode": ("parameter batch_mode", given("batch_mode"))}, set_name="parameter set")
        config["seed"] = int(value("seed"))
        return config

    def _restore(self) -> None:
        state = self.store.load_state()
        if state is None:
            self.iteration, self.version, self.next_episode = 0, 0, 0
            self.history = {"return": [], "update_seconds": [], "sample_seconds": [], "thetas": [
                self.agent.theta.tolist()], "visitation": {}, "guard": [], "calibration": []}
        else:
            self.iteration, self.version, self.history = state["iteration"], state["version"], state["history"]
            self.next_episode = state["next_episode"]
            self.agent.dpo.theta = np.asarray(state["theta"], float)
            if self.agent.loop.guard is not None:
                self.agent.loop.guard.load_state_dict(state["guard"])
            if state["grid_low"] is not None:
                self.agent.dpo.grid.set_bounds(np.asarray(state["grid_low"]), np.asarray(state["grid_high"]))
        self.batch = self.store.episodes(self.iteration)
        if self.batch and self.mode == "episodic":
            self.next_episode = max(self.next_episode, max(self.batch) + 1)

    def _save_state(self) -> None:
        grid = self.agent.dpo.grid
        self.store.save_state({
            "iteration": self.iteration, "version": self.version, "next_episode": self.next_episode,
            "theta": self.agent.theta.tolist(),
            "grid_low": None if grid.low is None else grid.low.tolist(),
            "grid_high": None if grid.high is None else grid.high.tolist(), "history": self.history,
            "guard": None if self.agent.loop.guard is None else self.agent.loop.guard.state_dict()})

    # -- topic callbacks: buffer only --------------------------------------
    def _on_transition(self, msg: Float64MultiArray) -> None:
        step, version, obs, action = decode_transition(msg.data)
        self.transitions[step] = (version, obs, action)
        self.fresh = True

    def _on_reward(self, msg: Vector3Stamped) -> None:
        step = time_to_step(msg.header.stamp.sec, msg.header.stamp.nanosec, self.dt_ns)
        self.rewards[step] = (msg.vector.x, int(msg.vector.y), int(msg.vector.z))
        if msg.vector.z == 0:
            self.starts[int(msg.vector.y)] = step
        self.fresh = True

    def _on_policy_update(self, msg: Float64MultiArray) -> None:
        version = int(msg.data[0])
        if version not in self.versions:
            self.versions[version] = list(msg.data[1:])
            self.store.save_versions(self.versions)

    # -- the state machine ---------------------------------------------------
    def _tick(self) -> None:
        if self.phase == "done":
            return
        if self.phase == "settling":
            if time.monotonic() >= self.settle_until:
                self.phase = "updating" if self._batch_complete() else "collecting"
                if self.phase == "updating":
                    self._start_update()
            return
        if self.pending is not None and not self.pending.done():
            return
        handler = {"collecting": self._collect, "updating": self._finish_update, "pushing": self._finish_push,
                   "resetting": self._finish_reset}[self.phase]
        handler()

    def _batch_complete(self) -> bool:
        return len(self.batch) >= self.episodes_per_batch

    def _collect(self) -> None:
        if self.mode == "continuous":
            self._collect_window()
            return
        if not self.fresh:
            return
        self.fresh = False
        episode = self.next_episode
        start = self.starts.get(episode)
        if start is None:
            self._reset_if_holding(episode)
            return
        record = assemble(self.transitions, self.rewards, start, self.steps)
        if record is None:
            return
        self.next_episode = episode + 1
        self._forget_before(start + self.steps)
        ran = sorted(set(record["versions"][record["versions"] >= 0].tolist()))
        if ran != [self.version]:
            self.stale_episodes += 1
            self.get_logger().error(f"episode {episode} was run by policy version(s) {ran}, expected "
                                    f"{self.version}: not used, collecting another")
            if self.stale_episodes >= MAX_STALE_EPISODES:
                self.get_logger().fatal(f"{self.stale_episodes} episodes in a row ran another policy version "
                                        "than the controller accepted: stopping (is a second learner running?)")
                self.exit_code, self.finished = 1, True
                return
            self._save_state()
            self._request_reset()
            return
        self.stale_episodes = 0
        self.store.save_episode(self.iteration, episode, record)
        self.batch[episode] = record
        if self._batch_complete():
            self._start_update()
        else:
            self._request_reset()

    def _reset_if_holding(self, episode: int) -> None:
        """After a restart the sim may hold at the end of an episode already stored: start the next one."""
        if not self.rewards:
            return
        _, last_episode, z = self.rewards[max(self.rewards)]
        if last_episode == episode - 1 and z >= self.steps:
            self._request_reset()

    def _collect_window(self) -> None:
        usable = sorted(k for k, t in self.transitions.items() if t[0] == self.version)
        if len(usable) < self.steps * self.episodes_per_batch + 1:
            return
        start = usable[0]
        n = self.steps * self.episodes_per_batch
        record = assemble(self.transitions, self.rewards, start, n)
        if record is None:
            return
        self.store.save_episode(self.iteration, start, record)
        self.batch[start] = record
        self._forget_before(start + n)
        self._start_update()

    def _forget_before(self, step: int) -> None:
        for buffer in (self.transitions, self.rewards):
            for k in [k for k in buffer if k < step]:
                del buffer[k]

    def _request_reset(self) -> None:
        if not self.reset_client.service_is_ready():
            self.fresh = True  # look again on the next tick
            return
        self.phase = "resetting"
        self.pending = self.reset_client.call_async(Trigger.Request())

    def _finish_reset(self) -> None:
        result = self.pending.result()
        self.pending = None
        if not result.success:
            self.get_logger().error(f"sim reset failed: {result.message}")
        self.phase = "collecting"

    def _start_update(self) -> None:
        records = [self.batch[e] for e in sorted(self.batch)]
        rollout = Rollout(**rollout_arrays(records))
        self.collected = time.monotonic() - self.batch_started
        self.current_rollout = rollout
        self.theta_before = self.agent.theta.copy()
        self.phase = "updating"
        self.pending = self.pool.submit(self._update, rollout)

    def _update(self, rollout: Rollout) -> float:
        start = time.perf_counter()
        self.agent.learn(rollout)
        return time.perf_counter() - start

    def _finish_update(self) -> None:
        self.update_seconds = self.pending.result()
        self.pending = None
        self.proposed = self.agent.theta.copy()
        if np.array_equal(self.proposed, self.theta_before):
            self._record(accepted=False, reason="unchanged: the update kept θ, nothing to push")
            return
        self.phase = "pushing"
        self.pending = self.get_client.call_async(GetParameters.Request(names=["theta"]))
        self.push_stage = "get"

    def _finish_push(self) -> None:
        result = self.pending.result()
        self.pending = None
        if self.push_stage == "get":
            current = np.asarray(result.values[0].double_array_value, float)
            if np.array_equal(current, self.proposed.ravel()):
                # Only after a restart: the controller took this θ before the learner could record it.
                self._record(accepted=True, reason="already accepted before the learner restarted")
                return
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                   double_array_value=self.proposed.ravel().tolist())
            self.pending = self.set_client.call_async(
                SetParameters.Request(parameters=[ParameterMsg(name="theta", value=value)]))
            self.push_stage = "set"
            return
        outcome = result.results[0]
        self._record(accepted=outcome.successful, reason=outcome.reason)

    def _record(self, accepted: bool, reason: str) -> None:
        """Store the iteration's outcome; a θ the controller did not take is undone in the learner too."""
        changed = not np.array_equal(self.proposed, self.theta_before)
        if accepted:
            self.version += 1
        elif changed:
            self.agent.dpo.theta = self.theta_before  # the controller keeps the old θ: so does the learner
            self.get_logger().error(f"controller rejected θ of iteration {self.iteration}: {reason}")
        returns = self.setup.returns(self.current_rollout)
        step = self.agent.last_step
        self.store.save_theta_record(self.iteration, {
            "iteration": self.iteration, "theta": self.proposed.tolist(), "accepted": accepted, "reason": reason,
            "version": self.version, "return": float(np.mean(returns)), "update_seconds": self.update_seconds,
            "decision": step.decision, "guard_reason": step.reason,
            "report": None if step.report is None else step.report.as_dict()})
        h = self.history
        entry, calibrated = step_records(self.iteration, step)
        h["guard"] += [entry] if entry else []
        h["calibration"] += [calibrated] if calibrated else []
        if step.decision in ("rollback", "kept") or step.reason:
            self.get_logger().warn(f"iteration {self.iteration}: {step.decision}: {step.reason}")
        h["return"].append(float(np.mean(returns)))
        h["update_seconds"].append(self.update_seconds)
        h["sample_seconds"].append(self.collected)
        h["thetas"].append(self.agent.theta.tolist())
        dims = self.config["report"]["visitation_dims"]
        if self.iteration in (0, self.config["iterations"] - 1):
            h["visitation"]["first" if self.iteration == 0 else "last"] = \
                self.agent.visitation(self.current_rollout, dims).tolist()
        self.iteration += 1
        self.batch = {}
        self._save_state()
        note = "  (rejected)" if changed and not accepted else \
            {"rollback": "  (rollback)", "hold": "  (holding)"}.get(step.decision, "" if accepted else "  (unchanged)")
        self._print_progress(h["return"][-1], note)
        self.batch_started = time.monotonic()
        if self.iteration >= self.config["iterations"]:
            self.phase = "done"
            finish_run(self.store, self.config, self.history, self.references)
            self.get_logger().info(f"run complete: {self.store.root}")
            self.finished = True
            return
        if self.mode == "episodic":
            self._request_reset()
            if self.phase != "resetting":
                self.phase = "collecting"
        else:
            self.phase = "collecting"

    def _load_references(self) -> dict:
        """θ0's return without and with the fault on this seed's episodes (offline, cached in the run)."""
        cached = self.store.root / "references.json"
        refs = read_json(cached)
        if refs is None:
            refs = robot_references(self.config, self.seed, np.asarray(self.history["thetas"][0]))
            write_json(cached, refs)
        return refs

    @property
    def references(self) -> dict:
        return self._references.result()

    def _print_progress(self, ret: float, note: str) -> None:
        print(f"iter {self.iteration:>4}/{self.config['iterations']}  return {ret:7.3f}  "
              f"recovery {recovery_text(ret, self.references)}  "
              f"update {self.update_seconds * 1000:7.1f} ms  θ version {self.version}"
              f"{note}", flush=True)


def main(args=None) -> int:
    def make(argv):
        parser = argparse.ArgumentParser(prog="learner", description=__doc__.split("\n\n")[0])
        parser.add_argument("--run-dir", help="run directory (same as the run_dir parameter)")
        return Learner(parser.parse_args(argv[1:]))

    return spin_main(make, args)


if __name__ == "__main__":
    raise SystemExit(main())
