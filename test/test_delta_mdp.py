"""δ-MDP estimation (eq. 4.12, eq. 4.17) and value iteration (§4.3.3, eq. 4.13) on hand-computed cases."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.core import Batch, StateGrid, TaskModel, TransitionModelConfig, build_abstract_mdp, plan
from dpo_ros.core.pairs import DEFAULT_CHUNK_PAIRS, same_cell_pairs, unique_keys
from dpo_ros.core.point_models import build_point_mdp, delta_next, linear_next

from helpers import brute_force_point_mdp, make_mdp, random_batch, table

# ---------------------------------------------------------------------------------------------
# The hand example.  Grid [0, 3], 3 cells + sink:  X0 = [0,1)  X1 = [1,2)  X2 = [2,3]
#
#   j   s      a = Δ    s' = s + Δ   r     terminal
#   0   0.25   0.5      0.75         -1    no
#   1   0.5    1.0      1.5          -1    no
#   2   0.75   2.5      3.25         10    yes      (s' past 3: the goal)
#   3   1.25   0.5      1.75         -1    no
#   4   1.75   1.0      2.75         -1    no
#
# Visited cells: X0 (samples 0,1,2; k=3) and X1 (samples 3,4; k=2); X2 is never a start -> unknown.
# Columns: X0 -> 0, X1 -> 1, sink -> 2, unknown -> 3.   Fictitious samples: Σk² = 3² + 2² = 13.
#
# Fictitious successors s̃ + Δ_j over the states s̃ of j's cell:
#   a0 (Δ .5):  .75 1.0 1.25  -> X0 X1 X1        P = {X0: 1/3, X1: 2/3}   (1.0 is on a boundary -> X1)
#   a1 (Δ 1):   1.25 1.5 1.75 -> X1 X1 X1        P = {X1: 1}
#   a2 (Δ 2.5): terminal inherited from sample 2  P = {sink: 1}
#   a3 (Δ .5):  1.75 2.25     -> X1 X2(unknown)  P = {X1: 1/2, unk: 1/2}
#   a4 (Δ 1):   2.25 2.75     -> unknown          P = {unk: 1}
# ---------------------------------------------------------------------------------------------
S = np.array([[0.25], [0.5], [0.75], [1.25], [1.75]])
A = np.array([0.5, 1.0, 2.5, 0.5, 1.0])
R = np.array([-1.0, -1.0, 10.0, -1.0, -1.0])
T = np.array([False, False, True, False, False])
SINK, UNK = 2, 3


def hand_batch():
    return Batch.from_arrays(S, A, R, S + A[:, None], terminal=T)


def hand_grid():
    return StateGrid([3], [0.0], [3.0], sink=True)


# r(s̃, a, s̃') = s̃' + a  (depends on both the fictitious next state and the action of sample j)
REWARD_FN = TaskModel(reward_fn=lambda s, a, s2: s2[:, 0] + a[:, 0])


def test_hand_example_successor_probabilities():
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel())
    np.testing.assert_array_equal(mdp.cell_ids, [0, 1])
    np.testing.assert_array_equal(mdp.sample_cell, [0, 0, 0, 1, 1])
    assert mdp.n_cells == 2 and mdp.sink_col == SINK and mdp.unknown_col == UNK
    assert mdp.n_fictitious == 13
    assert not mdp.interval
    expected = {(0, 0): 1 / 3, (0, 1): 2 / 3, (1, 1): 1.0, (2, SINK): 1.0, (3, 1): 0.5, (3, UNK): 0.5,
                (4, UNK): 1.0}
    got = table(mdp)
    assert got.keys() == expected.keys()
    for key, p in expected.items():
        assert got[key] == pytest.approx(p, abs=1e-15)
    np.testing.assert_array_equal(mdp.prob_low, mdp.prob_high)
    # entries sorted by (row, col)
    assert list(zip(mdp.rows, mdp.cols)) == sorted(expected)


def test_hand_example_cell_mean_reward_without_reward_fn():
    # X0: mean(-1, -1, 10) = 8/3 for every action of X0; X1: mean(-1, -1) = -1
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel())
    np.testing.assert_allclose(mdp.reward, [8 / 3, 8 / 3, 8 / 3, -1, -1], rtol=0, atol=1e-15)


def test_hand_example_reward_fn_averages_fictitious_rewards():
    # r = s̃' + a, averaged over the fictitious successors listed above:
    #   a0: mean(.75, 1, 1.25) + .5 = 1.5      a1: mean(1.25, 1.5, 1.75) + 1 = 2.5
    #   a2: mean(2.75, 3, 3.25) + 2.5 = 5.5    a3: mean(1.75, 2.25) + .5 = 2.5    a4: mean(2.25, 2.75) + 1 = 3.5
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    np.testing.assert_allclose(mdp.reward, [1.5, 2.5, 5.5, 2.5, 3.5], rtol=0, atol=1e-14)


def test_reward_fn_receives_fictitious_start_states():
    # r = s̃: the mean over the cell's states, X0: (.25+.5+.75)/3 = .5 ; X1: (1.25+1.75)/2 = 1.5
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel(reward_fn=lambda s, a, s2: s[:, 0]))
    np.testing.assert_allclose(mdp.reward, [0.5, 0.5, 0.5, 1.5, 1.5], rtol=0, atol=1e-15)


def test_terminal_fn_decides_the_sink_per_fictitious_state():
    # terminal iff s̃' >= 3.  a2: s̃' = 2.75 (X2 unknown), 3.0 and 3.25 (terminal) -> {sink: 2/3, unk: 1/3};
    # nothing else reaches 3, so the other rows are unchanged.
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel(terminal_fn=lambda s2: s2[:, 0] >= 3))
    got = table(mdp)
    assert got[(2, SINK)] == pytest.approx(2 / 3) and got[(2, UNK)] == pytest.approx(1 / 3)
    assert {k for k in got if k[0] == 2} == {(2, SINK), (2, UNK)}
    assert got[(4, UNK)] == 1.0


def test_terminal_without_sink_raises():
    with pytest.raises(ValueError, match="sink"):
        build_point_mdp(hand_batch(), StateGrid([3], [0.0], [3.0]), TaskModel())


def test_probabilities_sum_to_one_per_action():
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel())
    np.testing.assert_allclose(np.bincount(mdp.rows, weights=mdp.prob_low), 1.0, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# plan on the hand example
# ---------------------------------------------------------------------------------------------
def test_plan_cell_mean_rewards_gamma_half_ties_and_unknown_at_lowest():
    # Q(a0) = 8/3 + γ(V0/3 + 2V1/3)   Q(a1) = 8/3 + γV1   Q(a2) = 8/3 (sink, value 0)
    # Q(a3) = -1 + γ(V1/2 + Vu/2)     Q(a4) = -1 + γVu    with Vu = min(V0, V1)
    # γ = 1/2: V1 = -1 + γV1 -> V1 = -2 (both a3 and a4: an exact tie, both kept); Vu = V1 = -2.
    # V0 = 8/3 via a2 (Q(a1) = 5/3, Q(a0) = 8/3 + (8/9 - 4/3)/2 = 22/9).
    # (Were unknowns valued 0 instead of the lowest known value, V1 would be -1 and only a4 optimal.)
    mdp = build_point_mdp(hand_batch(), hand_grid(), TaskModel())
    res = plan(mdp, gamma=0.5, epsilon=1e-13, tie_tolerance=1e-9)
    assert res.converged
    np.testing.assert_allclose(res.values, [8 / 3, -2.0], atol=1e-11)
    np.testing.assert_allclose(res.q, [22 / 9, 5 / 3, 8 / 3, -2, -2], atol=1e-11)
    np.testing.assert_array_equal(res.optimal, [False, False, True, True, True])


def test_plan_reward_fn_gamma_half_closed_form():
    # rewards (see above) 1.5 2.5 5.5 | 2.5 3.5.  Guess: V0 via a1, V1 via a4, V0 < V1 so Vu = V0:
    #   V0 = 2.5 + V1/2,  V1 = 3.5 + V0/2   ->  V0 = 17/3, V1 = 19/3   (V0 < V1 holds)
    # check the others: Q(a0) = 1.5 + (17/9 + 38/9)/2 = 41/9, Q(a2) = 11/2 < 17/3,
    #                   Q(a3) = 2.5 + (19/3 + 17/3)/4 = 11/2 < 19/3.
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    res = plan(mdp, gamma=0.5, epsilon=1e-13, tie_tolerance=1e-9)
    np.testing.assert_allclose(res.values, [17 / 3, 19 / 3], atol=1e-11)
    np.testing.assert_allclose(res.q, [41 / 9, 17 / 3, 11 / 2, 11 / 2, 19 / 3], atol=1e-11)
    np.testing.assert_array_equal(res.optimal, [False, True, False, False, True])


@pytest.mark.parametrize("horizon, values, q, optimal", [
    # H=1: immediate rewards only: V = (5.5, 3.5)
    (1, [5.5, 3.5], [1.5, 2.5, 5.5, 2.5, 3.5], [0, 0, 1, 0, 1]),
    # H=2 (γ=1), Vu = min(5.5, 3.5) = 3.5:
    #   Q(a0) = 1.5 + 5.5/3 + 2·3.5/3 = 17/3  Q(a1) = 2.5 + 3.5 = 6  Q(a2) = 5.5  -> V0 = 6
    #   Q(a3) = 2.5 + 3.5/2 + 3.5/2 = 6       Q(a4) = 3.5 + 3.5 = 7              -> V1 = 7
    (2, [6, 7], [17 / 3, 6, 5.5, 6, 7], [0, 1, 0, 0, 1]),
    # H=3, Vu = 6:  Q(a0) = 1.5 + 6/3 + 14/3 = 49/6  Q(a1) = 9.5  Q(a2) = 5.5
    #               Q(a3) = 2.5 + 7/2 + 6/2 = 9      Q(a4) = 3.5 + 6 = 9.5
    (3, [9.5, 9.5], [49 / 6, 9.5, 5.5, 9, 9.5], [0, 1, 0, 0, 1]),
])
def test_plan_finite_horizon_gamma_one(horizon, values, q, optimal):
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    res = plan(mdp, gamma=1.0, epsilon=1e-9, tie_tolerance=1e-9, horizon=horizon)
    assert res.sweeps == horizon and res.converged
    np.testing.assert_allclose(res.values, values, atol=1e-12)
    np.testing.assert_allclose(res.q, q, atol=1e-12)
    np.testing.assert_array_equal(res.optimal, np.array(optimal, bool))


def test_epsilon_stop_rule_eq_4_13():
    # Stops at the first sweep k with max_X |V_k - V_{k-1}| < ε.
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    eps = 1e-3
    res = plan(mdp, gamma=0.9, epsilon=eps, tie_tolerance=1e-9)
    k = res.sweeps
    assert res.converged and k > 3
    v = {h: plan(mdp, 0.9, eps, 1e-9, horizon=h).values for h in (k - 2, k - 1, k)}
    np.testing.assert_array_equal(v[k], res.values)  # same backups from V = 0
    assert np.max(np.abs(v[k] - v[k - 1])) < eps
    assert np.max(np.abs(v[k - 1] - v[k - 2])) >= eps


def test_max_sweeps_reports_not_converged():
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    res = plan(mdp, gamma=0.99, epsilon=1e-15, tie_tolerance=1e-9, max_sweeps=3)
    assert res.sweeps == 3 and not res.converged


@pytest.mark.parametrize("gamma, horizon", [(0.0, None), (1.5, None), (1.0, None), (-0.1, 5)])
def test_plan_rejects_bad_gamma(gamma, horizon):
    with pytest.raises(ValueError):
        plan(build_point_mdp(hand_batch(), hand_grid(), TaskModel()), gamma, 1e-6, 1e-6, horizon=horizon)


def test_tie_tolerance():
    # one cell, two actions straight to the sink, rewards 1 and 1 - 5e-7
    mdp = make_mdp([0, 0], [1.0, 1.0 - 5e-7], rows=[0, 1], cols=[1, 1], low=[1.0, 1.0])
    assert plan(mdp, 0.9, 1e-9, tie_tolerance=1e-6).optimal.tolist() == [True, True]
    assert plan(mdp, 0.9, 1e-9, tie_tolerance=1e-7).optimal.tolist() == [True, False]


def test_plan_geometric_closed_form_self_loop():
    # one cell, one action, reward 1, self loop: V = 1/(1-γ) = 10 for γ = 0.9
    mdp = make_mdp([0], [1.0], rows=[0], cols=[0], low=[1.0])
    res = plan(mdp, 0.9, 1e-12, 1e-9)
    assert res.values[0] == pytest.approx(10.0, abs=1e-9)


def test_unknown_successor_is_absorbing_at_lowest_known_value():
    # X0: reward 0, goes to unknown.  X1: reward -1, self loop -> V1 = -1/(1-γ) = -2 (γ = .5)
    # Vu = min(V0, V1).  V0 = 0 + γ Vu; if Vu = V1 = -2 then V0 = -1 > V1: consistent.
    mdp = make_mdp([0, 1], [0.0, -1.0], rows=[0, 1], cols=[3, 1], low=[1.0, 1.0])
    res = plan(mdp, 0.5, 1e-13, 1e-9)
    np.testing.assert_allclose(res.values, [-1.0, -2.0], atol=1e-11)


def test_optimal_set_always_contains_the_best_action_of_each_cell():
    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    res = plan(mdp, 0.9, 1e-9, 0.0)
    assert np.all(np.bincount(mdp.sample_cell, weights=res.optimal) >= 1)


# ---------------------------------------------------------------------------------------------
# Random batches: brute-force reference, Σk², chunking invariance
# ---------------------------------------------------------------------------------------------
TASKS = {
    "plain": TaskModel(),
    "reward": TaskModel(reward_fn=lambda s, a, s2: s2.sum(axis=1) * a[:, 0] - s[:, 0]),
    "terminal": TaskModel(terminal_fn=lambda s2: s2[:, 0] > 1.0),
}


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 25), dim=st.integers(1, 2),
       bins=st.integers(1, 4), task=st.sampled_from(sorted(TASKS)))
def test_point_mdp_matches_brute_force_and_is_chunk_invariant(seed, n, dim, bins, task):
    rng = np.random.default_rng(seed)
    batch = random_batch(rng, n, dim)
    grid = StateGrid([bins] * dim, np.zeros(dim), np.ones(dim), sink=True)
    model = TASKS[task]
    mdps = [build_point_mdp(batch, grid, model, chunk_pairs=c) for c in (1, 7, DEFAULT_CHUNK_PAIRS)]
    for other in mdps[1:]:
        for name in ("cell_ids", "sample_cell", "reward", "rows", "cols", "prob_low", "prob_high"):
            np.testing.assert_array_equal(getattr(other, name), getattr(mdps[0], name), err_msg=name)
        assert other.n_fictitious == mdps[0].n_fictitious
    mdp = mdps[0]
    probs, rewards, n_fict, visited = brute_force_point_mdp(batch, grid, model)
    np.testing.assert_array_equal(mdp.cell_ids, visited)
    assert mdp.n_fictitious == n_fict == int(np.sum(np.bincount(mdp.sample_cell) ** 2))
    got = table(mdp)
    assert got.keys() == probs.keys()
    for key in probs:
        assert got[key] == pytest.approx(probs[key], abs=1e-12)
    np.testing.assert_allclose(mdp.reward, rewards, rtol=1e-12, atol=1e-12)


def test_chunk_budget_smaller_than_a_cell_still_correct():
    # one cell of 6 samples = 36 pairs, budget 5: each chunk is one left sample with its 6 partners
    rng = np.random.default_rng(3)
    batch = random_batch(rng, 6, 1, terminal_rate=0.0, spread=0.9)
    grid = StateGrid([1], [0.0], [1.0], sink=True)
    a = build_point_mdp(batch, grid, TaskModel(), chunk_pairs=5)
    b = build_point_mdp(batch, grid, TaskModel())
    np.testing.assert_array_equal(a.prob_low, b.prob_low)
    assert a.n_fictitious == 36


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 60), budget=st.integers(1, 400))
def test_pair_chunks_cover_every_same_cell_pair_once_within_the_budget(seed, n, budget):
    # A cell bigger than the budget is split by left samples: every pair still appears exactly once,
    # each left sample's partners stay together (the targets' per-sample minimum needs that), and a
    # chunk exceeds the budget only when one left sample alone has more partners.
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, 3, n)
    seen = []
    for chunk in same_cell_pairs(cells, cells, chunk_pairs=budget):
        assert len(chunk.left) <= max(budget, int(np.bincount(cells).max()))
        starts = np.append(chunk.segment_starts, len(chunk.left))
        for a, b in zip(starts[:-1], starts[1:]):
            assert np.all(chunk.left[a:b] == chunk.left[a])
            assert sorted(chunk.right[a:b]) == sorted(np.flatnonzero(cells == cells[chunk.left[a]]))
        seen += list(zip(chunk.left.tolist(), chunk.right.tolist()))
    expected = [(i, j) for i in range(n) for j in range(n) if cells[i] == cells[j]]
    assert sorted(seen) == expected


def test_split_cell_gives_bit_identical_counts_and_rewards():
    # 40 samples in one cell, budget 100: units of 2 left samples, most starting mid-cell — a per-chunk
    # partial sum added to the running one would round differently from one sequential pass.
    rng = np.random.default_rng(11)
    batch = random_batch(rng, 40, 1, terminal_rate=0.0, spread=0.9)
    grid = StateGrid([1], [0.0], [1.0], sink=True)
    task = TaskModel(reward_fn=lambda s, a, s2: np.sin(7 * s2[:, 0]) * a[:, 0] + s[:, 0] / 3)
    whole, split = (build_point_mdp(batch, grid, task, chunk_pairs=c) for c in (DEFAULT_CHUNK_PAIRS, 100))
    for name in ("rows", "cols", "prob_low", "reward"):
        np.testing.assert_array_equal(getattr(split, name), getattr(whole, name), err_msg=name)


# ---------------------------------------------------------------------------------------------
# The linear model (eq. 4.17) on a noise-free linear system f(s, a) = A s + B a
# ---------------------------------------------------------------------------------------------
A_MAT = np.array([[1.0, 0.1], [-0.2, 0.9]])
B_MAT = np.array([[0.05], [0.1]])


def linear_batch(n=60, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, size=(n, 2))
    a = rng.uniform(-1, 1, size=(n, 1))
    return Batch.from_arrays(s, a, -np.sum(s**2, axis=1), s @ A_MAT.T + a @ B_MAT.T)


def test_linear_next_reproduces_true_dynamics_for_all_same_cell_pairs():
    batch = linear_batch()
    grid = StateGrid([3, 3], [-1, -1], [1, 1])
    cells = grid.cells(batch.states)
    pairs = list(same_cell_pairs(cells, cells))
    i = np.concatenate([p.left for p in pairs])
    j = np.concatenate([p.right for p in pairs])
    assert len(i) == np.sum(np.bincount(cells) ** 2)
    truth = batch.states[i] @ A_MAT.T + batch.actions[j] @ B_MAT.T  # f(s̃_i, a_j)
    np.testing.assert_allclose(linear_next(A_MAT)(batch, i, j), truth, rtol=0, atol=1e-14)
    # the delta model is wrong here (A != I): that is what the linear model fixes
    off = i != j
    assert np.max(np.abs(delta_next(batch, i[off], j[off]) - truth[off])) > 1e-3


def test_linear_model_mdp_equals_mdp_of_true_dynamics():
    batch = linear_batch()
    grid = StateGrid([3, 3], [-1, -1], [1, 1])
    mdp = build_abstract_mdp(TransitionModelConfig("linear", a_matrix=tuple(map(tuple, A_MAT))), batch, grid,
                             TaskModel())
    probs, _, _, _ = brute_force_point_mdp(batch, grid, TaskModel(),
                                           next_fn=lambda s, a: A_MAT @ s + B_MAT @ a)
    got = table(mdp)
    assert got.keys() == probs.keys()
    for key in probs:
        assert got[key] == pytest.approx(probs[key], abs=1e-12)


def test_linear_model_with_identity_is_the_delta_model():
    batch = linear_batch()
    grid = StateGrid([3, 3], [-1, -1], [1, 1])
    lin = build_point_mdp(batch, grid, TaskModel(), linear_next(np.eye(2)))
    delta = build_point_mdp(batch, grid, TaskModel(), delta_next)
    np.testing.assert_array_equal(lin.cols, delta.cols)
    np.testing.assert_array_equal(lin.prob_low, delta.prob_low)


def test_transition_model_config_validation():
    with pytest.raises(ValueError):
        TransitionModelConfig("mle-typo")
    with pytest.raises(ValueError):
        TransitionModelConfig("linear")


def test_evaluate_policy_hand_example_uniform_behaviour_horizon_two():
    # The behaviour takes every action of its cell with equal weight (1/3 in X0, 1/2 in X1); rewards of
    # REWARD_FN 1.5 2.5 5.5 | 2.5 3.5.  H=1: V = (9.5/3, 3).  H=2, Vu = min = 3:
    #   Q(a0) = 1.5 + (9.5/3)/3 + 2·3/3 = 41/9, Q(a1) = 2.5 + 3 = 11/2, Q(a2) = 11/2 (sink)  -> V0 = 140/27
    #   Q(a3) = 2.5 + 3/2 + 3/2 = 11/2, Q(a4) = 3.5 + 3 = 13/2                                -> V1 = 6
    from dpo_ros.core.planner import evaluate_policy

    mdp = build_point_mdp(hand_batch(), hand_grid(), REWARD_FN)
    weights = np.array([1 / 3, 1 / 3, 1 / 3, 1 / 2, 1 / 2])
    np.testing.assert_allclose(evaluate_policy(mdp, weights, 1.0, 1e-9, horizon=1), [9.5 / 3, 3.0], atol=1e-12)
    np.testing.assert_allclose(evaluate_policy(mdp, weights, 1.0, 1e-9, horizon=2), [140 / 27, 6.0], atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.5, 0.9]))
def test_evaluating_the_greedy_policy_gives_the_planned_values(seed, gamma):
    # Discounted and converged, the greedy policy of the planned Q is stationary and optimal. (With a finite
    # horizon the optimal action may change with the steps to go, so a stationary policy can score less.)
    from dpo_ros.core.planner import evaluate_policy

    batch = random_batch(np.random.default_rng(seed), 40, 1)
    mdp = build_point_mdp(batch, StateGrid([4], [-1.0], [1.0], sink=True), TaskModel())
    res = plan(mdp, gamma, 1e-12, 1e-9)
    greedy = np.zeros(len(batch))
    for cell in range(mdp.n_cells):  # one-hot on the first best action of each cell
        members = np.flatnonzero(mdp.sample_cell == cell)
        greedy[members[np.argmax(res.q[members])]] = 1.0
    np.testing.assert_allclose(evaluate_policy(mdp, greedy, gamma, 1e-12), res.values, atol=1e-8)


def test_own_rewards_give_each_abstract_action_its_sample_reward():
    # Cell means would be (-1 -1 10)/3 = 8/3 for a0..a2 and -1 for a3, a4; own rewards are R itself.
    cell = build_point_mdp(hand_batch(), hand_grid(), TaskModel()).reward
    own = build_point_mdp(hand_batch(), hand_grid(), TaskModel(own_rewards=True)).reward
    np.testing.assert_allclose(cell, [8 / 3, 8 / 3, 8 / 3, -1, -1])
    np.testing.assert_array_equal(own, R)


@settings(max_examples=60, deadline=None)
@given(keys=st.lists(st.integers(-2**40, 2**40), max_size=60), small=st.booleans())
def test_unique_keys_is_np_unique(keys, small):
    keys = np.array(keys, np.int64) % 7 if small else np.array(keys, np.int64)  # small: many repeats
    expect, expect_inverse = np.unique(keys, return_inverse=True)
    np.testing.assert_array_equal(unique_keys(keys), expect)
    got, inverse = unique_keys(keys, inverse=True)
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(inverse, expect_inverse.ravel())
