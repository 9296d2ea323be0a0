"""Deterministic Policy Optimization: one update = aggregate, estimate, plan, project (Algorithm 1)."""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

from .batch import Batch
from .abstract_mdp import TaskModel
from .grid import StateGrid
from .planner import plan
from .projection import nearest_optimal_targets, project, shifted_targets
from .transition_models import TransitionModelConfig, build_abstract_mdp

PROJECTION_TARGETS = ("nearest", "shifted")


@dataclass(frozen=True)
class DPOConfig:
    gamma: float
    alpha: float  # projection learning rate
    lam: float  # pull toward the previous θ in the projection
    model: TransitionModelConfig = field(default_factory=TransitionModelConfig)
    horizon: Optional[int] = None  # finite planning horizon (required for gamma = 1)
    epsilon: float = 1e-7  # value-iteration stop (eq. 4.13)
    tie_tolerance: float = 1e-6  # Q within this of the best counts as optimal
    projection_steps: int = 1000
    projection_patience: int = 100  # stop once this many Adam steps in a row found no lower loss
    projection_targets: str = "nearest"  # "nearest" (thesis) or "shifted" (projection.py)
    max_sweeps: int = 100_000

    def __post_init__(self) -> None:
        for name in ("alpha", "epsilon", "tie_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"dpo.{name} must be > 0, got {getattr(self, name)}")
        if self.lam < 0:
            raise ValueError(f"dpo.lam must be >= 0, got {self.lam}")
        if self.projection_patience < 1:
            raise ValueError(f"dpo.projection_patience must be >= 1, got {self.projection_patience}")
        if self.projection_targets not in PROJECTION_TARGETS:
            raise ValueError(f"dpo.projection_targets must be one of {', '.join(PROJECTION_TARGETS)}, "
                             f"got {self.projection_targets!r}")
        if self.projection_steps < 1:
            raise ValueError(f"dpo.projection_steps must be >= 1, got {self.projection_steps}")


@dataclass(frozen=True)
class UpdateReport:
    n_samples: int
    n_cells: int  # visited cells materialised in the δ-MDP
    actions_per_cell_mean: float
    actions_per_cell_max: int
    n_fictitious: int
    sweeps: int
    converged: bool
    optimal_actions: int
    projection_rmse_before: float
    projection_rmse_after: float
    theta_step_norm: float
    seconds: dict  # per phase: model (with its own sub-phases as model.<name>), plan, targets, project, total
    model: dict = field(default_factory=dict)  # the transition model's own report (e.g. the MLE's)

    def as_dict(self) -> dict:
        return asdict(self)


class DPO:
    """Holds θ and the grid; ``update(batch)`` returns the next θ and a report.

    No random number generator anywhere: the same θ, grid bounds and batch
    give a bit-identical θ'.
    """

    def __init__(self, policy, theta: np.ndarray, grid: StateGrid, config: DPOConfig,
                 task: Optional[TaskModel] = None) -> None:
        self.policy = policy
        self.theta = policy.check_theta(theta).copy()
        self.grid = grid
        self.config = config
        self.task = task or TaskModel()

    def update(self, batch: Batch) -> tuple[np.ndarray, UpdateReport]:
        cfg = self.config
        clock = [time.perf_counter()]

        def lap() -> float:
            clock.append(time.perf_counter())
            return clock[-1] - clock[-2]

        self.grid.fit(batch.states)
        mdp = build_abstract_mdp(cfg.model, batch, self.grid, self.task)
        t_model = lap()
        result = plan(mdp, cfg.gamma, cfg.epsilon, cfg.tie_tolerance, cfg.horizon, cfg.max_sweeps)
        t_plan = lap()
        targets = nearest_optimal_targets(batch.actions, mdp.sample_cell, result.optimal)
        if cfg.projection_targets == "shifted":
            targets = shifted_targets(targets, batch.actions, mdp.sample_cell, self.policy.action_low,
                                      self.policy.action_high)
        t_targets = lap()
        fit = project(self.policy.features(batch.states), targets, self.policy.weights(self.theta), cfg.alpha,
                      cfg.lam, cfg.projection_steps, self.policy.action_low, self.policy.action_high,
                      cfg.projection_patience)
        self.theta = self.policy.check_theta(self.policy.theta_from_weights(fit.weights))
        t_project = lap()
        per_cell = np.bincount(mdp.sample_cell)
        report = UpdateReport(
            n_samples=len(batch), n_cells=mdp.n_cells, actions_per_cell_mean=float(per_cell.mean()),
            actions_per_cell_max=int(per_cell.max()), n_fictitious=mdp.n_fictitious, sweeps=result.sweeps,
            converged=result.converged, optimal_actions=int(result.optimal.sum()),
            projection_rmse_before=fit.rmse_before, projection_rmse_after=fit.rmse_after,
            theta_step_norm=fit.step_norm,
            seconds={"model": t_model, **{f"model.{k}": v for d in mdp.diagnostics.values()
                                          for k, v in d.get("seconds", {}).items()},
                     "plan": t_plan, "targets": t_targets, "project": t_project, "total": clock[-1] - clock[0]},
            model=mdp.diagnostics)
        return self.theta.copy(), report
