"""
RosAria logs: bags whose sonar is a cloud, read as the Range messages the mapper takes.

:func:`expand_clouds` turns a bag's message stream into the one the mapper
reads from Range topics: the same function serves ``dyngrid convert`` (which
writes its output) and the replay of ``dyngrid process`` (which feeds it to
the mapper), so both give identical readings. :func:`read_sonar_log` opens a
bag whose sonar comes either way. The clouds themselves are converted by
:class:`~dyngrid_ros.data_io.rosaria.CloudConverter`, which the node uses live; this
module is the bags' side (rosbags, through :mod:`dyngrid_ros.data_io.bagio`).
"""

from __future__ import annotations

from contextlib import contextmanager
import os
from typing import Any, Iterable, Iterator, Mapping, NamedTuple, Sequence

from dyngrid_ros.core.reading import Reading
from dyngrid_ros.core.ring import ring_sorted
from dyngrid_ros.data_io.bagio import (bag_info, BagError, normalize_topic, normalize_type,
                                       ODOMETRY, RANGE, range_msg, read_messages)
from dyngrid_ros.data_io.rosaria import (CloudConverter, CloudError, DEFAULT_CLOUD_TOPIC,
                                         detect_sonar_format)

__all__ = ['SonarLog', 'expand_clouds', 'range_messages', 'read_sonar_log']


def range_messages(converter: CloudConverter, msg: Any) -> list[tuple[int, Any]]:
    """
    Convert a cloud message into ``(transducer, sensor_msgs/msg/Range)`` pairs.

    The Range messages carry the cloud's header stamp, frame ``sonar_<i>``
    and the values of :meth:`CloudConverter.range_readings
    <dyngrid_ros.data_io.rosaria.CloudConverter.range_readings>` (``+inf`` for no echo).
    """
    return [(r.sensor, range_msg(r.stamp_ns, f'sonar_{r.sensor}', r.range_, r.field_of_view,
                                 r.min_range, r.max_range))
            for r in converter.range_readings(msg)]


def expand_clouds(messages: Iterable[tuple[str, int, Any]], cloud_topic: str,
                  converter: CloudConverter, range_topics: Sequence[str], *,
                  check: bool = True, as_fields: bool = False
                  ) -> Iterator[tuple[str, int, Any]]:
    """
    Replace every cloud on ``cloud_topic`` by its Range messages.

    Yields ``(topic, log_time_ns, msg)`` in the input's order: other messages
    unchanged, each cloud as one Range message per usable transducer, in ring
    order, on ``range_topics[i]``, at the cloud's log time (an MCAP bag
    written from this stream reads back in this order: rosbags and rosbag2
    keep the write order of messages logged at the same time). A cloud that
    yields nothing (wrong size, no usable point) leaves no trace.

    :param check: Call :meth:`CloudStats.check` at the end.
    :param as_fields: Give each reading as the
        :class:`~dyngrid_ros.core.reading.Reading` the mapper takes, on
        ``cloud_topic`` (the replay's path), not as a message on the range topics.
    :raises CloudError: for an unreadable cloud, or (``check``) a log that does
        not fit the ring.
    """
    cloud_topic = normalize_topic(cloud_topic)
    if len(range_topics) != len(converter.ring):
        raise ValueError(f'{len(range_topics)} range topics for a ring of '
                         f'{len(converter.ring)} transducers')
    topics = [normalize_topic(t) for t in range_topics]
    for topic, log_ns, msg in messages:
        if topic != cloud_topic or msg.__class__ is Reading:      # read already
            yield topic, log_ns, msg
            continue
        try:
            if as_fields:
                for reading in converter.range_readings(msg):
                    yield cloud_topic, log_ns, reading
                continue
            pairs = range_messages(converter, msg)
        except CloudError as error:
            raise CloudError(f'{cloud_topic} at t={log_ns * 1e-9:.3f} s: {error}') from None
        for sensor, rmsg in pairs:
            yield topics[sensor], log_ns, rmsg
    if check:
        converter.stats.check(cloud_topic, len(converter.ring))


class SonarLog(NamedTuple):
    """
    An open sonar log, as :func:`read_sonar_log` yields it.

    :ivar sonar_format: ``'range'`` or ``'pointcloud'`` (as detected).
    :ivar messages: ``(topic, log_time_ns, msg)``, clouds already turned into
        Range messages on the range topics.
    :ivar converter: The converter (its ``stats``), None for Range input.

    """

    sonar_format: str
    messages: Iterator[tuple[str, int, Any]]
    converter: CloudConverter | None


@contextmanager
def read_sonar_log(path: str | os.PathLike[str], *, range_topics: Sequence[str],
                   odom_topic: str, cloud_topic: str = DEFAULT_CLOUD_TOPIC,
                   sonar_format: str = 'auto', converter: CloudConverter | None = None,
                   optional: Mapping[str, str] | None = None,
                   check: bool = True) -> Iterator[SonarLog]:
    """
    Open a bag whose sonar comes as Range topics or as a RosAria cloud.

    With Range input the ``range_topics`` present are read as they are; with
    a cloud, its Range messages go out on ``range_topics`` (one per
    transducer of the converter's ring). Odometry (``nav_msgs/Odometry`` on
    ``odom_topic``) is required; ``optional`` topics (e.g. the ground truth)
    are read when present. Messages keep their order and log times.

    :param converter: For cloud input (a default Pioneer one when None).
    :raises BagError: for a bad bag, missing topics or wrong types
        (:class:`CloudError` for a bad cloud or a log that does not fit the ring).
    """
    info = bag_info(path)
    if info['message_count'] == 0:
        raise BagError(f'bag {path} is empty (no messages)')
    types = {t: normalize_type(v['type']) for t, v in info['topics'].items()}
    fmt = detect_sonar_format(types, cloud_topic=cloud_topic, range_topics=range_topics,
                              requested=sonar_format)
    odom = normalize_topic(odom_topic)
    if odom not in types:
        have = ', '.join(ring_sorted(types)) or 'none'
        raise BagError(f'bag {path} has no odometry topic {odom} (topics: {have}; use '
                       f'--odom-topic)')
    extra = dict(optional or {})
    if fmt == 'pointcloud':
        converter = converter or CloudConverter()
        if len(range_topics) != len(converter.ring):
            raise ValueError(f'{len(range_topics)} range topics for a ring of '
                             f'{len(converter.ring)} transducers')
        cloud = normalize_topic(cloud_topic)
        required = {odom: ODOMETRY, cloud: types[cloud]}
    else:
        converter = None
        cloud = ''
        required = {odom: ODOMETRY}
        extra.update({t: RANGE for t in range_topics})
        if not any(normalize_topic(t) in types for t in range_topics):
            first = normalize_topic(range_topics[0]) if range_topics else '/sonar_0'
            raise BagError(f'bag {path} has none of the {len(range_topics)} Range topics '
                           f'({first} ...)')
    with read_messages(path, required, optional=extra) as messages:
        if converter is not None:
            stream = expand_clouds(messages, cloud, converter, range_topics, check=check)
        else:
            stream = messages
        yield SonarLog(fmt, stream, converter)
