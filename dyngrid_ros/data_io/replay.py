"""
Offline replay of a sonar log through the mapper, on bag time (no ROS graph).

The same loop serves ``dyngrid process``, ``dyngrid compare`` and the tests.
Messages are taken in the bag's order (log time, the order in which
``dyngrid play`` and ``ros2 bag play`` deliver them) and handed to a
:class:`~dyngrid_ros.core.mapper.Mapper` exactly as the node does:

- ``sensor_msgs/msg/Range`` on the i-th sonar topic: ``add_reading(Reading(i,
  header stamp, range, field_of_view, min_range, max_range))``;
- ``nav_msgs/msg/Odometry``: ``add_odometry_message(header stamp, x, y, qx, qy,
  qz, qw, clock=log time)``, as the node calls it with its clock (a bad
  quaternion, a stamp far ahead of the clock, time going back: the mapper's
  policy, one copy for both);
- a RosAria sonar cloud (``sensor_msgs/msg/PointCloud`` or ``PointCloud2``
  on :attr:`TopicPlan.cloud`, as ROS 1 Pioneer logs hold it): turned into
  one :class:`~dyngrid_ros.core.reading.Reading` per transducer by
  :func:`dyngrid_ros.data_io.rosaria_log.expand_clouds` (the same function
  ``dyngrid convert`` writes its Range messages with), then applied as above.

Timers, mirroring the node (``dyngrid_ros/nodes/mapper.py``) with ``use_sim_time:=true``:
the node creates its two timers, publishing every ``1 / publish_rate`` first
and forgetting every ``forgetting_period`` second, when it starts, before
any ``/clock`` has arrived (ROS time 0). rcl keeps a timer's phase: after the
first ``/clock`` at ``t0`` both timers fire at each multiple of their period
on the bag clock after ``t0`` (``k * period > t0``), whatever ``t0`` is. (At
``t0`` itself rcl also fires each timer once; the map is still empty then,
so the replay leaves that empty publish out. For a bag starting at a
multiple of the period, as simulated bags do, the schedule is the same as
``t0 + k * period``.) Here ``t0`` is the log time of the bag's first message
(the first ``/clock`` that ``dyngrid play --clock`` publishes). Every
deadline before a message's log time ``t`` fires before the message is
applied, a deadline equal to ``t`` after the messages logged at ``t``: the
player publishes ``/clock`` at ``t`` just before such a message, and the
executor runs the clock callback and the message's callback in one round,
the timer (now due) in the next. Deadlines fire in time order; when both
timers are due at the same instant, publishing runs before forgetting (the
executor takes ready timers in their order of creation). Deadlines are integer
nanoseconds ``k * period``, so they do not drift over long bags. The
deadlines up to the last message's time fire; nothing after it: the clock
stops there.

A published frame carries, as the node's ``local_map`` does, the stamp of the
newest applied reading in its header (:attr:`MapFrame.header_ns`) and the
timer's time as its own time (:attr:`MapFrame.stamp_ns`, the log time).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain
import time
from typing import Any, Callable, Iterable, Iterator, Sequence

from dyngrid_ros.core.clock import ClockOffset
from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import APPLIED, Mapper
from dyngrid_ros.core.odometry import yaw_from_quaternion
from dyngrid_ros.core.reading import Reading
from dyngrid_ros.core.ring import ring_sorted
from dyngrid_ros.data_io.bagio import (bag_info, BagError, FIELDS, normalize_type, ODOMETRY,
                                       read_messages)
from dyngrid_ros.data_io.rosaria import CLOUD_TYPES, CloudConverter, detect_sonar_format
from dyngrid_ros.data_io.rosaria_log import expand_clouds
import numpy as np

__all__ = ['MapFrame', 'RANGE_TYPE', 'ODOMETRY_TYPE', 'GRID_TYPE', 'ReadingFrame', 'ReplayError',
           'StageTimer', 'TruthFrame', 'TruthGrid', 'TopicPlan', 'load_messages', 'replay',
           'replay_messages', 'resolve_topic']

RANGE_TYPE = 'sensor_msgs/msg/Range'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
GRID_TYPE = 'nav_msgs/msg/OccupancyGrid'

#: The sensor index of a Range topic whose readings are told apart by frame id.
BY_FRAME = -1

#: Topic of the simulator's true occupancy (SPEC §9).
GROUND_TRUTH_TOPIC = '/ground_truth'


class ReplayError(BagError):
    """The bag cannot be replayed: a topic is missing or has the wrong type."""


@dataclass(frozen=True)
class TruthGrid:
    """
    A ground-truth occupancy grid as plain values.

    :ivar data: int8 per cell, row-major, row 0 at the lowest y: 100 occupied,
        0 free, -1 unknown (values in between are read as occupied from 50).
    :ivar yaw: Rotation of the grid in its frame (0 for an axis-aligned grid).

    """

    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int
    data: np.ndarray
    yaw: float = 0.0
    frame_id: str = ''


@dataclass(frozen=True)
class MapFrame:
    """
    One grid the mapper published, at a publish deadline on bag time.

    :ivar grid: The mapper's :class:`~dyngrid_ros.core.mapper.GridMessage` (its
        ``data`` may be a view of the mapper's buffer: copy it to keep it).
    :ivar pose: The robot's pose ``(x, y, yaw)`` from the last odometry
        message, or None before the first.
    :ivar header_ns: The header stamp the node gives this grid: the newest
        applied reading's stamp (``stamp_ns`` before the first).

    """

    stamp_ns: int
    grid: Any
    pose: tuple[float, float, float] | None
    header_ns: int


class StageTimer:
    """
    Seconds spent in each stage of a replay, added up by label (``--bench --stages``).

    The replay times its own calls with it: ``read bag`` (reading and
    deserialising), ``readings`` (the cone and the rule's update of every
    reading), ``odometry + scroll``, ``publish``, ``forgetting``; the caller
    adds its own (``dyngrid process``: ``write bag``). Each timed call costs a
    few hundred nanoseconds more.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def timed(self, label: str, function: Callable[..., Any]) -> Callable[..., Any]:
        """Give ``function`` with its time added to ``label``."""
        seconds, clock = self.seconds, time.perf_counter
        seconds.setdefault(label, 0.0)

        def call(*args: Any, **kwargs: Any) -> Any:
            start = clock()
            try:
                return function(*args, **kwargs)
            finally:
                seconds[label] += clock() - start
        return call

    def timed_items(self, label: str, items: Iterable[Any]) -> Iterator[Any]:
        """Give ``items`` with the time of getting each added to ``label``."""
        seconds, clock = self.seconds, time.perf_counter
        seconds.setdefault(label, 0.0)
        items = iter(items)
        while True:
            start = clock()
            try:
                item = next(items)
            except StopIteration:
                seconds[label] += clock() - start
                return
            seconds[label] += clock() - start
            yield item


