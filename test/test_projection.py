"""Projection (§4.3.4): nearest-optimal targets, the regularised regression, and the policies."""
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from dpo_ros.core import LinearPolicy, RBFPolicy
from dpo_ros.core.adam_projection import project_adam
from dpo_ros.bench.projection_baseline import unmemoised_project
from dpo_ros.core.projection import clipped_loss, nearest_optimal_targets, project, shifted_targets


# ---------------------------------------------------------------------------------------------
# nearest_optimal_targets
# ---------------------------------------------------------------------------------------------
def test_targets_hand_example_1d_with_distance_tie():
    # cell 0: samples 0..4, optimal: sample 1 (a = 2.0) and sample 3 (a = 1.0)
    #   s0 a=0.0 -> |0-2|=2, |0-1|=1         -> 1.0 (sample 3)
    #   s1 a=2.0 (optimal itself)            -> 2.0
    #   s2 a=1.5 -> 0.5 and 0.5: a tie        -> lowest sample index = sample 1 -> 2.0
    #   s3 a=1.0 (optimal itself)            -> 1.0
    #   s4 a=9.0 -> 7, 8                      -> 2.0
    # cell 1: samples 5, 6; optimal: sample 6 only -> both 7.0
    actions = np.array([[0.0], [2.0], [1.5], [1.0], [9.0], [5.0], [7.0]])
    cells = np.array([0, 0, 0, 0, 0, 1, 1])
    optimal = np.array([False, True, False, True, False, False, True])
    targets = nearest_optimal_targets(actions, cells, optimal)
    np.testing.assert_array_equal(targets[:, 0], [1.0, 2.0, 2.0, 1.0, 2.0, 7.0, 7.0])


def test_targets_tie_breaks_by_sample_index_not_by_action_order():
    # same tie, optimal samples in the other order: sample 1 has a = 1.0, sample 3 has a = 2.0 -> 1.0
    actions = np.array([[0.0], [1.0], [1.5], [2.0]])
    targets = nearest_optimal_targets(actions, np.zeros(4, np.int64), np.array([False, True, False, True]))
    np.testing.assert_array_equal(targets[:, 0], [1.0, 1.0, 1.0, 2.0])


def test_targets_use_euclidean_distance_in_action_space():
    # sample 0 at (0,0); optimal A = (1.9, 0) and B = (1.2, 1.2):
    #   Euclidean² A = 3.61, B = 2.88 -> B     (L1 would pick A: 1.9 < 2.4)
    # sample 3 in another cell whose only optimal action is its own.
    actions = np.array([[0.0, 0.0], [1.9, 0.0], [1.2, 1.2], [5.0, 5.0]])
    targets = nearest_optimal_targets(actions, np.array([0, 0, 0, 1]), np.array([False, True, True, True]))
    np.testing.assert_array_equal(targets, [[1.2, 1.2], [1.9, 0.0], [1.2, 1.2], [5.0, 5.0]])


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 30), d=st.integers(1, 2), k=st.integers(1, 4))
def test_targets_match_brute_force_and_are_chunk_invariant(seed, n, d, k):
    rng = np.random.default_rng(seed)
    actions = np.round(rng.uniform(-1, 1, size=(n, d)), 1)  # coarse values: many ties
    cells = rng.integers(0, k, n)
    optimal = rng.random(n) < 0.4
    for c in np.unique(cells):  # every cell has at least one optimal action
        optimal[np.flatnonzero(cells == c)[0]] |= not optimal[cells == c].any()
    expected = np.empty_like(actions)
    for i in range(n):
        cand = [j for j in range(n) if cells[j] == cells[i] and optimal[j]]
        dist = [np.sum((actions[j] - actions[i]) ** 2) for j in cand]
        expected[i] = actions[cand[int(np.argmin(dist))]]  # argmin: first (lowest index) minimiser
    for chunk in (1, 7, 1 << 21):
        np.testing.assert_array_equal(nearest_optimal_targets(actions, cells, optimal, chunk_pairs=chunk), expected)
    # optimal samples are their own targets
    np.testing.assert_array_equal(expected[optimal], actions[optimal])


