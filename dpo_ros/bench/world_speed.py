"""How much World.step costs on top of the physics it runs.

Both sides drive the same model with the same actions for the same number of
physics steps (frame_skip per control step): ``World.step`` versus writing
``data.ctrl`` and calling ``mujoco.mj_step(model, data, frame_skip)``. They
take turns in blocks of control steps, and each side's fastest block sets its
rate, so other load on the machine slows both alike instead of biasing the
ratio.
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

from sim_bridge.world import World

_BLOCK = 500  # control steps per timed block


def measure_world_speed(steps: int) -> dict:
    """Control steps per second of World.step and of bare mj_step, and their ratio."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(steps, 2))
    world = World(seed=0)
    world.reset()
    model, frame_skip = world.model, world.config.frame_skip
    bare = mujoco.MjData(model)

    world_best = bare_best = float("inf")  # seconds per control step
    for start in range(0, steps, _BLOCK):
        block = actions[start:start + _BLOCK]

        begin = time.perf_counter()
        for action in block:
            world.step(action)
        world_best = min(world_best, (time.perf_counter() - begin) / len(block))

        begin = time.perf_counter()
        for action in block:
            bare.ctrl[:] = action
            mujoco.mj_step(model, bare, frame_skip)
        bare_best = min(bare_best, (time.perf_counter() - begin) / len(block))

    return {
        "steps": steps,
        "frame_skip": frame_skip,
        "world_steps_per_s": 1.0 / world_best,
        "bare_steps_per_s": 1.0 / bare_best,
        "overhead_ratio": world_best / bare_best,
        "overhead_us_per_step": (world_best - bare_best) * 1e6,
    }
