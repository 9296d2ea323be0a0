"""Minigolf (thesis §6.1) and the batched rollout."""
import numpy as np
import pytest

from dpo_ros.core import StateGrid
from dpo_ros.core.point_models import build_point_mdp
from dpo_ros.tasks.minigolf import Minigolf, MinigolfConfig
from dpo_ros.tasks.rollout import rollout

ENV = Minigolf()


def test_friction_by_hand():
    # friction(s) = 0.131 + (0.19 - 0.131)/20 · s = 0.131 + 0.00295 s
    np.testing.assert_allclose(ENV.friction(np.array([0.0, 10.0, 20.0])), [0.131, 0.1605, 0.19], atol=1e-15)


def test_one_step_by_hand():
    # s = 10, a = 3: friction = 0.131 + 0.059/20·10 = 0.1605
    #   d = 5/7 · 0.1605 · 9.81 = 1.12464642857...
    #   t = a/d, s' = s - a t + ½ d t² = s - a²/(2d) = 10 - 9/2.24929285714 = 10 - 4.0012575... = 5.9987424619...
    nxt, r, term, executed = ENV.step(np.array([[10.0]]), np.array([[3.0]]))
    d = 5 / 7 * 0.1605 * 9.81
    assert d == pytest.approx(1.1246464285714286, rel=1e-14)
    assert nxt[0, 0] == pytest.approx(10 - 9 / (2 * d), rel=1e-14)
    assert nxt[0, 0] == pytest.approx(5.998742461916603, rel=1e-12)
    # the literal kinematics with t = a/d agree
    t = 3 / d
    assert nxt[0, 0] == pytest.approx(10 - 3 * t + 0.5 * d * t**2, rel=1e-12)
    assert r[0] == -1.0 and not term[0] and executed[0, 0] == 3.0


@pytest.mark.parametrize("s_next, reward, terminal, failed", [
    (3.0, -1.0, False, False),       # still on the course
    (1e-12, -1.0, False, False),     # > 0: not yet in the hole
    (0.0, 0.0, True, False),         # exactly at the hole
    (-2.0, 0.0, True, False),        # in [-4, 0]: holed
    (-4.0, 0.0, True, False),        # edge of the hole: still holed
    (-4.0001, -100.0, True, True),   # overshoot: failure
    (-30.0, -100.0, True, True),
])
def test_reward_cases(s_next, reward, terminal, failed):
    s = np.array([[s_next]])
    assert ENV.reward(s)[0] == reward
    assert bool(ENV.terminal(s)[0]) is terminal
    assert bool(ENV.failed(s)[0]) is failed


def test_step_reaching_each_outcome():
    # a chosen so that s - a²/(2d(s)) hits a target: a = sqrt(2 d(s) (s - target))
    s = np.array([[10.0], [5.0], [3.0]])
    targets = np.array([5.0, -2.0, -6.0])
    d = 5 / 7 * ENV.friction(s[:, 0]) * 9.81
    a = np.sqrt(2 * d * (s[:, 0] - targets))[:, None]
    nxt, r, term, _ = ENV.step(s, a)
    np.testing.assert_allclose(nxt[:, 0], targets, atol=1e-12)
    np.testing.assert_array_equal(r, [-1.0, 0.0, -100.0])
    np.testing.assert_array_equal(term, [False, True, True])
    np.testing.assert_array_equal(ENV.failed(nxt), [False, False, True])


def test_action_clipping_to_box():
    s = np.array([[10.0], [10.0], [10.0]])
    nxt, _, _, executed = ENV.step(s, np.array([[10.0], [-3.0], [5.0]]))
    np.testing.assert_array_equal(executed[:, 0], [5.0, 1e-5, 5.0])
    assert nxt[0, 0] == nxt[2, 0]  # a = 10 acts as a = 5
    d = 5 / 7 * 0.1605 * 9.81
    assert nxt[1, 0] == pytest.approx(10 - 1e-10 / (2 * d), rel=1e-15)
    # next_state clips too (DPO's reward_fn/terminal_fn see the same physics)
    np.testing.assert_array_equal(ENV.next_state(s, np.array([[10.0], [-3.0], [5.0]])), nxt)


