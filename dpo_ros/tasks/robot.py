"""Robot Adaptation (thesis §6.3): the MuJoCo point robot as a batch-collecting task (``world_task.WorldTask``)."""
from __future__ import annotations

from sim_bridge.world import OBSERVATION_NAMES, World

from .world_task import MODES, WorldTask, task_world, world_settings

__all__ = ["MODES", "RobotAdaptation", "task_world", "world_settings"]


class RobotAdaptation(WorldTask):
    state_dim = len(OBSERVATION_NAMES)

    def __init__(self, world_config: dict, seed: int, episodes: int, steps: int, mode: str = "episodic") -> None:
        world = World(world_settings(world_config, episodes, steps), seed=seed)
        super().__init__(world, len(OBSERVATION_NAMES), 2, episodes, steps, mode)
