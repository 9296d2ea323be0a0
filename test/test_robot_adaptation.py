"""Robot Adaptation through the offline runner: references measured like the batches, no random action."""
import numpy as np
import pytest

from dpo_ros.core import DPO, LinearPolicy
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.references import robot_policy_return
from dpo_ros.experiments.runner import run_seed
from dpo_ros.experiments.setups import TASKS, robot_references
from dpo_ros.tasks.robot import world_settings
from sim_bridge.world import OBSERVATION_NAMES, World

SMALL = ["batch.episodes=3", "batch.steps=60", "reference.episodes=3"]


@pytest.mark.parametrize("mode", ["episodic", "continuous"])
def test_postfault_reference_is_the_first_batch_of_the_starting_policy(mode):
    # The reference must be measured the way the learner collects: in continuous mode the robot is
    # already moving after the first segment, which scores higher than a start at rest.
    config = resolve_config("robot-adaptation", "dpo", SMALL + [f"batch.mode={mode}"])
    setup = TASKS["robot-adaptation"](config, 7)
    rollout = setup.collect(lambda states, episodes: setup.policy.act(setup.theta0, states), None)
    first_batch = setup.returns(rollout).mean()
    refs = robot_references(config, 7, setup.theta0)
    assert refs["postfault_return"] == pytest.approx(first_batch, rel=1e-12)
    assert refs["prefault_return"] != pytest.approx(refs["postfault_return"], abs=1e-3)


def test_continuous_and_episodic_references_differ():
    theta0 = TASKS["robot-adaptation"](resolve_config("robot-adaptation", "dpo", SMALL), 7).theta0
    refs = {mode: robot_references(resolve_config("robot-adaptation", "dpo", SMALL + [f"batch.mode={mode}"]), 7, theta0)
            for mode in ("episodic", "continuous")}
    assert refs["episodic"]["postfault_return"] != pytest.approx(refs["continuous"]["postfault_return"], abs=1e-6)


# Every setting the learning tests depend on, spelled out: they must not move with the task's defaults.
LEARNING = ["batch.episodes=5", "batch.steps=200", "batch.mode=episodic", "reference.episodes=5",
            "env.compass_offset_deg=20.0", "policy.theta0=factory", "grid.bins=[1, 1, 5, 5, 5, 1, 1, 5, 5]",
            "grid.low=null", "grid.high=null", "grid.sink=false", "dpo.alpha=0.02", "dpo.lam=0.1", "dpo.model=delta",
            "dpo.lipschitz=0.0", "dpo.horizon=200", "dpo.epsilon=1.0e-7", "dpo.tie_tolerance=1.0e-6",
            "dpo.projection_steps=1000", "dpo.projection_patience=100", "dpo.projection_targets=nearest",
            "dpo.rewards=cell", "dpo.predict=false", "env.fault_at_iteration=0", "guard.enabled=true", "guard.drop=0.05",
            "guard.cusum_h=4.0", "guard.promote_z=1.5", "guard.margin=0.0", "guard.remeasure=3",
            "guard.confirm_z=1.0", "guard.max_candidate_batches=20", "guard.step_batches=1", "guard.min_evidence=3",
            "guard.max_hold=16", "guard.change_z=4.0", "guard.model_check=false"]


def test_short_adaptation_run_improves_on_the_faulty_robot_without_random_actions():
    # With the guard on: the run ends on its incumbent, a θ promoted on its own batches and confirmed on fresh
    # ones; every executed command is clip(θ s) of the θ that ran its batch (measured, not assumed).
    config = resolve_config("robot-adaptation", "dpo", LEARNING)
    config["iterations"] = 30
    result = run_seed(config, 2)
    assert result["curves"]["random_actions"] == [0] * 30 and len(result["thetas"]) == 31
    assert set(result["references"]) == {"prefault_return", "postfault_return", "prefault_se", "postfault_se"}
    assert result["incumbent"]["confirmed"] >= 1 and result["thetas"][-1] == result["incumbent"]["theta"]
    # Direction, on the reference's own episodes (paired: batch-to-batch luck cancels): the final θ
    # scores 4.08 there against the faulty factory policy's 3.05 (seed 2).
    final = robot_policy_return(np.asarray(result["thetas"][-1]), world_settings(config["env"], 5, 200), 2, 5, 200)
    assert final > result["references"]["postfault_return"] + 0.5
    assert result["incumbent"]["return"] == pytest.approx(final, rel=1e-12)


