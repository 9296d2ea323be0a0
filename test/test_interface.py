"""The robot interface file: validation (each broken kind names its file and key), field paths, transforms, the
joins, the command codec, and the point robot's file reproducing what the simulator computes, bit for bit."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.config_files import config_dir, task_interface_path
from dpo_ros.interface import InterfaceError, load_interface
from dpo_ros.interface.alignment import AsOfJoin, ExactJoin, make_join
from dpo_ros.interface.commands import CommandCodec
from dpo_ros.interface.fields import FieldError, message_class, number_reader
from dpo_ros.interface.observations import ObservationDecoder, finite_or_reason
from dpo_ros.interface.stamps import stamp_of
from dpo_ros.nodes.ros_common import stamp
from dpo_ros.nodes.wire import fill_command

POINT_ROBOT = config_dir() / "interfaces" / "point_robot.yaml"


def point_robot_data() -> dict:
    with open(POINT_ROBOT) as fh:
        return yaml.safe_load(fh)


def write(tmp_path: Path, data: dict, name: str = "robot.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def broken(tmp_path: Path, change) -> InterfaceError:
    data = point_robot_data()
    data["policy"]["factory"] = str(config_dir() / "robot_factory_policy.yaml")
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(InterfaceError) as err:
        load_interface(path)
    assert str(path) in str(err.value)
    return err.value


# -- validation: every broken kind names the file and the key -------------------------------------------------
def test_the_robot_adaptation_task_names_the_point_robot_file_and_it_loads():
    robot = load_interface(task_interface_path("robot-adaptation"))
    assert robot.path == POINT_ROBOT and robot.theta_shape == (2, 9)
    assert robot.observation_topics == ("imu", "goal_compass", "magnetic_field", "velocity")
    assert robot.factory_theta.shape == (2, 9) and robot.timing.control_period_ns == 20_000_000


def test_an_unknown_message_type_names_the_key(tmp_path):
    err = broken(tmp_path, lambda d: d["observations"][3].update(type="sensor_msgs/Compass"))
    assert err.key == "observations[3].type" and "no message 'Compass'" in str(err)
    err = broken(tmp_path, lambda d: d["observations"][0].update(type="robot_msgs/Imu"))
    assert err.key == "observations[0].type" and "no message package 'robot_msgs'" in str(err)


def test_a_missing_field_names_the_key(tmp_path):
    err = broken(tmp_path, lambda d: d["observations"][4].update(field="angular_velocity.w"))
    assert err.key == "observations[4].field" and "has no field 'w'" in str(err)
    err = broken(tmp_path, lambda d: d["observations"][5].pop("field"))
    assert err.key == "observations[5].field" and "missing" in str(err)
    err = broken(tmp_path, lambda d: d["actions"]["fields"][1].update(field="twist.angular.q"))
    assert err.key == "actions.fields[1].field"


def test_dimensions_that_disagree_with_theta_name_the_key(tmp_path):
    theta = tmp_path / "theta.yaml"
    theta.write_text(yaml.safe_dump({"theta": np.zeros((2, 8)).tolist()}))
    err = broken(tmp_path, lambda d: d["policy"].update(factory=str(theta)))
    assert err.key == "policy.factory" and "(2, 9)" in str(err) and "(2, 8)" in str(err)
    robot = load_interface(POINT_ROBOT)
    with pytest.raises(InterfaceError, match=r"theta.*\(3, 9\)") as caught:
        robot.check_theta(np.zeros((3, 9)), "theta", "theta")
    assert caught.value.key == "theta" and caught.value.path == POINT_ROBOT


@pytest.mark.parametrize("bound", ["low", "high"])
def test_an_action_without_bounds_names_the_key(tmp_path, bound):
    err = broken(tmp_path, lambda d: d["actions"]["fields"][0].pop(bound))
    assert err.key == f"actions.fields[0].{bound}" and "bounds" in str(err)


@pytest.mark.parametrize("change, key", [
    (lambda d: d["observations"][0].update(colour="red"), "observations[0].colour"),  # a misspelt key
    (lambda d: d["observations"][0].pop("low"), "observations[0].low"),  # the grid needs bounds
    (lambda d: d["observations"][0].update(low=2.0, high=1.0), "observations[0].high"),
    (lambda d: d["actions"].update(type="geometry_msgs/Wrench"), "actions.type"),
    (lambda d: d["timing"].update(alignment="nearest"), "timing.alignment"),
    (lambda d: d["timing"].update(alignment="as_of"), "timing.trigger"),
    (lambda d: d["timing"]["qos"].update(reward="fast"), "timing.qos.reward"),
    (lambda d: d["publishers"].pop("velocity"), "publishers.velocity"),
    (lambda d: d["observations"][1].update(type="geometry_msgs/Vector3Stamped", field="vector.x"),
     "observations[1].type"),  # one topic, one type
    (lambda d: d["observations"][2].update(transform="spin"), "observations[2].field"),
    (lambda d: d["reward"].update(field="vector.w"), "reward.field"),
])
def test_other_mistakes_name_their_key(tmp_path, change, key):
    assert broken(tmp_path, change).key == key


# -- field paths and transforms --------------------------------------------------------------------------------
def test_name_indexed_arrays_read_as_joint_state_broadcaster_publishes_them():
    JointState = message_class("sensor_msgs/JointState")
    msg = JointState(name=["pole", "cart"], position=[0.25, -1.5], velocity=[2.0, 3.0])
    assert number_reader(JointState, "position[cart]")(msg) == -1.5
    assert number_reader(JointState, "velocity[pole]")(msg) == 2.0
    assert number_reader(JointState, "position[1]")(msg) == -1.5
    with pytest.raises(ValueError):
        number_reader(JointState, "position[slider]")(msg)  # a message without the joint is refused, not 0
    with pytest.raises(FieldError, match="is an array"):
        number_reader(JointState, "position")
    Float64MultiArray = message_class("std_msgs/Float64MultiArray")
    with pytest.raises(FieldError, match="no 'name' array"):
        number_reader(Float64MultiArray, "data[cart]")


def test_yaw_transforms_of_a_quaternion_give_the_known_angle():
    Odometry = message_class("nav_msgs/Odometry")
    msg = Odometry()
    yaw = 2.5
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    path = "pose.pose.orientation"
    assert number_reader(Odometry, path, "yaw")(msg) == pytest.approx(yaw, abs=1e-12)
    assert number_reader(Odometry, path, "cos_yaw")(msg) == pytest.approx(math.cos(yaw), abs=1e-12)
    assert number_reader(Odometry, path, "sin_yaw")(msg) == pytest.approx(math.sin(yaw), abs=1e-12)
    with pytest.raises(FieldError, match="needs a geometry_msgs/Quaternion"):
        number_reader(Odometry, "twist.twist.linear", "yaw")


def test_unit_vector_transforms_of_a_2d_field():
    Vector3Stamped = message_class("geometry_msgs/Vector3Stamped")
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y = 3.0, -4.0
    assert number_reader(Vector3Stamped, "vector", "unit_x")(msg) == 0.6
    assert number_reader(Vector3Stamped, "vector", "unit_y")(msg) == -0.8
    assert number_reader(Vector3Stamped, "vector", "norm_xy")(msg) == 5.0
    with pytest.raises(FieldError, match="numbers x and y"):
        number_reader(Vector3Stamped, "header", "unit_x")


# -- the joins -------------------------------------------------------------------------------------------------
def test_the_exact_join_completes_by_stamp_in_any_order_and_drops_the_late():
    join = ExactJoin(("imu", "compass"))
    assert join.add("imu", 1, (1.0,)) is None
    assert join.add("imu", 2, (2.0,)) is None
    assert join.add("compass", 2, (20.0,)) == (2, {"imu": (2.0,), "compass": (20.0,)})
    assert join.add("compass", 1, (10.0,)) is None and not join.pending  # older than a completed stamp
    with pytest.raises(KeyError):
        join.add("odom", 3, (0.0,))


@given(st.lists(st.integers(0, 30), min_size=1, max_size=200))
@settings(max_examples=50, deadline=None)
def test_the_exact_join_stays_bounded_and_its_stamps_only_grow(stamps):
    join, completed = ExactJoin(("a", "b"), max_pending=8), []
    for i, t in enumerate(stamps):
        done = join.add("ab"[i % 2], t, (float(t),))
        if done:
            completed.append(done[0])
        assert len(join.pending) <= 9
    assert completed == sorted(set(completed))


def test_the_as_of_join_takes_the_newest_fresh_message_and_refuses_a_stale_one():
    join = AsOfJoin(("imu", "odom"), "imu", {"odom": 50_000_000}, period_ns=1_000_000)
    assert join.add("imu", 100_000_000, (1.0,)) is None and join.problem == "no odom message yet"
    join.add("odom", 90_000_000, (5.0,))
    join.add("odom", 80_000_000, (4.0,))  # older than the newest: not taken
    assert join.add("imu", 120_000_000, (2.0,)) == (120_000_000, {"imu": (2.0,), "odom": (5.0,)})
    assert join.add("imu", 110_000_000, (3.0,)) is None  # a step never goes back in time
    assert join.add("imu", 141_000_000, (3.0,)) is None and "odom is 0.051 s old" in join.problem
    join.add("odom", 150_000_000, (6.0,))  # newer than the trigger: the latest there is
    assert join.add("imu", 142_000_000, (4.0,))[1]["odom"] == (6.0,)


def test_the_as_of_join_starts_one_step_per_control_period():
    join = AsOfJoin(("imu", "odom"), "imu", {"odom": 10**9}, period_ns=50_000_000)
    join.add("odom", 0, (1.0,))
    starts = [t for t in range(0, 200_000_000, 10_000_000) if join.add("imu", t, (0.0,))]  # a 100 Hz IMU
    assert starts == [0, 50_000_000, 100_000_000, 150_000_000]


# -- the point robot: the file reproduces what the simulator computes ------------------------------------------
def test_the_point_robot_file_assembles_the_world_observation_bit_for_bit():
    from sim_bridge.messages import sensor_messages
    from sim_bridge.world import World

    robot = load_interface(POINT_ROBOT)
    decoder, join = ObservationDecoder(robot), ExactJoin(robot.observation_topics)
    world = World({"compass_offset_deg": 20.0}, seed=7)
    observation = world.reset()
    topics = ("imu", "magnetic_field", "velocity", "goal_compass")  # the simulator's publishing order
    for k in range(1, 120):
        messages = sensor_messages(world.sensor_readings(), stamp(0, k))
        done = [join.add(t, k, decoder.values(t, m)) for t, m in zip(topics, messages)]
        assembled, reason = finite_or_reason(decoder.vector(done[-1][1]))
        assert reason == "" and assembled.tobytes() == observation.tobytes()
        observation, _, _ = world.step([math.sin(k), math.cos(3 * k)])


def test_a_nan_reading_gives_no_observation_and_a_reason():
    observation, reason = finite_or_reason(np.array([0.0, np.nan, 1.0]))
    assert observation is None and "finite" in reason and "[1]" in reason


def twist_bits(msg) -> bytes:
    t = msg.twist
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]).tobytes()


def test_the_point_robot_command_is_the_wire_command_bit_for_bit():
    codec = CommandCodec(load_interface(POINT_ROBOT).actions)
    TwistStamped = message_class("geometry_msgs/TwistStamped")
    for step, action in ((0, [0.0, -0.0]), (17, [0.25, -1.0]), (123_456, [1.0, 0.3333333333333333])):
        ours, wire = codec.encode(step, np.array(action), 20_000_000), fill_command(TwistStamped(), step, action,
                                                                                    20_000_000)
        assert ours == wire and twist_bits(ours) == twist_bits(wire)  # −0.0 stays −0.0
        assert codec.decode(ours).tobytes() == np.array(action).tobytes()


def test_a_forward_command_controller_gets_scaled_data_in_declared_order(tmp_path):
    data = point_robot_data()
    data["policy"] = {}
    data["actions"] = {"topic": "/cart_effort_controller/commands", "type": "std_msgs/Float64MultiArray",
                       "fields": [{"name": "b", "field": "data[1]", "low": -1.0, "high": 1.0, "scale": 2.0},
                                  {"name": "a", "field": "data[0]", "low": -1.0, "high": 1.0, "scale": 10.0}]}
    codec = CommandCodec(load_interface(write(tmp_path, data)).actions)
    msg = codec.encode(5, np.array([0.5, -0.25]), 20_000_000)
    assert list(msg.data) == [-2.5, 1.0]
    assert codec.decode(msg).tolist() == [0.5, -0.25]
    data["actions"]["fields"][0]["field"] = "data[0]"
    with pytest.raises(InterfaceError) as err:
        load_interface(write(tmp_path, data))
    assert err.value.key == "actions.fields"


# -- the worked differential-drive interface (docs/robots.md) ---------------------------------------------------
def test_the_diff_drive_example_validates_and_decodes_a_message_of_each_declared_type():
    robot = load_interface(config_dir() / "interfaces" / "diff_drive_example.yaml")
    assert robot.theta_shape == (2, 6) and robot.factory_theta is None and robot.episodes.reset is None
    assert robot.timing.alignment == "as_of" and robot.timing.staleness_ns == {"odom": 100_000_000}
    Odometry, Imu = message_class("nav_msgs/Odometry"), message_class("sensor_msgs/Imu")
    assert {robot.topic_type(t) for t in robot.observation_topics} == {"nav_msgs/Odometry", "sensor_msgs/Imu"}
    odom, imu = Odometry(), Imu()
    odom.header.stamp, imu.header.stamp = stamp(3, 0), stamp(3, 40_000_000)
    odom.twist.twist.linear.x, odom.twist.twist.angular.z = 0.25, -0.5
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(0.3), math.cos(0.3)  # yaw 0.6
    imu.angular_velocity.z, imu.linear_acceleration.x = -0.45, 9.8
    decoder, join = ObservationDecoder(robot), make_join(robot)
    assert join.add("odom", stamp_of(odom), decoder.values("odom", odom)) is None
    t_ns, parts = join.add("imu/data", stamp_of(imu), decoder.values("imu/data", imu))
    assert t_ns == 3_040_000_000
    np.testing.assert_allclose(decoder.vector(parts), [0.25, -0.5, math.cos(0.6), math.sin(0.6), -0.45, 1.0],
                               rtol=0, atol=1e-12)
    command = CommandCodec(robot.actions).encode(int(t_ns // robot.timing.control_period_ns), np.array([0.6, -1.0]),
                                                 robot.timing.control_period_ns)
    assert type(command).__name__ == "TwistStamped" and command.header.frame_id == "base_link"
    assert (command.twist.linear.x, command.twist.angular.z) == (0.3, -1.5)  # m/s, rad/s
    assert (command.header.stamp.sec, command.header.stamp.nanosec) == (3, 0)  # the step's time on the grid
    assert robot.reward.function == "negative_quadratic" and robot.reward.targets[0] == 0.3
    assert robot.reward.weights == (1.0, 0.0, 0.0, 0.0, 0.1, 0.0)


def test_a_feature_without_scale_or_offset_keeps_its_bits_even_minus_zero():
    decoder = ObservationDecoder(load_interface(POINT_ROBOT))
    msg = message_class("geometry_msgs/Vector3Stamped")()
    msg.vector.x, msg.vector.y = -0.0, 5e-324
    assert np.array(decoder.values("velocity", msg)).tobytes() == np.array([-0.0, 5e-324]).tobytes()


def test_the_reward_reader_takes_the_declared_fields_and_refuses_what_the_learner_cannot_use(tmp_path):
    from dpo_ros.interface.reward import RewardReader
    from dpo_ros.nodes.wire import decode_reward

    read = RewardReader(load_interface(POINT_ROBOT))
    msg = message_class("geometry_msgs/Vector3Stamped")()
    msg.header.stamp = stamp(1, 20_000_000)
    msg.vector.x, msg.vector.y, msg.vector.z = -0.25, 3.0, 7.0
    assert read(msg) == (-0.25, 3.0, 7.0)
    assert decode_reward(msg, 20_000_000, read) == decode_reward(msg, 20_000_000) == (51, -0.25, 3, 7)
    with pytest.raises(InterfaceError) as err:
        RewardReader(load_interface(config_dir() / "interfaces" / "diff_drive_example.yaml"))
    assert err.value.key == "reward" and "declared reward function" in str(err.value)
    data = point_robot_data()
    data["policy"] = {}
    del data["reward"]["step_field"]
    with pytest.raises(InterfaceError) as err:
        RewardReader(load_interface(write(tmp_path, data)))
    assert err.value.key == "reward.step_field"


def test_a_ros2_control_robot_fits_the_schema_joint_states_in_forward_command_out(tmp_path):
    """The cart-pole's wire (joint_state_broadcaster, a forward_command_controller): features by joint name, one
    effort command in newtons = action × 10, no stamp on the command."""
    joint = {"topic": "joint_states", "type": "sensor_msgs/JointState"}
    data = {"robot": "cartpole", "observations": [
        {**joint, "name": "cart_x", "field": "position[cart]", "low": -2.4, "high": 2.4},
        {**joint, "name": "cart_v", "field": "velocity[cart]", "low": -5.0, "high": 5.0},
        {**joint, "name": "pole_angle", "field": "position[pole]", "low": -0.5, "high": 0.5},
        {**joint, "name": "pole_rate", "field": "velocity[pole]", "low": -5.0, "high": 5.0}],
        "actions": {"topic": "/cart_effort_controller/commands", "type": "std_msgs/Float64MultiArray",
                    "fields": [{"name": "force", "field": "data[0]", "low": -1.0, "high": 1.0, "scale": 10.0}]},
        "reward": point_robot_data()["reward"], "timing": {"control_period": 0.02, "alignment": "exact"},
        "episodes": {"reset": "sim_bridge/reset"},
        "publishers": {"joint_states": ["sim_bridge"], "reward": ["sim_bridge"]}}
    robot = load_interface(write(tmp_path, data))
    assert robot.theta_shape == (1, 4) and robot.observation_topics == ("joint_states",)
    msg = message_class("sensor_msgs/JointState")(name=["pole", "cart"], position=[0.1, -0.3], velocity=[2.0, 0.7])
    msg.header.stamp = stamp(0, 40_000_000)
    decoder, join = ObservationDecoder(robot), make_join(robot)
    t_ns, parts = join.add("joint_states", stamp_of(msg), decoder.values("joint_states", msg))
    assert t_ns == 40_000_000 and decoder.vector(parts).tolist() == [-0.3, 0.7, 0.1, 2.0]
    command = CommandCodec(robot.actions).encode(2, np.array([-0.35]), 20_000_000)
    assert list(command.data) == [-3.5] and not hasattr(command, "header")
    unnamed = message_class("sensor_msgs/JointState")(name=["pole"], position=[0.1], velocity=[2.0])
    with pytest.raises(ValueError):
        decoder.values("joint_states", unnamed)  # the guard refuses it: no cart joint, no observation
