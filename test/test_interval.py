"""Bounded δ-MDP (eqs. 4.20, 4.23-4.24) and pessimistic interval value iteration (§2.4.1, eq. 2.29)."""
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from dpo_ros.core import Batch, StateGrid, TaskModel, plan
from dpo_ros.core.interval_model import build_interval_mdp
from dpo_ros.core.planner import pessimistic_probabilities
from dpo_ros.core.point_models import build_point_mdp

from helpers import make_mdp, random_batch, table

# ---------------------------------------------------------------------------------------------
# 1-D hand example.  Grid [0, 3], 3 cells + sink, L_Δ = 0.5, terminal iff s' >= 3, r = s'.
#
#   j  s     s'     Δ      cell
#   0  0.25  0.65   +0.4   X0
#   1  0.75  1.75   +1.0   X0      |s0 - s1| = 0.5 -> box half-width 0.25
#   2  1.5   2.7    +1.2   X1
#   3  1.9   1.7    -0.2   X1      |s2 - s3| = 0.4 -> box half-width 0.2
#
# Columns: X0 -> 0, X1 -> 1, sink -> 2, unknown (X2) -> 3.
#   a0: s̃=.25 -> point .65 (X0);   s̃=.75 -> [0.9, 1.4] straddles X0|X1
#       low  {X0: 1/2, X1: 0}      high {X0: 1, X1: 1/2}
#   a1: s̃=.25 -> [1.0, 1.5] entirely in X1 (1.0 belongs to X1);  s̃=.75 -> point 1.75 (X1)
#       low = high = {X1: 1}
#   a2: s̃=1.5 -> point 2.7 (X2: unknown);  s̃=1.9 -> [2.9, 3.3]: corner 3.3 terminal, 2.9 not -> {sink, unk}
#       low  {sink: 0, unk: 1/2}   high {sink: 1/2, unk: 1}
#   a3: s̃=1.5 -> [1.1, 1.5] (X1);  s̃=1.9 -> point 1.7 (X1)     low = high = {X1: 1}
# Pessimistic reward = mean over fictitious samples of the lowest corner reward:
#   a0: (.65 + .9)/2 = .775   a1: (1.0 + 1.75)/2 = 1.375   a2: (2.7 + 2.9)/2 = 2.8   a3: (1.1 + 1.7)/2 = 1.4
# ---------------------------------------------------------------------------------------------
S1 = np.array([[0.25], [0.75], [1.5], [1.9]])
NS1 = np.array([[0.65], [1.75], [2.7], [1.7]])
TASK1 = TaskModel(reward_fn=lambda s, a, s2: s2[:, 0], terminal_fn=lambda s2: s2[:, 0] >= 3)


def hand_1d(lipschitz=0.5, task=TASK1):
    batch = Batch.from_arrays(S1, [1.0, 2.0, 3.0, 4.0], np.zeros(4), NS1)
    return build_interval_mdp(batch, StateGrid([3], [0.0], [3.0], sink=True), task, lipschitz)


def test_hand_1d_lower_and_upper_probabilities():
    mdp = hand_1d()
    assert mdp.interval and mdp.n_fictitious == 8
    low = {(0, 0): .5, (0, 1): 0, (1, 1): 1, (2, 2): 0, (2, 3): .5, (3, 1): 1}
    high = {(0, 0): 1, (0, 1): .5, (1, 1): 1, (2, 2): .5, (2, 3): 1, (3, 1): 1}
    assert table(mdp, "prob_low") == pytest.approx(low)
    assert table(mdp, "prob_high") == pytest.approx(high)
    assert list(zip(mdp.rows, mdp.cols)) == sorted(high)


def test_hand_1d_pessimistic_corner_reward():
    np.testing.assert_allclose(hand_1d().reward, [0.775, 1.375, 2.8, 1.4], atol=1e-12)


