"""Run an experiment: seeds in parallel processes, one summary.json per run directory."""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Optional

import numpy as np

from ..adaptation import step_records
from ..learning.summary import excitation_totals, summarise, write_json_atomic  # noqa: F401 (the runner's names)
from .agents import make_agent
from .provenance import stamp
from .setups import task_setup


def seed_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Environment and algorithm randomness, independent; the environment stream is shared by algorithms."""
    env_seq, algo_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(env_seq), np.random.default_rng(algo_seq)


def run_seed(config: dict, seed: int, progress=None) -> dict:
    setup = task_setup(config, seed)
    agent = make_agent(config, setup)
    env_rng, algo_rng = seed_streams(seed)
    curves = {"return": [], "return_se": [], "failures": [], "update_seconds": [], "sample_seconds": [],
              "random_actions": [], "model_failed_cells": [], "model_inaccurate_cells": []}
    guard_log = []  # the adaptation loop's decisions (DPO only): rollbacks, holds, refused updates, promotions
    calibration = []  # per DPO update: what the δ-MDP predicted for the batch's θ and for θ'
    thetas = [agent.theta.tolist()]
    visits = {}
    dims = config.get("report", {}).get("visitation_dims")
    for iteration in range(config["iterations"]):
        start = time.perf_counter()
        ro = setup.collect(agent.behaviour(algo_rng, setup.episodes), env_rng)
        curves["random_actions"].append(int(agent.random_actions(ro)))  # against the θ that collected ro
        sampled = time.perf_counter()
        agent.learn(ro)
        learned = time.perf_counter()
        returns = setup.returns(ro)
        curves["return"].append(float(np.mean(returns)))
        curves["return_se"].append(float(np.std(returns, ddof=1) / np.sqrt(len(returns))) if len(returns) > 1
                                   else 0.0)
        curves["failures"].append(int(ro.failed.sum()))
        curves["sample_seconds"].append(sampled - start)
        curves["update_seconds"].append(learned - sampled)
        curves["model_failed_cells"].append(getattr(agent, "model_failed_cells", 0))
        curves["model_inaccurate_cells"].append(getattr(agent, "model_inaccurate_cells", 0))
        thetas.append(agent.theta.tolist())
        if getattr(agent, "last_step", None) is not None:
            entry, calibrated = step_records(iteration, agent.last_step)
            guard_log += [entry] if entry else []
            calibration += [calibrated] if calibrated else []
        if dims and hasattr(agent, "visitation") and iteration in (0, config["iterations"] - 1):
            visits["first" if iteration == 0 else "last"] = agent.visitation(ro, dims).tolist()
        if progress is not None:
            progress.put((seed, iteration, curves["return"][-1], curves["failures"][-1], learned - sampled))
    references = setup.references() if setup.references is not None else {}
    excitation = getattr(getattr(agent, "loop", None), "excitation", None)
    result = {"seed": seed, "curves": curves, "thetas": thetas, "visitation": visits, "references": references,
              "guard": guard_log, "calibration": calibration,
              "excitation": None if excitation is None else excitation.counts()}
    guard = getattr(getattr(agent, "loop", None), "guard", None)
    if guard is not None:  # the run ended on the guard's incumbent: its evidence, and its return measured afresh
        measured = setup.evaluate(guard.incumbent) if setup.evaluate is not None else {}
        result["incumbent"] = {**guard.incumbent_summary(), **measured}
    return result


def _print_progress(msg, iterations: int, log_every: int) -> None:
    seed, it, ret, fails, upd = msg
    if (it + 1) % log_every == 0 or it + 1 == iterations:
        print(f"seed {seed:>2} iter {it + 1:>4}/{iterations}  return {ret:9.3f}  failures {fails:4d}  "
              f"update {upd * 1000:8.1f} ms", flush=True)


def seed_result_path(out: Path, seed: int) -> Path:
    return out / "seeds" / f"seed{seed}.json"


def load_seed_files(config: dict, seeds: list[int], out: Path) -> dict[int, dict]:
    """The seed files of an earlier run into ``out`` (config, result and, since they were recorded, the commit
    and date it ran at); a seed run with another config is an error."""
    done = {}
    for seed in seeds:
        path = seed_result_path(out, seed)
        if path.is_file():
            stored = json.loads(path.read_text())
            if stored["config"] != json.loads(json.dumps(config)):
                raise ValueError(f"{path} was run with a different config; resume with the same settings "
                                 f"or choose another --out")
            done[seed] = stored
    return done


def load_seed_results(config: dict, seeds: list[int], out: Path) -> dict[int, dict]:
    """Finished seeds' results of an earlier run into ``out``."""
    return {seed: stored["result"] for seed, stored in load_seed_files(config, seeds, out).items()}


