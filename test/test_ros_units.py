"""Pure parts of the ROS nodes: wire formats, θ validation, stamp matching, episode assembly, run store."""
import re

import numpy as np
import pytest

from dpo_ros.nodes.episode_assembly import assemble, rollout_arrays
from dpo_ros.nodes.run_store import RunStore
from dpo_ros.nodes.theta_validation import validate_theta
from dpo_ros.nodes.wire import (MalformedMessage, decode_command, decode_transition, encode_transition,
                                fill_command, step_to_time, time_to_step)

CURRENT = np.arange(18, dtype=float).reshape(2, 9)


def test_valid_theta_is_accepted_in_the_current_shape():
    theta, reason = validate_theta((CURRENT + 0.5).ravel().tolist(), CURRENT, max_step=0.5)
    assert reason == "" and theta.shape == (2, 9)
    np.testing.assert_array_equal(theta, CURRENT + 0.5)


@pytest.mark.parametrize("values, message", [
    ([0.0] * 17, "must have 18 values"),
    ([float("nan")] + [0.0] * 17, "NaN or Inf at indices [0]"),
    ((CURRENT + 0.6).ravel().tolist(), "exceeds max_theta_step"),
])
def test_bad_theta_is_rejected_with_a_reason(values, message):
    theta, reason = validate_theta(values, CURRENT, max_step=0.5)
    assert theta is None and message in reason


def test_a_rollback_to_an_executed_theta_may_exceed_the_step_bound_and_nothing_else_may():
    earlier = CURRENT - 3.0  # a version the controller ran before
    theta, reason = validate_theta(earlier.ravel().tolist(), CURRENT, 0.5, executed=[CURRENT, earlier])
    assert reason == "" and np.array_equal(theta, earlier)
    nearly = earlier.copy()
    nearly[1, 4] += 1e-12  # not bit-identical: an unknown θ, bounded as any
    assert "exceeds max_theta_step" in validate_theta(nearly.ravel().tolist(), CURRENT, 0.5, executed=[earlier])[1]


def test_step_bound_is_the_largest_single_entry_change():
    one_entry = CURRENT.copy()
    one_entry[1, 4] += 0.6  # the mean |Δ| is 0.033, far inside the bound; the max is not
    theta, reason = validate_theta(one_entry.ravel().tolist(), CURRENT, max_step=0.5)
    assert theta is None and "theta step 0.6 exceeds" in reason
    one_entry[1, 4] = CURRENT[1, 4] - 0.5  # exactly at the bound: allowed
    assert validate_theta(one_entry.ravel().tolist(), CURRENT, max_step=0.5)[1] == ""


def test_inf_theta_is_rejected():
    values = CURRENT.ravel().tolist()
    values[5] = float("inf")
    assert validate_theta(values, CURRENT, 10.0)[0] is None


def twist(step_ns=41 * 20_000_000, frame="base_link", **fields):
    from geometry_msgs.msg import TwistStamped

    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step_ns, 10**9)
    msg.header.frame_id = frame
    for name, value in fields.items():
        part, axis = name.split("_")
        setattr(getattr(msg.twist, part), axis, value)
    return msg


def test_command_is_a_twist_stamped_at_its_step_in_the_base_frame():
    msg = fill_command(twist(0), 41, np.array([0.25, -1.0]), 20_000_000)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 820_000_000)
    assert msg.header.frame_id == "base_link"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.25, -1.0)
    assert (msg.twist.linear.y, msg.twist.linear.z, msg.twist.angular.x, msg.twist.angular.y) == (0, 0, 0, 0)
    step, action = decode_command(msg, 20_000_000)
    assert step == 41 and action.tolist() == [0.25, -1.0]


