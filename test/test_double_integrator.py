"""Double Integrator (§6.2): dynamics, reward, noise, its configuration, a short DPO run, the best linear policy."""
import json

import numpy as np
import pytest

from dpo_ros.core import LinearPolicy
from dpo_ros.experiments.cli import main
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.references import (DOUBLE_INTEGRATOR_BEST_LINEAR, linear_policy_return, lqr_gain,
                                            task_references)
from dpo_ros.experiments.runner import run_experiment
from dpo_ros.experiments.setups import make_grid, task_setup
from dpo_ros.tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from dpo_ros.tasks.rollout import rollout


def test_noise_free_step_is_the_clipped_linear_system_and_reward_uses_s_and_executed_a():
    env = DoubleIntegrator(DoubleIntegratorConfig(noise_std=0.0))
    env.reset(4, np.random.default_rng(0))
    s = np.array([[0.2, -0.5], [0.9, 0.8], [-0.1, 0.0], [0.0, -1.0]])
    a = np.array([[0.3], [0.5], [-3.0], [-0.4]])  # the third is clipped to −1
    nxt, r, term, executed = env.step(s, a)
    a_exec = np.clip(a, -1, 1)
    expected = np.clip(np.stack([s[:, 0] + s[:, 1], s[:, 1] + a_exec[:, 0]], axis=1), -1, 1)
    assert nxt == pytest.approx(expected, abs=1e-15)
    assert executed == pytest.approx(a_exec)
    assert r == pytest.approx(-(s[:, 0] ** 2 + 0.1 * a_exec[:, 0] ** 2), abs=1e-15)
    assert not term.any()
    assert env.task_model().reward_fn(s, executed, nxt) == pytest.approx(r)


def test_noise_is_gaussian_with_std_nu_and_comes_from_the_reset_generator():
    env = DoubleIntegrator()
    n = 40_000
    s = env.reset(n, np.random.default_rng(1)) * 0.2  # interior: no clipping
    a = np.zeros((n, 1))
    nxt, *_ = env.step(s, a)
    noise = nxt - env.mean_next_state(s, a)
    assert noise.mean(axis=0) == pytest.approx([0, 0], abs=3e-3)
    assert noise.std(axis=0) == pytest.approx([0.1, 0.1], rel=0.02)
    assert abs(np.corrcoef(noise.T)[0, 1]) < 0.02
    again = DoubleIntegrator()
    again.reset(n, np.random.default_rng(1))
    assert np.array_equal(again.step(s, a)[0], nxt)


def test_start_states_are_uniform_on_the_box_and_step_needs_a_reset():
    env = DoubleIntegrator()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((1, 2)), np.zeros((1, 1)))
    s = env.reset(20_000, np.random.default_rng(2))
    assert s.min() >= -1 and s.max() <= 1
    assert s.mean(axis=0) == pytest.approx([0, 0], abs=0.02)
    assert s.var(axis=0) == pytest.approx([1 / 3, 1 / 3], rel=0.03)


def test_rollouts_have_full_length_and_are_reproducible():
    env = DoubleIntegrator()
    policy = LinearPolicy(2, env.action_low, env.action_high)
    theta = np.array([[-0.3, -0.3]])
    runs = [rollout(env, lambda s, e: policy.act(theta, s), 50, np.random.default_rng(5)) for _ in range(2)]
    assert runs[0].alive.all() and not runs[0].terminal.any()
    assert np.array_equal(runs[0].next_states, runs[1].next_states)


def test_config_presets_and_grid_override():
    config = resolve_config("double-integrator", "dpo", ["grid.bins=[13,13]"])
    assert config["dpo"]["model"] == "mle" and config["dpo"]["lipschitz_per_dim"] == [0.0, 10.0]
    assert make_grid(config).bins.tolist() == [13, 13]
    setup = task_setup(config)
    assert setup.theta0.tolist() == [[-0.3, -0.3]] and setup.env.gamma == 0.95 and setup.env.horizon == 20
    assert resolve_config("double-integrator", "pgpe")["pgpe"] == {"alpha": 1.0, "sigma0": 0.5, "rule": "natural"}
    assert resolve_config("double-integrator", "dpo")["dpo"]["projection_targets"] == "shifted"
    assert resolve_config("double-integrator", "dpo-nearest")["dpo"]["projection_targets"] == "nearest"
    assert resolve_config("minigolf", "dpo")["dpo"]["projection_targets"] == "shifted"
    assert resolve_config("minigolf", "dpo-nearest")["dpo"]["projection_targets"] == "nearest"
    assert resolve_config("robot-adaptation", "dpo")["dpo"]["projection_targets"] == "nearest"  # the thesis
    assert resolve_config("double-integrator", "dpo-linear")["dpo"]["model"] == "linear"


def test_lipschitz_constants_follow_from_b_and_sigma():
    """A.5 with eq. 4.28: L_d = 2 · |B_d| / (2 σ_d)."""
    env = DoubleIntegrator()
    expected = np.abs(env.b_matrix[:, 0]) / env.config.noise_std
    assert resolve_config("double-integrator", "dpo")["dpo"]["lipschitz_per_dim"] == pytest.approx(expected)


def test_short_dpo_run_improves_without_random_actions(tmp_path):
    config = resolve_config("double-integrator", "dpo", ["batch.episodes=100"])
    config["iterations"] = 6
    summary = run_experiment(config, [0], tmp_path, workers=1)
    returns = summary["curves"]["return"][0]
    assert np.mean(returns[-2:]) > returns[0] + 0.5  # from about −5.3 at θ₀
    assert summary["summary"]["random_actions"] == 0
    assert summary["summary"]["model_failed_cells"] == 0


def test_sweep_runs_each_grid_and_draws_the_reference(tmp_path, capsys):
    args = ["sweep", "double-integrator", "--grids", "3x3", "5x5", "--seeds", "1", "--iterations", "1",
            "--out", str(tmp_path), "--workers", "1", "--set", "batch.episodes=20"]
    assert main(args) == 0
    for grid in ("3x3", "5x5"):
        summary = json.loads((tmp_path / f"dpo-{grid}" / "summary.json").read_text())
        assert summary["config"]["grid"]["bins"] == [int(b) for b in grid.split("x")]
    assert (tmp_path / "grid_study.png").is_file()
    capsys.readouterr()
    assert main(args + ["--resume"]) == 0 and capsys.readouterr().out.count("1 seed(s) kept from an earlier run") == 2


def test_best_linear_reference_is_reproduced_and_matches_riccati():
    env = DoubleIntegrator()
    best = np.array(DOUBLE_INTEGRATOR_BEST_LINEAR["theta"])
    assert lqr_gain(env) == pytest.approx(best, abs=0.02)  # clipping barely moves the optimum
    policy = LinearPolicy(2, env.action_low, env.action_high)
    value, se = linear_policy_return(env, policy, best, 50_000, seed=11)
    assert value == pytest.approx(DOUBLE_INTEGRATOR_BEST_LINEAR["return"], abs=4 * se)
    # common random numbers: the best beats small perturbations on the same noise
    for step in ([[0.1, 0.0]], [[0.0, 0.2]], [[-0.1, -0.2]]):
        assert linear_policy_return(env, policy, best + np.array(step), 50_000, seed=11)[0] < value
    refs = task_references(resolve_config("double-integrator", "dpo"))
    assert refs == {"best linear policy": (DOUBLE_INTEGRATOR_BEST_LINEAR["return"], "--", "0.4")}