# ---------------------------------------------------------------------------------------------
# project
# ---------------------------------------------------------------------------------------------
def _rmse(features, weights, targets):
    return float(np.sqrt(np.mean(np.sum((features @ weights - targets) ** 2, axis=1))))


def test_lambda_zero_recovers_exactly_representable_target():
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(50, 3))
    w_true = rng.normal(size=(3, 2))
    w0 = np.zeros((3, 2))
    res = project(phi, phi @ w_true, w0, lam=0.0)
    np.testing.assert_allclose(res.weights, w_true, atol=1e-12)
    assert res.rmse_before == pytest.approx(_rmse(phi, w0, phi @ w_true), rel=1e-12)
    assert res.rmse_after == pytest.approx(_rmse(phi, res.weights, phi @ w_true), abs=1e-9)
    assert res.rmse_after < 1e-12
    assert res.step_norm == pytest.approx(np.linalg.norm(w_true - w0), rel=1e-12)


def test_lambda_zero_recovers_least_squares_fit():
    rng = np.random.default_rng(1)
    phi = rng.normal(size=(80, 4))
    targets = phi @ rng.normal(size=(4, 1)) + rng.normal(size=(80, 1))
    w0 = rng.normal(size=(4, 1))
    ls = np.linalg.lstsq(phi, targets, rcond=None)[0]
    res = project(phi, targets, w0, lam=0.0)
    np.testing.assert_allclose(res.weights, ls, atol=1e-12)
    assert res.rmse_after == pytest.approx(_rmse(phi, ls, targets), rel=1e-12)


def test_large_lambda_keeps_theta():
    # RMSE(Δ) + λ‖Δ‖ is convex; for λ > ‖∇RMSE(0)‖ every Δ != 0 is worse than Δ = 0, so the best
    # iterate is exactly the old θ.
    rng = np.random.default_rng(2)
    phi = rng.normal(size=(40, 3))
    targets = rng.normal(size=(40, 2))
    w0 = rng.normal(size=(3, 2))
    residual = targets - phi @ w0
    grad0 = -(phi.T @ residual / len(phi)) / _rmse(phi, w0, targets)
    res = project(phi, targets, w0, lam=2 * np.linalg.norm(grad0))
    assert res.step_norm == 0.0
    np.testing.assert_array_equal(res.weights, w0)
    assert res.rmse_after == res.rmse_before == pytest.approx(_rmse(phi, w0, targets))


def test_moderate_lambda_pulls_toward_theta():
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(40, 2))
    # Not exactly representable: with an exact fit available a moderate λ can leave it optimal (a kink).
    targets = phi @ np.array([[3.0], [-2.0]]) + rng.normal(size=(40, 1))
    w0 = np.zeros((2, 1))
    free = project(phi, targets, w0, lam=0.0)
    pulled = project(phi, targets, w0, lam=0.5)
    assert pulled.step_norm < free.step_norm
    assert pulled.loss_after == pytest.approx(pulled.rmse_after + 0.5 * pulled.step_norm, rel=1e-9)
    assert pulled.loss_after <= pulled.rmse_before  # never worse than staying put


def test_project_is_deterministic():
    rng = np.random.default_rng(4)
    phi, targets, w0 = rng.normal(size=(30, 3)), rng.normal(size=(30, 1)), rng.normal(size=(3, 1))
    a = project(phi, targets, w0, 0.01, -0.5, 0.5)
    b = project(phi.copy(), targets.copy(), w0.copy(), 0.01, -0.5, 0.5)
    np.testing.assert_array_equal(a.weights, b.weights)
    for name in ("rmse_before", "rmse_after", "loss_after", "step_norm"):
        assert getattr(a, name) == getattr(b, name)


