"""The cart-pole behind the sim_bridge node, alone: JointState out, Float64MultiArray effort commands in, paired with
the step they follow; the same reward, hold and reset protocol as the point robot; the fault at run time.

Run inside ``unshare -n`` like every ROS test."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from dpo_ros.nodes.ros_common import HISTORY_QOS, STREAM_QOS
from ros_harness import call, new_domain, probe_node, start, stop
from sim_bridge.cartpole_world import NEWTONS_PER_COMMAND, CartPoleWorld
from sim_bridge.robot_io import decode_effort_command, effort_command

DT_NS = 20_000_000
COMMANDS = "/cart_effort_controller/commands"


def step_of(msg) -> int:
    total = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    assert total % DT_NS == 0  # on the step grid
    return total // DT_NS


def observation(msg) -> np.ndarray:
    assert list(msg.name) == ["cart", "pole"]
    return np.array([msg.position[0], msg.velocity[0], msg.position[1], msg.velocity[1]])


@pytest.fixture
def cartpole(tmp_path):
    domain, log = new_domain(), tmp_path / "sim.log"
    proc = start("sim_bridge.cartpole_node", {"seed": 5, "mode": "lockstep", "controller_node": "test_probe",
                                               "episode_steps": 3}, domain, log)
    try:
        with probe_node(domain) as (node, spin_until):
            seen = {"joints": {}, "rewards": {}, "executed": {}}
            node.create_subscription(JointState, "joint_states",
                                     lambda m: seen["joints"].setdefault(step_of(m), observation(m)), STREAM_QOS)
            node.create_subscription(Vector3Stamped, "reward", lambda m: seen["rewards"].setdefault(
                step_of(m), (m.vector.x, m.vector.y, m.vector.z)), HISTORY_QOS)
            node.create_subscription(JointState, "/sim_bridge/executed_effort", lambda m: seen["executed"].setdefault(
                step_of(m), (list(m.name), list(m.effort))), HISTORY_QOS)
            command = node.create_publisher(Float64MultiArray, COMMANDS, STREAM_QOS)
            assert spin_until(lambda: 0 in seen["joints"] and 0 in seen["rewards"]
                              and command.get_subscription_count() > 0)
            yield node, spin_until, command, seen
    finally:
        stop(proc)
    assert "Traceback" not in log.read_text()


def test_an_effort_command_steps_the_cartpole_as_the_offline_world_does(cartpole):
    node, spin_until, command, seen = cartpole
    world = CartPoleWorld(seed=5)
    np.testing.assert_array_equal(seen["joints"][0], world.reset())
    forces = [4.0, -25.0, 1.5]  # N; −25 N is beyond the motor's ±10 N: clipped to −1
    for step, force in enumerate(forces):
        command.publish(effort_command(force))
        assert spin_until(lambda: step + 1 in seen["joints"] and step + 1 in seen["rewards"])
        obs, reward, _ = world.step([force / 10.0])
        np.testing.assert_array_equal(seen["joints"][step + 1], obs)  # bit for bit
        assert seen["rewards"][step + 1] == (reward, 0.0, float(step + 1))  # reward, episode, step in episode
    assert spin_until(lambda: len(seen["executed"]) == 3)
    assert seen["executed"] == {0: (["cart"], [4.0]), 1: (["cart"], [-10.0]), 2: (["cart"], [1.5])}


def test_the_sim_holds_after_the_episode_and_reset_starts_the_next_from_the_worlds_sequence(cartpole):
    node, spin_until, command, seen = cartpole
    world = CartPoleWorld(seed=5)
    world.reset()
    for step in range(3):
        command.publish(effort_command(0.0))
        assert spin_until(lambda: step + 1 in seen["joints"])
        world.step([0.0])
    command.publish(effort_command(3.0))  # holding: no step awaits a command, nothing happens
    assert not spin_until(lambda: 4 in seen["joints"], timeout=1.0)
    client = node.create_client(Trigger, "/sim_bridge/reset")
    assert spin_until(client.service_is_ready)
    future = client.call_async(Trigger.Request())  # once: a second reset would start a second episode
    assert spin_until(future.done) and future.result().success
    assert spin_until(lambda: 4 in seen["joints"] and 4 in seen["rewards"])
    np.testing.assert_array_equal(seen["joints"][4], world.reset())  # the next start of the same generator
    assert seen["rewards"][4] == (0.0, 1.0, 0.0)
    assert 3 not in seen["executed"]


def test_the_motor_fault_is_set_at_run_time_and_a_bad_value_is_refused(cartpole):
    node, spin_until, command, seen = cartpole
    client = node.create_client(SetParameters, "/sim_bridge/set_parameters")

    def set_efficiency(value):
        parameter = Parameter(name="motor_efficiency",
                              value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
        return call(node, spin_until, client, SetParameters.Request(parameters=[parameter])).results[0]

    refused = set_efficiency(1.5)
    assert not refused.successful and "[0, 1]" in refused.reason
    assert set_efficiency(0.6).successful
    command.publish(effort_command(5.0))
    assert spin_until(lambda: 1 in seen["joints"])
    world = CartPoleWorld({"motor_efficiency": 0.6}, seed=5)
    world.reset()
    np.testing.assert_array_equal(seen["joints"][1], world.step([0.5])[0])
    assert seen["executed"].get(0, (["cart"], [5.0]))[1] == [5.0]  # the record is the command, not the force


@pytest.mark.parametrize("data, message", [([], "one value"), ([1.0, 2.0], "one value"),
                                            ([float("nan")], "NaN")])
def test_malformed_effort_commands_are_refused(data, message):
    with pytest.raises(ValueError, match=message):
        decode_effort_command(Float64MultiArray(data=data), DT_NS)


def test_an_effort_command_is_force_over_ten_newtons():
    step, action = decode_effort_command(effort_command(-3.0), DT_NS)
    assert step is None and action.tolist() == [-0.3]


@settings(max_examples=2000, deadline=None)
@given(st.floats(-1.0, 1.0))
def test_a_command_sent_in_newtons_drives_the_world_with_the_force_the_offline_world_computes(action):
    # The controller sends action × 10 N; the node hands the world that force / 10 N, which the world multiplies by
    # 10 N again: the force must be the one the offline world computes from the action itself, bit for bit (the
    # action itself may differ in its last bit: lockstep equals offline because the world's control is the force).
    sent = float(np.float64(action) * NEWTONS_PER_COMMAND)
    _, received = decode_effort_command(effort_command(sent), DT_NS)
    assert float(received[0] * NEWTONS_PER_COMMAND) == sent
