"""The pure modules under the nodes (no ROS process): decoders, the wire guard, the learner's buffers, push and
progress, the simulator's command hold and parameters, the controller's record of executed θ."""
import json
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.adaptation import AdaptationLoop, Step
from dpo_ros.adaptation.guard import Guard, GuardConfig
from dpo_ros.nodes.command_hold import CommandHold
from dpo_ros.nodes.learner_progress import LearnerProgress
from dpo_ros.nodes.run_store import RunStore
from sim_bridge.parameters import START_UP, fault_problem, start_up_problems
from dpo_ros.nodes.step_buffers import StepBuffers
from dpo_ros.nodes.theta_push import ThetaPush
from dpo_ros.nodes.theta_validation import ExecutedThetas, executed_versions, validate_theta
from dpo_ros.nodes.wire import (MalformedMessage, decode_policy_update, decode_reward, decode_transition,
                                encode_policy_update, encode_transition, step_to_time)
from dpo_ros.nodes.wire_guard import FOREIGN, MALFORMED, Refusals, Undecodable
from sim_bridge.world import WORLD_KEYS, WorldConfig

DT = 20_000_000


# -- decoders ------------------------------------------------------------------
def reward_msg(step, reward=0.5, episode=2.0, in_episode=3.0, nanosec_offset=0):
    sec, nanosec = step_to_time(step, DT)
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec + nanosec_offset)),
                           vector=SimpleNamespace(x=reward, y=episode, z=in_episode))


@pytest.mark.parametrize("data, words", [
    ([1.0, 2.0, 3.0], "13 values, got 3"),
    ([], "13 values, got 0"),
    ([float("nan")] + [0.0] * 12, "NaN or Inf"),
    ([1.5, 0.0] + [0.0] * 11, "transition step must be a whole number"),
    ([4.0, -1.0] + [0.0] * 11, "transition version must be a whole number >= 0"),
    ([4.0, 0.0] + [float("inf")] + [0.0] * 10, "NaN or Inf at indices [2]"),
])
def test_a_transition_that_no_controller_sends_is_malformed(data, words):
    with pytest.raises(MalformedMessage, match=None) as err:
        decode_transition(data, 9, 2)
    assert words in str(err.value)


@pytest.mark.parametrize("msg, words", [
    (reward_msg(5, nanosec_offset=7), "control-step grid"),
    (reward_msg(5, reward=float("nan")), "reward contains NaN"),
    (reward_msg(5, episode=float("nan")), "reward episode must be a whole number"),
    (reward_msg(5, in_episode=-1.0), "reward step in episode must be a whole number >= 0"),
    (reward_msg(5, episode=2.5), "reward episode"),
])
def test_a_reward_off_the_grid_or_with_a_broken_index_is_malformed(msg, words):
    with pytest.raises(MalformedMessage) as err:
        decode_reward(msg, DT)
    assert words in str(err.value)


def test_a_reward_decodes_to_its_step_and_indices():
    assert decode_reward(reward_msg(123, 0.25, 4.0, 17.0), DT) == (123, 0.25, 4, 17)


@pytest.mark.parametrize("data, words", [
    ([], "19 values, got 0"), ([3.0] * 5, "19 values, got 5"), ([-1.0] + [0.0] * 18, "policy version"),
    ([1.0, float("nan")] + [0.0] * 17, "NaN or Inf"),
])
def test_an_empty_or_forged_policy_update_is_malformed(data, words):
    with pytest.raises(MalformedMessage) as err:
        decode_policy_update(data, 18)
    assert words in str(err.value)


def test_a_policy_update_round_trips():
    theta = np.arange(18.0).reshape(2, 9) / 7
    version, flat = decode_policy_update(encode_policy_update(12, theta), 18)
    assert version == 12 and flat.tobytes() == theta.ravel().tobytes()


# -- the wire guard -------------------------------------------------------------
class Log(list):
    def __call__(self, line):
        self.append(line)


def guard_with_clock():
    now, log = [0.0], Log()
    return Refusals(log, clock=lambda: now[0], period_s=10.0), log, now


