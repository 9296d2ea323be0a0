"""DPO.update (Algorithm 1): determinism, sparse cells, report contents, and a short Minigolf run."""
import dataclasses

import numpy as np
import pytest

from dpo_ros.core import DPO, Batch, DPOConfig, LinearPolicy, RBFPolicy, StateGrid, TransitionModelConfig
from dpo_ros.core.dpo import bounded_step
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.setups import make_dpo, task_setup
from dpo_ros.tasks.minigolf import Minigolf
from dpo_ros.tasks.rollout import rollout

CENTRES, WIDTHS, THETA0 = [4.0, 8.0, 12.0, 16.0], [4.0] * 4, np.ones(4)


def minigolf_dpo(model="delta", lipschitz=0.0, steps=1000):
    env = Minigolf()
    policy = RBFPolicy(CENTRES, WIDTHS, 1e-5, 5.0)
    cfg = DPOConfig(gamma=0.99, alpha=0.001, lam=0.0005, projection_steps=steps,
                    model=TransitionModelConfig(model, lipschitz=lipschitz))
    return env, policy, DPO(policy, THETA0, StateGrid([12], [0.0], [20.0], sink=True), cfg, env.task_model())


def minigolf_batch(seed=0, episodes=100, theta=THETA0):
    env, policy, _ = minigolf_dpo()
    return rollout(env, lambda s, t: policy.act(theta, s), episodes, np.random.default_rng(seed)).to_batch()


def _fields_without_timing(report):
    d = report.as_dict()
    d.pop("seconds")
    return d


@pytest.mark.parametrize("model, lipschitz", [("delta", 0.0), ("interval", 0.3)])
def test_update_is_bit_identical_for_equal_inputs(model, lipschitz):
    batch = minigolf_batch()
    _, _, dpo_a = minigolf_dpo(model, lipschitz)
    _, _, dpo_b = minigolf_dpo(model, lipschitz)
    theta_a, rep_a = dpo_a.update(batch)
    theta_b, rep_b = dpo_b.update(dataclasses.replace(batch, states=batch.states.copy()))
    assert np.array_equal(theta_a, theta_b)
    assert theta_a.tobytes() == theta_b.tobytes()
    assert _fields_without_timing(rep_a) == _fields_without_timing(rep_b)
    assert set(rep_a.seconds) == {"model", "plan", "targets", "project", "predict", "total"}
    # and a second update from the same state stays in lockstep
    batch2 = minigolf_batch(seed=1, theta=theta_a)
    assert np.array_equal(dpo_a.update(batch2)[0], dpo_b.update(batch2)[0])


def test_shifted_targets_reach_the_projection_through_the_config():
    """DPO.update with projection_targets='shifted' fits the shifted targets of its own plan."""
    from dpo_ros.core.abstract_mdp import CellIndex
    from dpo_ros.core.planner import plan
    from dpo_ros.core.point_models import build_point_mdp
    from dpo_ros.core.projection import nearest_optimal_targets, project, shifted_targets

    batch = minigolf_batch()
    env, policy, nearest = minigolf_dpo()
    shifted = DPO(policy, THETA0, StateGrid([12], [0.0], [20.0], sink=True),
                  dataclasses.replace(nearest.config, projection_targets="shifted"), env.task_model())
    theta_shifted, _ = shifted.update(batch)
    theta_nearest, _ = nearest.update(batch)
    mdp = build_point_mdp(batch, shifted.grid, env.task_model())
    result = plan(mdp, 0.99, 1e-7, 1e-6)
    targets = shifted_targets(nearest_optimal_targets(batch.actions, mdp.sample_cell, result.optimal), batch.actions,
                              CellIndex(batch, shifted.grid).sample_cell, policy.action_low, policy.action_high)
    cfg = shifted.config
    fit = project(policy.features(batch.states), targets, policy.weights(THETA0), cfg.lam, policy.action_low,
                  policy.action_high)
    np.testing.assert_array_equal(theta_shifted, policy.theta_from_weights(fit.weights))
    assert not np.allclose(theta_shifted, theta_nearest, atol=1e-3)


