"""
The mapper pipeline: odometry and range readings in, the local grid out (SPEC §5–§7).

The same code path serves the live node and offline bag processing: both call
:meth:`Mapper.add_odometry_message` with plain values and
:meth:`Mapper.add_reading` with a :class:`~dyngrid_ros.core.reading.Reading`,
in stamp order, :meth:`Mapper.forget` every ``forgetting_period`` and
:meth:`Mapper.occupancy` when they publish. Every reading and every odometry
message ends in exactly one outcome, counted in :attr:`Mapper.counts`; what is
done with a message before it reaches the grid (a bad quaternion, a stamp far
ahead of the clock, time going back) is decided here, once, for both.
"""

from __future__ import annotations

from collections import Counter
import logging
import math
from typing import Any, Callable, NamedTuple

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.grid import ScrollingGrid
from dyngrid_ros.core.odometry import odometry_yaw, OdometryHistory, Pose
from dyngrid_ros.core.reading import Reading
from dyngrid_ros.core.sonar import sensor_model
import numpy as np

__all__ = ['APPLIED', 'DROPPED', 'GridMessage', 'Mapper', 'ODOM_FUTURE_LIMIT',
           'ODOM_NOTES', 'ODOM_OUTCOMES', 'TIME_JUMP_BACK', 'TIME_JUMP_CONFIRM']

#: Outcomes of a reading that changed the grid.
APPLIED = ('echo', 'no_echo', 'too_close')
#: Outcomes of a reading that was dropped, with what they mean.
DROPPED = {
    'bad_sensor': 'sensor index not in the ring',
    'nan': 'range is NaN',
    'bad_fov': 'field of view not in (0, 2 pi)',
    'bad_limits': 'min_range / max_range not finite, or max_range <= min_range',
    'below_min': 'finite range below min_range (or -inf, for a sensor model that drops it)',
    'clear_off': 'no echo, and the sensor model does not clear with it '
                 '(sonar.clear_on_max_reading; nav2.clear_on_max_reading for nav2)',
    'no_odometry': 'no odometry received yet',
    'too_old': 'stamp older than the odometry history',
    'too_new': 'stamp newer than the last odometry by more than odom_tolerance',
    'bad_stamp': 'stamp is not finite',
}
#: Outcomes of an odometry message, counted in the same Counter. The last two are
#: only given by :meth:`Mapper.add_odometry_message`: a quaternion that is zero or
#: not finite, and a stamp more than :data:`ODOM_FUTURE_LIMIT` after the clock.
ODOM_OUTCOMES = ('odom', 'odom_jump', 'odom_not_finite', 'odom_out_of_order',
                 'odom_bad_quaternion', 'odom_future')
#: Counted besides an outcome: an orientation quaternion whose norm was not 1
#: (it is normalised, and the message used).
ODOM_NOTES = ('odom_normalised',)
#: Odometry stamped this much (s) after the clock (the node's; offline, the bag's
#: log time) is dropped: accepting it would make every later message look out
#: of order.
ODOM_FUTURE_LIMIT = 10.0
#: Odometry this much (s) older than the last one, :data:`TIME_JUMP_CONFIRM`
#: messages in a row, means time went back (a bag replayed in a loop, a restarted
#: simulator): the mapper starts afresh. A single such message is dropped.
TIME_JUMP_BACK = 1.0
TIME_JUMP_CONFIRM = 3

_LOG = logging.getLogger('dyngrid_ros.core.mapper')


def _bad_type(stamp: Any, sensor: Any, range_: Any, fov: Any, min_range: Any,
              max_range: Any) -> str:
    def number(value: Any) -> bool:
        try:
            float(value)
        except (TypeError, ValueError):
            return False
        return True

    try:
        if not number(sensor) or int(sensor) != sensor:
            return 'bad_sensor'
    except (TypeError, ValueError, OverflowError):
        return 'bad_sensor'
    if not number(range_):
        return 'nan'
    if not number(fov):
        return 'bad_fov'
    if not (number(min_range) and number(max_range)):
        return 'bad_limits'
    return 'bad_stamp'


class GridMessage(NamedTuple):
    """
    The published grid, shaped like ``nav_msgs/OccupancyGrid`` (SPEC §2).

    ``data`` is int8, ``width * height`` long, row-major with row 0 at the
    lowest y: -1 unknown, else 0..100. ``origin_x``/``origin_y`` is the
    map-frame corner of cell (0, 0). ``stamp`` is the time the grid is for (or
    None) and ``frame_id`` the map frame.
    """

    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int
    data: np.ndarray
    stamp: float | None = None
    frame_id: str = 'odom'


