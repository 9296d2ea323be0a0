"""StateGrid (thesis §4.3.1): cell ids, edge conventions, bounds, sink, bad configs."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpo_ros.core import StateGrid


def thesis_grid(**kw):
    # §4.3.1 example: [2;4] x [-4;4], k = [2, 4]
    #   dim 0: [2,3) [3,4]      dim 1: [-4,-2) [-2,0) [0,2) [2,4]
    return StateGrid([2, 4], [2.0, -4.0], [4.0, 4.0], **kw)


def test_thesis_example_convention_half_open_last_closed():
    g = thesis_grid()
    assert g.n_cells == 8 and g.ndim == 2
    states = np.array([
        [2.0, -4.0],      # both lows -> (0, 0)
        [2.999, -2.0001],  # just below the first boundaries -> (0, 0)
        [3.0, -2.0],      # exactly on boundaries -> upper cells (1, 1)
        [3.0, 0.0],       # (1, 2)
        [2.5, 2.0],       # (0, 3)
        [4.0, 4.0],       # exactly on high -> last cell (1, 3), the closed [3,4] / [2,4]
        [4.0, 1.9999],    # (1, 2)
    ])
    expected = np.array([[0, 0], [0, 0], [1, 1], [1, 2], [0, 3], [1, 3], [1, 2]])
    np.testing.assert_array_equal(g.coords(states), expected)
    # row-major flat ids: id = c0 * 4 + c1
    np.testing.assert_array_equal(g.cells(states), [0, 0, 5, 6, 3, 7, 6])
    assert g.cells(states).dtype == np.int64


def test_cell_bounds_of_thesis_grid():
    g = thesis_grid()
    lower, upper = g.cell_bounds(np.array([0, 5, 7]))
    np.testing.assert_array_equal(lower, [[2, -4], [3, -2], [3, 2]])
    np.testing.assert_array_equal(upper, [[3, -2], [4, 0], [4, 4]])


def test_out_of_bounds_goes_to_nearest_edge_cell_per_dimension():
    g = thesis_grid()
    states = np.array([
        [1.0, 100.0],     # below dim 0, above dim 1 -> (0, 3)
        [-1e12, -1e12],   # -> (0, 0)
        [1e12, -1.0],     # -> (1, 1)
        [4.0 + 1e-12, 4.0 + 1e-12],  # just above high -> last cell (1, 3)
        [np.nextafter(2.0, -np.inf), 0.5],  # just below low -> first cell along dim 0
    ])
    np.testing.assert_array_equal(g.coords(states), [[0, 3], [0, 0], [1, 1], [1, 3], [0, 2]])


def test_full_enumeration_is_row_major_bijection():
    g = StateGrid([3, 2, 4], [0, 0, 0], [3, 2, 4])
    coords = np.array(list(itertools.product(range(3), range(2), range(4))))
    ids = g.ids_from_coords(coords)
    np.testing.assert_array_equal(ids, np.arange(24))  # last dimension varies fastest
    np.testing.assert_array_equal(g.coords_from_ids(ids), coords)
    # cell centres (x + 0.5 with unit cells) land in their own cell
    np.testing.assert_array_equal(g.cells(coords + 0.5), np.arange(24))


@settings(max_examples=60, deadline=None)
@given(bins=st.lists(st.integers(1, 6), min_size=1, max_size=4), data=st.data())
def test_ids_coords_round_trip(bins, data):
    g = StateGrid(bins, np.zeros(len(bins)), np.ones(len(bins)))
    ids = np.array(data.draw(st.lists(st.integers(0, g.n_cells - 1), min_size=1, max_size=20)))
    coords = g.coords_from_ids(ids)
    assert coords.shape == (len(ids), len(bins))
    assert np.all(coords >= 0) and np.all(coords < np.asarray(bins))
    np.testing.assert_array_equal(g.ids_from_coords(coords), ids)
    # the lower corner / centre / a point just inside the upper corner all belong to the cell
    lower, upper = g.cell_bounds(ids)
    centre = (lower + upper) / 2
    np.testing.assert_array_equal(g.cells(centre), ids)


@settings(max_examples=60, deadline=None)
@given(p=st.integers(-3, 4), q=st.integers(0, 5), low=st.integers(-8, 8), data=st.data())
def test_exact_boundaries_belong_to_upper_cell(p, q, low, data):
    # Dyadic grid: width 2^p / 2^q is exact, so every boundary low + k*width is an exact float.
    bins = 2**q
    width = 2.0**p / bins
    g = StateGrid([bins], [float(low)], [low + 2.0**p])
    k = data.draw(st.integers(0, bins))
    x = low + k * width
    assert g.cells(np.array([[x]]))[0] == min(k, bins - 1)  # k == bins is `high` -> last cell
    if k > 0:
        just_below = x - width * 1e-9  # (nextafter can round back onto x once low is subtracted)
        assert g.cells(np.array([[just_below]]))[0] == k - 1


def test_minigolf_grid_representable_boundaries():
    # 12 cells on [0, 20]: 5, 10, 15 are exact boundaries 3, 6, 9 (20/12 * k)
    g = StateGrid([12], [0.0], [20.0], sink=True)
    s = np.array([[0.0], [5.0], [10.0], [15.0], [20.0], [1.6], [1.7], [25.0], [-3.0]])
    # 1.6 < 20/12 = 1.666.. -> cell 0, 1.7 -> cell 1
    np.testing.assert_array_equal(g.cells(s), [0, 3, 6, 9, 11, 0, 1, 11, 0])


def test_bounds_taken_from_first_batch_and_kept():
    g = StateGrid([4])
    assert not g.fitted
    with pytest.raises(RuntimeError):
        g.cells(np.array([[0.0]]))
    g.fit(np.array([[1.0], [5.0], [3.0]]))  # bounds [1, 5], width 1
    np.testing.assert_array_equal(g.low, [1.0])
    np.testing.assert_array_equal(g.high, [5.0])
    np.testing.assert_array_equal(g.cells(np.array([[1.0], [2.0], [4.5], [5.0]])), [0, 1, 3, 3])
    g.fit(np.array([[-100.0], [100.0]]))  # second batch: bounds kept
    np.testing.assert_array_equal(g.low, [1.0])
    np.testing.assert_array_equal(g.high, [5.0])
    np.testing.assert_array_equal(g.cells(np.array([[-100.0], [100.0]])), [0, 3])


def test_fixed_bounds_are_never_refit():
    g = StateGrid([2], [0.0], [2.0])
    g.fit(np.array([[10.0], [20.0]]))
    np.testing.assert_array_equal(g.low, [0.0])
    np.testing.assert_array_equal(g.high, [2.0])


def test_fit_returns_self_and_copies_bounds():
    states = np.array([[0.0, 1.0], [2.0, 3.0]])
    g = StateGrid([2, 2])
    assert g.fit(states) is g
    states[:] = 99.0  # mutating the batch afterwards must not move the grid
    np.testing.assert_array_equal(g.low, [0.0, 1.0])
    np.testing.assert_array_equal(g.high, [2.0, 3.0])


def test_sink_id():
    g = StateGrid([3, 4], [0, 0], [1, 1], sink=True)
    assert g.has_sink and g.sink_id == 12 == g.n_cells
    with pytest.raises(ValueError):
        StateGrid([3], [0], [1]).sink_id


def test_zero_extent_dimension_uses_first_cell():
    # dim 0 has zero extent (low == high): every state is in its first cell along that dim
    g = StateGrid([3, 2], [1.0, 0.0], [1.0, 2.0])
    s = np.array([[1.0, 0.5], [1.0, 1.5], [-7.0, 1.5], [9.0, 0.5]])
    np.testing.assert_array_equal(g.coords(s), [[0, 0], [0, 1], [0, 1], [0, 0]])
    assert np.all(np.isfinite(g.cell_bounds(np.array([0]))[0]))


def test_zero_extent_from_first_batch():
    g = StateGrid([5, 5]).fit(np.array([[2.0, 0.0], [2.0, 1.0], [2.0, 0.5]]))
    np.testing.assert_array_equal(g.coords(np.array([[2.0, 0.5]])), [[0, 2]])


def test_huge_sparse_grid_ids_fit_in_int64():
    g = StateGrid([5] * 9, np.zeros(9), np.ones(9))
    assert g.n_cells == 5**9
    s = np.array([np.full(9, 0.99), np.zeros(9)])
    np.testing.assert_array_equal(g.cells(s), [5**9 - 1, 0])


@pytest.mark.parametrize("kwargs", [
    dict(bins=[0]),
    dict(bins=[3, -1]),
    dict(bins=[2], low=[0.0]),                      # low without high
    dict(bins=[2], high=[1.0]),                     # high without low
    dict(bins=[2, 2], low=[0.0], high=[1.0]),       # wrong number of bounds
    dict(bins=[2], low=[1.0], high=[0.0]),          # high < low
    dict(bins=[2], low=[0.0], high=[np.inf]),
    dict(bins=[2], low=[np.nan], high=[1.0]),
    dict(bins=[2**31, 2**31]),                      # 2^62 cells do not fit the id space
])
def test_bad_configs_raise(kwargs):
    with pytest.raises(ValueError):
        StateGrid(**kwargs)


def test_bad_bounds_from_batch_raise():
    with pytest.raises(ValueError):
        StateGrid([2]).fit(np.array([[0.0], [np.inf]]))


def test_non_integer_bins_raise():
    with pytest.raises(ValueError):
        StateGrid([2.5], [0.0], [1.0])


def test_states_of_wrong_dimension_raise():
    g = StateGrid([2, 2], [0, 0], [1, 1])
    with pytest.raises(ValueError):
        g.cells(np.zeros((2, 3)))
