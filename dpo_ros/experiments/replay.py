"""Replay a simulated robot run's policies on the world's own start sequence: what ``show`` draws and films.

Three policies are shown (thesis §6.5.3): the factory θ (the run's θ0) on the
healthy robot, the same θ with the run's fault (the point robot's compass
offset, the cart-pole's motor efficiency), and the θ the run had after K DPO
updates, with the fault. Run directories of the offline runner
(``summary.json``, ``thetas_seed<S>.json``) and of ``bringup`` (the same two
files, or ``config.json`` while unfinished) are read alike.

Episode e of every policy starts from ``World.reset(seed=...)`` with the same
seed — the run's seed itself for e = 0, i.e. exactly the first reset of
``World(seed)``, and ``[seed, e]`` after — so all policies meet the same start
yaw and first goal in each episode whatever happened in the one before. Goals
that follow a reached one come from the same sequence, but where they may land
depends on where the robot is (``goal_min_distance``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

from ..core import LinearPolicy
from .setups import SimulatedRobot, simulated_robot


@dataclass(frozen=True)
class ShownPolicy:
    label: str
    theta: np.ndarray
    fault: float  # the task's fault parameter in force: compass offset (°) or motor efficiency


@dataclass(frozen=True)
class EpisodeTrace:
    """One replayed episode; index 0 is the reset, index t the state after step t."""

    positions: np.ndarray  # (steps + 1, 2) robot centre, world frame
    goals: np.ndarray  # (steps + 1, 2) the goal in force at that instant
    rewards: np.ndarray  # (steps,)

    @property
    def ret(self) -> float:
        return float(self.rewards.sum())

    def goal_sequence(self) -> np.ndarray:
        """The distinct goals of the episode in order; all but the last were reached."""
        changed = np.flatnonzero(np.any(self.goals[1:] != self.goals[:-1], axis=1)) + 1
        return self.goals[np.r_[0, changed]]


@dataclass(frozen=True)
class ShowRun:
    config: dict
    seed: int
    iteration: int  # K: the learnt θ is the one after K updates
    iterations: int  # updates the run holds
    policies: tuple[ShownPolicy, ...]


def _run_config(run_dir: Path) -> dict:
    summary = run_dir / "summary.json"
    if summary.is_file():
        return json.loads(summary.read_text())["config"]
    config = run_dir / "config.json"  # a bringup run that has not finished yet
    if config.is_file():
        return json.loads(config.read_text())
    raise FileNotFoundError(f"{run_dir} holds neither summary.json nor config.json: not a run directory")


def _run_thetas(run_dir: Path, seed: Optional[int]) -> tuple[int, list]:
    available = sorted(int(p.stem.removeprefix("thetas_seed")) for p in run_dir.glob("thetas_seed*.json"))
    if not available:
        raise FileNotFoundError(f"{run_dir} holds no thetas_seed<S>.json (θ after every iteration)")
    if seed is None:
        seed = available[0]
    elif seed not in available:
        raise ValueError(f"{run_dir} has no seed {seed}; it holds {', '.join(map(str, available))}")
    return seed, json.loads((run_dir / f"thetas_seed{seed}.json").read_text())


def load_show_run(run_dir: Path, seed: Optional[int] = None, iteration: Optional[int] = None) -> ShowRun:
    """The three policies of a robot run: factory without and with its fault, θ after ``iteration`` updates
    (default: the last) with it."""
    run_dir = Path(run_dir)
    config = _run_config(run_dir)
    try:
        robot = simulated_robot(config["task"])
    except ValueError:
        raise ValueError(f"show replays simulated-robot runs; {run_dir} is a {config['task']} run") from None
    seed, thetas = _run_thetas(run_dir, seed)
    last = len(thetas) - 1
    iteration = last if iteration is None else iteration
    if not 0 <= iteration <= last:
        raise ValueError(f"--iteration must be in 0..{last} (θ after that many updates), got {iteration}")
    fault = float(config["env"][robot.fault_key])
    named = fault_name(robot, fault)
    factory = np.asarray(thetas[0], float)
    policies = (ShownPolicy("factory θ, no fault", factory, robot.healthy),
                ShownPolicy(f"factory θ, {named}", factory, fault),
                ShownPolicy(f"θ after {iteration} iterations, {named}", np.asarray(thetas[iteration], float),
                            fault))
    return ShowRun(config=config, seed=seed, iteration=iteration, iterations=last, policies=policies)


def fault_name(robot: SimulatedRobot, fault: float) -> str:
    return f"{fault:g}° fault" if robot.fault_key == "compass_offset_deg" else f"{robot.fault_key} {fault:g}"


def world_settings(env: dict, fault: float, task: str = "robot-adaptation") -> dict:
    """The run's world constants with the shown fault, in force from the first step.

    Keys of the task's env section that are no world constant (a fault schedule, say) are left out:
    a replay shows each policy under one fault throughout.
    """
    robot = simulated_robot(task)
    return {**{k: v for k, v in env.items() if k in robot.world_keys}, robot.fault_key: fault}


def episode_seed(seed: int, episode: int):
    return seed if episode == 0 else [seed, episode]


def replay_steps(policy: ShownPolicy, world_config: dict, seed: int, episodes: int, steps: int,
                 task: str = "robot-adaptation") -> Iterator[tuple[int, int, object, float]]:
    """Yield (episode, step, world, reward) after each reset (step 0, reward 0) and after every step.

    Actions are the controller's: ``LinearPolicy.act`` on one observation.
    """
    world = simulated_robot(task).world(world_settings(world_config, policy.fault, task), seed=seed)
    theta = policy.theta
    act = LinearPolicy(theta.shape[1], -np.ones(theta.shape[0]), np.ones(theta.shape[0])).act
    for episode in range(episodes):
        obs = world.reset(seed=episode_seed(seed, episode))
        yield episode, 0, world, 0.0
        for step in range(1, steps + 1):
            obs, reward, _ = world.step(act(theta, obs[None, :])[0])
            yield episode, step, world, reward


def record(policy: ShownPolicy, world_config: dict, seed: int, episodes: int, steps: int) -> list[EpisodeTrace]:
    """The recorded positions, goals and rewards of ``episodes`` replayed episodes."""
    positions = np.empty((episodes, steps + 1, 2))
    goals = np.empty_like(positions)
    rewards = np.zeros((episodes, steps + 1))
    for episode, step, world, reward in replay_steps(policy, world_config, seed, episodes, steps):
        positions[episode, step] = world.position
        goals[episode, step] = world.goal
        rewards[episode, step] = reward
    return [EpisodeTrace(positions[e], goals[e], rewards[e, 1:]) for e in range(episodes)]


def record_observations(policy: ShownPolicy, world_config: dict, seed: int, episodes: int, steps: int,
                        task: str) -> np.ndarray:
    """(episodes, steps + 1, N): the observation after each reset and each step (the cart-pole's joint readings)."""
    states = None
    for episode, step, world, _ in replay_steps(policy, world_config, seed, episodes, steps, task):
        obs = world.observation()
        if states is None:
            states = np.empty((episodes, steps + 1, len(obs)))
        states[episode, step] = obs
    return states
