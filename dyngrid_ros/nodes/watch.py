"""
What a node says once about its inputs: what it waits for and what it got.

A node that is fed nothing, or fed on another clock, runs on without a word:
its ``/diagnostics`` say "silent", but nobody reads them in the first hour.
:class:`InputWatch` says it in the log, once each:

- the topics the node subscribes to and publishes, as resolved (a namespace
  or a remapping shows), and a warning when the sonar topics' indices are
  out of ring order (``sonar_0, sonar_1, sonar_10, ...``: each reading would
  go to another transducer's pose);
- under ``use_sim_time``, "waiting for /clock" until the clock runs, and a
  warning when readings come in while it does not;
- a warning when the readings' stamps are far from the node's clock (a bag
  played on its own times into a node on the wall clock, or the reverse),
  naming both times and the likely cause;
- a warning when no sonar reading has come in a few seconds, naming the
  Range and sonar cloud topics there are on the graph;
- the first reading, and the first map that holds readings.

The checks run on a steady-clock timer (they must run when ``/clock`` does
not). Imports rclpy only through the node it is given.
"""

from __future__ import annotations

import datetime
import os
import time
from typing import Any, Sequence

from dyngrid_ros.core.ring import ring_order_problem, ring_sorted, span_words

__all__ = ['CHECK_PERIOD', 'InputWatch', 'NO_SONAR_AFTER', 'STAMP_FAR', 'clock_words',
           'duration_words']

#: Seconds without any sonar reading after which the node says what it sees on the graph.
NO_SONAR_AFTER = 5.0
#: Seconds between a reading's stamp and the node's clock from which they are far apart.
STAMP_FAR = 30.0
#: Seconds between two checks of the steady-clock timer.
CHECK_PERIOD = 0.5

RANGE_TYPE = 'sensor_msgs/msg/Range'
CLOUD_TYPES = ('sensor_msgs/msg/PointCloud', 'sensor_msgs/msg/PointCloud2')


def clock_words(seconds: float) -> str:
    """Say a time of a ROS clock: a date for the wall clock's, seconds for a bag's or a sim's."""
    if seconds > 1e8:
        when = datetime.datetime.fromtimestamp(seconds, datetime.timezone.utc)
        return f'{when:%Y-%m-%d %H:%M:%S} UTC ({seconds:.3f} s)'
    return f'{seconds:.3f} s'


def duration_words(seconds: float) -> str:
    """Say a length of time in the unit that reads best (``358 days``, ``2.5 h``, ``40 s``)."""
    seconds = abs(seconds)
    if seconds >= 2 * 86400:
        return f'{seconds / 86400:.0f} days'
    if seconds >= 2 * 3600:
        return f'{seconds / 3600:.1f} h'
    if seconds >= 120:
        return f'{seconds / 60:.0f} min'
    return f'{seconds:.1f} s'


def _namespace_hint(ours: Sequence[str], seen: Sequence[str]) -> str | None:
    """Give the namespace the topics seen would be ours in (``/robot1``), if there is one."""
    spaces = set()
    for name in seen:
        for own in ours:
            if name.endswith(own) and name != own:
                spaces.add(name[:-len(own)].rstrip('/') or '/')
    return spaces.pop() if len(spaces) == 1 else None