def test_hand_1d_without_reward_fn_uses_cell_mean():
    batch = Batch.from_arrays(S1, [1.0, 2.0, 3.0, 4.0], [1.0, 3.0, -2.0, 0.0], NS1)
    mdp = build_interval_mdp(batch, StateGrid([3], [0.0], [3.0], sink=True), TaskModel(), 0.5)
    np.testing.assert_allclose(mdp.reward, [2.0, 2.0, -1.0, -1.0])


def test_hand_2d_box_straddling_four_cells():
    # Grid [0,2]^2, unit cells, ids (cx, cy) -> 2cx + cy.  Visited: id 0 -> col 0, id 2 -> col 1;
    # sink col 2, unknown col 3 (ids 1 and 3).  L = 0.5.
    #   j  s           s'          cell
    #   0  (.2, .2)    (.7, .7)    id 0     |s0 - s1| = .4√2 -> half-width .2√2 ≈ .283
    #   1  (.6, .6)    (.6, 1.5)   id 0
    #   2  (1.5, .5)   (1.5, .5)   id 2
    # a0: s̃0 -> point (.7,.7) id 0;  s̃1 -> centre (1.1,1.1), box [.817,1.383]^2 touches ids 0,1,2,3
    #     -> cols {0, 1, 3}:  low {0: 1/2}, high {0: 1, 1: 1/2, 3: 1/2}
    # a1: s̃0 -> centre (.2, 1.1), box x [-.08,.48] (clipped to cx 0), y [.82,1.38] -> ids 0, 1 -> cols {0, 3}
    #     s̃1 -> point (.6, 1.5) id 1 -> unknown:  low {3: 1/2}, high {0: 1/2, 3: 1}
    # a2: alone in its cell: low = high = {1: 1}
    s = np.array([[0.2, 0.2], [0.6, 0.6], [1.5, 0.5]])
    ns = np.array([[0.7, 0.7], [0.6, 1.5], [1.5, 0.5]])
    batch = Batch.from_arrays(s, np.zeros(3), np.zeros(3), ns)
    mdp = build_interval_mdp(batch, StateGrid([2, 2], [0, 0], [2, 2], sink=True), TaskModel(), 0.5)
    low = {(0, 0): .5, (0, 1): 0, (0, 3): 0, (1, 0): 0, (1, 3): .5, (2, 1): 1}
    high = {(0, 0): 1, (0, 1): .5, (0, 3): .5, (1, 0): .5, (1, 3): 1, (2, 1): 1}
    assert table(mdp, "prob_low") == pytest.approx(low)
    assert table(mdp, "prob_high") == pytest.approx(high)


def test_negative_lipschitz_raises():
    with pytest.raises(ValueError):
        hand_1d(lipschitz=-0.1)


TASKS = {
    "plain": TaskModel(),
    "reward": TaskModel(reward_fn=lambda s, a, s2: 2.0 * s2[:, 0] - s2.sum(axis=1) * 0.5 + a[:, 0]),
    "terminal": TaskModel(terminal_fn=lambda s2: s2[:, 0] > 1.0),
}


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 25), dim=st.integers(1, 2), bins=st.integers(1, 4),
       task=st.sampled_from(sorted(TASKS)))
def test_lipschitz_zero_reduces_to_delta_model_exactly(seed, n, dim, bins, task):
    batch = random_batch(np.random.default_rng(seed), n, dim)
    grid = StateGrid([bins] * dim, np.zeros(dim), np.ones(dim), sink=True)
    point = build_point_mdp(batch, grid, TASKS[task])
    box = build_interval_mdp(batch, grid, TASKS[task], 0.0)
    for name in ("cell_ids", "sample_cell", "rows", "cols", "reward"):
        np.testing.assert_array_equal(getattr(box, name), getattr(point, name), err_msg=name)
    np.testing.assert_array_equal(box.prob_low, point.prob_low)
    np.testing.assert_array_equal(box.prob_high, point.prob_low)
    assert box.n_fictitious == point.n_fictitious