def test_the_guard_uses_only_what_the_configured_publisher_sent_and_decodes():
    refusals, log, _ = guard_with_clock()
    used = []
    callback = refusals.guarded("transitions", "/controller", lambda d: decode_transition(d, 9, 2), used.append,
                                "feeds the learner")
    good = encode_transition(5, 1, np.zeros(9), np.zeros(2))
    for msg, source in ((good, "/intruder"), (good, None), ([1.0, 2.0, 3.0], "/controller"),
                        (Undecodable("truncated"), "/controller"), (good, "/controller")):
        callback(msg, source)  # never raises
    assert len(used) == 1 and used[0][:2] == (5, 1)
    assert refusals.counts == {("transitions", "/intruder", FOREIGN): 1, ("transitions", "an unnamed node", FOREIGN): 1,
                               ("transitions", "/controller", MALFORMED): 2}
    assert refusals.total() == 4 and refusals.total(FOREIGN) == 2 and refusals.total(MALFORMED) == 2
    assert refusals.values()["refused on transitions from /intruder (foreign)"] == 1
    assert "refused a transitions message from /intruder: only /controller feeds the learner" in log[0]


def test_a_flood_from_one_source_is_logged_once_per_period_and_counted_whole():
    refusals, log, now = guard_with_clock()
    callback = refusals.guarded("cmd_vel", "/controller", lambda m: m, lambda m: None, "drives the robot",
                                noun="a cmd_vel command")
    for i in range(1000):
        now[0] = i * 0.005  # 5 s of flood
        callback(object(), "/intruder")
    callback(object(), "/other")
    assert len(log) == 2 and "from /other" in log[1]
    now[0] = 10.0
    callback(object(), "/intruder")
    assert len(log) == 3 and "1001 foreign refused from it on cmd_vel" in log[2]
    assert refusals.counts[("cmd_vel", "/intruder", FOREIGN)] == 1001


def test_a_decoder_error_is_refused_and_a_bug_of_the_user_is_not_hidden():
    refusals, _, _ = guard_with_clock()

    def use(value):
        raise KeyError("a bug in the node")

    callback = refusals.guarded("reward", "/sim_bridge", lambda m: int(m), use, "feeds the learner")
    callback(float("nan"), "/sim_bridge")  # int(nan): ValueError, refused
    assert refusals.total(MALFORMED) == 1
    with pytest.raises(KeyError):
        callback(3.0, "/sim_bridge")


# -- the learner's buffers ------------------------------------------------------
def fill(buffers, first_step, n, version=0, segment=0, skip=()):
    """What the wire delivers for one segment of ``n`` steps from ``first_step``: n + 1 observations, n + 1
    rewards (the first, 0, at the start)."""
    for i in range(n + 1):
        if i not in skip:
            buffers.add_transition(first_step + i, version, np.full(9, float(first_step + i)), np.zeros(2))
        buffers.add_reward(first_step + i, float(i), segment, i)


@settings(max_examples=30, deadline=None)
@given(st.permutations("t" * 6 + "r" * 6))
def test_a_segment_is_cut_only_once_complete_however_the_two_topics_interleave(order):
    """Each topic arrives in order (one reliable writer each); the two interleave in any way."""
    full = StepBuffers()
    fill(full, 10, 5)
    queues = {"t": sorted(full.transitions.items()), "r": sorted(full.rewards.items())}
    buffers = StepBuffers()
    for n, kind in enumerate(order):
        k, v = queues[kind].pop(0)
        buffers.add_transition(k, *v) if kind == "t" else buffers.add_reward(k, *v)
        found = buffers.segment(0, 5)
        assert (found is not None) == (n == len(order) - 1)
    start, record = found
    assert start == 10 and record["steps"].tolist() == list(range(10, 15))
    assert record["rewards"].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0] and record["alive"].all()
    assert np.array_equal(record["next_observations"][:, 0], np.arange(11.0, 16.0))


