"""
nav2 RangeSensorLayer's update, ported: the rule of the ``nav2`` baseline, not one of the paper's.

Users come to this package from nav2's sonar layer, so its model runs here
like a rule (``rule:=nav2``, ``--rule nav2``, every ``dyngrid compare``), to
be measured beside the paper's six. It is nav2's sensor model
(``core/nav2_sonar.py``: which cells a reading touches, and nav2's sensor
value s for each) plus this rule, which keeps nav2's 8-bit cost per cell and
applies the sensor values to it (:attr:`Rule.sensor` is ``'nav2'``: the
mapper builds that model for it). Both are ported from the published source
(``nav2_costmap_2d/plugins/range_sensor_layer.cpp`` and its header, in
ros-navigation/navigation2), read, not copied.

Each cell's cost c (8 bits, 127 = to_cost(0.5) at first) takes a sensor value
s as to_cost(s p / (s p + (1 - s)(1 - p))) with p = to_prob(c) = c / 254 and
to_cost(p) = p * 254 truncated: Bayes with no clamp, into 8 bits. An
observation of :data:`~dyngrid_ros.core.nav2_sonar.TARGET` (an echo's
target cell, given first) sets the cost to 233 instead.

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
- No forgetting; ``~/clear`` and the grid's scrolling reset cells to 127.
"""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.core.nav2_sonar import TARGET
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import Rule
import numpy as np

__all__ = ['LETHAL_OBSTACLE', 'Nav2', 'Nav2Params', 'TARGET_COST', 'bayes_cost', 'to_cost',
           'to_prob']

#: nav2_costmap_2d::LETHAL_OBSTACLE, the cost of probability 1.
LETHAL_OBSTACLE = 254
#: The cost the target cell of an echo is set to before its update.
TARGET_COST = 233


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
    nav2 RangeSensorLayer's update, ported (a baseline): an 8-bit cost per cell.

    It takes the observations of nav2's sensor model (``sensor = 'nav2'``):
    sensor values in [0, 1], and first :data:`~dyngrid_ros.core.nav2_sonar.TARGET`
    for an echo's target cell, which may come again with a sensor value. Belief
    +1 for a lethal cell, -1 for a free one, 0 in between (see the module).
    """

    name = 'nav2'
    Params = Nav2Params
    sensor = 'nav2'

    def _allocate(self) -> None:
        self.cost = self._state('cost', (), np.uint8, to_cost(0.5))

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        cost = self.cost
        if obs.shape[0] == 1:
            obs = np.full(len(cells), obs[0])
        first = 0
        if obs[0] == TARGET:
            cost[cells[0]] = TARGET_COST            # first: the target's sensor value follows
            first = 1
        # Sensor 1/2 leaves any cost as it is (a test holds it).
        moved = np.flatnonzero(obs[first:] != 0.5)
        if moved.size:
            moved += first
            at = cells[moved]
            cost[at] = bayes_cost(cost[at], obs[moved])
        self.published[cells] = 50.0 * (_belief(cost[cells], self.params) + 1.0)  # 0, 50, 100

    def belief(self) -> np.ndarray:
        return _belief(self.cost, self.params)


def _belief(cost: np.ndarray, params: Nav2Params) -> np.ndarray:
    """Give what ``updateCosts`` would write: lethal +1, free -1, else (left as it was) 0."""
    lethal = np.greater(cost, to_cost(params.mark_threshold))
    free = np.less(cost, to_cost(params.clear_threshold))
    return lethal.astype(np.float64) - free
