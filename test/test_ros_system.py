"""The three nodes end to end, launch-less: each test on its own ROS domain, nodes as processes."""
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from sensor_msgs.msg import Imu, MagneticField
from std_msgs.msg import Float64MultiArray

from dpo_ros.bench.learner_speed import replay_offline
from dpo_ros.bringup import IDENTIFIED_READERS, MANAGED, node_commands
from dpo_ros.core import LinearPolicy
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.runner import run_seed
from dpo_ros.experiments.setups import load_factory_theta, task_setup
from dpo_ros.nodes.ros_common import CLOCK_QOS, HISTORY_QOS, STREAM_QOS
from dpo_ros.lifecycle_manager import bring_up
from dpo_ros.nodes.run_store import RunStore
from dpo_ros.ros_client import session
from sim_bridge.node import REPUBLISH_S
from dpo_ros.nodes.wire import decode_command, fill_command
from ros_harness import (PATIENCE_S, ROOT, Diagnostics, call, child, children_of, new_domain, probe_node,
                         read_to_first_iteration, ros_env, start, start_active_controller, stop)

DT_NS = 20_000_000
# guard.min_evidence=1: the guard's first candidate after one batch, so θ moves within these short runs
SMALL = ["batch.episodes=2", "batch.steps=40", "reference.episodes=1", "guard.min_evidence=1"]


def offline_run(iterations, seed=0, sets=SMALL):
    """The offline runner's θ sequence and return curve, and the rewards of every batch it collected."""
    config = resolve_config("robot-adaptation", "dpo", sets)
    config["iterations"] = iterations
    result = run_seed(config, seed)
    # The robot's batches do not depend on an rng: replaying the θ sequence in a fresh setup collects them again.
    setup = task_setup(config, seed)
    rewards = [setup.collect(lambda states, episodes, theta=np.asarray(theta): setup.policy.act(theta, states),
                             None).rewards for theta in result["thetas"][:-1]]
    return result["thetas"], result["curves"]["return"], rewards


