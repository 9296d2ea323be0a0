"""The guard on the robot itself: false rollbacks of a policy that never changes, and how fast a planted harmful
policy is rolled back. Batches are real (World, 10 × 200 steps); only the θ labels the guard sees are planted."""
from __future__ import annotations

import numpy as np

from ..adaptation import Guard, GuardConfig
from ..experiments.config import resolve_config
from ..experiments.references import compass_corrected_theta
from ..experiments.setups import task_setup


def _batches(config: dict, seed: int, theta: np.ndarray, n: int):
    setup = task_setup(config, seed)
    for _ in range(n):
        rollout = setup.collect(lambda s, e: setup.policy.act(theta, s), None)
        yield setup.returns(rollout)


def false_rollbacks(seeds, iterations: int, guard: GuardConfig) -> list[int]:
    """Offset 0, θ0 throughout, every batch labelled as a new θ: every rollback is a false alarm."""
    config = resolve_config("robot-adaptation", "dpo", ["env.compass_offset_deg=0"])
    theta0 = task_setup(config, 0).theta0
    counts = []
    for seed in seeds:
        g = Guard(guard)
        counts.append(sum(g.observe(theta0 + (i > 0) * i, returns).action == "rollback"
                          for i, returns in enumerate(_batches(config, seed, theta0, iterations))))
    return counts


def detection_batches(seeds, guard: GuardConfig, offset: float = 20.0, extra_deg: float = 30.0, limit: int = 20):
    """θ0 on the faulty robot for one batch, then θ0 with its compass columns rotated a further ``extra_deg``:
    the number of harmful batches until the guard rolls back (``limit`` + 1: not within ``limit``)."""
    config = resolve_config("robot-adaptation", "dpo", [f"env.compass_offset_deg={offset}"])
    out = []
    for seed in seeds:
        setup = task_setup(config, seed)
        harmful = compass_corrected_theta(setup.theta0, -extra_deg)
        g = Guard(guard)
        batches = _batches(config, seed, setup.theta0, 1)
        g.observe(setup.theta0, next(batches))
        setup_h = task_setup(config, seed)
        found = limit + 1
        for k in range(1, limit + 1):
            rollout = setup_h.collect(lambda s, e: setup_h.policy.act(harmful, s), None)
            if g.observe(harmful, setup_h.returns(rollout)).action == "rollback":
                found = k
                break
        out.append(found)
    return out


def run(seeds=range(100, 104), iterations: int = 100) -> None:
    guard = GuardConfig(**{k: v for k, v in resolve_config("robot-adaptation", "dpo")["guard"].items()})
    counts = false_rollbacks(seeds, iterations, guard)
    print(f"guard, offset 0, θ0 throughout ({iterations} batches, seeds {list(seeds)}): false rollbacks per run "
          f"{counts} — {np.mean(counts):.2f} per {iterations} batches", flush=True)
    found = detection_batches(seeds, guard)
    print(f"guard, 20° fault, compass columns rotated a further 30° from batch 2 on: rolled back after {found} "
          f"harmful batches (median {np.median(found):g})", flush=True)
