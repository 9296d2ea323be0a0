"""Interval-model bounds from sorted one-dimensional states (core/sorted_intervals.py) against the pair
enumeration: the same arrays, bit for bit."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.core import Batch, StateGrid, TaskModel
from dpo_ros.core import sorted_intervals
from dpo_ros.core.interval_model import build_interval_mdp

from test_sorted_counts import TASKS, near_edges, random_cells

FIELDS = ("cell_ids", "sample_cell", "rows", "cols", "prob_low", "prob_high")


def continuous_cells(rng, n, scale):
    """States and changes off any lattice: box ends fall anywhere, as on recorded batches."""
    states = rng.uniform(-0.4, 1.4, size=(n, 1)) * scale
    deltas = rng.normal(0, 0.5, size=(n, 1)) * scale
    return Batch.from_arrays(states, rng.uniform(0, 1, size=(n, 1)), np.round(rng.normal(size=n), 3),
                             states + deltas, terminal=rng.random(n) < 0.2)


def assert_same_mdp(fast, pairs, fractional_rewards: bool):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(pairs, name), err_msg=name)
    assert fast.n_fictitious == pairs.n_fictitious
    if fractional_rewards:  # count × reward per run against the sequential sum: equal to rounding
        np.testing.assert_allclose(fast.reward, pairs.reward, rtol=1e-13, atol=1e-13)
    else:
        np.testing.assert_array_equal(fast.reward, pairs.reward)


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 60), bins=st.integers(1, 6), task=st.sampled_from(sorted(TASKS)),
       lipschitz=st.one_of(st.sampled_from([0.0, 0.125, 0.25, 0.5, 0.75]), st.floats(0, 0.99)),
       cells=st.sampled_from(["lattice", "continuous", "near edges"]))
def test_sorted_interval_bounds_equal_the_pair_enumeration(seed, n, bins, task, lipschitz, cells):
    # On a 1/8 lattice with lattice L_Δ many box ends land exactly on bin edges and on the breaks; near
    # edges, each action's own (zero-width) box lies within a few roundings of one.
    rng = np.random.default_rng(seed)
    scale = 20.0 if task == "minigolf" else 1.0
    batch = {"lattice": lambda: random_cells(rng, n, scale), "continuous": lambda: continuous_cells(rng, n, scale),
             "near edges": lambda: near_edges(rng, n, scale, bins)}[cells]()
    grid = StateGrid([bins], [0.0], [scale], sink=True)
    model = TASKS[task]
    assert sorted_intervals.applies(batch, model, lipschitz)
    fast = build_interval_mdp(batch, grid, model, lipschitz)
    pairs = build_interval_mdp(batch, grid, model, lipschitz, enumerate_pairs=True)
    assert_same_mdp(fast, pairs, task == "fractional rewards")


def test_the_recorded_minigolf_batch_gives_the_same_bounds():
    from dpo_ros.bench.update_timing import recorded_batches
    from dpo_ros.experiments.setups import make_dpo

    config, setup, batches = recorded_batches("minigolf", 1, overrides=("dpo.model=interval", "dpo.lipschitz=0.3",
                                                                        "batch.episodes=150"))
    for batch, _ in batches.values():
        grid = make_dpo(config, setup).grid.fit(batch.states)
        assert sorted_intervals.applies(batch, setup.task_model, 0.3)
        fast = build_interval_mdp(batch, grid, setup.task_model, 0.3)
        pairs = build_interval_mdp(batch, grid, setup.task_model, 0.3, enumerate_pairs=True)
        assert_same_mdp(fast, pairs, fractional_rewards=False)
        assert np.any(fast.prob_low < fast.prob_high)  # boxes that straddle cells: the bounds differ


def test_hand_cell_lower_and_upper_counts():
    # One cell [0, 1) of a 2-bin grid on [0, 2] with sink, L_Δ = 0.5; action 2 (s = 0.5) moves by +0.5.
    # Its boxes over the states 0, 0.25, 0.5, 0.75: centres 0.5 0.75 1.0 1.25, half-widths .25 .125 0 .125:
    # [.25, .75] bin 0, [.625, .875] bin 0, [1, 1] bin 1 (the edge), [1.125, 1.375] bin 1:
    # low = high = 1/2 each; action 0 (s = 0, +0.5): [.5,.5] [.625,.875] [.75,1.25] [.875,1.625]: bin 0 surely
    # twice, straddling twice: low {0: 1/2}, high {0: 1, 1: 1/2}.
    s = np.array([[0.0], [0.25], [0.5], [0.75]])
    batch = Batch.from_arrays(s, np.zeros((4, 1)), np.zeros(4), s + 0.5)
    mdp = build_interval_mdp(batch, StateGrid([2], [0.0], [2.0], sink=True), TaskModel(), 0.5)
    entries = {(int(r), int(c)): (lo, hi) for r, c, lo, hi in zip(mdp.rows, mdp.cols, mdp.prob_low, mdp.prob_high)}
    assert entries[(0, 0)] == (0.5, 1.0) and entries[(0, 2)] == (0.0, 0.5)  # column 2: bin 1, unknown
    assert entries[(2, 0)] == (0.5, 0.5) and entries[(2, 2)] == (0.5, 0.5)


def test_which_batches_take_the_sorted_path():
    s = np.array([[0.0], [0.25], [0.5]])
    one = Batch.from_arrays(s, np.zeros((3, 1)), np.zeros(3), s)
    assert sorted_intervals.applies(one, TaskModel(), 0.3)
    assert not sorted_intervals.applies(one, TaskModel(), 1.0)  # an end no longer moves one way
    assert not sorted_intervals.applies(one, TaskModel(reward_fn=lambda s, a, s2: s2[:, 0]), 0.3)  # no breaks
    two = Batch.from_arrays(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3), np.zeros((3, 2)))
    assert not sorted_intervals.applies(two, TaskModel(), 0.3)
    # Distinct states a few roundings apart: their box ends may come out of order, so the pairs are counted.
    close = np.array([[0.5], [np.nextafter(0.5, 1.0)], [0.75]])
    near = Batch.from_arrays(close, np.zeros((3, 1)), np.zeros(3), close)
    assert not sorted_intervals.applies(near, TaskModel(), 0.3)
    equal = Batch.from_arrays(np.array([[0.5], [0.5], [0.75]]), np.zeros((3, 1)), np.zeros(3), close)
    assert sorted_intervals.applies(equal, TaskModel(), 0.3)  # equal states give equal ends
    with pytest.raises(ValueError, match="lipschitz < 1"):
        sorted_intervals.sorted_interval_counts(one, StateGrid([1], [0.0], [1.0]), TaskModel(), 1.0)
    grid = StateGrid([2], [0.0], [1.0], sink=True)
    assert_same_mdp(build_interval_mdp(near, grid, TaskModel(), 0.3),
                    build_interval_mdp(near, grid, TaskModel(), 0.3, enumerate_pairs=True), False)
