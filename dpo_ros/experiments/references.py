"""Best achievable returns, computed independently of DPO, to say how close a learned policy gets."""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.optimize import minimize

from ..core import LinearPolicy
from ..tasks.double_integrator import DoubleIntegrator, DoubleIntegratorConfig
from ..tasks.minigolf import Minigolf


def minigolf_optimal_values(env: Minigolf, n_states: int = 4001, n_actions: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon dynamic programming on a fine state grid, over a fine action grid.

    V_h(s) = max_a R(s') + γ V_{h−1}(s') · [s' not terminal], V_0 = 0, with V
    linearly interpolated between grid states. Returns (states, V_H).
    """
    c = env.config
    states = np.linspace(c.s_max / n_states, c.s_max, n_states)
    actions = np.linspace(c.action_low, c.action_high, n_actions)
    nxt = env.next_state(states[:, None], actions[None, :])
    reward = env.reward(nxt[..., None])
    alive = ~env.terminal(nxt[..., None])
    values = np.zeros(n_states)
    for _ in range(env.horizon):
        future = np.interp(np.clip(nxt, states[0], c.s_max), states, values)
        values = np.max(reward + env.gamma * np.where(alive, future, 0.0), axis=1)
    return states, values


def minigolf_optimal_return(env: Minigolf) -> float:
    """Expected optimal return for a start uniform in (0, s_max]."""
    _, values = minigolf_optimal_values(env)
    return float(values.mean())


def robot_policy_returns(theta: np.ndarray, world_config: dict, seed: int, episodes: int, steps: int,
                         continuous: bool = False, world_class=None) -> np.ndarray:
    """Undiscounted return of clip(θ s) in each ``steps``-long episode of World(seed)'s reset sequence.

    ``continuous``: one reset, then ``episodes`` back-to-back segments, as the
    learner sees them in continuous mode. A moving robot scores higher than one
    starting at rest, so the two modes need their own references. ``world_class``:
    the simulated robot (default the point robot's ``sim_bridge.world.World``).
    """
    if world_class is None:
        from sim_bridge.world import World as world_class

    world = world_class(world_config, seed=seed)
    totals = np.zeros(episodes)
    obs = world.reset()
    for episode in range(episodes):
        if episode and not continuous:
            obs = world.reset()
        for _ in range(steps):
            obs, reward, _ = world.step(np.clip(theta @ obs, -1.0, 1.0))
            totals[episode] += reward
    return totals


def robot_policy_return(theta: np.ndarray, world_config: dict, seed: int, episodes: int, steps: int,
                        continuous: bool = False, world_class=None) -> float:
    """Mean of ``robot_policy_returns``."""
    return float(robot_policy_returns(theta, world_config, seed, episodes, steps, continuous, world_class).mean())


def compass_corrected_theta(theta: np.ndarray, offset_deg: float) -> np.ndarray:
    """The exact fix of a compass offset for a robot policy: its two compass columns rotated back.

    Under the fault the compass reads R(offset)·c for the true (cos, sin) c, so
    θ with its compass block multiplied by R(−offset) acts on the faulty robot
    exactly as θ acts on the healthy one: the policy a full recovery means.
    """
    from sim_bridge.world import OBSERVATION_NAMES

    cols = [OBSERVATION_NAMES.index("compass_cos"), OBSERVATION_NAMES.index("compass_sin")]
    a = np.deg2rad(-offset_deg)
    rotation = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corrected = np.array(theta, float)
    corrected[:, cols] = corrected[:, cols] @ rotation
    return corrected


def linear_policy_return(env, policy, theta: np.ndarray, episodes: int, seed: int) -> tuple[float, float]:
    """Mean discounted return of clip(θ s) over ``episodes`` and its standard error.

    The same seed gives the same start states and noise for every θ (common
    random numbers), so differences between policies are measured precisely.
    """
    rng = np.random.default_rng(seed)
    states = env.reset(episodes, rng)
    total, alive = np.zeros(episodes), np.ones(episodes, bool)
    for t in range(env.horizon):
        states, rewards, terminal, _ = env.step(states, policy.act(theta, states))
        total += env.gamma**t * np.where(alive, rewards, 0.0)
        alive &= ~terminal
    return float(total.mean()), float(total.std(ddof=1) / np.sqrt(episodes))


def discrete_lqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    """Stationary (discounted) LQR gain K, u = K s, of s' = A s + B u with stage cost sᵀQs + uᵀRu."""
    p = solve_discrete_are(np.sqrt(gamma) * a, np.sqrt(gamma) * b, q, r)
    return -gamma * np.linalg.solve(r + gamma * b.T @ p @ b, b.T @ p @ a)


def lqr_gain(env: DoubleIntegrator) -> np.ndarray:
    """Stationary discounted LQR gain K (a = K s) of the unclipped system, from the Riccati equation."""
    return discrete_lqr(env.a_matrix, env.b_matrix, np.diag(env.q_diag), np.array([[env.config.r]]), env.gamma)


TEST_EPISODES, TEST_SEED = 400_000, 3  # the best linear policy's test episodes: final policies are scored on them too


def double_integrator_best_linear(env: DoubleIntegrator, search_episodes: int = 5000, refine_episodes: int = 100_000,
                                  test_episodes: int = TEST_EPISODES) -> dict:
    """Best clip(θ s) by a dense θ grid (common random numbers), refined by Nelder–Mead on more episodes.

    Clipping of states and actions makes the Riccati gain only a candidate, so
    it is simulated too; the winner's return is re-estimated on fresh noise
    (the search's own estimate is optimistically biased).
    """
    policy = LinearPolicy(env.state_dim, env.action_low, env.action_high)
    lqr = lqr_gain(env)
    grid = [np.array([[p, v]]) for p in np.linspace(-1.6, 0.0, 33) for v in np.linspace(-3.0, 0.0, 31)]
    scores = [linear_policy_return(env, policy, th, search_episodes, seed=1)[0] for th in grid + [lqr]]
    start = (grid + [lqr])[int(np.argmax(scores))]
    fit = minimize(lambda th: -linear_policy_return(env, policy, th.reshape(1, 2), refine_episodes, seed=2)[0],
                   start.reshape(-1), method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-5})
    best = fit.x.reshape(1, 2)
    value, se = linear_policy_return(env, policy, best, test_episodes, seed=TEST_SEED)
    lqr_value, lqr_se = linear_policy_return(env, policy, lqr, test_episodes, seed=TEST_SEED)
    return {"theta": best.tolist(), "return": value, "se": se, "lqr_theta": lqr.tolist(), "lqr_return": lqr_value,
            "lqr_se": lqr_se}


# double_integrator_best_linear(DoubleIntegrator()) with its defaults (≈ 1 CPU-minute), recorded so that
# plots need not recompute it; test_double_integrator checks it against a cheaper recomputation.
# The Riccati gain [[-0.8073, -1.7345]] scores −1.38606 on the same test noise: clipping barely matters.
DOUBLE_INTEGRATOR_BEST_LINEAR = {"theta": [[-0.8006, -1.7245]], "return": -1.3860, "se": 0.0012}


def final_policy_returns(summary: dict, episodes: int = TEST_EPISODES) -> np.ndarray:
    """Return of each seed's final θ of a Double Integrator run on the best linear policy's test
    episodes (common random numbers): comparable with its −1.386 without the noise of a batch."""
    config = summary["config"]
    if config["task"] != "double-integrator":
        raise ValueError(f"final-policy returns are defined for double-integrator runs, not {config['task']!r}")
    env = DoubleIntegrator(DoubleIntegratorConfig(**config["env"]))
    policy = LinearPolicy(env.state_dim, env.action_low, env.action_high)
    return np.array([linear_policy_return(env, policy, policy.check_theta(theta), episodes, TEST_SEED)[0]
                     for theta in summary["theta_final"]])


def task_references(config: dict) -> dict:
    """Reference lines for a task's learning figure: {label: (value, linestyle, colour)}."""
    if config["task"] != "double-integrator":
        return {}
    env_config = DoubleIntegratorConfig(**config["env"])
    best = (DOUBLE_INTEGRATOR_BEST_LINEAR if env_config == DoubleIntegratorConfig()
            else double_integrator_best_linear(DoubleIntegrator(env_config)))
    return {"best linear policy": (best["return"], "--", "0.4")}
