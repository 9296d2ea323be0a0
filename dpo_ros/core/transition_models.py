"""Choice of δ-MDP transition model by name (the seam every estimator plugs into)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .abstract_mdp import AbstractMDP, TaskModel
from .batch import Batch
from .grid import StateGrid
from .interval_model import build_interval_mdp
from .point_models import build_point_mdp, delta_next, linear_next

MODELS = ("delta", "interval", "linear")


@dataclass(frozen=True)
class TransitionModelConfig:
    name: str = "delta"
    lipschitz: float = 0.0  # L_Δ of the interval model
    a_matrix: Optional[tuple] = None  # known A for the linear model (rows)

    def __post_init__(self) -> None:
        if self.name not in MODELS:
            raise ValueError(f"unknown transition model {self.name!r}; choose one of {', '.join(MODELS)}")
        if self.name == "linear" and self.a_matrix is None:
            raise ValueError("the linear model needs model.a_matrix")


def build_abstract_mdp(config: TransitionModelConfig, batch: Batch, grid: StateGrid, task: TaskModel) -> AbstractMDP:
    if config.name == "delta":
        return build_point_mdp(batch, grid, task, delta_next)
    if config.name == "linear":
        return build_point_mdp(batch, grid, task, linear_next(np.asarray(config.a_matrix, float)))
    return build_interval_mdp(batch, grid, task, config.lipschitz)
