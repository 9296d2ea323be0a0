"""cartpole-adaptation offline: the shipped factory policy and model against their derivation, the fault's cost,
the references, the learner's reward model and a short run without random actions."""
import json

import numpy as np
import pytest

from dpo_ros.config_files import config_interface_path
from dpo_ros.core import LinearPolicy
from dpo_ros.experiments.cartpole_factory import cartpole_factory_policy, linearised_step
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.references import robot_policy_returns
from dpo_ros.experiments.runner import run_seed, summarise
from dpo_ros.experiments.setups import (CARTPOLE_FACTORY_POLICY_FILE, TASKS, load_factory_theta, robot_references,
                                        task_setup)
from dpo_ros.interface import InterfaceError, load_interface
from sim_bridge.cartpole_world import CartPoleWorld

SMALL = ["batch.episodes=3", "batch.steps=60", "reference.episodes=3"]
TASK = "cartpole-adaptation"


def config(*sets):
    return resolve_config("cartpole-adaptation", "dpo", list(sets))


def world_of(cfg, **change):
    return {**{k: v for k, v in cfg["env"].items() if k != "fault_at_iteration"}, **change}


def test_the_shipped_factory_theta_and_the_learners_a_are_the_derivation_of_todays_world():
    # A changed world (mass, frame_skip, gear) without a re-derived factory file or a_matrix fails here.
    derived = cartpole_factory_policy()
    np.testing.assert_array_equal(load_factory_theta(CARTPOLE_FACTORY_POLICY_FILE), derived["theta"])
    a, _ = linearised_step(world_of(config()))
    np.testing.assert_allclose(config()["dpo"]["a_matrix"], a, atol=1e-6)
    assert derived["derivation"]["a"] == config()["dpo"]["a_matrix"]


def test_the_factory_policy_balances_and_the_fault_costs_it_more_than_30_percent_which_a_linear_policy_wins_back():
    cfg = config()
    theta = load_factory_theta(CARTPOLE_FACTORY_POLICY_FILE)
    returns = {}
    for name, th, efficiency in (("healthy", theta, 1.0), ("faulty", theta, 0.6), ("rescaled", theta / 0.6, 0.6)):
        world = CartPoleWorld(world_of(cfg, motor_efficiency=efficiency), seed=1000)
        total = []
        for _ in range(20):
            obs, ret = world.reset(), 0.0
            for _ in range(200):
                obs, reward, _ = world.step(np.clip(th @ obs, -1, 1))
                ret += reward
            total.append(ret)
        returns[name] = np.mean(total)
        if name == "healthy":
            assert world.falls == 0
    assert returns["faulty"] < 1.3 * returns["healthy"]  # returns are negative: ≥ 30 % more cost
    # θ / 0.6 asks for what the faulty motor then delivers: the healthy commands, except where they clip.
    assert (returns["rescaled"] - returns["faulty"]) / (returns["healthy"] - returns["faulty"]) > 0.8


@pytest.mark.parametrize("mode", ["episodic", "continuous"])
def test_postfault_reference_is_the_first_batch_of_the_starting_policy(mode):
    cfg = config(*SMALL, f"batch.mode={mode}")
    setup = TASKS["cartpole-adaptation"](cfg, 7)
    rollout = setup.collect(lambda states, episodes: setup.policy.act(setup.theta0, states), None)
    refs = robot_references(cfg, 7, setup.theta0)
    assert refs["postfault_return"] == pytest.approx(setup.returns(rollout).mean(), rel=1e-12)
    assert refs["prefault_return"] > refs["postfault_return"]


def test_references_change_the_motor_efficiency_and_nothing_else():
    cfg = config(*SMALL)
    refs = robot_references(cfg, 3, load_factory_theta(CARTPOLE_FACTORY_POLICY_FILE))
    theta = load_factory_theta(CARTPOLE_FACTORY_POLICY_FILE)
    healthy = robot_policy_returns(theta, world_of(cfg, motor_efficiency=1.0), 3, 3, 60, False, CartPoleWorld)
    assert refs["prefault_return"] == healthy.mean()


def test_the_learners_reward_model_is_the_worlds_reward_of_each_next_state_bit_for_bit():
    # The learner's model is the interface's declared function (no simulator import); the world computes its own.
    setup = task_setup(config(*SMALL, "env.start_angle=0.4", "env.start_position=1.5"), 2)
    batch = setup.collect(lambda states, episodes: setup.policy.act(setup.theta0, states), None).to_batch()
    modelled = setup.task_model.reward_fn(batch.states, batch.actions, batch.next_states)
    caught = np.abs(batch.next_states[:, 2]) > 0.8  # none here: a caught pole's next state is its new start
    assert not caught.any() and (batch.rewards == -1.0).any() and (batch.rewards > -1.0).any()  # the cap and below
    np.testing.assert_array_equal(modelled, batch.rewards)


def test_the_interfaces_declared_reward_scales_are_the_task_configs_world_scales():
    # The world reads its reward's scales from env, the learner from the interface: changing one alone fails here.
    cfg = config()
    robot = load_interface(config_interface_path(cfg))
    assert robot.reward.function == "saturated_quadratic" and robot.reward.cap == 1.0
    assert robot.reward.scales == (cfg["env"]["position_scale"], 0.0, cfg["env"]["angle_scale"], 0.0)


def test_the_point_robot_refuses_a_reward_model_its_interface_does_not_declare():
    with pytest.raises(InterfaceError, match="point_robot.yaml: reward.function: expected a declared reward"):
        task_setup(resolve_config("robot-adaptation", "dpo", ["dpo.rewards=model"]), 0)


def test_a_short_run_takes_no_random_action_and_summarises_like_the_point_robot():
    cfg = config(*SMALL)
    cfg["iterations"] = 3
    result = run_seed(cfg, 101)
    assert result["curves"]["random_actions"] == [0, 0, 0] and len(result["thetas"]) == 4
    summary = summarise(cfg, [result])
    assert {"recovery", "random_actions"} <= set(summary["summary"]) and len(summary["theta_final"]) == 1
    assert np.asarray(summary["theta_final"][0]).shape == (1, 4)


def test_the_policy_is_one_row_over_the_four_joint_readings():
    setup = task_setup(config(*SMALL), 0)
    assert isinstance(setup.policy, LinearPolicy) and setup.theta0.shape == (1, 4)
    assert setup.env.state_dim == 4 and list(setup.env.action_low) == [-1.0]


def test_the_fault_suite_runs_the_cartpole_by_its_motor_efficiency(tmp_path):
    from dpo_ros.experiments.cli import main

    out = tmp_path / "suite"
    assert main(["faults", "--task", TASK, "--faults", "0.6", "--algos", "dpo", "--modes", "episodic", "--seeds", "1",
                 "--iterations", "2", "--workers", "1", "--out", str(out), *sum((["--set", s] for s in SMALL), [])]) == 0
    rows = json.loads((out / "faults.json").read_text())["rows"]
    assert [(r["algo"], r["mode"], r["offset"], r["fault_key"]) for r in rows] == [
        ("dpo", "episodic", 0.6, "motor_efficiency")]
    assert rows[0]["random_actions"] == 0 and (out / "runs" / "dpo-episodic-0.6" / "summary.json").is_file()
    assert "| motor_efficiency 0.6 |" in (out / "faults.md").read_text()
