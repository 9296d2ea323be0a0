"""``python -m dpo_ros.ctl`` against running nodes on a private domain."""
import json
import re
import subprocess
import sys
import time

from dpo_ros import ctl
from dpo_ros.nodes.run_store import RunStore
from ros_harness import ROOT, new_domain, read_to_first_iteration, start, start_active_controller, stop


def run(capsys, domain, *args):
    code = ctl.main(["--domain-id", str(domain), *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_ctl_status_fault_hold_release_and_params(tmp_path, capsys):
    domain = new_domain()
    sim = start("sim_bridge.node", {"mode": "lockstep"}, domain, tmp_path / "sim.log")
    controller = start_active_controller({}, domain, tmp_path / "controller.log")
    try:
        for _ in range(3):  # a loaded machine can take seconds to discover both nodes
            code, out, _ = run(capsys, domain, "status")
            if "sim_bridge" in out and "controller" in out:
                break
        assert code == 0 and "controller" in out and "sim_bridge" in out and "policy version: 0" in out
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
        code, _, err = run(capsys, domain, "param", "get", "/learner", "iterations")
        assert code == 2 and "/learner/get_parameters is not offered on ROS domain" in err
    finally:
        stop(sim, controller)


def test_ctl_says_when_nothing_runs(capsys):
    code, _, err = run(capsys, new_domain(), "status")
    assert code == 2 and "no /diagnostics on ROS domain" in err
    code, _, err = run(capsys, new_domain(), "hold")
    assert code == 2 and "/controller/change_state is not offered" in err


ITERATIONS = 40  # long enough (about 0.3 s each) for ctl to find the learner before the run ends


def test_ctl_pause_stops_learning_and_resume_continues_the_same_run(tmp_path, capsys):
    """A paused learner counts no batch and pushes no θ while the robot runs on; resumed, the run completes."""
    domain, out = new_domain(), tmp_path / "run"
    bringup = subprocess.Popen(
        [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", str(ITERATIONS),
         "--out", str(out), "--domain-id", str(domain), "--set", "batch.episodes=2", "--set", "batch.steps=40",
         "--set", "reference.episodes=1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        lines = read_to_first_iteration(bringup)
        paused = run(capsys, domain, "pause")
        assert paused[:2] == (0, "/learner: inactive\n"), "".join(lines) + paused[2]
        paused = learner_and_controller_status(capsys, domain)
        assert "learner      WARN  inactive: learning paused" in paused
        time.sleep(3.0)  # lockstep runs a 40-step episode in well under a second: many episodes go by
        still = learner_and_controller_status(capsys, domain)
        assert policy_version(still) == policy_version(paused)  # nothing pushed
        assert learner_iteration(still) == learner_iteration(paused) < ITERATIONS  # no batch counted
        assert run(capsys, domain, "resume")[:2] == (0, "/learner: active\n")
        rest, err = bringup.communicate(timeout=240)
    finally:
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


def learner_and_controller_status(capsys, domain) -> str:
    for _ in range(3):  # a loaded machine can take seconds to discover every node
        code, out, _ = run(capsys, domain, "status")
        if "learner" in out and "controller" in out:
            return out
    raise AssertionError(f"status lacks the learner or the controller: {out}")


def learner_iteration(status: str) -> int:
    return int(re.search(r"iteration: (\d+)/", status).group(1))


def policy_version(status: str) -> int:
    return int(re.search(r"policy version: (\d+)", status).group(1))
