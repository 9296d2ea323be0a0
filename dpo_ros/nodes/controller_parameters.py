"""The controller's ROS parameters, declared from its robot interface file (θ's shape, the factory θ, dt)."""
from __future__ import annotations

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType

from ..config_files import task_interface_path
from ..interface import RobotInterface, load_interface


def declare_controller_parameters(node) -> RobotInterface:
    """Declare every parameter; the robot interface they were declared from."""
    node.declare_parameter("interface", str(task_interface_path()), ParameterDescriptor(
        read_only=True, description="the robot interface file (docs/robots.md)"))
    robot = load_interface(node.get_parameter("interface").value)
    rows, cols = robot.theta_shape
    node.declare_parameter("theta_rows", rows, ParameterDescriptor(read_only=True, description="actions"))
    node.declare_parameter("theta_cols", cols, ParameterDescriptor(read_only=True, description="observations"))
    if (node.get_parameter("theta_rows").value, node.get_parameter("theta_cols").value) != (rows, cols):
        raise ValueError(f"theta_rows × theta_cols must be the interface's {rows} × {cols} ({robot.path})")
    factory = robot.factory_theta if robot.factory_theta is not None else np.zeros((rows, cols))
    node.declare_parameter("theta", factory.ravel().tolist(), ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY,
        description="policy gains, row-major theta_rows × theta_cols: a = clip(θ s) to the action bounds "
                    "(default: the interface's factory policy)"))
    node.declare_parameter("max_theta_step", 1.0, ParameterDescriptor(
        description="largest allowed |θ'_ij − θ_ij| of one update"))
    node.declare_parameter("stale_timeout", 0.5, ParameterDescriptor(
        description="wall seconds without a complete observation before commanding zero"))
    node.declare_parameter("dt", robot.timing.control_period_ns / 1e9, ParameterDescriptor(
        read_only=True, description="control step (s); default: the interface's control_period"))
    node.declare_parameter("sim_node", "", ParameterDescriptor(read_only=True, description=(
        "the only node whose sensor data the controller acts on, for every topic (default: the interface's "
        "publishers)")))
    node.declare_parameter("first_version", 0, ParameterDescriptor(
        read_only=True, description="policy version of the initial θ (a run that goes on after a restart)"))
    node.declare_parameter("wait_for_command_readers", 0, ParameterDescriptor(read_only=True, description=(
        "matched cmd_vel readers before the first answer: none of them (simulator, recorder) misses one")))
    node.declare_parameter("executed_versions", "", ParameterDescriptor(read_only=True, description=(
        "a run's policy_versions.json: the versions it executed before a restart, so rollbacks to them pass")))
    return robot