def test_a_step_the_controller_did_not_answer_is_kept_for_the_return_but_not_alive():
    buffers = StepBuffers()
    fill(buffers, 0, 4, skip=(2,))
    _, record = buffers.segment(0, 4)
    assert record["alive"].tolist() == [True, False, False, True] and record["versions"].tolist() == [0, 0, -1, 0]


def test_the_window_is_the_first_unbroken_run_of_the_version_and_holding_is_seen():
    buffers = StepBuffers()
    fill(buffers, 0, 3, version=0)
    fill(buffers, 4, 6, version=1, segment=1)
    start, record = buffers.window(1, 3)
    assert start == 4 and set(record["versions"].tolist()) == {1}
    assert buffers.window(2, 3) is None
    assert buffers.holding_at(6) == 1 and buffers.holding_at(7) is None
    assert buffers.latest_step() == 10 and buffers.latest_segment() == 1
    buffers.forget_before(5)
    assert min(buffers.transitions) == 5 and min(buffers.rewards) == 5
    assert buffers.take_fresh() and not buffers.take_fresh()


# -- pushing θ -------------------------------------------------------------------
class Future:
    def __init__(self, result):
        self._result = result

    def result(self):
        return self._result


class Client:
    def __init__(self, answer):
        self.answer, self.requests = answer, []

    def call_async(self, request):
        self.requests.append(request)
        return Future(self.answer(request))


def controller_clients(theta_in_force, accept=True, reason=""):
    get = Client(lambda r: SimpleNamespace(values=[SimpleNamespace(double_array_value=list(theta_in_force))]))
    set_ = Client(lambda r: SimpleNamespace(results=[SimpleNamespace(successful=accept, reason=reason)]))
    return get, set_


def test_a_push_reads_first_and_sets_only_a_theta_not_in_force():
    theta = np.arange(18.0).reshape(2, 9)
    get, set_ = controller_clients(theta.ravel())
    push = ThetaPush(get, set_, theta)
    assert push.advance() == (True, "already accepted before the learner restarted") and not set_.requests
    get, set_ = controller_clients(np.zeros(18), accept=False, reason="theta step 9 exceeds max_theta_step 1")
    push = ThetaPush(get, set_, theta)
    assert push.advance() is None and len(set_.requests) == 1
    assert list(set_.requests[0].parameters[0].value.double_array_value) == theta.ravel().tolist()
    assert push.advance() == (False, "theta step 9 exceeds max_theta_step 1")


# -- the learner's progress --------------------------------------------------------
class Agent:
    """What LearnerProgress needs of a DPOAgent: θ, grid bounds, the adaptation loop with a real guard."""

    def __init__(self, theta, guard=True):
        self.dpo = SimpleNamespace(theta=np.array(theta, float), grid=SimpleNamespace(low=None, high=None),
                                   config=SimpleNamespace(predict=False))
        self.loop = AdaptationLoop(self.dpo, Guard(GuardConfig()) if guard else None)

    @property
    def theta(self):
        return self.dpo.theta

    def visitation(self, rollout, dims):
        return np.zeros(1)


def progress_of(tmp_path, agent, returns=(1.0, 1.0)):
    setup = SimpleNamespace(returns=lambda rollout: np.asarray(returns, float))
    config = {"iterations": 10, "report": {"visitation_dims": [0]}}
    return LearnerProgress(RunStore(tmp_path), agent, setup, config)


