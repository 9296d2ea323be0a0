"""Constrained maximum likelihood δ-MDP (eqs. 4.29–4.31, A.1) and the linear fictitious samples it uses."""
import warnings

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import minimize

import dpo_ros.core.mle_model as mle
from dpo_ros.core import Batch, StateGrid, TaskModel, TransitionModelConfig, build_abstract_mdp
from dpo_ros.core.mle_model import build_mle_mdp, solve_mle
from dpo_ros.core.point_models import build_point_mdp, estimate_a_matrix, linear_next, successor_counts

TOL = 1e-5  # how far a bound may be broken on these small cells (mle.ACCEPT_VIOLATION allows 1e-4)
ARGMAX_TOL = 1e-4  # the optimum's location: at Clarabel's 1e-7 gap the flat likelihood leaves ~1e-5

# One cell, two actions, three successor cells along a 1-D grid: the marginals are the rows themselves.
COUNTS = np.array([[6.0, 3.0, 1.0], [2.0, 3.0, 5.0]])
ACTIONS = np.array([[0.0], [0.1]])


def tiny(lipschitz, counts=COUNTS, actions=ACTIONS, bins=(3,)):
    rows, outcomes = np.nonzero(counts)
    sol = solve_mle(np.zeros(len(counts), int), actions, rows, outcomes, counts[rows, outcomes], bins, lipschitz)
    dense = np.zeros((len(counts), int(np.prod(bins))))
    dense[sol.rows, sol.outcomes] = sol.prob
    return dense, sol.report


def log_likelihood(counts, prob):
    seen = counts > 0
    return float(np.sum(counts[seen] * np.log(prob[:, :counts.shape[1]][seen])))


def brute_force(counts, actions, lipschitz, marginals):
    """SLSQP over full rows (no reformulation): max log-likelihood, rows on the simplex, marginal bounds."""
    k, m = counts.shape
    bound = np.repeat(np.asarray(lipschitz, float).reshape(-1) * abs(actions[1, 0] - actions[0, 0]),
                      [len(mat) for mat in marginals])  # one L per marginal family

    def diffs(x):
        p = x.reshape(k, m)
        return np.concatenate([mat @ (p[0] - p[1]) for mat in marginals])

    cons = [{"type": "eq", "fun": lambda x: x.reshape(k, m).sum(axis=1) - 1},
            {"type": "ineq", "fun": lambda x: bound - diffs(x)},
            {"type": "ineq", "fun": lambda x: bound + diffs(x)}]
    x0 = np.full(k * m, 1.0 / m)
    fit = minimize(lambda x: -log_likelihood(counts, np.maximum(x.reshape(k, m), 1e-300)), x0, method="SLSQP",
                   bounds=[(1e-9, 1)] * (k * m), constraints=cons, options={"ftol": 1e-13, "maxiter": 1000})
    assert fit.success, fit.message
    return -fit.fun


def test_without_constraints_the_estimate_is_the_empirical_frequency():
    for lipschitz in (None, [None], [100.0]):  # none, unconstrained dimension, never binding
        prob, report = tiny(lipschitz)
        assert prob == pytest.approx(COUNTS / 10.0, abs=1e-15)
        assert report.solver_cells == 0 and report.problems == 0


def test_zero_lipschitz_equalises_the_rows_to_the_pooled_frequency():
    prob, report = tiny([0.0])
    assert prob[0] == pytest.approx(prob[1], abs=TOL)
    assert prob[0] == pytest.approx(COUNTS.sum(axis=0) / 20.0, abs=ARGMAX_TOL)
    assert report.solver_cells == 1 and report.failed_cells == 0


def test_tight_lipschitz_pulls_rows_together_exactly_as_far_as_allowed():
    lipschitz = 1.0  # bound 0.1 on each cell; the empirical rows differ by 0.4
    prob, report = tiny([lipschitz])
    diff = np.abs(prob[0] - prob[1])
    assert diff.max() == pytest.approx(lipschitz * 0.1, abs=TOL)  # binding, not beyond
    assert np.all(diff <= lipschitz * 0.1 + TOL)
    assert prob.sum(axis=1) == pytest.approx(1.0, abs=1e-12)
    assert np.all(prob >= 0)
    assert report.max_violation <= TOL
    expected = brute_force(COUNTS, ACTIONS, lipschitz, [np.eye(3)])
    assert log_likelihood(COUNTS, prob) == pytest.approx(expected, abs=1e-5)


