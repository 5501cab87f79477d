"""
The robot-centred scrolling window that owns the rule's state (SPEC §2, §7).

The window is square, ``n`` x ``n`` cells, axis-aligned with the map frame.
Its origin is kept as integer cell coordinates, so it is always a multiple of
the resolution. Window cell (col, row) is published at ``row * n + col``, row
0 at the lowest y.

The rule's state lives in a slightly larger square buffer of ``N = n + 2 m``
cells a side (``m`` the margin): the window is an ``n`` x ``n`` view into it at
offset (``off_col``, ``off_row``). A shift of the window by a few cells moves
the offset and resets the cells that leave, which costs a strip of cells;
only when the offset would leave the buffer is the window copied back to its
centre (one move of every state array along its cell axis, whatever the
rule keeps there). Every buffer cell outside the window is always in the
rule's initial state, so cells that enter the window are unknown.

The published values (SPEC §2) are the rule's own state array
:attr:`Rule.published`, which its kernels keep up to date as they change a
cell: the grid moves it with the rest of the state and publishes its window.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from dyngrid_ros.core.params import ParamError, ParamSet
from dyngrid_ros.core.rules import make_rule, Rule
import numpy as np

__all__ = ['ScrollingGrid', 'cells_per_side', 'margin_for']


def cells_per_side(size: float, resolution: float) -> int:
    """Cells along one side of a ``size`` metre window at ``resolution``."""
    return max(1, int(round(size / resolution)))


def margin_for(n: int) -> int:
    """Margin of the state buffer around an ``n`` cell window: a twentieth of it."""
    return max(2, n // 20)


class ScrollingGrid:
    """
    A square window of ``size`` metres at ``resolution`` over one rule's state.

    :param resolution: Metres per cell.
    :param size: Side of the window in metres (rounded to whole cells).
    :param rule: A rule name, or a :class:`Rule` over ``N * N`` cells.
    :param rule_params: The rule's parameters when ``rule`` is a name.
    :param margin: Margin ``m`` of the buffer in cells (0 copies at every shift);
        default :func:`margin_for`.

    :ivar n: Cells per side of the window (its width and height).
    :ivar margin: The margin m.
    :ivar side: Cells per side of the buffer, N = n + 2 m: the rule has N * N cells.
    :ivar rule: The rule owning the cell state.
    :ivar origin_col: Map-frame column of window cell (0, 0), integer.
    :ivar origin_row: Map-frame row of window cell (0, 0), integer.
    :ivar off_col: Buffer column of window cell (0, 0), in [0, 2 m].
    :ivar off_row: Buffer row of window cell (0, 0), in [0, 2 m].

    """

    def __init__(self, resolution: float, size: float, rule: str | Rule = 'differential',
                 rule_params: ParamSet | Mapping[str, Any] | None = None, *,
                 margin: int | None = None) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise ParamError(f'resolution={resolution!r} is out of range: expected a number > 0')
        self.resolution = float(resolution)
        self.n = cells_per_side(size, resolution)
        self.size = self.n * self.resolution
        self.margin = margin_for(self.n) if margin is None else int(margin)
        self.side = self.n + 2 * self.margin
        cells = self.side * self.side
        if isinstance(rule, Rule):
            if rule.n_cells != cells:
                raise ValueError(f'rule has {rule.n_cells} cells, the grid {cells}')
            self.rule = rule
        else:
            self.rule = make_rule(rule, cells, rule_params)
        self.centre = self.n // 2
        self.origin_col = -self.centre
        self.origin_row = -self.centre
        self.off_col = self.off_row = self.margin
        self.recentres = 0
        # Arrays of one value per buffer cell that move with the state (add_layer).
        self._layers: list[tuple[np.ndarray, Any]] = []

    # -- geometry -----------------------------------------------------------

    @property
    def width(self) -> int:
        return self.n

    @property
    def height(self) -> int:
        return self.n

    @property
    def origin(self) -> tuple[float, float]:
        """Map-frame corner (x, y) of window cell (0, 0) in metres."""
        return self.origin_col * self.resolution, self.origin_row * self.resolution

    @property
    def buffer_origin(self) -> tuple[float, float]:
        """Map-frame corner (x, y) of buffer cell (0, 0) in metres."""
        return ((self.origin_col - self.off_col) * self.resolution,
                (self.origin_row - self.off_row) * self.resolution)

    @property
    def window(self) -> tuple[int, int, int, int]:
        """Give the window in buffer cells: (first column, end column, first row, end row)."""
        return self.off_col, self.off_col + self.n, self.off_row, self.off_row + self.n

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """Map-frame (column, row) of the cell holding the point (x, y)."""
        return math.floor(x / self.resolution), math.floor(y / self.resolution)

    def index_of(self, x: float, y: float) -> int:
        """Window index (as published) of the cell holding map point (x, y), -1 outside."""
        c, r = self.cell_of(x, y)
        c -= self.origin_col
        r -= self.origin_row
        if 0 <= c < self.n and 0 <= r < self.n:
            return r * self.n + c
        return -1

    def buffer_index(self, window_index: int | np.ndarray) -> int | np.ndarray:
        """Return the rule's cell index of a window index."""
        r, c = np.divmod(window_index, self.n)
        return (r + self.off_row) * self.side + c + self.off_col

    def view(self, array: np.ndarray) -> np.ndarray:
        """Return the window's part of a state array (cell axis last) as ``(..., n, n)``."""
        grid = array.reshape(array.shape[:-1] + (self.side, self.side))
        return grid[..., self.off_row:self.off_row + self.n, self.off_col:self.off_col + self.n]

    def centre_on(self, x: float, y: float) -> tuple[int, int]:
        """
        Shift the window so that map point (x, y) is in the centre cell.

        :returns: The shift (columns, rows) applied; (0, 0) when none was needed.

        """
        c, r = self.cell_of(x, y)
        dc = c - self.centre - self.origin_col
        dr = r - self.centre - self.origin_row
        if dc or dr:
            self.shift(dc, dr)
        return dc, dr

    def place(self, x: float, y: float) -> None:
        """Clear everything and put map point (x, y) in the centre cell."""
        self._reset_all()
        c, r = self.cell_of(x, y)
        self.origin_col = c - self.centre
        self.origin_row = r - self.centre
        self.off_col = self.off_row = self.margin

    def shift(self, dc: int, dr: int) -> None:
        """
        Move the window by ``dc`` columns and ``dr`` rows (its origin moves by as much).

        State that leaves is dropped; cells that enter are unknown. A shift of
        the window's size or more clears everything.
        """
        n, m = self.n, self.margin
        self.origin_col += dc
        self.origin_row += dr
        if abs(dc) >= n or abs(dr) >= n:
            self._reset_all()
            self.off_col = self.off_row = m
            return
        c0, r0 = self.off_col, self.off_row
        c1, r1 = c0 + dc, r0 + dr
        if 0 <= c1 <= 2 * m and 0 <= r1 <= 2 * m:
            # Reset the strips that leave the window and those that enter it
            # (the latter are initial already, unless a rule's forgetting
            # touched them), then move the view.
            lo_c, hi_c = min(c0, c1), max(c0, c1) + n
            lo_r, hi_r = min(r0, r1), max(r0, r1) + n
            for array, initial in self._moving_arrays():
                grid = array.reshape(array.shape[:-1] + (self.side, self.side))
                if dc > 0:
                    grid[..., lo_r:hi_r, c0:c1] = initial
                    grid[..., lo_r:hi_r, c0 + n:c1 + n] = initial
                elif dc < 0:
                    grid[..., lo_r:hi_r, c1:c0] = initial
                    grid[..., lo_r:hi_r, c1 + n:c0 + n] = initial
                if dr > 0:
                    grid[..., r0:r1, lo_c:hi_c] = initial
                    grid[..., r0 + n:r1 + n, lo_c:hi_c] = initial
                elif dr < 0:
                    grid[..., r1:r0, lo_c:hi_c] = initial
                    grid[..., r1 + n:r0 + n, lo_c:hi_c] = initial
            self.off_col, self.off_row = c1, r1
            return
        self._recentre(c1 - m, dc, r1 - m, dr)

    def _recentre(self, dx: int, dc: int, dy: int, dr: int) -> None:
        # Copy the window back to the buffer's centre: buffer cell (col, row)
        # takes what was at (col + dx, row + dy), one move along the cell axis.
        n, m, side = self.n, self.margin, self.side
        step = dy * side + dx
        self.recentres += 1
        for array, initial in self._moving_arrays():
            flat = array.reshape(array.shape[:-1] + (side * side,))
            if step > 0:
                flat[..., :-step] = flat[..., step:]
            elif step < 0:
                flat[..., -step:] = flat[..., :step]
            grid = array.reshape(array.shape[:-1] + (side, side))
            # Everything outside the window back to the initial state ...
            grid[..., :m, :] = initial
            grid[..., m + n:, :] = initial
            grid[..., m:m + n, :m] = initial
            grid[..., m:m + n, m + n:] = initial
            # ... and the cells that entered the window.
            if dc > 0:
                grid[..., m:m + n, m + n - dc:m + n] = initial
            elif dc < 0:
                grid[..., m:m + n, m:m - dc] = initial
            if dr > 0:
                grid[..., m + n - dr:m + n, m:m + n] = initial
            elif dr < 0:
                grid[..., m:m - dr, m:m + n] = initial
        self.off_col = self.off_row = m

    def clear(self) -> None:
        """Every cell back to unknown; the window stays where it is."""
        self._reset_all()

    def add_layer(self, dtype: Any, initial: Any) -> np.ndarray:
        """
        Give a new array of one value per buffer cell, ``initial`` everywhere.

        It moves with the rule's state when the window scrolls, and cells that
        enter or leave the window, or are cleared, go back to ``initial``
        (the mapper keeps the time of each cell's last echo in one).
        """
        array = np.full(self.side * self.side, initial, dtype)
        self._layers.append((array, initial))
        return array

    def _reset_all(self) -> None:
        self.rule.reset()
        for array, initial in self._layers:
            array.fill(initial)

    def _moving_arrays(self) -> list[tuple[np.ndarray, Any]]:
        # The arrays a shift moves: the rule's state (its published values
        # among them) and the layers.
        return self.rule.state_arrays() + self._layers

    # -- output -------------------------------------------------------------

    def known(self) -> np.ndarray:
        """Bool per window cell (published order): touched and not forgotten since."""
        return self.view(self.rule.published).ravel() >= 0

    def belief(self) -> np.ndarray:
        """Return the rule's belief per window cell, published order (float64, a copy)."""
        return self.view(self.rule.belief()).ravel()

    def occupancy_data(self, out: np.ndarray | None = None) -> np.ndarray:
        """
        Give the published cell values (SPEC §2), int8, row-major, row 0 at the lowest y.

        Unknown cells are -1; the others ``round(50 * (b + 1))`` clipped to 0..100.

        :param out: An int8 array of ``n * n`` to fill; a fresh one when None.

        """
        data = np.empty(self.n * self.n, np.int8) if out is None else out
        np.copyto(data.reshape(self.n, self.n), self.view(self.rule.published))
        return data