def test_lockstep_run_is_bit_identical_to_the_offline_runner_and_audits_clean(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "3", "--out", str(out),
            "--domain-id", str(new_domain()), *[a for s in SMALL for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "iter    3/3" in done.stdout and "0 mismatches, 0 random actions" in done.stdout
    thetas, returns, rewards = offline_run(3)
    assert json.loads((out / "thetas_seed0.json").read_text()) == thetas  # every θ of the sequence, bit for bit
    assert len(replay_offline(out)[0]) == 3  # the learner bench's replay repeats the run's updates (θ checked)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["curves"]["return"] == [returns]  # the return curve, bit for bit
    stored = list(RunStore(out).all_episodes())
    assert [(it, ep) for it, ep, _ in stored] == [(it, 2 * it + e) for it in range(3) for e in range(2)]
    for iteration, episode, record in stored:  # every reward of every stored episode, bit for bit
        assert record["rewards"].tobytes() == rewards[iteration][episode - 2 * iteration].tobytes()
    assert summary["audit"]["commands_checked"] == 3 * 2 * 40 and summary["audit"]["mismatches"] == 0
    assert summary["summary"]["random_actions"] == 0 and "recovery" in summary["summary"]
    assert (out / "figure.png").stat().st_size > 0
    assert f"drew {out / 'trajectories.png'}" in done.stdout and (out / "trajectories.png").stat().st_size > 0
    audit = subprocess.run([sys.executable, "-m", "dpo_ros.audit", str(out)], capture_output=True, text=True)
    assert audit.returncode == 0 and "0 mismatches, 0 actions drawn at random" in audit.stdout
    check_bag(out, summary["audit"])


def check_bag(out, run_audit):
    """The run's rosbag2 bag: every topic with the right counts, and an audit from it alone agreeing with the run's."""
    from rosbags.rosbag2 import Reader

    from dpo_ros.bag_audit import audit_bag
    from dpo_ros.config_files import task_interface_path
    from dpo_ros.interface import load_interface
    from dpo_ros.nodes.recorder import recorded_topics

    with Reader(out / "bag") as reader:
        assert "storage_identifier: mcap" in (out / "bag" / "metadata.yaml").read_text()
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert set(counts) == set(recorded_topics(load_interface(task_interface_path())))
        imu_stamps = {m.header.stamp.nanosec + 10**9 * m.header.stamp.sec for m in bag_messages(reader, "/imu")}
        commands, executed_stamps = ({m.header.stamp.nanosec + 10**9 * m.header.stamp.sec
                                      for m in bag_messages(reader, topic)}
                                     for topic in ("/cmd_vel", "/sim_bridge/executed_cmd_vel"))
    executed = counts["/sim_bridge/executed_cmd_vel"]
    assert executed == run_audit["commands_checked"]  # episodic lockstep: each stored step executed once
    assert counts["/transitions"] == len(imu_stamps)  # one policy action per observation
    for topic in ("/magnetic_field", "/velocity", "/goal_compass", "/reward", "/clock"):
        assert counts[topic] == counts["/imu"] >= len(imu_stamps), topic
    assert counts["/policy_updates"] == len(RunStore(out).load_versions())
    # The controller answers only once the simulator's and the recorder's cmd_vel readers have matched its writer,
    # so every command the simulator executed is in the bag as sent (answers to held observations come on top).
    assert executed_stamps <= commands and counts["/cmd_vel"] >= executed and counts["/diagnostics"] >= 1
    bag = audit_bag(out / "bag")
    assert (bag["commands_checked"], bag["mismatches"], bag["random_actions"]) == (executed, 0, 0)
    done = subprocess.run([sys.executable, "-m", "dpo_ros.audit", "--bag", str(out / "bag")], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stdout
    planted = plant_foreign_command(out / "bag", out / "planted")
    assert audit_bag(planted)["random_actions"] == 1
    done = subprocess.run([sys.executable, "-m", "dpo_ros.audit", "--bag", str(planted)], capture_output=True,
                          text=True)
    assert done.returncode == 1 and "1 mismatches" in done.stdout


def bag_messages(reader, topic):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    connections = [c for c in reader.connections if c.topic == topic]
    return [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=connections)]


def plant_foreign_command(bag, planted):
    """A copy of the bag in which the simulator executed one command (the 10th) that was not the controller's."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    executed = 0
    with Reader(bag) as reader, Writer(planted, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for connection, t, raw in reader.messages():
            if connection.topic == "/sim_bridge/executed_cmd_vel":
                executed += 1
                if executed == 10:
                    msg = store.deserialize_cdr(raw, connection.msgtype)
                    msg.twist.linear.x = 0.123
                    raw = store.serialize_cdr(msg, connection.msgtype)
            writer.write(out[connection.id], t, raw)
    return planted


def test_lockstep_with_a_mid_run_fault_and_rollbacks_is_the_offline_theta_sequence(tmp_path):
    # A guard this jumpy returns to the incumbent at iterations 3 and 5 (offline, seed 0), the fault appears
    # with batch 2: the sim's schedule and the learner's rollbacks must give the offline run's θ file byte for byte.
    # Excitation off: 40-step batches count as starved, and its rounds would take the guard's batches
    # (test_ros_excitation.py runs both).
    sets = SMALL + ["env.fault_at_iteration=2", "guard.cusum_h=0.01", "guard.drop=0.0001", "guard.max_hold=1",
                    "guard.max_candidate_batches=1", "excitation.enabled=false"]
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "7", "--out", str(out),
            "--domain-id", str(new_domain()), *[a for s in sets for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.count("(rollback)") == 2
    thetas, returns, _ = offline_run(7, sets=sets)
    assert json.loads((out / "thetas_seed0.json").read_text()) == thetas
    summary = json.loads((out / "summary.json").read_text())
    assert summary["curves"]["return"] == [returns] and summary["summary"]["rollbacks"] == 2
    assert summary["audit"]["mismatches"] == 0 and summary["summary"]["random_actions"] == 0


def test_continuous_lockstep_run_is_bit_identical_to_the_offline_runner(tmp_path):
    # The world holds at the end of every batch segment until the learner has pushed θ' and proceeds: the
    # robot continues from where it stood, as in the offline runner's continuous stream, whatever an update costs.
    out = tmp_path / "run"
    sets = SMALL + ["batch.mode=continuous"]
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "3", "--out", str(out),
            "--domain-id", str(new_domain()), *[a for s in sets for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    thetas, returns, rewards = offline_run(3, sets=sets)
    assert json.loads((out / "thetas_seed0.json").read_text()) == thetas
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["batch"]["mode"] == "continuous" and summary["curves"]["return"] == [returns]
    assert summary["audit"]["commands_checked"] == 3 * 2 * 40 and summary["audit"]["mismatches"] == 0
    assert summary["summary"]["random_actions"] == 0
    stored = list(RunStore(out).all_episodes())
    assert [(it, segment) for it, segment, _ in stored] == [(0, 0), (1, 1), (2, 2)]  # one segment a batch
    for (iteration, _, record), (_, _, following) in zip(stored, stored[1:]):
        assert record["rewards"].tobytes() == rewards[iteration][0].tobytes()
        assert np.array_equal(record["next_observations"][-1], following["observations"][0])  # never reset
        assert following["steps"][0] == record["steps"][-1] + 2  # the held step's stamp is skipped
    assert any(theta != thetas[0] for theta in thetas[1:])  # θ moved: the comparison has something to compare


def test_realtime_continuous_run_learns_from_unbroken_windows_of_one_policy_version(tmp_path):
    # Realtime: the robot moves on under the old θ while the learner updates; a batch is the first unbroken
    # window of the new version, and the simulator reports the command latency of the whole run.
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "3", "--out", str(out),
            "--batch-mode", "continuous", "--mode", "realtime", "--realtime-factor", "4",
            "--domain-id", str(new_domain()), *[a for s in SMALL for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"]["mismatches"] == 0 and summary["summary"]["random_actions"] == 0
    previous_end, previous_version = -1, 0
    for iteration in range(3):
        (window,) = sorted((out / "batches" / f"{iteration:04d}").glob("episode_*.npz"))
        record = np.load(window)
        assert len(record["steps"]) == 2 * 40 and np.all(np.diff(record["steps"]) == 1)
        (version,) = np.unique(record["versions"])  # one policy version per window (an update may keep θ)
        assert previous_version <= version <= iteration
        previous_version = version
        assert np.array_equal(record["next_observations"][:-1], record["observations"][1:])  # never reset
        assert record["steps"][0] > previous_end  # windows neither overlap nor repeat
        previous_end = record["steps"][-1]
    assert "command latency over the run: median" in (out / "logs" / "sim_bridge.log").read_text()


def start_lockstep_nodes(tmp_path, iterations, procs, managed=MANAGED):
    """A stored run's nodes started as bringup starts them (recorder, controller, sim, learner) into ``procs`` (the
    caller stops them, also when a start fails), each of ``managed`` brought up before the next starts: (run
    directory, domain, commands, environment, logs)."""
    out, domain = tmp_path / "run", new_domain()
    config = resolve_config("robot-adaptation", "dpo", SMALL)
    config.update(iterations=iterations, seed=0)
    RunStore(out).save_config(config)
    commands = node_commands(config, out, "lockstep", 1.0)
    env = ros_env(domain)
    logs = {name: open(tmp_path / f"{name}.log", "ab") for name in commands}
    for name in commands:  # bringup's order: the controller active before the sim starts
        procs[name] = subprocess.Popen(commands[name], env=env, stdout=logs[name], stderr=subprocess.STDOUT)
        if name in managed:
            with session(domain, "test_lifecycle_manager") as manager:
                bring_up(manager, [f"/{name}"], timeout=PATIENCE_S)
    return out, domain, commands, env, logs


def test_killed_learner_resumes_without_losing_or_repeating_a_batch(tmp_path):
    procs = {}
    try:
        out, domain, commands, env, logs = start_lockstep_nodes(tmp_path, 3, procs)
        # Kill the learner in the middle of the second batch: one of its episodes stored, one not yet.
        deadline = time.monotonic() + 120
        while not list((out / "batches" / "0001").glob("episode_*.npz")):
            assert time.monotonic() < deadline and procs["learner"].poll() is None, "learner did not get going"
            time.sleep(0.02)
        procs["learner"].send_signal(signal.SIGKILL)
        procs["learner"].wait()
        procs["learner"] = subprocess.Popen(commands["learner"], env=env, stdout=logs["learner"],
                                            stderr=subprocess.STDOUT)
        with session(domain, "test_lifecycle_manager") as manager:
            bring_up(manager, ["/learner"], timeout=PATIENCE_S)
        assert procs["learner"].wait(180) == 0
    finally:
        stop(*procs.values())
    resumed = json.loads((out / "thetas_seed0.json").read_text())
    assert resumed == offline_run(3)[0]
    # each batch stored exactly its two episodes, numbered in order
    stored = [(it, ep) for it, ep, _ in RunStore(out).all_episodes()]
    assert stored == [(0, 0), (0, 1), (1, 2), (1, 3), (2, 4), (2, 5)]


def test_a_learner_activated_late_loses_no_episode(tmp_path):
    """Configured, not yet active, while the simulator holds at the end of its first episode (as when a lost
    configure response is sent again 5 s later): the learner waits — the run is the offline one, bit for bit.
    Before, an inactive learner paused: it released the held world and dropped the episode."""
    from std_msgs.msg import Header
    from lifecycle_msgs.msg import Transition

    from dpo_ros.lifecycle_manager import change_state

    procs = {}
    try:
        out, domain, *_ = start_lockstep_nodes(tmp_path, 2, procs, managed=("controller",))
        with probe_node(domain) as (node, spin_until):
            holds = []
            node.create_subscription(Header, "sim_bridge/holding", holds.append, STREAM_QOS)
            with session(domain, "test_lifecycle_manager") as manager:
                change_state(manager, "/learner", Transition.TRANSITION_CONFIGURE, PATIENCE_S)
            assert spin_until(lambda: len(holds) >= 30), "the simulator never held"  # ≥ 3 s held, configured
            with session(domain, "test_lifecycle_manager") as manager:
                change_state(manager, "/learner", Transition.TRANSITION_ACTIVATE, PATIENCE_S)
        assert procs["learner"].wait(180) == 0
    finally:
        stop(*procs.values())
    assert json.loads((out / "thetas_seed0.json").read_text()) == offline_run(2)[0]
    assert [(it, ep) for it, ep, _ in RunStore(out).all_episodes()] == [(0, 0), (0, 1), (1, 2), (1, 3)]


def set_theta(node, spin_until, values):
    client = node.create_client(SetParameters, "/controller/set_parameters")
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=list(values))
    return call(node, spin_until, client, SetParameters.Request(parameters=[Parameter(name="theta", value=value)]))


def get_theta(node, spin_until):
    client = node.create_client(GetParameters, "/controller/get_parameters")
    return np.asarray(call(node, spin_until, client, GetParameters.Request(names=["theta"])).values[0]
                      .double_array_value)


@pytest.fixture
def controller(tmp_path):
    domain = new_domain()
    proc = start_active_controller({"max_theta_step": 0.5, "sim_node": "test_probe"}, domain,
                                   tmp_path / "controller.log")
    yield domain
    stop(proc)


def test_controller_rejects_bad_theta_and_changes_nothing(controller):
    factory = load_factory_theta().ravel()
    with probe_node(controller) as (node, spin_until):
        before = get_theta(node, spin_until)
        np.testing.assert_array_equal(before, factory)
        bad = {"nan": np.where(np.arange(18) == 3, np.nan, factory), "length": factory[:17],
               "step": factory + np.where(np.arange(18) == 0, 0.6, 0.0)}
        reasons = {}
        for name, values in bad.items():
            result = set_theta(node, spin_until, values).results[0]
            assert not result.successful
            reasons[name] = result.reason
        assert "NaN or Inf" in reasons["nan"] and "18 values" in reasons["length"]
        assert "exceeds max_theta_step" in reasons["step"]
        np.testing.assert_array_equal(get_theta(node, spin_until), before)
        good = set_theta(node, spin_until, factory + 0.25).results[0]
        assert good.successful
        np.testing.assert_array_equal(get_theta(node, spin_until), factory + 0.25)


def set_atomically(node, spin_until, params):
    client = node.create_client(SetParametersAtomically, "/controller/set_parameters_atomically")
    return call(node, spin_until, client, SetParametersAtomically.Request(parameters=params)).result


def theta_param(values):
    return Parameter(name="theta", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                         double_array_value=list(map(float, values))))


def sensor_rig(node, spin_until):
    """Sensor publishers matched to the controller, and what it answers: {step: transition}."""
    transitions = {}
    node.create_subscription(Float64MultiArray, "transitions",
                             lambda m: transitions.setdefault(int(m.data[0]), list(m.data)), HISTORY_QOS)
    pubs = [node.create_publisher(t, n, STREAM_QOS) for t, n in
            ((Imu, "imu"), (MagneticField, "magnetic_field"), (Vector3Stamped, "velocity"),
             (Vector3Stamped, "goal_compass"))]
    assert spin_until(lambda: all(p.get_subscription_count() for p in pubs))
    return pubs, transitions


def acted_with(node, spin_until, pubs, transitions, step, answered=lambda: True):
    """(policy version, action) of the controller's answer to a synthetic observation at ``step``."""
    obs = observe(node, spin_until, pubs, step, lambda: step in transitions and answered())
    record = transitions[step]
    return int(record[1]), np.asarray(record[-2:]), obs


def observe(node, spin_until, pubs, step, answered, gyro_z=0.1):
    """Publish the observation of ``step`` until ``answered()``, as the simulator repeats an unanswered one: a
    command goes to nobody while the controller's cmd_vel writer has not matched the probe's reader yet, and
    the controller refuses data from a publisher its graph cannot name yet. Returns the observation."""
    deadline = time.monotonic() + PATIENCE_S
    while True:
        obs = publish_sensors(node, pubs, step, gyro_z)
        if spin_until(answered, REPUBLISH_S):
            return obs
        assert time.monotonic() < deadline, f"no answer to the observation of step {step}"


def test_rejected_atomic_request_changes_nothing_in_either_order(controller):
    factory = load_factory_theta().ravel()
    bad_step = Parameter(name="max_theta_step", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                     double_value=-1.0))
    with probe_node(controller) as (node, spin_until):
        pubs, transitions = sensor_rig(node, spin_until)
        for order in ([theta_param(factory + 0.25), bad_step], [bad_step, theta_param(factory + 0.25)]):
            result = set_atomically(node, spin_until, order)
            assert not result.successful and "max_theta_step must be a float > 0" in result.reason
        np.testing.assert_array_equal(get_theta(node, spin_until), factory)
        version, action, obs = acted_with(node, spin_until, pubs, transitions, 1)
        assert version == 0  # the rejected θ never took effect
        np.testing.assert_array_equal(action, LinearPolicy(9, [-1, -1], [1, 1]).act(factory.reshape(2, 9), obs[None])[0])


