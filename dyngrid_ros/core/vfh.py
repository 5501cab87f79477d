"""
VFH+ obstacle avoidance on an occupancy grid (Ulrich & Borenstein, ICRA 1998).

:class:`VFHPlanner` turns a grid shaped like ``nav_msgs/OccupancyGrid``, the
robot's pose and a goal into a velocity command, in the paper's four stages:

1. The primary polar histogram ``H^p``: every cell of the active window (a
   circle of ``window_radius`` around the robot) with certainty ``c`` at
   distance ``d`` adds ``m = c^2 (a - b d)`` to every sector its obstacle,
   enlarged by the robot's radius plus a safety distance, covers: the sectors
   within ``gamma = asin((r_r + d_s) / d)`` of its direction ``beta``.
2. The binary polar histogram ``H^b``: a sector is blocked above ``tau_high``,
   free below ``tau_low``, and keeps its last value in between (hysteresis).
3. The masked polar histogram ``H^m``: the sectors the robot cannot reach at
   its current speed (its turning circles, of radius ``v / max_turn_rate``,
   run into an obstacle first) are blocked too.
4. The direction: of the valleys (runs of free sectors), a wide one offers
   its two sides (``s_max / 2`` sectors in from each border) and the goal's
   direction if it lies between them, a narrow one its middle; the candidate
   of least cost ``mu1 |c - goal| + mu2 |c - heading| + mu3 |c - previous|``
   is taken.

The speed comes from the clearance ahead (the free distance in front of the
robot's body, along its heading): full speed at ``slowdown_distance``, zero at
``stop_distance``, scaled down while the heading is off the chosen direction
and near the goal. Below the stop distance the robot does not move forward,
but it may turn on the spot (the Pioneer 3-DX is round enough to) towards a
free direction: sectors whose free distance is below the stop distance are
never chosen, so a robot that stopped turns away rather than waiting forever.

Certainty of a cell: published values 0..100 are beliefs ``b = v / 50 - 1``
(SPEC §2); a cell's certainty is ``max(b, 0)``, so empty and undecided cells
weigh nothing, and unknown cells (-1) weigh ``unknown_certainty``. The weight
``a - b d`` is ``1 - d / window_radius`` (zero at the edge of the window), and
every cell's weight is multiplied by the cell side, so that the histogram is in
metres of certain obstacle and the thresholds do not depend on the resolution.

Four additions to the paper, all measured in closed loop (``dyngrid drive``):

- What moves looks farther. An obstacle cell that a grid of the last
  ``moving_memory`` seconds showed free (known, at most :data:`FREE_VALUE`)
  is something that came there; it counts up to ``moving_window`` (weight
  ``1 - d / moving_window``) instead of ``window_radius``. A person walking
  at the robot crosses a 1.5 m window in a second, too little to move over;
  a larger window for everything lets corridor walls close the oblique
  sectors. So does a rising cell: one of at least ``rise_value`` that a grid
  of the last ``rise_memory`` seconds showed at most ``rise_from`` (clearly
  empty), with a certainty of at least ``rise_certainty``. A sonar map shows a
  person walking at the robot as a few cells that rise from empty towards
  occupied and fall again as the person moves on, rarely as an obstacle; a
  rise seen once, then not again, goes within ``rise_memory``. It needs the
  grid's stamp.
- Obstacles held for the clearance. A cell that a grid of the last
  ``hold_time`` seconds showed as an obstacle, and none since as free, is
  still one for the clearance ahead (the speed, the stop) and the stop
  distance of each direction, not for the histogram: a sonar map loses a
  thin pillar as the robot comes near it (the cones that hold it hear the
  wall behind and clear it). It needs the stamp too.
- A stall. Forward commands that leave the odometry standing for
  ``stall_time`` mean something the map does not show is in front (a sonar
  does not hear what touches the ring): an arc just in front of the body is
  an obstacle for ``stall_memory`` seconds, in the grid's frame.
- Passing (off unless ``pass_band`` is above 0). What moves ahead within
  ``pass_band`` of the line to the goal and ``pass_window`` of the robot is
  passed on the side away from it (its side's directions blocked), as far
  from it as the valley allows; which side it is on is summed over the
  grids, fading with ``pass_memory``. It needs the stamp.

The planner imports no ROS; it is a pure function of its inputs and of its
state (the last binary histogram and direction, when each cell was last shown
free or clearly empty, the obstacles held, the stalls, what moved in the
way), which :meth:`VFHPlanner.reset` clears.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple

from dyngrid_ros.core.params import param, ParamSet
import numpy as np

__all__ = ['Command', 'FREE_VALUE', 'STALL_ARC', 'STALL_COMMAND', 'STALL_GAP', 'STALL_SPEED',
           'STATES', 'VFHParams', 'VFHPlanner']

#: The states a :class:`Command` reports.
STATES = ('driving', 'blocked', 'stopped', 'goal_reached')

_TWO_PI = 2.0 * math.pi
#: A published value at most this (and known) is a cell shown free (nav2's free_thresh, 0.35).
FREE_VALUE = 35
#: A stall: a commanded forward speed of at least this (m/s) ...
STALL_COMMAND = 0.05
#: ... while the odometry's is below this (m/s).
STALL_SPEED = 0.02
#: The unseen obstacle of a stall: an arc this far (rad) to either side of the heading ...
STALL_ARC = math.radians(30.0)
#: ... this far (m) in front of the body.
STALL_GAP = 0.02


@dataclass(frozen=True)
class VFHParams(ParamSet):
    """The avoider's parameters (node parameters ``vfh.<name>``)."""

    prefix = 'vfh'

    robot_radius: float = param(
        0.27, 'radius of the circle around the robot body (m; Pioneer 3-DX: its swing '
        'radius, 0.267)', low=0.0, high=5.0, low_open=True)
    safety_distance: float = param(
        0.10, 'extra distance kept from obstacles, added to the radius (m)', low=0.0, high=5.0)
    sector_width: float = param(
        5.0, 'angular width of a histogram sector (degrees; must divide 360)',
        low=0.5, high=45.0)
    window_radius: float = param(
        1.5, 'radius of the active window around the robot (m)', low=0.1, high=50.0)
    threshold_low: float = param(
        0.02, 'tau_low: a sector below it is free (m of certain obstacle)', low=0.0, high=100.0)
    threshold_high: float = param(
        0.04, 'tau_high: a sector above it is blocked (m of certain obstacle); between the '
        'two it keeps its last state', low=0.0, high=100.0, low_open=True)
    unknown_certainty: float = param(
        0.0, 'certainty given to unknown cells (0: unknown is free, 1: unknown is occupied)',
        low=0.0, high=1.0)
    obstacle_certainty: float = param(
        0.5, 'certainty from which a cell is an obstacle for the clearance and the turning '
        'mask', low=0.0, high=1.0, low_open=True)
    max_speed: float = param(
        0.4, 'highest forward speed commanded (m/s)', low=0.0, high=5.0, low_open=True)
    max_turn_rate: float = param(
        1.0, 'highest turn rate commanded (rad/s); the turning radius at speed v is '
        'v / max_turn_rate', low=0.0, high=10.0, low_open=True)
    turn_gain: float = param(
        1.5, 'turn rate per radian of heading error (1/s)', low=0.0, high=100.0, low_open=True)
    stop_distance: float = param(
        0.15, 'clearance ahead below which the robot does not move forward (m)',
        low=0.0, high=5.0)
    slowdown_distance: float = param(
        1.0, 'clearance ahead from which the robot drives at full speed (m)',
        low=0.0, high=50.0, low_open=True)
    goal_tolerance: float = param(
        0.2, 'distance to the goal at which it is reached (m)', low=0.0, high=10.0,
        low_open=True)
    wide_valley: float = param(
        80.0, 's_max: a valley wider than this is wide (degrees)', low=1.0, high=360.0)
    goal_weight: float = param(
        5.0, 'mu1: cost of a candidate per radian away from the goal', low=0.0, high=100.0)
    heading_weight: float = param(
        2.0, 'mu2: cost of a candidate per radian away from the heading', low=0.0, high=100.0)
    previous_weight: float = param(
        2.0, 'mu3: cost of a candidate per radian away from the last direction',
        low=0.0, high=100.0)
    moving_window: float = param(
        4.0, 'cells that became obstacles within vfh.moving_memory of being seen free '
        '(something moving) count up to this distance (m); at or below vfh.window_radius: '
        'no farther than the others', low=0.0, high=50.0)
    moving_memory: float = param(
        1.0, 'how recently a cell must have been seen free to count as moving (s); 0: none',
        low=0.0, high=10.0)
    rise_value: float = param(
        10.0, 'a cell of at least this value (0..100) that a grid of the last '
        'vfh.rise_memory s showed at most vfh.rise_from is rising, something coming that the '
        'map has not made certain yet: it counts as moving, with a certainty of at least '
        'vfh.rise_certainty; above 100: nothing rises', low=0.0, high=101.0, low_open=True)
    rise_from: float = param(
        5.0, 'the value (0..100) a cell must have been at most to be rising (clearly empty)',
        low=0.0, high=100.0)
    rise_memory: float = param(
        0.3, 'how recently a cell must have been at most vfh.rise_from to be rising (s)',
        low=0.0, high=10.0)
    rise_certainty: float = param(
        0.8, 'the least certainty of a rising cell', low=0.0, high=1.0)
    hold_time: float = param(
        3.0, 'an obstacle cell (certainty at least vfh.obstacle_certainty) stays one for the '
        'clearance ahead and the stop distance this long (s) after a grid last showed it so, '
        'unless a grid since showed it free (at most 35); 0: off', low=0.0, high=60.0)
    pass_band: float = param(
        0.0, 'something moving (moving or rising cells) ahead within this distance (m) of the '
        'line from the robot towards the goal is passed on one side, the side away from it: '
        'the directions on its side are not taken, and the way past it is as far from it as '
        'the valley allows (at most vfh.wide_valley / 2 from its border); 0: off',
        low=0.0, high=5.0)
    pass_window: float = param(
        2.0, 'only the moving cells this near (m) say which side to pass on (farther, a sonar '
        'map shows a person walking at the robot no better than its phantoms)', low=0.0,
        high=50.0, low_open=True)
    pass_memory: float = param(
        0.5, 'the evidence of which side something moving is on fades with this time '
        'constant (s): the passing side is kept that long after it was last seen', low=0.0,
        high=10.0, low_open=True)
    stall_time: float = param(
        1.0, 'driving forward on command while the odometry stands still this long (s) '
        'means something the map does not show is in front: it is remembered there as an '
        'obstacle; 0: never', low=0.0, high=60.0)
    stall_memory: float = param(
        10.0, 'how long such an unseen obstacle is remembered (s)', low=0.0, high=600.0)

    def _check_together(self) -> None:
        n = round(360.0 / self.sector_width)
        if abs(n * self.sector_width - 360.0) > 1e-6:
            self._refuse(f'vfh.sector_width={self.sector_width} is not allowed: expected a '
                         'width that divides 360 degrees (e.g. 5.0)')
        if self.threshold_low > self.threshold_high:
            self._refuse(f'vfh.threshold_low={self.threshold_low} is not allowed: expected at '
                         f'most vfh.threshold_high={self.threshold_high}')
        if self.slowdown_distance <= self.stop_distance:
            self._refuse(f'vfh.slowdown_distance={self.slowdown_distance} is not allowed: '
                         f'expected more than vfh.stop_distance={self.stop_distance}')
        if self.rise_value <= self.rise_from:
            self._refuse(f'vfh.rise_value={self.rise_value:g} is not allowed: expected more '
                         f'than vfh.rise_from={self.rise_from:g}')
        if self.window_radius <= self.robot_radius + self.safety_distance:
            self._refuse(f'vfh.window_radius={self.window_radius} is not allowed: expected '
                         'more than vfh.robot_radius + vfh.safety_distance = '
                         f'{self.robot_radius + self.safety_distance:g}')

    @property
    def sectors(self) -> int:
        """Give the number of histogram sectors."""
        return round(360.0 / self.sector_width)

    @property
    def moving_radius(self) -> float:
        """Give how far what moves counts: ``moving_window``, at least the window radius."""
        return max(self.moving_window, self.window_radius)