def test_update_shapes_and_report_on_minigolf():
    batch = minigolf_batch()
    _, policy, dpo = minigolf_dpo()
    theta, rep = dpo.update(batch)
    assert theta.shape == (4,) and theta.dtype == np.float64 and np.all(np.isfinite(theta))
    assert np.array_equal(theta, dpo.theta) and theta is not dpo.theta  # a copy is returned
    cells = dpo.grid.cells(batch.states)
    counts = np.bincount(np.unique(cells, return_inverse=True)[1])
    assert rep.n_samples == len(batch)
    assert rep.n_cells == len(np.unique(cells)) <= 12
    assert rep.n_fictitious == int(np.sum(counts**2))
    assert rep.actions_per_cell_max == counts.max()
    assert rep.actions_per_cell_mean == pytest.approx(len(batch) / rep.n_cells)
    assert rep.n_cells <= rep.optimal_actions <= rep.n_samples
    assert rep.converged and rep.sweeps >= 1
    assert rep.projection_rmse_after <= rep.projection_rmse_before
    assert rep.theta_step_norm == pytest.approx(np.linalg.norm(theta - THETA0), rel=1e-9)


def test_update_does_not_mutate_inputs():
    batch = minigolf_batch()
    copy = {f.name: getattr(batch, f.name).copy() for f in dataclasses.fields(batch)}
    theta0 = THETA0.copy()
    _, _, dpo = minigolf_dpo()
    dpo.update(batch)
    for name, value in copy.items():
        np.testing.assert_array_equal(getattr(batch, name), value)
    np.testing.assert_array_equal(THETA0, theta0)


def test_only_visited_cells_are_materialised_on_a_5_pow_9_grid():
    # 9-D states on a 5^9 = 1,953,125-cell grid; 12 samples in 5 distinct cells (some shared)
    rng = np.random.default_rng(0)
    centres = rng.uniform(0, 1, size=(5, 9))
    grid = StateGrid([5] * 9, np.zeros(9), np.ones(9))
    centres = (np.floor(centres * 5) + 0.5) / 5  # cell centres: jitter below stays in the cell
    pick = np.array([0, 0, 1, 2, 2, 2, 3, 4, 4, 0, 1, 2])
    states = centres[pick] + rng.uniform(-0.05, 0.05, size=(12, 9))
    nxt = centres[(pick + 1) % 5] + rng.uniform(-0.05, 0.05, size=(12, 9))
    policy = LinearPolicy(9, [-1, -1], [1, 1])
    theta0 = rng.normal(scale=0.1, size=(2, 9))
    actions = policy.act(theta0, states)
    batch = Batch.from_arrays(states, actions, rng.normal(size=12), nxt)
    cfg = DPOConfig(gamma=0.9, alpha=0.01, lam=0.0, projection_steps=50)
    theta, rep = DPO(policy, theta0, grid, cfg).update(batch)
    assert grid.n_cells == 5**9
    assert rep.n_cells == len(np.unique(grid.cells(states))) == 5
    assert rep.n_fictitious == 3**2 + 2**2 + 4**2 + 1**2 + 2**2  # k = 3, 2, 4, 1, 2
    assert rep.actions_per_cell_max == 4
    assert theta.shape == (2, 9) and np.all(np.isfinite(theta))


def test_grid_bounds_come_from_the_first_batch_and_stay():
    batch = minigolf_batch()
    env, policy, _ = minigolf_dpo()
    dpo = DPO(policy, THETA0, StateGrid([12], sink=True), DPOConfig(gamma=0.99, alpha=0.001, lam=0.0005,
                                                                     projection_steps=20), env.task_model())
    dpo.update(batch)
    low, high = dpo.grid.low.copy(), dpo.grid.high.copy()
    np.testing.assert_array_equal(low, batch.states.min(axis=0))
    np.testing.assert_array_equal(high, batch.states.max(axis=0))
    dpo.update(minigolf_batch(seed=3))
    np.testing.assert_array_equal(dpo.grid.low, low)
    np.testing.assert_array_equal(dpo.grid.high, high)


