"""One iteration of online adaptation, the same offline and over ROS: guard → DPO.update → decision.

The caller collects a batch with ``loop.theta``, hands it to ``step`` and
deploys the θ of the returned ``Step`` (the offline runner by running the next
batch with it, the ROS learner through the controller's validated parameter
service). A rollback deploys a θ that was already executed, so the invariant
"every command is clip(θ_v s) of a validated version v" needs no exception.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core import DPO, Batch, UpdateReport
from .excitation import Excitation
from .guard import Guard, Verdict

DECISIONS = ("update", "kept", "rollback", "hold", "excite")


@dataclass(frozen=True)
class Step:
    theta: np.ndarray  # the policy for the next batch
    decision: str  # update: θ' deployed; kept: θ' refused, θ stays; rollback / hold: the guard's anchor;
    #                excite: a point of the excitation design (excitation.py), or back to its centre
    reason: str
    report: Optional[UpdateReport]  # None when the guard skipped the update


class AdaptationLoop:
    def __init__(self, dpo: DPO, guard: Optional[Guard] = None, excitation: Optional[Excitation] = None) -> None:
        self.dpo = dpo
        self.guard = guard
        self.excitation = excitation
        if guard is not None and guard.config.model_check and not dpo.config.predict:
            raise ValueError("guard.model_check needs dpo.predict: true (the δ-MDP's prediction for θ and θ')")

    @property
    def theta(self) -> np.ndarray:
        return self.dpo.theta

    def step(self, batch: Batch, returns: np.ndarray) -> Step:
        """``batch`` was collected by ``self.theta``; ``returns`` are its per-episode (or segment) returns."""
        executed = self.dpo.theta.copy()
        # An excitation round's batches are the excitation's to judge, not the guard's (never its anchor).
        excitation = self.excitation is not None and self.excitation.running
        verdict = self.guard.observe(executed, returns) if self.guard is not None and not excitation else \
            Verdict("learn", "")
        if verdict.action != "learn":
            self.dpo.theta = verdict.theta.copy()
            return Step(self.dpo.theta.copy(), verdict.action, verdict.reason, None)
        if self.excitation is not None:  # starved: deploy the next design point, or update on the pooled round
            plan = (self.excitation.observe_round(batch, returns) if excitation else self.excitation.observe(
                executed, batch, returns, self.dpo.grid.fit(batch.states), self.guard and self.guard.level))
            if plan is not None:
                reason = "; ".join(r for r in (verdict.reason, plan.reason) if r)
                if plan.theta is not None:
                    self.dpo.theta = plan.theta.copy()
                    return Step(plan.theta.copy(), "excite", reason, None)
                self.dpo.theta, batch, verdict = plan.centre.copy(), plan.batch, Verdict("learn", reason)
        theta, report = self.dpo.update(batch)
        model_check = self.guard is not None and self.guard.config.model_check
        if model_check and report.predicted_after < report.predicted_before:
            self.dpo.theta = executed
            return Step(executed, "kept", f"the δ-MDP predicts {report.predicted_after:.4f} for θ' against "
                                          f"{report.predicted_before:.4f} for θ: not deployed", report)
        return Step(theta, "update", verdict.reason, report)

    def deployment_refused(self, theta_in_force: np.ndarray, reason: str) -> None:
        """The robot refused the θ of the last step (``reason``): ``theta_in_force`` ran, and runs on."""
        self.dpo.theta = np.array(theta_in_force, dtype=float)
        if self.guard is not None:
            self.guard.deployment_refused(theta_in_force, reason)
        if self.excitation is not None and self.excitation.running:
            self.excitation.abandon()


def step_records(iteration: int, step: Step) -> tuple[Optional[dict], Optional[dict]]:
    """(guard log entry or None, calibration entry or None) of one step, as runs record them.

    The guard log keeps what is not a plain deployed update (rollbacks, holds, refused updates, promotions);
    the calibration entry what the δ-MDP predicted for the batch's θ and for θ' — the next batch's return
    is what was realised.
    """
    guard = None
    if step.decision != "update" or step.reason:
        guard = {"iteration": iteration, "decision": step.decision, "reason": step.reason}
    calibration = None
    if step.report is not None and step.report.predicted_before is not None:
        calibration = {"iteration": iteration, "predicted_before": step.report.predicted_before,
                       "predicted_after": step.report.predicted_after}
    return guard, calibration
