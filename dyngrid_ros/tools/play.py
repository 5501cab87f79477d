"""
``dyngrid play``: publish a bag's messages live, with their timing and ``/clock``.

A stand-in for ``ros2 bag play`` where rosbag2 is not installed. The bag's
serialised (CDR) messages are published unchanged on their topics, each at
its log time scaled by ``--rate``. QoS: occupancy grids reliable and transient
local (depth 1, as a map server), every other topic the sensor-data profile
(best effort, keep last 5, as the mapper subscribes). With ``--clock``,
``rosgraph_msgs/msg/Clock`` goes out on ``/clock`` at ``--clock-rate`` Hz of
bag time (at every multiple of its period) and just before every message with
that message's log time, so a node with ``use_sim_time:=true`` sees the bag's
clock: its timers fire on bag time exactly as ``dyngrid process`` fires them.

A ROS 1 bag plays too (its messages converted to ROS 2 CDR). RosAria's sonar
cloud (``/RosAria/sonar``) plays as it is, for a node with
``sonar_cloud_topic``; with ``--to-range`` it is turned into
``/sonar_0`` ... ``/sonar_15`` Range messages and the odometry goes out on
``/odom``, exactly what ``dyngrid convert`` would write, for a node in its
default configuration. Topics whose message types are not installed here (a
driver's own messages, dynamic_reconfigure) are skipped and named in one line;
naming one with ``--topics`` is an error.

Before the first message the player waits (``--wait`` seconds at most) for
the subscribers of its topics to be matched, then publishes the first clock
and gives the node a moment (``--settle``) to start its clocked timers.
rclpy is imported only when the command runs.
"""

from __future__ import annotations

import argparse
from contextlib import contextmanager
import importlib
import sys
import time
from typing import Any, Iterator, Sequence

from dyngrid_ros.data_io.bagio import (bag_info, BagError, normalize_topic, normalize_type,
                                       ODOMETRY, RANGE, read_messages, TYPESTORE)
from dyngrid_ros.data_io.robots import check_one_robot, in_namespace
from dyngrid_ros.data_io.rosaria import (CloudConverter, DEFAULT_CLOUD_TOPIC, DEFAULT_ODOM_TOPIC,
                                         DEFAULT_REPEAT_REFRESH, DEFAULT_REPEATS,
                                         range_topic_names)
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
from dyngrid_ros.nodes.domain import check_domain_id
from dyngrid_ros.tools.process import add_cloud_topic_argument, add_repeat_arguments

__all__ = ['message_class', 'play', 'register', 'run']

GRID_TYPES = ('nav_msgs/msg/OccupancyGrid', 'map_msgs/msg/OccupancyGridUpdate')


def message_class(msgtype: str) -> Any:
    """Import the rclpy message class of ``pkg/msg/Name``."""
    pkg, _, name = normalize_type(msgtype).partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise BagError(f'message type {msgtype} is not installed here') from None


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'play', help='publish a bag live with its timing (and /clock), like ros2 bag play',
        description=' '.join(__doc__.split('\n\n')[1].split()))
    parser.add_argument('bag', help='rosbag2 directory (MCAP or sqlite3) or ROS 1 bag')
    parser.add_argument('--rate', type=float, default=1.0, metavar='X',
                        help='speed factor (default 1.0; 2 plays twice as fast)')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock (rosgraph_msgs/Clock) from the bag time')
    parser.add_argument('--clock-rate', type=float, default=100.0, metavar='HZ',
                        help='clock messages per second of bag time (default 100)')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='only these topics (default: all)')
    parser.add_argument('--wait', type=float, default=3.0, metavar='S',
                        help='wait up to S seconds for subscribers before starting '
                             '(default 3)')
    parser.add_argument('--settle', type=float, default=0.3, metavar='S',
                        help='pause after the first clock, before the first message '
                             '(default 0.3)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar (drawn only on a terminal) and no summary at '
                             'the end')
    parser.add_argument('--to-range', action='store_true',
                        help='turn a RosAria sonar cloud into /sonar_<i> Range messages and '
                             'publish the odometry on /odom (as dyngrid convert writes them)')
    add_cloud_topic_argument(parser, when='with --to-range: ')
    parser.add_argument('--odom-topic', default=DEFAULT_ODOM_TOPIC, metavar='TOPIC',
                        help=f'with --to-range: the odometry topic (default '
                             f'{DEFAULT_ODOM_TOPIC})')
    add_repeat_arguments(parser)
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='one robot of a log of several: with --to-range its cloud and '
                             'odometry are looked up under NS (a log of several robots is '
                             'refused without it); else only the topics under NS are played')
    parser.set_defaults(func=run)


