"""The reward message's numbers, per the interface's ``reward``: the reward, and the simulator's episode and
steps-done fields that episodic lockstep needs."""
from __future__ import annotations

from .fields import message_class, number_reader
from .schema import InterfaceError


class RewardReader:
    def __init__(self, interface) -> None:
        reward = interface.reward
        if reward.topic is None:
            raise InterfaceError(interface.path, "reward", "a reward topic: the learner does not compute a declared "
                                 "reward function yet (docs/robots.md)", reward.function)
        missing = [key for key in ("episode_field", "step_field") if getattr(reward, key) is None]
        if missing:
            raise InterfaceError(interface.path, f"reward.{missing[0]}", "the field of the simulator's episode "
                                 "bookkeeping, which the learner needs to cut batches", detail="missing")
        self.cls, self.topic = message_class(reward.type), reward.topic
        self.readers = [number_reader(self.cls, path) for path in (reward.field, reward.episode_field,
                                                                     reward.step_field)]

    def __call__(self, msg) -> tuple[float, float, float]:
        """(reward, episode, steps done in the episode) of one reward message, as sent."""
        return tuple(read(msg) for read in self.readers)
