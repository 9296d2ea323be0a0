"""Pushing θ′ to the controller: read its θ, then set the new one, each call polled by the learner's tick.

Reading first tells a learner that restarted between the controller's
acceptance and its own record that θ′ is already in force.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters


class ThetaPush:
    def __init__(self, get_client, set_client, theta: np.ndarray) -> None:
        self.set_client, self.theta = set_client, theta
        self.future = get_client.call_async(GetParameters.Request(names=["theta"]))
        self.stage = "get"

    def advance(self) -> Optional[tuple[bool, str]]:
        """Call once the future is done: (accepted, reason) when the push is over, else None (one more call)."""
        result = self.future.result()
        if self.stage == "set":
            outcome = result.results[0]
            return outcome.successful, outcome.reason
        if np.array_equal(np.asarray(result.values[0].double_array_value, float), self.theta.ravel()):
            return True, "already accepted before the learner restarted"
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=self.theta.ravel().tolist())
        self.future = self.set_client.call_async(
            SetParameters.Request(parameters=[ParameterMsg(name="theta", value=value)]))
        self.stage = "set"
        return None
