"""
The robot-centred scrolling window that owns the rule's state (SPEC §2, §7).

The window is square, ``n`` x ``n`` cells, axis-aligned with the map frame.
Its origin is kept as integer cell coordinates, so it is always a multiple of
the resolution. Cell (col, row) has flat index ``row * n + col``, row 0 at the
lowest y, which is also the order of the published data. Shifting copies every
state array of the rule in place (the cell is the last axis of each) and resets
the cells that enter to the rule's initial values.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from dyngrid_ros.params import ParamError, ParamSet
from dyngrid_ros.rules import make_rule, Rule
import numpy as np

__all__ = ['ScrollingGrid', 'cells_per_side']


def cells_per_side(size: float, resolution: float) -> int:
    """Cells along one side of a ``size`` metre window at ``resolution``."""
    return max(1, int(round(size / resolution)))


class ScrollingGrid:
    """
    A square window of ``size`` metres at ``resolution`` over one rule's state.

    :param resolution: Metres per cell.
    :param size: Side of the window in metres (rounded to whole cells).
    :param rule: A rule name, or a :class:`Rule` over ``n * n`` cells.
    :param rule_params: The rule's parameters when ``rule`` is a name.

    :ivar n: Cells per side (width and height).
    :ivar rule: The rule owning the cell state.
    :ivar origin_col: Map-frame column of cell (0, 0), integer.
    :ivar origin_row: Map-frame row of cell (0, 0), integer.

    """

    def __init__(self, resolution: float, size: float, rule: str | Rule = 'differential',
                 rule_params: ParamSet | Mapping[str, Any] | None = None) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise ParamError(f'resolution={resolution!r} is out of range: expected a number > 0')
        self.resolution = float(resolution)
        self.n = cells_per_side(size, resolution)
        self.size = self.n * self.resolution
        if isinstance(rule, Rule):
            if rule.n_cells != self.n * self.n:
                raise ValueError(f'rule has {rule.n_cells} cells, the grid {self.n * self.n}')
            self.rule = rule
        else:
            self.rule = make_rule(rule, self.n * self.n, rule_params)
        self.centre = self.n // 2
        self.origin_col = -self.centre
        self.origin_row = -self.centre
        self._data = np.empty(self.n * self.n, np.int8)
        self._scratch = np.empty(self.n * self.n, np.float64)
        self._unknown = np.empty(self.n * self.n, bool)

    # -- geometry -----------------------------------------------------------

    @property
    def width(self) -> int:
        return self.n

    @property
    def height(self) -> int:
        return self.n

    @property
    def origin(self) -> tuple[float, float]:
        """Map-frame corner (x, y) of cell (0, 0) in metres."""
        return self.origin_col * self.resolution, self.origin_row * self.resolution

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """Map-frame (column, row) of the cell holding the point (x, y)."""
        return math.floor(x / self.resolution), math.floor(y / self.resolution)

    def index_of(self, x: float, y: float) -> int:
        """Flat index of the cell holding map point (x, y), or -1 outside the window."""
        c, r = self.cell_of(x, y)
        c -= self.origin_col
        r -= self.origin_row
        if 0 <= c < self.n and 0 <= r < self.n:
            return r * self.n + c
        return -1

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
        self.rule.reset()
        c, r = self.cell_of(x, y)
        self.origin_col = c - self.centre
        self.origin_row = r - self.centre

    def shift(self, dc: int, dr: int) -> None:
        """
        Move the window by ``dc`` columns and ``dr`` rows (its origin moves by as much).

        State that leaves is dropped; cells that enter are unknown. A shift of
        the window's size or more clears everything.
        """
        n = self.n
        self.origin_col += dc
        self.origin_row += dr
        if abs(dc) >= n or abs(dr) >= n:
            self.rule.reset()
            return
        # new[row, col] = old[row + dr, col + dc]: in flat terms one move by
        # dr * n + dc along the cell axis, then the entering bands are reset.
        step = dr * n + dc
        for array, initial in self.rule.state_arrays():
            flat = array.reshape(array.shape[:-1] + (n * n,))
            if step > 0:
                flat[..., :-step] = flat[..., step:]
            elif step < 0:
                flat[..., -step:] = flat[..., :step]
            grid = array.reshape(array.shape[:-1] + (n, n))
            if dr > 0:
                grid[..., -dr:, :] = initial
            elif dr < 0:
                grid[..., :-dr, :] = initial
            if dc > 0:
                grid[..., :, -dc:] = initial
            elif dc < 0:
                grid[..., :, :-dc] = initial

    def clear(self) -> None:
        """Every cell back to unknown; the window stays where it is."""
        self.rule.reset()

    # -- output -------------------------------------------------------------

    def occupancy_data(self, out: np.ndarray | None = None) -> np.ndarray:
        """
        Compute the published cell values (SPEC §2), int8, row-major, row 0 at the lowest y.

        Unknown cells are -1; the others ``round(50 * (b + 1))`` clipped to 0..100.

        :param out: An int8 array of ``n * n`` to fill; a fresh one when None.

        """
        scratch = self._scratch
        np.multiply(self.rule.belief(), 50.0, out=scratch)
        scratch += 50.0
        np.rint(scratch, out=scratch)
        np.clip(scratch, 0.0, 100.0, out=scratch)
        data = np.empty(self.n * self.n, np.int8) if out is None else out
        np.copyto(data, scratch, casting='unsafe')
        np.logical_not(self.rule.known, out=self._unknown)
        np.copyto(data, -1, where=self._unknown)
        return data
