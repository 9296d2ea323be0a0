"""The model phase against its previous implementation, same batch, same run: the delta and interval
models' pair enumeration for one-dimensional states, and the MLE's cvxpy-compiled problems."""
from __future__ import annotations

import time

import numpy as np

from ..core import sorted_counts, sorted_intervals
from ..core.interval_model import build_interval_mdp
from ..core.mle_model import solve_mle
from ..core.point_models import delta_next, successor_counts
from ..core.transition_models import fictitious_next
from ..experiments.setups import make_dpo


def median_seconds(fn, repeats: int) -> tuple[float, float, object]:
    """(median wall seconds, median CPU seconds of this process, the last result)."""
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - w), cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu)), result


def compare(config: dict, setup, batch, repeats: int) -> dict | None:
    """Timings of today's and the previous model phase on ``batch`` and whether their outputs agree;
    None when the task's model has no previous implementation to compare with."""
    dpo = make_dpo(config, setup)
    dpo.grid.fit(batch.states)
    model, task = dpo.config.model, setup.task_model
    if model.name == "delta" and sorted_counts.applies(batch, task):
        runs = {name: median_seconds(lambda e=e: successor_counts(batch, dpo.grid, task, delta_next,
                                                                   enumerate_pairs=e), repeats)
                for name, e in (("sorted", False), ("pairs", True))}
        now, before = runs["sorted"][2], runs["pairs"][2]
        same = all(np.array_equal(a, b) for a, b in zip(now[1:4], before[1:4]))
        rewards = "none" if now[4] is None else ("bit-identical" if np.array_equal(now[4], before[4]) else
                                                 f"max |Δ| {np.abs(now[4] - before[4]).max():.1e}")
        return {"what": "successor counts", "now": "sorted", "before": "pairs",
                "seconds": {k: v[:2] for k, v in runs.items()},
                "agreement": f"counts {'identical' if same else 'DIFFER'}, reward sums {rewards}"}
    if model.name == "interval" and sorted_intervals.applies(batch, task, model.lipschitz):
        runs = {name: median_seconds(lambda e=e: build_interval_mdp(batch, dpo.grid, task, model.lipschitz,
                                                                     enumerate_pairs=e), repeats)
                for name, e in (("sorted", False), ("pairs", True))}
        now, before = runs["sorted"][2], runs["pairs"][2]
        same = all(np.array_equal(getattr(now, k), getattr(before, k))
                   for k in ("rows", "cols", "prob_low", "prob_high"))
        rewards = "bit-identical" if np.array_equal(now.reward, before.reward) else \
            f"max |Δ| {np.abs(now.reward - before.reward).max():.1e}"
        return {"what": "interval bounds", "now": "sorted", "before": "pairs",
                "seconds": {k: v[:2] for k, v in runs.items()},
                "agreement": f"bounds {'identical' if same else 'DIFFER'}, rewards {rewards}"}
    if model.name == "mle":
        index, rows, outcomes, counts, _, _ = successor_counts(batch, dpo.grid, task, fictitious_next(model, batch),
                                                               by_grid_cell=True)
        runs = {s: median_seconds(lambda s=s: solve_mle(index.sample_cell, batch.actions, rows, outcomes, counts,
                                                        dpo.grid.bins, model.lipschitz_per_dim, solver=s), repeats)
                for s in ("clarabel", "cvxpy")}
        now, before = runs["clarabel"][2], runs["cvxpy"][2]
        dense = []
        for sol in (now, before):
            dense.append(np.zeros((len(batch), int(np.prod(dpo.grid.bins)))))
            dense[-1][sol.rows, sol.outcomes] = sol.prob
        counts_now = {k: getattr(now.report, k) for k in ("failed_cells", "inaccurate_cells", "problems")}
        counts_before = {k: getattr(before.report, k) for k in counts_now}
        difference = float(np.abs(dense[0] - dense[1]).max())
        return {"what": "MLE solve", "now": "clarabel", "before": "cvxpy",
                "seconds": {k: v[:2] for k, v in runs.items()}, "max_row_difference": difference,
                "phases_cpu": {k: v for k, v in now.report.seconds.items() if k.startswith("solve.")},
                "iterations": now.report.iterations,
                "agreement": f"max |Δ row entry| {difference:.1e}; direct {counts_now}, cvxpy {counts_before}"}
    return None
