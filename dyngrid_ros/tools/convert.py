"""
``dyngrid convert``: turn a sonar log (ROS 1 bag or rosbag2) into the node's input bag.

Reads the sonar as RosAria publishes it, one ``sensor_msgs/PointCloud`` (or
``PointCloud2``) per ring cycle on ``--cloud-topic``, or as Range topics,
and the odometry (``nav_msgs/Odometry`` on ``--odom-topic``), and writes an
MCAP rosbag2 directory with ``/sonar_0`` ... ``/sonar_15``
(``sensor_msgs/msg/Range``, one message per transducer with a reading, field
of view from ``--fov``, ``+inf`` for no echo as REP 117 wants) and ``/odom``,
at the input's log times, so ``dyngrid play`` or ``ros2 bag play`` can feed
the mapper node from a real log. The readings are exactly those ``dyngrid
process`` maps from the same log (:mod:`dyngrid_ros.data_io.rosaria` makes both).

The output is complete or absent: it is written under a temporary name and
renamed at the end; an error or Ctrl-C leaves nothing behind.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any, Sequence

from dyngrid_ros.core.ring import (PIONEER_16, PIONEER_FOV, PIONEER_MAX_RANGE, PIONEER_MIN_RANGE,
                                   SensorPose)
from dyngrid_ros.data_io.bagio import (bag_info, BagError, BagWriter, normalize_topic,
                                       normalize_type, ODOMETRY, RANGE)
from dyngrid_ros.data_io.robots import check_one_robot, in_namespace
from dyngrid_ros.data_io.rosaria import (AXIS_TOLERANCE, CloudConverter, DEFAULT_CLOUD_TOPIC,
                                         DEFAULT_ODOM_TOPIC, DEFAULT_REPEAT_REFRESH,
                                         DEFAULT_REPEATS, range_topic_names, SONAR_FORMATS)
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
from dyngrid_ros.tools import argtypes
from dyngrid_ros.tools.process import add_cloud_topic_argument, add_repeat_arguments

__all__ = ['ODOM_OUT', 'convert', 'register', 'run']

#: The odometry topic of the output, as the node subscribes it.
ODOM_OUT = '/odom'


def convert(bag: str | os.PathLike[str], out: str | os.PathLike[str], *,
            sonar_topic: str = DEFAULT_CLOUD_TOPIC, odom_topic: str = DEFAULT_ODOM_TOPIC,
            sonar_format: str = 'auto', ring: Sequence[SensorPose] = PIONEER_16,
            field_of_view: float = PIONEER_FOV, max_range: float = PIONEER_MAX_RANGE,
            min_range: float = PIONEER_MIN_RANGE, tolerance: float = AXIS_TOLERANCE,
            repeats: str = DEFAULT_REPEATS, repeat_refresh: float = DEFAULT_REPEAT_REFRESH,
            range_topics: Sequence[str] | None = None, namespace: str = '',
            overwrite: bool = False) -> dict[str, Any]:
    """
    Convert ``bag`` into ``out`` (see the module docstring).

    :param repeats: What becomes of a cloud's repeated value (``apply``, ``drop``,
        ``refresh``; :mod:`dyngrid_ros.data_io.rosaria`), ``repeat_refresh`` its seconds.
    :param range_topics: The input's Range topics for ``sonar_format='range'``
        (``/sonar_0`` ... by default), in ring order.
    :returns: ``{'out', 'sonar_format', 'messages': {topic: count},
        'clouds': CloudStats.as_dict() or None, 'summary': one line}``.
    :raises BagError: for a bad input (missing, corrupt, missing topics, wrong
        types, a log that does not fit the ring) or an existing output.
    :raises ValueError: for a bad option.
    """
    converter = CloudConverter(ring, max_range=max_range, min_range=min_range,
                               field_of_view=field_of_view, tolerance=tolerance,
                               repeats=repeats, repeat_refresh=repeat_refresh)
    n = len(converter.ring)
    outputs = range_topic_names(n)
    inputs = [in_namespace(t, namespace) for t in (range_topics or outputs)]
    if len(inputs) != n:
        raise ValueError(f'{len(inputs)} range topics given for a ring of {n} transducers')
    odom = in_namespace(odom_topic, namespace)
    sonar_topic = in_namespace(sonar_topic, namespace)
    if not namespace.strip('/'):
        types = {t: normalize_type(v['type']) for t, v in bag_info(bag)['topics'].items()}
        check_one_robot(str(bag), types, [*outputs, *inputs, odom, sonar_topic,
                                          DEFAULT_CLOUD_TOPIC, DEFAULT_ODOM_TOPIC], namespace)
    settings = {'source': str(bag), 'sonar_topic': normalize_topic(sonar_topic),
                'odom_topic': odom, 'sonar_format': sonar_format,
                'field_of_view': converter.field_of_view, 'min_range': converter.min_range,
                'max_range': converter.max_range,
                'tolerance_deg': math.degrees(converter.tolerance), 'transducers': n,
                'repeats': repeats, 'repeat_refresh': repeat_refresh}
    with read_sonar_log(bag, range_topics=outputs if sonar_format != 'range' else inputs,
                        odom_topic=odom, cloud_topic=sonar_topic, sonar_format=sonar_format,
                        converter=converter) as log:
        settings['sonar_format'] = log.sonar_format
        rename = dict(zip(inputs if log.sonar_format == 'range' else outputs, outputs))
        rename[odom] = ODOM_OUT
        with BagWriter(out, overwrite=overwrite,
                       custom_data={'dyngrid.convert': json.dumps(settings)}) as writer:
            for topic in outputs:
                writer.add_topic(topic, RANGE)
            writer.add_topic(ODOM_OUT, ODOMETRY)
            for topic, log_ns, msg in log.messages:
                writer.write(rename[topic], log_ns, msg)
            if sum(writer.counts[t] for t in outputs) == 0:
                raise BagError(f'no sonar readings in {bag}: nothing to write')
            counts = dict(writer.counts)
    clouds = log.converter.stats if log.converter is not None else None
    readings = sum(counts[t] for t in outputs)
    what = (f'{clouds.summary()}' if clouds is not None
            else f'{readings} Range readings copied')
    summary = (f'{out}: {readings} readings on {n} sonar topics, {counts[ODOM_OUT]} '
               f'odometry ({log.sonar_format} input: {what})')
    return {'out': str(out), 'sonar_format': log.sonar_format, 'messages': counts,
            'clouds': None if clouds is None else clouds.as_dict(), 'summary': summary}


def _ring(args: argparse.Namespace) -> tuple[SensorPose, ...]:
    if not args.params_file and not args.param:
        return PIONEER_16
    from dyngrid_ros.tools.process import build_config
    return build_config(params=args.param, params_file=args.params_file).sensors


def register(subparsers: Any) -> None:
    doc = __doc__.split('\n\n')
    parser = subparsers.add_parser(
        'convert', help='turn a RosAria sonar log (ROS 1 bag) into a rosbag2 of Range topics',
        description=doc[0].strip('\n') + ' ' + ' '.join(doc[1].split()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='input ROS 1 bag (.bag) or rosbag2 directory')
    parser.add_argument('--out', required=True, metavar='OUTBAG',
                        help='output rosbag2 directory (MCAP) with /sonar_<i> and /odom')
    add_cloud_topic_argument(parser)
    parser.add_argument('--odom-topic', default=DEFAULT_ODOM_TOPIC, metavar='TOPIC',
                        help=f'the odometry topic (default {DEFAULT_ODOM_TOPIC})')
    parser.add_argument('--sonar-format', choices=SONAR_FORMATS, default='auto',
                        help='how the sonar arrives: pointcloud (PointCloud/PointCloud2 on '
                             '--cloud-topic), range (Range topics, --sonar-topics) or auto '
                             '(Range topics if present, else the cloud; default)')
    parser.add_argument('--sonar-topics', nargs='+', metavar='TOPIC',
                        help='the input Range topics for --sonar-format range, in ring order '
                             '(default /sonar_0 ... /sonar_15)')
    parser.add_argument('--range-topics', dest='sonar_topics', nargs='+', help=argparse.SUPPRESS)
    argtypes.add_any_order_argument(parser)
    parser.add_argument('--fov', type=float, default=PIONEER_FOV, metavar='RAD',
                        help=f'field of view written into the Range messages (default '
                             f'{PIONEER_FOV:.4f} = 30 deg, a Pioneer 3; 0.2618 = 15 deg for a '
                             f'Pioneer 2)')
    parser.add_argument('--max-range', type=float, default=PIONEER_MAX_RANGE, metavar='M',
                        help='the driver\'s maximum range: a point at it is "no echo" '
                             f'(+inf) (default {PIONEER_MAX_RANGE:g})')
    parser.add_argument('--min-range', type=float, default=PIONEER_MIN_RANGE, metavar='M',
                        help=f'min_range of the Range messages (default {PIONEER_MIN_RANGE:g})')
    parser.add_argument('--axis-tolerance', type=float,
                        default=math.degrees(AXIS_TOLERANCE), metavar='DEG',
                        help="largest angle between a point and its transducer's axis "
                             f'(default {math.degrees(AXIS_TOLERANCE):g} deg: half the 20 deg '
                             'between neighbouring transducers)')
    parser.add_argument('--tolerance', dest='axis_tolerance', type=float, help=argparse.SUPPRESS)
    add_repeat_arguments(parser)
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='the robot to convert in a log of several: its topics (cloud, '
                             'odometry, Range topics) are looked up under NS, e.g. --namespace '
                             '/PIONIER1 reads /PIONIER1/RosAria/sonar (default: the root; a log '
                             'of several robots is refused without it)')
    parser.add_argument('--params-file', metavar='FILE',
                        help='a ros__parameters YAML whose sensor_x/sensor_y/sensor_yaw give '
                             'the ring (default the Pioneer 3-DX ring)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a node parameter for the ring, e.g. sensor_yaw=[...] '
                             '(repeatable)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an existing output (only once the new one is complete)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    argtypes.check_ring_order(args.sonar_topics, args.any_order)
    try:
        summary = convert(args.bag, args.out, sonar_topic=args.cloud_topic,
                          odom_topic=args.odom_topic, sonar_format=args.sonar_format,
                          ring=_ring(args), field_of_view=args.fov, max_range=args.max_range,
                          min_range=args.min_range, tolerance=math.radians(args.axis_tolerance),
                          repeats=args.cloud_repeats, repeat_refresh=args.repeat_refresh,
                          range_topics=args.sonar_topics, namespace=args.namespace,
                          overwrite=args.overwrite)
    except (BagError, ValueError) as error:
        print(f'dyngrid convert: error: {error}', file=sys.stderr)
        return 1 if isinstance(error, BagError) else 2
    print(summary['summary'])
    return 0
