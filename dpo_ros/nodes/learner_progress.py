"""The learner's progress through a run, persisted as it happens: iteration, policy version, history.

A restarted learner resumes from its run directory (``state.json``, the
stored segments of the current batch, the guard's state), and every finished
iteration leaves its θ record (``thetas/NNNN.json``) and a history entry that
``finish.finish_run`` turns into summary.json. No ROS here: the node calls it.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..adaptation import Step, step_records
from ..learning.recovery import recovery_text
from ..learning.rollout import Rollout
from .run_store import RunStore, read_json, write_json


class LearnerProgress:
    def __init__(self, store: RunStore, agent, setup, config: dict) -> None:
        self.store, self.agent, self.setup, self.config = store, agent, setup, config
        state = store.load_state()
        if state is None:
            self.iteration, self.version, self.next_segment = 0, 0, 0
            self.history = {"return": [], "update_seconds": [], "sample_seconds": [], "thetas": [
                agent.theta.tolist()], "visitation": {}, "guard": [], "calibration": []}
        else:
            self.iteration, self.version, self.history = state["iteration"], state["version"], state["history"]
            self.next_segment = state["next_episode"]
            agent.dpo.theta = np.asarray(state["theta"], float)
            agent.loop.batches = self.iteration  # the loop's step after the run's last batch ends on the incumbent
            if agent.loop.guard is not None:
                agent.loop.guard.load_state_dict(state["guard"])
            if agent.loop.excitation is not None and state.get("excitation") is not None:
                agent.loop.excitation.load_state_dict(state["excitation"])
            if state["grid_low"] is not None:
                agent.dpo.grid.set_bounds(np.asarray(state["grid_low"]), np.asarray(state["grid_high"]))
        self.batch = store.episodes(self.iteration)  # segment index (or first step of a window) -> record
        if self.batch:  # segments stored after the last state: collected already (unused for windows)
            self.next_segment = max(self.next_segment, max(self.batch) + 1)
        self.versions = store.load_versions()  # every policy version the controller announced: the audit's key
        self._references = read_json(self.references_path)

    def add_version(self, version: int, theta: np.ndarray) -> None:
        """A version the controller announced (decoded, and from the controller: ``wire_guard``); the first
        announcement of a version is its θ."""
        if version not in self.versions:
            self.versions[version] = np.asarray(theta, float).tolist()
            self.store.save_versions(self.versions)

    def other_versions(self, record: dict) -> Optional[list[int]]:
        """The policy versions that ran a segment when they are not exactly the one in force, else None: such a
        segment (a second learner's θ, or the old θ still running) is not this iteration's evidence."""
        ran = sorted(set(record["versions"][record["versions"] >= 0].tolist()))
        return None if ran == [self.version] else ran

    @property
    def done(self) -> bool:
        return self.iteration >= self.config["iterations"]

    def store_segment(self, key: int, record: dict) -> None:
        self.store.save_episode(self.iteration, key, record)
        self.batch[key] = record

    def save(self) -> None:
        grid = self.agent.dpo.grid
        self.store.save_state({
            "iteration": self.iteration, "version": self.version, "next_episode": self.next_segment,
            "theta": self.agent.theta.tolist(),
            "grid_low": None if grid.low is None else grid.low.tolist(),
            "grid_high": None if grid.high is None else grid.high.tolist(), "history": self.history,
            "guard": None if self.agent.loop.guard is None else self.agent.loop.guard.state_dict(),
            "excitation": None if self.agent.loop.excitation is None else self.agent.loop.excitation.state_dict()})

    def record(self, rollout: Rollout, step: Step, theta_before: np.ndarray, proposed: np.ndarray, accepted: bool,
               reason: str, update_seconds: float, sample_seconds: float, refuser: str = "the controller") -> float:
        """Close the iteration; a θ the controller did not take is undone in the learner and its guard too (the
        robot runs on with ``theta_before``: a refused rollback leaves the anchor undeployed). Its mean return."""
        refused = not accepted and not np.array_equal(proposed, theta_before)
        self._take_first_batch_references(rollout)
        if accepted:
            self.version += 1
        elif refused:
            self.agent.loop.deployment_refused(theta_before, reason)
        mean_return = float(np.mean(self.setup.returns(rollout)))
        self.store.save_theta_record(self.iteration, {
            "iteration": self.iteration, "theta": proposed.tolist(), "accepted": accepted, "reason": reason,
            "refused": f"{refuser} refused this {step.decision}: {reason}" if refused else None,
            "version": self.version, "return": mean_return, "update_seconds": update_seconds,
            "decision": step.decision, "guard_reason": step.reason,
            "report": None if step.report is None else step.report.as_dict()})
        h = self.history
        entry, calibrated = step_records(self.iteration, step)
        h["guard"] += [entry] if entry else []
        if self.agent.loop.excitation is not None:
            h["excitation"] = self.agent.loop.excitation.counts()
        h["calibration"] += [calibrated] if calibrated else []
        h["return"].append(mean_return)
        h["update_seconds"].append(update_seconds)
        h["sample_seconds"].append(sample_seconds)
        h["thetas"].append(self.agent.theta.tolist())
        if self.iteration in (0, self.config["iterations"] - 1):
            h["visitation"]["first" if self.iteration == 0 else "last"] = \
                self.agent.visitation(rollout, self.config["report"]["visitation_dims"]).tolist()
        self.iteration += 1
        self.batch = {}
        self.save()
        return mean_return

    @property
    def references_path(self):
        return self.store.root / "references.json"

    def references(self) -> Optional[dict]:
        """θ0's return without and with the fault: the run's references.json — in simulation bringup writes it
        from offline runs of the task config before the learner starts — else, on a robot without a simulator,
        from the first batch once it is in (``first_batch_references``); None until then."""
        return self._references

    def _take_first_batch_references(self, rollout: Rollout) -> None:
        if self._references is None and self.iteration == 0:
            self._references = first_batch_references(self.setup.returns(rollout), self.config.get("reference", {}))
            write_json(self.references_path, self._references)

    def progress_line(self, note: str) -> str:
        ret, seconds, references = self.history["return"][-1], self.history["update_seconds"][-1], self._references
        recovery = "   n/a" if references is None else recovery_text(ret, references)
        return (f"iter {self.iteration:>4}/{self.config['iterations']}  return {ret:7.3f}  "
                f"recovery {recovery}  update {seconds * 1000:7.1f} ms  "
                f"θ version {self.version}{note}")

    def last_return(self) -> Optional[float]:
        return self.history["return"][-1] if self.history["return"] else None


def first_batch_references(segment_returns: np.ndarray, reference: dict) -> dict:
    """References without a simulator: the post-fault reference is θ0 on the robot as it is, the segments of the
    first batch (iteration 0 always runs θ0); the pre-fault one is the task config's ``reference.prefault_return``
    (and ``prefault_se``: the factory's figure on a healthy robot) when given, else the same batch — recovery is
    then undefined (no fault measured) and a run reports its return against θ0's."""
    returns = np.asarray(segment_returns, np.float64)
    se = float(returns.std(ddof=1) / np.sqrt(returns.size)) if returns.size > 1 else float("nan")
    post = {"postfault_return": float(returns.mean()), "postfault_se": se}
    if "prefault_return" in reference:
        pre = {"prefault_return": float(reference["prefault_return"]),
               "prefault_se": float(reference.get("prefault_se", 0.0))}
    else:
        pre = {"prefault_return": post["postfault_return"], "prefault_se": se}
    return {**pre, **post}
