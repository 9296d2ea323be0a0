"""``python -m dpo_ros.ctl`` against a running sim_bridge and controller on a private domain."""
from dpo_ros import ctl
from ros_harness import new_domain, start, start_active_controller, stop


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