def test_adam_baseline_patience_stops_after_that_many_steps_without_a_lower_loss():
    # One sample, φ = 1, target 0, W = 1, λ = 0: the gradient is sign(W′), so Adam's first steps are
    # exactly α (bias-corrected m/√v = 1): W′ = 0.7, 0.4, 0.1 at steps 1..3. Step 4 overshoots to
    # −0.2 and momentum carries it further; the next loss below 0.1 comes at step 11, 8 steps later.
    # Patience 7 stops at step 10 with W′ = 0.1; patience 8 reaches step 11 and goes on.
    one, zero = np.ones((1, 1)), np.zeros((1, 1))
    run = lambda steps, patience=None: project_adam(one, zero, one, 0.3, 0.0, steps, patience=patience)  # noqa: E731
    assert run(3).weights[0, 0] == pytest.approx(0.1, abs=1e-7)
    assert run(10).weights[0, 0] == run(3).weights[0, 0] and run(11).loss_after < 0.06  # the stall, by hand
    stopped = run(200, patience=7)
    assert stopped.weights[0, 0] == run(3).weights[0, 0]
    assert run(200, patience=8).loss_after <= run(11).loss_after  # past the first stall
    assert run(200).loss_after < 0.01  # without patience: all 200 steps


def _staircase(n_cells=8, per_cell=50):
    """States uniform on [-1, 1] in equal cells, the cell of each and its centre."""
    states = (np.arange(n_cells * per_cell)[:, None] + 0.5) / (n_cells * per_cell / 2) - 1.0
    cells = np.floor((states[:, 0] + 1.0) * n_cells / 2).astype(int)
    return states, cells, -1.0 + (cells + 0.5) * 2 / n_cells


def test_optimal_linear_policy_is_a_fixed_point_with_shifted_targets_and_shrinks_with_nearest():
    """The policy a = 2s whose cell means the δ-MDP confirms (one action per cell, 2·centre).

    Nearest targets are constant in a cell: least squares on them has the diluted slope
    2·var(centre)/var(state). Shifted targets add back each sample's deviation from its cell
    mean, here exactly 2s: the policy is kept.
    """
    states, cells, centres = _staircase()
    w0 = np.array([[2.0]])
    actions = states @ w0
    nearest = 2.0 * centres[:, None]
    shifted = shifted_targets(nearest, actions, cells)
    np.testing.assert_allclose(shifted, actions, atol=1e-12)
    kept = project(states, shifted, w0, lam=0.0)
    assert kept.weights[0, 0] == pytest.approx(2.0, abs=1e-12)
    diluted = 2.0 * np.var(centres) / np.var(states[:, 0])
    assert diluted < 1.99
    shrunk = project(states, nearest, w0, lam=0.0)
    assert shrunk.weights[0, 0] == pytest.approx(diluted, abs=1e-12)


def test_shifted_targets_by_hand_with_clipping_and_two_action_dimensions():
    actions = np.array([[0.2, -0.4], [0.6, 0.0], [0.9, 0.5], [-0.5, 0.1]])
    cells = np.array([0, 0, 1, 0])
    targets = np.array([[0.5, 0.0], [0.5, 0.0], [0.8, 0.8], [0.5, 0.0]])
    mean0 = np.array([0.1, -0.1])  # cell 0: mean of rows 0, 1, 3
    expected = np.array([[0.5 + 0.2 - 0.1, 0.0 - 0.4 + 0.1],
                         [min(0.5 + 0.6 - 0.1, 0.9), 0.0 + 0.0 + 0.1],
                         [0.8, 0.8],  # alone in its cell: the target itself
                         [0.5 - 0.5 - 0.1, 0.0 + 0.1 + 0.1]])
    got = shifted_targets(targets, actions, cells, -0.9, 0.9)
    assert mean0.tolist() == pytest.approx(actions[[0, 1, 3]].mean(axis=0).tolist())
    np.testing.assert_allclose(got, expected, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(1, 3), st.integers(1, 6))
