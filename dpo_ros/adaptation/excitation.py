"""Announced, deterministic excitation: when a batch offers the δ-MDP no choice, run a fixed design around θ.

A robot that orbits its goal under one policy repeats the same few states (``richness.excitation_level``
≈ 0). No update computed from such data can tell any policy from the one that ran, so learning stalls
however long it runs. Below ``min_level`` the learner runs a *round* of excitation around the starved
batch's θ (the round's centre, the incumbent):

1. ``θ_c + a d_k`` for one batch, then ``θ_c − a d_k`` for one batch: an antithetic pair along the design
   direction ``d_k``, row k (cycling) of a two-level orthogonal design: columns 1…n of the Sylvester–Hadamard
   matrix of order m, the next power of two above θ's entry count n. Over a cycle of m rounds every entry
   is raised as often as lowered and every two entries are uncorrelated (Plackett–Burman). Entry (i, j)
   moves by ±a / max(1, the largest |reading| of state j in the grid), so no column moves the action by
   more than a; ``a = amplitude × (1 − level / min_level)``: the full amplitude on a batch whose states do
   not move at all, less as richness returns;
2. the finite difference of the pair: when the better point's batch beats the centre's by more than ``z``
   standard errors of the difference, that point (executed, so the controller takes it whatever the step)
   becomes the learner's θ: an ordinary policy from then on, judged by the guard, updated by DPO;
3. otherwise ``θ_c`` again for one batch, then ``DPO.update`` from θ_c on the round's batches pooled (the
   starved one, the pair's, the centre's new one): in the pair's cells the δ-MDP has the actions of three
   policies to compare.

Bounds. Every entry of a design point is within a ≤ ``max_step / 2`` of θ_c, so the step θ_c → θ_c + a d_k
and the pair's step 2a are within the controller's ``max_theta_step``; the return to θ_c is to an executed θ.
A design point whose batch falls below the centre's batch by more than ``budget`` ends the round at once
(the pair's second point is not run), and a starved batch below the guard's incumbent by more than the
budget starts no round (the guard's to roll back). ``segments`` and ``spent`` (the sum of the centre's
return minus each design batch's return) count what excitation cost.

No random number anywhere: the design is a constant table, the θ sequence a pure function of the data.
Each design point is deployed as its own policy version through the controller's validated parameter path,
as every θ is; the audit explains its commands as clip(θ_v s) like any other version's.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from ..core import Batch, StateGrid
from ..core.dpo import STEP_MARGIN
from .richness import excitation_level

PHASES = ("plus", "minus", "centre")  # the design point (or the centre) running in the current batch


@dataclass(frozen=True)
class ExcitationConfig:
    enabled: bool = False
    min_level: float = 0.2  # a batch whose excitation level (richness.py, in bin widths) is below this is starved
    amplitude: float = 0.5  # the design's step per θ entry on a batch whose states do not move (≤ max_step / 2)
    budget: float = 0.5  # a design point's batch this far below the centre's ends the round
    z: float = 2.0  # standard errors by which the pair's better point must beat the centre to be taken

    def __post_init__(self) -> None:
        if not (self.min_level > 0 and self.amplitude > 0 and self.budget > 0 and self.z > 0):
            raise ValueError(f"excitation.min_level, amplitude, budget and z must be > 0, got {self.min_level}, "
                             f"{self.amplitude}, {self.budget}, {self.z}")


def hadamard_directions(n_entries: int) -> np.ndarray:
    """The design table (m × n_entries, ±1): columns 1…n_entries of the Sylvester–Hadamard matrix of order m,
    the next power of two above ``n_entries`` (column 0, all ones, would raise one entry in every round)."""
    size = 1
    while size <= n_entries:
        size *= 2
    h = np.ones((1, 1))
    while len(h) < size:
        h = np.block([[h, h], [h, -h]])
    return h[:, 1:n_entries + 1]


def pooled(batches: list[Batch]) -> Batch:
    """One batch of several, their episodes numbered apart."""
    if len(batches) == 1:
        return batches[0]
    offsets = np.cumsum([0] + [int(b.episode.max()) + 1 for b in batches[:-1]])
    return Batch(**{name: np.concatenate([getattr(b, name) for b in batches])
                    for name in ("states", "actions", "rewards", "next_states", "terminal", "timestep")},
                 episode=np.concatenate([b.episode + o for b, o in zip(batches, offsets)]))


@dataclass(frozen=True)
class Plan:
    """What the loop does next: deploy ``theta`` (a design point, its centre, or the point taken), or update
    from ``centre`` on ``batch``."""
    theta: Optional[np.ndarray]
    reason: str
    centre: Optional[np.ndarray] = None
    batch: Optional[Batch] = None


def _measure(returns: np.ndarray) -> tuple[float, float]:
    """(mean, squared standard error) of a batch's per-segment returns."""
    return float(np.mean(returns)), float(np.var(returns, ddof=1)) / len(returns) if len(returns) > 1 else 0.0


