"""The nearest candidate of a cell for one-dimensional actions (core/sorted_nearest.py) against the pair
enumeration of projection.nearest_in_cell: the same index, ties to the lowest, bit for bit."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.core.projection import nearest_in_cell
from dpo_ros.core.sorted_nearest import nearest_in_cell_sorted


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 80), cells=st.integers(1, 6), share=st.floats(0.05, 1.0),
       lattice=st.booleans())
def test_sorted_nearest_is_the_enumeration(seed, n, cells, share, lattice):
    # On a lattice, candidates repeat and queries fall exactly halfway between two of them: distance ties
    # on both sides and among equal actions, all going to the lowest index.
    rng = np.random.default_rng(seed)
    cell = rng.integers(0, cells, n)
    cell = np.unique(cell, return_inverse=True)[1]
    actions, query = rng.uniform(-1, 1, (n, 1)), rng.uniform(-1, 1, (n, 1))
    if lattice:
        actions, query = np.round(actions * 4) / 4, np.round(query * 8) / 8
    candidates = rng.random(n) < share
    candidates[[np.flatnonzero(cell == c)[0] for c in range(cell.max() + 1)]] = True
    got = nearest_in_cell(query, actions, cell, candidates)
    np.testing.assert_array_equal(got, nearest_in_cell(query, actions, cell, candidates, enumerate_pairs=True))


def test_hand_ties_go_to_the_lowest_index():
    # One cell, candidates 0.0 (samples 1 and 3) and 1.0 (sample 0): the query 0.5 is as far from both.
    actions = np.array([[1.0], [0.0], [0.3], [0.0]])
    candidates = np.array([True, True, False, True])
    got = nearest_in_cell_sorted(np.array([[0.5], [0.9], [-2.0], [0.1]]), actions, np.zeros(4, int), candidates)
    np.testing.assert_array_equal(got, [0, 0, 1, 1])


def test_a_cell_without_candidates_is_refused():
    with pytest.raises(ValueError, match="candidate"):
        nearest_in_cell_sorted(np.zeros((2, 1)), np.zeros((2, 1)), np.array([0, 1]), np.array([True, False]))
