"""The projection against its previous minimiser (Adam, bench/adam_projection.py) and against itself
recomputing every solve (its memo off, as before 0061337): same targets from the same batch, same run; the
loss each reaches and the time each takes."""
from __future__ import annotations

from unittest import mock

import numpy as np

from ..core import projection
from ..core.planner import plan
from ..core.projection import project
from ..core.transition_models import build_abstract_mdp
from ..experiments.setups import make_dpo
from ..core.adam_projection import project_adam
from .model_baselines import median_seconds


def projection_problem(config: dict, setup, batch, theta) -> dict:
    """The arguments DPO.update hands the projection for ``batch`` with the policy at ``theta``."""
    dpo = make_dpo(config, setup)
    dpo.theta = theta.copy()
    dpo.grid.fit(batch.states)
    cfg = dpo.config
    mdp = build_abstract_mdp(cfg.model, batch, dpo.grid, dpo.task)
    result = plan(mdp, cfg.gamma, cfg.epsilon, cfg.tie_tolerance, cfg.horizon, cfg.max_sweeps)
    return {"features": dpo.policy.features(batch.states), "targets": dpo.targets(batch, mdp.sample_cell,
                                                                                   result.optimal),
            "weights": dpo.policy.weights(dpo.theta), "lam": cfg.lam, "action_low": dpo.policy.action_low,
            "action_high": dpo.policy.action_high}


class _Recomputing(projection._Memo):
    """The projection without its memo: every solve, neighbour and loss computed where it is asked for."""

    def __call__(self, key, compute):
        return compute()


def unmemoised_project(**problem):
    """``project`` recomputing every solve: the reference the memo is timed and tested against."""
    with mock.patch.object(projection, "_Memo", _Recomputing):
        return project(**problem)


def compare(config: dict, setup, batch, theta, repeats: int) -> dict:
    problem = projection_problem(config, setup, batch, theta)
    d = config["dpo"]
    runs = {"exact": median_seconds(lambda: project(**problem), repeats),
            "unmemoised": median_seconds(lambda: unmemoised_project(**problem), repeats),
            "adam": median_seconds(lambda: project_adam(alpha=d["alpha"], steps=d["projection_steps"],
                                                        patience=d["projection_patience"], **problem), repeats)}
    now, before, recomputed = runs["exact"][2], runs["adam"][2], runs["unmemoised"][2]
    identical = all(np.array_equal(getattr(now, k), getattr(recomputed, k))
                    for k in ("weights", "rmse_after", "loss_after", "step_norm", "pieces"))
    return {"seconds": {k: v[:2] for k, v in runs.items()}, "loss": {"exact": now.loss_after,
                                                                     "adam": before.loss_after},
            "pieces": now.pieces, "step_norm": {"exact": now.step_norm, "adam": before.step_norm},
            "memo_identical": identical}
