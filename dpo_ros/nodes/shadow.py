"""Shadow mode: what the learner would deploy, published instead of pushed (``learner --shadow``).

Every update of a shadow learner is computed as usual, then published on ``/learner/proposals``
(``std_msgs/String``, transient-local, every one kept for a late subscriber) as one JSON object:

| key | value |
|---|---|
| ``iteration`` | the iteration whose batch the update learned from |
| ``version_in_force`` | the policy version that ran the batch (and runs on: nothing is pushed) |
| ``decision`` | the adaptation loop's verdict: ``update``, ``kept``, ``rollback``, ``hold`` or ``excite`` |
| ``reason`` | the guard's reason for it ("" for a plain update) |
| ``batch_return`` | the batch's mean segment return |
| ``theta_in_force`` | θ that ran the batch, rows × columns |
| ``theta_proposed`` | θ′ the learner would push (equal to ``theta_in_force`` when it would push nothing) |

Floats are written by ``json`` with ``repr``, so the θ's read back bit for bit. The learner then goes on as if the
controller had refused θ′ (``AdaptationLoop.deployment_refused``): its θ and its guard stay with the θ that runs.
"""
from __future__ import annotations

import json

import numpy as np

REASON = "proposed on /learner/proposals, not pushed"


def proposal_text(iteration: int, version: int, decision: str, reason: str, batch_return: float,
                  theta_in_force: np.ndarray, proposed: np.ndarray) -> str:
    return json.dumps({"iteration": int(iteration), "version_in_force": int(version), "decision": decision,
                       "reason": reason, "batch_return": float(batch_return),
                       "theta_in_force": np.asarray(theta_in_force, np.float64).tolist(),
                       "theta_proposed": np.asarray(proposed, np.float64).tolist()})


def read_proposal(text: str) -> dict:
    """A proposal with its θ's as arrays."""
    proposal = json.loads(text)
    for key in ("theta_in_force", "theta_proposed"):
        proposal[key] = np.asarray(proposal[key], np.float64)
    return proposal