def _robot_topics(args: argparse.Namespace) -> tuple[str, str, Sequence[str] | None]:
    """Give the cloud and odometry topics and the topics to play for ``--namespace``."""
    ns = args.namespace.strip('/')
    if not ns and not args.to_range:
        return args.cloud_topic, args.odom_topic, args.topics
    types = {t: normalize_type(v['type']) for t, v in bag_info(args.bag)['topics'].items()}
    if args.to_range:
        check_one_robot(args.bag, types, [args.cloud_topic, args.odom_topic, DEFAULT_CLOUD_TOPIC,
                                          DEFAULT_ODOM_TOPIC], ns)
        return in_namespace(args.cloud_topic, ns), in_namespace(args.odom_topic, ns), args.topics
    mine = [t for t in types if t.startswith(f'/{ns}/')]
    if not mine:
        raise BagError(f'bag {args.bag} has no topic under /{ns} (--namespace)')
    return args.cloud_topic, args.odom_topic, args.topics or mine


def _select(bag: str, topics: Sequence[str] | None) -> dict[str, str]:
    """Return the topics to play (all the bag's when ``topics`` is empty) with their types."""
    info = bag_info(bag)
    available = {t: normalize_type(v['type']) for t, v in info['topics'].items()}
    if info['message_count'] == 0:
        raise BagError(f'bag {bag} is empty (no messages)')
    if not topics:
        return available
    chosen = {}
    for topic in topics:
        name = normalize_topic(topic)
        if name not in available:
            raise BagError(f'bag {bag} has no topic {name} (topics: {", ".join(available)})')
        chosen[name] = available[name]
    return chosen


#: Topics ``--to-range`` publishes, with their types.
RANGE_OUT = {**{t: RANGE for t in range_topic_names(16)}, '/odom': ODOMETRY}


def _select_converted(bag: str, cloud_topic: str, odom_topic: str, repeats: str,
                      repeat_refresh: float) -> dict[str, str]:
    """Check that ``bag`` has the cloud and the odometry; return the topics published."""
    with _converted(bag, cloud_topic, odom_topic, repeats, repeat_refresh):
        pass
    return dict(RANGE_OUT)


@contextmanager
def _converted(bag: str, cloud_topic: str, odom_topic: str, repeats: str,
               repeat_refresh: float) -> Iterator[Iterator[tuple]]:
    """Messages as ``dyngrid convert`` writes them, serialised: (topic, ns, type, cdr)."""
    odom = normalize_topic(odom_topic)
    try:
        converter = CloudConverter(repeats=repeats, repeat_refresh=repeat_refresh)
    except ValueError as error:
        raise BagError(str(error)) from None
    with read_sonar_log(bag, range_topics=range_topic_names(16), odom_topic=odom,
                        cloud_topic=cloud_topic, sonar_format='pointcloud',
                        converter=converter) as log:
        def serialised() -> Iterator[tuple]:
            for topic, log_ns, msg in log.messages:
                out = '/odom' if topic == odom else topic
                kind = RANGE_OUT[out]
                yield out, log_ns, kind, bytes(TYPESTORE.serialize_cdr(msg, kind))
        yield serialised()


