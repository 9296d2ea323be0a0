"""Delta-model counts from sorted one-dimensional states (core/sorted_counts.py) against the pair enumeration."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.core import Batch, StateGrid, TaskModel
from dpo_ros.core import sorted_counts
from dpo_ros.core.point_models import build_point_mdp, delta_next, successor_counts
from dpo_ros.core.sorted_counts import first_true
from dpo_ros.tasks.minigolf import Minigolf

from helpers import brute_force_point_mdp, table

BREAKS = (-0.25, 0.0, 0.5)


def step_reward(levels):
    """Piecewise constant in s̃′ with the given value on each side of BREAKS; a break itself counts as
    the piece above (s̃′ ≥ t), as Minigolf's hole does."""
    return lambda s, a, s2: np.asarray(levels)[np.searchsorted(BREAKS, s2[:, 0], side="right")]


TASKS = {
    "plain": TaskModel(),
    "whole rewards": TaskModel(reward_fn=step_reward([-100.0, 0.0, -1.0, 3.0]), next_state_breaks=BREAKS),
    "fractional rewards": TaskModel(reward_fn=step_reward([-0.3, 0.1, -1.7, 2.9]), next_state_breaks=BREAKS),
    "terminal at a break": TaskModel(reward_fn=step_reward([-100.0, 0.0, -1.0, 3.0]),
                                     terminal_fn=lambda s2: s2[:, 0] <= 0.0, next_state_breaks=BREAKS),
    "terminal below a break": TaskModel(terminal_fn=lambda s2: s2[:, 0] < -0.25, next_state_breaks=BREAKS),
    "minigolf": Minigolf().task_model(),
}


def random_cells(rng, n, scale):
    """States and changes on a 1/8 lattice (times ``scale``): many land exactly on bin edges and breaks."""
    states = np.round(rng.uniform(-0.4, 1.4, size=(n, 1)) * 8) / 8 * scale
    deltas = np.round(rng.normal(0, 0.5, size=(n, 1)) * 8) / 8 * scale
    return Batch.from_arrays(states, rng.uniform(0, 1, size=(n, 1)), np.round(rng.normal(size=n), 3),
                             states + deltas, terminal=rng.random(n) < 0.2)


def near_edges(rng, n, scale, bins):
    """Continuous changes, and states placed so that each sample's own successor s + Δ lies within a few
    roundings of a bin edge or a break: where a search that trusted threshold − Δ would miss by one."""
    edges = np.concatenate([np.arange(bins + 1) * (scale / bins), np.asarray(BREAKS) * scale])
    deltas = rng.normal(0, 0.5, size=n) * scale
    target = rng.choice(edges, size=n)
    for _ in range(3):  # a few ulps either side
        target = np.where(rng.random(n) < 0.5, np.nextafter(target, np.inf), np.nextafter(target, -np.inf))
    states = (target - deltas)[:, None]
    return Batch.from_arrays(states, rng.uniform(0, 1, size=(n, 1)), np.round(rng.normal(size=n), 3),
                             states + deltas[:, None], terminal=rng.random(n) < 0.2)


CELLS = {"lattice": lambda rng, n, scale, bins: random_cells(rng, n, scale), "near edges": near_edges}


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 60), bins=st.integers(1, 6), task=st.sampled_from(sorted(TASKS)),
       by_grid_cell=st.booleans(), cells=st.sampled_from(sorted(CELLS)))
def test_sorted_counts_equal_the_pair_enumeration(seed, n, bins, task, by_grid_cell, cells):
    rng = np.random.default_rng(seed)
    model = TASKS[task]
    scale = 20.0 if task == "minigolf" else 1.0
    batch = CELLS[cells](rng, n, scale, bins)
    grid = StateGrid([bins], [0.0], [scale], sink=True)
    fast = successor_counts(batch, grid, model, delta_next, by_grid_cell=by_grid_cell)
    pairs = successor_counts(batch, grid, model, delta_next, by_grid_cell=by_grid_cell, enumerate_pairs=True)
    for name, a, b in zip(("rows", "cols", "counts"), fast[1:4], pairs[1:4]):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert fast[5] == pairs[5] == int(np.sum(np.bincount(fast[0].sample_cell) ** 2))
    if model.reward_fn is None:
        assert fast[4] is None and pairs[4] is None
    elif task == "fractional rewards":
        np.testing.assert_allclose(fast[4], pairs[4], rtol=1e-13, atol=1e-13)
    else:  # whole numbers: count × reward is the sequential sum, bit for bit
        np.testing.assert_array_equal(fast[4], pairs[4])