class Command(NamedTuple):
    """
    A velocity command and why it was given.

    :ivar v: Forward speed (m/s), never negative.
    :ivar w: Turn rate (rad/s), counter-clockwise positive.
    :ivar state: One of :data:`STATES`: ``driving``; ``blocked`` (no valley:
        every direction is blocked); ``stopped`` (the clearance ahead is below
        the stop distance: no forward motion, turning on the spot towards a
        free direction if there is one); ``goal_reached``.
    :ivar direction: The chosen direction (rad, map frame), or None.
    :ivar clearance: Free distance ahead of the robot's body (m), at most the
        window radius minus the robot radius.

    """

    v: float
    w: float
    state: str
    direction: float | None
    clearance: float


class _Window(NamedTuple):
    """The cells of the active window: certainty, distance and direction from the robot."""

    c: np.ndarray           # certainty in [0, 1]
    d: np.ndarray           # distance from the robot's centre (m)
    beta: np.ndarray        # direction from the robot (rad, map frame)
    resolution: float
    col: np.ndarray | None = None   # the cells' world column and row (whole cells)
    row: np.ndarray | None = None

    def subset(self, keep: np.ndarray) -> '_Window':
        return _Window(self.c[keep], self.d[keep], self.beta[keep], self.resolution,
                       None if self.col is None else self.col[keep],
                       None if self.row is None else self.row[keep])