def seeds_by_commit(stored: dict[int, dict]) -> dict[str, list[int]]:
    """Which commit ran which seed (``unknown``: a seed file from before the commit was recorded)."""
    by_commit: dict[str, list[int]] = {}
    for seed, entry in sorted(stored.items()):
        by_commit.setdefault(entry.get("commit", "unknown"), []).append(seed)
    return by_commit


def run_experiment(config: dict, seeds: list[int], out: Path, workers: Optional[int] = None,
                   log_every: Optional[int] = None, resume: bool = False, cluster=None) -> dict:
    """Run every seed, keep each one's result under ``out/seeds`` as it finishes, then summarise.

    With ``resume`` the seeds already kept there are loaded instead of run again. ``cluster`` (a
    ``cluster.RayCluster`` session) runs the seeds as its tasks instead of local processes.
    """
    out.mkdir(parents=True, exist_ok=True)
    iterations = config["iterations"]
    stored = load_seed_files(config, seeds, out) if resume else {}
    done = {seed: entry["result"] for seed, entry in stored.items()}
    todo = [s for s in seeds if s not in done]
    log_every = log_every or (1 if iterations * len(seeds) <= 1000 else max(1, iterations // 50))
    workers = max(1, min(len(todo), workers or os.cpu_count() or 1))
    solver_workers = config.get("dpo", {}).get("solver_workers", 1)
    if cluster is None and workers > 1 and solver_workers > 1:
        # Both would share the same cores, and a seed process cannot host the solver's own pool.
        raise ValueError(f"dpo.solver_workers={solver_workers} needs the seeds run one at a time: "
                         f"pass --workers 1 (or leave dpo.solver_workers at 1 for {workers} seed processes)")
    kept = f", {len(done)} seed(s) kept from an earlier run" if done else ""
    where = cluster.describe() if cluster is not None else f"{workers} worker process(es)"
    print(f"{config['task']} / {config['algo']}: seeds {seeds[0]}..{seeds[-1]}, {iterations} iterations, "
          f"{where}{kept} -> {out}", flush=True)
    produced = stamp()

    def keep(result: dict) -> None:
        path = seed_result_path(out, result["seed"])
        path.parent.mkdir(exist_ok=True)
        write_json_atomic(path, {"config": config, "result": result, **produced})
        write_json_atomic(out / f"thetas_seed{result['seed']}.json", result["thetas"])
        done[result["seed"]] = result
        stored[result["seed"]] = produced

    if not todo:
        pass
    elif cluster is not None:
        cluster.run_seeds(config, todo, keep)
    elif workers == 1:
        progress = _DirectPrinter(iterations, log_every)
        for s in todo:
            keep(run_seed(config, s, progress))
    else:
        _run_parallel(config, todo, workers, iterations, log_every, keep)
    results = [done[s] for s in seeds]
    for r in results:  # again for seeds kept by an earlier run
        write_json_atomic(out / f"thetas_seed{r['seed']}.json", r["thetas"])
    summary = summarise(config, results)
    # The summary's own commit and date, and which commit ran each seed (a resumed run may mix them).
    summary["provenance"] = {**produced, "seeds_run_at": seeds_by_commit(stored)}
    write_json_atomic(out / "summary.json", summary)
    s = summary["summary"]
    print(f"done: mean return over iterations {s['return_mean_over_iterations']:.3f}, final {s['return_final']:.3f},"
          f" failures {s['failures_total']}, random actions {s['random_actions']} -> {out / 'summary.json'}",
          flush=True)
    return summary


class _DirectPrinter:
    def __init__(self, iterations, log_every):
        self.args = (iterations, log_every)

    def put(self, msg):
        _print_progress(msg, *self.args)


def _run_parallel(config, seeds, workers, iterations, log_every, keep) -> None:
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        progress = manager.Queue()
        pending = {pool.submit(run_seed, config, s, progress) for s in seeds}
        while pending:
            try:
                _print_progress(progress.get(timeout=0.2), iterations, log_every)
            except queue.Empty:
                pass
            for future in [f for f in pending if f.done()]:
                pending.discard(future)
                keep(future.result())
        while not progress.empty():
            _print_progress(progress.get(), iterations, log_every)
