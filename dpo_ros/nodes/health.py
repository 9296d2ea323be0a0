"""What each node reports on ``/diagnostics``: levels and messages as an operator reads them, as pure functions.

ERROR: the node is not doing its job (the controller commands zero because its
data is stale or invalid; the simulator has waited longer than allowed).
WARN: it works, but someone should look (the robot is held on purpose, a θ
update or a command was refused). OK: running as configured. The ROS message
is built from a ``Health`` by ``ros_common.diagnostic_array``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class Health:
    name: str
    level: int
    message: str
    values: dict = field(default_factory=dict)


def controller_health(*, state: str, version: int, safety_stops: int, stopped: bool, rejected_updates: int,
                      last_rejection: Optional[str], data_age: Optional[float], foreign_messages: int = 0,
                      held: bool = False, refused: Optional[dict] = None) -> Health:
    values = {"lifecycle state": state, "policy version": version, "safety stops": safety_stops,
              "rejected updates": rejected_updates, "foreign sensor messages refused": foreign_messages,
              "data age (s)": "no data yet" if data_age is None else f"{data_age:.3f}",
              "held by the simulator": held, **(refused or {})}
    if stopped:
        level, message = ERROR, f"safety stop: commanding zero, no valid sensor data for {data_age:.2f} s"
    elif state != "active":
        level, message = WARN, f"{state}: holding (commanding zero)"
    elif last_rejection:
        level, message = WARN, f"last θ update rejected: {last_rejection}"
    elif foreign_messages:
        level, message = WARN, f"refused {foreign_messages} sensor message(s) from nodes other than the simulator"
    elif refused:
        level, message = WARN, _refused_message(refused)
    elif data_age is None:
        level, message = OK, f"policy version {version} in force, waiting for the first observation"
    elif held:
        level, message = OK, f"policy version {version} in force; the simulator holds (lockstep)"
    else:
        level, message = OK, f"policy version {version} in force"
    return Health("controller", level, message, values)


def learner_health(*, state: str, phase: str, iteration: int, iterations: int, last_return: Optional[float],
                   recovery: str, guard: str, update_seconds: Optional[float], rejected: Optional[str],
                   stale_segments: int, refused: Optional[dict] = None) -> Health:
    values = {"lifecycle state": state, "phase": phase, "iteration": f"{iteration}/{iterations}",
              "last batch return": "none yet" if last_return is None else f"{last_return:.3f}",
              "recovery estimate": recovery.strip(), "guard": guard,
              "last update (s)": "none yet" if update_seconds is None else f"{update_seconds:.3f}", **(refused or {})}
    if stale_segments:
        level, message = ERROR, f"{stale_segments} batch segment(s) in a row ran another policy version than pushed"
    elif state != "active":
        level, message = WARN, f"{state}: learning paused (no batch counted, no update pushed)"
    elif rejected:
        level, message = WARN, f"the controller rejected the last θ: {rejected}"
    elif guard.startswith("holding"):  # Guard.status: the incumbent held after a failed trial
        level, message = WARN, f"guard: {guard}"
    elif refused:
        level, message = WARN, _refused_message(refused)
    else:
        level, message = OK, f"{phase}, iteration {iteration}/{iterations}"
    return Health("learner", level, message, values)


def sim_health(*, mode: str, step: int, steps_per_s: float, realtime_factor: float, target_factor: float,
               rejected_commands: int, foreign_commands: int, waiting_for: Optional[str],
               latency_s=(), latency_summary: str = "", dt_s: float = 0.02, command_timeouts: int = 0,
               timed_out: Optional[float] = None, refused: Optional[dict] = None) -> Health:
    values = {"mode": mode, "step": step, "steps/s": f"{steps_per_s:.1f}", "real-time factor": f"{realtime_factor:.3f}",
              "malformed commands refused": rejected_commands, "foreign commands refused": foreign_commands,
              **(refused or {})}
    late = int(np.sum(np.asarray(latency_s) > dt_s))
    if mode == "realtime":
        values["command latency over the run"] = latency_summary
        values["commands later than a control step (last period)"] = late
        values["command timeouts"] = command_timeouts
    if waiting_for:
        level, message = ERROR, f"stalled: {waiting_for}"
    elif timed_out is not None:
        level, message = WARN, f"no command for {timed_out:.2f} s: the robot is stopped (zero command)"
    elif foreign_commands:
        level, message = WARN, f"refused {foreign_commands} command(s) from publishers other than the controller"
    elif rejected_commands:
        level, message = WARN, f"refused {rejected_commands} malformed command(s)"
    elif mode == "realtime" and step and realtime_factor < 0.9 * target_factor:
        level, message = WARN, f"running at {realtime_factor:.2f}× real time, below the target {target_factor:g}×"
    elif late:
        level, message = WARN, f"{late} command(s) arrived later than one control step ({dt_s * 1000:g} ms)"
    else:
        level, message = OK, f"{mode}, step {step}"
    return Health("sim_bridge", level, message, values)


def _refused_message(refused: dict) -> str:
    return f"refused {sum(refused.values())} message(s) on the wire: " + "; ".join(
        f"{key.removeprefix('refused on ')}: {n}" for key, n in refused.items())