def test_hand_cell_runs_and_rewards():
    # One cell [0, 1) of a 2-bin grid on [0, 2] with sink; states 0.0 0.25 0.5 0.75, action j moves by 0.5.
    # Successors 0.5 0.75 1.0 1.25: bin 0 twice, bin 1 twice (1.0 is on the edge: bin 1); with a break at
    # 0.75 rewarding s̃′ ≥ 0.75 with 1: rewards 0 + 1 + 1 + 1 = 3.
    s = np.array([[0.0], [0.25], [0.5], [0.75]])
    batch = Batch.from_arrays(s, np.zeros((4, 1)), np.zeros(4), s + 0.5)
    task = TaskModel(reward_fn=lambda s, a, s2: (s2[:, 0] >= 0.75).astype(float), next_state_breaks=(0.75,))
    mdp = build_point_mdp(batch, StateGrid([2], [0.0], [2.0], sink=True), task)
    assert table(mdp) == {(j, c): 0.5 for j in range(4) for c in (0, 2)}  # column 2: bin 1, never a start
    np.testing.assert_array_equal(mdp.reward, np.full(4, 3 / 4))
    probs, rewards, _, _ = brute_force_point_mdp(batch, StateGrid([2], [0.0], [2.0], sink=True), task)
    assert table(mdp) == pytest.approx(probs) and mdp.reward == pytest.approx(rewards)


def test_a_wrong_break_declaration_is_refused():
    # The reward changes at 0.5 but only 0.75 is declared: a run crosses the change.
    s = np.linspace(0.0, 0.9, 10)[:, None]
    batch = Batch.from_arrays(s, np.zeros((10, 1)), np.zeros(10), s)
    task = TaskModel(reward_fn=lambda s, a, s2: (s2[:, 0] >= 0.5).astype(float), next_state_breaks=(0.75,))
    with pytest.raises(ValueError, match="reward_fn changes value"):
        build_point_mdp(batch, StateGrid([1], [0.0], [1.0], sink=True), task)


def test_only_one_dimensional_states_with_declared_breaks_take_the_sorted_path():
    one = Batch.from_arrays(np.zeros((3, 1)), np.zeros((3, 1)), np.zeros(3), np.zeros((3, 1)))
    two = Batch.from_arrays(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3), np.zeros((3, 2)))
    reward = TaskModel(reward_fn=lambda s, a, s2: s2[:, 0])
    assert sorted_counts.applies(one, TaskModel()) and not sorted_counts.applies(two, TaskModel())
    assert not sorted_counts.applies(one, reward)
    with pytest.raises(ValueError, match="next_state_breaks"):
        sorted_counts.sorted_successor_counts(one, StateGrid([1], [0.0], [1.0]), reward)


@settings(max_examples=50, deadline=None)
@given(bounds=st.lists(st.tuples(st.integers(0, 30), st.integers(0, 30)), min_size=1, max_size=20),
       threshold=st.integers(-2, 32))
def test_first_true_is_the_first_position_past_a_threshold(bounds, threshold):
    lo = np.array([min(a, b) for a, b in bounds])
    hi = np.array([max(a, b) for a, b in bounds])
    got = first_true(lo, hi, lambda p, q: p >= threshold)
    np.testing.assert_array_equal(got, np.clip(threshold, lo, hi))


def _minigolf_thetas(iterations: int) -> list:
    from dpo_ros.experiments.agents import DPOAgent
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.runner import seed_streams
    from dpo_ros.experiments.setups import task_setup

    config = resolve_config("minigolf", "dpo", ["batch.episodes=150"])
    setup = task_setup(config, 0)
    agent = DPOAgent(config, setup)
    env_rng, algo_rng = seed_streams(0)
    thetas = []
    for _ in range(iterations):
        agent.learn(setup.collect(agent.behaviour(algo_rng, setup.episodes), env_rng))
        thetas.append(agent.theta.copy())
    return thetas


def test_minigolf_theta_sequence_is_bit_identical_to_the_pair_enumeration(monkeypatch):
    fast = _minigolf_thetas(4)
    monkeypatch.setattr(sorted_counts, "applies", lambda batch, task: False)
    pairs = _minigolf_thetas(4)
    assert not np.array_equal(fast[0], fast[-1])  # the policy moved: the comparison has something to compare
    for a, b in zip(fast, pairs):
        np.testing.assert_array_equal(a, b)