@pytest.mark.parametrize("msg, message", [
    (twist(frame="odom"), "frame_id must be 'base_link'"),
    (twist(step_ns=41 * 20_000_000 + 1), "not on the control-step grid"),
    (twist(step_ns=-20_000_000), "step >= 0"),
    (twist(linear_x=float("nan")), "NaN or Inf"),
    (twist(angular_z=float("inf")), "NaN or Inf"),
    (twist(linear_y=0.1), "linear.y/z and angular.x/y must be 0"),
    (twist(angular_x=-0.2), "linear.y/z and angular.x/y must be 0"),
])
def test_malformed_commands_are_refused_with_a_reason(msg, message):
    with pytest.raises(MalformedMessage, match=re.escape(message)):
        decode_command(msg, 20_000_000)


def test_transition_round_trip_is_exact():
    obs, act = np.random.default_rng(1).normal(size=9), np.array([0.1, -0.7])
    step, version, obs2, act2 = decode_transition(encode_transition(123456, 7, obs, act), 9, 2)
    assert (step, version) == (123456, 7)
    np.testing.assert_array_equal(obs2, obs)
    np.testing.assert_array_equal(act2, act)


def test_stamps_map_to_control_steps_exactly():
    dt = 20_000_000
    for step in (0, 1, 49, 50, 123_456_789):
        assert time_to_step(*step_to_time(step, dt), dt) == step
    with pytest.raises(MalformedMessage):
        time_to_step(0, 10_000_001, dt)


def test_episode_assembly_pairs_rewards_and_next_observations():
    obs = {k: np.full(9, float(k)) for k in range(10, 14)}
    transitions = {k: (3, obs[k], np.array([k / 100, 0.0])) for k in range(10, 14)}
    rewards = {10: (0.0, 4, 0), 11: (0.5, 4, 1), 12: (0.25, 4, 2), 13: (1.0, 4, 3)}
    record = assemble(transitions, rewards, 10, 3)
    assert record["rewards"].tolist() == [0.5, 0.25, 1.0]
    np.testing.assert_array_equal(record["next_observations"][:, 0], [11, 12, 13])
    assert record["alive"].all() and record["versions"].tolist() == [3, 3, 3]
    assert assemble(transitions, rewards, 10, 4) is None  # reward of the 4th step not in yet
    del transitions[12]  # the controller stopped the robot at step 12: steps 11 and 12 are not learnable
    record = assemble(transitions, rewards, 10, 3)
    assert record["alive"].tolist() == [True, False, False]
    arrays = rollout_arrays([record])
    assert np.isfinite(arrays["states"]).all() and arrays["alive"].shape == (1, 3)


def test_run_store_round_trips_and_writes_atomically(tmp_path):
    store = RunStore(tmp_path)
    record = {"steps": np.arange(3), "versions": np.zeros(3, np.int64), "observations": np.ones((3, 9)),
              "actions": np.zeros((3, 2)), "rewards": np.ones(3), "next_observations": np.ones((3, 9)),
              "alive": np.ones(3, bool)}
    store.save_episode(0, 7, record)
    store.save_state({"iteration": 0})
    loaded = store.episodes(0)[7]
    for key, value in record.items():
        np.testing.assert_array_equal(loaded[key], value)
    assert not list(tmp_path.rglob(".*.tmp"))
    with pytest.raises(ValueError, match="lacks"):
        store.save_episode(0, 8, {"steps": np.arange(3)})


def test_a_resumed_run_records_beside_its_earlier_bags(tmp_path):
    from dpo_ros.nodes.recorder import free_bag_path, ros_type_name
    from sensor_msgs.msg import Imu

    assert free_bag_path(tmp_path / "bag") == tmp_path / "bag"
    (tmp_path / "bag").mkdir()
    assert free_bag_path(tmp_path / "bag") == tmp_path / "bag_1"
    (tmp_path / "bag_1").mkdir()
    assert free_bag_path(tmp_path / "bag") == tmp_path / "bag_2"
    assert ros_type_name(Imu) == "sensor_msgs/msg/Imu"