def play(bag: str, *, rate: float = 1.0, clock: bool = False, clock_rate: float = 100.0,
         loop: bool = False, topics: Sequence[str] | None = None, wait: float = 3.0,
         settle: float = 0.3, node: Any = None, to_range: bool = False,
         cloud_topic: str = DEFAULT_CLOUD_TOPIC, odom_topic: str = DEFAULT_ODOM_TOPIC,
         repeats: str = DEFAULT_REPEATS,
         repeat_refresh: float = DEFAULT_REPEAT_REFRESH,
         progress: bool = False) -> dict[str, int]:
    """
    Play ``bag`` (see the module docstring); needs rclpy initialised.

    :param node: The rclpy node to publish from (a new ``dyngrid_play`` when None).
    :param to_range: Publish a RosAria cloud (``cloud_topic``) as Range topics and
        ``odom_topic`` as ``/odom`` (``topics`` is ignored then), its repeated
        values treated as ``repeats`` says (:mod:`dyngrid_ros.data_io.rosaria`).
    :param progress: Show the position in the bag as a progress bar on stderr
        (tqdm; only when stderr is a terminal).
    :returns: Messages published per topic (and ``/clock``). Topics whose
        message types are not installed here are left out (and named on
        stderr), unless named in ``topics``.
    :raises BagError: for a bad bag, or a type not installed of a topic in
        ``topics``.
    """
    from rclpy.node import Node
    from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                           ReliabilityPolicy)
    from rosgraph_msgs.msg import Clock

    if not rate > 0:
        raise BagError(f'--rate {rate} is not allowed: expected a number > 0')
    if not clock_rate > 0:
        raise BagError(f'--clock-rate {clock_rate} is not allowed: expected a number > 0')
    selected = (_select_converted(bag, cloud_topic, odom_topic, repeats, repeat_refresh)
                if to_range
                else _select(bag, topics))
    classes = _message_classes(bag, selected, every=to_range or bool(topics))
    selected = {topic: selected[topic] for topic in classes}
    own = node is None
    node = node or Node('dyngrid_play')
    grid_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publishers = {}
    try:
        for topic, msgtype in selected.items():
            qos = grid_qos if msgtype in GRID_TYPES else qos_profile_sensor_data
            publishers[topic] = node.create_publisher(classes[topic], topic, qos)
        clock_pub = node.create_publisher(Clock, '/clock', 10) if clock else None
        _wait_for_subscribers(list(publishers.values()) + ([clock_pub] if clock_pub else []),
                              wait)
        counts = dict.fromkeys(publishers, 0)
        counts['/clock'] = 0
        period = int(round(1e9 / clock_rate))
        source = ((lambda: _converted(bag, cloud_topic, odom_topic, repeats, repeat_refresh))
                  if to_range
                  else (lambda: read_messages(bag, selected, raw=True)))
        with _progress_bar(bag, progress) as bar:
            while True:
                _play_once(source, publishers, clock_pub, rate, period, settle, counts, bar)
                if not loop:
                    break
                bar.reset()
        return counts
    finally:
        if own:
            node.destroy_node()


def _message_classes(bag: str, selected: dict[str, str], *, every: bool) -> dict[str, Any]:
    """
    Import the message class of each selected topic's type.

    A real log carries types that are not installed here (a driver's own
    messages, dynamic_reconfigure): unless ``every`` topic is wanted (named
    with ``--topics``, or ``--to-range``), those topics are left out and named
    in one line on stderr.

    :raises BagError: for a wanted topic whose type is not installed, or when
        no topic can be published.
    """
    classes, skipped = {}, []
    for topic, msgtype in selected.items():
        try:
            classes[topic] = message_class(msgtype)
        except BagError as error:
            if every:
                raise BagError(f'topic {topic}: {error}') from None
            skipped.append(f'{topic} ({msgtype})')
    if not classes:
        raise BagError(f'bag {bag}: no topic can be published here, the message types are '
                       f'not installed: {", ".join(skipped)}')
    if skipped:
        print(f'dyngrid play: skipping {len(skipped)} of {len(selected)} topics, their message '
              f'types are not installed here: {", ".join(skipped)}', file=sys.stderr)
    return classes