def test_shifted_targets_keep_cell_means_at_the_targets_and_deviations_of_the_policy(seed, n, d, k):
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, k, size=n)
    cells = np.unique(cells, return_inverse=True)[1]  # every label 0..K-1 used
    actions, targets = rng.normal(size=(n, d)), rng.normal(size=(n, d))
    got = shifted_targets(targets, actions, cells)  # no box: nothing clipped
    for c in np.unique(cells):
        m = cells == c
        np.testing.assert_allclose(got[m].mean(axis=0), targets[m].mean(axis=0), atol=1e-9)
        np.testing.assert_allclose(got[m] - targets[m], actions[m] - actions[m].mean(axis=0), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# policies
# ---------------------------------------------------------------------------------------------
def test_linear_policy_values_by_hand_and_clipping():
    pol = LinearPolicy(2, [-1.0, -1.0], [1.0, 1.0])
    theta = np.array([[0.5, -0.25], [0.1, 0.2]])
    assert pol.theta_shape == (2, 2)
    s = np.array([[1.0, 2.0], [-2.0, 0.0], [4.0, 4.0]])
    # raw: (0.5 - 0.5, 0.1 + 0.4) = (0, 0.5);  (-1, -0.2);  (2 - 1, 0.4 + 0.8) = (1, 1.2)
    np.testing.assert_allclose(pol.raw_action(theta, s), [[0, 0.5], [-1, -0.2], [1, 1.2]], atol=1e-15)
    np.testing.assert_allclose(pol.act(theta, s), [[0, 0.5], [-1, -0.2], [1, 1.0]], atol=1e-15)
    np.testing.assert_array_equal(pol.act(10 * theta, s)[2], [1.0, 1.0])
    np.testing.assert_array_equal(pol.act(-10 * theta, s)[2], [-1.0, -1.0])
    np.testing.assert_array_equal(pol.theta_from_weights(pol.weights(theta)), theta)


def test_rbf_policy_values_by_hand_and_clipping():
    pol = RBFPolicy([4, 8, 12, 16], [4, 4, 4, 4], 1e-5, 5.0)
    # s = 8: φ = (e^{-16/32}, 1, e^{-16/32}, e^{-64/32}) = (e^-.5, 1, e^-.5, e^-2)
    phi = pol.features(np.array([[8.0]]))
    np.testing.assert_allclose(phi, [[np.exp(-0.5), 1.0, np.exp(-0.5), np.exp(-2.0)]], rtol=1e-15)
    # θ = 1: a = 1 + 2e^-.5 + e^-2 = 2.34839...
    a = pol.act(np.ones(4), np.array([[8.0]]))
    assert a.shape == (1, 1)
    assert a[0, 0] == pytest.approx(1 + 2 * np.exp(-0.5) + np.exp(-2.0), rel=1e-15)
    assert a[0, 0] == pytest.approx(2.348396, abs=1e-6)
    # θ = (0, 0, 0, 2) at s = 16: a = 2
    assert pol.act(np.array([0, 0, 0, 2.0]), np.array([16.0]))[0, 0] == pytest.approx(2.0)
    assert pol.act(10 * np.ones(4), np.array([8.0]))[0, 0] == 5.0
    assert pol.act(-np.ones(4), np.array([8.0]))[0, 0] == 1e-5
    np.testing.assert_array_equal(pol.theta_from_weights(pol.weights(np.arange(4.0))), np.arange(4.0))


def test_rbf_widths_are_per_feature():
    pol = RBFPolicy([0.0, 0.0], [1.0, 2.0], -10, 10)
    # s = 2: exp(-4/2) and exp(-4/8)
    np.testing.assert_allclose(pol.features(np.array([2.0])), [[np.exp(-2.0), np.exp(-0.5)]])


@pytest.mark.parametrize("theta", [np.ones((2, 3)), np.ones(4), np.array([[np.nan, 0], [0, 0]]),
                                   np.array([[np.inf, 0], [0, 0]])])
def test_linear_check_theta_errors(theta):
    with pytest.raises(ValueError):
        LinearPolicy(2, [-1, -1], [1, 1]).check_theta(theta)


@pytest.mark.parametrize("theta", [np.ones(3), np.ones((4, 1)), np.array([1, 1, 1, np.nan])])
def test_rbf_check_theta_errors(theta):
    with pytest.raises(ValueError):
        RBFPolicy([4, 8, 12, 16], [4, 4, 4, 4], 1e-5, 5).check_theta(theta)


def test_check_theta_accepts_lists_as_float64():
    theta = LinearPolicy(2, [-1], [1]).check_theta([[1, 2]])
    assert theta.dtype == np.float64 and theta.shape == (1, 2)


@pytest.mark.parametrize("make", [lambda: (RBFPolicy([4, 8, 12, 16], [4] * 4, 1e-5, 5.0), (4,), 1),
                                  lambda: (LinearPolicy(9, [-1, -1], [1, 1]), (2, 9), 9)])
def test_policy_act_is_row_wise_bit_exact(make):
    policy, shape, dim = make()
    rng = np.random.default_rng(0)
    theta = rng.normal(size=shape)
    states = rng.uniform(0, 20, size=(1000, dim))
    batched = policy.act(theta, states)
    one_by_one = np.concatenate([policy.act(theta, states[i:i + 1]) for i in range(len(states))])
    np.testing.assert_array_equal(batched, one_by_one)


def test_linear_policy_rejects_states_of_wrong_dimension():
    with pytest.raises(ValueError):
        LinearPolicy(2, [-1], [1]).act(np.ones((1, 2)), np.zeros((2, 3)))


def test_bad_policy_configs_raise():
    with pytest.raises(ValueError):
        LinearPolicy(2, [1.0], [-1.0])
    with pytest.raises(ValueError):
        LinearPolicy(2, [0.0, 0.0], [1.0])
    with pytest.raises(ValueError):
        RBFPolicy([1, 2], [1, 0], 0, 1)
    with pytest.raises(ValueError):
        RBFPolicy([1, 2], [1], 0, 1)


def test_projection_measures_the_clipped_action():
    """A saturated gain that meets its bound target must stay; pre-clip regression would shrink it."""
    phi = np.linspace(0.5, 1.0, 50)[:, None]
    w0 = np.array([[16.0]])  # outputs 8..16, clipped to 1
    on_bound = project(phi, np.ones((50, 1)), w0, lam=0.0, action_low=-1.0, action_high=1.0)
    assert on_bound.step_norm == 0.0 and on_bound.rmse_before == 0.0
    # Targets 0.5 inside the box: every output saturated misses by 0.5 and no small change helps; the fit
    # with nothing clipped is least squares, w = 0.5 Σφ / Σφ², all its outputs inside the box.
    inside = project(phi, np.full((50, 1), 0.5), w0, lam=0.0, action_low=-1.0, action_high=1.0)
    assert inside.rmse_before == pytest.approx(0.5, abs=1e-15)
    assert inside.weights[0, 0] == pytest.approx(0.5 * phi.sum() / (phi ** 2).sum(), rel=1e-13)


def test_projection_by_hand_with_an_interior_ridge_point():
    """Sample 0: φ = 1, target 3; sample 1: φ = 0, target 4 (an error no weight moves). From W = 0 the loss is
    √(((3 − δ)² + 16)/2) + λ|δ|; with u = 3 − δ its derivative vanishes where u/√(2(u² + 16)) = λ, i.e.
    u = √(32 λ² / (1 − 2λ²)): for λ = 0.2, δ = 3 − √(1.28 / 0.92)."""
    phi, targets, w0 = np.array([[1.0], [0.0]]), np.array([[3.0], [4.0]]), np.zeros((1, 1))
    res = project(phi, targets, w0, lam=0.2)
    assert res.weights[0, 0] == pytest.approx(3.0 - np.sqrt(1.28 / 0.92), rel=1e-14)
    # λ above the slope at δ = 0, 3/√50: W stays; exactly representable targets and λ below 1/√2: the exact fit
    assert project(phi, targets, w0, lam=0.43).step_norm == 0.0
    exact = project(np.eye(2), np.array([[3.0], [4.0]]), np.zeros((2, 1)), lam=0.7)
    np.testing.assert_allclose(exact.weights[:, 0], [3.0, 4.0], rtol=1e-14)
    assert project(np.eye(2), np.array([[3.0], [4.0]]), np.zeros((2, 1)), lam=0.71).step_norm == 0.0


def test_projection_escapes_a_saturated_start_through_its_clipped_neighbour():
    """The clipped loss is not convex: from W = 16 (every output clipped, the target 0.5 inside the box) no
    small change lowers the loss; a local search from W alone would stay there. Here two outputs clipped at
    the top meet their target 1 and the others do best at 0.5: the answer is the least-squares fit of the
    unclipped rows with the two at the bound, w = 0.5 Σφ / Σφ² over the others (their outputs in the box,
    the two rows' outputs above 1)."""
    phi = np.concatenate([np.linspace(0.1, 0.2, 20), [10.0, 12.0]])[:, None]
    targets = np.concatenate([np.full(20, 0.5), [1.0, 1.0]])[:, None]
    res = project(phi, targets, np.array([[16.0]]), lam=0.0, action_low=-1.0, action_high=1.0)
    w = 0.5 * phi[:20].sum() / (phi[:20] ** 2).sum()
    assert w * 0.2 < 1.0 < w * 10.0
    assert res.weights[0, 0] == pytest.approx(w, rel=1e-13)
    assert res.rmse_after == pytest.approx(np.sqrt(np.sum((w * phi[:20] - 0.5) ** 2) / 22), rel=1e-12)


def _problem(seed, n, m, d, clip_share):
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(n, m))
    w0 = rng.normal(size=(m, d)) * (1 + 4 * clip_share)  # larger gains: more outputs saturate
    targets = np.clip(phi @ rng.normal(size=(m, d)) + 0.3 * rng.normal(size=(n, d)), -1.0, 1.0)
    return phi, targets, w0


