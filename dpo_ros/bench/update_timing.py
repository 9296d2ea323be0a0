"""Median DPO.update time per phase on recorded batches, against a same-size numpy yardstick and, for the
model phase and the projection, the previous implementations (model_baselines.py, projection_baseline.py)."""
from __future__ import annotations

import os
import resource
import time

import numpy as np

from ..experiments.agents import DPOAgent
from ..experiments.config import resolve_config
from ..experiments.runner import seed_streams
from ..experiments.setups import make_dpo, task_setup
from . import model_baselines, projection_baseline


def recorded_batches(task: str, warmup_updates: int, seed: int = 0, overrides: tuple = ()):
    """The batch of the initial policy and the batch after ``warmup_updates`` DPO updates."""
    config = resolve_config(task, "dpo", list(overrides))
    setup = task_setup(config, seed)
    agent = DPOAgent(config, setup)
    env_rng, algo_rng = seed_streams(seed)
    batches = {}
    for it in range(warmup_updates + 1):
        ro = setup.collect(agent.behaviour(algo_rng, setup.episodes), env_rng)
        if it in (0, warmup_updates):
            batches[f"iteration {it}"] = (ro.to_batch(), agent.theta.copy())
        agent.learn(ro)
    return config, setup, batches


def time_update(config, setup, batch, theta, repeats: int) -> dict:
    phases, reports = [], None
    for _ in range(repeats):
        dpo = make_dpo(config, setup)
        dpo.theta = theta.copy()
        cpu = time.process_time()
        _, reports = dpo.update(batch)
        # CPU seconds of this process next to the wall-clock phases: on a shared machine they differ.
        phases.append({**reports.seconds, "total_cpu": time.process_time() - cpu})
    median = {k: float(np.median([p[k] for p in phases])) for k in phases[0]}
    yardstick = _argsort_seconds(reports.n_fictitious, repeats)
    return {"samples": len(batch), "cells": reports.n_cells, "fictitious": reports.n_fictitious,
            "median_ms": {k: v * 1000 for k, v in median.items()}, "argsort_same_size_ms": yardstick * 1000,
            "ratio_to_argsort": median["total"] / yardstick}


def _argsort_seconds(n: int, repeats: int) -> float:
    values = np.sin(np.arange(max(n, 1), dtype=np.float64))  # deterministic, unsorted
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        np.argsort(values)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


# Per task, the preset each recorded batch is also timed with (same batch, same run): the robot's
# previous default, the thesis settings.
COMPARED_PRESET = {"robot-adaptation": "dpo-thesis"}
# The thesis authors' update times (davide1096/potion, future_master 050933f, update phase only), timed on
# one idle 2-core machine on 2026-12-17 beside ours (issue 24): (task, model, L_Δ) → {recorded batch: ms}.
AUTHORS_MS = {("minigolf", "delta", 0.0): {"iteration 0": 572.0, "iteration 20": 279.0},
              ("minigolf", "interval", 0.3): {"iteration 0": 20_900.0}}
# Ours at 2d899b2 in the same side-by-side timing (issue 24), wall ms on the idle machine.
OURS_2D899B2_MS = {("minigolf", "delta", 0.0): {"iteration 0": 17.6, "iteration 20": 8.5},
                   ("minigolf", "interval", 0.3): {"iteration 0": 3_110.0}}


def authors_reference(config: dict, batch_name: str, table: dict = AUTHORS_MS):
    """The recorded figure (``table``: the authors' or ours at 2d899b2) for this task, model and recorded
    batch, or None."""
    dpo = config["dpo"]
    lipschitz = float(dpo.get("lipschitz", 0.0)) if dpo["model"] == "interval" else 0.0
    return table.get((config["task"], dpo["model"], lipschitz), {}).get(batch_name)