def test_two_dimensional_cell_matches_full_row_brute_force():
    """The marginal-variable program equals the plain one over the box of reached bins (here 2×2)."""
    counts = np.array([[6.0, 3.0, 1.0, 0.0], [2.0, 5.0, 3.0, 0.0]])  # cells (0,0), (0,1), (1,0); (1,1) unseen
    lipschitz = np.array([0.0, 1.0])  # both marginals differ empirically by more than allowed
    prob, report = tiny(lipschitz, counts=counts, bins=(2, 2))
    pos = np.array([[1, 1, 0, 0], [0, 0, 1, 1]], float)  # marginal of dimension 0 over flat ids
    vel = np.array([[1, 0, 1, 0], [0, 1, 0, 1]], float)
    assert pos @ prob[0] == pytest.approx(pos @ prob[1], abs=TOL)
    assert np.all(np.abs(vel @ (prob[0] - prob[1])) <= 1.0 * 0.1 + TOL)
    assert prob.sum(axis=1) == pytest.approx(1.0, abs=1e-12)
    expected = brute_force(counts, ACTIONS, lipschitz, [pos, vel])
    assert log_likelihood(counts, prob) == pytest.approx(expected, abs=1e-5)
    assert report.failed_cells == 0


def test_neighbour_constraints_hold_for_every_pair_of_a_cell():
    rng = np.random.default_rng(3)
    k, m = 25, 6
    actions = rng.uniform(-0.3, 0.3, (k, 1))
    counts = rng.multinomial(k, rng.dirichlet(np.ones(m)), size=k).astype(float)
    prob, report = tiny([3.0], counts=counts, actions=actions, bins=(m,))
    gap = np.abs(actions - actions.T)
    for b in range(m):
        assert np.all(np.abs(prob[:, b][:, None] - prob[:, b][None, :]) <= 3.0 * gap + TOL)
    assert prob.sum(axis=1) == pytest.approx(1.0, abs=1e-12)
    assert report.failed_cells == 0 and report.max_violation <= TOL


def test_two_dimensional_actions_constrain_every_pair_not_only_neighbours():
    # Actions 0 and 2 are 0.02 apart, each 1 away from action 1, which lies between them in lexicographic
    # (first-coordinate) order: bounds on those consecutive pairs, (0, 1) and (1, 2), alone would leave
    # rows 0 and 2 up to ~2 apart, where the bound between them is 0.02.
    actions = np.array([[0.0, 0.0], [0.01, 1.0], [0.02, 0.0]])
    counts = np.array([[9.0, 1.0], [5.0, 5.0], [1.0, 9.0]])
    prob, report = tiny([1.0], counts=counts, actions=actions, bins=(2,))
    for a in range(3):
        for b in range(a + 1, 3):
            gap = np.linalg.norm(actions[a] - actions[b])
            assert np.all(np.abs(prob[a] - prob[b]) <= 1.0 * gap + TOL), (a, b)
    assert report.failed_cells == 0


def _cvxpy_and_direct(batch, grid, lipschitz):
    """The observed (row, outcome, count) entries, and the MLE by the cvxpy reference and by the direct
    cone form."""
    index, rows, outcomes, counts, _, _ = successor_counts(batch, grid, TaskModel(), linear_next(A_TRUE),
                                                           by_grid_cell=True)
    return (rows, outcomes, counts), [solve_mle(index.sample_cell, batch.actions, rows, outcomes, counts, grid.bins,
                                                lipschitz, solver=s) for s in ("cvxpy", "clarabel")]