# (seed, n, m, d, clip_share, lam) of a _problem and its λ
GENERATED_PROBLEMS = given(st.integers(0, 2**32 - 1), st.integers(3, 60), st.integers(1, 4), st.integers(1, 2),
                           st.floats(0.0, 1.0), st.sampled_from([0.0, 1e-4, 1e-2, 0.1]))


@settings(max_examples=60, deadline=None)
@GENERATED_PROBLEMS
def test_projection_never_worse_than_staying_and_reports_its_loss(seed, n, m, d, clip_share, lam):
    phi, targets, w0 = _problem(seed, n, m, d, clip_share)
    res = project(phi, targets, w0, lam, -1.0, 1.0)
    loss, rmse = clipped_loss(phi, targets, w0, res.weights - w0, lam, -1.0, 1.0)
    assert res.loss_after == pytest.approx(loss, rel=1e-13) and res.rmse_after == pytest.approx(rmse, rel=1e-13,
                                                                                                abs=1e-15)
    assert res.loss_after <= clipped_loss(phi, targets, w0, np.zeros_like(w0), lam, -1.0, 1.0)[0]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(6, 60), st.integers(1, 4), st.integers(1, 2),
       st.sampled_from([1e-4, 1e-2, 0.1, 1.0]))
def test_projection_without_a_box_meets_the_optimality_condition(seed, n, m, d, lam):
    """Nothing clipped: the loss √(q/n) + λ‖Δ‖ is convex, and 0 is in its subgradient at the answer —
    (ΦᵀΦΔ − Φᵀr)/√(n q) + λΔ/‖Δ‖ = 0 for Δ ≠ 0, ‖Φᵀr‖/√(n q) ≤ λ for Δ = 0. More samples than features
    and noisy targets: no exact fit (q > 0), where the first term has no gradient."""
    phi, targets, w0 = _problem(seed, n, m, d, 0.0)
    delta = project(phi, targets, w0, lam).weights - w0
    residual = targets - phi @ (w0 + delta)
    fit_gradient = -phi.T @ residual / np.sqrt(len(phi) * np.sum(residual ** 2))
    norm = np.linalg.norm(delta)
    if norm == 0:
        assert np.linalg.norm(fit_gradient) <= lam * (1 + 1e-9)
    else:
        np.testing.assert_allclose(fit_gradient + lam * delta / norm, 0.0, atol=1e-7 * (1 + lam))


