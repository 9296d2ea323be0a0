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
from .excitation import Excitation
from .guard import Guard

# update: a θ' derived by DPO.update deployed; measure: the incumbent runs again; continue: the θ on trial runs
# again; promote: a candidate selected, re-measured next; rollback: back to the incumbent; kept: θ' refused by
# the model check, the incumbent runs again; excite: a point of the excitation design (excitation.py), back to
# its centre, or the point it takes; final: the run ends on the incumbent
DECISIONS = ("update", "measure", "continue", "promote", "rollback", "kept", "excite", "final")


@dataclass(frozen=True)
class Step:
    theta: np.ndarray  # the policy for the next batch
    decision: str  # one of DECISIONS
    reason: str
    report: Optional[UpdateReport]  # None when no update was computed


class AdaptationLoop:
    def __init__(self, dpo: DPO, guard: Optional[Guard] = None, excitation: Optional[Excitation] = None,
                 iterations: Optional[int] = None) -> None:
        """``iterations``: the run's length; with a guard, the step after the last batch deploys the incumbent."""
        self.dpo = dpo
        self.guard = guard
        self.excitation = excitation
        self.iterations = iterations
        self.batches = 0  # batches stepped, an excitation round's included
        if guard is not None and guard.config.model_check and not dpo.config.predict:
            raise ValueError("guard.model_check needs dpo.predict: true (the δ-MDP's prediction for θ and θ')")

    @property
    def theta(self) -> np.ndarray:
        return self.dpo.theta

    def step(self, batch: Batch, returns: np.ndarray) -> Step:
        """``batch`` was collected by ``self.theta``; ``returns`` are its per-episode (or segment) returns."""
        self.dpo.grid.fit(batch.states)  # the bounds come from the first batch, whether or not it is learnt from
        self.batches += 1
        executed = self.dpo.theta.copy()
        # An excitation round's batches are the excitation's to judge, not the guard's (never its incumbent).
        in_round = self.excitation is not None and self.excitation.running
        verdict = self.guard.observe(executed, returns) if self.guard is not None and not in_round else None
        reason = verdict.reason if verdict is not None else ""
        if self.guard is not None and self.iterations is not None and self.batches >= self.iterations:
            if in_round:
                self.excitation.abandon()
            return self._deploy(self.guard.finish(), "final", _joined(reason, "the run ends on the incumbent"))
        if verdict is not None and verdict.action == "deploy":
            return self._deploy(verdict.theta, verdict.decision, reason)
        if self.excitation is not None:  # starved: deploy the next design point, or update on the pooled round
            plan = (self.excitation.observe_round(batch, returns) if in_round else self.excitation.observe(
                executed, batch, returns, self.dpo.grid, self.guard and self.guard.level))
            if plan is not None:
                reason = _joined(reason, plan.reason)
                if plan.theta is None:  # the round is over: update from its centre on its batches pooled
                    self.dpo.theta, batch = plan.centre.copy(), plan.batch
                else:
                    if self.guard is not None and not self.excitation.running:  # the point taken: a candidate
                        self.guard.deploy(plan.theta)
                    return self._deploy(plan.theta, "excite", reason)
        derived_from = self.dpo.theta.copy()  # the incumbent, the newest θ of a walking trial, or a round's centre
        theta, report = self.dpo.update(batch)
        if self.guard is not None and self.guard.config.model_check and report.predicted_after < report.predicted_before:
            self.dpo.theta = derived_from
            return Step(derived_from, "kept", f"the δ-MDP predicts {report.predicted_after:.4f} for θ' against "
                                              f"{report.predicted_before:.4f} for θ: not deployed", report)
        if self.guard is not None:
            self.guard.deploy(theta)
        return Step(theta, "update", reason, report)

    def deployment_refused(self, theta_in_force: np.ndarray, reason: str) -> None:
        """The controller refused the θ of the last step: ``theta_in_force`` keeps running, and the next batch
        is its batch — for the learner's DPO and for the guard; an excitation round it interrupted is over."""
        self.dpo.theta = np.array(theta_in_force, float)
        if self.guard is not None:
            self.guard.deployment_refused(theta_in_force, reason)
        if self.excitation is not None and self.excitation.running:
            self.excitation.abandon()

    def _deploy(self, theta: np.ndarray, decision: str, reason: str) -> Step:
        self.dpo.theta = theta.copy()
        return Step(theta.copy(), decision, reason, None)


def _joined(*reasons: str) -> str:
    return "; ".join(r for r in reasons if r)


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