class InputWatch:
    """
    Say once what a mapper node waits for and what it got (see the module docstring).

    :param node: The rclpy node (its logger, clock, ``use_sim_time`` and graph).
    :param steady_clock: The clock of the checks' timer (steady: they must run without
        ``/clock``).
    """

    def __init__(self, node: Any, steady_clock: Any) -> None:
        self._node = node
        self._log = node.get_logger()
        self._sim_time = bool(node.get_parameter('use_sim_time').value)
        self._sonar_topics: list[str] = []
        self._sonar_type = RANGE_TYPE
        self._readings = 0
        self._subscribed_at = time.monotonic()
        self._clock_said = False
        self._clock_warned = False
        self._silence_warned = False
        self._far_warned = False
        self._first_reading = False
        self._first_map = False
        self._started = False
        self._subscriptions = ''
        self._timer = node.create_timer(CHECK_PERIOD, self._check, clock=steady_clock)

    def started(self) -> None:
        """Say the topics, and the clock waited for: after the node's own start-up line."""
        self._started = True
        self._log.info(self._subscriptions)
        self._check_ring_order()
        if self._sim_time and not self._clock_running():
            self._log.info('waiting for /clock (use_sim_time is true): no local_map until it '
                           'runs (the timers of the node run on it)')
        else:
            self._clock_said = True

    def stop(self) -> None:
        """Stop the checks: the node reads no more (a managed node deactivated)."""
        self._node.destroy_timer(self._timer)

    # -- what the node tells it ----------------------------------------------

    def subscribed(self, sonar: Sequence[Any], odometry: Any, published: Sequence[Any]) -> None:
        """Say the resolved topics of the node's subscriptions and publishers (at each change)."""
        self._sonar_topics = [s.topic_name for s in sonar]
        self._sonar_type = self._type_of(sonar)
        self._readings = 0
        self._subscribed_at = time.monotonic()
        self._silence_warned = False
        self._first_reading = False
        self._subscriptions = (
            f'subscribed to {self._sonar_words()} and {odometry.topic_name} (nav_msgs/Odometry); '
            'publishing ' + ', '.join(p.topic_name for p in published))
        if self._started:
            self._log.info(self._subscriptions)
            self._check_ring_order()

    def _check_ring_order(self) -> None:
        problem = ring_order_problem(self._sonar_topics) if len(self._sonar_topics) > 1 else None
        if problem is not None:
            self._log.warning(f'sonar_topics: {problem}; the i-th topic is taken as the i-th '
                              'transducer of sensor_x/_y/_yaw, whatever its name says')

    def _sonar_words(self) -> str:
        topics, kind = self._sonar_topics, self._sonar_type.replace('/msg/', '/')
        if len(topics) == 1:
            return f'{topics[0]} ({kind})'
        return f'{len(topics)} {kind} topics {span_words(topics, count=False)}'

    def reading(self, sensor: int, stamp: float) -> None:
        """Take note of a reading of transducer ``sensor`` stamped ``stamp`` (s), as it arrives."""
        self._readings += 1
        if not self._first_reading:
            self._first_reading = True
            topics = self._sonar_topics
            where = (topics[sensor] if len(topics) > 1
                     else f'{topics[0]}, transducer {sensor}' if topics else f'sensor {sensor}')
            self._log.info(f'first sonar reading: {where}, stamped {clock_words(stamp)}')
        if not self._far_warned:
            now = self._now()
            if now > 0.0 and abs(stamp - now) > STAMP_FAR:
                self._far_warned = True
                self._log.warning(self._far_words(stamp, now))

    def published(self, readings_applied: int) -> None:
        """Take note of a map published, holding ``readings_applied`` readings in all."""
        if readings_applied and not self._first_map:
            self._first_map = True
            self._log.info(f'first local_map with readings published ({readings_applied} '
                           'applied so far)')

    # -- the checks ------------------------------------------------------------

    def _check(self) -> None:
        waited = time.monotonic() - self._subscribed_at
        if not self._clock_said and self._clock_running():
            self._clock_said = True
            self._log.info(f'/clock is running (at {clock_words(self._now())}): publishing '
                           'local_map')
        if (not self._clock_said and not self._clock_warned and self._readings
                and waited >= NO_SONAR_AFTER):
            self._clock_warned = True
            publishers = self._node.count_publishers('/clock')
            self._log.warning(
                f'{self._readings} sonar readings came in but no /clock in '
                f'{waited:.0f} s ({publishers} publishers of /clock on the '
                'graph), and on sim time (use_sim_time) the node publishes no map without '
                'it: play the bag with `dyngrid play BAG --clock`, or start the node without '
                'use_sim_time for a live robot')
        if (not self._silence_warned and not self._readings
                and waited >= NO_SONAR_AFTER):
            self._silence_warned = True
            self._log.warning(self._silence_words(waited))

    def _silence_words(self, waited: float) -> str:
        ours = self._sonar_topics
        graph = dict(self._node.get_topic_names_and_types())
        ranges = ring_sorted(t for t, types in graph.items() if RANGE_TYPE in types)
        clouds = ring_sorted(t for t, types in graph.items()
                             if any(c in types for c in CLOUD_TYPES))
        fed = sum(1 for t in ours if self._node.count_publishers(t))
        seen = [t for t in ranges + clouds if t not in ours]
        text = (f'no sonar reading in {waited:.0f} s on {self._sonar_words()} '
                f'({fed} of {len(ours)} with a publisher)')
        if not seen:
            domain = os.environ.get('ROS_DOMAIN_ID', '0')
            return (text + ': no other Range or sonar cloud topic on the graph either: is the '
                    f'driver (or dyngrid play) running, on ROS_DOMAIN_ID {domain}?')
        text += (f'; on the graph: Range topics {span_words([t for t in ranges if t not in ours])}'
                 f', sonar clouds {span_words([t for t in clouds if t not in ours])}')
        space = _namespace_hint(ours, seen)
        if space is not None:
            return text + (f': the topics of the namespace {space}? run the node in it '
                           f'(--ros-args -r __ns:={space}) or set sonar_topics')
        return text + ': set sonar_topics (Range topics in ring order) or sonar_cloud_topic'

    def _far_words(self, stamp: float, now: float) -> str:
        gap = duration_words(stamp - now)
        side = 'before' if stamp < now else 'after'
        head = (f'sonar readings are stamped {clock_words(stamp)}, {gap} {side} the clock of '
                f'the node ({clock_words(now)}')
        if self._sim_time:
            return (head + ', /clock: use_sim_time is true): the readings are on another clock '
                    'than /clock (a live driver stamping with the wall clock, or /clock from '
                    'another source?): start the node without use_sim_time for live data, or '
                    'play the bag with `dyngrid play BAG --clock`; the map is stamped with the '
                    'readings, and forgets on /clock')
        return (head + ', the wall clock): a bag played on its own times? start the node with '
                '-p use_sim_time:=true and play it with `dyngrid play BAG --clock`; as it is, '
                'the map is stamped with the readings and forgets on the wall clock')

    # -- the node's clock --------------------------------------------------------

    def _now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    def _clock_running(self) -> bool:
        return self._node.get_clock().now().nanoseconds > 0

    @staticmethod
    def _type_of(sonar: Sequence[Any]) -> str:
        name = sonar[0].msg_type.__name__ if sonar else 'Range'
        return f'sensor_msgs/msg/{name}'
