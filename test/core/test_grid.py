"""The scrolling window: shifts, lattice origin, published data (SPEC §2, §7)."""

from __future__ import annotations

import math

from dyngrid_ros.core.grid import ScrollingGrid
from dyngrid_ros.core.rules import CELL_RULES
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

RES = 0.05


def filled(rule: str, n: int = 40, seed: int = 0, margin: int | None = None) -> ScrollingGrid:
    """Make a grid where many cells hold some state of ``rule`` and some are unknown."""
    grid = ScrollingGrid(RES, n * RES, rule, margin=margin)
    fill(grid, np.random.default_rng(seed))
    assert grid.known().any() and not grid.known().all()
    return grid


def fill(grid: ScrollingGrid, rng: np.random.Generator, times: int = 30) -> None:
    n = grid.n
    for _ in range(times):
        cells = np.unique(rng.integers(0, n * n, n * n // 10))
        grid.rule.update(grid.buffer_index(cells), float(rng.choice([-1.0, 1.0])))


def state(grid: ScrollingGrid) -> list[np.ndarray]:
    """Copy the window's part of every state array (what a shift must move, hidden or not)."""
    return [grid.view(a).copy() for a, _ in grid.rule.state_arrays()]


def outside_is_initial(grid: ScrollingGrid) -> bool:
    """Check the buffer's invariant: every cell outside the window is initial (its layout)."""
    for array, initial in grid.rule.state_arrays():
        inside = np.zeros((grid.side, grid.side), bool)
        inside[grid.off_row:grid.off_row + grid.n, grid.off_col:grid.off_col + grid.n] = True
        rest = array.reshape(array.shape[:-1] + (grid.side, grid.side))[..., ~inside]
        if not (rest == initial).all():
            return False
    return True


def plain_copy_shift(old: np.ndarray, initial, dc: int, dr: int, n: int) -> np.ndarray:
    """Shift by a fresh array and one slice copy (no in-place tricks): the reference."""
    new = np.full_like(old, initial)
    # new[row, col] = old[row + dr, col + dc] where both are inside.
    rows_new = slice(max(0, -dr), min(n, n - dr))
    rows_old = slice(max(0, dr), min(n, n + dr))
    cols_new = slice(max(0, -dc), min(n, n - dc))
    cols_old = slice(max(0, dc), min(n, n + dc))
    if rows_new.start < rows_new.stop and cols_new.start < cols_new.stop:
        new[..., rows_new, cols_new] = old[..., rows_old, cols_old]
    return new


@pytest.mark.parametrize('rule', list(CELL_RULES))
@pytest.mark.parametrize('margin', [0, 2, None])
@pytest.mark.parametrize('dc, dr', [(1, 0), (0, 1), (-1, 0), (0, -1), (3, -2), (-7, 5),
                                    (39, 0), (0, -39), (40, 0), (-3, 100)])
def test_shift_equals_a_plain_copy(rule, margin, dc, dr):
    grid = filled(rule, margin=margin)
    grid.shift(1, -1)                      # the window off the buffer's centre
    arrays = state(grid)
    origin = (grid.origin_col, grid.origin_row)
    grid.shift(dc, dr)
    assert (grid.origin_col, grid.origin_row) == (origin[0] + dc, origin[1] + dr)
    for (array, initial), before in zip(grid.rule.state_arrays(), arrays):
        assert np.array_equal(grid.view(array), plain_copy_shift(before, initial, dc, dr, grid.n))
    assert outside_is_initial(grid)


@pytest.mark.parametrize('rule', ['majority', 'evidence'])
@given(moves=st.lists(st.tuples(st.integers(-6, 6), st.integers(-6, 6)), max_size=12),
       seed=st.integers(0, 1000))
@settings(max_examples=30, deadline=None)
def test_published_data_of_the_buffered_window_equals_a_plain_copy(rule, moves, seed):
    buffered = ScrollingGrid(RES, 30 * RES, rule, margin=3)
    plain = ScrollingGrid(RES, 30 * RES, rule, margin=0)       # copies at every shift
    rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
    for dc, dr in moves:
        for grid, rng in ((buffered, rng_a), (plain, rng_b)):
            fill(grid, rng, times=2)
            grid.shift(dc, dr)
        assert np.array_equal(buffered.occupancy_data(), plain.occupancy_data())
        assert buffered.origin == plain.origin
        assert outside_is_initial(buffered)


def published(belief: np.ndarray, known: np.ndarray) -> np.ndarray:
    """SPEC §2 by hand: -1 unknown, else round(50 (b + 1)) clipped to 0..100."""
    value = np.clip(np.array([round(50.0 * (b + 1.0)) for b in belief]), 0, 100)
    return np.where(known, value, -1).astype(np.int8)


steps = st.lists(st.one_of(
    st.tuples(st.just('update'), st.integers(0, 10**6), st.sampled_from([-1.0, 1.0, 0.4, -0.7])),
    st.tuples(st.just('shift'), st.integers(-8, 8), st.integers(-8, 8)),
    st.tuples(st.just('forget'), st.just(0), st.just(0)),
    st.tuples(st.just('clear'), st.just(0), st.just(0)),
    st.tuples(st.just('place'), st.integers(-50, 50), st.integers(-50, 50)),
    st.tuples(st.just('publish'), st.just(0), st.just(0))), max_size=30)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@given(script=steps)
@settings(max_examples=25, deadline=None)
def test_published_data_is_the_belief_of_known_cells_whatever_happened(rule, script):
    # Readings, shifts, forgetting, clears and jumps: the published window is
    # always SPEC §2's of the belief, -1 exactly where the state is initial.
    grid = ScrollingGrid(RES, 30 * RES, rule, margin=3)
    n = grid.n
    for kind, a, b in script:
        if kind == 'update':
            rng = np.random.default_rng(a)
            # Window cells, and a few cells of the margin (as the cone's clipping allows).
            cells = grid.buffer_index(np.unique(rng.integers(0, n * n, rng.integers(1, 200))))
            obs = b if a % 2 else np.full(len(cells), b) * rng.uniform(0.1, 1.0, len(cells))
            grid.rule.update_reading(cells[::2], -abs(obs) if a % 2 else -np.abs(obs[::2]),
                                     cells[1::2], abs(obs) if a % 2 else np.abs(obs[1::2]))
        elif kind == 'shift':
            grid.shift(a, b)
        elif kind == 'forget':
            grid.rule.forget()
        elif kind == 'clear':
            grid.clear()
        elif kind == 'place':
            grid.place(a * RES, b * RES)
        data = grid.occupancy_data()
        known = grid.known()
        assert np.array_equal(data, published(grid.belief(), known))
        for array, initial in grid.rule.state_arrays():
            window = grid.view(array).reshape(array.shape[:-1] + (n * n,))
            assert np.all(window[..., ~known] == initial)
        assert outside_is_initial(grid)


@pytest.mark.parametrize('rule', list(CELL_RULES))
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
    assert not grid.known()[~keep.ravel()].any()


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
    grid.rule.update(np.array([grid.buffer_index(cell)]), 1.0)
    assert grid.centre_on(0.01 + 3 * RES, 0.01 - 2 * RES) == (3, -2)
    moved = grid.index_of(0.33, -0.41)
    assert moved != cell and grid.known()[moved]
    assert grid.rule.known.sum() == 1
    assert grid.centre_on(0.01 + 3 * RES, 0.01 - 2 * RES) == (0, 0)


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_published_data_unknown_is_minus_one_else_rounded_belief(rule):
    grid = filled(rule)
    data = grid.occupancy_data()
    assert data.dtype == np.int8 and data.shape == (grid.n * grid.n,)
    belief = grid.belief()
    known = grid.known()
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
    grid.rule.update(np.array([grid.buffer_index(index)]), 1.0)
    data = grid.occupancy_data().reshape(grid.n, grid.n)
    assert data[5, 3] == 70 and (data >= 0).sum() == 1          # b = 2 * 0.7 - 1


def test_size_is_rounded_to_whole_cells():
    grid = ScrollingGrid(0.05, 10.0, 'differential')
    assert grid.n == 200 and grid.width == grid.height == 200
    assert grid.side == 200 + 2 * grid.margin and grid.rule.n_cells == grid.side ** 2
    assert grid.centre == 100


@given(moves=st.lists(st.tuples(st.integers(-9, 9), st.integers(-9, 9)), max_size=6),
       margin=st.sampled_from([0, 3, 20]))
@settings(max_examples=40, deadline=None)
def test_a_layer_moves_with_the_window_and_resets_what_enters(moves, margin):
    grid = ScrollingGrid(0.1, 2.0, 'majority', margin=margin)
    layer = grid.add_layer(np.float64, -np.inf)
    n = grid.n
    # Each window cell's layer value names its map-frame cell.
    rows, cols = np.divmod(np.arange(n * n), n)
    layer[grid.buffer_index(np.arange(n * n))] = (
        (rows + grid.origin_row) * 1000 + cols + grid.origin_col)
    kept = set(((rows + grid.origin_row) * 1000 + cols + grid.origin_col).tolist())
    for dc, dr in moves:
        grid.shift(dc, dr)
        # What stayed in the window all along keeps its value; the rest is reset.
        kept &= set(((rows + grid.origin_row) * 1000 + cols + grid.origin_col).tolist())
    values = grid.view(layer).ravel()
    expected = (rows + grid.origin_row) * 1000 + cols + grid.origin_col
    survived = np.isin(expected, list(kept))
    assert np.array_equal(values[survived], expected[survived])
    assert (values[~survived] == -np.inf).all()
    grid.clear()
    assert (layer == -np.inf).all()
