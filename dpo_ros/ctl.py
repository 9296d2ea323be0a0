"""``python -m dpo_ros.ctl``: operate a running dpo_ros graph without the ros2 CLI (not on PyPI).

    status                  the latest /diagnostics of every node (level, message, values)
    fault VALUE             the simulator's fault parameter, as the robot interface declares it (``--interface``,
                            default the robot-adaptation task's: the point robot's compass_offset_deg, degrees)
    hold | release          the controller's lifecycle: inactive (commands zero) | active (the policy)
    pause | resume          the learner's lifecycle: inactive (no batch counted, nothing pushed) | active
    param get NODE NAME     a parameter of any node
    param set NODE NAME V   V is YAML (1.5, [1, 2], true, text); an int is sent as a float to a double parameter

``--domain-id`` is the one bringup printed (default: $ROS_DOMAIN_ID). A node
that is not there is an error that names it (exit 2).
"""
from __future__ import annotations

import argparse
import os
import sys

import yaml
from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python

from .config_files import task_interface_path
from .interface import load_interface
from .lifecycle_manager import TransitionFailed, change_state, get_state
from .nodes.ros_common import DIAGNOSTICS_QOS
from .ros_client import NodeMissing, session

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
# lifecycle commands: name -> (node, transition)
LIFECYCLE = {"hold": ("/controller", Transition.TRANSITION_DEACTIVATE),
             "release": ("/controller", Transition.TRANSITION_ACTIVATE),
             "pause": ("/learner", Transition.TRANSITION_DEACTIVATE),
             "resume": ("/learner", Transition.TRANSITION_ACTIVATE)}
STATUS_LISTEN_S = 2.5  # after the first status: /diagnostics comes at 1 Hz from every node
CALL_TIMEOUT_S = 10.0  # discovery takes under a second on loopback, seconds on a loaded machine


def status(probe, args) -> int:
    from diagnostic_msgs.msg import DiagnosticArray

    latest = {}
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: latest.update({s.name: s for s in m.status}), DIAGNOSTICS_QOS)
    if not probe.spin_until(lambda: latest, CALL_TIMEOUT_S):
        raise NodeMissing(f"no /diagnostics on ROS domain {probe.domain_id} within {CALL_TIMEOUT_S:g} s "
                          "(is bringup running there?)")
    probe.spin_until(lambda: False, STATUS_LISTEN_S)
    for name in sorted(latest):
        s = latest[name]
        print(f"{name:<12} {LEVELS.get(s.level[0], s.level[0]):<5} {s.message}")
        for kv in s.values:
            print(f"{'':<12}   {kv.key}: {kv.value}")
    return 0


def get_param(probe, node: str, name: str):
    answer = probe.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=[name]))
    if not answer.values or answer.values[0].type == ParameterType.PARAMETER_NOT_SET:
        raise KeyError(f"{node} has no parameter {name!r}")
    return answer.values[0]


def set_param(probe, node: str, name: str, value) -> int:
    if isinstance(value, int) and not isinstance(value, bool) and \
            get_param(probe, node, name).type == ParameterType.PARAMETER_DOUBLE:
        value = float(value)
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    result = probe.call(SetParameters, f"{node}/set_parameters", request).results[0]
    if not result.successful:
        print(f"error: {node} refused {name} = {value!r}: {result.reason}", file=sys.stderr)
        return 1
    print(f"{node} {name} = {value!r}")
    return 0


def param(probe, args) -> int:
    node = "/" + args.node.lstrip("/")
    if args.action == "get":
        print(parameter_value_to_python(get_param(probe, node, args.name)))
        return 0
    if args.value is None:
        raise SystemExit("param set needs a VALUE")
    return set_param(probe, node, args.name, yaml.safe_load(args.value))


def lifecycle(probe, args) -> int:
    node, transition = LIFECYCLE[args.command]
    change_state(probe, node, transition, CALL_TIMEOUT_S)
    print(f"{node}: {get_state(probe, node, CALL_TIMEOUT_S)}")
    return 0


def set_fault(probe, args) -> int:
    robot = load_interface(args.interface or task_interface_path())
    if robot.fault is None:
        print(f"error: {robot.path} declares no fault parameter (key fault:)", file=sys.stderr)
        return 2
    return set_param(probe, f"/{robot.fault.node}", robot.fault.parameter, args.value)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.ctl", description=__doc__.split("\n\n")[0])
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("status").set_defaults(run=status)
    parser.add_argument("--interface", help="the robot interface file (default: the robot-adaptation task's)")
    fault = commands.add_parser("fault")
    fault.add_argument("value", type=float)
    fault.set_defaults(run=set_fault)
    for name in LIFECYCLE:
        commands.add_parser(name).set_defaults(run=lifecycle)
    p = commands.add_parser("param")
    p.add_argument("action", choices=["get", "set"])
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value", nargs="?")
    p.set_defaults(run=param)
    args = parser.parse_args(argv)
    try:
        with session(args.domain_id, "dpo_ros_ctl", call_timeout=CALL_TIMEOUT_S) as probe:
            return args.run(probe, args)
    except (NodeMissing, KeyError, TransitionFailed) as err:
        print(f"error: {err.args[0]}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