def test_second_update_before_a_step_is_bounded_against_the_pending_theta(controller):
    factory = load_factory_theta().ravel()
    policy = LinearPolicy(9, [-1, -1], [1, 1])
    with probe_node(controller) as (node, spin_until):
        pubs, transitions = sensor_rig(node, spin_until)
        # max_theta_step 0.5: +0.8 is 0.4 from the pending +0.4 (allowed) but 0.8 from the applied θ
        assert set_theta(node, spin_until, factory + 0.4).results[0].successful
        assert set_theta(node, spin_until, factory + 0.8).results[0].successful
        # +1.2 pending, then +0.65: 0.15 from the applied +0.8 but 0.55 from the pending +1.2, so refused
        version, action, obs = acted_with(node, spin_until, pubs, transitions, 1)
        assert version == 1
        np.testing.assert_array_equal(action, policy.act((factory + 0.8).reshape(2, 9), obs[None])[0])
        assert set_theta(node, spin_until, factory + 1.2).results[0].successful
        refused = set_theta(node, spin_until, factory + 0.65).results[0]
        assert not refused.successful and "exceeds max_theta_step" in refused.reason
        version, action, obs = acted_with(node, spin_until, pubs, transitions, 2)
        assert version == 2
        np.testing.assert_array_equal(action, policy.act((factory + 1.2).reshape(2, 9), obs[None])[0])


