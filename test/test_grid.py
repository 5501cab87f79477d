"""The scrolling window: shifts, lattice origin, published data (SPEC §2, §7)."""

from __future__ import annotations

import math

from dyngrid_ros.grid import ScrollingGrid
from dyngrid_ros.rules import RULES
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

RES = 0.05


def filled(rule: str, n: int = 40, seed: int = 0) -> ScrollingGrid:
    """Make a grid where many cells hold some state of ``rule`` and some are unknown."""
    grid = ScrollingGrid(RES, n * RES, rule)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        cells = np.unique(rng.integers(0, n * n, n * n // 10))
        grid.rule.update(cells, float(rng.choice([-1.0, 1.0])))
    assert grid.rule.known.any() and not grid.rule.known.all()
    return grid


def state(grid: ScrollingGrid) -> list[np.ndarray]:
    return [a.copy() for a, _ in grid.rule.state_arrays()]


def plain_copy_shift(array: np.ndarray, initial, dc: int, dr: int, n: int) -> np.ndarray:
    """Shift by a fresh array and one slice copy (no in-place tricks): the reference."""
    out = np.full_like(array, initial)
    old = array.reshape(array.shape[:-1] + (n, n))
    new = out.reshape(old.shape)
    # new[row, col] = old[row + dr, col + dc] where both are inside.
    rows_new = slice(max(0, -dr), min(n, n - dr))
    rows_old = slice(max(0, dr), min(n, n + dr))
    cols_new = slice(max(0, -dc), min(n, n - dc))
    cols_old = slice(max(0, dc), min(n, n + dc))
    if rows_new.start < rows_new.stop and cols_new.start < cols_new.stop:
        new[..., rows_new, cols_new] = old[..., rows_old, cols_old]
    return out


@pytest.mark.parametrize('rule', list(RULES))
@pytest.mark.parametrize('dc, dr', [(1, 0), (0, 1), (-1, 0), (0, -1), (3, -2), (-7, 5),
                                    (39, 0), (0, -39), (40, 0), (-3, 100)])
def test_shift_equals_a_plain_copy(rule, dc, dr):
    grid = filled(rule)
    arrays = state(grid)
    origin = (grid.origin_col, grid.origin_row)
    grid.shift(dc, dr)
    assert (grid.origin_col, grid.origin_row) == (origin[0] + dc, origin[1] + dr)
    for (array, initial), before in zip(grid.rule.state_arrays(), arrays):
        assert np.array_equal(array, plain_copy_shift(before, initial, dc, dr, grid.n))


@pytest.mark.parametrize('rule', list(RULES))
@given(dc=st.integers(-12, 12), dr=st.integers(-12, 12))
@settings(max_examples=25, deadline=None)
def test_shift_by_k_and_back_keeps_the_overlap(rule, dc, dr):
    grid = filled(rule, n=30)
    before = grid.occupancy_data().reshape(30, 30).copy()
    grid.shift(dc, dr)
    grid.shift(-dc, -dr)
    after = grid.occupancy_data().reshape(30, 30)
    keep = np.zeros((30, 30), bool)
    keep[max(0, dr):min(30, 30 + dr), max(0, dc):min(30, 30 + dc)] = True
    assert np.array_equal(after[keep], before[keep])
    assert (after[~keep] == -1).all()                 # what left and came back is unknown
    assert not grid.rule.known[~keep.ravel()].any()


@pytest.mark.parametrize('rule', ['majority', 'differential'])
def test_shift_of_the_window_size_or_more_clears_everything(rule):
    grid = filled(rule)
    grid.shift(grid.n, 0)
    assert not grid.rule.known.any()
    assert (grid.occupancy_data() == -1).all()
    for array, initial in grid.rule.state_arrays():
        assert (array == initial).all()


@given(x=st.floats(-1e4, 1e4), y=st.floats(-1e4, 1e4),
       res=st.sampled_from([0.05, 0.1, 0.025, 0.2, 0.07]), n=st.integers(3, 60))
@settings(max_examples=200, deadline=None)
def test_origin_is_on_the_lattice_and_the_robot_in_the_centre_cell(x, y, res, n):
    grid = ScrollingGrid(res, n * res, 'histogramic')
    grid.centre_on(x, y)
    assert isinstance(grid.origin_col, int) and isinstance(grid.origin_row, int)
    ox, oy = grid.origin
    assert ox == grid.origin_col * res and oy == grid.origin_row * res
    assert grid.index_of(x, y) == grid.centre * n + grid.centre
    # The robot's cell, from the published origin, is the centre cell.
    assert math.floor(x / res) - grid.origin_col == grid.centre
    assert math.floor(y / res) - grid.origin_row == grid.centre


def test_centre_on_a_new_cell_shifts_and_keeps_the_world_position_of_cells():
    grid = ScrollingGrid(RES, 2.0, 'majority')
    grid.centre_on(0.01, 0.01)
    cell = grid.index_of(0.33, -0.41)
    grid.rule.update(np.array([cell]), 1.0)
    assert grid.centre_on(0.01 + 3 * RES, 0.01 - 2 * RES) == (3, -2)
    moved = grid.index_of(0.33, -0.41)
    assert moved != cell and grid.rule.known[moved]
    assert grid.rule.known.sum() == 1
    assert grid.centre_on(0.01 + 3 * RES, 0.01 - 2 * RES) == (0, 0)


@pytest.mark.parametrize('rule', list(RULES))
def test_published_data_unknown_is_minus_one_else_rounded_belief(rule):
    grid = filled(rule)
    data = grid.occupancy_data()
    assert data.dtype == np.int8 and data.shape == (grid.n * grid.n,)
    belief = grid.rule.belief()
    known = grid.rule.known
    expected = np.clip(np.array([round(50 * (b + 1)) for b in belief]), 0, 100)
    assert np.array_equal(data[known], expected[known])
    assert (data[~known] == -1).all()
    assert (~known).any() and known.any()


def test_published_data_is_row_major_with_row_0_at_lowest_y():
    grid = ScrollingGrid(RES, 1.0, 'probabilistic')   # 20 x 20
    grid.centre_on(0.0, 0.0)
    ox, oy = grid.origin
    # A point 3 cells right and 5 up from the corner of cell (0, 0).
    index = grid.index_of(ox + 3.5 * RES, oy + 5.5 * RES)
    assert index == 5 * grid.n + 3
    grid.rule.update(np.array([index]), 1.0)
    data = grid.occupancy_data().reshape(grid.n, grid.n)
    assert data[5, 3] == 70 and (data >= 0).sum() == 1          # b = 2 * 0.7 - 1


def test_size_is_rounded_to_whole_cells():
    grid = ScrollingGrid(0.05, 10.0, 'differential')
    assert grid.n == 200 and grid.width == grid.height == 200
    assert grid.rule.n_cells == 200 * 200
    assert grid.centre == 100
