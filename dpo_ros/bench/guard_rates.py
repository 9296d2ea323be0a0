"""The incumbent guard's measured rates: a toy with the real Guard, then real robot batches.

Toy (``toy_run``): every θ has a true value; a candidate derived from θ is worth θ's value plus ``gain``;
a batch of θ is 10 episodes drawn around its value with the robot's per-episode spread (a batch mean
varies by ≈ 0.2). Robot (``robot_rates``): real batches (World, 10 × 200 steps) of θ0 at offset 0 labelled
as the candidates the guard asks for (every promotion is false, every rejection a false rollback), and the
compass columns rotated a further 30° as a planted harmful candidate.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..adaptation import Guard, GuardConfig
from ..experiments.config import resolve_config
from ..experiments.references import compass_corrected_theta
from ..experiments.setups import task_setup

EPISODE_SD = 0.63  # per-episode spread of the robot's returns: a 10-episode batch mean varies by ≈ 0.2


@dataclass(frozen=True)
class ToyRun:
    drift: float  # the final incumbent's true value minus θ0's
    worst_drift: float  # the lowest true value any incumbent of the run had, minus θ0's
    ran: np.ndarray  # the true value of the θ that ran each batch, minus θ0's
    shortfall: np.ndarray  # the incumbent's true value minus the θ's that ran each batch (0 for its own)
    counts: dict  # the guard's counts

    def trial_losses(self) -> np.ndarray:
        """Each trial's true cumulative loss against the incumbent: the sum of the shortfall over its batches (a
        trial is a stretch of batches with a shortfall; one of the incumbent's separates any two, and a θ worth
        exactly the incumbent's value, costing nothing, splits a stretch without changing the sums)."""
        on_trial = self.shortfall != 0.0
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on_trial.astype(int), [0]])))
        sums = np.concatenate([[0.0], np.cumsum(self.shortfall)])
        return sums[edges[1::2]] - sums[edges[0::2]]


def toy_run(config: GuardConfig, gain: Callable[[np.random.Generator], float], seed: int, batches: int = 100,
            episodes: int = 10) -> ToyRun:
    """Drive the real Guard as the adaptation loop does; θ is a one-element label, its true value a table."""
    rng = np.random.default_rng(seed)
    guard, value, theta = Guard(config), {0.0: 0.0}, np.zeros(1)
    ran, shortfall, worst = [], [], 0.0
    for _ in range(batches):
        ran.append(value[theta[0]])
        incumbent = theta if guard.incumbent is None else guard.incumbent
        shortfall.append(value[incumbent[0]] - value[theta[0]] if theta[0] != incumbent[0] else 0.0)
        verdict = guard.observe(theta, rng.normal(value[theta[0]], EPISODE_SD, episodes))
        theta = verdict.theta
        if verdict.action == "derive":
            theta = np.array([float(len(value))])
            value[theta[0]] = value[verdict.theta[0]] + gain(rng)
            guard.deploy(theta)
        worst = min(worst, value[guard.incumbent[0]])
    return ToyRun(value[guard.incumbent[0]], worst, np.array(ran), np.array(shortfall), dict(guard.counts))


def toy_rates(config: GuardConfig, gain, seeds=range(300), batches: int = 100) -> dict:
    runs = [toy_run(config, gain, seed, batches) for seed in seeds]
    total = {k: sum(r.counts[k] for r in runs) for k in runs[0].counts}
    per_candidate = max(total["candidates"], 1)
    drift = np.array([r.drift for r in runs])
    losses = np.concatenate([r.trial_losses() for r in runs])
    return {"candidates_per_run": total["candidates"] / len(runs),
            "promoted_per_candidate": total["confirmed"] / per_candidate,
            "rejected_per_candidate": total["rollbacks"] / per_candidate,
            "drift_mean": float(drift.mean()), "worst_drift": float(min(r.worst_drift for r in runs)),
            "runs_below_-0.05": float(np.mean(drift < -0.05)),
            "last10_mean": float(np.mean([r.ran[-10:].mean() for r in runs])),
            "worst_trial_loss": float(losses.max()) if len(losses) else 0.0,
            "trial_loss_mean": float(losses.mean()) if len(losses) else 0.0}