def test_a_rollback_to_an_executed_version_passes_the_step_bound_and_a_new_theta_does_not(controller):
    # max_theta_step 0.5: walk θ away in allowed steps, each executed; a jump straight back to the factory θ
    # (1.2 per entry) is the guard's rollback to version 0, and only that exact θ is let past the bound.
    factory = load_factory_theta().ravel()
    with probe_node(controller) as (node, spin_until):
        pubs, transitions = sensor_rig(node, spin_until)
        for step, offset in enumerate((0.4, 0.8, 1.2), 1):
            assert set_theta(node, spin_until, factory + offset).results[0].successful
            assert acted_with(node, spin_until, pubs, transitions, step)[0] == step
        unknown = set_theta(node, spin_until, factory + 1e-9).results[0]
        assert not unknown.successful and "exceeds max_theta_step" in unknown.reason
        assert set_theta(node, spin_until, factory).results[0].successful
        version, action, obs = acted_with(node, spin_until, pubs, transitions, 4)
        assert version == 4
        np.testing.assert_array_equal(action, LinearPolicy(9, [-1, -1], [1, 1]).act(factory.reshape(2, 9), obs[None])[0])


def publish_sensors(node, pubs, step, gyro_z=0.1):
    t_ns = step * 20_000_000
    stamp = node.get_clock().now().to_msg()
    stamp.sec, stamp.nanosec = t_ns // 10**9, t_ns % 10**9
    imu = Imu()
    imu.header.stamp = stamp
    imu.linear_acceleration.x, imu.angular_velocity.z = 0.2, gyro_z
    mag = MagneticField()
    mag.header.stamp = stamp
    mag.magnetic_field.x = 0.3
    vel, compass = Vector3Stamped(), Vector3Stamped()
    vel.header.stamp = compass.header.stamp = stamp
    vel.vector.x = 0.5
    compass.vector.x, compass.vector.y = 0.6, 0.8
    for pub, msg in zip(pubs, (imu, mag, vel, compass)):
        pub.publish(msg)
    return np.array([0.2, 0.0, 0.6, 0.8, gyro_z, 0.3, 0.0, 0.5, 0.0])


