"""``show`` on a cart-pole run: the three policies, the replay the learner saw, the figure drawn from the replay."""
import json

import numpy as np
import pytest

from dpo_ros.experiments.cartpole_trajectories import ROWS, draw_cartpole_trajectories
from dpo_ros.experiments.cli import main
from dpo_ros.experiments.replay import load_show_run, record_observations
from dpo_ros.experiments.setups import TASKS
from test_show import tiny_offline_run

SMALL = ["batch.episodes=2", "batch.steps=60", "reference.episodes=2"]
TASK = "cartpole-adaptation"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    return tiny_offline_run(tmp_path_factory, TASK, "dpo", SMALL)


def test_show_writes_the_cartpole_figure(tiny_run, capsys):
    assert main(["show", str(tiny_run), "--episodes", "2"]) == 0
    assert (tiny_run / "cartpole_trajectories.png").stat().st_size > 10_000
    assert "cartpole_trajectories.png" in capsys.readouterr().out


def test_show_reads_the_three_policies_with_the_motor_fault(tiny_run):
    factory, faulty, learnt = load_show_run(tiny_run).policies
    assert (factory.fault, faulty.fault, learnt.fault) == (1.0, 0.6, 0.6)
    assert "motor_efficiency 0.6" in faulty.label and np.array_equal(factory.theta, faulty.theta)
    thetas = json.loads((tiny_run / "thetas_seed0.json").read_text())
    assert np.array_equal(learnt.theta, np.asarray(thetas[-1]))


def test_the_first_replayed_episode_is_the_first_episode_the_learner_saw(tiny_run):
    config = json.loads((tiny_run / "summary.json").read_text())["config"]
    setup = TASKS[TASK](config, 0)
    rollout = setup.collect(lambda states, episodes: setup.policy.act(setup.theta0, states), None)
    _, faulty, _ = load_show_run(tiny_run).policies
    (replayed,) = record_observations(faulty, config["env"], 0, 1, config["batch"]["steps"], TASK)
    assert np.array_equal(replayed[:-1], rollout.states[0]) and np.array_equal(replayed[1:], rollout.next_states[0])


def test_the_lines_drawn_are_the_recorded_readings(tiny_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = load_show_run(tiny_run)
    env = shown.config["env"]
    observations = [record_observations(p, env, 0, 2, 40, TASK) for p in shown.policies]
    fig = plt.figure()
    axes = draw_cartpole_trajectories(fig, shown.policies, observations, 0.02, 0.8)
    for row, (index, _) in enumerate(ROWS):
        for episode in range(2):
            lines = [line for line in axes[row, episode].get_lines() if line.get_gid() == "trace"]
            for line, states in zip(lines, observations):
                assert np.array_equal(line.get_ydata(), states[episode, :, index])
                assert np.allclose(line.get_xdata(), np.arange(41) * 0.02)
    plt.close(fig)


def test_show_refuses_a_video_of_the_cartpole(tiny_run, capsys):
    assert main(["show", str(tiny_run), "--video"]) == 2
    assert "figure only" in capsys.readouterr().err