def test_states_above_s_max_are_capped():
    nxt = ENV.next_state(np.array([[25.0]]), np.array([[1e-5]]))
    assert nxt[0, 0] == 20.0


class FixedUniform:
    """Stands in for a Generator: rng.random(n) returns the given values."""

    def __init__(self, values):
        self.values = np.asarray(values, float)

    def random(self, n):
        assert n == len(self.values)
        return self.values.copy()


def test_start_states_in_open_closed_interval():
    s = ENV.reset(20000, np.random.default_rng(0))
    assert s.shape == (20000, 1)
    assert s.min() > 0.0 and s.max() <= 20.0
    # u = 0 -> 20 exactly; the largest u < 1 -> the smallest positive start, never 0
    edge = ENV.reset(2, FixedUniform([0.0, np.nextafter(1.0, 0.0)]))
    assert edge[0, 0] == 20.0 and 0.0 < edge[1, 0] < 1e-14


def test_task_model_matches_environment():
    tm = ENV.task_model()
    s2 = np.array([[3.0], [-1.0], [-5.0]])
    np.testing.assert_array_equal(tm.reward_fn(None, None, s2), ENV.reward(s2))
    np.testing.assert_array_equal(tm.terminal_fn(s2), [False, True, True])


# ---------------------------------------------------------------------------------------------
# rollout: a 3-episode case by hand (horizon 4, γ = 0.9)
#   episode 0 starts at 10: 10 -> 5 (-1), 5 -> 2 (-1), 2 -> -2 (0, holed)   return -1 - .9 + 0 = -1.9
#   episode 1 starts at 3:  3 -> -6 (-100, overshoot: failure)              return -100
#   episode 2 starts at 20 and barely moves (a = 0 -> clipped 1e-5): cut at the horizon
#            -1 four times:                                                 return -(1 + .9 + .81 + .729) = -3.439
# ---------------------------------------------------------------------------------------------
PLAN = {10.0: 5.0, 5.0: 2.0, 2.0: -2.0, 3.0: -6.0}


def scripted(env):
    def behaviour(states, t):
        s = states[:, 0]
        out = np.zeros_like(s)
        for k, (start, target) in enumerate(PLAN.items()):
            near = np.abs(s - start) < 1e-6
            d = 5 / 7 * env.friction(s[near]) * 9.81
            out[near] = np.sqrt(2 * d * (s[near] - target))
        return out[:, None]  # states near 20 get a = 0 (executed as 1e-5)
    return behaviour


def hand_rollout():
    env = Minigolf(MinigolfConfig(horizon=4, gamma=0.9))
    # reset: s = 20 (1 - u) -> u = .5, .85, 0 give 10, 3, 20
    return env, rollout(env, scripted(env), 3, FixedUniform([0.5, 0.85, 0.0]))


def test_rollout_alive_mask_rewards_and_returns():
    env, ro = hand_rollout()
    assert ro.states.shape == (3, 4, 1) and ro.actions.shape == (3, 4, 1) and ro.rewards.shape == (3, 4)
    np.testing.assert_array_equal(ro.alive, [[1, 1, 1, 0], [1, 0, 0, 0], [1, 1, 1, 1]])
    np.testing.assert_array_equal(ro.rewards, [[-1, -1, 0, 0], [-100, 0, 0, 0], [-1, -1, -1, -1]])
    np.testing.assert_array_equal(ro.terminal, [[0, 0, 1, 0], [1, 0, 0, 0], [0, 0, 0, 0]])
    np.testing.assert_array_equal(ro.failed, [False, True, False])
    np.testing.assert_allclose(ro.states[0, :3, 0], [10, 5, 2], atol=1e-9)
    np.testing.assert_allclose(ro.next_states[0, :3, 0], [5, 2, -2], atol=1e-9)
    np.testing.assert_allclose(ro.discounted_returns(0.9), [-1.9, -100.0, -3.439], atol=1e-12)
    np.testing.assert_allclose(ro.discounted_returns(1.0), [-2.0, -100.0, -4.0])
    # raw vs executed action: episode 2 asked for 0, got the lower bound
    np.testing.assert_array_equal(ro.raw_actions[2, :, 0], 0.0)
    np.testing.assert_array_equal(ro.actions[2, :, 0], 1e-5)


