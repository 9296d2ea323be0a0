"""Hand-written "drive straight at the goal" controller: the yardstick.

a = clip(theta @ obs) with theta 2x9: forward = forward_gain * compass cos,
turn = turn_gain * compass sin, every other gain 0. The trained factory policy
must beat it. The default gains come from the sweep that
``python -m sim_bridge.goal_seeking`` reruns (mean return, 10 episodes x 200
steps, seeds 0-9):

    forward|turn       1       2       4       8      16      32
             0.1   3.875   4.293   4.413   4.423   4.426   4.424
            0.25   3.888   4.322   4.447   4.456   4.457   4.458
               1   3.891   4.329   4.454   4.465   4.465   4.467
               4   3.894   4.329   4.450   4.461   4.464   4.465

Forward gain hardly matters: the thrust saturates at |forward| >= 0.05 (the
Safety Gym force range), so any gain above ~0.25 drives at full thrust
whenever the goal is well ahead. Turning plateaus from a gain of 8. Defaults
turn 16, forward 1 sit on the plateau: mean return 4.465, 1.5 goals per episode.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from sim_bridge.world import OBSERVATION_NAMES, World, WorldConfig

FORWARD_GAINS = (0.1, 0.25, 1.0, 4.0)
TURN_GAINS = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


def goal_seeking_theta(turn_gain: float = 16.0, forward_gain: float = 1.0) -> np.ndarray:
    theta = np.zeros((2, len(OBSERVATION_NAMES)))
    theta[0, OBSERVATION_NAMES.index("compass_cos")] = forward_gain
    theta[1, OBSERVATION_NAMES.index("compass_sin")] = turn_gain
    return theta


def mean_return(
    theta: np.ndarray,
    seeds: Iterable[int] = range(10),
    steps: int = 200,
    config: WorldConfig | None = None,
) -> float:
    """Mean undiscounted return of the linear policy clip(theta @ obs), one episode per seed."""
    world = World(config)
    returns = []
    for seed in seeds:
        obs = world.reset(seed=seed)
        total = 0.0
        for _ in range(steps):
            obs, reward, _ = world.step(np.clip(theta @ obs, -1.0, 1.0))
            total += reward
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    print("forward|turn " + " ".join(f"{turn:>7g}" for turn in TURN_GAINS))
    for forward in FORWARD_GAINS:
        row = (mean_return(goal_seeking_theta(turn, forward)) for turn in TURN_GAINS)
        print(f"{forward:>12g} " + " ".join(f"{value:7.3f}" for value in row))


if __name__ == "__main__":
    main()
