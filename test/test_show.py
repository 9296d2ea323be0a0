"""``show``: replaying a run's factory, faulty and learnt policies, and the trajectories figure drawn from them."""
import json
import math
import shutil

import numpy as np
import pytest

from dpo_ros.experiments.cli import main
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.replay import load_show_run, record, replay_steps, world_settings
from dpo_ros.experiments.runner import run_experiment
from dpo_ros.experiments.setups import TASKS
from dpo_ros.experiments.trajectories import draw_trajectories
from sim_bridge.world import World

SMALL = ["batch.episodes=2", "batch.steps=60", "reference.episodes=2"]
STEPS = 150  # long enough for the factory policy to reach goals


def tiny_offline_run(tmp_path_factory, task: str, algo: str, sets: list):
    """A two-iteration offline run of seed 0 (what ``show`` replays)."""
    config = resolve_config(task, algo, sets)
    config["iterations"] = 2
    out = tmp_path_factory.mktemp("run")
    run_experiment(config, [0], out, workers=1)
    return out


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    return tiny_offline_run(tmp_path_factory, "robot-adaptation", "dpo-nav", SMALL)


def test_show_writes_the_figure_of_a_tiny_offline_run(tiny_run, capsys):
    assert main(["show", str(tiny_run), "--episodes", "2"]) == 0
    figure = tiny_run / "trajectories.png"
    assert capsys.readouterr().out.strip() == str(figure)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    elsewhere = tiny_run / "elsewhere.png"
    assert main(["show", str(tiny_run), "--episodes", "1", "-o", str(elsewhere)]) == 0
    assert elsewhere.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_show_reads_the_policies_of_the_run(tiny_run):
    thetas = json.loads((tiny_run / "thetas_seed0.json").read_text())
    shown = load_show_run(tiny_run, iteration=1)
    factory, faulty, learnt = shown.policies
    assert (shown.seed, shown.iteration, shown.iterations) == (0, 1, 2)
    assert np.array_equal(factory.theta, thetas[0]) and np.array_equal(faulty.theta, thetas[0])
    assert np.array_equal(learnt.theta, thetas[1])
    assert (factory.fault, faulty.fault, learnt.fault) == (0.0, 20.0, 20.0)
    assert load_show_run(tiny_run).iteration == 2  # the last θ by default


def test_show_reads_an_unfinished_bringup_directory(tiny_run, tmp_path):
    # A bringup run directory holds config.json from the start; summary.json only once it finished.
    config = json.loads((tiny_run / "summary.json").read_text())["config"]
    (tmp_path / "config.json").write_text(json.dumps({**config, "seed": 4}))
    shutil.copy(tiny_run / "thetas_seed0.json", tmp_path / "thetas_seed4.json")
    assert load_show_run(tmp_path).seed == 4


@pytest.mark.parametrize("argv, message", [(["--iteration", "3"], "--iteration must be in 0..2"),
                                           (["--seed", "1"], "has no seed 1"),
                                           (["--episodes", "0"], "--episodes must be >= 1")])
def test_show_refuses_what_the_run_does_not_hold(tiny_run, capsys, argv, message):
    assert main(["show", str(tiny_run), *argv]) == 2
    assert message in capsys.readouterr().err


def test_show_refuses_a_directory_that_is_no_run(tmp_path, capsys):
    assert main(["show", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_the_first_replayed_episode_is_the_first_episode_the_learner_saw(tiny_run):
    config = json.loads((tiny_run / "summary.json").read_text())["config"]
    setup = TASKS["robot-adaptation"](config, 0)
    batch = setup.collect(lambda states, episodes: setup.policy.act(setup.theta0, states), None)
    _, faulty, _ = load_show_run(tiny_run).policies
    (trace,) = record(faulty, config["env"], 0, 1, config["batch"]["steps"])
    assert np.array_equal(trace.rewards, batch.rewards[0])  # bit for bit


def test_a_fault_schedule_in_the_run_config_does_not_delay_the_replayed_fault(tiny_run):
    _, faulty, _ = load_show_run(tiny_run).policies
    env = json.loads((tiny_run / "summary.json").read_text())["config"]["env"]
    (scheduled,) = record(faulty, {**env, "fault_at_iteration": 3}, 0, 1, 60)
    (plain,) = record(faulty, env, 0, 1, 60)
    assert np.array_equal(scheduled.positions, plain.positions)


def test_every_policy_meets_the_same_start_and_first_goal_in_every_episode(tiny_run):
    shown = load_show_run(tiny_run)
    traces = [record(p, shown.config["env"], 0, 3, STEPS) for p in shown.policies]
    first = World(world_settings(shown.config["env"], 0.0), seed=0)
    first.reset()
    for episode in range(3):
        starts = {(t[episode].positions[0].tobytes(), t[episode].goals[0].tobytes()) for t in traces}
        assert len(starts) == 1
    assert np.array_equal(traces[0][0].goals[0], first.goal)  # episode 0 is World(seed)'s first reset
    assert len({t[1].goals[0].tobytes() for t in traces} | {t[0].goals[0].tobytes() for t in traces}) == 2


def test_the_exposed_position_and_goal_are_what_the_world_rewards(tiny_run):
    # reward = decrease of the robot-goal distance (+ the bonus when a goal is reached and replaced)
    _, faulty, _ = load_show_run(tiny_run).policies
    kept = reached = 0
    for _, step, world, reward in replay_steps(faulty, {"compass_offset_deg": 20.0}, 0, 2, STEPS):
        distance = math.hypot(*(world.goal - world.position))
        if step and np.array_equal(world.goal, goal):
            assert reward == previous - distance
            kept += 1
        elif step:
            reached += 1
        assert np.array_equal(world.position, world.data.qpos[:2])
        goal, previous = world.goal, distance
    assert kept > 100 and reached > 0


def test_the_paths_drawn_are_the_recorded_positions(tiny_run):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    shown = load_show_run(tiny_run)
    traces = [record(p, shown.config["env"], 0, 2, STEPS) for p in shown.policies]
    assert sum(len(t.goal_sequence()) for column in traces for t in column) > 6  # goals were reached
    axes = draw_trajectories(Figure(), shown.policies, traces, 0.3, 2.0)
    assert axes.shape == (2, 3)
    for col, column in enumerate(traces):
        for row, trace in enumerate(column):
            (path,) = [line for line in axes[row, col].lines if line.get_gid() == "path"]
            assert np.array_equal(path.get_xydata(), trace.positions)
            assert f"return {trace.ret:.2f}" in axes[row, col].get_title()
            goals = trace.goal_sequence()
            assert len(axes[row, col].patches) == 1 + len(goals)  # the placement square and each goal
            centres = np.array([patch.center for patch in axes[row, col].patches[1:]])
            assert np.array_equal(centres, goals)