def test_controller_stops_on_nan_sensor_data_and_resumes(controller):
    with probe_node(controller) as (node, spin_until):
        commands = {}
        node.create_subscription(TwistStamped, "cmd_vel", lambda m: commands.setdefault(
            decode_command(m, DT_NS)[0], decode_command(m, DT_NS)[1]), STREAM_QOS)
        pubs, transitions = sensor_rig(node, spin_until)
        observe(node, spin_until, pubs, 5, lambda: 5 in commands, gyro_z=float("nan"))
        assert list(commands[5]) == [0.0, 0.0]
        obs = observe(node, spin_until, pubs, 6, lambda: 6 in commands and 6 in transitions)
        expected = LinearPolicy(9, [-1, -1], [1, 1]).act(load_factory_theta(), obs[None])[0]
        np.testing.assert_array_equal(commands[6], expected)
        assert 5 not in transitions  # a safety stop is not a policy action


def command(step, forward, turn):
    return fill_command(TwistStamped(), step, [forward, turn], DT_NS)


def test_controller_diagnostics_warn_on_a_rejected_theta_and_error_on_stale_data(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus as Status

    domain = new_domain()
    proc = start_active_controller({"max_theta_step": 0.5, "stale_timeout": 0.5, "sim_node": "test_probe"}, domain,
                                   tmp_path / "c.log")
    try:
        with probe_node(domain) as (node, spin_until):
            diagnostics = Diagnostics(node)  # one subscription for the whole test: matched once, nothing missed
            ok = diagnostics.first(spin_until, "controller")
            assert ok.level == Status.OK and "waiting for the first observation" in ok.message
            assert not set_theta(node, spin_until, load_factory_theta().ravel() + 0.6).results[0].successful
            warn = diagnostics.first(spin_until, "controller", lambda s: s.level == Status.WARN)
            assert "last θ update rejected: theta step 0.6 exceeds max_theta_step 0.5" in warn.message
            assert {v.key: v.value for v in warn.values}["rejected updates"] == "1"
            pubs, transitions = sensor_rig(node, spin_until)
            observe(node, spin_until, pubs, 1, lambda: 1 in transitions)  # one observation, then nothing: stale
            error = diagnostics.first(spin_until, "controller", lambda s: s.level == Status.ERROR)
            assert "safety stop: commanding zero" in error.message
            assert {v.key: v.value for v in error.values}["safety stops"] == "1"
    finally:
        stop(proc)


def test_sim_that_waits_too_long_says_for_what_and_exits(tmp_path):
    # The simulator lives about two seconds here: what it says last is read from its log and exit code, which
    # no discovery delay can lose (its ERROR on /diagnostics: test_bringup_exits_non_zero_with_what_...).
    log = tmp_path / "sim.log"
    proc = start("sim_bridge.node", {"mode": "lockstep", "wait_timeout": 1.0}, new_domain(), log)
    try:
        assert proc.wait(PATIENCE_S) == 3
    finally:
        stop(proc)
    (fatal,) = [line for line in log.read_text().splitlines() if "[FATAL]" in line]
    assert "stalled: waited" in fatal and "for the command of step 0 on cmd_vel from /controller" in fatal


def test_controller_lifecycle_holds_when_inactive_and_drives_when_active(tmp_path):
    from lifecycle_msgs.msg import Transition

    from dpo_ros.lifecycle_manager import bring_down, change_state, get_state

    domain = new_domain()
    proc = start("dpo_ros.nodes.controller", {"sim_node": "test_probe"}, domain, tmp_path / "controller.log")
    try:
        with session(domain, "test_probe") as probe:
            node = probe.node
            spin_until = lambda predicate, timeout=PATIENCE_S: probe.spin_until(predicate, timeout)  # noqa: E731
            assert get_state(probe, "/controller", PATIENCE_S) == "unconfigured"
            change_state(probe, "/controller", Transition.TRANSITION_CONFIGURE, PATIENCE_S)
            assert get_state(probe, "/controller", PATIENCE_S) == "inactive"
            commands = {}
            node.create_subscription(TwistStamped, "cmd_vel", lambda m: commands.__setitem__(
                *decode_command(m, DT_NS)), STREAM_QOS)
            pubs, transitions = sensor_rig(node, spin_until)
            observe(node, spin_until, pubs, 1, lambda: 1 in commands)
            assert commands[1].tolist() == [0.0, 0.0] and not transitions  # hold: zero, not a policy action
            change_state(probe, "/controller", Transition.TRANSITION_ACTIVATE, PATIENCE_S)
            assert get_state(probe, "/controller", PATIENCE_S) == "active"
            version, action, obs = acted_with(node, spin_until, pubs, transitions, 2, lambda: 2 in commands)
            expected = LinearPolicy(9, [-1, -1], [1, 1]).act(load_factory_theta(), obs[None])[0]
            assert version == 0 and np.array_equal(action, expected) and np.array_equal(commands[2], expected)
            change_state(probe, "/controller", Transition.TRANSITION_DEACTIVATE, PATIENCE_S)
            observe(node, spin_until, pubs, 3, lambda: 3 in commands)
            assert commands[3].tolist() == [0.0, 0.0] and 3 not in transitions
            bring_down(probe, ["/controller"], PATIENCE_S)
        assert proc.wait(PATIENCE_S) == 0  # finalized: the process ends by itself, cleanly
    finally:
        stop(proc)


def test_an_identified_subscription_ignores_an_event_queued_before_it_was_destroyed():
    """The events executor can run a drain timer's or doorbell's event after ``destroy()`` (a controller taken
    through cleanup with data flowing died of it): the late drain must neither raise nor take or deliver."""
    from std_msgs.msg import Header

    from dpo_ros.nodes.publisher_identity import IdentifiedSubscription

    delivered = []
    with probe_node(new_domain()) as (node, spin_until):
        subscription = IdentifiedSubscription(node, Header, "late_drain", STREAM_QOS,
                                              lambda msg, publisher: delivered.append(msg))
        subscription.destroy()
        subscription._drain()  # what the executor does with the queued event
    assert delivered == []


def test_sim_bridge_rejects_malformed_commands_and_clips_out_of_range(tmp_path):
    domain, log = new_domain(), tmp_path / "sim.log"
    proc = start("sim_bridge.node", {"seed": 0, "mode": "lockstep", "controller_node": "test_probe"}, domain, log)
    try:
        with probe_node(domain) as (node, spin_until):
            rewards = {}
            node.create_subscription(Vector3Stamped, "reward",
                                     lambda m: rewards.setdefault(m.header.stamp.nanosec // 20_000_000, m), HISTORY_QOS)
            cmd = node.create_publisher(TwistStamped, "cmd_vel", STREAM_QOS)
            assert spin_until(lambda: 0 in rewards and cmd.get_subscription_count() > 0)
            off_grid, odom, sideways = command(0, 0.1, 0.1), command(0, 0.1, 0.1), command(0, 0.1, 0.1)
            off_grid.header.stamp.nanosec, odom.header.frame_id, sideways.twist.linear.y = 5, "odom", 0.3
            for bad in (command(0, float("nan"), 0.0), command(0, 0.1, float("inf")), off_grid, odom, sideways):
                cmd.publish(bad)
            assert not spin_until(lambda: 1 in rewards, timeout=1.5)  # nothing advanced
            cmd.publish(command(0, 3.0, -0.5))  # forward out of range: clipped, applied
            assert spin_until(lambda: 1 in rewards)
    finally:
        stop(proc)
    text = log.read_text()  # refusals are logged once per source and period (wire_guard): the first one here
    assert text.count("refused a cmd_vel command from /test_probe") == 1 and "NaN or Inf" in text
    assert "clipped to [1.0, -0.5]" in text


def test_compass_fault_can_be_injected_at_run_time(tmp_path):
    from sim_bridge.world import World

    domain = new_domain()
    proc = start("sim_bridge.node", {"seed": 4, "mode": "lockstep", "controller_node": "test_probe"}, domain,
                 tmp_path / "sim.log")
    try:
        with probe_node(domain) as (node, spin_until):
            compass = {}
            node.create_subscription(Vector3Stamped, "goal_compass",
                                     lambda m: compass.setdefault(m.header.stamp.nanosec // 20_000_000,
                                                                  (m.vector.x, m.vector.y)), STREAM_QOS)
            cmd = node.create_publisher(TwistStamped, "cmd_vel", STREAM_QOS)
            assert spin_until(lambda: 0 in compass and cmd.get_subscription_count() > 0)
            client = node.create_client(SetParameters, "/sim_bridge/set_parameters")
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=35.0)
            result = call(node, spin_until, client,
                          SetParameters.Request(parameters=[Parameter(name="compass_offset_deg", value=value)]))
            assert result.results[0].successful
            cmd.publish(command(0, 0.5, 0.2))
            assert spin_until(lambda: 1 in compass)
    finally:
        stop(proc)
    world = World(seed=4)
    world.reset()
    assert compass[0] == tuple(world.sensor_readings()["compass"])
    world.compass_offset_deg = 35.0
    world.step([0.5, 0.2])
    assert compass[1] == tuple(world.sensor_readings()["compass"])  # the same fault, bit for bit


def alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_bringup_killed_with_sigkill_leaves_no_node_behind(tmp_path):
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "50", "--out",
            str(tmp_path / "run"), "--domain-id", str(new_domain()), *[a for s in SMALL for a in ("--set", s)]]
    bringup = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    try:
        for line in bringup.stdout:
            if line.startswith("iter    1/"):
                break  # every node is up and the run is under way
        nodes = children_of(bringup.pid)
        assert len(nodes) >= 3, nodes
        bringup.kill()
        bringup.wait()
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline and any(alive(pid) for pid in nodes):
            time.sleep(0.2)
        assert not [pid for pid in nodes if alive(pid)]
        assert (tmp_path / "run" / "bag" / "metadata.yaml").exists()  # the recorder still closed its bag
    finally:
        bringup.kill()


def test_a_run_whose_whole_graph_was_killed_goes_on_when_bringup_is_started_again(tmp_path):
    # Power lost, say: bringup and every node gone mid-run. Started again, bringup continues the run with the
    # controller at the learner's θ and version and the simulator past every stored episode and step.
    out, small = tmp_path / "run", [a for s in SMALL for a in ("--set", s)]
    first = subprocess.Popen([sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "5",
                              "--out", str(out), "--domain-id", str(new_domain()), *small],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        read_to_first_iteration(first)
        while not list((out / "batches" / "0002").glob("episode_*.npz")):  # killed inside the third batch
            assert first.poll() is None, first.stderr.read()
            time.sleep(0.01)
        first.send_signal(signal.SIGKILL)
        first.wait()
    finally:
        first.kill()
    again = subprocess.run([sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--out", str(out),
                            "--domain-id", str(new_domain())], capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "resuming the run" in again.stdout and "iter    5/5" in again.stdout
    stored = [(it, ep) for it, ep, _ in RunStore(out).all_episodes()]
    assert [it for it, _ in stored] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]  # no batch lost or counted twice
    assert all(b > a for (_, a), (_, b) in zip(stored, stored[1:]))  # episodes numbered on, never reused
    steps = [record["steps"] for _, _, record in RunStore(out).all_episodes()]
    assert all(b[0] > a[-1] for a, b in zip(steps, steps[1:]))  # steps too: the audit keys on them
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"]["mismatches"] == 0 and summary["summary"]["random_actions"] == 0
    assert summary["audit"]["commands_checked"] == 5 * 2 * 40
    thetas = json.loads((out / "thetas_seed0.json").read_text())
    assert len(thetas) == 6 and thetas[:3] == offline_run(5)[0][:3]  # the part before the kill is the offline run's


def test_bringup_refuses_a_domain_with_nodes_of_the_same_names(tmp_path, capsys, monkeypatch):
    from dpo_ros import bringup
    from dpo_ros.ros_client import Session

    # bringup looks for DISCOVERY_S seconds; on a busy machine it can take longer to hear of a node that is
    # there. In-process, bringup's look lasts until it has heard of the squatter (the refusal under test).
    looked = Session.node_names

    def until_heard_of_the_squatter(self, settle):
        deadline = time.monotonic() + PATIENCE_S
        while True:
            names = looked(self, 0.1)
            if "/controller" in names or time.monotonic() > deadline:
                return names

    monkeypatch.setattr(Session, "node_names", until_heard_of_the_squatter)
    domain = new_domain()
    squatter = start("dpo_ros.nodes.controller", {}, domain, tmp_path / "other.log")
    try:
        code = bringup.main(["robot-adaptation", "--iterations", "1", "--out", str(tmp_path / "run"),
                             "--domain-id", str(domain)])
        err = capsys.readouterr().err
        assert code == 2 and "already has nodes named /controller" in err, err
        assert squatter.poll() is None  # the other run's node is left alone
    finally:
        stop(squatter)


# The stalled-run test's wait_timeout: the simulator's wait for the learner's first reset includes the learner's
# start-up, which a loaded machine (load average 15-20) stretched past 5 s.
STALL_S = 30


def test_bringup_exits_non_zero_with_what_a_stalled_run_waits_for(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus as Status

    domain = new_domain()
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "1000", "--out",
            str(tmp_path / "run"), "--domain-id", str(domain), "--wait-timeout", str(STALL_S),
            *[a for s in SMALL for a in ("--set", s)]]
    bringup = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    learner = None
    try:
        read_to_first_iteration(bringup)
        learner, sim = child(bringup.pid, "dpo_ros.nodes.learner"), child(bringup.pid, "sim_bridge.node")
        with probe_node(domain) as (node, spin_until):
            diagnostics = Diagnostics(node)
            diagnostics.first(spin_until, "sim_bridge")  # matched: whatever the simulator reports now arrives
            os.kill(learner, signal.SIGSTOP)  # a learner that never asks for the next episode
            error = diagnostics.first(spin_until, "sim_bridge", lambda s: s.level == Status.ERROR)
            assert spin_until(lambda: not alive(sim))
        os.kill(learner, signal.SIGCONT)  # the simulator is gone: bringup takes the learner down without waiting
        out, err = bringup.communicate(timeout=PATIENCE_S)
    finally:
        if learner is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(learner, signal.SIGCONT)
        bringup.kill()
    assert bringup.returncode == 3, err
    assert "sim_bridge exited with 3" in err and "for ~/reset or ~/proceed (from the learner) at the end of episode" in err
    assert error.message.startswith("stalled: waited") and "for ~/reset or ~/proceed (from the learner)" in error.message


def run_bringup_beside(args, probe_domain, act, timeout=240, hold="dpo_ros.nodes.learner"):
    """Run bringup while another node plays on its domain: ``act(node)`` returns (step, ready); step() is called
    every probe spin. The other node exists before bringup starts any node, and as soon as the learner is active
    the world is held (the process ``hold`` stopped) until ready(), i.e. until the other node's endpoints are
    matched: the rest of the run, all of its batches, happens with it in place, however long discovery takes
    (the run's --wait-timeout must be 0). The learner's own log says when it is active: bringup's relay of its
    progress lags under load, and a short run could end before a first progress line came through. A stopped
    process takes no part in discovery, so by default the learner, which none of the other node's topics need,
    is the one held (the simulator then waits at the end of the episode); when the learner is the reader to
    match, hold the simulator (``sim_bridge.node``) instead."""
    learner_log = Path(args[args.index("--out") + 1]) / "logs" / "learner.log"
    bringup = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    held = None
    try:
        with probe_node(probe_domain, "intruder") as (node, spin_until):
            step, ready = act(node)
            active = lambda: learner_log.exists() and "active: learning" in learner_log.read_text()  # noqa: E731
            spin_until(lambda: step() or active() or bringup.poll() is not None)
            assert active(), bringup.communicate(timeout=60)[0]
            held = child(bringup.pid, hold)
            os.kill(held, signal.SIGSTOP)
            assert spin_until(lambda: (step() or ready()) or bringup.poll() is not None), "never matched"
            os.kill(held, signal.SIGCONT)
            spin_until(lambda: step() or bringup.poll() is not None, timeout)
        output = bringup.communicate(timeout=60)[0]
    finally:
        if held is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(held, signal.SIGCONT)
        bringup.kill()
    return bringup.returncode, output


def test_a_foreign_cmd_vel_publisher_is_refused_counted_and_reported_while_the_run_completes(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    from dpo_ros.nodes.ros_common import DIAGNOSTICS_QOS

    out, domain = tmp_path / "run", new_domain()
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "3", "--out", str(out),
            "--domain-id", str(domain), "--wait-timeout", "0", *[a for s in SMALL for a in ("--set", s)]]
    reported = []

    def attack(node):
        cmd = node.create_publisher(TwistStamped, "cmd_vel", STREAM_QOS)
        # answer every observation first, with full throttle: executed even once, θ or the audit would differ
        heard = node.create_subscription(Vector3Stamped, "goal_compass", lambda m: cmd.publish(
            fill_command(TwistStamped(), (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // DT_NS,
                         [1.0, 1.0], DT_NS)), STREAM_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: reported.extend(
            s for s in m.status if s.name == "sim_bridge" and "other than the controller" in s.message),
            DIAGNOSTICS_QOS)
        # the simulator's observations reach the attacker; its cmd_vel readers (publisher identity) and the
        # recorder's have matched the attacker's commands
        return lambda: False, lambda: (heard.get_publisher_count() >= 1
                                       and cmd.get_subscription_count() >= IDENTIFIED_READERS + 1)

    code, output = run_bringup_beside(args, domain, attack)
    assert code == 0 and "0 mismatches, 0 random actions" in output, output[-3000:]
    assert json.loads((out / "thetas_seed0.json").read_text()) == offline_run(3)[0]
    refused = [int({v.key: v.value for v in s.values}["foreign commands refused"]) for s in reported]
    assert refused and max(refused) > 100 and reported[-1].level == b"\x01"  # WARN
    assert "refused a cmd_vel command from /intruder" in (out / "logs" / "sim_bridge.log").read_text()
    from dpo_ros.bag_audit import audit_bag
    bag = audit_bag(out / "bag")
    assert bag["random_actions"] == 0 and bag["cmd_vel_not_executed"] > 100


def test_fuzzed_topics_leave_every_node_up_and_nothing_wrong_recorded(tmp_path):
    """Garbage on every topic sim_bridge and controller subscribe to, during a run: NaN, off-grid, past, future
    and duplicate stamps, truncated bytes, a burst. The run completes bit-identical, both audits clean."""
    from rosgraph_msgs.msg import Clock

    out, domain = tmp_path / "run", new_domain()
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "3", "--out", str(out),
            "--domain-id", str(domain), "--wait-timeout", "0", *[a for s in SMALL for a in ("--set", s)]]
    sent = {"n": 0}

    def fuzz(node):
        pubs = {topic: node.create_publisher(t, topic, STREAM_QOS) for t, topic in (
            (Imu, "imu"), (MagneticField, "magnetic_field"), (Vector3Stamped, "velocity"),
            (Vector3Stamped, "goal_compass"), (TwistStamped, "cmd_vel"))}
        clock = node.create_publisher(Clock, "/clock", CLOCK_QOS)
        seen = []  # real steps from the (unfuzzed) reward topic, every 4th: enough garbage, the run still quick
        node.create_subscription(Vector3Stamped, "reward", lambda m: seen.append(m.header.stamp)
                                 if (m.header.stamp.nanosec // DT_NS) % 4 == 0 else None, HISTORY_QOS)

        def barrage(stamp, value):
            imu, mag, vel, compass = Imu(), MagneticField(), Vector3Stamped(), Vector3Stamped()
            twist = fill_command(TwistStamped(), 0, [value, value], DT_NS)
            for msg in (imu, mag, vel, compass, twist):
                msg.header.stamp = stamp
            imu.angular_velocity.z = mag.magnetic_field.x = vel.vector.x = compass.vector.x = value
            for topic, msg in zip(pubs, (imu, mag, vel, compass, twist)):
                pubs[topic].publish(msg)
                pubs[topic].publish(b"\x00\x01\x00\x00\x07")  # truncated CDR: wrong size for the type
            clock.publish(Clock(clock=stamp))
            sent["n"] += 1

        def step():
            while seen:  # each real observation gets a duplicate stamp, a past and a future one, NaN and huge
                real = seen.pop()
                barrage(real, float("nan"))
                past, future = type(real)(sec=real.sec, nanosec=real.nanosec), type(real)(sec=real.sec + 1,
                                                                                         nanosec=real.nanosec)
                past.sec = max(0, real.sec - 1)
                barrage(past, 1e300)
                barrage(future, -1.0)
                off_grid = type(real)(sec=real.sec, nanosec=(real.nanosec + 7) % 10**9)
                barrage(off_grid, 0.5)
                if not sent.get("burst") and sent["n"] > 200:
                    sent["burst"] = True
                    for _ in range(300):  # a burst: 3,300 messages at one stamp
                        barrage(real, 0.25)
            return False
        # every garbage stream reaches all its readers: the controller's (or simulator's) two and the recorder's
        return step, lambda: sent["n"] and all(p.get_subscription_count() >= IDENTIFIED_READERS + 1
                                               for p in pubs.values())

    code, output = run_bringup_beside(args, domain, fuzz)
    assert code == 0 and "0 mismatches, 0 random actions" in output, output[-3000:]
    assert sent["n"] > 500 and sent["burst"]
    assert json.loads((out / "thetas_seed0.json").read_text()) == offline_run(3)[0]
    from dpo_ros.bag_audit import audit_bag
    # No executed command contradicts the recorded policy. Under the 3,300-message burst the recorder may lose
    # real sensor messages (seen: 80 commands whose observation the bag lacks), so those count as unexplained,
    # not as mismatches; the bag of an unfuzzed run explains every command (the lockstep test).
    assert audit_bag(out / "bag")["mismatches"] == 0
    logs = {name: (out / "logs" / f"{name}.log").read_text() for name in ("sim_bridge", "controller")}
    assert "refused a cmd_vel command from /intruder" in logs["sim_bridge"]
    assert "data from /intruder: only /sim_bridge feeds the controller" in logs["controller"]