def test_rollout_to_batch_order_and_bookkeeping():
    env, ro = hand_rollout()
    b = ro.to_batch()
    assert len(b) == 8
    np.testing.assert_array_equal(b.episode, [0, 0, 0, 1, 2, 2, 2, 2])
    np.testing.assert_array_equal(b.timestep, [0, 1, 2, 0, 0, 1, 2, 3])
    np.testing.assert_array_equal(b.terminal, [0, 0, 1, 1, 0, 0, 0, 0])  # a horizon cut is not terminal
    np.testing.assert_array_equal(b.rewards, [-1, -1, 0, -100, -1, -1, -1, -1])
    np.testing.assert_allclose(b.states[:4, 0], [10, 5, 2, 3], atol=1e-9)
    # consecutive steps of an episode chain: s_{t+1} = s'_t
    same = b.episode[1:] == b.episode[:-1]
    np.testing.assert_array_equal(b.states[1:][same], b.next_states[:-1][same])
    # the batch builds a δ-MDP on the Minigolf grid (terminal -> sink)
    mdp = build_point_mdp(b, StateGrid([12], [0.0], [20.0], sink=True), env.task_model())
    assert mdp.n_actions == 8


def test_rollout_padding_holds_zero_reward():
    _, ro = hand_rollout()
    assert np.all(ro.rewards[~ro.alive] == 0.0)


def test_rollout_padding_is_zero():
    _, ro = hand_rollout()
    # episode 1 ended at t=0 in s' = -6: its padded steps are zero and masked
    assert not ro.alive[1, 1:].any()
    np.testing.assert_array_equal(ro.states[1, 1:, 0], 0.0)


def test_rollout_is_reproducible_with_the_same_seed():
    env = Minigolf()
    pol = lambda s, t: np.full((len(s), 1), 2.0)  # noqa: E731
    a = rollout(env, pol, 50, np.random.default_rng(5))
    b = rollout(env, pol, 50, np.random.default_rng(5))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.rewards, b.rewards)


# θ after each of four DPO updates (seed 0, 60 episodes a batch), as computed at main 495e5c5 (and adf3393)
# before the sorted-counts window, the projection's memo, its clip and its root function's floats: those
# change no bit. A deliberate change of the update's arithmetic updates these with its reason.
THETA_495E5C5 = [
    ["0x1.5d49831190efdp+0", "0x1.72b5f0bf02acap-1", "0x1.13edc295ec38bp+0", "0x1.22b95e346aa78p+0"],
    ["0x1.c3f9b27ebdc26p+0", "0x1.6bb9d1f6c0634p-2", "0x1.3429bd0527334p+0", "0x1.3eeab2e4a32e9p+0"],
    ["0x1.1a71b55bdee05p+1", "-0x1.812f2a83f3770p-3", "0x1.8fe584855c000p+0", "0x1.30dc8282821b0p+0"],
    ["0x1.3339a0bbb40a2p+1", "-0x1.5d4a8984c2740p-2", "0x1.8516a66c2291fp+0", "0x1.6bb65646b834ap+0"],
]


def test_minigolf_updates_are_bit_identical_to_495e5c5():
    from dpo_ros.experiments.agents import DPOAgent
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.runner import seed_streams
    from dpo_ros.experiments.setups import task_setup

    config = resolve_config("minigolf", "dpo", ["batch.episodes=60"])
    setup = task_setup(config, 0)
    agent = DPOAgent(config, setup)
    env_rng, algo_rng = seed_streams(0)
    for expected in THETA_495E5C5:
        agent.learn(setup.collect(agent.behaviour(algo_rng, setup.episodes), env_rng))
        assert [float(v).hex() for v in np.ravel(agent.theta)] == expected
