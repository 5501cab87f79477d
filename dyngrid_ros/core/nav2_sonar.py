"""
nav2 RangeSensorLayer's sensor model, ported: which cells a reading touches, and what it says.

The ``nav2`` baseline is this sensor model plus a rule (``rules/nav2.py``, the
8-bit costs and their Bayes update). Both are ported from the published source
(``nav2_costmap_2d/plugins/range_sensor_layer.cpp`` and its header, in
ros-navigation/navigation2), read, not copied. No ``sonar.*`` parameter
applies to it except ``sonar.field_of_view``, which only says what the
sensor's cone angle is; its own are the rule's ``nav2.phi``,
``nav2.inflate_cone`` and ``nav2.clear_on_max_reading``.

One reading at range r from the sensor at O with heading theta_s, half angle
a = field_of_view / 2, on cells of side ``res``:

- The target cell (the one holding O + r (cos theta_s, sin theta_s)) is set
  to cost 233 first, if it lies in the window.
- Every cell of the bounding box of O and the cone's two edges drawn to
  1.2 r (``inflate_cone`` < 1: only cells near the triangle of those three
  points, by the source's barycentric test) takes, at its centre (phi from O,
  theta from the axis), ``sensor_model(r, phi, theta)``:
  lambda = delta(phi) gamma(theta), delta(phi) = 1 - (1 + tanh(2 (phi - phi_v))) / 2,
  gamma(theta) = 1 - (theta / a)^2 inside the cone, 0 outside; with the
  band width b = res * r (the source's "delta" is the resolution, used as a
  fraction of the range):
  phi < r - 2b: (1 - lambda) / 2; phi < r - b: rising to 1/2;
  phi < r + b: lambda (1/2 - J^2 / 2) + 1/2 with J = (r - phi) / b; beyond: 1/2.

What :meth:`Nav2SonarModel.observe` gives the rule: the cells in that order
with one observation each, nav2's sensor value s in [0, 1] (the probability
that the cell is occupied; 1/2 says nothing, and leaves the cost as it is),
the target cell first with :data:`TARGET` (set to 233), and again among the
box's cells when the box holds it. Every cell given is touched: the rule
publishes it.

No echo: nav2 drops a range above max_range unless ``clear_on_max_reading``;
with it, the reading is clamped to max_range and every cell of the box
(outside the cone too, with the default ``inflate_cone`` 1) gets sensor 0,
which sets it to cost 0. Here every no-echo reading (at or beyond max_range,
as the mapper defines it) is dropped unless ``nav2.clear_on_max_reading``
(:attr:`Nav2SonarModel.clear_on_max_reading`); nav2 itself would apply a
range of exactly max_range, with clearing off, as an echo at max_range. A
range of -inf (too close) is dropped (:attr:`Nav2SonarModel.marks_too_close`
is false), as nav2 drops a range below min_range.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['CONE_REACH', 'delta', 'gamma', 'Nav2SonarModel', 'normalize_angle',
           'sensor_model', 'TARGET']

#: Cones are drawn to this many times the range.
CONE_REACH = 1.2
#: The observation of an echo's target cell: the rule sets its cost to 233.
TARGET = 2.0


def normalize_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Bring an angle to (-pi, pi], as ``angles::normalize_angle`` does."""
    two_pi = 2.0 * math.pi
    angle = np.fmod(np.fmod(angle, two_pi) + two_pi, two_pi)
    return np.where(angle > math.pi, angle - two_pi, angle)


def gamma(theta: float | np.ndarray, max_angle: float) -> np.ndarray:
    """Angular weight: ``1 - (theta / max_angle)^2`` inside the cone, 0 outside."""
    theta = np.asarray(theta, dtype=np.float64)
    return np.where(np.abs(theta) > max_angle, 0.0, 1.0 - (theta / max_angle) ** 2)


def delta(phi: float | np.ndarray, phi_v: float) -> np.ndarray:
    """Range weight: ``1 - (1 + tanh(2 (phi - phi_v))) / 2``."""
    return 1.0 - (1.0 + np.tanh(np.multiply(2.0, np.subtract(phi, phi_v)))) / 2.0


