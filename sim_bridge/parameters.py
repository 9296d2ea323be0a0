"""The simulator's ROS parameters: declared read-only when only start-up reads them, validated with a reason."""
from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from sim_bridge.cartpole_world import CARTPOLE_KEYS, CartPoleConfig
from sim_bridge.world import WORLD_KEYS, WorldConfig

MODES = ("lockstep", "realtime")
FAULT = "compass_offset_deg"  # the point robot's one parameter that may change at run time
CARTPOLE_FAULT = "motor_efficiency"  # the cart-pole's
# name: (default, description); every one is read once, when the node starts.
START_UP = {
    "seed": (0, "world seed (the sequence of starts)"),
    "mode": ("lockstep", "lockstep | realtime"),
    "realtime_factor": (1.0, "realtime: sim speed-up (> 0)"),
    "episode_steps": (0, "lockstep: hold after this many steps of an episode or segment until ~/reset or ~/proceed "
                         "(0: never hold)"),
    "wait_timeout": (60.0, "lockstep: wall seconds to wait for a command or a reset before giving up (0: forever)"),
    "command_timeout": (0.5, "realtime: wall seconds without a command after which the robot stops (> 0)"),
    "controller_node": ("controller", "the only node whose cmd_vel commands are executed"),
    "wait_for_subscribers": (0, "subscribers every sensor topic must have before the first observation"),
    "first_episode": (0, "index of the first episode, and its first step, for a run that goes on after a restart"),
    "first_step": (0, "first control step of a run that goes on after a restart"),
}


def _declare(node, defaults, keys: tuple, fault: str, fault_description: str, problem) -> dict:
    """Declare every parameter; the start-up values, checked (ValueError with the reason otherwise)."""
    for name, (default, description) in START_UP.items():
        node.declare_parameter(name, default, ParameterDescriptor(read_only=True, description=description))
    for name in keys:
        # Only the fault may change at run time; the other constants shape the world when it is built.
        node.declare_parameter(name, getattr(defaults, name), ParameterDescriptor(description=fault_description)
                               if name == fault else ParameterDescriptor(read_only=True))
    values = {name: node.get_parameter(name).value for name in (*START_UP, *keys)}
    problems = start_up_problems(values, fault, problem)
    if problems:
        raise ValueError("sim_bridge parameters: " + "; ".join(problems))
    return values


def declare_sim_parameters(node) -> dict:
    """The point robot's parameters."""
    return _declare(node, WorldConfig(), WORLD_KEYS, FAULT,
                    "goal-compass fault in degrees (counter-clockwise); may change at run time", fault_problem)


def declare_cartpole_parameters(node) -> dict:
    """The cart-pole's parameters: the same start-up ones, its constants, the motor efficiency as the fault."""
    return _declare(node, CartPoleConfig(), CARTPOLE_KEYS, CARTPOLE_FAULT,
                    "share of the commanded cart force the motor delivers; may change at run time", efficiency_problem)


def start_up_problems(p: dict, fault: str = FAULT, problem=None) -> list[str]:
    """Why the start-up values cannot run, one reason each (empty: they can)."""
    reason = (problem or fault_problem)(p[fault])
    checks = [
        (p["mode"] in MODES, f"mode must be one of {MODES}, got {p['mode']!r}"),
        (p["realtime_factor"] > 0, f"realtime_factor must be > 0, got {p['realtime_factor']}"),
        (p["command_timeout"] > 0, f"command_timeout must be > 0 s, got {p['command_timeout']}"),
        (p["wait_timeout"] >= 0, f"wait_timeout must be >= 0 s (0: wait forever), got {p['wait_timeout']}"),
        (p["episode_steps"] >= 0, f"episode_steps must be >= 0 (0: never hold), got {p['episode_steps']}"),
        (p["wait_for_subscribers"] >= 0, f"wait_for_subscribers must be >= 0, got {p['wait_for_subscribers']}"),
        (p["first_episode"] >= 0 and p["first_step"] >= 0, "first_episode and first_step must be >= 0"),
        (reason == "", reason),
    ]
    return [reason for ok, reason in checks if not ok]


def fault_problem(value) -> str:
    """Why ``value`` cannot be the compass fault ("" if it can)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"{FAULT} must be a finite number, got {value!r}"
    return ""


def efficiency_problem(value) -> str:
    """Why ``value`` cannot be the cart motor's efficiency ("" if it can)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not 0.0 <= value <= 1.0:
        return f"{CARTPOLE_FAULT} must be a number in [0, 1], got {value!r}"
    return ""


def watch_fault(node, fault: str, problem, apply) -> None:
    """Validate a set of ``fault`` with ``problem`` (ROS applies none of a request this rejects) and hand the new
    value to ``apply`` after the set (between steps: the node's callbacks are serialised)."""
    def validate(params) -> SetParametersResult:
        for param in params:
            reason = problem(param.value) if param.name == fault else ""
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def applied(params) -> None:
        for param in params:
            if param.name == fault:
                apply(float(param.value))

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(applied)