class _Seen(NamedTuple):
    """One grid as the memory reads it: values (2-D), obstacles, free cells, cell (0, 0)."""

    data: np.ndarray        # int8, (height, width)
    obstacle: np.ndarray    # certainty at least obstacle_certainty
    free: np.ndarray        # known and at most FREE_VALUE
    col0: int               # world column and row of the cell (0, 0)
    row0: int
    resolution: float


def _corner(grid: Any) -> tuple[int, int]:
    """Give the world column and row (whole cells) of ``grid``'s cell (0, 0)."""
    res = float(grid.resolution)
    return round(float(grid.origin_x) / res), round(float(grid.origin_y) / res)


def _magnitude(c: np.ndarray, d: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Give the cells' weights in the histogram, m = c^2 (a - b d) (eq. 2), zero at ``radius``."""
    return c * c * (1.0 - d / radius) * resolution


def _polar(seen: _Seen, rows: np.ndarray, cols: np.ndarray, x: float, y: float,
           radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Give which cells (``rows``, ``cols``) of ``seen`` lie within ``radius`` of (x, y).

    :returns: (keep, d, beta): the mask, and the kept cells' distance and
        direction from (x, y).
    """
    cx = (seen.col0 + cols + 0.5) * seen.resolution - x
    cy = (seen.row0 + rows + 0.5) * seen.resolution - y
    d = np.hypot(cx, cy)
    keep = d <= radius
    return keep, d[keep], np.arctan2(cy[keep], cx[keep])


def _wrap(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


class VFHPlanner:
    """
    VFH+ on an occupancy grid: grid, pose and goal in, :class:`Command` out.

    :param params: The :class:`VFHParams`; the defaults if None.

    """

    def __init__(self, params: VFHParams | None = None) -> None:
        self.params = params if params is not None else VFHParams()
        n = self.params.sectors
        self._alpha = _TWO_PI / n
        self._centres = np.arange(n) * self._alpha
        self._offsets: dict[tuple[float, int], tuple[np.ndarray, np.ndarray, np.ndarray,
                                                     int]] = {}
        # Certainty of a published value, indexed by its byte (-1 is 255: unknown).
        value = np.arange(256).astype(np.uint8).view(np.int8).astype(float)
        self._certainty = np.where(value < 0, self.params.unknown_certainty,
                                   np.clip(value / 50.0 - 1.0, 0.0, 1.0))
        self._obstacle = self._certainty >= self.params.obstacle_certainty
        # The least value of an obstacle (its certainties rise with the value).
        values = np.flatnonzero(self._obstacle[:101])
        self._obstacle_value = int(values[0]) if values.size else 127
        self.reset()

    def reset(self) -> None:
        """Forget the past: the last histogram and direction, the grids seen, what moved."""
        self._binary = np.zeros(self.params.sectors, dtype=bool)
        self._previous: float | None = None
        # What is remembered of each cell of the last grid (see _memory), and the
        # world column and row of that grid's cell (0, 0).
        self._layers = np.zeros((4, 0, 0))
        self._layers_origin = (0, 0)
        self._commanded = 0.0                   # the forward speed last commanded
        # What moves in the way (see _passing): the faded sums of its cells' weight, of
        # weight times lateral offset and of weight times x and y, when they were last
        # updated and when something was last seen in the way.
        self._pass_sums = np.zeros(4)
        self._pass_at: float | None = None
        self._pass_seen = -math.inf
        self._stall_since: float | None = None
        self._bumps: list[tuple[float, np.ndarray]] = []     # (stamp, points (k, 2))

    # -- the command --------------------------------------------------------

    def command(self, grid: Any, pose: tuple[float, float, float], goal: tuple[float, float],
                velocity: tuple[float, float] = (0.0, 0.0), stamp: float | None = None
                ) -> Command:
        """
        Give the command for one control step.

        :param grid: Anything with ``origin_x, origin_y, resolution, width,
            height, data`` (int8 row-major, row 0 at the lowest y, -1 unknown,
            else 0..100), in the frame of ``pose`` and ``goal``.
        :param pose: The robot's ``(x, y, yaw)`` in the grid's frame.
        :param goal: The goal's ``(x, y)`` in the grid's frame.
        :param velocity: The robot's current ``(v, w)``; ``v`` sets the
            turning radius of the masked histogram.
        :param stamp: The time the grid is for (s); the grid's own ``stamp``
            if None. Without one, nothing counts as moving.

        """
        if stamp is None:
            stamp = getattr(grid, 'stamp', None)
        command = self._command(grid, pose, goal, velocity, stamp)
        self._commanded = command.v
        return command

    def _command(self, grid: Any, pose: tuple[float, float, float], goal: tuple[float, float],
                 velocity: tuple[float, float], stamp: float | None) -> Command:
        p = self.params
        x, y, yaw = (float(a) for a in pose)
        self._watch_stall(stamp, x, y, yaw, float(velocity[0]))
        memory = self._memory(grid, stamp)
        seen = None if memory is None else self._seen(grid)
        window = self._window(grid, x, y)
        cells, moving = self._moving(window, seen, memory, x, y, stamp)
        if self._bumps:
            window, moving = self._with_bumps(window, moving, x, y)
        solid = self._held(window, seen, memory, x, y, stamp)
        clearance = float(self._free_distance(solid, np.array([yaw]))[0])
        gx, gy = float(goal[0]) - x, float(goal[1]) - y
        distance = math.hypot(gx, gy)
        if distance <= p.goal_tolerance:
            self._previous = None
            return Command(0.0, 0.0, 'goal_reached', None, clearance)
        target = math.atan2(gy, gx)

        # What moves weighs as far as the moving window, once.
        primary = self._primary(window if moving is None else window.subset(~moving), distance)
        if cells is not None:
            primary = primary + self._primary(cells, distance, p.moving_radius)
        binary = self._hysteresis(primary)
        hard = self._turning_mask(window, yaw, abs(float(velocity[0])))
        hard |= self._free_distance(solid, self._centres, p.stop_distance) < p.stop_distance
        direction = self._select(binary | hard, target, yaw,
                                 self._passing(cells, x, y, target, stamp), primary, hard)
        if direction is None:
            self._previous = None
            return Command(0.0, 0.0, 'blocked', None, clearance)
        self._previous = direction

        error = _wrap(direction - yaw)
        w = float(max(-p.max_turn_rate, min(p.max_turn_rate, p.turn_gain * error)))
        if clearance < p.stop_distance:
            return Command(0.0, w, 'stopped', direction, clearance)
        room = (clearance - p.stop_distance) / (p.slowdown_distance - p.stop_distance)
        v = p.max_speed * min(1.0, room) * max(0.0, math.cos(error))
        v = float(min(v, distance))             # arrive at no more than 1 m/s per m left
        return Command(v, w, 'driving', direction, clearance)

    # -- the stages ---------------------------------------------------------

    def _window(self, grid: Any, x: float, y: float) -> _Window:
        """Gather the cells within the window radius that have a certainty above zero."""
        p = self.params
        res = float(grid.resolution)
        width, height = int(grid.width), int(grid.height)
        di, dj, flat, k = self._cell_offsets(res, width)
        col0 = math.floor((x - float(grid.origin_x)) / res)
        row0 = math.floor((y - float(grid.origin_y)) / res)
        data = np.asarray(grid.data).view(np.uint8).reshape(-1)
        if k <= col0 < width - k and k <= row0 < height - k:
            c = self._certainty[data[row0 * width + col0 + flat]]
        else:                                   # the window leaves the grid: unknown there
            cols, rows = col0 + dj, row0 + di
            inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
            c = np.full(di.shape, p.unknown_certainty)
            c[inside] = self._certainty[data[rows[inside] * width + cols[inside]]]
        some = np.flatnonzero(c > 0.0)
        cx = float(grid.origin_x) + (col0 + dj[some] + 0.5) * res - x
        cy = float(grid.origin_y) + (row0 + di[some] + 0.5) * res - y
        d = np.hypot(cx, cy)
        keep = d <= p.window_radius
        gc0, gr0 = _corner(grid)
        return _Window(c[some][keep], d[keep], np.arctan2(cy[keep], cx[keep]), res,
                       gc0 + col0 + dj[some][keep], gr0 + row0 + di[some][keep])

    def _cell_offsets(self, res: float, width: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Row and column offsets of the cells that may lie within the window (cached)."""
        key = (res, width)
        offsets = self._offsets.get(key)
        if offsets is None:
            k = math.ceil(self.params.window_radius / res) + 1
            di, dj = np.mgrid[-k:k + 1, -k:k + 1]
            near = (np.maximum(np.abs(di) - 1, 0) ** 2
                    + np.maximum(np.abs(dj) - 1, 0) ** 2) * res * res <= (
                self.params.window_radius ** 2)
            di, dj = di[near], dj[near]
            offsets = self._offsets[key] = (di, dj, di * width + dj, k)
        return offsets

    def _watch_stall(self, stamp: float | None, x: float, y: float, yaw: float,
                     speed: float) -> None:
        """
        Remember an unseen obstacle in front when forward commands do not move the robot.

        After ``stall_time`` of commanded forward speed (at least
        :data:`STALL_COMMAND`) with the odometry's below :data:`STALL_SPEED`,
        points on an arc just in front of the body (the robot's heading
        +-:data:`STALL_ARC`) are obstacles for ``stall_memory`` seconds, where
        they are in the map's frame: the robot turns away and keeps off them.
        """
        p = self.params
        if stamp is None or p.stall_time <= 0.0:
            return
        stamp = float(stamp)
        self._bumps = [b for b in self._bumps if stamp - p.stall_memory <= b[0] <= stamp]
        if self._commanded < STALL_COMMAND or abs(speed) >= STALL_SPEED:
            self._stall_since = None
            return
        if self._stall_since is None or self._stall_since > stamp:
            self._stall_since = stamp
        if stamp - self._stall_since >= p.stall_time:
            a = yaw + np.linspace(-STALL_ARC, STALL_ARC, 7)
            r = p.robot_radius + STALL_GAP
            self._bumps.append((stamp, np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])))
            self._stall_since = None

    def _with_bumps(self, window: _Window, moving: np.ndarray | None, x: float, y: float
                    ) -> tuple[_Window, np.ndarray | None]:
        """Add the remembered unseen obstacles to the window as certain cells."""
        points = np.concatenate([b[1] for b in self._bumps])
        dx, dy = points[:, 0] - x, points[:, 1] - y
        d = np.hypot(dx, dy)
        keep = d <= self.params.window_radius
        k = int(keep.sum())
        res = window.resolution
        col = np.floor(points[keep, 0] / res).astype(np.int64)
        row = np.floor(points[keep, 1] / res).astype(np.int64)
        merged = _Window(np.concatenate([window.c, np.ones(k)]),
                         np.concatenate([window.d, d[keep]]),
                         np.concatenate([window.beta, np.arctan2(dy[keep], dx[keep])]), res,
                         np.concatenate([window.col, col]), np.concatenate([window.row, row]))
        if moving is not None:
            moving = np.concatenate([moving, np.zeros(k, dtype=bool)])
        return merged, moving

    def _memory(self, grid: Any, stamp: float | None) -> np.ndarray | None:
        """
        Give what the planner remembers of each cell of ``grid``, aligned to it.

        Four layers: when each cell was last shown free (at most
        :data:`FREE_VALUE`), when it was last at most ``rise_from`` (s; -inf:
        never), and the certainty of an obstacle held (see :meth:`_held`) and
        when it was last seen. None without a stamp, or with nothing to
        remember (``moving_memory`` and ``hold_time`` 0).
        """
        p = self.params
        if stamp is None or (p.moving_memory <= 0.0 and p.hold_time <= 0.0):
            return None
        height, width = int(grid.height), int(grid.width)
        col0, row0 = _corner(grid)
        old, (oc, orow) = self._layers, self._layers_origin
        if old.shape[1:] == (height, width) and (oc, orow) == (col0, row0):
            return old
        dc, dr = col0 - oc, row0 - orow          # where the new cell (0, 0) is in the old grid
        cs, ce = max(0, dc), min(width, width + dc)
        rs, re_ = max(0, dr), min(height, height + dr)
        if old.shape[1:] != (height, width) or cs >= ce or rs >= re_:
            new = np.full((4, height, width), -np.inf)
            new[2] = 0.0
        else:                                    # the overlap, and nothing known around it
            new = np.empty((4, height, width))
            new[:, rs - dr:re_ - dr, cs - dc:ce - dc] = old[:, rs:re_, cs:ce]
            for strip in (np.s_[:, :rs - dr, :], np.s_[:, re_ - dr:, :],
                          np.s_[:, :, :cs - dc], np.s_[:, :, ce - dc:]):
                new[strip] = -np.inf
                new[(2, *strip[1:])] = 0.0
        self._layers, self._layers_origin = new, (col0, row0)
        return new

    def _seen(self, grid: Any) -> _Seen:
        """Read ``grid`` once for the memory: its obstacle and free cells."""
        data = np.asarray(grid.data).view(np.int8).reshape(int(grid.height), int(grid.width))
        obstacle = data >= self._obstacle_value
        if self._obstacle[255]:                 # unknown cells count as obstacles
            obstacle |= data < 0
        return _Seen(data, obstacle, (data >= 0) & (data <= FREE_VALUE), *_corner(grid),
                     float(grid.resolution))

    def _held(self, window: _Window, seen: _Seen | None, memory: np.ndarray | None, x: float,
              y: float, stamp: float | None) -> _Window:
        """
        Give ``window`` with the obstacles held: what the clearance and the stop distance see.

        A cell that a grid of the last ``hold_time`` seconds showed as an
        obstacle (certainty at least ``obstacle_certainty``), and none since
        as free (at most :data:`FREE_VALUE`), is an obstacle of that certainty
        here. A sonar map loses a thin pillar or a slanted face as the robot
        comes near (the cones that hold it hear the wall behind and clear it),
        most often just before the robot would turn away from it; the
        histogram, and so the direction, are left to the grid as it is.
        """
        p = self.params
        if memory is None or p.hold_time <= 0.0:
            return window
        stamp = float(stamp)
        held_c, held_at = memory[2], memory[3]
        obstacle = seen.obstacle
        held_c[obstacle] = self._certainty[seen.data[obstacle].view(np.uint8)]
        held_at[obstacle] = stamp
        held_at[seen.free] = -np.inf
        # Only the cells of the window's square can be within the window.
        res = seen.resolution
        k = math.ceil(p.window_radius / res) + 1
        rc = math.floor(x / res) - seen.col0
        rr = math.floor(y / res) - seen.row0
        height, width = held_at.shape
        c0, c1 = max(0, rc - k), min(width, rc + k + 1)
        r0, r1 = max(0, rr - k), min(height, rr + k + 1)
        if c0 >= c1 or r0 >= r1:
            return window
        rows, cols = np.nonzero((held_at[r0:r1, c0:c1] >= stamp - p.hold_time)
                                & ~obstacle[r0:r1, c0:c1])
        if rows.size == 0:
            return window
        rows, cols = rows + r0, cols + c0
        keep, d, beta = _polar(seen, rows, cols, x, y, p.window_radius)
        if not keep.any():
            return window
        return _Window(np.concatenate([window.c, held_c[rows[keep], cols[keep]]]),
                       np.concatenate([window.d, d]), np.concatenate([window.beta, beta]), res)

    def _moving(self, window: _Window, seen: _Seen | None, memory: np.ndarray | None, x: float,
                y: float, stamp: float | None) -> tuple[_Window | None, np.ndarray | None]:
        """
        Find what moves: cells that the grids of the last ``moving_memory`` s showed free.

        A moving cell is an obstacle cell (certainty at least
        ``obstacle_certainty``) that a recent grid showed free (known, at most
        :data:`FREE_VALUE`), or a rising one: at least ``rise_value`` now and
        at most ``rise_from`` in a recent grid; a rising cell's certainty is
        at least ``rise_certainty``.

        :returns: The moving cells up to ``moving_window`` (or the window
            radius if that is larger), or None, and which cells of ``window``
            move (or None). Remembers when each cell of ``grid`` was last shown
            free for the calls to come; without a stamp, nothing moves.
        """
        p = self.params
        if memory is None or p.moving_memory <= 0.0:
            return None, None
        stamp = float(stamp)
        data, res, col0, row0 = seen.data, seen.resolution, seen.col0, seen.row0
        height, width = data.shape
        free_at, low_at = memory[0], memory[1]
        moving = seen.obstacle & (free_at >= stamp - p.moving_memory)
        rises = p.rise_value <= 100
        if rises:
            rising = (data >= p.rise_value) & (low_at >= stamp - p.rise_memory) & ~moving
            moving |= rising
        cells = near = None
        rows, cols = np.nonzero(moving)
        if rows.size:
            keep, d, beta = _polar(seen, rows, cols, x, y, p.moving_radius)
            if keep.any():
                rows, cols = rows[keep], cols[keep]
                c = self._certainty[data[rows, cols].view(np.uint8)]
                if rises:
                    c = np.where(rising[rows, cols], np.maximum(c, p.rise_certainty), c)
                cells = _Window(c, d, beta, res, col0 + cols, row0 + rows)
                wc, wr = window.col - col0, window.row - row0
                inside = (wc >= 0) & (wc < width) & (wr >= 0) & (wr < height)
                near = np.zeros(window.d.shape, dtype=bool)
                near[inside] = moving[wr[inside], wc[inside]]
        free_at[seen.free] = stamp
        if rises:
            low_at[(data >= 0) & (data <= p.rise_from)] = stamp
        return cells, near

    def _primary(self, window: _Window, goal_distance: float,
                 radius: float | None = None) -> np.ndarray:
        """
        Build the primary polar histogram H^p (the paper's eq. 1-5).

        Cells farther than the goal plus the enlarged radius cannot stand in
        the way to it and are left out. A cell's weight falls to zero at
        ``radius`` (the window radius by default).
        """
        p = self.params
        n = p.sectors
        radius = p.window_radius if radius is None else radius
        enlarged = p.robot_radius + p.safety_distance        # r_r+s
        near = window.d <= goal_distance + enlarged
        c, d, beta = window.c[near], window.d[near], window.beta[near]
        m = _magnitude(c, d, radius, window.resolution)
        gamma = np.arcsin(np.minimum(1.0, enlarged / np.maximum(d, 1e-9)))  # eq. 4
        lo = np.floor((beta - gamma) / self._alpha + 0.5).astype(np.int64)
        hi = np.floor((beta + gamma) / self._alpha + 0.5).astype(np.int64)
        span = np.minimum(hi - lo + 1, n)
        start = lo % n
        ends = np.bincount(start + span, weights=m, minlength=2 * n + 1)
        starts = np.bincount(start, weights=m, minlength=2 * n + 1)
        unrolled = np.cumsum(starts - ends)[:2 * n]
        return unrolled[:n] + unrolled[n:]

    def _hysteresis(self, primary: np.ndarray) -> np.ndarray:
        """Threshold H^p into the binary histogram H^b with two thresholds (eq. 6)."""
        p = self.params
        binary = np.where(primary > p.threshold_high, True,
                          np.where(primary < p.threshold_low, False, self._binary))
        self._binary = binary
        return binary

    def _turning_mask(self, window: _Window, yaw: float, speed: float) -> np.ndarray:
        """
        Block the sectors behind obstacles on the robot's turning circles (eq. 7-10).

        The circles have the radius ``v / max_turn_rate`` on either side; an
        obstacle cell within ``r + r_r+s`` of a circle's centre blocks every
        direction beyond it on that side, up to straight back.
        """
        p = self.params
        n = p.sectors
        radius = speed / p.max_turn_rate
        mask = np.zeros(n, dtype=bool)
        obstacle = window.c >= p.obstacle_certainty
        if radius <= 0.0 or not obstacle.any():
            return mask
        d, beta = window.d[obstacle], window.beta[obstacle]
        dx, dy = d * np.cos(beta), d * np.sin(beta)
        relative = (beta - yaw + math.pi) % _TWO_PI - math.pi      # left positive
        reach = (radius + p.robot_radius + p.safety_distance) ** 2
        limits = {}
        for side in (1.0, -1.0):                                   # left, right
            cx, cy = -side * radius * math.sin(yaw), side * radius * math.cos(yaw)
            blocks = ((dx - cx) ** 2 + (dy - cy) ** 2 < reach) & (side * relative > 0.0)
            # phi_l / phi_r: the blocked side starts at the nearest such obstacle direction.
            limits[side] = np.min(side * relative[blocks]) if blocks.any() else math.pi
        offsets = (self._centres - yaw + math.pi) % _TWO_PI - math.pi
        mask |= offsets > limits[1.0]
        mask |= offsets < -limits[-1.0]
        return mask

    def _free_distance(self, window: _Window, directions: np.ndarray,
                       within: float | None = None) -> np.ndarray:
        """
        Give the free distance ahead of the body along each direction (m).

        The distance the robot, a disc of ``robot_radius``, can move straight
        in that direction before its front reaches an obstacle cell's near
        side; the window radius minus the robot radius if nothing is in the
        way. With ``within``, only obstacles that leave less than that much
        are looked at (the others read as nothing in the way).
        """
        p = self.params
        free = np.full(directions.shape, p.window_radius - p.robot_radius)
        half = window.resolution / 2.0
        obstacle = window.c >= p.obstacle_certainty
        if within is not None:
            # A cell ahead by less than `within` is nearer than this.
            reach = within + p.robot_radius + half
            obstacle &= window.d < math.hypot(reach, p.robot_radius + half)
        if not obstacle.any():
            return free
        d, beta = window.d[obstacle], window.beta[obstacle]
        offset = beta[None, :] - directions[:, None]
        ahead = d * np.cos(offset)
        side = np.abs(d * np.sin(offset))
        in_path = (side < p.robot_radius + half) & (ahead > 0.0)
        gap = np.where(in_path, ahead - half - p.robot_radius, np.inf).min(axis=1)
        return np.maximum(0.0, np.minimum(free, gap))

    def _valleys(self, masked: np.ndarray) -> list[tuple[int, int]]:
        """
        Give the valleys (runs of free sectors) of ``masked``, some sector blocked.

        Each as its right and left border ``(k_r, k_l)``, counter-clockwise
        from the first blocked sector, so that ``k_r <= k_l`` and either may
        be ``n`` or more (a valley across sector 0).
        """
        n = self.params.sectors
        first = int(np.argmax(masked))                             # a blocked sector
        order = (np.arange(n) + first) % n                         # start just after it
        runs = np.flatnonzero(np.diff(np.concatenate(([0], (~masked[order]).astype(np.int8),
                                                      [0]))))
        return [(first + b, first + e - 1) for b, e in zip(runs[::2], runs[1::2])]

    def _passing(self, cells: _Window | None, x: float, y: float, way: float,
                 stamp: float | None) -> tuple[float, float] | None:
        """
        Say on which side to pass what moves in the way, if anything does.

        The moving cells ahead of the robot within ``pass_band`` of the line
        from it in the direction ``way`` (the goal's; not the heading, which
        turns as the robot moves over and would make what it turns away from
        seem to be on the other side) and within ``pass_window`` of it weigh
        as in the histogram (``c^2 (1 - d / radius)`` times the cell side);
        their weights, lateral offsets (left positive) and places are summed,
        and older sums fade with the time constant ``pass_memory``. A sonar
        map shows a person walking at the robot as a few cells that rise and
        fall along the echoes' arcs, on both sides of the person; one grid
        says little of which side the person is on, a few of them say more
        (from about 2 m, not farther).

        :returns: None when nothing moving was in the way within the last
            ``pass_memory`` seconds, when it weighs less than ``tau_high`` (as
            a sector would not be blocked) or its faded mean offset is less
            than a cell; else (side, bearing): +1 to pass it on the left, -1 on the
            right, and the direction (rad, map frame) from the robot to where
            it was seen.
        """
        p = self.params
        if p.pass_band <= 0.0 or stamp is None:
            return None
        stamp = float(stamp)
        sums = self._pass_sums
        if self._pass_at is None or stamp < self._pass_at:
            sums[:] = 0.0
            self._pass_seen = -math.inf
        else:
            sums *= math.exp(-(stamp - self._pass_at) / p.pass_memory)
        self._pass_at = stamp
        if cells is not None:
            offset = cells.beta - way
            ahead, lateral = cells.d * np.cos(offset), cells.d * np.sin(offset)
            near = (ahead > 0.0) & (np.abs(lateral) < p.pass_band) & (cells.d <= p.pass_window)
            if near.any():
                d, beta = cells.d[near], cells.beta[near]
                w = _magnitude(cells.c[near], d, p.moving_radius, cells.resolution)
                sums += (w.sum(), (w * lateral[near]).sum(), (w * (x + d * np.cos(beta))).sum(),
                         (w * (y + d * np.sin(beta))).sum())
                if w.sum() > 0.0:
                    self._pass_seen = stamp
        weight = sums[0]
        if stamp - self._pass_seen > p.pass_memory or weight < p.threshold_high:
            return None
        side = sums[1] / weight
        resolution = cells.resolution if cells is not None else 0.0
        if abs(side) < resolution:
            return None
        return -math.copysign(1.0, side), math.atan2(sums[3] / weight - y, sums[2] / weight - x)

    def _select(self, masked: np.ndarray, target: float, yaw: float,
                passing: tuple[float, float] | None = None, primary: np.ndarray | None = None,
                hard: np.ndarray | None = None) -> float | None:
        """
        Choose the candidate direction of least cost among the valleys (eq. 11-13).

        With ``passing`` (side, bearing) from :meth:`_passing`, the directions
        within 90 degrees of the bearing on the side of what moves are
        blocked too (if that leaves none free, the least blocked direction of
        ``primary`` on the other side that ``hard``, the turning limits and
        the stop distance, leave; if none, passing is given up), and each
        valley offers one candidate, as far from that side as it allows up
        to ``s_max / 2`` sectors in from its border on that side: an oncoming
        person is passed with room to spare, not at the valley's middle or
        along the goal direction that just misses the cells the map shows of
        it.
        """
        p = self.params
        n = p.sectors
        alpha = self._alpha
        if passing is not None:
            side, bearing = passing
            beside = -side * ((self._centres - bearing + math.pi) % _TWO_PI - math.pi)
            wrong = (beside >= 0.0) & (beside < math.pi / 2.0)
            avoided = masked | wrong
            if avoided.all() and primary is not None and not (hard | wrong).all():
                # The passing side is blocked: its least blocked direction.
                open_ = ~(hard | wrong)
                best = np.flatnonzero(open_)[np.argmin(primary[open_])]
                avoided = np.ones_like(masked)
                avoided[best] = False
            if avoided.all():
                passing = None
            else:
                masked = avoided
        free = ~masked
        if not free.any():
            return None
        s_max = p.wide_valley / p.sector_width                    # in sectors
        candidates: list[float] = []
        if free.all():
            candidates.append(target)
        elif passing is not None:
            for k_r, k_l in self._valleys(masked):
                if passing[0] < 0.0:                               # what moves is on the left
                    candidates.append(max(k_r, k_l - s_max / 2.0) * alpha)
                else:
                    candidates.append(min(k_l, k_r + s_max / 2.0) * alpha)
        else:
            for k_r, k_l in self._valleys(masked):
                width = k_l - k_r + 1
                if width > s_max:
                    c_r, c_l = k_r + s_max / 2.0, k_l - s_max / 2.0
                    candidates += [c_r * alpha, c_l * alpha]
                    k_t = k_r + ((target / alpha - k_r) % n)       # target, unwrapped after k_r
                    if c_r <= k_t <= c_l:
                        candidates.append(target)
                else:
                    candidates.append((k_r + k_l) / 2.0 * alpha)
        previous = self._previous

        def cost(c: float) -> float:
            g = p.goal_weight * abs(_wrap(c - target)) + p.heading_weight * abs(_wrap(c - yaw))
            if previous is not None:
                g += p.previous_weight * abs(_wrap(c - previous))
            return g

        return _wrap(float(min(candidates, key=cost)))
