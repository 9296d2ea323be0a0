"""One iteration of online adaptation, the same offline and over ROS: guard → DPO.update → decision.

The caller collects a batch with ``loop.theta``, hands it to ``step`` and
deploys the θ of the returned ``Step`` (the offline runner by running the next
batch with it, the ROS learner through the controller's validated parameter
service). With a guard every θ deployed is either the incumbent or a θ the
guard is trying (a candidate derived from the incumbent); a return to the
incumbent deploys a θ that was already executed, so the invariant "every
command is clip(θ_v s) of a validated version v" needs no exception.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core import DPO, Batch, UpdateReport
from .guard import Guard

# update: a θ' derived by DPO.update deployed; measure: the incumbent runs again; continue: the θ on trial runs
# again; promote: a candidate selected, re-measured next; rollback: back to the incumbent; kept: θ' refused by
# the model check, the incumbent runs again; final: the run ends on the incumbent
DECISIONS = ("update", "measure", "continue", "promote", "rollback", "kept", "final")


@dataclass(frozen=True)
class Step:
    theta: np.ndarray  # the policy for the next batch
    decision: str  # one of DECISIONS
    reason: str
    report: Optional[UpdateReport]  # None when no update was computed


class AdaptationLoop:
    def __init__(self, dpo: DPO, guard: Optional[Guard] = None, iterations: Optional[int] = None) -> None:
        """``iterations``: the run's length; with a guard, the step after the last batch deploys the incumbent."""
        self.dpo = dpo
        self.guard = guard
        self.iterations = iterations
        if guard is not None and guard.config.model_check and not dpo.config.predict:
            raise ValueError("guard.model_check needs dpo.predict: true (the δ-MDP's prediction for θ and θ')")

    @property
    def theta(self) -> np.ndarray:
        return self.dpo.theta

    def step(self, batch: Batch, returns: np.ndarray) -> Step:
        """``batch`` was collected by ``self.theta``; ``returns`` are its per-episode (or segment) returns."""
        self.dpo.grid.fit(batch.states)  # the bounds come from the first batch, whether or not it is learnt from
        if self.guard is None:
            theta, report = self.dpo.update(batch)
            return Step(theta, "update", "", report)
        verdict = self.guard.observe(self.dpo.theta.copy(), returns)
        if self.iterations is not None and self.guard.counts["batches"] >= self.iterations:
            why = "; ".join(filter(None, [verdict.reason, "the run ends on the incumbent"]))
            return self._deploy(self.guard.finish(), "final", why)
        if verdict.action == "deploy":
            return self._deploy(verdict.theta, verdict.decision, verdict.reason)
        # An excitation decision (the batch's data starved of comparisons) goes here: deploy a design point
        # around verdict.theta with guard.deploy(θ, "excitation") instead of deriving a candidate.
        self.dpo.theta = verdict.theta.copy()  # the incumbent, or the newest θ of a trial that walks on
        theta, report = self.dpo.update(batch)
        if self.guard.config.model_check and report.predicted_after < report.predicted_before:
            self.dpo.theta = verdict.theta.copy()
            return Step(verdict.theta, "kept", f"the δ-MDP predicts {report.predicted_after:.4f} for θ' against "
                                               f"{report.predicted_before:.4f} for θ: not deployed", report)
        self.guard.deploy(theta, "candidate")
        return Step(theta, "update", verdict.reason, report)

    def deployment_refused(self, theta_in_force: np.ndarray, reason: str) -> None:
        """The controller refused the θ of the last step: ``theta_in_force`` keeps running, and the next batch
        is its batch — for the learner's DPO and for the guard."""
        self.dpo.theta = np.array(theta_in_force, float)
        if self.guard is not None:
            self.guard.deployment_refused(theta_in_force, reason)

    def _deploy(self, theta: np.ndarray, decision: str, reason: str) -> Step:
        self.dpo.theta = theta.copy()
        return Step(theta.copy(), decision, reason, None)


def step_records(iteration: int, step: Step) -> tuple[Optional[dict], Optional[dict]]:
    """(guard log entry or None, calibration entry or None) of one step, as runs record them.

    The guard log keeps what the guard explained (promotions, confirmations, rollbacks, changes of conditions,
    refused updates, the final return to the incumbent); the calibration entry what the δ-MDP predicted for the
    batch's θ and for θ' — the next batch's return is what was realised.
    """
    guard = None
    if step.reason:
        guard = {"iteration": iteration, "decision": step.decision, "reason": step.reason}
    calibration = None
    if step.report is not None and step.report.predicted_before is not None:
        calibration = {"iteration": iteration, "predicted_before": step.report.predicted_before,
                       "predicted_after": step.report.predicted_after}
    return guard, calibration
