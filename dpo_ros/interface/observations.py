"""An observation from the interface's features: each topic's message decoded to its features' values, the
joined parts put in feature order (θ's columns)."""
from __future__ import annotations

from typing import Optional

import numpy as np

from .fields import message_class, number_reader


class ObservationDecoder:
    def __init__(self, interface) -> None:
        self.dim = interface.observation_dim
        self.readers: dict[str, list] = {topic: [] for topic in interface.observation_topics}
        for column, f in enumerate(interface.observations):
            # Scale and offset only where declared: x * 1.0 is x, but −0.0 + 0.0 is +0.0.
            self.readers[f.topic].append((column, number_reader(message_class(f.type), f.field, f.transform),
                                          f.scale, f.offset))

    def values(self, topic: str, msg) -> tuple[float, ...]:
        """The values of ``topic``'s features in one of its messages (ValueError/IndexError: an absent entry)."""
        out = []
        for _, read, scale, offset in self.readers[topic]:
            value = read(msg)
            if scale != 1.0:
                value *= scale
            if offset != 0.0:
                value += offset
            out.append(value)
        return tuple(out)

    def vector(self, parts: dict) -> np.ndarray:
        """The observation of a joined step: ``{topic: values}`` in feature order."""
        observation = np.empty(self.dim, np.float64)
        for topic, readers in self.readers.items():
            observation[[column for column, *_ in readers]] = parts[topic]
        return observation


def finite_or_reason(observation: np.ndarray) -> tuple[Optional[np.ndarray], str]:
    """The observation, or None with the reason when a value is NaN or Inf (no policy acts on it)."""
    bad = np.flatnonzero(~np.isfinite(observation))
    if bad.size:
        return None, f"observation values must be finite, got {observation[bad].tolist()} at {bad.tolist()}"
    return observation, ""
