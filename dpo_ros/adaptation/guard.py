"""The rollback guard: learning never leaves the robot with a policy the evidence says is worse.

Every batch is one measurement of the policy that ran it: the mean of its
episode (or segment) returns, with the standard error of that mean. The guard
keeps an *anchor* — the best policy so far that was actually executed, with
the batches it was measured on — and compares the last ``window`` batches of
the policies learned since against it:

- significantly worse (the mean of the last ``window`` batches, or of up to
  ``long_window`` since the anchor, below the anchor's by more than ``z``
  standard errors of the difference): **roll back** — the anchor is deployed
  again, as a new policy version of an already executed θ, and its next batch
  adds to its evidence; where the anchor's newest batches fall below its
  earlier ones by ``resume_z`` standard errors, the world changed (a fault
  appeared) and only the newest count;
- significantly better: the latest executed θ becomes the anchor, measured by
  the window;
- after ``max_rollbacks`` rollbacks in a row without a promotion the guard
  **holds** the anchor and stops deploying updates for ``hold_batches``
  batches, twice as long for each further hold without a promotion between
  (its evidence grows, so the next attempt is judged more sharply),
  or until the anchor's own batches show that conditions changed (as above);
  then learning starts again from the anchor.

Sized from the measured noise of a 10 × 200-step batch (the mean varies by
≈ 0.2 per batch): window 3, z = 2 gives ≈ 0.45 false rollbacks per 100
iterations on a stationary sequence and detects a drop of 0.6 within 3
batches (docs/results.md, test_guard.py). No randomness: a pure function of
the returns it is shown.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

VERDICTS = ("learn", "rollback", "hold")


@dataclass(frozen=True)
class GuardConfig:
    enabled: bool = True
    window: int = 3  # batches of the learned policies compared with the anchor: fast drops
    long_window: int = 10  # ... and the mean of up to this many since the anchor: slow drifts
    z: float = 2.0  # standard errors of the difference that make an improvement significant (promotion) ...
    rollback_z: float = 2.0  # ... and a decline (rollback)
    max_rollbacks: int = 2  # rollbacks in a row (no promotion between) before the guard holds the anchor
    hold_batches: int = 10  # ... for this many batches (doubling per hold), then learning is tried again
    resume_z: float = 4.0  # a held anchor's own batches this far below its earlier ones: conditions changed
    model_check: bool = False  # also refuse a θ' for which the δ-MDP predicts less than for θ (needs dpo.predict)

    def __post_init__(self) -> None:
        if not 1 <= self.window <= self.long_window or self.max_rollbacks < 1 or self.hold_batches < 1:
            raise ValueError(f"need 1 <= guard.window <= guard.long_window, guard.max_rollbacks >= 1 and "
                             f"guard.hold_batches >= 1, got {self.window}, {self.long_window}, {self.max_rollbacks}, "
                             f"{self.hold_batches}")
        if not (self.z > 0 and self.rollback_z > 0 and self.resume_z > 0):
            raise ValueError(f"guard.z, guard.rollback_z and guard.resume_z must be > 0, got {self.z}, "
                             f"{self.rollback_z}, {self.resume_z}")


@dataclass(frozen=True)
class Verdict:
    action: str  # learn | rollback | hold
    reason: str
    theta: Optional[np.ndarray] = None  # the policy to deploy on rollback or hold


@dataclass
class _Evidence:
    means: list = field(default_factory=list)
    variances: list = field(default_factory=list)  # squared standard errors of the batch means

    def add(self, mean: float, variance: float) -> None:
        self.means.append(mean)
        self.variances.append(variance)

    def last(self, n: int) -> "_Evidence":
        return _Evidence(self.means[-n:], self.variances[-n:])

    def head(self, n: int) -> "_Evidence":
        return _Evidence(self.means[:n], self.variances[:n])

    @property
    def mean(self) -> float:
        return float(np.mean(self.means))

    @property
    def variance(self) -> float:  # of the mean of the batches
        return float(np.sum(self.variances)) / len(self.variances) ** 2


def difference(a: _Evidence, b: _Evidence) -> tuple[float, float]:
    """(mean of a − mean of b, standard error of that difference)."""
    return a.mean - b.mean, math.sqrt(a.variance + b.variance)


class Guard:
    def __init__(self, config: GuardConfig) -> None:
        self.config = config
        self.anchor_theta: Optional[np.ndarray] = None
        self.anchor = _Evidence()
        self.window = _Evidence()
        self.refresh = False  # the anchor was just redeployed: its next batch is the anchor's own
        self.rollbacks_in_a_row = 0
        self.holding = False
        self.held = 0  # batches held so far
        self.holds = 0  # holds since the last promotion
        self.rollbacks = 0
        self.refused, self.last_refusal = 0, ""  # deployments the robot refused, and its latest reason

    def observe(self, theta: np.ndarray, returns: np.ndarray) -> Verdict:
        """The batch ``returns`` (per episode or segment) were collected by ``theta``."""
        mean = float(np.mean(returns))
        variance = float(np.var(returns, ddof=1)) / len(returns) if len(returns) > 1 else 0.0
        if self.anchor_theta is None or self.refresh or self.holding:
            return self._observe_anchor(theta, mean, variance)
        self.window.add(mean, variance)
        cfg = self.config
        n = len(self.window.means)
        for size in sorted({min(n, cfg.long_window), cfg.window}):
            if size < cfg.window or size > n:
                continue
            recent = self.window.last(size)
            diff, se = difference(recent, self.anchor)
            if diff < -cfg.rollback_z * se:
                return self._rollback(f"the last {size} batches average {recent.mean:.3f}, below the anchor's "
                                      f"{self.anchor.mean:.3f} by {-diff:.3f} > {cfg.rollback_z:g} × SE {se:.3f}")
        if n < cfg.window:
            return Verdict("learn", "")
        recent = self.window.last(cfg.window)
        diff, se = difference(recent, self.anchor)
        if diff > cfg.z * se:
            self.anchor_theta, self.anchor = np.array(theta, float), recent
            self.window, self.rollbacks_in_a_row, self.holds = _Evidence(), 0, 0
            return Verdict("learn", f"promoted: the last {cfg.window} batches average {recent.mean:.3f}, above "
                                    f"the old anchor by {diff:.3f} > {cfg.z:g} × SE {se:.3f}")
        return Verdict("learn", "")

    def _observe_anchor(self, theta: np.ndarray, mean: float, variance: float) -> Verdict:
        """A batch of the anchor itself: the first batch, the one after a rollback, or one while holding."""
        cfg = self.config
        if self.anchor_theta is None:
            self.anchor_theta = np.array(theta, float)
        self.anchor.add(mean, variance)
        self.refresh = False
        n = len(self.anchor.means)
        for size in range(1, min(cfg.window, n - 1) + 1):  # its newest batches against the earlier: a change?
            recent, before = self.anchor.last(size), self.anchor.head(n - size)
            diff, se = difference(recent, before)
            if diff < -cfg.resume_z * se:
                self.anchor, self.rollbacks_in_a_row = recent, 0
                was_holding, self.holding = self.holding, False
                return Verdict("learn", f"{'resumed' if was_holding else 'anchor re-measured'}: its last {size} "
                                        f"batches average {recent.mean:.3f}, below its earlier {before.mean:.3f} "
                                        f"by {-diff:.3f} > {cfg.resume_z:g} × SE {se:.3f} (conditions changed)")
        if not self.holding:
            return Verdict("learn", "")
        self.held += 1
        if self.held >= cfg.hold_batches * 2 ** (self.holds - 1):  # each hold without a promotion lasts twice as long
            self.holding, self.rollbacks_in_a_row = False, 0
            return Verdict("learn", f"held the anchor for {self.held} batches (mean {self.anchor.mean:.3f} over "
                                    f"{n} batches): learning again from it")
        return Verdict("hold", "", self.anchor_theta)

    def _rollback(self, why: str) -> Verdict:
        self.rollbacks += 1
        self.rollbacks_in_a_row += 1
        self.window, self.refresh = _Evidence(), True
        if self.rollbacks_in_a_row >= self.config.max_rollbacks:
            self.holding, self.held, self.holds = True, 0, self.holds + 1
            why += f"; {self.rollbacks_in_a_row} rollbacks in a row: holding the anchor, updates paused"
        return Verdict("rollback", why, self.anchor_theta)

    def deployment_refused(self, theta_in_force: np.ndarray, reason: str) -> None:
        """The robot refused the last verdict's θ: a refused rollback leaves the anchor undeployed, so the next
        batch (run by ``theta_in_force``) is not the anchor's own."""
        self.refresh = self.holding = False
        self.refused, self.last_refusal = self.refused + 1, reason

    @property
    def level(self) -> Optional[float]:
        """The incumbent's (anchor's) mean batch return, None before the first batch: excitation runs only
        around a θ that holds it (excitation.py)."""
        return self.anchor.mean if self.anchor.means else None

    def status(self) -> str:
        """One line for an operator (the learner's /diagnostics)."""
        refused = f"; {self.refused} deployment(s) refused, last: {self.last_refusal}" if self.refused else ""
        return self._state() + refused

    def _state(self) -> str:
        if self.anchor_theta is None:
            return "no batch yet"
        anchor = f"anchor mean {self.anchor.mean:.3f} over {len(self.anchor.means)} batch(es)"
        if self.holding:
            return (f"holding the anchor ({self.held}/{self.config.hold_batches * 2 ** (self.holds - 1)} batches), "
                    f"{anchor}")
        if self.refresh:
            return f"rolled back to the anchor, {anchor}; {self.rollbacks} rollback(s) in all"
        return f"learning, {anchor}; {self.rollbacks} rollback(s) in all"

    # -- persistence (the ROS learner resumes from its run directory) ----------
    def state_dict(self) -> dict:
        return {"anchor_theta": None if self.anchor_theta is None else self.anchor_theta.tolist(),
                "anchor": asdict(self.anchor), "window": asdict(self.window), "refresh": self.refresh,
                "rollbacks_in_a_row": self.rollbacks_in_a_row, "holding": self.holding, "held": self.held,
                "holds": self.holds,
                "rollbacks": self.rollbacks, "refused": self.refused, "last_refusal": self.last_refusal}

    def load_state_dict(self, state: dict) -> None:
        theta = state["anchor_theta"]
        self.anchor_theta = None if theta is None else np.asarray(theta, float)
        self.anchor, self.window = _Evidence(**state["anchor"]), _Evidence(**state["window"])
        self.refresh, self.holding = state["refresh"], state["holding"]
        self.rollbacks_in_a_row, self.rollbacks = state["rollbacks_in_a_row"], state["rollbacks"]
        self.held, self.holds = state["held"], state["holds"]
        # Runs recorded before refusals were kept have none.
        self.refused, self.last_refusal = state.get("refused", 0), state.get("last_refusal", "")
