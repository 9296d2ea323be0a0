"""The update benchmark times the batches it says, with the config overrides it is given."""
import pytest

from dpo_ros.bench.update_timing import run


def test_update_bench_applies_overrides_and_reports_both_batches():
    coarse = run("minigolf", repeats=1, warmup_updates=1, overrides=["grid.bins=[2]", "batch.episodes=30"])
    assert set(coarse) == {"iteration 0", "iteration 1"}
    for r in coarse.values():
        assert r["cells"] <= 2  # the override reached the grid: the default has 12 bins
        assert r["median_ms"]["total"] > 0 and r["ratio_to_argsort"] > 0
        # Σ k² over cells of at most 2 cells: at least half the square of the batch size
        assert r["fictitious"] >= r["samples"] ** 2 / 2


def test_update_bench_rejects_an_unknown_override():
    with pytest.raises((KeyError, ValueError)):
        run("minigolf", repeats=1, warmup_updates=1, overrides=["grid.nonexistent=3"])


def test_parallel_solver_comparison_only_for_the_mle_model(monkeypatch):
    from dpo_ros.bench import update_timing
    from dpo_ros.experiments.config import resolve_config

    monkeypatch.setattr(update_timing.os, "sched_getaffinity", lambda pid: {0, 1, 2})
    parallel = update_timing._parallel_solver_config(resolve_config("double-integrator", "dpo"))
    assert parallel["dpo"]["solver_workers"] == 3 and parallel["dpo"]["model"] == "mle"
    assert update_timing._parallel_solver_config(resolve_config("minigolf", "dpo")) is None
    monkeypatch.setattr(update_timing.os, "sched_getaffinity", lambda pid: {0})
    assert update_timing._parallel_solver_config(resolve_config("double-integrator", "dpo")) is None


def test_update_bench_compares_the_model_phase_with_its_previous_implementation(monkeypatch):
    from dpo_ros.bench import update_timing

    golf = run("minigolf", repeats=1, warmup_updates=1, overrides=["batch.episodes=30"])
    for r in golf.values():
        assert r["model_baseline"]["now"] == "sorted" and r["model_baseline"]["before"] == "pairs"
        assert r["model_baseline"]["agreement"] == "counts identical, reward sums bit-identical"
    assert golf["iteration 0"]["authors_ms"] == 572.0 and "authors_ms" not in golf["iteration 1"]
    interval = run("minigolf", repeats=1, warmup_updates=1,
                   overrides=["batch.episodes=30", "dpo.model=interval", "dpo.lipschitz=0.3"])
    for r in interval.values():
        assert (r["model_baseline"]["what"], r["model_baseline"]["now"]) == ("interval bounds", "sorted")
        assert r["model_baseline"]["agreement"] == "bounds identical, rewards bit-identical"
    assert interval["iteration 0"]["authors_ms"] == 20_900.0
    monkeypatch.setattr(update_timing.os, "sched_getaffinity", lambda pid: {0})  # no parallel-solver run
    mle = run("double-integrator", repeats=1, warmup_updates=0, overrides=["batch.episodes=20", "grid.bins=[3,3]"])
    baseline = mle["iteration 0"]["model_baseline"]
    assert (baseline["now"], baseline["before"]) == ("clarabel", "cvxpy")
    assert set(baseline["seconds"]) == {"clarabel", "cvxpy"} and baseline["max_row_difference"] <= 1e-6
    assert set(baseline["phases_cpu"]) == {f"solve.{k}_cpu" for k in ("assembly", "clarabel_setup", "clarabel_iterations")}
    assert baseline["iterations"] > 0
    for r in mle.values():  # the projection against Adam, on the same targets
        assert r["projection_baseline"]["loss"]["exact"] <= r["projection_baseline"]["loss"]["adam"] + 1e-12