class Excitation:
    def __init__(self, config: ExcitationConfig, max_step: Optional[float], theta_shape: tuple) -> None:
        self.config = config
        if max_step is not None and config.amplitude > max_step / 2:
            raise ValueError(f"excitation.amplitude {config.amplitude} must be <= dpo.max_step / 2 "
                             f"({max_step / 2:g}): the pair's two points differ by twice the amplitude")
        self.shape = tuple(theta_shape)
        self.directions = hadamard_directions(int(np.prod(self.shape)))
        self.phase: Optional[str] = None  # PHASES: what the batch being collected runs; None: no round
        self.rounds = 0  # rounds started: round k uses design row k − 1 (cycling)
        self.centre: Optional[np.ndarray] = None
        self.centre_measure = (0.0, 0.0)  # (mean, squared SE) of the starved batch
        self.plus_measure: Optional[tuple] = None
        self.step_size = 0.0
        self.column_scale = np.ones(self.shape[-1])
        self.pool: list[Batch] = []
        self.segments = 0  # batches run at a design point
        self.spent = 0.0  # Σ (centre's batch return − design point's batch return)
        self.cut = 0  # rounds ended early by the budget
        self.taken = 0  # rounds whose better point became the learner's θ

    @property
    def running(self) -> bool:
        """The batch being collected belongs to a round (a design point or the centre's re-run)."""
        return self.phase is not None

    def abandon(self) -> None:
        """The controller refused the round's next θ: the θ in force runs on as an ordinary policy, the round
        is over and its pooled batches are dropped (they no longer describe what runs)."""
        self.phase, self.pool, self.plus_measure = None, [], None

    def observe(self, theta: np.ndarray, batch: Batch, returns: np.ndarray, grid: StateGrid,
                incumbent: Optional[float] = None) -> Optional[Plan]:
        """A batch of an ordinary θ: the first design point if it is starved, else None (learn as usual).

        A θ whose batch is below the ``incumbent``'s level (the guard's) by more than the budget is no centre:
        it is the guard's to roll back, and excitation around it would only add to the loss.
        """
        level = excitation_level(batch.states, grid)
        if level >= self.config.min_level or (incumbent is not None and
                                               float(np.mean(returns)) < incumbent - self.config.budget):
            return None
        self.centre, self.centre_measure = np.array(theta, float), _measure(returns)
        # Each column's step divided by the largest reading its state can take (at least 1): no entry's
        # perturbation moves the action by more than a (accelerometer y reads up to 17, gyro z up to 3).
        self.column_scale = 1.0 / np.maximum(1.0, np.maximum(np.abs(grid.low), np.abs(grid.high)))
        # Just under the amplitude: the pair's points, 2a apart, are recomputed by the controller with rounding.
        self.step_size = self.config.amplitude * STEP_MARGIN * (1.0 - level / self.config.min_level)
        self.pool, self.phase = [batch], "plus"
        self.rounds += 1
        return Plan(self._design(+1), f"starved: excitation level {level:.3f} < {self.config.min_level:g}; "
                                      f"excitation round {self.rounds}, +{self.step_size:.3g} along design row "
                                      f"{self._row()}")

    def observe_round(self, batch: Batch, returns: np.ndarray) -> Plan:
        """A batch of the round's current point: the next point, or how the round ends."""
        measure = _measure(returns)
        self.pool.append(batch)
        if self.phase == "centre":
            self.phase = None
            return Plan(None, f"excitation round {self.rounds} over: update from its centre on "
                              f"{len(self.pool)} batches pooled", self.centre, pooled(self.pool))
        self.segments += 1
        loss = self.centre_measure[0] - measure[0]
        self.spent += loss
        if self.phase == "plus" and loss <= self.config.budget:
            self.phase, self.plus_measure = "minus", measure
            return Plan(self._design(-1), f"excitation round {self.rounds}: −{self.step_size:.3g} along design "
                                          f"row {self._row()}")
        if self.phase == "minus":
            sign, best = max((+1, self.plus_measure), (-1, measure), key=lambda m: m[1][0])
            gain, se = best[0] - self.centre_measure[0], np.sqrt(best[1] + self.centre_measure[1])
            if gain > self.config.z * se:
                self.phase, self.taken = None, self.taken + 1
                return Plan(self._design(sign), f"excitation round {self.rounds}: the {'+−'[sign < 0]} point "
                                                f"beat the centre by {gain:.3f} > {self.config.z:g} × SE {se:.3f}: "
                                                "taken as θ")
            why = ""
        else:
            self.cut += 1
            why = (f"; cut: the design point's return {measure[0]:.3f} is below the centre's "
                   f"{self.centre_measure[0]:.3f} by more than the budget {self.config.budget:g}")
        self.phase = "centre"
        return Plan(self.centre.copy(), f"excitation round {self.rounds}: back to its centre{why}")

    def _row(self) -> int:
        return (self.rounds - 1) % len(self.directions)

    def _design(self, sign: int) -> np.ndarray:
        return self.centre + sign * self.step_size * self.directions[self._row()].reshape(self.shape) * \
            self.column_scale

    def counts(self) -> dict:
        """What excitation cost so far, as runs record it."""
        return {"rounds": self.rounds, "segments": self.segments, "spent": self.spent, "cut": self.cut,
                "taken": self.taken}

    # -- persistence (the ROS learner resumes from its run directory) ----------
    _SCALARS = ("phase", "rounds", "step_size", "segments", "spent", "cut", "taken")

    def state_dict(self) -> dict:
        return {**{k: getattr(self, k) for k in self._SCALARS},
                "centre": None if self.centre is None else self.centre.tolist(),
                "centre_measure": list(self.centre_measure), "column_scale": self.column_scale.tolist(),
                "plus_measure": None if self.plus_measure is None else list(self.plus_measure),
                "pool": [{k: v.tolist() for k, v in asdict(b).items()} for b in self.pool]}

    def load_state_dict(self, state: dict) -> None:
        for k in self._SCALARS:
            setattr(self, k, state[k])
        self.centre = None if state["centre"] is None else np.asarray(state["centre"], float)
        self.centre_measure = tuple(state["centre_measure"])
        self.column_scale = np.asarray(state["column_scale"], float)
        self.plus_measure = None if state["plus_measure"] is None else tuple(state["plus_measure"])
        self.pool = [Batch.from_arrays(**b) for b in state["pool"]]
