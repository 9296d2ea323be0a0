"""What keeps the robot safe when a node stops doing its part: a lockstep hold is not a stale stream, a dead
controller stops the robot in realtime, parameters read only at start-up refuse a change."""
import os
import signal
import subprocess
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus as Status
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from dpo_ros.nodes.ros_common import HISTORY_QOS
from dpo_ros.nodes.run_store import RunStore
from ros_harness import (ROOT, Diagnostics, call, new_domain, probe_node, ros_env, start, start_active_controller,
                         stop)
from test_ros_system import get_theta, set_theta

IDENTIFIED_READERS = 2  # the controller's hidden reader and its doorbell, per sensor topic


def values_of(status):
    return {v.key: v.value for v in status.values}


def kill(proc):
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def test_a_lockstep_hold_gives_no_safety_stop_and_a_dead_simulator_still_stops_the_robot(tmp_path):
    domain = new_domain()
    controller = start_active_controller({"stale_timeout": 0.3}, domain, tmp_path / "controller.log")
    sim = start("sim_bridge.node", {"mode": "lockstep", "episode_steps": 5,
                                    "wait_for_subscribers": IDENTIFIED_READERS}, domain, tmp_path / "sim.log")
    try:
        with probe_node(domain) as (node, spin_until):
            diagnostics = Diagnostics(node)
            held = diagnostics.first(spin_until, "controller", lambda s: values_of(s)["held by the simulator"] == "True")
            assert held.level == Status.OK, "no hold announced"
            # ten stale_timeouts into the hold (no learner releases it): held, never stopped
            spin_until(lambda: False, 3.0)
            later = diagnostics.statuses["controller"][-1]
            assert values_of(later)["safety stops"] == "0" and values_of(later)["held by the simulator"] == "True"
            kill(sim)  # a stream that is really stale: no more announcements either
            stopped = diagnostics.first(spin_until, "controller", lambda s: s.level == Status.ERROR)
            assert "safety stop" in stopped.message
            assert values_of(stopped)["safety stops"] == "1" and values_of(stopped)["held by the simulator"] == "False"
    finally:
        stop(controller, sim)
    assert "no sensor data for" in (tmp_path / "controller.log").read_text()


def test_a_dead_controller_stops_the_realtime_robot_until_commands_resume(tmp_path):
    domain = new_domain()
    params = {"stale_timeout": 0.5}
    controller = start_active_controller(params, domain, tmp_path / "controller.log")
    sim = start("sim_bridge.node", {"mode": "realtime", "command_timeout": 0.3,
                                    "wait_for_subscribers": IDENTIFIED_READERS}, domain, tmp_path / "sim.log")
    try:
        with probe_node(domain) as (node, spin_until):
            diagnostics, executed = Diagnostics(node), []
            node.create_subscription(TwistStamped, "sim_bridge/executed_cmd_vel", lambda m: executed.append(m),
                                     HISTORY_QOS)
            assert spin_until(lambda: len(executed) > 20), "the robot never ran"
            kill(controller)
            # Under load a live controller can miss the 0.3 s too (a starved process): the stop after the kill is
            # the first status to report one, whatever the count before it.
            stopped = diagnostics.first(spin_until, "sim_bridge", lambda s: "no command for" in s.message)
            assert stopped.level == Status.WARN
            assert "the robot is stopped (zero command)" in stopped.message
            timeouts = int(values_of(stopped)["command timeouts"])
            assert timeouts >= 1
            count = len(executed)
            controller = start_active_controller(params, domain, tmp_path / "controller2.log")
            assert spin_until(lambda: len(executed) > count + 20), "commands did not resume"
            later = diagnostics.statuses["sim_bridge"].index(stopped)
            assert spin_until(lambda: any(  # a status after the stop that no longer reports it
                "no command for" not in s.message and int(values_of(s)["command timeouts"]) >= timeouts
                for s in diagnostics.statuses["sim_bridge"][later + 1:])), diagnostics.statuses["sim_bridge"][-1]
    finally:
        stop(controller, sim)
    log = (tmp_path / "sim.log").read_text()
    assert "stopping the robot (zero command) until commands resume" in log and "commands again from" in log