def _wait_for_subscribers(publishers: list[Any], wait: float) -> None:
    deadline = time.monotonic() + max(wait, 0.0)
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in publishers):
            # Matching is seen from the publisher first; give the other side a moment.
            time.sleep(0.2)
            return
        time.sleep(0.05)


def _publish_clock(pub: Any, stamp_ns: int) -> None:
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    pub.publish(msg)


@contextmanager
def _progress_bar(bag: str, enabled: bool) -> Iterator[Any]:
    """Give a tqdm bar of the bag's seconds (one that draws nothing unless ``enabled``)."""
    from tqdm import tqdm
    info = bag_info(bag) if enabled else {'duration': 0.0}
    # disable=None: drawn only when stderr is a terminal, not into a log or a pipe.
    with tqdm(total=round(info['duration'], 1), unit='s', desc='playing',
              disable=None if enabled else True, file=sys.stderr, dynamic_ncols=True,
              bar_format='{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s of bag '
                         '[{elapsed}<{remaining}]') as bar:
        yield bar


def _play_once(source: Any, publishers: dict[str, Any], clock_pub: Any,
               rate: float, period: int, settle: float, counts: dict[str, int],
               bar: Any) -> None:
    wall0 = t0 = None
    last_clock = -1
    with source() as messages:
        for topic, log_ns, _msgtype, data in messages:
            if t0 is None:
                t0 = log_ns
                if clock_pub is not None:
                    _publish_clock(clock_pub, t0)
                    counts['/clock'] += 1
                    last_clock = t0
                    time.sleep(max(settle, 0.0))
                wall0 = time.monotonic()
            if clock_pub is not None:
                # Clock ticks at the multiples of the period up to this message.
                tick = (last_clock // period + 1) * period
                while tick < log_ns:
                    _sleep_until(wall0 + (tick - t0) * 1e-9 / rate)
                    _publish_clock(clock_pub, tick)
                    counts['/clock'] += 1
                    last_clock = tick
                    tick += period
            _sleep_until(wall0 + (log_ns - t0) * 1e-9 / rate)
            if clock_pub is not None and log_ns > last_clock:
                _publish_clock(clock_pub, log_ns)
                counts['/clock'] += 1
                last_clock = log_ns
            publishers[topic].publish(data)
            counts[topic] += 1
            position = round((log_ns - t0) * 1e-9, 1)
            if position > bar.n:
                bar.update(position - bar.n)


def _sleep_until(wall: float) -> None:
    delay = wall - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def run(args: argparse.Namespace) -> int:
    check_domain_id()
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException
    except ImportError as error:
        print(f'dyngrid play: error: rclpy is not available ({error})', file=sys.stderr)
        return 1
    rclpy.init()
    try:
        cloud_topic, odom_topic, topics = _robot_topics(args)
        counts = play(args.bag, rate=args.rate, clock=args.clock, clock_rate=args.clock_rate,
                      loop=args.loop, topics=topics, wait=args.wait, settle=args.settle,
                      to_range=args.to_range, cloud_topic=cloud_topic,
                      odom_topic=odom_topic, repeats=args.cloud_repeats,
                      repeat_refresh=args.repeat_refresh, progress=not args.quiet)
    except BagError as error:
        print(f'dyngrid play: error: {error}', file=sys.stderr)
        return 1
    except ExternalShutdownException:
        return 0
    finally:
        rclpy.try_shutdown()
    if not args.quiet:
        total = sum(n for t, n in counts.items() if t != '/clock')
        print(f'{args.bag}: published {total} messages on {len(counts) - 1} topics'
              + (f' and {counts["/clock"]} clock ticks' if args.clock else ''))
    return 0
