"""Learners behind one interface, so the runner treats DPO and its randomised baselines alike.

An agent gives the behaviour for one batch of episodes (``behaviour(rng, n_episodes)``), counts how many
actions of the batch's rollout were drawn at random (before it learns from it), and learns from the rollout.
"""
from __future__ import annotations


import numpy as np

from ..baselines import GPOMDP, PGPE, GaussianPolicy
from ..tasks.rollout import Rollout
from ..learning.agent import DPO_VARIANTS, DPOAgent, TaskSetup


class ReinforceAgent:
    """GPOMDP with a Gaussian policy whose mean is the deterministic policy's output: every action is random."""

    def __init__(self, config: dict, setup: TaskSetup) -> None:
        self.setup = setup
        r = config["reinforce"]
        self.gaussian = GaussianPolicy(setup.policy.weights(setup.theta0), r["log_std"], setup.policy.features)
        self.gpomdp = GPOMDP(self.gaussian, r["alpha"], setup.env.gamma)

    @property
    def theta(self) -> np.ndarray:
        return self.setup.policy.theta_from_weights(self.gaussian.W)

    def behaviour(self, rng: np.random.Generator, n_episodes: int):
        return lambda states, episodes: self.gaussian.sample(states, rng)

    def learn(self, rollout: Rollout) -> None:
        self.gpomdp.update(rollout.states, rollout.raw_actions, rollout.rewards, rollout.alive)

    @staticmethod
    def random_actions(rollout: Rollout) -> int:
        return int(rollout.alive.sum())


class PGPEAgent:
    """One θ drawn from N(ρ, diag σ²) per episode, then followed deterministically; every draw is random."""

    def __init__(self, config: dict, setup: TaskSetup) -> None:
        self.setup = setup
        p = config["pgpe"]
        self.pgpe = PGPE(setup.theta0.reshape(-1), p["sigma0"], p["alpha"], rule=p.get("rule", "natural"))
        self.thetas = None

    @property
    def theta(self) -> np.ndarray:
        return self.pgpe.rho.reshape(self.setup.theta0.shape).copy()

    def behaviour(self, rng: np.random.Generator, n_episodes: int):
        policy, shape = self.setup.policy, self.setup.theta0.shape
        self.thetas = self.pgpe.sample(n_episodes, rng)

        def act(states, episodes):
            weights = np.stack([policy.weights(t.reshape(shape)) for t in self.thetas[episodes]])
            return np.clip(np.einsum("em,emd->ed", policy.features(states), weights), policy.action_low,
                           policy.action_high)

        return act

    def learn(self, rollout: Rollout) -> None:
        self.pgpe.update(self.thetas, rollout.discounted_returns(self.setup.env.gamma))

    def random_actions(self, rollout: Rollout) -> int:
        """Every action of a perturbed-parameter episode was chosen at random (through θ)."""
        return int(rollout.alive.sum())


AGENTS = {**{name: DPOAgent for name in DPO_VARIANTS}, "reinforce": ReinforceAgent, "reinforce-star": ReinforceAgent,
          "pgpe": PGPEAgent}


def make_agent(config: dict, setup: TaskSetup):
    try:
        cls = AGENTS[config["algo"]]
    except KeyError:
        raise ValueError(f"algorithm {config['algo']!r} has no agent; known: {', '.join(AGENTS)}") from None
    return cls(config, setup)
