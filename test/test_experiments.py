"""The offline runner: config overrides, summary schema, determinism, the CLI."""
import json

import numpy as np
import pytest

from dpo_ros.experiments.cli import main
from dpo_ros.experiments.config import ConfigError, resolve_config
from dpo_ros.experiments.references import minigolf_optimal_return
from dpo_ros.experiments.runner import run_experiment
from dpo_ros.tasks.minigolf import Minigolf


def small_config(algo, **sets):
    config = resolve_config("minigolf", algo, [f"{k}={v}" for k, v in sets.items()])
    config["iterations"] = 4
    return config


def test_presets_and_overrides_resolve():
    config = resolve_config("minigolf", "dpo-interval", ["env.friction_high=0.16", "dpo.lam=0.001"])
    assert config["dpo"]["model"] == "interval" and config["dpo"]["lipschitz"] == 0.3
    assert config["env"]["friction_high"] == 0.16 and config["dpo"]["lam"] == 0.001
    star = resolve_config("minigolf", "reinforce-star")
    assert star["reinforce"] == {"alpha": 0.005, "log_std": -3.0}


@pytest.mark.parametrize("key", ["dpo.bogus", "nosuch.key", "env.gamma.deeper"])
def test_unknown_key_is_an_error_naming_it(key):
    with pytest.raises(ConfigError, match="unknown config key"):
        resolve_config("minigolf", "dpo", [f"{key}=1"])


def test_unknown_algorithm_and_task_are_errors():
    with pytest.raises(ConfigError, match="unknown algorithm"):
        resolve_config("minigolf", "ppo")
    with pytest.raises(ValueError, match="unknown task"):
        resolve_config("pong", "dpo")


def test_cli_reports_unknown_key(tmp_path, capsys):
    assert main(["run", "minigolf", "--algo", "dpo", "--out", str(tmp_path), "--set", "dpo.nope=2"]) == 2
    assert "dpo.nope" in capsys.readouterr().err


def test_parallel_solver_with_parallel_seeds_is_refused_before_anything_runs(tmp_path, capsys):
    args = ["run", "double-integrator", "--algo", "dpo", "--seeds", "2", "--workers", "2", "--out", str(tmp_path),
            "--set", "dpo.solver_workers=2"]
    assert main(args) == 2
    assert "--workers 1" in capsys.readouterr().err
    assert not (tmp_path / "seeds").exists()


def test_same_seed_gives_identical_summaries(tmp_path):
    config = small_config("dpo", **{"batch.episodes": 60})
    a = run_experiment(config, [0, 1], tmp_path / "a", workers=1)
    b = run_experiment(config, [0, 1], tmp_path / "b", workers=2)
    assert a["curves"] == b["curves"] and a["theta_final"] == b["theta_final"]
    written = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert set(written) >= {"task", "algo", "seeds", "iterations", "config", "curves", "summary", "theta_final",
                            "timing"}
    assert written["summary"]["random_actions"] == 0
    thetas = json.loads((tmp_path / "a" / "thetas_seed0.json").read_text())
    assert len(thetas) == config["iterations"] + 1


def test_resume_keeps_finished_seeds_and_gives_the_uninterrupted_summary(tmp_path, monkeypatch):
    from dpo_ros.experiments import runner

    config = small_config("dpo", **{"batch.episodes": 40})
    whole = run_experiment(config, [0, 1, 2], tmp_path / "whole", workers=1)
    real_run_seed, calls = runner.run_seed, []

    def dies_on_seed_2(cfg, seed, progress=None):
        calls.append(seed)
        if seed == 2:
            raise KeyboardInterrupt  # the run is stopped during its last seed
        return real_run_seed(cfg, seed, progress)

    monkeypatch.setattr(runner, "run_seed", dies_on_seed_2)
    with pytest.raises(KeyboardInterrupt):
        run_experiment(config, [0, 1, 2], tmp_path / "cut", workers=1)
    assert sorted(p.name for p in (tmp_path / "cut" / "seeds").iterdir()) == ["seed0.json", "seed1.json"]
    monkeypatch.setattr(runner, "run_seed", lambda cfg, seed, progress=None: calls.append(seed) or
                        real_run_seed(cfg, seed, progress))
    calls.clear()
    resumed = run_experiment(config, [0, 1, 2], tmp_path / "cut", workers=1, resume=True)
    assert calls == [2]  # only the unfinished seed runs again
    assert resumed["curves"] == whole["curves"] and resumed["theta_final"] == whole["theta_final"]
    other = small_config("dpo", **{"batch.episodes": 41})
    with pytest.raises(ValueError, match="different config"):
        run_experiment(other, [0, 1, 2], tmp_path / "cut", workers=1, resume=True)


def test_reinforce_counts_every_action_as_random(tmp_path):
    config = small_config("reinforce", **{"batch.episodes": 30})
    summary = run_experiment(config, [0], tmp_path, workers=1)
    assert summary["summary"]["random_actions"] > 0
    # every executed step was sampled: at least one step per episode per iteration
    assert summary["summary"]["random_actions"] >= 30 * config["iterations"]


