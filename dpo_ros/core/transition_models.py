"""Choice of δ-MDP transition model by name (the seam every estimator plugs into)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from .abstract_mdp import AbstractMDP, TaskModel
from .batch import Batch
from .grid import StateGrid
from .interval_model import build_interval_mdp
from .mle_model import build_mle_mdp
from .point_models import FictitiousNext, build_point_mdp, delta_next, estimate_a_matrix, linear_next

MODELS = ("delta", "interval", "linear", "mle")
ESTIMATE = "estimate"


@dataclass(frozen=True)
class TransitionModelConfig:
    """``a_matrix``: rows of a known A, or ``"estimate"`` for least squares on each batch (eq. 4.17).

    ``mle`` makes its fictitious samples with A when one is given or estimated,
    with L_Δ = 0 (eq. 4.12) otherwise; ``lipschitz_per_dim`` holds its L_d per
    state dimension (None: unconstrained, i.e. the empirical estimate).
    """

    name: str = "delta"
    lipschitz: float = 0.0  # L_Δ of the interval model
    a_matrix: Optional[Union[tuple, str]] = None
    lipschitz_per_dim: Optional[tuple] = None
    solver_workers: int = 1  # processes solving the mle model's cell problems in parallel

    def __post_init__(self) -> None:
        if self.name not in MODELS:
            raise ValueError(f"unknown transition model {self.name!r}; choose one of {', '.join(MODELS)}")
        if self.name == "linear" and self.a_matrix is None:
            raise ValueError("the linear model needs model.a_matrix (rows of A, or 'estimate')")
        if isinstance(self.a_matrix, str) and self.a_matrix != ESTIMATE:
            raise ValueError(f"a_matrix must be rows of A or {ESTIMATE!r}, got {self.a_matrix!r}")
        if not (isinstance(self.solver_workers, int) and self.solver_workers >= 1):
            raise ValueError(f"solver_workers must be an integer >= 1, got {self.solver_workers!r}")
        if self.lipschitz_per_dim is not None and any(v is not None and not v >= 0 for v in self.lipschitz_per_dim):
            raise ValueError(f"lipschitz_per_dim entries must be >= 0 or null, got {self.lipschitz_per_dim}")


def fictitious_next(config: TransitionModelConfig, batch: Batch) -> FictitiousNext:
    if config.a_matrix is None:
        return delta_next
    a_matrix = estimate_a_matrix(batch) if config.a_matrix == ESTIMATE else np.asarray(config.a_matrix, float)
    if a_matrix.shape != (batch.states.shape[1],) * 2:
        raise ValueError(f"a_matrix must be {batch.states.shape[1]}×{batch.states.shape[1]}, got {a_matrix.shape}")
    return linear_next(a_matrix)


def build_abstract_mdp(config: TransitionModelConfig, batch: Batch, grid: StateGrid, task: TaskModel) -> AbstractMDP:
    if config.name == "delta":
        return build_point_mdp(batch, grid, task, delta_next)
    if config.name == "interval":
        return build_interval_mdp(batch, grid, task, config.lipschitz)
    if config.name == "mle":
        return build_mle_mdp(batch, grid, task, fictitious_next(config, batch), config.lipschitz_per_dim,
                             workers=config.solver_workers)
    return build_point_mdp(batch, grid, task, fictitious_next(config, batch))
