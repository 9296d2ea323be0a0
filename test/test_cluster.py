"""The Ray backend of the runner: the same results as local processes, a dead worker's seed retried and kept
once, resume across backends, and a clear error without Ray. One local 2-CPU Ray serves the whole module."""
import json
import os
import sys

import pytest

from dpo_ros.experiments import cluster as cluster_module
from dpo_ros.experiments.cli import main
from dpo_ros.experiments.cluster import RayCluster
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.runner import run_experiment, run_seed

TINY = {
    "minigolf": ("dpo", ["batch.episodes=40"]),
    "robot-adaptation": ("dpo", ["batch.episodes=2", "batch.steps=40", "reference.episodes=2"]),
}
WALL_CLOCK = ("update_seconds", "sample_seconds")  # the only curves that depend on where and when a seed ran


@pytest.fixture(scope="module")
def ray_cluster():
    with RayCluster(cpus=2) as session:
        yield session


def tiny_config(task):
    algo, sets = TINY[task]
    config = resolve_config(task, algo, sets)
    config["iterations"] = 3
    return config


def comparable_summary(out):
    """summary.json without what records where and when it ran: the timing medians and the provenance."""
    summary = json.loads((out / "summary.json").read_text())
    del summary["timing"], summary["provenance"]
    return json.dumps(summary)


def comparable_seed_file(out, seed):
    stored = json.loads((out / "seeds" / f"seed{seed}.json").read_text())
    for key in WALL_CLOCK:
        del stored["result"]["curves"][key]
    return json.dumps({"config": stored["config"], "result": stored["result"]})


def assert_same_runs(a, b, seeds):
    assert comparable_summary(a) == comparable_summary(b)
    for seed in seeds:
        assert (a / f"thetas_seed{seed}.json").read_bytes() == (b / f"thetas_seed{seed}.json").read_bytes()
        assert comparable_seed_file(a, seed) == comparable_seed_file(b, seed)


@pytest.mark.parametrize("task", sorted(TINY))
def test_ray_and_local_runs_of_the_same_seeds_are_identical(task, tmp_path, ray_cluster):
    config = tiny_config(task)
    run_experiment(config, [0, 1, 2], tmp_path / "local", workers=1)
    run_experiment(config, [0, 1, 2], tmp_path / "ray", cluster=ray_cluster)
    assert_same_runs(tmp_path / "local", tmp_path / "ray", [0, 1, 2])
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["seeds"] == [0, 1, 2] and sum(map(len, summary["provenance"]["seeds_run_at"].values())) == 3


def crash_once_on(seed_to_kill, marker):
    """A task function whose worker process dies (os._exit: no exception, no result) the first time it runs
    ``seed_to_kill``; the marker file makes the retry run normally."""
    def run(config, seed, progress=None):
        if seed == seed_to_kill and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return run_seed(config, seed, progress)
    return run


def test_a_dead_worker_is_retried_and_its_seed_kept_once(tmp_path, ray_cluster, monkeypatch, capsys):
    config = tiny_config("minigolf")
    marker = tmp_path / "worker-died"
    monkeypatch.setattr(ray_cluster, "seed_fn", crash_once_on(1, str(marker)))
    run_experiment(config, [0, 1, 2], tmp_path / "ray", cluster=ray_cluster)
    assert marker.is_file()  # the worker running seed 1 did die
    finished = [line for line in capsys.readouterr().out.splitlines() if " done (" in line]
    assert sorted(int(line.split()[1]) for line in finished) == [0, 1, 2]  # each seed kept exactly once
    run_experiment(config, [0, 1, 2], tmp_path / "local", workers=1)
    assert_same_runs(tmp_path / "local", tmp_path / "ray", [0, 1, 2])


def test_a_local_run_cut_short_is_completed_on_ray(tmp_path, ray_cluster):
    config = tiny_config("minigolf")
    run_experiment(config, [0], tmp_path / "resumed", workers=1)  # the run of seeds 0..1 stopped after seed 0
    kept = (tmp_path / "resumed" / "seeds" / "seed0.json").read_bytes()
    run_experiment(config, [0, 1], tmp_path / "resumed", resume=True, cluster=ray_cluster)
    assert (tmp_path / "resumed" / "seeds" / "seed0.json").read_bytes() == kept  # loaded, not run again
    run_experiment(config, [0, 1], tmp_path / "whole", workers=1)
    assert_same_runs(tmp_path / "whole", tmp_path / "resumed", [0, 1])


def test_the_cli_runs_on_the_ray_session(tmp_path, ray_cluster, capsys):
    args = ["--seeds", "2", "--iterations", "2", "--set", "batch.episodes=30", "--cluster", "ray"]
    assert main(["run", "minigolf", "--algo", "dpo", "--out", str(tmp_path / "run"), *args]) == 0
    assert main(["sweep", "minigolf", "--grids", "12", "--out", str(tmp_path / "sweep"), *args]) == 0
    out = capsys.readouterr().out
    assert "Ray (" in out and out.count(" done (") == 4
    assert (tmp_path / "sweep" / "dpo-12" / "summary.json").is_file()
    assert ray_cluster.ray.is_initialized()  # the commands used the module's session and left it up


def test_without_ray_the_cluster_option_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ValueError, match=r"pip install '\.\[cluster\]'"):
        cluster_module._import_ray()
    args = ["run", "minigolf", "--algo", "dpo", "--out", str(tmp_path), "--cluster", "ray"]
    assert main(args) == 2
    assert "needs Ray" in capsys.readouterr().err
    assert not (tmp_path / "seeds").exists()


def test_ray_options_without_the_ray_cluster_are_refused(tmp_path, capsys):
    assert main(["run", "minigolf", "--algo", "dpo", "--out", str(tmp_path), "--ray-cpus", "2"]) == 2
    assert "--cluster ray" in capsys.readouterr().err
    assert main(["run", "minigolf", "--algo", "dpo", "--out", str(tmp_path), "--cluster", "ray",
                 "--ray-address", "auto", "--ray-cpus", "2"]) == 2
    assert "own CPUs" in capsys.readouterr().err