def _publish(occupancy: Callable[[], Any], stamp_ns: int, newest_ns: int | None,
             pose: tuple[float, float, float] | None) -> MapFrame:
    # As the node: centred on the latest odometry, stamped with the newest reading.
    return MapFrame(stamp_ns, occupancy(), pose, stamp_ns if newest_ns is None else newest_ns)


@dataclass(frozen=True)
class ReadingFrame:
    """
    One sonar reading as the mapper got it (yielded with ``readings=True``).

    :ivar stamp_ns: The reading's header stamp.
    :ivar sensor_pose: The transducer's pose ``(x, y, yaw)`` in the map frame at
        the stamp, or None where the odometry cannot place it.

    """

    stamp_ns: int
    sensor: int
    range_: float
    min_range: float
    max_range: float
    sensor_pose: tuple[float, float, float] | None
    outcome: str


@dataclass(frozen=True)
class TruthFrame:
    """One ``/ground_truth`` message of the bag, with the robot's pose at that time."""

    stamp_ns: int
    grid: TruthGrid
    pose: tuple[float, float, float] | None


def resolve_topic(name: str, namespace: str = '/') -> str:
    """Resolve a node's relative topic name (``sonar_0``) to the bag's (``/sonar_0``)."""
    if name.startswith('/'):
        return name
    namespace = '/' + namespace.strip('/')
    return (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def truth_grid(msg: Any) -> TruthGrid:
    """Convert a deserialised ``nav_msgs/msg/OccupancyGrid`` to a :class:`TruthGrid`."""
    info = msg.info
    q = info.origin.orientation
    data = np.asarray(msg.data, dtype=np.int8).reshape(-1)
    width, height = int(info.width), int(info.height)
    if data.size != width * height:
        raise ReplayError(
            f'ground truth grid has {data.size} cells, expected {width}x{height}')
    return TruthGrid(float(info.origin.position.x), float(info.origin.position.y),
                     float(info.resolution), width, height, data,
                     yaw_from_quaternion(q.x, q.y, q.z, q.w), str(msg.header.frame_id))


@dataclass(frozen=True)
class TopicPlan:
    """
    Which bag topics feed the mapper, resolved from a config.

    :ivar sonars: Bag topic name -> sensor index.
    :ivar odom: Bag topic of the odometry.
    :ivar truth: Bag topic of the ground truth, or None to ignore it.
    :ivar cloud: Bag topic of a RosAria sonar cloud (PointCloud or
        PointCloud2) to read instead of the sonar topics, or None; its
        readings go to the mapper as if they came on the sonar topics.
    :ivar converter: The :class:`~dyngrid_ros.data_io.rosaria.CloudConverter` of the
        cloud (its ``stats`` count what became of the points).
    :ivar frames: Frame id -> sensor index, for one Range topic of the whole
        ring (its sensor in :attr:`sonars` is :data:`BY_FRAME`), or None.

    """

    sonars: dict[str, int]
    odom: str
    truth: str | None
    cloud: str | None = None
    converter: CloudConverter | None = None
    frames: dict[str, int] | None = None

    @classmethod
    def from_config(cls, config: MapperConfig, *, namespace: str = '/',
                    truth: str | None = GROUND_TRUTH_TOPIC, cloud: str | None = None,
                    converter: CloudConverter | None = None) -> TopicPlan:
        """
        Resolve the config's topics; with ``cloud``, read the sonar from that cloud topic.

        ``converter`` defaults to one for the config's ring, with the Pioneer's
        5 m maximum range and the config's field of view (else 30°).
        """
        sonars = {resolve_topic(t, namespace): i for i, t in enumerate(config.sonar_topics)}
        frames = None
        if config.sonar_frames:
            sonars = {resolve_topic(config.sonar_topics[0], namespace): BY_FRAME}
            frames = {f: i for i, f in enumerate(config.sonar_frames)}
        if cloud is not None:
            cloud = resolve_topic(cloud, namespace)
            if converter is None:
                fov = config.sonar.field_of_view
                converter = (CloudConverter(config.sensors, field_of_view=fov) if fov
                             else CloudConverter(config.sensors))
        return cls(sonars, resolve_topic(config.odom_topic, namespace), truth, cloud,
                   converter if cloud is not None else None, frames)

    def for_bag(self, topic_types: dict[str, str], *, sonar_format: str = 'auto',
                cloud: str, config: MapperConfig, converter: CloudConverter | None = None,
                odom_fallback: str | None = None) -> TopicPlan:
        """
        Give the plan to read a bag whose sonar may come as a RosAria cloud.

        ``sonar_format`` ``range`` keeps this plan, ``pointcloud`` reads
        ``cloud``, ``auto`` reads ``cloud`` when the bag has none of the sonar
        topics and carries a cloud there. When the cloud is read and the bag
        lacks :attr:`odom` but has ``odom_fallback`` (RosAria's
        ``/RosAria/pose``), the odometry comes from there.

        :raises BagError: for a cloud topic missing or of the wrong type (one line).
        """
        fmt = sonar_format
        if fmt == 'auto' and resolve_topic(cloud) not in topic_types:
            fmt = 'range'
        fmt = detect_sonar_format(topic_types, cloud_topic=cloud, range_topics=list(self.sonars),
                                  requested=fmt)
        if fmt == 'range':
            return self
        odom = self.odom
        if odom not in topic_types and odom_fallback and odom_fallback in topic_types:
            odom = odom_fallback
        plan = TopicPlan.from_config(config, truth=self.truth, cloud=cloud, converter=converter)
        return TopicPlan(self.sonars, odom, self.truth, plan.cloud, plan.converter, self.frames)

    @property
    def topics(self) -> list[str]:
        """Every topic the replay reads."""
        names = ([self.cloud] if self.cloud else list(self.sonars)) + [self.odom]
        return names + ([self.truth] if self.truth else [])

    def expected_type(self, topic: str) -> str | None:
        if topic in self.sonars:
            return RANGE_TYPE
        if topic == self.cloud:
            return ' or '.join(CLOUD_TYPES)
        if topic == self.odom:
            return ODOMETRY_TYPE
        if topic == self.truth:
            return GRID_TYPE
        return None

    def check(self, topic_types: dict[str, str], counts: dict[str, int] | None = None
              ) -> None:
        """
        Check a bag's topics against the plan before replaying it.

        :param topic_types: Topic -> message type, as the bag declares them.
        :param counts: Topic -> message count, if known.
        :raises ReplayError: naming the missing topics or the wrong types.
        """
        counts = counts or {}
        for topic, kind in sorted(topic_types.items()):
            want = self.expected_type(topic)
            if topic == self.cloud:
                if kind not in CLOUD_TYPES:
                    raise ReplayError(f'topic {topic} has type {kind}, expected {want}')
            elif want is not None and kind != want and not (self.cloud and topic in self.sonars):
                raise ReplayError(f'topic {topic} has type {kind}, expected {want}')
        # Which topics it has, so that a bag of another robot's names says them.
        has = f'its topics: {", ".join(ring_sorted(topic_types)) or "none"}'
        if self.cloud:
            if self.cloud not in topic_types or counts.get(self.cloud, 1) == 0:
                raise ReplayError(f'no sonar messages: topic {self.cloud} is not in the bag '
                                  f'({has})')
        elif not [t for t in self.sonars if t in topic_types and counts.get(t, 1) > 0]:
            raise ReplayError(
                f'no sonar messages: none of the {len(self.sonars)} sonar topics '
                f'({_span(list(self.sonars))}) is in the bag ({has}; use --sonar-topics)')
        if self.odom not in topic_types or counts.get(self.odom, 1) == 0:
            raise ReplayError(f'no odometry messages: topic {self.odom} is not in the bag '
                              f'({has}; use --odom-topic)')


def _span(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else f'{names[0]} ... {names[-1]}'


def _open(path: Any, plan: TopicPlan, info: dict[str, Any] | None = None) -> Any:
    """Check the bag's topics against ``plan`` and open it (or read an open Bag)."""
    info = info if info is not None else bag_info(path)
    topics = info['topics']
    plan.check({t: normalize_type(v['type']) for t, v in topics.items()},
               {t: v['count'] for t, v in topics.items()})
    if plan.cloud:
        optional = {plan.cloud: normalize_type(topics[plan.cloud]['type'])}
    else:
        optional = {t: RANGE_TYPE for t in plan.sonars}
    if plan.truth:
        optional[plan.truth] = GRID_TYPE
    # Ranges and odometry come as the few fields the mapper takes, read from the
    # bytes (see replay_messages); a ring told apart by frame id reads its Range
    # messages whole (the frame id is not among the fields).
    fields = {ODOMETRY: FIELDS[ODOMETRY]} if plan.frames else FIELDS
    return read_messages(path, {plan.odom: ODOMETRY_TYPE}, optional=optional, fields=fields)


def range_reading(sensor: int, msg: Any) -> Reading:
    """Give a ``sensor_msgs/msg/Range`` of sensor ``sensor`` as the mapper's :class:`Reading`."""
    return Reading(sensor, _stamp_ns(msg.header), float(msg.range), float(msg.field_of_view),
                   float(msg.min_range), float(msg.max_range))


def _odometry_fields(msg: Any) -> tuple[int, float, float, float, float, float, float]:
    # As bagio.odometry_fields reads them from the bytes.
    p = msg.pose.pose
    q = p.orientation
    return (_stamp_ns(msg.header), float(p.position.x), float(p.position.y), float(q.x),
            float(q.y), float(q.z), float(q.w))


def load_messages(path: Any, plan: TopicPlan) -> list[tuple[str, int, Any]]:
    """
    Read the plan's topics of a bag into memory (to replay it with several rules).

    :raises BagError: for a bad bag, :class:`ReplayError` for missing topics or
        wrong types.
    """
    with _open(path, plan) as messages:
        return list(_expanded(messages, plan))


def _expanded(messages: Iterable[tuple[str, int, Any]], plan: TopicPlan
              ) -> Iterable[tuple[str, int, Any]]:
    """Turn the plan's clouds (if any) into Range readings, in the stream."""
    if not plan.cloud:
        return messages
    return expand_clouds(messages, plan.cloud, plan.converter, list(plan.sonars),
                         as_fields=True)


def replay(path: Any, config: MapperConfig, *, plan: TopicPlan | None = None,
           progress: Callable[[int], None] | None = None,
           mapper: Mapper | None = None, info: dict[str, Any] | None = None,
           readings: bool = False, timer: StageTimer | None = None,
           clock: ClockOffset | None = None,
           ) -> Iterator[MapFrame | TruthFrame | ReadingFrame]:
    """
    Replay the bag at ``path`` (or an open :class:`~.data_io.bagio.Bag`) through a mapper.

    Yields a :class:`MapFrame` for every publish and a :class:`TruthFrame`
    for every ground-truth message, in time order, and with ``readings`` a
    :class:`ReadingFrame` for every sonar reading. ``info`` is the bag's
    :func:`~dyngrid_ros.data_io.bagio.bag_info`, if already known; ``timer`` a
    :class:`StageTimer` to time the stages with (see :func:`replay_messages`).

    :raises BagError: for a bad bag (:class:`ReplayError`, a subclass, for
        missing topics or topics of the wrong type).
    """
    plan = plan or TopicPlan.from_config(config)
    with _open(path, plan, info) as messages:
        yield from replay_messages(messages, config, plan=plan, progress=progress,
                                   mapper=mapper, readings=readings, timer=timer, clock=clock)


#: The most odometry messages looked at ahead to settle a clock offset.
SETTLE_LOOKAHEAD = 50


def _settle_clock(messages: Iterable[tuple[str, int, Any]], odom_topic: str,
                  clock: ClockOffset) -> Iterator[tuple[str, int, Any]]:
    """Settle ``clock`` on the first odometry messages, then give the stream whole."""
    # The messages looked at, then the rest as they come: chained, not yielded
    # one by one by a generator in between (every message of the bag passes).
    messages = iter(messages)
    ahead: list[tuple[str, int, Any]] = []
    seen = 0
    for item in messages:
        ahead.append(item)
        topic, log_ns, msg = item
        if topic != odom_topic:
            continue
        if msg.__class__ is tuple:                          # bagio.odometry_fields
            stamp_ns = msg[0]
        elif hasattr(msg, 'header'):
            stamp_ns = _stamp_ns(msg.header)
        else:
            continue
        seen += 1
        clock.observe(stamp_ns * 1e-9, log_ns * 1e-9)
        if clock.settled or seen >= SETTLE_LOOKAHEAD:
            break
    return chain(ahead, messages)


def _unknown_frame(mapper: Mapper, topic: str, frame: str, frames: dict[str, int]) -> None:
    # Counted as unknown_frame (not a reading of the ring); said the first time.
    mapper.counts['unknown_frame'] += 1
    if mapper.counts['unknown_frame'] == 1:
        mapper.on_warning(f"{topic}: a reading of frame {frame!r}, not one of the ring's "
                          f'{len(frames)} --sonar-frames ({", ".join(list(frames)[:3])}, ...): '
                          'counted as unknown_frame and left out (said once)')


class _Timers:
    """
    The node's publish and forgetting timers on bag time.

    Both fire at every whole multiple of their period after the first message's
    time; when both are due at once, publish runs first.
    """

    def __init__(self, first_ns: int, publish_ns: int, forget_ns: int) -> None:
        self.publish_ns, self.forget_ns = publish_ns, forget_ns
        self.next_publish = (first_ns // publish_ns + 1) * publish_ns
        self.next_forget = (first_ns // forget_ns + 1) * forget_ns
        self.next_ns = min(self.next_publish, self.next_forget)

    def due(self, until_ns: int, *, inclusive: bool) -> Iterator[int | None]:
        """Yield the deadlines before ``until_ns`` (or at it): publish times, None to forget."""
        while self.next_ns < until_ns or (inclusive and self.next_ns == until_ns):
            if self.next_publish <= self.next_forget:
                yield self.next_publish
                self.next_publish += self.publish_ns
            else:
                yield None
                self.next_forget += self.forget_ns
            self.next_ns = min(self.next_publish, self.next_forget)


def replay_messages(messages: Iterable[tuple[str, int, Any]], config: MapperConfig, *,
                    plan: TopicPlan | None = None,
                    progress: Callable[[int], None] | None = None,
                    mapper: Mapper | None = None, readings: bool = False,
                    timer: StageTimer | None = None, clock: ClockOffset | None = None,
                    ) -> Iterator[MapFrame | TruthFrame | ReadingFrame]:
    """
    Replay ``(topic, log_time_ns, msg)`` tuples in their order; see the module docstring.

    ``msg`` is a message, or for a range or odometry what
    :func:`~dyngrid_ros.data_io.bagio.range_fields` or
    :func:`~dyngrid_ros.data_io.bagio.odometry_fields` read from its bytes, or
    on the cloud topic a
    :class:`~dyngrid_ros.core.reading.Reading` (a cloud read already, as
    :func:`load_messages` gives them).

    :param progress: Called with the log time of every 1000th message.
    :param mapper: The mapper to feed (a new one from ``config`` by default);
        after the generator is exhausted it holds the final state and counts.
    :param readings: Also yield a :class:`ReadingFrame` after every sonar
        reading (for the echo test).
    :param timer: Time the stages with this :class:`StageTimer`.
    :param clock: How the odometry's stamps are checked against the log time
        (a :class:`~dyngrid_ros.core.clock.ClockOffset`, ``auto`` by default);
        one not settled yet is settled on the first odometry messages before
        any is applied, so a steady offset holds from the first message on.
    :raises ReplayError: if a topic carries the wrong message type, or when
        the log has no odometry or no sonar message at all
        (:class:`~dyngrid_ros.data_io.rosaria.CloudError` for a cloud that cannot be
        read or a log of clouds that does not fit the ring).
    """
    plan = plan or TopicPlan.from_config(config)
    mapper = mapper if mapper is not None else Mapper(config)
    clock = clock if clock is not None else ClockOffset(source=plan.odom,
                                                        receiver="the bag's time")
    if not clock.settled:
        messages = _settle_clock(messages, plan.odom, clock)
    add_reading, add_odometry = mapper.add_reading, mapper.add_odometry_message
    occupancy, forget = mapper.occupancy, mapper.forget
    if timer is not None:
        messages = timer.timed_items('read bag', messages)
        add_reading = timer.timed('readings', add_reading)
        add_odometry = timer.timed('odometry + scroll', add_odometry)
        occupancy = timer.timed('publish', occupancy)
        forget = timer.timed('forgetting', forget)
    messages = _expanded(messages, plan)
    sonars = plan.sonars
    frames = plan.frames or {}
    odom_topic = plan.odom
    truth_topic = plan.truth
    forget_ns = int(round(config.forgetting_period * 1e9))
    publish_ns = int(round(1e9 / config.publish_rate))
    checked: set[str] = set()
    timers: _Timers | None = None
    pose: tuple[float, float, float] | None = None
    newest: int | None = None
    n_range = n_odom = 0
    count = 0
    last_ns = 0
    applied = frozenset(APPLIED)
    for topic, log_ns, msg in messages:
        if topic not in checked:
            want = plan.expected_type(topic)
            if want is None:
                continue
            kind = getattr(msg, '__msgtype__', want)
            if kind != want:
                raise ReplayError(f'topic {topic} has type {kind}, expected {want}')
            checked.add(topic)
        if timers is None:
            timers = _Timers(log_ns, publish_ns, forget_ns)
        # Fire every timer deadline before this message's time, in order.
        if timers.next_ns < log_ns:
            for deadline in timers.due(log_ns, inclusive=False):
                if deadline is None:
                    forget()
                else:
                    yield _publish(occupancy, deadline, newest, pose)
        last_ns = log_ns
        sensor = sonars.get(topic)
        if sensor is not None or msg.__class__ is Reading:
            if msg.__class__ is tuple:                      # bagio.range_fields
                reading = Reading(sensor, *msg)
            elif msg.__class__ is Reading:
                reading = msg
            else:
                if sensor == BY_FRAME:
                    sensor = frames.get(msg.header.frame_id)
                    if sensor is None:
                        _unknown_frame(mapper, topic, msg.header.frame_id, frames)
                        continue
                reading = range_reading(sensor, msg)
            outcome = add_reading(reading)
            stamp = reading.stamp_ns
            if outcome in applied and (newest is None or stamp > newest):
                newest = stamp
            if readings:
                sensor = reading.sensor
                yield ReadingFrame(stamp, sensor, float(reading.range_),
                                   float(reading.min_range), float(reading.max_range),
                                   mapper.sensor_pose(stamp * 1e-9, sensor), outcome)
            n_range += 1
        elif topic == odom_topic:
            if msg.__class__ is not tuple:
                msg = _odometry_fields(msg)
            stamp, x, y, qx, qy, qz, qw = msg
            if add_odometry(stamp * 1e-9, x, y, qx, qy, qz, qw,
                            clock=clock.clock(log_ns * 1e-9)) is None:
                pose = mapper.pose
            n_odom += 1
        elif topic == truth_topic:
            yield TruthFrame(log_ns, truth_grid(msg), pose)
        count += 1
        if progress is not None and count % 1000 == 0:
            progress(log_ns)
    # The clock stops at the last message: the deadlines up to it still fire.
    for deadline in (timers.due(last_ns, inclusive=True) if timers is not None else ()):
        if deadline is None:
            forget()
        else:
            yield _publish(occupancy, deadline, newest, pose)
    if n_odom == 0:
        raise ReplayError(f'no odometry messages on {odom_topic}')
    if n_range == 0:
        raise ReplayError(
            f'no sonar messages on any of the {len(sonars)} sonar topics ({_span(list(sonars))})')