def test_a_refused_rollback_undoes_theta_and_leaves_the_guard_measuring_the_theta_in_force(tmp_path):
    incumbent, candidate = np.zeros((2, 9)), np.full((2, 9), 3.0)
    agent = Agent(incumbent)
    guard = agent.loop.guard
    for _ in range(guard.config.min_evidence):
        verdict = guard.observe(incumbent, np.array([3.9, 4.1]))  # the incumbent's batches
    assert verdict.action == "derive"
    guard.deploy(candidate)
    agent.dpo.theta = candidate.copy()
    verdict = guard.observe(candidate, np.array([0.9, 1.1]))
    assert verdict.decision == "rollback" and np.array_equal(verdict.theta, incumbent)
    agent.dpo.theta = verdict.theta.copy()  # what AdaptationLoop.step does on a rollback
    progress = progress_of(tmp_path, agent)
    step = Step(verdict.theta, "rollback", verdict.reason, None)
    progress.record(None, step, candidate, verdict.theta, False, "theta step 3 exceeds max_theta_step 1", 0.1, 1.0)
    assert np.array_equal(agent.theta, candidate) and agent.theta is not candidate  # the robot runs the candidate
    assert guard.counts["refused"] == 1 and guard.trial is None  # its next batch is nobody's evidence
    assert "1 deployment(s) refused" in guard.status()
    assert progress.version == 0 and progress.iteration == 1
    record = RunStore(tmp_path).root / "thetas" / "0000.json"
    assert "the controller refused this rollback: theta step 3" in record.read_text()
    state = RunStore(tmp_path).load_state()
    assert state["guard"]["counts"]["refused"] == 1 and state["theta"] == candidate.tolist()
    resumed = Agent(incumbent)
    progress_of(tmp_path, resumed)
    assert resumed.loop.guard.counts["refused"] == 1 and np.array_equal(resumed.theta, candidate)
    assert resumed.loop.batches == 1  # the run's length counts on from the iterations done
    incumbent_batches = len(guard.evidence)
    assert guard.observe(candidate, np.array([0.9, 1.1])).decision == "rollback"  # the candidate's batch ...
    assert len(guard.evidence) == incumbent_batches  # ... is not added to the incumbent's evidence


def test_an_accepted_theta_is_a_new_version_and_an_unchanged_one_changes_nothing(tmp_path):
    before, after = np.zeros((2, 9)), np.full((2, 9), 0.5)
    agent = Agent(after, guard=False)
    progress = progress_of(tmp_path, agent)
    progress.record(None, Step(after, "update", "", None), before, after, True, "", 0.1, 1.0)
    assert progress.version == 1 and np.array_equal(agent.theta, after)
    progress.record(None, Step(after, "update", "", None), after, after, False, "unchanged", 0.1, 1.0)
    assert progress.version == 1 and np.array_equal(agent.theta, after)


def test_the_first_announcement_of_a_version_is_its_theta_and_a_segment_of_another_version_is_stale(tmp_path):
    progress = progress_of(tmp_path, Agent(np.zeros((2, 9)), guard=False))
    progress.add_version(0, np.zeros(18))
    progress.add_version(0, np.ones(18))  # a later writer of version 0 changes nothing
    assert RunStore(tmp_path).load_versions() == {0: [0.0] * 18}
    assert progress.other_versions({"versions": np.array([0, 0, -1, 0])}) is None
    assert progress.other_versions({"versions": np.array([0, 1, 1])}) == [0, 1]
    assert progress.other_versions({"versions": np.array([1, 1])}) == [1]
    assert progress.other_versions({"versions": np.array([-1, -1])}) == []


def test_the_loop_hands_a_refusal_to_the_guard_and_takes_the_theta_in_force():
    agent = Agent(np.ones((2, 9)))
    in_force = np.zeros((2, 9))
    agent.loop.guard.deploy(np.full((2, 9), 2.0))  # a candidate the controller then refuses
    agent.loop.deployment_refused(in_force, "no")
    assert np.array_equal(agent.theta, in_force) and agent.theta is not in_force
    assert agent.loop.guard.trial is None and agent.loop.guard.counts["refused"] == 1
    Agent(np.ones((2, 9)), guard=False).loop.deployment_refused(in_force, "no")  # no guard: θ only


