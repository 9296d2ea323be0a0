"""The fault suite command, and faults that start mid-run."""
import json

import numpy as np
import pytest

from dpo_ros.experiments import runner
from dpo_ros.experiments.cli import main
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.setups import task_setup
from sim_bridge.world import World

TINY = ["--seeds", "2", "--iterations", "3", "--workers", "1", "--offsets", "0", "-35", "--modes", "episodic",
        "continuous", "--set", "batch.episodes=2", "--set", "batch.steps=40", "--set", "reference.episodes=3",
        "--set", "guard.min_evidence=1"]  # the guard's first candidate after one batch: updates to calibrate


def test_a_tiny_suite_resumed_after_an_interruption_gives_the_same_faults_json(tmp_path, monkeypatch):
    assert main(["faults", "--algos", "dpo", "pgpe", "--out", str(tmp_path / "whole"), *TINY]) == 0
    whole = json.loads((tmp_path / "whole" / "faults.json").read_text())
    rows = {(r["algo"], r["mode"], r["offset"]) for r in whole["rows"]}
    assert rows == {("dpo", m, o) for m in ("episodic", "continuous") for o in (0.0, -35.0)} | \
        {("pgpe", "episodic", 0.0), ("pgpe", "episodic", -35.0)}  # PGPE has no continuous form
    for name in ("faults.md", "faults.png", "calibration.png"):
        assert (tmp_path / "whole" / name).is_file()
    row = next(r for r in whole["rows"] if (r["algo"], r["mode"], r["offset"]) == ("dpo", "continuous", -35.0))
    assert row["random_actions"] == 0 and row["recovery"] is not None and len(row["recovery_ci"]) == 2
    assert next(r for r in whole["rows"] if r["offset"] == 0.0)["recovery"] is None  # no fault: undefined

    real, calls = runner.run_seed, []

    def dies_in_the_third_run(config, seed, progress=None):
        calls.append(seed)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(config, seed, progress)

    monkeypatch.setattr(runner, "run_seed", dies_in_the_third_run)
    with pytest.raises(KeyboardInterrupt):
        main(["faults", "--algos", "dpo", "pgpe", "--out", str(tmp_path / "cut"), *TINY])
    monkeypatch.setattr(runner, "run_seed", real)
    assert main(["faults", "--algos", "dpo", "pgpe", "--out", str(tmp_path / "cut"), *TINY]) == 0
    assert json.loads((tmp_path / "cut" / "faults.json").read_text()) == whole


def test_the_world_switches_the_fault_on_at_the_scheduled_step():
    actions = np.random.default_rng(0).uniform(-1, 1, (12, 2))
    healthy, faulty = World({"compass_offset_deg": 0.0}, seed=4), World({"compass_offset_deg": 30.0}, seed=4)
    scheduled = World({"compass_offset_deg": 30.0, "fault_from_step": 5}, seed=4)
    obs = [(w.reset(), []) for w in (healthy, faulty, scheduled)]
    np.testing.assert_array_equal(obs[2][0], obs[0][0])
    for k, action in enumerate(actions, 1):
        h, f, s = (w.step(action)[0] for w in (healthy, faulty, scheduled))
        np.testing.assert_array_equal(s, h if k < 5 else f)  # observations of steps 1-4 healthy, then faulty
        assert not np.array_equal(h, f)


def test_fault_at_iteration_leaves_the_first_batches_healthy():
    sets = ["batch.episodes=2", "batch.steps=30", "env.compass_offset_deg=35"]
    runs = {}
    for name, extra in (("healthy", ["env.compass_offset_deg=0"]), ("faulty", []),
                        ("scheduled", ["env.fault_at_iteration=2"])):
        setup = task_setup(resolve_config("robot-adaptation", "dpo", sets + extra), 3)
        act = lambda s, e, setup=setup: setup.policy.act(setup.theta0, s)  # noqa: E731
        runs[name] = [setup.collect(act, None).states for _ in range(3)]
    for b in range(2):
        np.testing.assert_array_equal(runs["scheduled"][b], runs["healthy"][b])
    np.testing.assert_array_equal(runs["scheduled"][2], runs["faulty"][2])


def test_fault_at_iteration_must_be_a_whole_number():
    with pytest.raises(ValueError, match="fault_at_iteration"):
        task_setup(resolve_config("robot-adaptation", "dpo", ["env.fault_at_iteration=1.5"]), 0)


def test_a_suite_flag_and_a_set_of_the_same_key_are_an_error_naming_both(tmp_path, capsys):
    assert main(["faults", "--algos", "dpo", "--offsets", "20", "--modes", "episodic", "--seeds", "1",
                 "--out", str(tmp_path), "--set", "env.compass_offset_deg=35"]) == 2
    assert "--offsets 20.0 conflicts with --set env.compass_offset_deg=35" in capsys.readouterr().err
    assert main(["run", "minigolf", "--algo", "dpo", "--iterations", "3", "--set", "iterations=4",
                 "--out", str(tmp_path / "mg")]) == 2
    assert "--iterations 3 conflicts with --set iterations=4" in capsys.readouterr().err