@pytest.mark.parametrize("attempt", range(len(mle.ATTEMPTS)))
def test_direct_cone_form_gives_the_rows_cvxpy_gives(monkeypatch, attempt):
    # The cone form built in numpy is the program cvxpy compiles for Clarabel, under each attempt's
    # settings: equal rows within the solver's tolerance, equal counts. With the ridge (the last attempt)
    # the marginals are pinned only by a 1e-6 weight, so where the residual mass goes may differ by more
    # than the gap tolerance; the likelihood, the observed entries and the bounds may not.
    monkeypatch.setattr(mle, "ATTEMPTS", (mle.ATTEMPTS[attempt],) + mle.ATTEMPTS)
    batch, grid = linear_batch(noise=0.1), StateGrid([5, 5], [-1, -1], [1, 1])
    (rows, outcomes, counts), (reference, direct) = _cvxpy_and_direct(batch, grid, [0.0, 10.0])
    assert reference.report.solver_cells > 0
    dense = []
    for sol in (reference, direct):
        dense.append(np.zeros((len(batch), grid.n_cells)))
        dense[-1][sol.rows, sol.outcomes] = sol.prob
    observed = dense[0][rows, outcomes], dense[1][rows, outcomes]
    np.testing.assert_allclose(observed[1], observed[0], atol=1e-4 if mle.ATTEMPTS[0][1] else 1e-6)
    likelihood = [counts @ np.log(p) for p in observed]
    assert likelihood[1] == pytest.approx(likelihood[0], rel=1e-7)
    if not mle.ATTEMPTS[0][1]:
        np.testing.assert_allclose(dense[1], dense[0], atol=1e-6)
    assert direct.report.max_violation <= TOL
    for key in ("solver_cells", "failed_cells", "inaccurate_cells", "problems"):
        assert getattr(direct.report, key) == getattr(reference.report, key), key


def test_an_almost_solved_answer_within_the_bounds_is_kept_and_counted(monkeypatch):
    solved, exact = tiny([1.0])
    solve = mle.solve_cone
    monkeypatch.setattr(mle, "solve_cone", lambda *args: (lambda x, _, seconds: (x, mle.INACCURATE, seconds))(*solve(*args)))
    prob, report = tiny([1.0])
    np.testing.assert_array_equal(prob, solved)
    assert report.inaccurate_cells == 1 and report.failed_cells == 0 and report.problems == exact.problems == 1
    assert exact.inaccurate_cells == 0