def run(task: str, repeats: int = 7, warmup_updates: int = 20, overrides: tuple = ()) -> dict:
    config, setup, batches = recorded_batches(task, warmup_updates, overrides=overrides)
    against = COMPARED_PRESET.get(task)
    parallel = _parallel_solver_config(config)
    results = {}
    for name, (batch, theta) in batches.items():
        r = time_update(config, setup, batch, theta, repeats)
        results[name] = r
        phases = "  ".join(f"{k} {v:7.2f}" for k, v in r["median_ms"].items())
        print(f"{task} {name}: {r['samples']} samples, {r['cells']} cells, {r['fictitious']} fictitious samples | "
              f"median ms: {phases} | numpy argsort of the same size {r['argsort_same_size_ms']:.2f} ms "
              f"(update / argsort = {r['ratio_to_argsort']:.1f}) | process peak RSS so far {_peak_rss_gb():.2f} GB",
              flush=True)
        reference, before = authors_reference(config, name), authors_reference(config, name, OURS_2D899B2_MS)
        if reference is not None:
            r["authors_ms"] = reference
            wall, cpu = r["median_ms"]["total"], r["median_ms"]["total_cpu"]
            print(f"{task} {name}, against the recorded idle-machine updates of issue 24, the authors' "
                  f"{reference:.0f} ms and ours at 2d899b2 {before:.1f} ms: now {wall:.2f} ms wall "
                  f"(×{reference / wall:.1f} the authors', ×{before / wall:.2f} 2d899b2's), {cpu:.2f} ms CPU "
                  f"(×{reference / cpu:.1f}, ×{before / cpu:.2f}); a loaded machine inflates both", flush=True)
        baseline = model_baselines.compare(config, setup, batch, repeats)
        if baseline is not None:
            r["model_baseline"] = baseline
            (now_wall, now_cpu), (before_wall, before_cpu) = (baseline["seconds"][baseline[k]] for k in ("now", "before"))
            print(f"{task} {name}, {baseline['what']}: {baseline['now']} {now_wall * 1000:.2f} ms wall "
                  f"({now_cpu * 1000:.2f} CPU) vs the previous {baseline['before']} {before_wall * 1000:.2f} ms "
                  f"({before_cpu * 1000:.2f} CPU), ×{before_cpu / now_cpu:.2f} CPU, same run | {baseline['agreement']}",
                  flush=True)
            if "phases_cpu" in baseline:
                phases = "  ".join(f"{k.removeprefix('solve.').removesuffix('_cpu')} {v * 1000:.0f}"
                                   for k, v in baseline["phases_cpu"].items())
                print(f"{task} {name}, MLE solve, CPU ms of its phases summed over problems: {phases} "
                      f"({baseline['iterations']} Clarabel iterations)", flush=True)
        proj = projection_baseline.compare(config, setup, batch, theta, repeats)
        r["projection_baseline"] = proj
        (now_wall, now_cpu), (adam_wall, adam_cpu) = proj["seconds"]["exact"], proj["seconds"]["adam"]
        print(f"{task} {name}, projection: exact {now_wall * 1000:.2f} ms wall ({now_cpu * 1000:.2f} CPU, "
              f"{proj['pieces']} pieces) vs the previous Adam {adam_wall * 1000:.2f} ms ({adam_cpu * 1000:.2f} CPU), "
              f"×{adam_cpu / now_cpu:.2f} CPU, same run | loss exact {proj['loss']['exact']:.9f}, "
              f"Adam {proj['loss']['adam']:.9f} (exact − Adam {proj['loss']['exact'] - proj['loss']['adam']:.1e})",
              flush=True)
        if against is not None:
            other = time_update(resolve_config(task, against, list(overrides)), setup, batch, theta, repeats)
            r[against] = other
            print(f"{task} {name}, the same batch with {against}: total {other['median_ms']['total']:.2f} ms "
                  f"({other['cells']} cells, {other['fictitious']} fictitious samples) — the default takes "
                  f"{r['median_ms']['total'] / other['median_ms']['total']:.2f}× its time, same run", flush=True)
        if parallel is not None:
            time_update(parallel, setup, batch, theta, 1)  # untimed: starts the solver's worker processes
            p = time_update(parallel, setup, batch, theta, repeats)
            r["parallel_solver"] = p
            w, one, many = parallel["dpo"]["solver_workers"], r["median_ms"], p["median_ms"]
            print(f"{task} {name}, MLE solved by {w} processes: total {many['total']:.2f} ms, solve "
                  f"{many['model.solve']:.2f} ms — {one['total'] / many['total']:.2f}× the one-process update "
                  f"({one['model.solve'] / many['model.solve']:.2f}× its solve), same run", flush=True)
    return results


def _parallel_solver_config(config: dict):
    """The config with one solver process per core, if the task's model is the MLE and there are cores
    to spare; None otherwise."""
    cores = len(os.sched_getaffinity(0))
    if config["dpo"]["model"] != "mle" or cores < 2 or config["dpo"].get("solver_workers", 1) != 1:
        return None
    return {**config, "dpo": {**config["dpo"], "solver_workers": cores}}


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kilobytes on Linux
