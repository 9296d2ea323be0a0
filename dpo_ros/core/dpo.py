"""Deterministic Policy Optimization: one update = aggregate, estimate, plan, project (Algorithm 1)."""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

from .batch import Batch
from .abstract_mdp import TaskModel
from .adam_projection import project_adam
from .grid import StateGrid
from .planner import evaluate_policy, plan
from .projection import nearest_in_cell, nearest_optimal_targets, project, shifted_targets
from .transition_models import TransitionModelConfig, build_abstract_mdp

PROJECTION_TARGETS = ("nearest", "shifted")
PROJECTIONS = ("exact", "adam")


@dataclass(frozen=True)
class DPOConfig:
    gamma: float
    alpha: float  # learning rate of the Adam projection (adam_projection.py)
    lam: float  # pull toward the previous θ in the projection
    model: TransitionModelConfig = field(default_factory=TransitionModelConfig)
    horizon: Optional[int] = None  # finite planning horizon (required for gamma = 1)
    epsilon: float = 1e-7  # value-iteration stop (eq. 4.13)
    tie_tolerance: float = 1e-6  # Q within this of the best counts as optimal
    projection_steps: int = 1000  # the Adam baseline's steps at most
    projection_patience: int = 100  # ... stopping once this many in a row found no lower loss
    projection_targets: str = "nearest"  # "nearest" (thesis) or "shifted" (projection.py)
    projection: str = "exact"  # "exact": projection.project; "adam": the thesis's gradient steps from θ
    predict: bool = False  # evaluate θ and θ' in the δ-MDP (the calibration record; Σ k² pairs per batch)
    # Largest |θ'_ij − θ_ij| of one update (the robot controller's max_theta_step): a longer step is shortened
    # along its direction, so the learner never proposes what the controller would refuse. None: unbounded.
    max_step: Optional[float] = None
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
        if self.projection not in PROJECTIONS:
            raise ValueError(f"dpo.projection must be one of {', '.join(PROJECTIONS)}, got {self.projection!r}")
        if self.max_step is not None and not self.max_step > 0:
            raise ValueError(f"dpo.max_step must be > 0 (or absent), got {self.max_step}")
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
    # What the δ-MDP predicts for the batch's θ and for θ' (mean over the batch's states of the value of
    # their cells, horizon-long returns for γ = 1); None unless DPOConfig.predict.
    predicted_before: Optional[float]
    predicted_after: Optional[float]
    seconds: dict  # per phase: model (with its own sub-phases as model.<name>), plan, targets, project, total
    model: dict = field(default_factory=dict)  # the transition model's own report (e.g. the MLE's)
    step_scale: float = 1.0  # < 1: the projection's step was shortened to dpo.max_step by this factor

    def as_dict(self) -> dict:
        return asdict(self)


# Below the bound by far more than rounding: the controller recomputes |θ' − θ| and must not see it exceed.
STEP_MARGIN = 1.0 - 1e-9


def bounded_step(theta: np.ndarray, proposed: np.ndarray, max_step: Optional[float]) -> tuple[np.ndarray, float]:
    """``proposed``, or θ + s (proposed − θ) with the largest s ≤ 1 for which no entry moves more than
    ``max_step``; and s."""
    largest = float(np.abs(proposed - theta).max()) if proposed.size else 0.0
    if max_step is None or largest <= max_step:
        return proposed, 1.0
    scale = max_step / largest * STEP_MARGIN
    return theta + scale * (proposed - theta), scale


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
        targets = self.targets(batch, mdp.sample_cell, result.optimal)
        t_targets = lap()
        features, weights = self.policy.features(batch.states), self.policy.weights(self.theta)
        low, high = self.policy.action_low, self.policy.action_high
        fit = (project(features, targets, weights, cfg.lam, low, high) if cfg.projection == "exact" else
               project_adam(features, targets, weights, cfg.alpha, cfg.lam, cfg.projection_steps, low, high,
                            cfg.projection_patience))
        proposed = self.policy.check_theta(self.policy.theta_from_weights(fit.weights))
        self.theta, step_scale = bounded_step(self.theta, proposed, cfg.max_step)
        t_project = lap()
        predicted = self._predict(mdp, batch) if cfg.predict else (None, None)
        t_predict = lap()
        per_cell = np.bincount(mdp.sample_cell)
        report = UpdateReport(
            n_samples=len(batch), n_cells=mdp.n_cells, actions_per_cell_mean=float(per_cell.mean()),
            actions_per_cell_max=int(per_cell.max()), n_fictitious=mdp.n_fictitious, sweeps=result.sweeps,
            converged=result.converged, optimal_actions=int(result.optimal.sum()),
            projection_rmse_before=fit.rmse_before, projection_rmse_after=fit.rmse_after,
            theta_step_norm=fit.step_norm, predicted_before=predicted[0], predicted_after=predicted[1],
            seconds={"model": t_model, **{f"model.{k}": v for d in mdp.diagnostics.values()
                                          for k, v in d.get("seconds", {}).items()},
                     "plan": t_plan, "targets": t_targets, "project": t_project, "predict": t_predict,
                     "total": clock[-1] - clock[0]},
            model=mdp.diagnostics, step_scale=step_scale)
        return self.theta.copy(), report

    def targets(self, batch: Batch, sample_cell: np.ndarray, optimal: np.ndarray) -> np.ndarray:
        """The projection's target action per sample, for the optimal actions of a plan."""
        targets = nearest_optimal_targets(batch.actions, sample_cell, optimal)
        if self.config.projection_targets == "shifted":
            targets = shifted_targets(targets, batch.actions, sample_cell, self.policy.action_low,
                                      self.policy.action_high)
        return targets

    def _predict(self, mdp, batch: Batch) -> tuple[float, float]:
        """Values in the δ-MDP of the batch's own behaviour and of the updated θ.

        In the δ-MDP a policy is known only through the actions it takes among those sampled: the behaviour
        takes each sample's own action, θ' the available action of the cell nearest to clip(θ' s) — each
        sample of a cell with equal weight.
        """
        cfg = self.config
        size = np.bincount(mdp.sample_cell).astype(np.float64)
        own = 1.0 / size[mdp.sample_cell]
        acts = self.policy.act(self.theta, batch.states)
        chosen = nearest_in_cell(acts, batch.actions, mdp.sample_cell, np.ones(len(batch), bool))
        # An action equal to the sample's own is that sample's (equal actions of a cell differ in successors).
        chosen = np.where(np.all(acts == batch.actions, axis=1), np.arange(len(batch)), chosen)
        new = np.bincount(chosen, weights=own, minlength=len(batch))
        values = [evaluate_policy(mdp, w, cfg.gamma, cfg.epsilon, cfg.horizon, cfg.max_sweeps) for w in (own, new)]
        return tuple(float(v[mdp.sample_cell].mean()) for v in values)
