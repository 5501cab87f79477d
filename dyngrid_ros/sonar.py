"""
The sonar observation model: which cells one reading touches (SPEC §5).

A reading from a sensor at (x, y, yaw) with range r and half-angle a touches
the cells whose centres lie in the cone: within bearing a of the acoustic axis
and at distance d from the sensor with d < r - w/2 (emptiness evidence) or
r - w/2 <= d <= r + w/2 (surface evidence, the *arc*), w the arc width.

Nothing here computes a trigonometric function per cell per reading. For each
grid geometry and field of view, a *polar template* lists every cell offset
around a sensor placed at one of ``SUBCELL**2`` positions inside its cell, with
the offset's distance and bearing, sorted by bearing. The cells of a cone are
then one contiguous slice of the template (two searches on the bearing), cut by
distance with one comparison. The sensor position is rounded to the nearest of
those sub-cell positions, at most ``resolution / (2 * SUBCELL)`` away, which
is far below the accuracy of a sonar cone. Templates come in a few radii so
that short readings only scan a short template.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

from dyngrid_ros.params import param, ParamSet
import numpy as np

__all__ = ['BEAMS', 'Footprint', 'PROFILES', 'SonarModel', 'SonarParams', 'SUBCELL',
           'TAPER_FLOOR']

BEAMS = ('cone', 'axis')
PROFILES = ('uniform', 'tapered')

#: Sensor positions per cell side at which the polar templates are made.
SUBCELL = 4
#: Smallest |o| that the tapered profile gives (observations are never 0).
TAPER_FLOOR = 0.05
#: Radii (metres) of the short templates; the last one covers the longest reading.
_TIERS = (1.0, 2.0, 3.0, 4.0)
#: Polar templates shared by every model, keyed by geometry, radius, fov, sub-cell.
_TEMPLATES: dict[tuple, _Template] = {}
_MAX_TEMPLATES = 8 * (len(_TIERS) + 1) * SUBCELL * SUBCELL
_TWO_PI = 2.0 * math.pi
_NO_CELLS = np.zeros(0, np.intp)
_NO_CELLS.flags.writeable = False


@dataclass(frozen=True)
class SonarParams(ParamSet):
    """How one sonar reading becomes evidence (SPEC §5)."""

    prefix = 'sonar'

    arc_width: float = param(
        0.0, 'width w (m) of the band of surface evidence around the range; '
        '0 = max(resolution, 0.05)', low=0.0, high=10.0)
    field_of_view: float = param(
        0.0, "full cone angle (rad) used instead of the message's; 0 = from the message",
        low=0.0, high=_TWO_PI, high_open=True)
    clear_on_max_reading: bool = param(
        True, 'a reading at or beyond max_range (or +inf) clears the cone up to max_range; '
        'false drops it')
    beam: str = param('cone', 'cells touched: the whole cone, or only those on the '
                      'acoustic axis (Borenstein)', choices=BEAMS)
    evidence_profile: str = param(
        'uniform', 'uniform: |o| = 1 in the whole cone (the paper); tapered: |o| falls off '
        'with the angle from the axis and with range', choices=PROFILES)


class Footprint(NamedTuple):
    """
    The cells one reading touches and their observations.

    :ivar empty: Distinct flat indices of cells with emptiness evidence.
    :ivar arc: Distinct flat indices of cells with surface evidence (disjoint
        from ``empty``).
    :ivar empty_obs: -1.0, or one negative float per cell of ``empty``.
    :ivar arc_obs: +1.0, or one positive float per cell of ``arc``.

    """

    empty: np.ndarray
    arc: np.ndarray
    empty_obs: float | np.ndarray
    arc_obs: float | np.ndarray

    @property
    def cells(self) -> np.ndarray:
        """Every touched cell, empty ones first."""
        return np.concatenate([self.empty, self.arc])


class _Template(NamedTuple):
    # Cells around a sensor at one sub-cell position, sorted by bearing, with
    # the first cells repeated at bearing + 2 pi so that any cone is a slice.
    bearing: np.ndarray     # float64, non-decreasing, from -pi
    dist: np.ndarray        # float64, distance of the cell centre from the sensor
    flat: np.ndarray        # intp, row offset * width + column offset
    col: np.ndarray         # int16 column offset from the sensor's cell
    row: np.ndarray         # int16 row offset
    pos: np.ndarray         # int32 [row + pos_k, col + pos_k] -> index, -1 if absent
    pos_k: int
    n_main: int             # cells before the repeated ones


def _build_template(fx: float, fy: float, radius: float, resolution: float, width: int,
                    wrap: float) -> _Template:
    k = int(math.ceil(radius / resolution)) + 1
    offsets = np.arange(-k, k + 1)
    col, row = np.meshgrid(offsets, offsets)
    col = col.ravel()
    row = row.ravel()
    cx = (col + 0.5 - fx) * resolution
    cy = (row + 0.5 - fy) * resolution
    dist = np.hypot(cx, cy)
    keep = dist <= radius
    col, row, cx, cy, dist = col[keep], row[keep], cx[keep], cy[keep], dist[keep]
    bearing = np.arctan2(cy, cx)
    order = np.argsort(bearing, kind='stable')
    # Repeat the cells of the first `wrap` radians after the end, 2 pi later.
    extra = order[: np.searchsorted(bearing[order], -math.pi + wrap, 'right')]
    index = np.concatenate([order, extra])
    bearing = np.concatenate([bearing[order], bearing[extra] + _TWO_PI])
    col = col[index].astype(np.int16)
    row = row[index].astype(np.int16)
    flat = (row.astype(np.intp) * width + col).astype(np.intp)
    pos = np.full((2 * k + 1, 2 * k + 1), -1, np.int32)
    pos[row[:len(order)] + k, col[:len(order)] + k] = np.arange(len(order), dtype=np.int32)
    return _Template(bearing, dist[index], flat, col, row, pos, k, len(order))


class SonarModel:
    """
    The cone model of SPEC §5 over a grid of ``width`` x ``height`` cells.

    Positions given to :meth:`footprint` are in metres from the corner of cell
    (0, 0); flat index = row * width + column, row 0 at the lowest y.

    :ivar params: The :class:`SonarParams`.
    :ivar resolution: Metres per cell.
    :ivar arc_width: The arc width w in metres, ``arc_width`` or its automatic value.

    """

    def __init__(self, params: SonarParams | None, resolution: float, width: int,
                 height: int | None = None) -> None:
        self.params = SonarParams() if params is None else params
        self.resolution = float(resolution)
        self.width = int(width)
        self.height = self.width if height is None else int(height)
        self.arc_width = self.params.arc_width or max(self.resolution, 0.05)
        self._long: dict[tuple[float, int, int], float] = {}
        self._tapered = self.params.evidence_profile == 'tapered'
        self._axis = self.params.beam == 'axis'

    # -- public -----------------------------------------------------------

    def field_of_view(self, message_fov: float) -> float:
        """Return the full cone angle for a reading whose message says ``message_fov``."""
        return self.params.field_of_view or message_fov

    def footprint(self, x: float, y: float, yaw: float, range_: float, field_of_view: float,
                  *, max_range: float, echo: bool = True, clear: bool = True) -> Footprint:
        """
        Cells touched by one reading.

        :param x: Sensor position in metres from the grid's corner.
        :param y: Sensor position in metres from the grid's corner.
        :param yaw: Direction of the acoustic axis (radians, map frame).
        :param range_: Distance r of the echo, or how far to clear when ``echo``
            is false.
        :param field_of_view: Full cone angle in (0, 2 pi) radians.
        :param max_range: The sensor's maximum range (scales the tapered profile).
        :param echo: True for an echo at ``range_`` (empty cells before the arc,
            the arc); false for no echo (empty cells up to ``range_``, no arc).
        :param clear: False to give only the arc (an object too close).
        :returns: A :class:`Footprint`; every index is inside the grid and no
            cell appears twice.

        """
        w2 = 0.5 * self.arc_width
        if echo:
            near, far = range_ - w2, range_ + w2
        else:
            near = far = range_
        if not clear:
            near = -1.0
        if self._axis:
            return self._axis_footprint(x, y, yaw, range_, near, far, echo, max_range)
        half = 0.5 * field_of_view
        res = self.resolution
        width = self.width
        gx, gy = x / res, y / res
        base_c, base_r = math.floor(gx), math.floor(gy)
        # The sub-cell position the template was made for.
        qx = min(int((gx - base_c) * SUBCELL), SUBCELL - 1)
        qy = min(int((gy - base_r) * SUBCELL), SUBCELL - 1)
        tpl = self._template(qx, qy, far, field_of_view)
        lo = (yaw - half + math.pi) % _TWO_PI - math.pi
        hi = lo + 2.0 * half
        bearing = tpl.bearing
        i0 = int(bearing.searchsorted(lo, 'left'))
        i1 = int(bearing.searchsorted(hi, 'right'))
        dist = tpl.dist[i0:i1]
        flat = tpl.flat[i0:i1]
        within = dist <= far if echo else dist < far
        if not self._inside(base_c, base_r, far):
            if not (-far <= x <= width * res + far and -far <= y <= self.height * res + far):
                return self._nothing()
            self._clip(within, tpl, i0, i1, base_c, base_r, gx, gy, lo, hi, far)
        base = base_r * width + base_c
        if echo:
            is_empty = dist < near
            if not clear:
                is_arc = within
            else:
                is_empty &= within
                is_arc = within ^ is_empty
            appended = self._axis_in_arc(tpl, i0, i1, is_empty, is_arc, x, y, yaw, range_,
                                         base_c, base_r)
            empty = flat[is_empty]
            empty += base
            arc = flat[is_arc]
            if appended >= 0:
                arc = np.append(arc, appended - base)
            arc += base
        else:
            empty = flat[within]
            empty += base
            arc = _NO_CELLS
        if not self._tapered:
            return Footprint(empty, arc, -1.0, 1.0)
        angle = tpl.bearing[i0:i1] - (lo + half)
        strength = self._taper(angle, dist, half, max_range)
        if not echo:
            return Footprint(empty, arc, -strength[within], 1.0)
        arc_obs = strength[is_arc]
        if appended >= 0:
            arc_obs = np.append(arc_obs, 1.0)
        return Footprint(empty, arc, -strength[is_empty], arc_obs)

    def _nothing(self) -> Footprint:
        return Footprint(_NO_CELLS, _NO_CELLS, -1.0, 1.0)

    def _axis_in_arc(self, tpl: _Template, i0: int, i1: int, is_empty: np.ndarray,
                     is_arc: np.ndarray, x: float, y: float, yaw: float, range_: float,
                     base_c: int, base_r: int) -> int:
        """
        Make sure the cell on the axis at distance r gets surface evidence.

        Moves it from the empty cells to the arc when the cone has it, and
        returns -1; returns its flat index when the cone misses it (it is then
        appended to the arc), or -1 when it is outside the grid.
        """
        axis = self._axis_cell(x, y, yaw, range_)
        if axis < 0:
            return -1
        dc = axis % self.width - base_c
        dr = axis // self.width - base_r
        k = tpl.pos_k
        if abs(dc) <= k and abs(dr) <= k:
            j = int(tpl.pos[dr + k, dc + k])
            if j >= 0:
                if not i0 <= j < i1:
                    j += tpl.n_main
                if i0 <= j < i1:
                    j -= i0
                    if is_arc[j]:
                        return -1
                    if is_empty[j]:
                        is_empty[j] = False
                        is_arc[j] = True
                        return -1
        return axis

    # -- internals ----------------------------------------------------------

    def _inside(self, base_c: int, base_r: int, far: float) -> bool:
        reach = int(far / self.resolution) + 2
        return (base_c - reach >= 0 and base_c + reach < self.width
                and base_r - reach >= 0 and base_r + reach < self.height)

    def _clip(self, within: np.ndarray, tpl: _Template, i0: int, i1: int, base_c: int,
              base_r: int, gx: float, gy: float, lo: float, hi: float, far: float) -> None:
        # Drop the cells outside the grid, testing only the sides of the grid
        # that the cone's bounding box crosses. A touched cell's centre lies in
        # the sector, so its column is within half a cell of the sector's box.
        xs = [0.0, math.cos(lo), math.cos(hi)]
        ys = [0.0, math.sin(lo), math.sin(hi)]
        for k in range(-2, 7):
            axis = 0.5 * math.pi * k
            if lo < axis < hi:
                xs.append(math.cos(axis))
                ys.append(math.sin(axis))
        reach = far / self.resolution
        low_c, high_c = gx + min(xs) * reach < 1.0, gx + max(xs) * reach > self.width - 2
        if low_c or high_c:
            col = tpl.col[i0:i1]
            if low_c:
                within &= col >= -base_c
            if high_c:
                within &= col < self.width - base_c
        low_r, high_r = gy + min(ys) * reach < 1.0, gy + max(ys) * reach > self.height - 2
        if low_r or high_r:
            row = tpl.row[i0:i1]
            if low_r:
                within &= row >= -base_r
            if high_r:
                within &= row < self.height - base_r

    def _template(self, qx: int, qy: int, far: float, fov: float) -> _Template:
        radius = next((t for t in _TIERS if far <= t), None)
        if radius is None:
            # One long template per sub-cell position, grown in steps of a
            # quarter metre when a longer reading comes.
            radius = self._long.get((fov, qx, qy), 0.0)
            if far > radius:
                old = (radius, fov, qx, qy)
                radius = math.ceil(far * 4.0 + 1e-9) / 4.0
                self._long[(fov, qx, qy)] = radius
                _TEMPLATES.pop(self._key(old), None)
        key = self._key((radius, fov, qx, qy))
        tpl = _TEMPLATES.get(key)
        if tpl is None:
            if len(_TEMPLATES) > _MAX_TEMPLATES:
                _TEMPLATES.clear()
            tpl = _build_template((qx + 0.5) / SUBCELL, (qy + 0.5) / SUBCELL, radius,
                                  self.resolution, self.width, fov)
            _TEMPLATES[key] = tpl
        return tpl

    def _key(self, key: tuple) -> tuple:
        return (self.resolution, self.width) + key

    def sensor_cell_position(self, x: float, y: float) -> tuple[float, float]:
        """
        Where the templates place a sensor given at (x, y): the sub-cell rounding.

        Tests use it to check the model against a brute-force cone.
        """
        res = self.resolution
        gx, gy = x / res, y / res
        base_c, base_r = math.floor(gx), math.floor(gy)
        qx = min(int((gx - base_c) * SUBCELL), SUBCELL - 1)
        qy = min(int((gy - base_r) * SUBCELL), SUBCELL - 1)
        return ((base_c + (qx + 0.5) / SUBCELL) * res, (base_r + (qy + 0.5) / SUBCELL) * res)

    @staticmethod
    def _taper(angle: np.ndarray, dist: np.ndarray, half: float,
               max_range: float) -> np.ndarray:
        # 1 - (angle / a)^2 across the cone, times 1 - d / (2 max_range) along it.
        strength = angle * (1.0 / half)
        np.square(strength, out=strength)
        np.subtract(1.0, strength, out=strength)
        strength *= 1.0 - dist * (0.5 / max_range)
        np.clip(strength, TAPER_FLOOR, 1.0, out=strength)
        return strength

    def _axis_cell(self, x: float, y: float, yaw: float, range_: float) -> int:
        res = self.resolution
        c = math.floor((x + range_ * math.cos(yaw)) / res)
        r = math.floor((y + range_ * math.sin(yaw)) / res)
        if 0 <= c < self.width and 0 <= r < self.height:
            return r * self.width + c
        return -1

    def _with_axis_cell(self, x: float, y: float, yaw: float, range_: float, near: float,
                        empty: np.ndarray, arc: np.ndarray, empty_obs: float | np.ndarray,
                        arc_obs: float | np.ndarray) -> tuple:
        # At least the cell on the axis at distance r gets surface evidence.
        axis = self._axis_cell(x, y, yaw, range_)
        if axis < 0 or (arc == axis).any():
            return empty, arc, empty_obs, arc_obs
        if near > 0.0:
            keep = empty != axis
            if not keep.all():
                empty = empty[keep]
                if not isinstance(empty_obs, float):
                    empty_obs = empty_obs[keep]
        arc = np.append(arc, axis)
        if not isinstance(arc_obs, float):
            arc_obs = np.append(arc_obs, 1.0)
        return empty, arc, empty_obs, arc_obs

    def _axis_footprint(self, x: float, y: float, yaw: float, range_: float, near: float,
                        far: float, echo: bool, max_range: float) -> Footprint:
        # Cells the acoustic axis passes through, sampled finely along the ray.
        res = self.resolution
        step = res / 8.0
        t = np.arange(0.0, far + step, step)
        t[-1] = min(t[-1], far)
        px = x + t * math.cos(yaw)
        py = y + t * math.sin(yaw)
        col = np.floor(px / res).astype(np.intp)
        row = np.floor(py / res).astype(np.intp)
        ok = (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        flat = (row * self.width + col)[ok]
        cx, cy = (col[ok] + 0.5) * res, (row[ok] + 0.5) * res
        if len(flat):
            # The ray enters each cell once: drop repeats of the previous sample.
            first = np.ones(len(flat), bool)
            first[1:] = flat[1:] != flat[:-1]
            flat, cx, cy = flat[first], cx[first], cy[first]
        dist = np.hypot(cx - x, cy - y)
        if echo:
            is_empty = dist < near
            is_arc = ~is_empty & (dist <= far)
            empty, arc = flat[is_empty], flat[is_arc]
        else:
            is_empty = dist < far
            empty, arc = flat[is_empty], flat[:0]
        empty_obs: float | np.ndarray = -1.0
        arc_obs: float | np.ndarray = 1.0
        if self._tapered:
            # On the axis only range tapers the evidence.
            strength = np.clip(1.0 - dist * (0.5 / max_range), TAPER_FLOOR, 1.0)
            empty_obs = -strength[is_empty]
            if echo:
                arc_obs = strength[is_arc]
        if echo:
            empty, arc, empty_obs, arc_obs = self._with_axis_cell(
                x, y, yaw, range_, near, empty, arc, empty_obs, arc_obs)
        return Footprint(empty, arc, empty_obs, arc_obs)