def test_no_library_warning_reaches_the_caller(monkeypatch):
    # cvxpy warns "Solution may be inaccurate" on Clarabel's AlmostSolved (and of log's domain when it
    # evaluates the objective there): the reference path turns the status into the count and keeps the
    # warning from the terminal; the direct path calls no library that warns.
    solve = cp.Problem.solve

    def solve_and_warn(self, *args, **kwargs):
        result = solve(self, *args, **kwargs)
        warnings.warn("Solution may be inaccurate.", UserWarning)
        return result

    monkeypatch.setattr(cp.Problem, "solve", solve_and_warn)
    batch, grid = linear_batch(noise=0.1), StateGrid([5, 5], [-1, -1], [1, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for sol in _cvxpy_and_direct(batch, grid, [0.0, 10.0])[1]:
            assert sol.report.failed_cells == 0 and sol.report.solver_cells > 0


def test_solver_failure_falls_back_to_the_empirical_estimate_and_is_counted(monkeypatch):
    monkeypatch.setattr(mle, "solve_cone", lambda problem, options, ridge: (None, "NumericalError", {}))
    prob, report = tiny([1.0])
    assert prob == pytest.approx(COUNTS / 10.0, abs=1e-15)
    assert report.failed_cells == 1 and report.problems == len(mle.ATTEMPTS)  # every retry, then the fallback


def test_inaccurate_solution_falls_back_and_is_counted(monkeypatch):
    monkeypatch.setattr(mle, "ACCEPT_VIOLATION", -1.0)  # nothing passes the final check
    prob, report = tiny([1.0])
    assert prob == pytest.approx(COUNTS / 10.0, abs=1e-15)
    assert report.failed_cells == 1


# --- on batches --------------------------------------------------------------------------------------------

A_TRUE = np.array([[1.0, 0.5], [-0.2, 0.9]])
B_TRUE = np.array([[0.3], [1.0]])


def linear_batch(n=400, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    states = rng.uniform(-1, 1, (n, 2))
    actions = rng.uniform(-1, 1, (n, 1))
    nxt = states @ A_TRUE.T + actions @ B_TRUE.T + noise * rng.standard_normal((n, 2))
    return Batch.from_arrays(states, actions, np.zeros(n), nxt)


def test_linear_fictitious_samples_reproduce_the_true_next_state():
    batch = linear_batch()
    rng = np.random.default_rng(1)
    i, j = rng.integers(0, len(batch), 500), rng.integers(0, len(batch), 500)
    truth = batch.states[i] @ A_TRUE.T + batch.actions[j] @ B_TRUE.T
    assert linear_next(A_TRUE)(batch, i, j) == pytest.approx(truth, abs=1e-12)


def test_least_squares_a_matrix():
    assert estimate_a_matrix(linear_batch()) == pytest.approx(A_TRUE, abs=1e-10)
    assert estimate_a_matrix(linear_batch(n=5000, noise=0.1)) == pytest.approx(A_TRUE, abs=0.02)


def test_linear_model_with_estimated_a_equals_known_a_on_noise_free_data():
    batch, grid = linear_batch(), StateGrid([4, 4], [-2, -2], [2, 2])
    known = build_abstract_mdp(TransitionModelConfig("linear", a_matrix=tuple(map(tuple, A_TRUE))), batch, grid,
                               TaskModel())
    estimated = build_abstract_mdp(TransitionModelConfig("linear", a_matrix="estimate"), batch, grid, TaskModel())
    for field in ("rows", "cols", "prob_low", "reward"):
        assert np.allclose(getattr(known, field), getattr(estimated, field))


def test_unconstrained_mle_mdp_is_the_linear_point_mdp():
    batch, grid = linear_batch(noise=0.1), StateGrid([5, 5], [-1, -1], [1, 1])
    point = build_point_mdp(batch, grid, TaskModel(), linear_next(A_TRUE))
    mdp = build_mle_mdp(batch, grid, TaskModel(), linear_next(A_TRUE), None)
    assert np.array_equal(point.rows, mdp.rows) and np.array_equal(point.cols, mdp.cols)
    assert point.prob_low == pytest.approx(mdp.prob_low, abs=1e-12)


def test_mle_mdp_rows_are_distributions_within_the_bounds():
    batch, grid = linear_batch(noise=0.1), StateGrid([5, 5], [-1, -1], [1, 1])
    config = TransitionModelConfig("mle", a_matrix=tuple(map(tuple, A_TRUE)), lipschitz_per_dim=(0.0, 10.0))
    mdp = build_abstract_mdp(config, batch, grid, TaskModel())
    assert np.array_equal(mdp.prob_low, mdp.prob_high) and not mdp.interval
    assert np.bincount(mdp.rows, weights=mdp.prob_low) == pytest.approx(1.0, abs=1e-12)
    report = mdp.diagnostics["mle"]
    assert report["failed_cells"] == 0 and report["max_violation"] <= TOL and report["solver_cells"] > 0
    assert set(report["seconds"]) >= {"fictitious", "solve"}


def test_parallel_solve_gives_the_same_rows_as_one_process():
    # Several groups need the solver (a small group budget splits the cells); two worker processes,
    # largest problems first, must return every cell's rows bit for bit as one process does.
    batch, grid = linear_batch(noise=0.1), StateGrid([5, 5], [-1, -1], [1, 1])
    one, two = (build_mle_mdp(batch, grid, TaskModel(), linear_next(A_TRUE), [0.0, 10.0], group_variables=200,
                              workers=w) for w in (1, 2))
    assert one.diagnostics["mle"]["problems"] > 2
    for name in ("rows", "cols", "prob_low"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
    for key in ("solver_cells", "failed_cells", "problems", "max_violation"):
        assert two.diagnostics["mle"][key] == one.diagnostics["mle"][key]


def test_mle_refuses_terminal_transitions():
    batch = linear_batch()
    batch = Batch.from_arrays(batch.states, batch.actions, batch.rewards, batch.next_states,
                              terminal=np.arange(len(batch)) % 7 == 0)
    with pytest.raises(ValueError, match="terminal"):
        build_mle_mdp(batch, StateGrid([3, 3], [-1, -1], [1, 1], sink=True), TaskModel(), linear_next(A_TRUE),
                      [0.0, 1.0])


@pytest.mark.parametrize("kwargs, match", [({"name": "linear"}, "a_matrix"),
                                           ({"name": "mle", "a_matrix": "guess"}, "estimate"),
                                           ({"name": "mle", "lipschitz_per_dim": (-1.0, 1.0)}, ">= 0"),
                                           ({"name": "mle", "solver_workers": 0}, "solver_workers")])
def test_model_config_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TransitionModelConfig(**kwargs)