# -- the simulator ------------------------------------------------------------------
def test_the_hold_keeps_the_newest_command_and_stops_the_robot_past_the_timeout():
    hold = CommandHold(0.5)
    assert np.array_equal(hold.current(0.0), [0, 0]) and hold.silent_for(0.0) is None  # no command yet
    assert hold.offer(5, np.array([0.3, 0.1]), now=1.0)
    assert not hold.offer(4, np.array([1.0, 1.0]), now=1.1)  # an older answer arriving late
    assert np.array_equal(hold.current(1.4), [0.3, 0.1])
    assert hold.offer(5, np.array([0.3, 0.2]), now=1.45)  # the same step answered again: the newer answer
    assert np.array_equal(hold.current(1.9), [0.3, 0.2]) and hold.timeouts == 0
    assert np.array_equal(hold.current(1.96), [0, 0]) and hold.timeouts == 1 and hold.silent_for(2.0) == 0.55
    assert np.array_equal(hold.current(5.0), [0, 0]) and hold.timeouts == 1  # one stop, however long
    assert hold.offer(6, np.array([0.1, 0.1]), now=5.1) and np.array_equal(hold.current(5.2), [0.1, 0.1])
    assert hold.silent_for(5.2) is None


def start_up(**change):
    values = {name: default for name, (default, _) in START_UP.items()}
    values.update({name: getattr(WorldConfig(), name) for name in WORLD_KEYS})
    return start_up_problems({**values, **change})


@pytest.mark.parametrize("change, words", [
    ({"wait_timeout": -1.0}, "wait_timeout must be >= 0"), ({"command_timeout": 0.0}, "command_timeout must be > 0"),
    ({"realtime_factor": -2.0}, "realtime_factor must be > 0"), ({"mode": "fast"}, "mode must be one of"),
    ({"episode_steps": -3}, "episode_steps must be >= 0"), ({"wait_for_subscribers": -1}, "wait_for_subscribers"),
    ({"compass_offset_deg": float("nan")}, "compass_offset_deg must be a finite number"),
    ({"first_step": -2}, "first_episode and first_step must be >= 0"),
])
def test_start_up_values_that_cannot_run_are_refused_with_a_reason(change, words):
    problems = start_up(**change)
    assert len(problems) == 1 and words in problems[0]


def test_the_defaults_run_and_the_fault_is_a_finite_number():
    assert start_up() == []
    assert fault_problem(35) == fault_problem(-12.5) == "" and fault_problem(True) and fault_problem("10")


# -- the controller's record of executed θ -------------------------------------------
def test_executed_thetas_recognise_exactly_the_bits_of_a_version_run():
    current = np.zeros((2, 9))
    earlier = current - 3.0
    executed = executed_versions({0: current.ravel().tolist(), 1: earlier.ravel().tolist()}, 18)
    assert len(executed) == 2 and earlier in executed and -0.0 * current in executed
    nearly = earlier.copy()
    nearly[0, 0] += 1e-12
    assert nearly not in executed
    assert validate_theta(earlier.ravel(), current, 0.5, executed)[1] == ""
    assert "exceeds max_theta_step" in validate_theta(nearly.ravel(), current, 0.5, executed)[1]
    executed.add(nearly)
    assert validate_theta(nearly.ravel(), current, 0.5, executed)[1] == ""
    with pytest.raises(ValueError, match=r"policy versions \[1\] do not have 18 values"):
        executed_versions({0: [0.0] * 18, 1: [0.0] * 3}, 18)
    assert len(ExecutedThetas()) == 0


# -- boundaries the mutation run found untested ------------------------------------------
def test_the_first_step_and_version_zero_decode():
    assert decode_transition(encode_transition(0, 0, np.zeros(9), np.zeros(2)), 9, 2)[:2] == (0, 0)
    assert decode_reward(reward_msg(0, 0.0, 0.0, 0.0), DT) == (0, 0.0, 0, 0)
    assert decode_policy_update(encode_policy_update(0, np.zeros(18)), 18)[0] == 0
    with pytest.raises(MalformedMessage, match="transition contains NaN"):
        decode_transition([1.0, 0.0] + [float("nan")] * 11, 9, 2)


