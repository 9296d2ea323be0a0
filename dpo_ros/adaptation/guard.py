"""The incumbent guard: learning changes the robot's policy only on held-out evidence that it is better.

Every batch is one measurement of the θ that ran it (bit-equal): the mean of
its episode (or segment) returns, with the squared standard error of that
mean. A batch counts only for the θ that ran it; a θ the guard did not hand
out counts for nobody.

- The **incumbent** is a θ that has been executed, with the batches it ran
  since it became the incumbent (its evidence; the batches that selected it
  excluded). The run starts with θ0 as the incumbent and ends on it.
- Every **candidate** is derived from the incumbent (the loop runs
  DPO.update from the incumbent's θ), so harmful steps cannot add up: a
  candidate that is not promoted is forgotten, and the next one starts from
  the incumbent again.
- A candidate runs batches of its own. After each one a one-sided **CUSUM**
  on the incumbent's mean minus the candidate's batch means, with reference
  ``drop``/2 and threshold ``cusum_h`` per-batch standard errors, rejects it
  (a rollback); a large drop is caught in one batch, a persistent one of
  ``drop`` in about ``cusum_h`` · 2σ/``drop`` batches; a candidate neither
  rejected nor promoted within ``max_candidate_batches`` expires (HCPI's "or
  no change").
- It is **promoted** when the lower confidence bound of its mean minus the
  incumbent's, ``promote_z`` standard errors of the difference below, clears
  ``margin`` (SafeOpt's incumbent: the argmax of the lower bound, not of the
  observations). It then **re-measures** on ``remeasure`` fresh batches (the
  winner's curse: the batches that selected it are discarded) and replaces
  the incumbent only if their mean is at least the old incumbent's plus
  ``confirm_margin``; otherwise the old incumbent, whose evidence is intact,
  comes back.
- After a failed candidate (rejected, expired, or not confirmed) the
  incumbent runs ``hold`` batches before the next candidate, doubling per
  failure in a row up to ``max_hold`` (a policy with nothing to gain nearby
  is left be) and back to one after a promotion or a change of conditions.
  Its batches add to its evidence; where its newest batch falls below its
  earlier ones by ``change_z`` standard errors the world changed (a fault
  appeared), and only the newest counts.
- Excitation (excitation.py) runs its rounds beside the guard: the guard
  sees none of a round's batches, and ``level`` (the incumbent's mean) is
  the bar a starved batch must be within the excitation budget of for a
  round to start. A round's update, or the design point it takes, is
  handed to ``deploy`` like any candidate derived from the round's centre.

Sizing and measured rates (toy with the real Guard and the robot bench):
docs/architecture.md, ``python -m dpo_ros.bench guard``, test_guard.py. No
randomness: a pure function of the θs and returns it is shown.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

@dataclass(frozen=True)
class GuardConfig:
    enabled: bool = True
    drop: float = 0.05  # the per-batch-mean drop the CUSUM is sized for (return units)
    cusum_h: float = 4.0  # CUSUM threshold, in per-batch standard errors
    promote_z: float = 1.5  # the lower confidence bound's standard errors of the difference ...
    margin: float = 0.0  # ... and what it must clear above the incumbent's mean
    remeasure: int = 3  # fresh batches a promoted candidate runs before it replaces the incumbent ...
    confirm_z: float = 1.0  # ... whose mean, less this many SE of the difference, must reach the old incumbent's
    max_candidate_batches: int = 20  # a trial neither rejected nor promoted after this many batches expires
    step_batches: int = 1  # batches each θ of a trial runs before the trial's next θ is derived from it
    min_evidence: int = 3  # incumbent batches before its first candidate is judged
    max_hold: int = 16  # incumbent batches after a failed candidate: 1, 2, 4, … up to this
    change_z: float = 4.0  # the incumbent's newest batch this far below its earlier: conditions changed
    model_check: bool = False  # also refuse a θ' for which the δ-MDP predicts less than for θ (needs dpo.predict)

    def __post_init__(self) -> None:
        sizes = (self.remeasure, self.max_candidate_batches, self.step_batches, self.min_evidence, self.max_hold)
        if min(sizes) < 1:
            raise ValueError("guard.remeasure, max_candidate_batches, step_batches, min_evidence and max_hold must "
                             f"be >= 1, got {sizes}")
        if not (self.drop > 0 and self.cusum_h > 0 and self.promote_z > 0 and self.change_z > 0
                and self.confirm_z >= 0):
            raise ValueError(f"guard.drop, cusum_h, promote_z and change_z must be > 0 and confirm_z >= 0, got "
                             f"{self.drop}, {self.cusum_h}, {self.promote_z}, {self.change_z}, {self.confirm_z}")


@dataclass(frozen=True)
class Verdict:
    """What runs next. ``derive``: a new θ derived from ``theta`` (the incumbent) may be deployed (the loop
    hands it to ``Guard.deploy``); ``deploy``: ``theta`` runs the next batch."""
    action: str  # derive | deploy
    theta: np.ndarray
    decision: str  # update | measure | continue | promote | rollback (as the loop's Step reports it)
    reason: str = ""


@dataclass
class Evidence:
    means: list = field(default_factory=list)
    variances: list = field(default_factory=list)  # squared standard errors of the batch means

    def add(self, mean: float, variance: float) -> None:
        self.means.append(mean)
        self.variances.append(variance)

    def __len__(self) -> int:
        return len(self.means)

    @property
    def mean(self) -> float:
        return float(np.mean(self.means))

    @property
    def variance(self) -> float:  # of the mean of the batches
        return float(np.sum(self.variances)) / len(self.variances) ** 2


def batch_statistics(returns: np.ndarray) -> tuple[float, float]:
    """(mean, squared standard error of the mean) of one batch's returns."""
    returns = np.asarray(returns, float)
    variance = float(np.var(returns, ddof=1)) / len(returns) if len(returns) > 1 else 0.0
    return float(np.mean(returns)), variance