@pytest.mark.parametrize("kwargs", [dict(alpha=0.0), dict(lam=-1.0), dict(epsilon=0.0), dict(tie_tolerance=0.0),
                                    dict(projection_steps=0), dict(projection_targets="shifted-by-cell")])
def test_dpo_config_validation(kwargs):
    base = dict(gamma=0.9, alpha=0.01, lam=0.0)
    base.update(kwargs)
    with pytest.raises(ValueError):
        DPOConfig(**base)


def test_dpo_rejects_bad_initial_theta():
    with pytest.raises(ValueError):
        DPO(RBFPolicy(CENTRES, WIDTHS, 1e-5, 5.0), np.ones(3), StateGrid([12], [0], [20], sink=True),
            DPOConfig(gamma=0.9, alpha=0.01, lam=0.0))


def test_short_minigolf_run_improves_with_zero_failures_and_no_random_actions():
    # 15 iterations x 100 episodes, seed fixed; the initial θ = 1 policy returns about -7.
    env, policy, dpo = minigolf_dpo()
    rng = np.random.default_rng(2024)
    returns, failures = [], []
    for _ in range(15):
        theta = dpo.theta.copy()
        ro = rollout(env, lambda s, t: policy.act(theta, s), 100, rng)
        # audit: every executed action is clip(π_θ(s)) of the θ that collected the batch (to 1 ulp: see
        # test_projection.py::test_policy_act_is_row_wise_bit_exact for why not bit for bit)
        np.testing.assert_array_equal(ro.actions[ro.alive], policy.act(theta, ro.states[ro.alive]))
        returns.append(float(ro.discounted_returns(env.gamma).mean()))
        failures.append(int(ro.failed.sum()))
        dpo.update(ro.to_batch())
    assert failures == [0] * 15
    assert returns[0] < -6.0
    assert np.mean(returns[-3:]) > returns[0] + 3.0
    assert max(returns[-3:]) > -3.0


def test_predictions_of_an_unchanged_theta_are_equal_and_absent_unless_asked():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_dpo, task_setup

    config = resolve_config("robot-adaptation", "dpo", ["dpo.lam=1000000.0", "batch.episodes=2", "batch.steps=80"])
    setup = task_setup(config, 3)
    dpo = make_dpo(config, setup)
    batch = setup.collect(lambda s, e: setup.policy.act(dpo.theta, s), None).to_batch()
    theta, report = dpo.update(batch)
    assert np.array_equal(theta, setup.theta0)  # λ this large keeps θ: θ' acts exactly as the behaviour
    assert report.predicted_before == report.predicted_after and np.isfinite(report.predicted_before)
    config["dpo"]["predict"] = False
    assert make_dpo(config, setup).update(batch)[1].predicted_before is None


def test_a_step_longer_than_max_step_is_shortened_along_its_direction():
    theta = np.array([[0.0, 1.0], [2.0, -1.0]])
    proposed = np.array([[4.0, 1.0], [0.0, -1.5]])  # largest move 4 (entry 0, 0)
    bounded, scale = bounded_step(theta, proposed, 1.0)
    assert scale == pytest.approx(0.25) and scale < 0.25
    np.testing.assert_allclose(bounded, theta + 0.25 * (proposed - theta), rtol=1e-8)
    assert np.abs(bounded - theta).max() < 1.0  # strictly inside: the controller's check cannot round over it
    assert bounded_step(theta, proposed, 4.0) == (proposed, 1.0) and bounded_step(theta, proposed, None)[1] == 1.0


def test_dpo_update_respects_max_step():
    config = resolve_config("robot-adaptation", "dpo", ["batch.episodes=2", "batch.steps=40", "reference.episodes=1",
                                                       "dpo.max_step=0.01"])
    setup = task_setup(config, 0)
    dpo = make_dpo(config, setup)
    before = dpo.theta.copy()
    rollout = setup.collect(lambda states, episodes: setup.policy.act(before, states), None)
    theta, report = dpo.update(rollout.to_batch())
    assert np.abs(theta - before).max() < 0.01 and report.step_scale < 1.0
