"""``python -m dpo_ros.ctl`` against running nodes on a private domain."""
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from unittest import mock

from geometry_msgs.msg import Vector3Stamped

from dpo_ros import ctl
from dpo_ros.nodes.ros_common import HISTORY_QOS
from dpo_ros.nodes.run_store import RunStore
from ros_harness import (PATIENCE_S, ROOT, child, new_domain, probe_node, read_to_first_iteration, start,
                         start_active_controller, stop)


def run(capsys, domain, *args, timeout=PATIENCE_S):
    """ctl's exit code, stdout and stderr. Each call is a new participant, discovering the graph afresh: it
    waits up to ``timeout`` for a node (ctl's own CALL_TIMEOUT_S where the node must be missing)."""
    with mock.patch.object(ctl, "CALL_TIMEOUT_S", timeout):
        code = ctl.main(["--domain-id", str(domain), *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def status_naming(capsys, domain, *names) -> str:
    """ctl status once it lists every node of ``names``: one call hears /diagnostics for a few seconds only."""
    deadline = time.monotonic() + PATIENCE_S
    while True:
        code, out, _ = run(capsys, domain, "status")
        if code == 0 and all(name in out for name in names):
            return out
        assert time.monotonic() < deadline, f"status lacks one of {names}: {out}"


@contextlib.contextmanager
def world_held(sim):
    """The simulator stopped while ctl talks to the nodes: the learner, paused, releases a lockstep world at
    once, so the run goes on at full speed, and on a loaded machine (load average 12-20) ctl's new participant
    then heard no /diagnostics for 120 s (390 k messages in the bag), or its resume went unanswered."""
    os.kill(sim, signal.SIGSTOP)
    try:
        yield
    finally:
        os.kill(sim, signal.SIGCONT)


def test_ctl_status_fault_hold_release_and_params(tmp_path, capsys):
    domain = new_domain()
    sim = start("sim_bridge.node", {"mode": "lockstep"}, domain, tmp_path / "sim.log")
    controller = start_active_controller({}, domain, tmp_path / "controller.log")
    try:
        assert "policy version: 0" in status_naming(capsys, domain, "controller", "sim_bridge")
        assert run(capsys, domain, "fault", "35")[:2] == (0, "/sim_bridge compass_offset_deg = 35.0\n")
        assert run(capsys, domain, "param", "get", "sim_bridge", "compass_offset_deg")[:2] == (0, "35.0\n")
        assert run(capsys, domain, "hold")[:2] == (0, "/controller: inactive\n")
        assert run(capsys, domain, "release")[:2] == (0, "/controller: active\n")
        code, out, _ = run(capsys, domain, "param", "set", "/controller", "max_theta_step", "2")  # int → double
        assert code == 0 and "max_theta_step = 2.0" in out
        code, _, err = run(capsys, domain, "param", "set", "/controller", "max_theta_step", "-1.0")
        assert code == 1 and "must be a float > 0" in err
        code, _, err = run(capsys, domain, "param", "get", "/controller", "no_such")
        assert code == 2 and "has no parameter 'no_such'" in err
        code, _, err = run(capsys, domain, "param", "get", "/learner", "iterations", timeout=ctl.CALL_TIMEOUT_S)
        assert code == 2 and "/learner/get_parameters is not offered on ROS domain" in err
    finally:
        stop(sim, controller)


def test_ctl_says_when_nothing_runs(capsys):
    code, _, err = run(capsys, new_domain(), "status", timeout=ctl.CALL_TIMEOUT_S)
    assert code == 2 and "no /diagnostics on ROS domain" in err
    code, _, err = run(capsys, new_domain(), "hold", timeout=ctl.CALL_TIMEOUT_S)
    assert code == 2 and "/controller/change_state is not offered" in err


ITERATIONS = 12


def test_ctl_pause_stops_learning_and_resume_continues_the_same_run(tmp_path, capsys):
    """A paused learner counts no batch and pushes no θ while the robot runs on; resumed, the run completes."""
    domain, out = new_domain(), tmp_path / "run"
    bringup = subprocess.Popen(
        [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", str(ITERATIONS),
         "--out", str(out), "--domain-id", str(domain), "--set", "batch.episodes=2", "--set", "batch.steps=40",
         "--set", "reference.episodes=1", "--wait-timeout", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    sim = None
    try:
        lines = read_to_first_iteration(bringup)
        sim = child(bringup.pid, "sim_bridge.node")
        # The world stands still until the pause has landed, however long ctl takes to find the learner, so the
        # run cannot end first (--wait-timeout 0: the simulator does not count the stop as a stall).
        os.kill(sim, signal.SIGSTOP)
        paused = run(capsys, domain, "pause")
        assert paused[:2] == (0, "/learner: inactive\n"), "".join(lines) + paused[2]
        last_stored = max(episode for _, episode, _ in RunStore(out).all_episodes())
        os.kill(sim, signal.SIGCONT)
        with probe_node(domain) as (node, spin_until):
            episodes = [last_stored]
            node.create_subscription(Vector3Stamped, "reward", lambda m: episodes.append(int(m.vector.y)),
                                     HISTORY_QOS)
            # the world runs again: a θ pushed before the pause has taken effect at a step since
            assert spin_until(lambda: max(episodes) > last_stored + 1)
            with world_held(sim):
                paused = status_naming(capsys, domain, "learner", "controller")
            assert "learner      WARN  inactive: learning paused" in paused
            mark = max(episodes)
            assert spin_until(lambda: max(episodes) > mark + 4)  # episodes go by, none of them counted
        with world_held(sim):
            still = status_naming(capsys, domain, "learner", "controller")
            assert policy_version(still) == policy_version(paused)  # nothing pushed
            assert learner_iteration(still) == learner_iteration(paused) < ITERATIONS  # no batch counted
            assert run(capsys, domain, "resume")[:2] == (0, "/learner: active\n")
        rest, err = bringup.communicate(timeout=240)
    finally:
        if sim is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(sim, signal.SIGCONT)  # a stopped process would outlive bringup's SIGTERM
        bringup.kill()
    assert bringup.returncode == 0, "".join(lines) + rest + err
    assert [line[:10] for line in (lines + rest.splitlines(keepends=True)) if line.startswith("iter ")] == [
        f"iter {i:>4}/" for i in range(1, ITERATIONS + 1)]
    stored = [(it, ep) for it, ep, _ in RunStore(out).all_episodes()]
    assert [it for it, _ in stored] == [it for it in range(ITERATIONS) for _ in range(2)]
    assert max(b - a for (_, a), (_, b) in zip(stored, stored[1:])) > 3  # episodes run while paused: not counted
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"]["mismatches"] == 0 and summary["summary"]["random_actions"] == 0
    assert len(json.loads((out / "thetas_seed0.json").read_text())) == ITERATIONS + 1  # θ0 and one θ per iteration


def learner_iteration(status: str) -> int:
    return int(re.search(r"iteration: (\d+)/", status).group(1))


def policy_version(status: str) -> int:
    return int(re.search(r"policy version: (\d+)", status).group(1))