def _batches(config: dict, seed: int, theta: np.ndarray):
    setup = task_setup(config, seed)
    while True:
        rollout = setup.collect(lambda s, e: setup.policy.act(theta, s), None)
        yield setup.returns(rollout)


def robot_rates(seeds, iterations: int, guard: GuardConfig) -> dict:
    """Offset 0, θ0 runs every batch whatever the guard asks for: every confirmed promotion is a false
    promotion, every rejection a false rollback (rates per candidate)."""
    config = resolve_config("robot-adaptation", "dpo", ["env.compass_offset_deg=0"])
    theta0 = task_setup(config, 0).theta0
    total = {}
    for seed in seeds:
        g, theta, label = Guard(guard), theta0, 0
        for _, returns in zip(range(iterations), _batches(config, seed, theta0)):
            verdict = g.observe(theta, returns)
            theta = verdict.theta
            if verdict.action == "derive":
                label += 1
                theta = theta0 + label  # a new candidate's label; θ0 runs it
                g.deploy(theta)
        for k, v in g.counts.items():
            total[k] = total.get(k, 0) + v
    return total


def detection_batches(seeds, guard: GuardConfig, offset: float = 20.0, extra_deg: float = 30.0, limit: int = 20):
    """θ0 on the faulty robot until the guard asks for a candidate, then θ0 with its compass columns rotated a
    further ``extra_deg`` as that candidate: its batches until the guard rejects it (``limit`` + 1: not)."""
    config = resolve_config("robot-adaptation", "dpo", [f"env.compass_offset_deg={offset}"])
    out = []
    for seed in seeds:
        setup = task_setup(config, seed)
        harmful = compass_corrected_theta(setup.theta0, -extra_deg)
        g = Guard(guard)
        for returns in _batches(config, seed, setup.theta0):
            if g.observe(setup.theta0, returns).action == "derive":
                break
        g.deploy(harmful)
        found = limit + 1
        for k, returns in zip(range(1, limit + 1), _batches(config, seed, harmful)):
            if g.observe(harmful, returns).decision == "rollback":
                found = k
                break
        out.append(found)
    return out


TOY_GAINS = {"each candidate 0.01 worse": lambda rng: -0.01, "neutral candidates": lambda rng: 0.0,
             "each candidate 0.05 worse": lambda rng: -0.05, "each candidate 0.3 better": lambda rng: 0.3}


def run(seeds=range(100, 104), iterations: int = 100) -> None:
    guard = GuardConfig(**resolve_config("robot-adaptation", "dpo")["guard"])
    for name, gain in TOY_GAINS.items():
        r = toy_rates(guard, gain)
        print(f"guard toy, {name} (300 seeds × 100 batches): {r['candidates_per_run']:.1f} candidates per run, "
              f"promoted {r['promoted_per_candidate']:.3f} and rejected {r['rejected_per_candidate']:.3f} per "
              f"candidate; incumbent drift mean {r['drift_mean']:+.3f}, worst {r['worst_drift']:+.3f}, "
              f"{r['runs_below_-0.05'] * 100:.1f} % of runs below −0.05; last 10 batches {r['last10_mean']:+.3f}; "
              f"a trial's cumulative loss against the incumbent: mean {r['trial_loss_mean']:.3f}, worst "
              f"{r['worst_trial_loss']:.3f}",
              flush=True)
    total = robot_rates(seeds, iterations, guard)
    per = max(total["candidates"], 1)
    print(f"guard, robot offset 0, θ0 under every label ({iterations} batches, seeds {list(seeds)}): "
          f"{total['candidates']} candidates, false promotions {total['confirmed']} ({total['confirmed'] / per:.3f} "
          f"per candidate), false rollbacks {total['rollbacks']} ({total['rollbacks'] / per:.3f}), "
          f"expired {total['expired']}", flush=True)
    found = detection_batches(seeds, guard)
    print(f"guard, 20° fault, a candidate with the compass columns rotated a further 30°: rejected after {found} "
          f"of its batches (median {np.median(found):g})", flush=True)