class Guard:
    def __init__(self, config: GuardConfig) -> None:
        self.config = config
        self.incumbent: Optional[np.ndarray] = None
        self.evidence = Evidence()  # the incumbent's own batches
        self.trial: Optional[np.ndarray] = None  # the θ on trial: a candidate or a promoted one
        self.kind = ""  # candidate | promoted
        self.trial_evidence = Evidence()  # the batches of the trial's newest θ
        self.trial_batches = 0  # batches of the whole trial
        self.walking = False  # the last verdict asked for the trial's next θ, derived from its newest
        self.cusum = 0.0
        self.hold = 0  # incumbent batches still to run before the next candidate
        self.failures = 0  # failed candidates in a row
        self.counts = {"batches": 0, "candidates": 0, "promotions": 0, "confirmed": 0, "rollbacks": 0,
                       "expired": 0, "changes": 0, "foreign": 0, "refused": 0}
        self.last = ""  # the last notable event, for status()
        self.refusal = ""  # the controller's reason for the last refused deployment

    # -- the decisions --------------------------------------------------------
    def observe(self, theta: np.ndarray, returns: np.ndarray) -> Verdict:
        """The batch ``returns`` (per episode or segment) was collected by ``theta``: what runs next."""
        mean, variance = batch_statistics(returns)
        self.counts["batches"] += 1
        if self.incumbent is None:
            self.incumbent = np.array(theta, float)
        if np.array_equal(theta, self.incumbent):
            return self._observe_incumbent(mean, variance)
        self.walking = False
        if self.trial is not None and np.array_equal(theta, self.trial):
            self.trial_evidence.add(mean, variance)
            self.trial_batches += 1
            return self._judge_candidate() if self.kind == "candidate" else self._judge_promoted()
        self.counts["foreign"] += 1  # a θ the guard did not hand out ran the batch: evidence for nobody
        return self._back("rollback", "the batch was run by a θ that is neither the incumbent nor on trial: it "
                                      "counts for nobody; back to the incumbent")

    def deploy(self, theta: np.ndarray) -> None:
        """The loop deploys ``theta``, derived from the incumbent (or from the newest θ of a walking trial), next."""
        walking, self.walking = self.walking, False
        if np.array_equal(theta, self.incumbent) or np.array_equal(theta, self.trial):
            return  # no change: the same θ runs again
        if walking:  # the trial walks on: its CUSUM and batch count go on with it
            self.trial, self.trial_evidence = np.array(theta, float), Evidence()
        else:
            self._end_trial()
            self.trial, self.kind = np.array(theta, float), "candidate"
        self.counts["candidates"] += 1

    def deployment_refused(self, theta_in_force: np.ndarray, reason: str) -> None:
        """The controller refused the θ of the last decision; ``theta_in_force`` keeps running, and the next
        batch is judged as its batch (for the incumbent or the θ on trial if bit-equal, else for nobody)."""
        self.counts["refused"] += 1
        self.refusal = reason
        self.last = f"the controller refused the deployment ({reason}); the θ in force runs on"
        in_force = np.asarray(theta_in_force, float)
        if self.trial is not None and not np.array_equal(in_force, self.trial):
            self._end_trial()

    def finish(self) -> np.ndarray:
        """The run ends on the incumbent."""
        self._end_trial()
        return self.incumbent.copy()

    def _observe_incumbent(self, mean: float, variance: float) -> Verdict:
        cfg, ev = self.config, self.evidence
        if self.trial is not None:  # the trial's deployment did not take effect: it never ran
            self._end_trial()
        reason = ""
        if len(ev) >= 1:
            before = ev
            diff = mean - before.mean
            se = math.sqrt(variance + before.variance)
            if diff < -cfg.change_z * se:
                self.evidence = Evidence()
                self.failures, self.hold = 0, 0
                self.counts["changes"] += 1
                reason = self._note(f"conditions changed: the incumbent's batch {mean:.3f} is below its earlier "
                                    f"{before.mean:.3f} by {-diff:.3f} > {cfg.change_z:g} × SE {se:.3f}; only "
                                    "its newest batch counts")
        self.evidence.add(mean, variance)
        self.hold = max(0, self.hold - 1)
        if len(self.evidence) < cfg.min_evidence or self.hold > 0:
            return Verdict("deploy", self.incumbent.copy(), "measure", reason)
        return Verdict("derive", self.incumbent.copy(), "update", reason)

    def _judge_candidate(self) -> Verdict:
        cfg, trial, inc = self.config, self.trial_evidence, self.evidence
        rejected = self._cusum_rejects()
        if rejected:
            return rejected
        diff = trial.mean - inc.mean
        se = math.sqrt(trial.variance + inc.variance)
        lower = diff - cfg.promote_z * se
        if lower > cfg.margin:
            self.kind, self.trial_evidence, self.trial_batches = "promoted", Evidence(), 0
            self.counts["promotions"] += 1
            return Verdict("deploy", self.trial.copy(), "promote", self._note(
                f"promoted: lower bound {lower:.3f} of the candidate's {len(trial)} batch(es) over the incumbent "
                f"({trial.mean:.3f} vs {inc.mean:.3f}) clears {cfg.margin:g}; re-measuring on "
                f"{cfg.remeasure} fresh batch(es)"))
        if self.trial_batches >= cfg.max_candidate_batches:
            self.counts["expired"] += 1
            return self._fail("rollback", f"expired: {self.trial_batches} batches, the newest θ's averaging "
                                          f"{trial.mean:.3f} against the incumbent's {inc.mean:.3f}, neither "
                                          "rejected nor promoted")
        if len(trial) >= cfg.step_batches:
            self.walking = True
            return Verdict("derive", self.trial.copy(), "update")
        return Verdict("deploy", self.trial.copy(), "continue")

    def _cusum_rejects(self) -> Optional[Verdict]:
        """The trial's newest batch into its CUSUM (every batch of the trial, its re-measures included); the
        rejection when it reaches the threshold."""
        cfg, trial, inc = self.config, self.trial_evidence, self.evidence
        sigma = math.sqrt(np.mean(inc.variances + trial.variances))  # one batch mean's standard error
        if sigma == 0.0:
            sigma = 1.0
        self.cusum = max(0.0, self.cusum + (inc.mean - trial.means[-1] - cfg.drop / 2) / sigma)
        if self.cusum < cfg.cusum_h:
            return None
        self.counts["rollbacks"] += 1
        return self._fail("rollback", f"rejected: CUSUM {self.cusum:.2f} ≥ {cfg.cusum_h:g}, the {self.kind} θ's "
                                      f"{len(trial)} batch(es) averaging {trial.mean:.3f} against the incumbent's "
                                      f"{inc.mean:.3f}")

    def _judge_promoted(self) -> Verdict:
        cfg, fresh = self.config, self.trial_evidence
        rejected = self._cusum_rejects()
        if rejected:
            return rejected
        if len(fresh) < cfg.remeasure:
            return Verdict("deploy", self.trial.copy(), "continue")
        old = self.evidence.mean
        se = math.sqrt(fresh.variance + self.evidence.variance)
        if fresh.mean - cfg.confirm_z * se < old:
            # Not better on fresh batches, but not rejected by the CUSUM either: the trial walks on from it.
            self.kind, self.walking = "candidate", True
            return Verdict("derive", self.trial.copy(), "update", self._note(
                f"not confirmed: {len(fresh)} fresh batch(es) average {fresh.mean:.3f}, less than "
                f"{cfg.confirm_z:g} × SE {se:.3f} above the incumbent's {old:.3f}; the trial walks on from it"))
        self.incumbent, self.evidence = self.trial, fresh
        self._end_trial()
        self.failures, self.hold = 0, 0
        self.counts["confirmed"] += 1
        reason = self._note(f"confirmed: {len(fresh)} fresh batch(es) average {fresh.mean:.3f} against the old "
                            f"incumbent's {old:.3f}; it is the incumbent")
        if len(self.evidence) < cfg.min_evidence:
            return Verdict("deploy", self.incumbent.copy(), "measure", reason)
        return Verdict("derive", self.incumbent.copy(), "update", reason)

    def _fail(self, decision: str, why: str) -> Verdict:
        self.failures += 1
        self.hold = min(2 ** (self.failures - 1), self.config.max_hold)
        return self._back(decision, why + f"; back to the incumbent for {self.hold} batch(es)")

    def _back(self, decision: str, why: str) -> Verdict:
        self._end_trial()
        return Verdict("deploy", self.incumbent.copy(), decision, self._note(why))

    def _end_trial(self) -> None:
        self.trial, self.kind, self.trial_evidence, self.cusum = None, "", Evidence(), 0.0
        self.trial_batches, self.walking = 0, False

    def _note(self, why: str) -> str:
        self.last = why
        return why

    # -- reporting ------------------------------------------------------------
    @property
    def level(self) -> Optional[float]:
        """The incumbent's mean batch return, None before its first batch: excitation runs only around a θ
        that holds it (excitation.py)."""
        return self.evidence.mean if len(self.evidence) else None

    def incumbent_summary(self) -> dict:
        """The incumbent's own evidence: mean and standard error of its batches since it became the incumbent."""
        ev = self.evidence
        return {"theta": None if self.incumbent is None else self.incumbent.tolist(), "evidence_batches": len(ev),
                "evidence_return": ev.mean if len(ev) else None,
                "evidence_se": math.sqrt(ev.variance) if len(ev) else None, **self.counts}

    def status(self) -> str:
        """One line for an operator (the learner's /diagnostics)."""
        if self.incumbent is None:
            return "no batch yet"
        ev = self.evidence
        incumbent = (f"incumbent mean {ev.mean:.3f} ± {math.sqrt(ev.variance):.3f} over {len(ev)} batch(es)"
                     if len(ev) else "incumbent not measured yet")
        c = self.counts
        tally = (f"{c['promotions']} promoted, {c['confirmed']} confirmed, {c['rollbacks']} rejected, "
                 f"{c['expired']} expired, {c['refused']} deployment(s) refused")
        if self.trial is not None:
            doing = f"{self.kind} on trial ({self.trial_batches} batch(es), CUSUM {self.cusum:.2f})"
        elif self.hold > 0:
            doing = f"holding the incumbent ({self.hold} batch(es) to go)"
        else:
            doing = "learning from the incumbent"
        last = f"; last: {self.last}" if self.last else ""
        return f"{doing}, {incumbent}; {tally}{last}"

    # -- persistence (the ROS learner resumes from its run directory) ----------
    def state_dict(self) -> dict:
        return {"incumbent": None if self.incumbent is None else self.incumbent.tolist(),
                "evidence": {"means": list(self.evidence.means), "variances": list(self.evidence.variances)},
                "trial": None if self.trial is None else self.trial.tolist(), "kind": self.kind,
                "trial_evidence": {"means": list(self.trial_evidence.means),
                                   "variances": list(self.trial_evidence.variances)},
                "trial_batches": self.trial_batches, "walking": self.walking, "cusum": self.cusum, "hold": self.hold, "failures": self.failures, "counts": dict(self.counts),
                "last": self.last, "refusal": self.refusal}

    def load_state_dict(self, state: dict) -> None:
        as_theta = lambda v: None if v is None else np.asarray(v, float)  # noqa: E731
        self.incumbent, self.trial = as_theta(state["incumbent"]), as_theta(state["trial"])
        self.evidence, self.trial_evidence = Evidence(**state["evidence"]), Evidence(**state["trial_evidence"])
        self.kind, self.cusum, self.hold, self.failures = state["kind"], state["cusum"], state["hold"], state["failures"]
        self.trial_batches, self.walking = state["trial_batches"], state["walking"]
        self.counts, self.last, self.refusal = dict(state["counts"]), state["last"], state["refusal"]
