"""The deterministic learner of a task: DPO inside the adaptation loop, built from a resolved config.

Shared by the offline runner (``experiments``) and the ROS learner node, which must not import the experiment
layer (it would bring the simulator along): nothing here knows a particular robot.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from ..adaptation import AdaptationLoop, Excitation, ExcitationConfig, Guard, GuardConfig, Step
from ..core import DPO, DPOConfig, StateGrid, TaskModel, TransitionModelConfig
from .rollout import Rollout

# Presets the ROS learner may run: deterministic ones only (config/tasks/*.yaml algorithms).
DPO_VARIANTS = ("dpo", "dpo-thesis", "dpo-interval", "dpo-linear", "dpo-nav", "dpo-nearest")


@dataclass
class TaskSetup:
    env: Any
    policy: Any
    theta0: np.ndarray
    task_model: TaskModel
    episodes: int  # episodes per batch, as the behaviour sees them
    collect: Optional[Callable[..., Rollout]]  # (behaviour, the runner's stream) -> batch; None: it comes over ROS
    returns: Callable[[Rollout], np.ndarray]  # the per-episode returns a summary reports
    references: Optional[Callable[[], dict]] = None  # task-specific reference returns for this seed
    evaluate: Optional[Callable[[np.ndarray], dict]] = None  # a θ's return on the references' episodes


def make_grid(config: dict) -> StateGrid:
    g = config["grid"]
    return StateGrid(g["bins"], g.get("low"), g.get("high"), sink=g.get("sink", False))


def dpo_config(config: dict, gamma: float, horizon: int | None) -> DPOConfig:
    d = config["dpo"]
    lip_per_dim = d.get("lipschitz_per_dim")
    model = TransitionModelConfig(name=d["model"], lipschitz=d.get("lipschitz", 0.0),
                                  a_matrix=_tuple_rows(d.get("a_matrix")),
                                  lipschitz_per_dim=None if lip_per_dim is None else tuple(lip_per_dim),
                                  solver_workers=d.get("solver_workers", 1))
    return DPOConfig(gamma=gamma, alpha=d["alpha"], lam=d["lam"], model=model, horizon=horizon,
                     epsilon=d["epsilon"], tie_tolerance=d["tie_tolerance"], projection_steps=d["projection_steps"],
                     projection_patience=d["projection_patience"], projection_targets=d["projection_targets"],
                     predict=d.get("predict", False), max_step=d.get("max_step"),
                     projection=d.get("projection", "exact"))


def make_dpo(config: dict, setup: TaskSetup) -> DPO:
    gamma = setup.env.gamma
    horizon = config["dpo"].get("horizon") or (setup.env.horizon if gamma >= 1 else None)
    return DPO(setup.policy, setup.theta0, make_grid(config), dpo_config(config, gamma, horizon), setup.task_model)


def _tuple_rows(matrix):
    """Rows of A as nested tuples; None and the string "estimate" pass through."""
    if matrix is None or isinstance(matrix, str):
        return matrix
    return tuple(tuple(float(v) for v in row) for row in matrix)


class DPOAgent:
    """The deterministic learner: behaviour is clip(π_θ(s)), no random draw anywhere.

    Learning is one step of the adaptation loop (guard, DPO.update, decision) that the ROS learner runs too.
    """

    def __init__(self, config: dict, setup: TaskSetup) -> None:
        self.setup = setup
        self.dpo = make_dpo(config, setup)
        guard, excitation = config.get("guard", {}), config.get("excitation", {})
        self.loop = AdaptationLoop(self.dpo, Guard(GuardConfig(**guard)) if guard.get("enabled") else None,
                                   Excitation(ExcitationConfig(**excitation), self.dpo.config.max_step,
                                              setup.theta0.shape) if excitation.get("enabled") else None,
                                   config.get("iterations"))
        self.last_step: Optional[Step] = None

    @property
    def theta(self) -> np.ndarray:
        return self.dpo.theta

    @property
    def last_report(self):
        return self.last_step.report if self.last_step is not None else None

    def behaviour(self, rng, n_episodes: int):
        """``rng`` is the runner's stream, which the deterministic learner never draws from."""
        policy, theta = self.setup.policy, self.dpo.theta.copy()
        return lambda states, episodes: policy.act(theta, states)

    def learn(self, rollout: Rollout) -> None:
        self.last_step = self.loop.step(rollout.to_batch(), self.setup.returns(rollout))

    def random_actions(self, rollout: Rollout) -> int:
        """Executed actions of the rollout (collected by ``self.theta``) that clip(θ s) does not reproduce bit for
        bit, as the audit recomputes them: 0 unless something other than the policy acted."""
        batch = rollout.to_batch()
        expected = self.setup.policy.act(self.dpo.theta, batch.states)
        return int(np.sum(~np.all(expected == batch.actions, axis=1)))

    def visitation(self, rollout: Rollout, dims) -> np.ndarray:
        """Share of the batch's states in each cell of the grid projected on two dimensions."""
        coords = self.dpo.grid.coords(rollout.to_batch().states)[:, list(dims)]
        bins = self.dpo.grid.bins[list(dims)]
        counts = np.zeros(tuple(bins))
        np.add.at(counts, tuple(coords.T), 1.0)
        return counts / counts.sum()

    @property
    def model_failed_cells(self) -> int:
        """Cells of the last update whose estimator fell back (the MLE's solver failures)."""
        return self._model_total("failed_cells")

    @property
    def model_inaccurate_cells(self) -> int:
        """Cells of the last update whose rows came from an inaccurate ("almost solved") MLE solve."""
        return self._model_total("inaccurate_cells")

    def _model_total(self, key: str) -> int:
        report = self.last_report  # None when the guard skipped the update
        return 0 if report is None else int(sum(d.get(key, 0) for d in report.model.values()))