def sensor_model(r: float, phi: float | np.ndarray, theta: float | np.ndarray, *,
                 resolution: float, max_angle: float, phi_v: float = 1.2) -> np.ndarray:
    """
    Give p(occupied) of a cell at distance ``phi`` and angle ``theta`` off the axis.

    :param r: The reading's range (m).
    :param resolution: The costmap's cell side; the source uses it as the
        band width per metre of range (its ``delta = resolution_``).
    :param max_angle: Half the field of view (rad).
    :param phi_v: The ``phi`` parameter of :func:`delta`.
    """
    phi = np.asarray(phi, dtype=np.float64)
    lam = delta(phi, phi_v) * gamma(theta, max_angle)
    band = resolution * r
    with np.errstate(divide='ignore', invalid='ignore'):
        empty = (1.0 - lam) * 0.5
        rising = lam * 0.5 * ((phi - (r - 2.0 * band)) / band) ** 2 + (1.0 - lam) * 0.5
        j = (r - phi) / band
        surface = lam * ((1.0 - 0.5 * j ** 2) - 0.5) + 0.5
        return np.select([(phi >= 0.0) & (phi < r - 2.0 * band), phi < r - band,
                          phi < r + band], [empty, rising, surface], 0.5)


class Nav2SonarModel:
    """
    nav2 RangeSensorLayer's sensor model over a buffer of ``side`` x ``side`` cells.

    Positions are in metres from the corner of cell (0, 0), flat index
    ``row * side + column``, as :class:`~dyngrid_ros.core.sonar.SonarModel`'s.

    :param params: The rule's parameters (``phi``, ``inflate_cone``,
        ``clear_on_max_reading``: :class:`~dyngrid_ros.core.rules.nav2.Nav2Params`).
    :ivar clear_on_max_reading: Whether a reading without echo is applied.
    :ivar marks_too_close: False: a reading of an object too close is dropped.
    """

    marks_too_close = False

    def __init__(self, params: Any, resolution: float, side: int) -> None:
        self.phi = float(params.phi)
        self.inflate_cone = float(params.inflate_cone)
        self.clear_on_max_reading = bool(params.clear_on_max_reading)
        self.resolution = float(resolution)
        self.side = int(side)
        self.set_window(0, self.side, 0, self.side)

    @classmethod
    def for_grid(cls, grid: Any, params: Any = None) -> Nav2SonarModel:
        """Give the model over ``grid``'s buffer, with its rule's parameters (not ``params``)."""
        return cls(grid.rule.params, grid.resolution, grid.side)

    def set_window(self, c0: int, c1: int, r0: int, r1: int) -> None:
        """Touch only cells with c0 <= column < c1 and r0 <= row < r1."""
        if not (0 <= c0 < c1 <= self.side and 0 <= r0 < r1 <= self.side):
            raise ValueError(f'window {(c0, c1, r0, r1)} is not inside the grid')
        self._window = (int(c0), int(c1), int(r0), int(r1))

    def observe(self, kind: str, stamp: float, sensor: int, x: float, y: float, yaw: float,
                range_: float, field_of_view: float, min_range: float, max_range: float,
                shown: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """
        Give the cells of one reading and their observations (see the module).

        :param kind: ``'echo'`` or ``'no_echo'`` (the mapper drops the others).
        :param x: Sensor position (m) from the buffer's corner, along the columns.
        :param y: The same along the rows.
        :param yaw: Sensor heading (rad) in the map frame.
        :param range_: The echo's range (m); a no-echo reading is drawn to ``max_range``.
        :param field_of_view: Full cone angle (rad), in (0, 2 pi).
        :param stamp: Not used: the model keeps nothing between readings.
        :param sensor: Not used.
        :param min_range: Not used.
        :param shown: Not used: the model does not read the map.
        """
        clear = kind == 'no_echo'
        r = max_range if clear else range_
        heading = math.atan2(math.sin(yaw), math.cos(yaw))
        target = self._target(x, y, r, heading)
        cells, cx, cy = self._box(x, y, r, heading, field_of_view)
        if clear:
            obs = np.zeros(len(cells))
        else:
            obs = np.full(len(cells), 0.5)
            # Sensor 1/2 leaves any cost as it is: only the cells of the cone
            # short of r + band get the sensor model.
            dx, dy = cx - x, cy - y
            phi = np.sqrt(dx * dx + dy * dy)
            near = np.flatnonzero(phi < r + self.resolution * r)
            theta = normalize_angle(np.arctan2(dy[near], dx[near]) - heading)
            half = 0.5 * field_of_view
            cone = np.abs(theta) <= half
            near = near[cone]
            obs[near] = sensor_model(r, phi[near], theta[cone], resolution=self.resolution,
                                     max_angle=half, phi_v=self.phi)
        if target is None:
            return cells, obs
        return np.concatenate(([target], cells)), np.concatenate(([TARGET], obs))

    def _cell(self, value: float, first: int) -> int:
        # worldToMapNoBounds: the cell of a coordinate, truncated toward 0 from
        # the window's corner (the costmap's origin), as the C++ cast does.
        res = self.resolution
        return first + int((value - first * res) / res)

    def _target(self, x: float, y: float, r: float, heading: float) -> int | None:
        # The flat index of the cell of the reading's target point, None outside the window.
        c0, c1, r0, r1 = self._window
        res = self.resolution
        tx = x + math.cos(heading) * r
        ty = y + math.sin(heading) * r
        if tx < c0 * res or ty < r0 * res:
            return None
        col, row = self._cell(tx, c0), self._cell(ty, r0)
        if col >= c1 or row >= r1:
            return None
        return row * self.side + col

    def _box(self, x: float, y: float, r: float, heading: float, field_of_view: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # The cells updated: the bounding box of the origin and the cone's edges
        # at 1.2 r, limited to the window (and to near the triangle when
        # inflate_cone < 1); their flat indices and centres.
        c0, c1, r0, r1 = self._window
        res, half, reach = self.resolution, 0.5 * field_of_view, CONE_REACH * r
        ox, oy = self._cell(x, c0), self._cell(y, r0)
        ax = self._cell(x + math.cos(heading - half) * reach, c0)
        ay = self._cell(y + math.sin(heading - half) * reach, r0)
        bx = self._cell(x + math.cos(heading + half) * reach, c0)
        by = self._cell(y + math.sin(heading + half) * reach, r0)
        cols = np.arange(max(c0, min(ox, ax, bx)), min(c1 - 1, max(ox, ax, bx)) + 1)
        rows = np.arange(max(r0, min(oy, ay, by)), min(r1 - 1, max(oy, ay, by)) + 1)
        col, row = (a.ravel() for a in np.meshgrid(cols, rows))
        if self.inflate_cone < 1.0:
            inside = _near_triangle(col, row, (ax, ay), (bx, by), (ox, oy), self.inflate_cone)
            col, row = col[inside], row[inside]
        cells = row * self.side + col
        return cells, (col + 0.5) * res, (row + 0.5) * res


def _near_triangle(x: np.ndarray, y: np.ndarray, a: tuple[int, int], b: tuple[int, int],
                   o: tuple[int, int], inflate: float) -> np.ndarray:
    """
    Bool per cell (x, y): within the source's barycentric threshold of triangle A, B, O.

    Integer cross products ``orient2d`` against ``-inflate * area`` (float32, as there).
    """
    def orient2d(p: tuple[int, int], q: tuple[int, int]) -> np.ndarray:
        return (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])

    area = np.float32(abs((a[0] * (b[1] - o[1]) + b[0] * (o[1] - a[1])
                           + o[0] * (a[1] - b[1])) / 2.0))
    threshold = -np.float32(inflate) * area
    return (orient2d(a, b) >= threshold) & (orient2d(b, o) >= threshold) & (
        orient2d(o, a) >= threshold)