def set_parameter(node, spin_until, target, name, value):
    client = node.create_client(SetParameters, f"/{target}/set_parameters")
    return call(node, spin_until, client, SetParameters.Request(parameters=[Parameter(name=name, value=value)]),
                timeout=60.0).results[0]


def test_start_up_parameters_refuse_a_change_with_a_reason_and_the_fault_takes_effect(tmp_path):
    domain = new_domain()
    run_dir = tmp_path / "run"
    sim = start("sim_bridge.node", {"mode": "lockstep"}, domain, tmp_path / "sim.log")
    learner = start("dpo_ros.nodes.learner", {"run_dir": str(run_dir)}, domain, tmp_path / "learner.log")
    integer = lambda v: ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)  # noqa: E731
    double = lambda v: ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)  # noqa: E731
    try:
        with probe_node(domain) as (node, spin_until):
            for target, name, value in (("sim_bridge", "seed", integer(7)), ("sim_bridge", "wait_timeout", double(5.0)),
                                        ("sim_bridge", "episode_steps", integer(3)),
                                        ("learner", "settle_seconds", double(0.0)),
                                        ("learner", "iterations", integer(2))):
                result = set_parameter(node, spin_until, target, name, value)
                assert not result.successful and "read-only" in result.reason, (target, name, result.reason)
            nan = set_parameter(node, spin_until, "sim_bridge", "compass_offset_deg", double(float("nan")))
            assert not nan.successful and "must be a finite number" in nan.reason
            assert set_parameter(node, spin_until, "sim_bridge", "compass_offset_deg", double(20.0)).successful
    finally:
        stop(sim, learner)
    assert "compass_offset_deg set to 20" in (tmp_path / "sim.log").read_text()


def test_a_simulator_with_a_negative_wait_timeout_does_not_start_and_says_why(tmp_path):
    done = subprocess.run([sys.executable, "-m", "sim_bridge.node", "--ros-args", "-p", "wait_timeout:=-1.0"],
                          env=ros_env(new_domain()), capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode != 0 and "wait_timeout must be >= 0 s (0: wait forever), got -1.0" in done.stderr


def test_a_restarted_controller_accepts_a_rollback_to_any_version_the_run_executed_and_nothing_else(tmp_path):
    """bringup restarts a whole graph with the run's policy_versions.json: a rollback past max_theta_step to a
    version executed before the restart passes; a θ as far away that the run never executed does not."""
    from dpo_ros.experiments.setups import load_factory_theta

    factory = load_factory_theta().ravel()
    earlier, never = factory + 3.0, factory - 3.0
    store = RunStore(tmp_path / "run")
    store.save_versions({0: earlier.tolist(), 1: factory.tolist()})
    domain = new_domain()
    proc = start_active_controller({"max_theta_step": 0.5, "first_version": 1,
                                    "executed_versions": str(store.versions_path)}, domain, tmp_path / "c.log")
    try:
        with probe_node(domain) as (node, spin_until):
            refused = set_theta(node, spin_until, never).results[0]
            assert not refused.successful and "exceeds max_theta_step 0.5" in refused.reason
            assert set_theta(node, spin_until, earlier).results[0].successful
            assert np.array_equal(get_theta(node, spin_until), earlier)
    finally:
        stop(proc)


def test_a_repeated_lifecycle_transition_is_refused_and_the_node_lives_on(tmp_path):
    from lifecycle_msgs.msg import Transition

    import pytest

    from dpo_ros.lifecycle_manager import TransitionFailed, change_state, get_state
    from dpo_ros.ros_client import session

    domain = new_domain()
    controller = start_active_controller({}, domain, tmp_path / "controller.log")
    try:
        with session(domain, "second_manager") as manager:
            with pytest.raises(TransitionFailed, match="it is active"):  # no configure from active: refused
                change_state(manager, "/controller", Transition.TRANSITION_CONFIGURE, 60.0)
            change_state(manager, "/controller", Transition.TRANSITION_ACTIVATE, 60.0)  # done already: counts
            assert get_state(manager, "/controller", 60.0) == "active" and controller.poll() is None
    finally:
        stop(controller)
    assert "Exception in 'services' callback" not in (tmp_path / "controller.log").read_text()
