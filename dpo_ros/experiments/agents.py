"""Learners behind one interface, so the runner treats DPO and its randomised baselines alike.

An agent gives the behaviour for one batch of episodes (``behaviour(rng, n_episodes)``), counts how many
actions of the batch's rollout were drawn at random (before it learns from it), and learns from the rollout.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..adaptation import AdaptationLoop, Excitation, ExcitationConfig, Guard, GuardConfig, Step
from ..baselines import GPOMDP, PGPE, GaussianPolicy
from ..tasks.rollout import Rollout
from .setups import TaskSetup, make_dpo


class DPOAgent:
    """The deterministic learner: behaviour is clip(π_θ(s)), no random draw anywhere.

    Learning is one step of the adaptation loop (guard, DPO.update, decision) that the ROS learner runs too.
    """

    def __init__(self, config: dict, setup: TaskSetup) -> None:
        self.setup = setup
        self.dpo = make_dpo(config, setup)
        guard, excitation = config.get("guard", {}), config.get("excitation", {})
        self.loop = AdaptationLoop(self.dpo, Guard(GuardConfig(**guard)) if guard.get("enabled") else None,
                                   Excitation(ExcitationConfig(**excitation), self.dpo.config.max_step,
                                              setup.theta0.shape) if excitation.get("enabled") else None,
                                   config.get("iterations"))
        self.last_step: Optional[Step] = None

    @property
    def theta(self) -> np.ndarray:
        return self.dpo.theta

    @property
    def last_report(self):
        return self.last_step.report if self.last_step is not None else None

    def behaviour(self, rng: np.random.Generator, n_episodes: int):
        policy, theta = self.setup.policy, self.dpo.theta.copy()
        return lambda states, episodes: policy.act(theta, states)

    def learn(self, rollout: Rollout) -> None:
        self.last_step = self.loop.step(rollout.to_batch(), self.setup.returns(rollout))

    def random_actions(self, rollout: Rollout) -> int:
        """Executed actions of the rollout (collected by ``self.theta``) that clip(θ s) does not reproduce bit for
        bit, as the audit recomputes them: 0 unless something other than the policy acted."""
        batch = rollout.to_batch()
        expected = self.setup.policy.act(self.dpo.theta, batch.states)
        return int(np.sum(~np.all(expected == batch.actions, axis=1)))

    def visitation(self, rollout: Rollout, dims) -> np.ndarray:
        """Share of the batch's states in each cell of the grid projected on two dimensions."""
        coords = self.dpo.grid.coords(rollout.to_batch().states)[:, list(dims)]
        bins = self.dpo.grid.bins[list(dims)]
        counts = np.zeros(tuple(bins))
        np.add.at(counts, tuple(coords.T), 1.0)
        return counts / counts.sum()

    @property
    def model_failed_cells(self) -> int:
        """Cells of the last update whose estimator fell back (the MLE's solver failures)."""
        return self._model_total("failed_cells")

    @property
    def model_inaccurate_cells(self) -> int:
        """Cells of the last update whose rows came from an inaccurate ("almost solved") MLE solve."""
        return self._model_total("inaccurate_cells")

    def _model_total(self, key: str) -> int:
        report = self.last_report  # None when the guard skipped the update
        return 0 if report is None else int(sum(d.get(key, 0) for d in report.model.values()))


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


AGENTS = {"dpo": DPOAgent, "dpo-thesis": DPOAgent, "dpo-interval": DPOAgent, "dpo-linear": DPOAgent, "dpo-nav": DPOAgent,
          "dpo-nearest": DPOAgent, "reinforce": ReinforceAgent, "reinforce-star": ReinforceAgent, "pgpe": PGPEAgent}
# Presets the ROS learner may run: deterministic ones only.
DPO_VARIANTS = tuple(name for name, cls in AGENTS.items() if cls is DPOAgent)


def make_agent(config: dict, setup: TaskSetup):
    try:
        cls = AGENTS[config["algo"]]
    except KeyError:
        raise ValueError(f"algorithm {config['algo']!r} has no agent; known: {', '.join(AGENTS)}") from None
    return cls(config, setup)