def test_minigolf_optimum_matches_closed_form():
    """From s, one putt sinks iff the longest putt reaches the hole: 2·s·d(s) ≤ a_max²; else two putts (−1)."""
    env = Minigolf()
    # 2 s d(s) = 25 with d(s) = 5/7·9.81·(0.131 + 0.00295 s) is a quadratic in s
    k = 5 / 7 * 9.81
    a, b, c = 2 * k * 0.00295, 2 * k * 0.131, -25.0
    s1 = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    expected = -(20 - s1) / 20
    assert minigolf_optimal_return(env) == pytest.approx(expected, abs=2e-3)


def test_plot_labels_name_the_grid_and_projection_targets_that_differ_from_the_preset():
    from dpo_ros.experiments.plots import label_of

    def summary(task, algo, sets=(), drop_targets=False):
        config = resolve_config(task, algo, sets)
        if drop_targets:  # a run from before dpo.projection_targets existed
            del config["dpo"]["projection_targets"]
        return {"algo": algo, "config": config}

    assert label_of(summary("double-integrator", "dpo")) == "dpo 9×9"
    assert label_of(summary("double-integrator", "dpo", drop_targets=True)) == "dpo 9×9, nearest targets"
    assert label_of(summary("double-integrator", "dpo", ["grid.bins=[5,5]", "dpo.projection_targets=nearest"])) \
        == "dpo 5×5, nearest targets"
    assert label_of(summary("double-integrator", "dpo-nearest")) == "dpo-nearest 9×9"
    assert label_of(summary("double-integrator", "pgpe")) == "pgpe"
    assert label_of(summary("minigolf", "dpo", drop_targets=True)) == "dpo, nearest targets"
    assert label_of(summary("robot-adaptation", "dpo", drop_targets=True)) == "dpo"


def test_table_prints_a_row_per_run_and_a_dash_for_what_an_older_summary_lacks(tmp_path, capsys):
    config = resolve_config("double-integrator", "pgpe")
    summary = {"algo": "pgpe", "config": config, "seeds": [0, 1], "iterations": 120,
               "summary": {"return_mean_over_iterations": -1.4811, "return_final": -1.3964,
                           "failures_per_batch_mean": 0.0, "random_actions": 6000000}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert main(["table", str(tmp_path)]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row == "| pgpe | 2 × 120 | -1.481 | -1.396 | – | 0.00 | 6000000 | – |"


def test_evaluate_scores_each_final_theta_on_the_reference_test_episodes(tmp_path, capsys):
    from dpo_ros.core import LinearPolicy
    from dpo_ros.experiments.references import (DOUBLE_INTEGRATOR_BEST_LINEAR, TEST_SEED, final_policy_returns,
                                                linear_policy_return)
    from dpo_ros.tasks.double_integrator import DoubleIntegrator

    config = resolve_config("double-integrator", "dpo")
    best, start = DOUBLE_INTEGRATOR_BEST_LINEAR["theta"], config["policy"]["theta0"]
    summary = {"algo": "dpo", "config": config, "theta_final": [best, start]}
    env = DoubleIntegrator()
    policy = LinearPolicy(2, env.action_low, env.action_high)
    direct = [linear_policy_return(env, policy, np.asarray(t), 20_000, TEST_SEED)[0] for t in (best, start)]
    got = final_policy_returns(summary, episodes=20_000)
    np.testing.assert_array_equal(got, direct)
    assert got[0] > got[1] + 0.5  # the best linear policy against θ₀
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert main(["evaluate", str(tmp_path), "--episodes", "20000"]) == 0
    assert f"per seed {got[0]:.4f}, {got[1]:.4f}" in capsys.readouterr().out
    with pytest.raises(ValueError, match="double-integrator"):
        final_policy_returns({"config": resolve_config("minigolf", "dpo"), "theta_final": []})


def test_summary_counts_the_model_cells_of_every_update(tmp_path, monkeypatch):
    from dpo_ros.experiments import agents

    monkeypatch.setattr(agents.DPOAgent, "model_inaccurate_cells", property(lambda self: 2))
    monkeypatch.setattr(agents.DPOAgent, "model_failed_cells", property(lambda self: 1))
    config = resolve_config("minigolf", "dpo", ["batch.episodes=10"])
    config["iterations"] = 3
    summary = run_experiment(config, [0, 1], tmp_path, workers=1)["summary"]
    assert summary["model_inaccurate_cells"] == 2 * 3 * 2 and summary["model_failed_cells"] == 1 * 3 * 2


def test_set_keeps_a_float_key_a_float_and_an_int_key_an_int():
    config = resolve_config("robot-adaptation", "dpo", ["env.compass_offset_deg=-35", "batch.episodes=4",
                                                        "excitation.enabled=false"])
    assert type(config["env"]["compass_offset_deg"]) is float and config["env"]["compass_offset_deg"] == -35.0
    assert type(config["batch"]["episodes"]) is int and config["excitation"]["enabled"] is False