def _dense(mdp, which):
    out = np.zeros((mdp.n_actions, mdp.n_cells + 2))
    np.add.at(out, (mdp.rows, mdp.cols), getattr(mdp, which))
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 25), dim=st.integers(1, 2), bins=st.integers(1, 5),
       lips=st.tuples(st.floats(0, 2), st.floats(0, 2)), task=st.sampled_from(sorted(TASKS)))
def test_interval_bounds_are_consistent_nested_and_contain_the_delta_model(seed, n, dim, bins, lips, task):
    # The point successor s̃ + Δ is the box centre, so the delta model is a member of every interval set;
    # a larger L_Δ gives larger boxes: lower bounds can only drop, upper bounds only grow, and the
    # pessimistic reward (monotone reward -> corner minimum = box minimum) can only drop.
    batch = random_batch(np.random.default_rng(seed), n, dim)
    grid = StateGrid([bins] * dim, np.zeros(dim), np.ones(dim), sink=True)
    l_small, l_big = sorted(lips)
    small = build_interval_mdp(batch, grid, TASKS[task], l_small)
    big = build_interval_mdp(batch, grid, TASKS[task], l_big)
    point = _dense(build_point_mdp(batch, grid, TASKS[task]), "prob_low")
    tol = 1e-12
    for mdp in (small, big):
        lo, hi = _dense(mdp, "prob_low"), _dense(mdp, "prob_high")
        assert np.all(lo <= hi + tol)
        assert np.all(lo.sum(axis=1) <= 1 + tol) and np.all(hi.sum(axis=1) >= 1 - tol)
        assert np.all(lo <= point + tol) and np.all(point <= hi + tol)
    assert np.all(_dense(big, "prob_low") <= _dense(small, "prob_low") + tol)
    assert np.all(_dense(big, "prob_high") >= _dense(small, "prob_high") - tol)
    assert np.all(big.reward <= small.reward + 1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 25), dim=st.integers(1, 2), lips=st.floats(0, 1.5))
def test_interval_model_is_chunk_invariant(seed, n, dim, lips):
    batch = random_batch(np.random.default_rng(seed), n, dim)
    grid = StateGrid([3] * dim, np.zeros(dim), np.ones(dim), sink=True)
    task = TASKS["reward"]
    ref = build_interval_mdp(batch, grid, task, lips)
    for chunk in (1, 7):
        other = build_interval_mdp(batch, grid, task, lips, chunk_pairs=chunk)
        for name in ("rows", "cols", "prob_low", "prob_high", "reward"):
            np.testing.assert_array_equal(getattr(other, name), getattr(ref, name), err_msg=name)


# ---------------------------------------------------------------------------------------------
# pessimistic_probabilities (eq. 2.29)
# ---------------------------------------------------------------------------------------------
def test_pessimistic_probabilities_hand_example():
    # K = 3 cells, successor values v = [5, 1, 3, sink 0, unknown 1] (the sink/unknown are unused here).
    # Row 0: cols 0,1,2  low [.2 .1 .3]  high [.6 .4 .5]; free mass 1 - .6 = .4.
    #   worst first: col 1 (v=1) takes its room .3 -> .4; col 2 (v=3) takes the last .1 -> .4; col 0 stays .2
    # Row 1: cols 0,2  low [.5 0]  high [1 .5]: free .5 all to col 2 (v=3 < 5) -> [.5, .5]
    # Row 2: cols 0,1  low [0 0]  high [1 1]: all mass to col 1 (v=1 < 5) -> [0, 1];
    #        with equal values v0 = v1 the tie goes to the lower column -> [1, 0]
    mdp = make_mdp([0, 1, 2], np.zeros(3), rows=[0, 0, 0, 1, 1, 2, 2], cols=[0, 1, 2, 0, 2, 0, 1],
                   low=[.2, .1, .3, .5, 0, 0, 0], high=[.6, .4, .5, 1, .5, 1, 1])
    values = np.array([5.0, 1.0, 3.0, 0.0, 1.0])
    p = pessimistic_probabilities(mdp, values)
    np.testing.assert_allclose(p, [.2, .4, .4, .5, .5, 0, 1], atol=1e-15)
    tie = pessimistic_probabilities(mdp, np.array([2.0, 2.0, 3.0, 0.0, 2.0]))
    np.testing.assert_allclose(tie[5:], [1, 0])


