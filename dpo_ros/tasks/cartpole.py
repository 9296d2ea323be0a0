"""Cart-pole adaptation: the MuJoCo cart-pole with an actuator fault as a batch-collecting task
(``world_task.WorldTask``); the fault is the cart motor's efficiency (``sim_bridge.cartpole_world``)."""
from __future__ import annotations

from sim_bridge.cartpole_world import OBSERVATION_NAMES, CartPoleWorld

from .world_task import WorldTask, world_settings


class CartPoleAdaptation(WorldTask):
    state_dim = len(OBSERVATION_NAMES)

    def __init__(self, world_config: dict, seed: int, episodes: int, steps: int, mode: str = "episodic") -> None:
        world = CartPoleWorld(world_settings(world_config, episodes, steps), seed=seed)
        super().__init__(world, len(OBSERVATION_NAMES), 1, episodes, steps, mode)