class Mapper:
    """
    Readings and poses in, grid out.

    :param config: The :class:`MapperConfig`.
    :param on_warning: Called with a one-line message on an odometry jump
        or when time went back (the grid is reset); logs a warning when None.

    :ivar counts: Counter of reading outcomes (:data:`APPLIED` and the keys of
        :data:`DROPPED`) and of odometry outcomes (:data:`ODOM_OUTCOMES`,
        :data:`ODOM_NOTES`).
    :ivar resets: Number of grid resets caused by odometry jumps.
    :ivar time_jumps: Number of fresh starts because time went back
        (:data:`TIME_JUMP_BACK`).
    :ivar last_stamp: Newest stamp of accepted odometry or an applied reading.

    """

    def __init__(self, config: MapperConfig | None = None, *,
                 on_warning: Callable[[str], None] | None = None) -> None:
        self.config = config or MapperConfig()
        c = self.config
        self.grid = ScrollingGrid(c.resolution, c.size, c.rule, c.rule_params)
        # The sensor model the rule takes: the cone (sonar.*), or a baseline's own.
        self.sonar = sensor_model(self.grid, c.sonar)
        self.sonar.set_window(*self.grid.window)
        self.odometry = OdometryHistory(c.odom_tolerance, jump=0.5 * self.grid.size)
        self.on_warning = on_warning or _LOG.warning
        self.counts: Counter[str] = Counter()
        self.resets = 0
        self.time_jumps = 0
        self.last_stamp: float | None = None
        self._back_in_time: list[float] = []
        self._placed = False
        self._centre_stamp = -math.inf
        self._sensors = [(s.x, s.y, s.yaw) for s in c.sensors]
        self._fov = c.sonar.field_of_view

    # -- summaries ----------------------------------------------------------

    @property
    def rule(self):
        """Give the grid's rule, whose state is the map."""
        return self.grid.rule

    @property
    def applied(self) -> int:
        """Count the readings that changed the grid."""
        return sum(self.counts[k] for k in APPLIED)

    @property
    def dropped(self) -> int:
        """Count the readings dropped, whatever the reason."""
        return sum(self.counts[k] for k in DROPPED)

    def dropped_by_reason(self) -> dict[str, int]:
        """Count dropped readings by reason (only reasons that occurred)."""
        return {k: self.counts[k] for k in DROPPED if self.counts[k]}

    @property
    def pose(self) -> Pose | None:
        """Give the latest robot pose from odometry, or None."""
        latest = self.odometry.latest
        return None if latest is None else latest[1]

    def sensor_pose(self, stamp: float, sensor: int) -> tuple[float, float, float] | None:
        """
        Give sensor ``sensor``'s pose (x, y, yaw) in the map frame at ``stamp``.

        None when the odometry cannot place the robot then, or for a sensor
        not in the ring.
        """
        try:
            px, py, pyaw = self._sensors[int(sensor)]
        except (IndexError, TypeError, ValueError):
            return None
        pose = self.odometry.lookup(stamp) if math.isfinite(stamp) else 'bad_stamp'
        if pose.__class__ is str:
            return None
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        return (x + c * px - s * py, y + s * px + c * py, yaw + pyaw)

    # -- input ----------------------------------------------------------------

    def add_odometry_message(self, stamp: float, x: float, y: float, qx: float, qy: float,
                             qz: float, qw: float, *, clock: float | None = None) -> str | None:
        """
        Add a ``nav_msgs/Odometry`` pose as it comes: position and orientation quaternion.

        The yaw is that of the normalised quaternion (one whose norm is not 1
        is counted as ``odom_normalised``); a quaternion that is zero or not
        finite is dropped (``odom_bad_quaternion``), and so is a stamp more than
        :data:`ODOM_FUTURE_LIMIT` after ``clock`` (``odom_future``; the node's
        clock, the bag's log time offline, None for no clock yet). The rest is
        :meth:`add_odometry`.

        :returns: None when accepted, else the reason it was dropped.

        """
        try:
            yaw = odometry_yaw(float(qx), float(qy), float(qz), float(qw))
        except (TypeError, ValueError):
            yaw = None
        if yaw is None:
            outcome = 'odom_bad_quaternion'
        elif clock is not None and stamp > clock + ODOM_FUTURE_LIMIT:
            outcome = 'odom_future'
        else:
            if abs(math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) - 1.0) > 1e-3:
                self.counts['odom_normalised'] += 1
            return self.add_odometry(stamp, x, y, yaw)
        self.counts[outcome] += 1
        return outcome

    def add_odometry(self, stamp: float, x: float, y: float, yaw: float) -> str | None:
        """
        Add one robot pose (map frame) at ``stamp`` seconds.

        A move of more than ``size / 2`` from the previous pose resets the grid
        (counted in :attr:`resets`, with a warning). :data:`TIME_JUMP_CONFIRM`
        poses in a row more than :data:`TIME_JUMP_BACK` older than the last
        one start a fresh grid and odometry from the last of them (counted in
        :attr:`time_jumps`, with a warning); each of them counts as
        ``odom_out_of_order``.

        :returns: None when accepted, else the reason it was dropped
            (``'odom_not_finite'``, ``'odom_out_of_order'``).

        """
        try:
            stamp, x, y, yaw = float(stamp), float(x), float(y), float(yaw)
        except (TypeError, ValueError):
            stamp = x = y = yaw = math.nan            # not numbers: refused as not finite
        outcome = self.odometry.add(stamp, x, y, yaw)
        if outcome == 'jump':
            self.counts['odom_jump'] += 1
            self.resets += 1
            self.on_warning(
                f'odometry jumped to ({x:.3f}, {y:.3f}) at t={stamp:.3f}: '
                f'more than size/2 = {0.5 * self.grid.size:g} m in one message; grid reset '
                f'({self.resets} reset(s) so far)')
            self._place(x, y, stamp)
            outcome = None
        elif outcome is not None:
            self.counts[outcome] += 1
            if outcome == 'odom_out_of_order' and self._went_back(stamp):
                # The first pose of the fresh odometry, counted once (as out of order).
                self._start_afresh(stamp)
                self.odometry.add(stamp, x, y, yaw)
                self._accept_pose(stamp, x, y)
                return None
            return outcome
        self.counts['odom'] += 1
        self._accept_pose(stamp, x, y)
        return None

    def _accept_pose(self, stamp: float, x: float, y: float) -> None:
        # The window follows an accepted pose.
        self._back_in_time.clear()
        if not self._placed:
            self._place(x, y, stamp)
        elif self.grid.centre_on(x, y) != (0, 0):
            # Odometry comes in stamp order: the newest pose (or a correction of
            # it at the same stamp) is where the robot is, so the window follows
            # it even where a reading extrapolated past its stamp.
            self.sonar.set_window(*self.grid.window)
        self._centre_stamp = max(self._centre_stamp, stamp)
        self._seen(stamp)

    def _place(self, x: float, y: float, stamp: float) -> None:
        # A fresh grid centred on (x, y), following the poses from `stamp` on.
        self.grid.place(x, y)
        self.sonar.set_window(*self.grid.window)
        self._placed = True
        self._centre_stamp = stamp

    def _went_back(self, stamp: float) -> bool:
        # Whether odometry at `stamp` confirms that time went back (TIME_JUMP_BACK).
        latest = self.odometry.latest
        streak = self._back_in_time
        if latest is None or latest[0] - stamp <= TIME_JUMP_BACK:
            streak.clear()
            return False
        if streak and stamp < streak[-1]:
            streak.clear()
        streak.append(stamp)
        return len(streak) >= TIME_JUMP_CONFIRM

    def _start_afresh(self, stamp: float) -> None:
        # Time went back: an empty grid and odometry (the counts are kept).
        back = self.odometry.latest[0] - self._back_in_time[0]
        self.time_jumps += 1
        self.on_warning(
            f'odometry went back in time by {back:.3f} s ({TIME_JUMP_CONFIRM} messages in a '
            'row: a bag replayed in a loop, or a restarted clock): started a fresh grid')
        self._back_in_time.clear()
        self.odometry.clear()
        self.grid.clear()
        self._placed = False
        self._centre_stamp = -math.inf
        self.last_stamp = None

    def with_config(self, config: MapperConfig) -> Mapper:
        """
        Give a new mapper for ``config`` that goes on from this one's odometry.

        The grid is fresh (centred on the last pose); the counts, resets and
        time jumps and the odometry history carry over, with ``config``'s
        tolerance.
        """
        fresh = Mapper(config, on_warning=self.on_warning)
        fresh.counts, fresh.resets, fresh.time_jumps = self.counts, self.resets, self.time_jumps
        latest = self.odometry.latest
        if latest is not None:
            history = self.odometry
            history.tolerance = fresh.odometry.tolerance
            history.jump = fresh.odometry.jump
            fresh.odometry = history
            stamp, (x, y, _) = latest
            fresh._place(x, y, stamp)
            fresh._seen(stamp)
        return fresh

    def add_reading(self, reading: Reading) -> str:
        """
        Apply one :class:`~dyngrid_ros.core.reading.Reading` (what every source gives).

        :returns: The outcome counted: ``'echo'``, ``'no_echo'`` or
            ``'too_close'`` for an applied reading, else a key of :data:`DROPPED`.

        """
        sensor, stamp_ns, range_, fov, min_range, max_range = reading
        try:
            stamp = stamp_ns * 1e-9
            outcome = self._apply(stamp, sensor, range_, fov, min_range, max_range)
        except (TypeError, ValueError):
            # Not numbers at all: say which, without a traceback.
            outcome = _bad_type(stamp_ns, sensor, range_, fov, min_range, max_range)
        self.counts[outcome] += 1
        return outcome

    def add_range(self, stamp: float, sensor: int, range_: float, *, field_of_view: float,
                  min_range: float, max_range: float) -> str:
        """
        Apply one range reading of sensor ``sensor`` given as loose values (``stamp`` in s).

        The same as :meth:`add_reading`, for callers that hold no :class:`Reading`.
        """
        try:
            outcome = self._apply(stamp, sensor, range_, field_of_view, min_range, max_range)
        except (TypeError, ValueError):
            # Not numbers at all: say which, without a traceback.
            outcome = _bad_type(stamp, sensor, range_, field_of_view, min_range, max_range)
        self.counts[outcome] += 1
        return outcome

    def _apply(self, stamp: float, sensor: int, r: float, fov: float, min_range: float,
               max_range: float) -> str:
        if not (0 <= sensor < len(self._sensors)) or sensor != int(sensor):
            return 'bad_sensor'
        if r != r:
            return 'nan'
        fov = self._fov or fov
        if not (0.0 < fov < 2.0 * math.pi):          # False for NaN too
            return 'bad_fov'
        if not (math.isfinite(min_range) and math.isfinite(max_range)
                and 0.0 <= min_range < max_range):
            return 'bad_limits'
        if not math.isfinite(stamp):
            return 'bad_stamp'
        r = float(r)
        sonar = self.sonar
        if r == -math.inf:
            kind = 'too_close'
            if not sonar.marks_too_close:
                return 'below_min'
        elif r >= max_range * (1.0 - 1e-6):
            kind = 'no_echo'
            if not sonar.clear_on_max_reading:
                return 'clear_off'
        elif r < min_range:
            return 'below_min'
        else:
            kind = 'echo'
        pose = self.odometry.lookup(stamp)
        if pose.__class__ is str:
            return pose
        x, y, yaw = pose
        self._follow(stamp, x, y)           # the shift this reading's pose requires (SPEC §7)
        grid = self.grid
        res = grid.resolution
        # The sensor's pose in the map frame, relative to the state buffer's corner.
        px, py, pyaw = self._sensors[int(sensor)]
        c, s = math.cos(yaw), math.sin(yaw)
        rule = grid.rule
        cells, obs = sonar.observe(
            kind, stamp, sensor, x + c * px - s * py - (grid.origin_col - grid.off_col) * res,
            y + s * px + c * py - (grid.origin_row - grid.off_row) * res, yaw + pyaw, r, fov,
            min_range, max_range, rule.published)
        rule.update(cells, obs)
        if self.last_stamp is None or stamp > self.last_stamp:
            self.last_stamp = stamp
        return kind

    def _follow(self, stamp: float, x: float, y: float) -> None:
        # Shift the window for the pose at `stamp`, unless the window already
        # follows a newer pose (a late reading must not drag it back).
        if stamp >= self._centre_stamp:
            self._centre_stamp = stamp
            if self.grid.centre_on(x, y) != (0, 0):
                self.sonar.set_window(*self.grid.window)

    def _seen(self, stamp: float) -> None:
        if self.last_stamp is None or stamp > self.last_stamp:
            self.last_stamp = stamp

    # -- maintenance ------------------------------------------------------------

    def forget(self) -> None:
        """Run one forgetting step of the rule over every cell."""
        self.grid.rule.forget()

    def clear(self) -> None:
        """Every cell back to unknown (odometry and counts are kept)."""
        self.grid.clear()

    # -- output ---------------------------------------------------------------

    def occupancy(self, stamp: float | None = None) -> GridMessage:
        """
        Give the grid as published, after centring the window on the pose at ``stamp``.

        :param stamp: Time the grid is for; None for the latest odometry.

        """
        latest = self.odometry.latest
        if latest is not None:
            t = latest[0] if stamp is None else float(stamp)
            if self.odometry.check(t) is None:
                pose = self.odometry.pose(t)
                self._follow(t, pose.x, pose.y)
        if stamp is None:
            stamp = self.last_stamp
        grid = self.grid
        ox, oy = grid.origin
        return GridMessage(ox, oy, grid.resolution, grid.n, grid.n, grid.occupancy_data(),
                           stamp, self.config.map_frame)