def test_a_malformed_message_is_logged_with_its_noun_and_reason_and_the_log_period_counts_from_the_last_line():
    now, log = [100.0], Log()
    refusals = Refusals(log, clock=lambda: now[0], period_s=10.0)
    callback = refusals.guarded("reward", "/sim_bridge", lambda m: decode_reward(m, DT), lambda r: None,
                                "feeds the learner")
    callback(reward_msg(3, nanosec_offset=1), "/sim_bridge")
    callback(Undecodable("does not deserialize as Vector3Stamped"), "/sim_bridge")  # 0 s later: not logged
    now[0] = 109.9
    callback(Undecodable("again"), "/sim_bridge")
    assert log == ["refused a reward message from /sim_bridge: stamp 0.060000001 is not on the control-step grid "
                   "of 20000000 ns (1 malformed refused from it on reward)"]
    now[0] = 110.0
    callback(Undecodable("does not deserialize as Vector3Stamped"), "/sim_bridge")
    assert log[1] == ("refused a reward message from /sim_bridge: does not deserialize as Vector3Stamped "
                      "(4 malformed refused from it on reward)")


def test_the_window_needs_steps_plus_one_observations_of_the_version_from_its_first():
    buffers = StepBuffers()
    assert buffers.latest_step() == -1 and buffers.latest_segment() == -1 and buffers.take_fresh()
    fill(buffers, 0, 2, version=0)
    fill(buffers, 3, 4, version=1, segment=1)  # steps 3…7 under version 1: 5 observations
    assert buffers.window(1, 5) is None and buffers.window(1, 4)[0] == 3
    assert buffers.window(1, 4)[1]["steps"].tolist() == [3, 4, 5, 6]


def test_the_timeout_is_a_bound_the_robot_may_reach_and_not_pass():
    hold = CommandHold(0.5)
    assert hold.offer(0, np.array([0.2, 0.2]), now=10.0)  # the first command answers step 0
    assert np.array_equal(hold.current(10.5), [0.2, 0.2]) and hold.stopped is False
    assert np.array_equal(hold.current(10.5001), [0.0, 0.0])


def test_references_without_a_simulator_come_from_the_first_batch():
    from dpo_ros.nodes.learner_progress import first_batch_references

    refs = first_batch_references(np.array([1.0, 2.0, 3.0, 6.0]), {})
    assert refs["postfault_return"] == 3.0 and refs["postfault_se"] == pytest.approx(np.std([1, 2, 3, 6], ddof=1) / 2)
    assert (refs["prefault_return"], refs["prefault_se"]) == (refs["postfault_return"], refs["postfault_se"])
    given = first_batch_references(np.array([1.0, 2.0, 3.0, 6.0]), {"prefault_return": 4.5, "prefault_se": 0.1})
    assert (given["prefault_return"], given["prefault_se"], given["postfault_return"]) == (4.5, 0.1, 3.0)
    assert first_batch_references(np.array([2.0]), {})["postfault_return"] == 2.0


def test_a_learner_without_references_takes_them_from_its_first_batch(tmp_path):
    agent = Agent(np.zeros((2, 9)), guard=False)
    progress = progress_of(tmp_path, agent, returns=(1.0, 3.0))
    assert progress.references() is None  # no references.json: nothing until θ0's first batch is in
    step = Step(np.zeros((2, 9)), "update", "", None)
    progress.record(None, step, np.zeros((2, 9)), np.zeros((2, 9)), False, "unchanged", 0.1, 1.0)
    assert progress.references()["postfault_return"] == 2.0
    assert json.loads((tmp_path / "references.json").read_text()) == progress.references()
    assert progress_of(tmp_path, Agent(np.zeros((2, 9)), guard=False)).references() == progress.references()
    written = tmp_path / "given"
    written.mkdir()
    (written / "references.json").write_text(json.dumps({"prefault_return": 5.0, "postfault_return": 1.0}))
    given = progress_of(written, Agent(np.zeros((2, 9)), guard=False))
    given.record(None, step, np.zeros((2, 9)), np.zeros((2, 9)), False, "unchanged", 0.1, 1.0)
    assert given.references() == {"prefault_return": 5.0, "postfault_return": 1.0}  # bringup's offline ones win