def _random_interval_rows(rng, n_rows, n_cols):
    """Random supports, a member p per row, and bounds low <= p <= high around it."""
    rows, cols, member = [], [], []
    for r in range(n_rows):
        support = np.sort(rng.choice(n_cols, size=rng.integers(1, n_cols + 1), replace=False))
        p = rng.dirichlet(np.ones(len(support)))
        rows += [r] * len(support)
        cols += support.tolist()
        member += p.tolist()
    member = np.array(member)
    low = member * rng.uniform(0, 1, len(member)) * (rng.random(len(member)) < 0.7)
    high = np.minimum(1.0, member + rng.uniform(0, 1, len(member)) * (1 - member))
    return np.array(rows), np.array(cols), low, high, member


def _random_member(rng, rows, low, high):
    """A transition matrix inside [low, high] with rows summing to one, drawn at random."""
    p = low.copy()
    for r in np.unique(rows):
        idx = np.flatnonzero(rows == r)
        slack = 1.0 - p[idx].sum()
        for k in rng.permutation(idx):  # a random share of the free mass first ...
            add = min(high[k] - p[k], slack) * rng.random()
            p[k] += add
            slack -= add
        for k in rng.permutation(idx):  # ... then fill up so the row sums to one
            add = min(high[k] - p[k], slack)
            p[k] += add
            slack -= add
    return np.clip(p, low, high)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n_rows=st.integers(1, 6), n_cols=st.integers(1, 6))
@example(seed=605007, n_rows=4, n_cols=6)
def test_pessimistic_probabilities_are_the_worst_member(seed, n_rows, n_cols):
    rng = np.random.default_rng(seed)
    rows, cols, low, high, _ = _random_interval_rows(rng, n_rows, n_cols)
    mdp = make_mdp(np.zeros(n_rows, np.int64), np.zeros(n_rows), rows, cols, low, high, n_cells=max(n_cols - 2, 1))
    values = np.round(rng.normal(size=mdp.n_cells + 2), 1)  # rounding creates ties
    p = pessimistic_probabilities(mdp, values)
    assert np.all(p >= low - 1e-12) and np.all(p <= high + 1e-12)
    np.testing.assert_allclose(np.bincount(rows, weights=p, minlength=n_rows), 1.0, atol=1e-12)
    expect = np.bincount(rows, weights=p * values[cols], minlength=n_rows)
    for r in range(n_rows):  # the LP minimum of Σ p v over the interval set
        idx = np.flatnonzero(rows == r)
        # HiGHS's default feasibility tolerance (1e-7) lets it cross a bound by ~1e-7 and undercut the true
        # minimum by ~5e-8 (seed 605007, n_rows 4, n_cols 6): the reference must be tighter than the check
        lp = linprog(values[cols[idx]], A_eq=np.ones((1, len(idx))), b_eq=[1.0],
                     bounds=list(zip(low[idx], high[idx])), method="highs",
                     options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
        assert lp.status == 0
        assert expect[r] == pytest.approx(lp.fun, abs=1e-9)
    for _ in range(5):
        q = _random_member(rng, rows, low, high)
        assert np.all(expect <= np.bincount(rows, weights=q * values[cols], minlength=n_rows) + 1e-12)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), k=st.integers(1, 4), gamma=st.floats(0.3, 0.95))
