"""The cart-pole's factory policy: discrete LQR on the world linearised about the upright rest state.

The linear model is the control step itself (``frame_skip`` physics steps, pushes off), differentiated by
central differences of ``CartPoleWorld.step`` at s = 0, a = 0; the gain minimises Σ sᵀQs + R a² of that
model, Q and R from the task config's ``factory`` section. Nothing here is random: the shipped θ is a
function of the model and the weights alone.
"""
from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
import yaml

from sim_bridge.cartpole_world import OBSERVATION_NAMES, CartPoleWorld

from .config import resolve_config
from .references import discrete_lqr, robot_policy_return

EVALUATION_SEED = 1000  # the reported returns; episodes disjoint from the tuning and reported seeds
DIFFERENCE_STEP = 1e-6


def linearised_step(world_config: dict) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of s' ≈ A s + B a for one control step of the healthy world about s = 0, a = 0."""
    world = CartPoleWorld({**world_config, "push_period": 0, "motor_efficiency": 1.0, "fault_from_step": 0})
    n = len(OBSERVATION_NAMES)

    def step(state: np.ndarray, action: float) -> np.ndarray:
        world.set_state(state)
        return world.step([action])[0]

    a, h = np.zeros((n, n)), DIFFERENCE_STEP
    for i, e in enumerate(np.eye(n) * h):
        a[:, i] = (step(e, 0.0) - step(-e, 0.0)) / (2 * h)
    b = ((step(np.zeros(n), h) - step(np.zeros(n), -h)) / (2 * h))[:, None]
    return a, b


def cartpole_factory_policy(assignments=()) -> dict:
    config = resolve_config("cartpole-adaptation", "dpo", assignments)
    f, world = config["factory"], {k: v for k, v in config["env"].items() if k != "fault_at_iteration"}
    a, b = linearised_step(world)
    theta = discrete_lqr(a, b, np.diag(np.asarray(f["q"], float)), np.array([[float(f["r"])]]))
    theta = theta.round(6)
    steps, episodes = config["batch"]["steps"], f["evaluation_episodes"]
    healthy = {**world, "motor_efficiency": 1.0}
    faulty = {**world, "motor_efficiency": config["env"]["motor_efficiency"]}
    returns = {name: robot_policy_return(theta, w, EVALUATION_SEED, episodes, steps, world_class=CartPoleWorld)
               for name, w in (("return", healthy), ("faulty_return", faulty))}
    return {
        "theta": theta.tolist(),
        **returns,
        "evaluation": f"{episodes} episodes × {steps} steps of CartPoleWorld(seed={EVALUATION_SEED}), "
                      f"motor efficiency 1 and {faulty['motor_efficiency']:g}",
        "derivation": {"method": "discrete LQR on the control step linearised about upright rest (central "
                                 f"differences, h = {DIFFERENCE_STEP:g}, pushes off)",
                       "q": list(f["q"]), "r": f["r"], "a": a.round(6).tolist(), "b": b.round(6).tolist()},
    }


def write_cartpole_factory_policy(result: dict, out: Path, command: str) -> None:
    doc = {"command": command, "created": datetime.date.today().isoformat(), **result}
    with open(out, "w") as fh:
        fh.write("# Pre-fault cart-pole policy: discrete LQR on the linearised healthy world (see 'command').\n")
        yaml.safe_dump(doc, fh, sort_keys=False, width=120)