def test_projection_is_no_worse_than_adam_on_generated_batches():
    """The clip makes the loss non-convex, and neither minimiser is global: on 40 generated problems, from
    no saturation to most outputs clipped, the descent ends at least as low as Adam (on random problems
    of this kind 2 in 1,000 end higher, by up to 0.023: a local minimum Adam's momentum passes)."""
    for k in range(40):
        rng = np.random.default_rng(k)
        n, m, d = int(rng.integers(3, 61)), int(rng.integers(1, 5)), int(rng.integers(1, 3))
        clip_share, lam = float(rng.uniform()), float(rng.choice([0.0, 1e-4, 1e-2, 0.1]))
        phi, targets, w0 = _problem(k, n, m, d, clip_share)
        res = project(phi, targets, w0, lam, -1.0, 1.0)
        adam = project_adam(phi, targets, w0, 0.01, lam, 1000, -1.0, 1.0, 100)
        assert res.loss_after <= adam.loss_after + 1e-12, k


def test_projection_is_no_worse_than_adam_on_recorded_batches():
    """The batches of θ₀ and after a few updates of Minigolf, the Double Integrator (linear model: the batch
    matters here, not the model) and the robot, with their own targets, λ and action box."""
    from dpo_ros.bench.projection_baseline import compare

    from dpo_ros.bench.update_timing import recorded_batches
    for task, overrides in (("minigolf", ["batch.episodes=200"]),
                            ("double-integrator", ["dpo.model=linear", "batch.episodes=100"]),
                            ("robot-adaptation", ["batch.episodes=4"])):
        config, setup, batches = recorded_batches(task, 3, overrides=tuple(overrides))
        for batch, theta in batches.values():
            r = compare(config, setup, batch, theta, repeats=1)
            assert r["loss"]["exact"] <= r["loss"]["adam"] + 1e-12, (task, r)


@settings(max_examples=60, deadline=None)
@GENERATED_PROBLEMS
@example(seed=45, n=3, m=2, d=2, clip_share=0.0, lam=0.01)  # both descents end at one Δ in two layouts
@example(seed=0, n=5, m=3, d=2, clip_share=0.001953125, lam=0.1)
def test_memoised_projection_is_bit_identical_to_recomputing_every_solve(seed, n, m, d, clip_share, lam):
    # The two descents share solves, neighbours and losses through the memo; a key that missed an input
    # (the constant, the toggled entry, the free set) would hand one piece another's answer.
    phi, targets, w0 = _problem(seed, n, m, d, clip_share)
    remembered = project(phi, targets, w0, lam, -1.0, 1.0)
    recomputed = unmemoised_project(features=phi, targets=targets, weights=w0, lam=lam, action_low=-1.0,
                                    action_high=1.0)
    for field in ("weights", "rmse_before", "rmse_after", "loss_after", "step_norm", "pieces"):
        np.testing.assert_array_equal(getattr(remembered, field), getattr(recomputed, field), err_msg=field)
