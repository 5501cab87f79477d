"""
nav2 RangeSensorLayer's model, ported: a baseline, not one of the paper's rules.

Users come to this package from nav2's sonar layer, so its model runs here
like a rule (``rule:=nav2``, ``--rule nav2``, every ``dyngrid compare``), to
be measured beside the paper's six. It is ported from the published source
(``nav2_costmap_2d/plugins/range_sensor_layer.cpp`` and its header, in
ros-navigation/navigation2), read, not copied. It has its own sensor model,
so it takes each reading whole (:attr:`Rule.models_sensor`), not the cells
and observations of our cone: no ``sonar.*`` parameter applies to it except
``sonar.field_of_view``, which only says what the sensor's cone angle is.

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
- Each cell's cost c (8 bits, 127 = to_cost(0.5) at first) becomes
  to_cost(s p / (s p + (1 - s)(1 - p))) with p = to_prob(c) = c / 254 and
  to_cost(p) = p * 254 truncated: Bayes with no clamp, into 8 bits.

A cell is lethal (published 100) above to_cost(mark_threshold) = 203, free (0)
below to_cost(clear_threshold) = 50; nav2's ``updateCosts`` writes only those
two into the master costmap and leaves every other cell as it was. Cells a
reading touched whose cost is in between are published 50 here (touched,
neither marked nor cleared); cells no reading touched are unknown (-1). The
echo test counts 50 and -1 alike (neither supports nor contradicts an echo).

Properties of the source worth knowing, held by ``test/core/test_nav2.py``:

- With the default ``phi``, sensor_model < 1 (delta(phi) <= delta(0) = 0.992),
  so repeated echoes take a cost to 253 at most, never 254. Cost 0 is
  absorbing: p = 0 stays 0 under any echo, so a cell once cleared to 0 shows
  an obstacle again only as the target cell of an echo (set to 233). Cost 254
  would be absorbing too, under any sensor value in (0, 1); it is reached
  only where delta rounds to 1 (``phi`` about 8 m beyond the cell) on a cell
  centre exactly on the axis at the range.
- A sensor value of exactly 1/2 (a box cell outside the cone) leaves every
  cost as it is; any value below 1/2 takes it down by one at least (truncation).
- Surface and emptiness evidence fade with phi alike (delta(1) = 0.69,
  delta(2) = 0.04, delta(2.5) = 0.005): near the sensor a cell clears in two
  or three readings, but a lethal cell 2.5 m away needs about thirty readings
  that see through it, one cost step each, before it is no longer lethal.
- No echo: nav2 drops a range above max_range unless ``clear_on_max_reading``;
  with it, the reading is clamped to max_range and every cell of the box
  (outside the cone too, with the default ``inflate_cone`` 1) gets sensor 0,
  which sets it to cost 0. Here every no-echo reading (at or beyond max_range,
  as the mapper defines it) is dropped unless ``nav2.clear_on_max_reading``;
  nav2 itself would apply a range of exactly max_range, with clearing off, as
  an echo at max_range. A range of -inf (too close) is dropped, as nav2 drops
  a range below min_range.
- No forgetting; ``~/clear`` and the grid's scrolling reset cells to 127.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import Rule, SonarReading
import numpy as np

__all__ = ['CONE_REACH', 'LETHAL_OBSTACLE', 'Nav2', 'Nav2Params', 'TARGET_COST', 'bayes_cost',
           'delta', 'gamma', 'normalize_angle', 'sensor_model', 'to_cost', 'to_prob']

#: nav2_costmap_2d::LETHAL_OBSTACLE, the cost of probability 1.
LETHAL_OBSTACLE = 254
#: The cost the target cell of an echo is set to before its update.
TARGET_COST = 233
#: Cones are drawn to this many times the range.
CONE_REACH = 1.2


def to_cost(p: float | np.ndarray) -> int | np.ndarray:
    """
    Give the layer's 8-bit cost of probability ``p``: ``p * 254`` truncated.

    An int for a float, else uint8. A NaN (0 / 0: sensor 0 on a cost of 254,
    or sensor 1 on a cost of 0) gives 0, as the C++ cast does on x86 (it is
    undefined in C++).
    """
    if isinstance(p, float):
        return int(p * LETHAL_OBSTACLE) if p == p else 0
    # fmax(NaN, 0) is 0; the cast to uint8 truncates, as the C++ cast.
    return np.fmax(np.multiply(p, LETHAL_OBSTACLE), 0.0).astype(np.uint8)


def bayes_cost(cost: np.ndarray, sensor: float | np.ndarray) -> np.ndarray:
    """Update 8-bit costs with sensor values, as ``update_cell``: Bayes, no clamp."""
    prior = to_prob(cost)
    occ = sensor * prior
    not_occ = (1.0 - sensor) * (1.0 - prior)
    with np.errstate(invalid='ignore'):
        return to_cost(occ / (occ + not_occ))


def to_prob(cost: int | np.ndarray) -> float | np.ndarray:
    """Give the probability of an 8-bit cost: ``cost / 254``."""
    return np.divide(cost, LETHAL_OBSTACLE)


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


@dataclass(frozen=True)
class Nav2Params(ParamSet):
    """nav2 RangeSensorLayer's parameters that change its map, with nav2's defaults."""

    prefix = 'nav2'

    phi: float = param(1.2, 'phi_v (m) of the range weight delta(phi): evidence fades '
                       'beyond about phi_v + 1 m', low=0.0, high=100.0)
    inflate_cone: float = param(
        1.0, "how far outside the cone's triangle cells of its bounding box are updated "
        '(1 = the whole box, 0 = the triangle only)', low=0.0, high=1.0)
    mark_threshold: float = param(0.8, 'a cell is lethal (100) when its cost is above '
                                  'to_cost(mark_threshold)', low=0.0, high=1.0)
    clear_threshold: float = param(0.2, 'a cell is free (0) when its cost is below '
                                   'to_cost(clear_threshold)', low=0.0, high=1.0)
    clear_on_max_reading: bool = param(
        False, 'a no-echo reading clears the bounding box of its cone at max_range to cost 0; '
        'false drops it (sonar.clear_on_max_reading does not apply to nav2)')

    def _check_together(self) -> None:
        if not self.clear_threshold <= self.mark_threshold:
            self._refuse(f'nav2.clear_threshold={self.clear_threshold} and nav2.mark_threshold='
                         f'{self.mark_threshold} are not allowed: expected clear_threshold '
                         '<= mark_threshold')


class Nav2(Rule):
    """
    nav2 RangeSensorLayer's model, ported (a baseline): an 8-bit cost per cell.

    Belief +1 for a lethal cell, -1 for a free one, 0 in between (see the module).
    """

    name = 'nav2'
    Params = Nav2Params
    models_sensor = True

    def _allocate(self) -> None:
        self.cost = self._state('cost', (), np.uint8, to_cost(0.5))

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        raise TypeError('nav2 RangeSensorLayer has its own sensor model: it takes whole '
                        'readings (update_sonar), not cells and observations')

    def update_sonar(self, reading: SonarReading) -> tuple[np.ndarray, np.ndarray] | None:
        p = self.params
        if reading.kind == 'too_close':
            return None                          # nav2: range below min_range, dropped
        clear = reading.kind == 'no_echo'
        if clear and not p.clear_on_max_reading:
            return None
        r = reading.max_range if clear else reading.range_
        heading = math.atan2(math.sin(reading.yaw), math.cos(reading.yaw))
        target = self._set_target(reading, r, heading)
        cells, cx, cy = self._box(reading, r, heading)
        if clear:
            cost = bayes_cost(self.cost[cells], 0.0)
        else:
            cost = self.cost[cells]
            # Sensor 1/2 leaves any cost as it is (a test holds it): only the
            # cells of the cone short of r + band need the sensor model.
            dx, dy = cx - reading.x, cy - reading.y
            phi = np.sqrt(dx * dx + dy * dy)
            near = np.flatnonzero(phi < r + reading.resolution * r)
            theta = normalize_angle(np.arctan2(dy[near], dx[near]) - heading)
            half = 0.5 * reading.field_of_view
            cone = np.abs(theta) <= half
            near = near[cone]
            sensor = sensor_model(r, phi[near], theta[cone], resolution=reading.resolution,
                                  max_angle=half, phi_v=p.phi)
            cost[near] = bayes_cost(cost[near], sensor)
        self.cost[cells] = cost
        if target is not None and not np.any(cells == target):
            # A wide cone's box may leave out the target: it keeps its 233.
            cells = np.append(cells, target)
            cost = np.append(cost, self.cost[target])
        belief = _belief(cost, p)
        self.published[cells] = 50.0 * (belief + 1.0)      # SPEC §2: 0, 50 or 100
        return cells, belief

    def _cell(self, value: float, first: int, resolution: float) -> int:
        # worldToMapNoBounds: the cell of a coordinate, truncated toward 0 from
        # the window's corner (the costmap's origin), as the C++ cast does.
        return first + int((value - first * resolution) / resolution)

    def _set_target(self, reading: SonarReading, r: float, heading: float) -> int | None:
        # The cell of the reading's target point, if in the window, to 233;
        # its index, or None.
        c0, c1, r0, r1 = reading.window
        res = reading.resolution
        tx = reading.x + math.cos(heading) * r
        ty = reading.y + math.sin(heading) * r
        if tx < c0 * res or ty < r0 * res:
            return None
        col, row = self._cell(tx, c0, res), self._cell(ty, r0, res)
        if col >= c1 or row >= r1:
            return None
        target = row * reading.side + col
        self.cost[target] = TARGET_COST
        return target

    def _box(self, reading: SonarReading, r: float, heading: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # The cells updated: the bounding box of the origin and the cone's edges
        # at 1.2 r, limited to the window (and to near the triangle when
        # inflate_cone < 1); their flat indices and centres.
        c0, c1, r0, r1 = reading.window
        res, half, reach = reading.resolution, 0.5 * reading.field_of_view, CONE_REACH * r
        ox, oy = self._cell(reading.x, c0, res), self._cell(reading.y, r0, res)
        ax = self._cell(reading.x + math.cos(heading - half) * reach, c0, res)
        ay = self._cell(reading.y + math.sin(heading - half) * reach, r0, res)
        bx = self._cell(reading.x + math.cos(heading + half) * reach, c0, res)
        by = self._cell(reading.y + math.sin(heading + half) * reach, r0, res)
        cols = np.arange(max(c0, min(ox, ax, bx)), min(c1 - 1, max(ox, ax, bx)) + 1)
        rows = np.arange(max(r0, min(oy, ay, by)), min(r1 - 1, max(oy, ay, by)) + 1)
        col, row = (a.ravel() for a in np.meshgrid(cols, rows))
        if self.params.inflate_cone < 1.0:
            inside = _near_triangle(col, row, (ax, ay), (bx, by), (ox, oy),
                                    self.params.inflate_cone)
            col, row = col[inside], row[inside]
        cells = row * reading.side + col
        return cells, (col + 0.5) * res, (row + 0.5) * res

    def belief(self) -> np.ndarray:
        return _belief(self.cost, self.params)


def _belief(cost: np.ndarray, params: Nav2Params) -> np.ndarray:
    """Give what ``updateCosts`` would write: lethal +1, free -1, else (left as it was) 0."""
    lethal = np.greater(cost, to_cost(params.mark_threshold))
    free = np.less(cost, to_cost(params.clear_threshold))
    return lethal.astype(np.float64) - free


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