def test_pessimistic_ivi_lower_bounds_every_member_mdp(seed, k, gamma):
    # V_pes <= V_M for every MDP M whose transitions lie in [low, high] (rows summing to one), and the
    # bound is attained by the member that pessimistic_probabilities picks at V_pes.
    rng = np.random.default_rng(seed)
    n_actions = int(rng.integers(k, 3 * k + 1))
    sample_cell = np.sort(np.concatenate([np.arange(k), rng.integers(0, k, n_actions - k)]))
    rows, cols, low, high, member = _random_interval_rows(rng, n_actions, k + 2)  # cells, sink, unknown
    reward = rng.uniform(-1, 1, n_actions)
    bmdp = make_mdp(sample_cell, reward, rows, cols, low, high, n_cells=k)
    pes = plan(bmdp, gamma, 1e-11, 1e-9)
    assert pes.converged
    members = [member] + [_random_member(rng, rows, low, high) for _ in range(6)]
    for m in members:
        assert np.all(m >= low - 1e-12) and np.all(m <= high + 1e-12)
        exact = plan(make_mdp(sample_cell, reward, rows, cols, m, n_cells=k), gamma, 1e-11, 1e-9)
        assert np.all(pes.values <= exact.values + 1e-7)
    successor = np.concatenate([pes.values, [0.0, pes.values.min()]])
    worst = pessimistic_probabilities(bmdp, successor)
    attained = plan(make_mdp(sample_cell, reward, rows, cols, worst, n_cells=k), gamma, 1e-11, 1e-9)
    np.testing.assert_allclose(attained.values, pes.values, atol=1e-7)


def test_degenerate_intervals_give_exact_value_iteration():
    rng = np.random.default_rng(7)
    rows, cols, _, _, member = _random_interval_rows(rng, 6, 5)
    sample_cell = np.array([0, 0, 1, 1, 2, 2])
    reward = rng.uniform(-1, 1, 6)
    exact = plan(make_mdp(sample_cell, reward, rows, cols, member, n_cells=3), 0.9, 1e-12, 1e-9)
    degenerate = plan(make_mdp(sample_cell, reward, rows, cols, member, member.copy(), n_cells=3), 0.9, 1e-12, 1e-9)
    np.testing.assert_allclose(degenerate.values, exact.values, atol=1e-12)
    np.testing.assert_array_equal(degenerate.optimal, exact.optimal)


def test_hand_1d_pessimistic_plan():
    # γ = 1/2 on the 1-D hand example (rewards .775 1.375 | 2.8 1.4).
    # X1: a3 self loop: V1 >= 1.4/(1-γ) = 2.8.   a2: reward 2.8, low {sink 0, unk 1/2} high {sink 1/2, unk 1}:
    #     adversary puts 1/2 on the sink (0) if Vu > 0: Q(a2) = 2.8 + γ(Vu/2).
    # X0: a1 -> X1 surely: Q(a1) = 1.375 + γV1.   a0: low {X0 1/2}, high {X0 1, X1 1/2}: adversary puts the
    #     free 1/2 on the lower of V0, V1.
    # Try V1 = 2.8 + γ·Vu/2 with Vu = min(V0, V1) = V0 and V0 = 1.375 + γV1:
    #     V1 = 2.8 + V0/4,  V0 = 1.375 + V1/2  ->  V0 = 1.375 + 1.4 + V0/8 -> V0 = 2.775·8/7 = 3.1714..
    #     V1 = 2.8 + 0.79285.. = 3.59285..   check a3: 1.4 + V1/2 = 3.196 < V1 ok;  a0: .775 + V0/2 = 2.36 < V0 ok
    v0 = 2.775 * 8 / 7
    v1 = 2.8 + v0 / 4
    res = plan(hand_1d(), 0.5, 1e-13, 1e-9)
    np.testing.assert_allclose(res.values, [v0, v1], atol=1e-10)
    np.testing.assert_array_equal(res.optimal, [False, True, True, False])
