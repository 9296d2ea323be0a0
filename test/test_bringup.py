"""bringup's and the learner's command line: one source of truth for every config value."""
import json
import time

import pytest

import sim_bridge.world_checks
from dpo_ros.bringup import build_config, main, node_commands, parse_args
from dpo_ros.experiments.config import ConfigError, resolve_config, resolve_with_options
from ros_harness import PATIENCE_S, new_domain, start, stop
from sim_bridge.cartpole_world import CARTPOLE_KEYS
from sim_bridge.world import WORLD_KEYS, WorldConfig


def bringup_config(*argv):
    """The config bringup would run with this command line (nothing started, nothing written)."""
    return build_config(parse_args(["robot-adaptation", "--out", "unused", *argv]))


def test_set_values_stand_when_no_flag_is_given():
    config = bringup_config("--set", "iterations=7", "--set", "batch.mode=continuous")
    assert config["iterations"] == 7 and config["batch"]["mode"] == "continuous"


def test_flags_apply_when_given_and_the_task_config_decides_otherwise():
    flagged = bringup_config("--iterations", "4", "--batch-mode", "continuous")
    assert flagged["iterations"] == 4 and flagged["batch"]["mode"] == "continuous"
    plain, task = bringup_config(), resolve_config("robot-adaptation", "dpo")
    assert plain == {**task, "seed": 0}  # without flags, config/tasks/robot_adaptation.yaml as it stands
    agreeing = bringup_config("--iterations", "4", "--set", "iterations=4")
    assert agreeing["iterations"] == 4


@pytest.mark.parametrize("flag, value, assignment", [
    ("--iterations", "5", "iterations=7"),
    ("--batch-mode", "episodic", "batch.mode=continuous"),
])
def test_a_flag_that_contradicts_a_set_is_an_error_naming_both(tmp_path, capsys, flag, value, assignment):
    out = tmp_path / "run"
    assert main(["robot-adaptation", "--out", str(out), flag, value, "--set", assignment]) == 2
    err = capsys.readouterr().err
    assert f"{flag} {value}" in err and f"--set {assignment}" in err
    assert not out.exists()  # refused before anything was written


def test_options_error_names_the_callers_words():
    with pytest.raises(ConfigError, match="parameter iterations 3 conflicts with parameter set iterations=2"):
        resolve_with_options("robot-adaptation", "dpo", ["iterations=2"], {"iterations": ("parameter iterations", 3)},
                             set_name="parameter set")


def test_node_commands_take_the_control_step_and_world_keys_from_the_world(monkeypatch, tmp_path):
    config = bringup_config("--set", "env.frame_skip=5")
    monkeypatch.setattr(sim_bridge.world_checks, "model_timestep", lambda path: 0.001)
    commands = node_commands(config, tmp_path, "lockstep", 1.0)
    assert "dt:=0.005" in commands["controller"]  # 5 physics steps of the model's (here 1 ms) timestep
    sim = commands["sim_bridge"]
    passed = {sim[i + 1].split(":=")[0] for i, arg in enumerate(sim) if arg == "-p"}
    assert passed >= set(WORLD_KEYS) and "frame_skip:=5" in sim


def test_the_cartpole_task_starts_its_own_simulator_with_its_world_keys(tmp_path):
    config = build_config(parse_args(["cartpole-adaptation", "--out", "unused"]))
    commands = node_commands(config, tmp_path, "lockstep", 1.0)
    sim = commands["sim_bridge"]
    assert sim[2] == "sim_bridge.cartpole_node" and "motor_efficiency:=0.6" in sim and "position_scale:=3.0" in sim
    assert {sim[i + 1].split(":=")[0] for i, arg in enumerate(sim) if arg == "-p"} >= set(CARTPOLE_KEYS)
    assert "dt:=0.02" in commands["controller"] and any(a.endswith("cartpole.yaml") for a in commands["learner"])


def test_world_keys_and_control_period_are_the_world_configs():
    assert WORLD_KEYS == ("frame_skip", "goal_radius", "goal_bonus", "placement_extent", "goal_min_distance",
                          "compass_offset_deg", "fault_from_step")
    assert WorldConfig(frame_skip=10).control_period_ns == 20_000_000  # the model's 2 ms step, 50 Hz
    assert WorldConfig(frame_skip=3).control_period_ns == 6_000_000


def learner_config(tmp_path, params):
    """Start the learner alone with ``params`` and return the config it resolves (or its log on failure)."""
    run_dir, log = tmp_path / "run", tmp_path / "learner.log"
    proc = start("dpo_ros.nodes.learner", {"run_dir": str(run_dir), "settle_seconds": 60.0, **params},
                 new_domain(), log)
    try:
        deadline = time.monotonic() + PATIENCE_S
        while not (run_dir / "config.json").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop(proc)
    if (run_dir / "config.json").exists():
        return json.loads((run_dir / "config.json").read_text()), log.read_text()
    return None, log.read_text()


