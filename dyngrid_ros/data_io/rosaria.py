"""
RosAria sonar clouds as per-transducer range readings (no ROS import).

RosAria (the ROS 1 driver of the Pioneers) publishes the sonar ring as one
``sensor_msgs/PointCloud`` per cycle on ``/RosAria/sonar`` (and the same
points as a ``sensor_msgs/PointCloud2`` on ``/RosAria/sonar_pointcloud2``):
the echo positions in the robot's frame, one point per transducer in ring
order, each ARIA's ``getLocalX/Y`` (the transducer's position plus the range
along its acoustic axis), all stamped with the odometry's stamp.

:class:`CloudConverter` inverts that. For transducer ``i`` of the ring
(:data:`~dyngrid_ros.core.ring.PIONEER_16` by default, SPEC §6) with point ``p``:

- ``p`` at the origin (within :data:`ORIGIN_TOLERANCE`): no reading from that
  transducer (RosAria does this for a missing rear array): skipped, counted
  ``no_reading``;
- a coordinate that is not finite: skipped, counted ``not_finite``;
- otherwise the range is the planar distance from the transducer to ``p``
  (``z`` is ignored: the ring is planar). If ``p`` lies more than
  ``tolerance`` off the transducer's acoustic axis, the point does not belong
  to that transducer (a cloud in another order, or another robot's ring):
  skipped, counted ``off_axis``. Points closer than :data:`AXIS_MIN_DISTANCE`
  to the transducer have no meaningful bearing and are not checked (the
  mapper drops them as below its minimum range);
- a range at the driver's maximum (``max_range``, 5 m on a Pioneer, within
  :data:`MAX_RANGE_SLACK`) or beyond is "no echo" and becomes ``+inf``, as
  REP 117 wants; counted ``no_echo``. The others are ``echo``.

RosAria repeats each transducer's last range in every cloud until it fires
again (a transducer fires every 0.32 s, the cloud comes every 0.1 s: about
70 % of a cloud's values equal the previous cloud's). ``repeats`` says what
becomes of a *repeat*, a reading (echo or no echo) equal to the same
transducer's value in the cloud before:

- ``apply``: every value is a new reading, repeats included (what the tools
  did before there was a choice);
- ``drop``: a repeat is no reading: skipped, counted ``repeat``;
- ``refresh``: a repeat is skipped (counted ``repeat``) unless the value was
  last applied ``repeat_refresh`` seconds ago or more, so that a robot
  standing before a wall keeps refreshing it while a repeat re-applied from
  a pose the robot has since left does not smear the map.

The default (:data:`DEFAULT_REPEATS`, ``refresh`` after
:data:`DEFAULT_REPEAT_REFRESH` = 0.15 s: each value applied at most twice, at
0 and 0.2 s, before the transducer fires again) was chosen by measurement on
simulated RosAria bags (``dyngrid simulate --rosaria``; docs/sensor-model.md has the figures).

A cloud whose number of points is not the ring's is dropped whole and counted
``wrong_size``: with a point missing, which point belongs to which transducer
cannot be told. A cloud whose layout cannot be read (a PointCloud2 without
float ``x``/``y``/``z`` fields, or with too few data bytes) raises
:class:`CloudError`. :meth:`CloudStats.check` turns a log where most clouds or
most points were dropped into a :class:`CloudError` too, so a geometry that
does not match the driver's gives an error rather than a map made of the few
points that happen to fit.

Why 10° as the default ``tolerance``: ARIA computes each point along the
transducer's axis, so a matching ring gives bearings off by float32 rounding
only (far below 0.1°), and a few degrees of slack absorb a ring measured a
centimetre differently. Neighbouring Pioneer transducers point 20° apart (40°
at the sides), so a point within 10° of its own axis is closer to it than to
its neighbour's: a cloud shifted by one transducer, or in reverse order, is
off by 20° or more and is caught.

This module imports no bag library: the node reads clouds live through it.
The bags' side, a log's message stream with its clouds turned into Range
messages, is :mod:`dyngrid_ros.data_io.rosaria_log`.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import math
from typing import Any, Mapping, NamedTuple, Sequence

from dyngrid_ros.core.params import ParamError, ParamSpec
from dyngrid_ros.core.reading import Reading
from dyngrid_ros.core.ring import (PIONEER_16, PIONEER_FOV, PIONEER_MAX_RANGE, PIONEER_MIN_RANGE,
                                   ring_sorted, SensorPose)
from dyngrid_ros.data_io.bagbase import BagError, normalize_topic, normalize_type
import numpy as np

__all__ = [
    'AXIS_MIN_DISTANCE', 'AXIS_TOLERANCE', 'CLOUD_NODE_PARAMETERS', 'CLOUD_TYPES',
    'CloudConverter', 'CloudError', 'CloudOptions', 'CloudReadings', 'CloudStats',
    'DEFAULT_CLOUD_TOPIC', 'DEFAULT_ODOM_TOPIC', 'DEFAULT_REPEATS', 'DEFAULT_REPEAT_REFRESH',
    'MAX_RANGE_SLACK', 'ORIGIN_TOLERANCE', 'POINT_CLOUD', 'POINT_CLOUD2', 'REPEAT_POLICIES',
    'SONAR_ARRAY',
    'SONAR_FORMATS', 'cloud_converter_from_parameters', 'cloud_points',
    'detect_sonar_format', 'range_topic_names',
]

POINT_CLOUD = 'sensor_msgs/msg/PointCloud'
POINT_CLOUD2 = 'sensor_msgs/msg/PointCloud2'
#: p2os's ring: ``Header header``, ``int32 ranges_count``, ``float64[] ranges`` (m, ring
#: order). ROS 1 bags carry its definition, so it reads without the package.
SONAR_ARRAY = 'p2os_msgs/msg/SonarArray'
#: The message types a whole ring may come as (a RosAria cloud, or p2os's array).
CLOUD_TYPES = (POINT_CLOUD, POINT_CLOUD2, SONAR_ARRAY)
#: ``--sonar-format`` choices.
SONAR_FORMATS = ('auto', 'range', 'pointcloud')

#: RosAria's topics.
DEFAULT_CLOUD_TOPIC = '/RosAria/sonar'
DEFAULT_ODOM_TOPIC = '/RosAria/pose'

#: Default largest angle (rad) between a point and its transducer's axis.
AXIS_TOLERANCE = math.radians(10.0)
#: A point this close (m) to the robot's origin is "no reading".
ORIGIN_TOLERANCE = 1e-3
#: A range within this (m) of the maximum counts as the maximum (no echo).
MAX_RANGE_SLACK = 1e-3
#: Points closer (m) than this to their transducer are not checked for bearing.
AXIS_MIN_DISTANCE = 0.01
#: :meth:`CloudStats.check` fails when more than this share was dropped.
DROP_LIMIT = 0.5
#: What becomes of a repeated value (module docstring).
REPEAT_POLICIES = ('apply', 'drop', 'refresh')
DEFAULT_REPEATS = 'refresh'
#: ``refresh``: seconds after which a repeated value is applied again.
DEFAULT_REPEAT_REFRESH = 0.15

# Per-transducer status codes of CloudReadings.status.
ECHO, NO_ECHO, NO_READING, OFF_AXIS, NOT_FINITE, REPEAT = range(6)
STATUS_NAMES = ('echo', 'no_echo', 'no_reading', 'off_axis', 'not_finite', 'repeat')

_FLOAT_TYPES = {7: 'f4', 8: 'f8'}          # sensor_msgs/PointField FLOAT32, FLOAT64


class CloudError(BagError):
    """A sonar cloud (or a log of them) cannot be turned into ranges; one line."""


# --------------------------------------------------------------------------- clouds


def cloud_points(msg: Any) -> np.ndarray:
    """
    Return the points of a PointCloud or PointCloud2 as a float64 (N, 3) array.

    PointCloud2: the ``x``, ``y`` and ``z`` fields must be FLOAT32 or FLOAT64;
    any ``point_step``, field offsets, row padding (``row_step``) and byte
    order are read, with numpy on the data bytes.

    :raises CloudError: for a message that is neither, or a PointCloud2 whose
        layout does not hold its points.
    """
    if hasattr(msg, 'points'):
        points = msg.points
        out = np.empty((len(points), 3), dtype=np.float64)
        for i, p in enumerate(points):
            out[i, 0], out[i, 1], out[i, 2] = p.x, p.y, p.z
        return out
    if hasattr(msg, 'fields') and hasattr(msg, 'data'):
        return _cloud2_points(msg)
    kind = getattr(msg, '__msgtype__', type(msg).__name__)
    raise CloudError(f'sonar message of type {kind} is not a PointCloud or PointCloud2')


def _cloud2_points(msg: Any) -> np.ndarray:
    width, height = int(msg.width), int(msg.height)
    step, row_step = int(msg.point_step), int(msg.row_step)
    order = '>' if msg.is_bigendian else '<'
    fields = {f.name: f for f in msg.fields}
    names, formats, offsets = [], [], []
    for name in 'xyz':
        f = fields.get(name)
        if f is None:
            have = ', '.join(fields) or 'none'
            raise CloudError(f'PointCloud2 has no field {name!r} (fields: {have})')
        if int(f.datatype) not in _FLOAT_TYPES:
            raise CloudError(f'PointCloud2 field {name!r} has datatype {int(f.datatype)}, '
                             f'expected FLOAT32 (7) or FLOAT64 (8)')
        fmt = order + _FLOAT_TYPES[int(f.datatype)]
        if int(f.offset) < 0 or int(f.offset) + np.dtype(fmt).itemsize > step:
            raise CloudError(f'PointCloud2 field {name!r} at offset {int(f.offset)} does not '
                             f'fit in point_step {step}')
        names.append(name)
        formats.append(fmt)
        offsets.append(int(f.offset))
    n = width * height
    if n == 0:
        return np.empty((0, 3), dtype=np.float64)
    if row_step < width * step:
        raise CloudError(f'PointCloud2 row_step {row_step} is less than width {width} x '
                         f'point_step {step}')
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    need = (height - 1) * row_step + width * step
    if data.size < need:
        raise CloudError(f'PointCloud2 has {data.size} data bytes, {height} x {width} points '
                         f'need {need}')
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, width * step),
                                           strides=(row_step, 1))
    packed = np.ascontiguousarray(rows).reshape(-1)
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': step})
    records = np.frombuffer(packed.tobytes(), dtype=dtype, count=n)
    return np.stack([records['x'], records['y'], records['z']], axis=1).astype(np.float64)


# --------------------------------------------------------------------------- conversion


class CloudReadings(NamedTuple):
    """
    The ranges of one cloud.

    :ivar ranges: float64 per transducer: the range (m), ``+inf`` for no
        echo, NaN where skipped.
    :ivar status: int8 per transducer, an index into :data:`STATUS_NAMES`.
    :ivar off_axis: Angle (rad) between each point and its transducer's axis
        (0 where not measured).

    """

    ranges: np.ndarray
    status: np.ndarray
    off_axis: np.ndarray

    def usable(self) -> np.ndarray:
        """Give the indices of the transducers with a reading (echo or no echo)."""
        return np.flatnonzero(self.status <= NO_ECHO)


@dataclass
class CloudStats:
    """
    Counts of what became of the clouds and their points.

    ``echo``, ``no_echo`` are the readings made; ``no_reading``, ``off_axis``,
    ``not_finite`` and ``repeat`` the points skipped; ``wrong_size`` the clouds
    dropped whole (their points are not counted in ``points``); ``empty`` the
    p2os arrays without a range (the sonars switched off), not clouds.
    """

    clouds: int = 0
    wrong_size: int = 0
    empty: int = 0
    points: int = 0
    echo: int = 0
    no_echo: int = 0
    no_reading: int = 0
    off_axis: int = 0
    not_finite: int = 0
    repeat: int = 0
    sizes: Counter = field(default_factory=Counter)
    worst_off_axis: float = 0.0

    @property
    def readings(self) -> int:
        """Range readings made (echo and no echo)."""
        return self.echo + self.no_echo

    def dropped(self) -> dict[str, int]:
        """Clouds and points dropped, by reason (only the reasons that occurred)."""
        reasons = {'cloud_wrong_size': self.wrong_size, 'no_reading': self.no_reading,
                   'off_axis': self.off_axis, 'not_finite': self.not_finite,
                   'repeat': self.repeat}
        return {k: v for k, v in reasons.items() if v}

    def as_dict(self) -> dict[str, Any]:
        return {'clouds': self.clouds, 'wrong_size': self.wrong_size, 'points': self.points,
                'echo': self.echo, 'no_echo': self.no_echo, 'no_reading': self.no_reading,
                'off_axis': self.off_axis, 'not_finite': self.not_finite, 'repeat': self.repeat,
                'sizes': {str(k): v for k, v in sorted(self.sizes.items())},
                'worst_off_axis_deg': math.degrees(self.worst_off_axis), 'empty': self.empty}

    def summary(self) -> str:
        """One line: clouds, readings and drops."""
        drops = ', '.join(f'{k} {v}' for k, v in self.dropped().items()) or 'none'
        empty = (f'; {self.empty} empty arrays (the sonars switched off) left out'
                 if self.empty else '')
        return (f'{self.clouds} clouds -> {self.readings} readings ({self.echo} echo, '
                f'{self.no_echo} no echo); dropped {drops}{empty}')

    def check(self, topic: str = 'the sonar topic', ring_size: int | None = None) -> None:
        """
        Fail when the log does not fit the ring.

        :raises CloudError: when there was no cloud, when more than half of
            the clouds had the wrong number of points, when more than half of
            the points with a reading were off their transducer's axis, or
            when no reading was made at all.
        """
        if self.clouds == 0:
            off = f' ({self.empty} empty arrays: the sonars switched off)' if self.empty else ''
            raise CloudError(f'no sonar clouds on {topic}{off}')
        ring = f'the ring has {ring_size} transducers' if ring_size else 'the ring'
        if self.wrong_size > DROP_LIMIT * self.clouds:
            sizes = ', '.join(f'{v} with {k} points' for k, v in sorted(self.sizes.items()))
            raise CloudError(f'{self.wrong_size} of {self.clouds} clouds on {topic} have the '
                             f'wrong number of points ({sizes}); {ring} (give its geometry '
                             f'with sensor_x/sensor_y/sensor_yaw)')
        with_reading = self.points - self.no_reading - self.not_finite - self.repeat
        if with_reading and self.off_axis > DROP_LIMIT * with_reading:
            raise CloudError(f'{self.off_axis} of {with_reading} points on {topic} are off '
                             f"their transducer's axis by more than the tolerance (worst "
                             f"{math.degrees(self.worst_off_axis):.1f} deg): the cloud's "
                             f"order or the ring geometry does not match the driver's")
        if self.readings == 0:
            raise CloudError(f'no sonar readings in {self.clouds} clouds on {topic} '
                             f'(dropped: {self.summary()})')


class CloudConverter:
    """
    Turn RosAria sonar clouds into per-transducer ranges (see the module docstring).

    :param ring: The transducers in the cloud's order.
    :param max_range: The driver's maximum range (m): at or beyond it, no echo.
    :param min_range: Written into the Range messages (m).
    :param field_of_view: Written into the Range messages (rad).
    :param tolerance: Largest angle (rad) between a point and its transducer's
        acoustic axis.
    :param repeats: What becomes of a repeated value: ``apply``, ``drop`` or
        ``refresh`` (module docstring).
    :param repeat_refresh: ``refresh``: seconds after which a repeated value
        is applied again.
    :raises ValueError: for a bad option.
    """

    def __init__(self, ring: Sequence[SensorPose] = PIONEER_16, *,
                 max_range: float = PIONEER_MAX_RANGE, min_range: float = PIONEER_MIN_RANGE,
                 field_of_view: float = PIONEER_FOV,
                 tolerance: float = AXIS_TOLERANCE, repeats: str = DEFAULT_REPEATS,
                 repeat_refresh: float = DEFAULT_REPEAT_REFRESH) -> None:
        if not ring:
            raise ValueError('the ring has no transducers')
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f'max range {max_range} is not allowed: expected a number > 0')
        if not (math.isfinite(min_range) and 0 <= min_range < max_range):
            raise ValueError(f'min range {min_range} is not allowed: expected 0 <= min range '
                             f'< max range {max_range:g}')
        if not (0 < field_of_view < 2 * math.pi):
            raise ValueError(f'field of view {field_of_view} is not allowed: expected a '
                             f'number in (0, 2 pi) rad')
        if not (0 < tolerance <= math.pi):
            raise ValueError(f'axis tolerance {tolerance} is not allowed: expected a number '
                             f'in (0, pi] rad')
        if repeats not in REPEAT_POLICIES:
            raise ValueError(f'repeats {repeats!r} is not allowed: expected one of '
                             f'{", ".join(REPEAT_POLICIES)}')
        if not (math.isfinite(repeat_refresh) and repeat_refresh > 0):
            raise ValueError(f'repeat refresh {repeat_refresh} is not allowed: expected a '
                             f'number of seconds > 0')
        self.ring = tuple(SensorPose(*map(float, s)) for s in ring)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self.field_of_view = float(field_of_view)
        self.tolerance = float(tolerance)
        self.repeats = repeats
        self.repeat_refresh = float(repeat_refresh)
        self.stats = CloudStats()
        # The previous cloud's value per transducer, and when each value was last applied.
        self._previous = np.full(len(self.ring), np.nan)
        self._applied_ns = np.zeros(len(self.ring), dtype=np.int64)
        self._pos = np.array([(s.x, s.y) for s in self.ring], dtype=np.float64)
        self._axis = np.array([(math.cos(s.yaw), math.sin(s.yaw)) for s in self.ring])
        # Range's fields are float32: rounded once, as a bag or DDS gives them back.
        self._limits = tuple(float(np.float32(v)) for v in (self.field_of_view,
                                                            self.min_range, self.max_range))

    def readings(self, points: np.ndarray, stamp_ns: int = 0) -> CloudReadings | None:
        """
        Convert one cloud's points (N, 3) stamped ``stamp_ns`` and count them in :attr:`stats`.

        Repeats are judged against the cloud converted before (module docstring).

        :returns: The readings, or None when the cloud has the wrong number of
            points (counted ``wrong_size``).
        """
        stats = self.stats
        stats.clouds += 1
        n = len(self.ring)
        stats.sizes[len(points)] += 1
        if len(points) != n:
            stats.wrong_size += 1
            return None
        stats.points += n
        xy = np.asarray(points, dtype=np.float64)[:, :2]
        finite = np.isfinite(np.asarray(points, dtype=np.float64)).all(axis=1)
        status = np.full(n, ECHO, dtype=np.int8)
        status[~finite] = NOT_FINITE
        with np.errstate(invalid='ignore'):
            origin = finite & (np.hypot(xy[:, 0], xy[:, 1]) < ORIGIN_TOLERANCE)
            status[origin] = NO_READING
            v = np.where(finite[:, None], xy, 0.0) - self._pos
            ranges = np.hypot(v[:, 0], v[:, 1])
            along = (v * self._axis).sum(axis=1)
            across = v[:, 1] * self._axis[:, 0] - v[:, 0] * self._axis[:, 1]
            angle = np.abs(np.arctan2(across, along))
        check = (status == ECHO) & (ranges >= AXIS_MIN_DISTANCE)
        angle = np.where(check, angle, 0.0)
        status[check & (angle > self.tolerance)] = OFF_AXIS
        no_echo = (status == ECHO) & (ranges >= self.max_range - MAX_RANGE_SLACK)
        status[no_echo] = NO_ECHO
        ranges = np.where(status == ECHO, ranges, np.nan)
        ranges[status == NO_ECHO] = math.inf
        # What the Range message carries (float32): a repeat is the same number again.
        value = ranges.astype(np.float32).astype(np.float64)
        repeat = (status <= NO_ECHO) & (value == self._previous)
        self._previous = value
        if self.repeats != 'apply':
            stale = repeat
            if self.repeats == 'refresh':
                stale = repeat & (int(stamp_ns) - self._applied_ns
                                  < int(round(self.repeat_refresh * 1e9)))
            status[stale] = REPEAT
            ranges[stale] = np.nan
        self._applied_ns[status <= NO_ECHO] = int(stamp_ns)
        counts = np.bincount(status, minlength=len(STATUS_NAMES))
        stats.echo += int(counts[ECHO])
        stats.no_echo += int(counts[NO_ECHO])
        stats.no_reading += int(counts[NO_READING])
        stats.off_axis += int(counts[OFF_AXIS])
        stats.not_finite += int(counts[NOT_FINITE])
        stats.repeat += int(counts[REPEAT])
        if check.any():
            stats.worst_off_axis = max(stats.worst_off_axis, float(angle.max()))
        return CloudReadings(ranges, status, angle)

    def convert(self, msg: Any) -> CloudReadings | None:
        """
        Convert a PointCloud, PointCloud2 or p2os SonarArray message (see :meth:`readings`).

        A SonarArray's ranges are taken as the points they stand for (each
        transducer's position plus the range along its axis), so that they go
        through the same steps as a cloud's; one without a range is counted
        ``empty`` and gives None.
        """
        stamp = msg.header.stamp
        if hasattr(msg, 'ranges') and not hasattr(msg, 'points'):
            ranges = np.asarray(msg.ranges, dtype=np.float64).reshape(-1)
            if ranges.size == 0:
                self.stats.empty += 1
                return None
            if ranges.size == len(self.ring):
                points = np.zeros((ranges.size, 3))
                points[:, :2] = self._pos + ranges[:, None] * self._axis
            else:
                points = np.zeros((ranges.size, 3))   # the wrong size: dropped whole
        else:
            points = cloud_points(msg)
        return self.readings(points, int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))

    def range_readings(self, msg: Any) -> list[Reading]:
        """
        Convert a cloud message into the :class:`Reading` of each usable transducer.

        The values are what a ``sensor_msgs/Range`` carries (float32), so the
        live node, the offline replay and a converted bag all apply the same
        numbers. Works on rosbags and rclpy messages alike.
        """
        result = self.convert(msg)
        if result is None:
            return []
        stamp = msg.header.stamp
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        fov, rmin, rmax = self._limits
        ranges = result.ranges.astype(np.float32)
        return [Reading(int(i), stamp_ns, float(ranges[i]), fov, rmin, rmax)
                for i in result.usable()]


@dataclass(frozen=True)
class CloudOptions:
    """
    How the tools read the sonar of a bag (``--sonar-format``, ``--cloud-topic``, ...).

    :ivar sonar_format: ``auto``, ``range`` or ``pointcloud``.
    :ivar cloud_topic: The RosAria cloud topic.
    :ivar odom_fallback: Odometry topic to use with a cloud when the bag lacks
        the configured one.
    :ivar max_range: The driver's maximum range (m).
    :ivar tolerance: Largest angle (rad) off a transducer's axis.
    :ivar repeats: What becomes of a repeated value (``apply``, ``drop``,
        ``refresh``).
    :ivar repeat_refresh: ``refresh``: seconds after which a repeat is applied.
    :ivar namespace: The robot's namespace (``--namespace``; empty: the root):
        every topic read is looked up under it.
    :ivar clock: How odometry stamps are checked against the bag's time
        (``--clock``: ``auto``, ``header`` or ``receive``; see
        :mod:`dyngrid_ros.core.clock`).

    """

    sonar_format: str = 'auto'
    cloud_topic: str = DEFAULT_CLOUD_TOPIC
    odom_fallback: str = DEFAULT_ODOM_TOPIC
    max_range: float = PIONEER_MAX_RANGE
    tolerance: float = AXIS_TOLERANCE
    repeats: str = DEFAULT_REPEATS
    repeat_refresh: float = DEFAULT_REPEAT_REFRESH
    namespace: str = ''
    clock: str = 'auto'

    def converter(self, ring: Sequence[SensorPose], field_of_view: float = 0.0
                  ) -> CloudConverter:
        """
        Build the converter for ``ring`` (``field_of_view`` 0: a Pioneer 3's 30°).

        :raises CloudError: for a bad option (one line).
        """
        try:
            return CloudConverter(ring, max_range=self.max_range,
                                  field_of_view=field_of_view or PIONEER_FOV,
                                  tolerance=self.tolerance, repeats=self.repeats,
                                  repeat_refresh=self.repeat_refresh)
        except ValueError as error:
            raise CloudError(str(error)) from None


#: The node's parameters for a sonar cloud input, beside the pipeline's
#: ``NODE_PARAMETERS``: name -> (type, default, ParamSpec).
CLOUD_NODE_PARAMETERS: dict[str, tuple[type, Any, ParamSpec]] = {
    'sonar_cloud_topic': (str, '', ParamSpec(
        'a RosAria-style sonar cloud topic (one point per transducer, in ring order, in the '
        'robot frame) read instead of sonar_topics; empty: the Range topics')),
    'sonar_cloud_type': (str, 'PointCloud', ParamSpec(
        'message type of sonar_cloud_topic (sensor_msgs/PointCloud as RosAria publishes it, '
        'or sensor_msgs/PointCloud2)', choices=('PointCloud', 'PointCloud2'))),
    'sonar_max_range': (float, PIONEER_MAX_RANGE, ParamSpec(
        "the driver's maximum range (m): a cloud point at it is no echo (+inf)", low=0.0,
        high=100.0, low_open=True)),
    'sonar_cloud_tolerance': (float, AXIS_TOLERANCE, ParamSpec(
        "largest angle (rad) between a cloud point and its transducer's axis; farther off, "
        'the point is dropped (off_axis)', low=0.0, high=math.pi, low_open=True)),
    'sonar_cloud_repeats': (str, DEFAULT_REPEATS, ParamSpec(
        "what becomes of a repeat (a value equal to the same transducer's in the cloud "
        'before: RosAria repeats the last range until the transducer fires again): apply '
        '(a new reading), drop (no reading), refresh (applied only once the value is '
        'sonar_cloud_repeat_refresh seconds old)', choices=REPEAT_POLICIES)),
    'sonar_cloud_repeat_refresh': (float, DEFAULT_REPEAT_REFRESH, ParamSpec(
        'with sonar_cloud_repeats refresh: seconds after which a repeated value is applied '
        'again', low=0.0, high=3600.0, low_open=True)),
}


def cloud_converter_from_parameters(values: Mapping[str, Any], ring: Sequence[SensorPose],
                                    field_of_view: float = 0.0) -> CloudConverter:
    """
    Build the converter of the node's cloud parameters (the defaults where missing).

    :raises ParamError: naming a bad parameter (one line).
    """
    checked = {}
    for name, (kind, default, spec) in CLOUD_NODE_PARAMETERS.items():
        checked[name] = spec.check(name, values.get(name, default), kind)
    try:
        return CloudConverter(ring, max_range=checked['sonar_max_range'],
                              field_of_view=field_of_view or PIONEER_FOV,
                              tolerance=checked['sonar_cloud_tolerance'],
                              repeats=checked['sonar_cloud_repeats'],
                              repeat_refresh=checked['sonar_cloud_repeat_refresh'])
    except ValueError as error:
        raise ParamError(str(error)) from None


# --------------------------------------------------------------------------- streams


def range_topic_names(n: int, prefix: str = '/sonar_') -> list[str]:
    """``/sonar_0`` ... ``/sonar_<n-1>``: the node's Range topics."""
    return [f'{prefix}{i}' for i in range(n)]


def detect_sonar_format(topic_types: Mapping[str, str], *, cloud_topic: str,
                        range_topics: Sequence[str], requested: str = 'auto') -> str:
    """
    Tell how the sonar arrives in a bag: ``'range'`` or ``'pointcloud'``.

    ``auto`` takes the Range topics when any is in the bag, else the cloud
    topic when it carries a PointCloud or PointCloud2.

    :param topic_types: The bag's topic -> message type.
    :raises CloudError: when the requested format's topics are missing or have
        the wrong type, naming what the bag has.
    """
    if requested not in SONAR_FORMATS:
        raise CloudError(f'--sonar-format {requested!r} is not allowed: expected one of '
                         f'{", ".join(SONAR_FORMATS)}')
    types = {normalize_topic(t): normalize_type(v) for t, v in topic_types.items()}
    cloud = normalize_topic(cloud_topic)
    have_ranges = any(normalize_topic(t) in types for t in range_topics)
    cloud_type = types.get(cloud)
    if requested == 'range' or (requested == 'auto' and have_ranges):
        return 'range'
    if cloud_type in CLOUD_TYPES:
        return 'pointcloud'
    if cloud_type is not None:
        raise CloudError(f'sonar topic {cloud} has type {cloud_type}, expected '
                         f'{" or ".join(CLOUD_TYPES)}')
    clouds = ring_sorted(t for t, v in types.items() if v in CLOUD_TYPES)
    hint = f' (clouds in the bag: {", ".join(clouds)}; use --cloud-topic)' if clouds else ''
    first = normalize_topic(range_topics[0]) if range_topics else '/sonar_0'
    what = (f'no sonar topic {cloud}' if requested == 'pointcloud'
            else f'no sonar: neither Range topics ({first} ...) nor a cloud on {cloud}')
    raise CloudError(f'bag has {what}{hint}')