def test_the_learner_learns_from_the_worlds_rewards_in_order(monkeypatch):
    # Replays each batch on a bare World (its reset sequence, the θ of that iteration) and compares
    # what DPO.update received: states and rewards bit for bit, so a negated or shifted reward fails.
    # guard.min_evidence=1: the batches of iterations 0 and 1 both go to DPO.update (the last step ends the run)
    config = resolve_config("robot-adaptation", "dpo", LEARNING + ["batch.episodes=2", "batch.steps=50",
                                                                   "guard.min_evidence=1"])
    config["iterations"] = 3
    batches = []
    update = DPO.update
    monkeypatch.setattr(DPO, "update", lambda self, batch: (batches.append(batch), update(self, batch))[1])
    thetas = run_seed(config, 5)["thetas"]
    world, policy = World(world_settings(config["env"], 2, 50), seed=5), LinearPolicy(9, [-1.0, -1.0], [1.0, 1.0])
    for batch, theta in zip(batches, thetas):
        states, rewards = [], []
        for _ in range(2):
            obs = world.reset()
            for _ in range(50):
                states.append(obs)
                obs, reward, _ = world.step(policy.act(np.asarray(theta), obs[None])[0])
                rewards.append(reward)
        assert batch.states.tobytes() == np.array(states).tobytes()
        assert batch.rewards.tobytes() == np.array(rewards).tobytes()
    assert len(batches) == 2


def test_dpo_nav_preset_aggregates_only_the_navigation_sensors():
    config = resolve_config("robot-adaptation", "dpo-nav")
    names = dict(zip(OBSERVATION_NAMES, config["grid"]["bins"]))
    assert {n for n, b in names.items() if b > 1} == {"compass_cos", "compass_sin", "gyro_z", "velocimeter_x", "velocimeter_y"}
    assert config["dpo"]["lam"] == 0.1 and config["algo"] == "dpo-nav"


def test_bringup_refuses_a_randomised_algorithm(tmp_path, capsys):
    from dpo_ros.bringup import main

    with pytest.raises(SystemExit) as stop:
        main(["robot-adaptation", "--algo", "pgpe", "--out", str(tmp_path / "run")])
    assert stop.value.code == 2 and "invalid choice: 'pgpe'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("offset", [20.0, -35.0])
def test_compass_corrected_theta_on_the_faulty_robot_returns_the_prefault_return(offset):
    # Known answer: the corrected θ sees the rotated compass rotated back, so on the same episodes it
    # scores what the factory θ scored before the fault (to rounding), and the faulty factory θ does not.
    from dpo_ros.experiments.references import compass_corrected_theta, robot_policy_return
    from dpo_ros.experiments.setups import load_factory_theta

    theta = load_factory_theta()
    healthy = robot_policy_return(theta, {"compass_offset_deg": 0.0}, 3, 2, 150)
    fixed = robot_policy_return(compass_corrected_theta(theta, offset), {"compass_offset_deg": offset}, 3, 2, 150)
    faulty = robot_policy_return(theta, {"compass_offset_deg": offset}, 3, 2, 150)
    assert fixed == pytest.approx(healthy, abs=1e-6)
    assert abs(faulty - healthy) > 0.05


def test_random_actions_counts_the_commands_the_policy_does_not_explain():
    # The audit's count offline: a rollout of the agent's own θ is explained command by command; a tampered
    # command (not clip(θ s) for the θ that ran) is counted, however small the change.
    from dpo_ros.experiments.agents import DPOAgent

    config = resolve_config("robot-adaptation", "dpo", SMALL)
    setup = TASKS["robot-adaptation"](config, 3)
    agent = DPOAgent(config, setup)
    rollout = setup.collect(agent.behaviour(None, setup.episodes), None)
    assert agent.random_actions(rollout) == 0
    rollout.actions[1, 7, 0] = np.nextafter(rollout.actions[1, 7, 0], 2.0)
    assert agent.random_actions(rollout) == 1