def test_learner_parameters_not_given_leave_the_set_values_alone(tmp_path):
    config, log = learner_config(tmp_path, {"set": "['iterations=2', 'batch.mode=continuous']"})
    assert config is not None, log[-3000:]
    assert config["iterations"] == 2 and config["batch"]["mode"] == "continuous"


def test_learner_parameter_contradicting_set_is_refused(tmp_path):
    config, log = learner_config(tmp_path, {"iterations": 3, "set": "['iterations=2']"})
    assert config is None
    assert "parameter iterations 3 conflicts with parameter set iterations=2" in log


def test_learner_parameters_apply_when_given(tmp_path):
    config, log = learner_config(tmp_path, {"iterations": 3, "batch_mode": "continuous"})
    assert config is not None, log[-3000:]
    assert config["iterations"] == 3 and config["batch"]["mode"] == "continuous"


def test_the_fault_schedule_reaches_the_sim_as_a_control_step():
    from pathlib import Path

    config = resolve_config("robot-adaptation", "dpo", ["env.fault_at_iteration=3", "batch.episodes=4",
                                                        "batch.steps=50"])
    config["seed"] = 0
    sim = node_commands(config, Path("/tmp/run"), "lockstep", 1.0)["sim_bridge"]
    assert "fault_from_step:=600" in sim and "compass_offset_deg:=20.0" in sim  # 3 batches × 4 × 50 steps


def test_an_integral_fault_given_with_set_reaches_the_sim_as_a_double():
    # `--set env.compass_offset_deg=-35` once reached the simulator as an integer parameter, which rclpy refuses
    # for the double it declares: the simulator exited at start-up.
    from pathlib import Path

    config = resolve_config("robot-adaptation", "dpo", ["env.compass_offset_deg=-35"])
    config["seed"] = 0
    assert "compass_offset_deg:=-35.0" in node_commands(config, Path("/tmp/run"), "lockstep", 1.0)["sim_bridge"]


def test_a_broken_interface_file_is_refused_before_anything_is_written(tmp_path, capsys):
    from dpo_ros.config_files import task_interface_path

    broken = tmp_path / "robot.yaml"
    broken.write_text(task_interface_path().read_text().replace("angular_velocity.z", "angular_velocity.q"))
    out = tmp_path / "run"
    assert main(["robot-adaptation", "--out", str(out), "--interface", str(broken)]) == 2
    err = capsys.readouterr().err
    assert f"{broken}: observations[4].field" in err and "has no field 'q'" in err
    assert not out.exists()


def test_the_interface_file_reaches_every_node_that_reads_it(tmp_path):
    from dpo_ros.config_files import task_interface_path

    chosen = tmp_path / "robot.yaml"
    chosen.write_text(task_interface_path().read_text().replace("../robot_factory_policy.yaml",
                                                                str(task_interface_path().parents[1] /
                                                                    "robot_factory_policy.yaml")))
    commands = node_commands(build_config(parse_args(["robot-adaptation", "--out", str(tmp_path / "run"),
                                                      "--interface", str(chosen)])), tmp_path, "lockstep", 1.0)
    for node in ("controller", "learner", "recorder"):
        assert f"interface:={chosen}" in commands[node], node
    assert "shadow:=false" in commands["learner"]


def test_the_domain_is_the_environments_when_it_names_one(monkeypatch, capsys):
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert parse_args(["robot-adaptation", "--out", "unused"]).domain_id == 42
    assert parse_args(["robot-adaptation", "--out", "unused", "--domain-id", "7"]).domain_id == 7
    monkeypatch.setenv("ROS_DOMAIN_ID", "")
    assert 1 <= parse_args(["robot-adaptation", "--out", "unused"]).domain_id <= 100
    monkeypatch.setenv("ROS_DOMAIN_ID", "north")
    with pytest.raises(SystemExit):
        parse_args(["robot-adaptation", "--out", "unused"])
    assert "invalid int value: 'north'" in capsys.readouterr().err


@pytest.mark.parametrize("shadow, record, readers", [(True, True, 1), (True, False, 0), (False, True, 0)])
def test_a_recorded_shadow_learner_ends_only_once_the_recorder_has_its_proposals(tmp_path, shadow, record, readers):
    config = build_config(parse_args(["robot-adaptation", "--out", str(tmp_path / "run")]))
    learner = node_commands(config, tmp_path, "lockstep", 1.0, record=record, shadow=shadow)["learner"]
    assert f"proposal_readers:={readers}" in learner and f"shadow:={str(shadow).lower()}" in learner
