"""The cart-pole's interface file against its simulator (joint states in, effort commands out, the executed record),
and declared reward functions: their validation (each mistake names the file and key) and known values."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from dpo_ros.config_files import task_interface_path
from dpo_ros.interface import InterfaceError, load_interface
from dpo_ros.interface.alignment import make_join
from dpo_ros.interface.commands import CommandCodec, executed_type
from dpo_ros.interface.observations import ObservationDecoder
from dpo_ros.interface.reward_function import declared_reward
from dpo_ros.interface.stamps import stamp_of
from dpo_ros.nodes.ros_common import stamp
from sim_bridge.cartpole_world import CartPoleWorld
from sim_bridge.robot_io import CARTPOLE

CARTPOLE_FILE = task_interface_path("cartpole-adaptation")


def cartpole_data() -> dict:
    with open(CARTPOLE_FILE) as fh:
        data = yaml.safe_load(fh)
    data["policy"]["factory"] = str((CARTPOLE_FILE.parent / data["policy"]["factory"]).resolve())
    return data


def test_the_cartpole_file_validates_and_reads_the_simulators_joint_states_bit_for_bit():
    robot = load_interface(CARTPOLE_FILE)
    assert robot.theta_shape == (1, 4) and robot.factory_theta.shape == (1, 4)
    assert robot.observation_topics == ("joint_states",) and robot.fault.parameter == CARTPOLE.fault
    assert (robot.actions.topic, robot.actions.type) == (CARTPOLE.command[1], "std_msgs/Float64MultiArray")
    world, decoder, join = CartPoleWorld({"start_angle": 0.5}, seed=3), ObservationDecoder(robot), make_join(robot)
    obs = world.reset()
    for step in range(1, 30):
        obs, _, _ = world.step([0.7 * np.sin(step)])
        (msg,) = CARTPOLE.sensor_messages(world, stamp(0, step * 20_000_000))
        t_ns, parts = join.add("joint_states", stamp_of(msg), decoder.values("joint_states", msg))
        assert t_ns == step * 20_000_000 and decoder.vector(parts).tobytes() == obs.tobytes()


def test_the_controllers_command_is_the_force_the_simulator_executes_and_records():
    robot = load_interface(CARTPOLE_FILE)
    codec = CommandCodec(robot.actions)
    action = np.array([-0.3700000000000001])
    command = codec.encode(7, action, 20_000_000)
    step, received = CARTPOLE.decode(command, 20_000_000)
    assert step is None and list(command.data) == [float(action[0] * 10.0)]
    record = CARTPOLE.executed_message(7, received, 20_000_000)
    assert executed_type(robot.actions) == "sensor_msgs/JointState" and type(record).__name__ == "JointState"
    assert stamp_of(record) == 7 * 20_000_000 and codec.physical(record).tolist() == list(command.data)


def test_a_saturated_quadratic_is_the_capped_sum_over_the_scaled_features_of_every_sample():
    reward = declared_reward(load_interface(CARTPOLE_FILE))
    features = np.array([[1.5, 7.0, 0.1, -7.0],    # (0.5)² + (0.5)² = 0.5
                         [0.0, 0.0, 0.0, 0.0],     # upright at the centre
                         [-6.0, 0.0, 0.0, 0.0],    # (−2)² = 4: capped at 1
                         [0.0, 0.0, -0.2, 3.0]])   # (−1)²
    assert reward(features).tolist() == [-0.5, -0.0, -1.0, -1.0]


def test_a_negative_quadratic_weighs_each_features_distance_to_its_target(tmp_path):
    data = cartpole_data()
    data["reward"] = {"topic": "reward", "type": "geometry_msgs/Vector3Stamped", "field": "vector.x",
                      "function": "negative_quadratic", "weights": {"cart_position": 2.0, "pole_angle": 0.5},
                      "targets": {"cart_position": 1.0}}
    reward = declared_reward(load_interface(write(tmp_path, data)))
    assert reward(np.array([[3.0, 9.0, 2.0, 9.0], [1.0, 0.0, 0.0, 0.0]])).tolist() == [-(2 * 4 + 0.5 * 4), -0.0]


def write(tmp_path, data):
    path = tmp_path / "cartpole.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("change, key, words", [
    (lambda r: r.update(function="gaussian"), "reward.function", "one of negative_quadratic, saturated_quadratic"),
    (lambda r: r["scales"].update(cart_angle=1.0), "reward.scales.cart_angle", "an observation name"),
    (lambda r: r["scales"].update(pole_angle=0.0), "reward.scales.pole_angle", "a positive number"),
    (lambda r: r.pop("scales"), "reward.scales", "missing"),
    (lambda r: r.update(cap=-1.0), "reward.cap", "a positive number"),
    (lambda r: r.update(weights={"pole_angle": 1.0}), "reward.weights", "unknown key"),
])
def test_a_broken_declared_reward_names_the_file_and_its_key(tmp_path, change, key, words):
    data = copy.deepcopy(cartpole_data())
    change(data["reward"])
    path = write(tmp_path, data)
    with pytest.raises(InterfaceError) as err:
        load_interface(path)
    assert err.value.key == key and str(path) in str(err.value) and words in str(err.value)


def test_an_interface_declaring_only_a_function_has_no_reward_topic(tmp_path):
    data = cartpole_data()
    data["reward"] = {"function": "saturated_quadratic", "scales": {"pole_angle": 0.2}}
    data["publishers"].pop("reward")
    robot = load_interface(write(tmp_path, data))
    assert robot.reward.topic is None and robot.reward.scales == (0.0, 0.0, 0.2, 0.0) and robot.reward.cap == 1.0
