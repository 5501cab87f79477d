"""
``dyngrid process``: replay a sonar bag through the mapper offline, on bag time.

Writes ``/local_map`` (nav_msgs/msg/OccupancyGrid at ``publish_rate``) to an
MCAP rosbag2 directory, and optionally the metrics (JSON: the scene metrics
against the ground truth where the bag has it, else the path metrics:
obstacles shown under the robot, occupied among known cells) and a picture
(PNG: the final map beside the ground truth; GIF: the whole run). The sonar
comes as Range topics or, in ROS 1 Pioneer logs, as RosAria's sonar cloud
(``--sonar-format``, ``--cloud-topic``; detected from the bag by default). Every output
is complete or absent: the bag is written under a temporary name and renamed
at the end, the metrics and picture are renamed into place only after it; an
error or Ctrl-C leaves nothing behind.
"""

from __future__ import annotations

import argparse
from contextlib import ExitStack, suppress
from dataclasses import replace
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable, Sequence

from dyngrid_ros.core.clock import CLOCK_MODES, ClockOffset
from dyngrid_ros.core.config import load_params_file, MapperConfig
from dyngrid_ros.core.mapper import ODOM_FUTURE_LIMIT
from dyngrid_ros.core.params import ParamError, RCLPY_PARAMETERS
from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.bagio import (Bag, BagError, BagWriter, normalize_topic, normalize_type,
                                       OCCUPANCY_GRID, occupancy_grid_msg, open_bag)
from dyngrid_ros.data_io.robots import check_one_robot, in_namespace, robot_namespaces
from dyngrid_ros.data_io.rosaria import (AXIS_TOLERANCE, CLOUD_NODE_PARAMETERS, CloudOptions,
                                         DEFAULT_CLOUD_TOPIC, DEFAULT_ODOM_TOPIC,
                                         DEFAULT_REPEAT_REFRESH, DEFAULT_REPEATS, REPEAT_POLICIES,
                                         SONAR_FORMATS)
from dyngrid_ros.evaluation.echo import EchoMetrics
from dyngrid_ros.tools import argtypes
import yaml

__all__ = ['MAP_TOPIC', 'build_config', 'make_output_directory', 'parse_param', 'process',
           'register', 'run']

#: The output topic, as the node publishes it (in the root namespace).
MAP_TOPIC = '/local_map'
#: RosAria's other sonar topic (the same ring as a PointCloud2).
CLOUD2_TOPIC = '/RosAria/sonar_pointcloud2'
#: The most frames a GIF of a whole run gets.
MAX_GIF_FRAMES = 300


def parse_param(text: str) -> tuple[str, Any]:
    """Parse ``NAME=VALUE`` (the value read as YAML: ``12``, ``0.1``, ``true``, ``[1, 2]``)."""
    name, sep, value = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise ParamError(f'--param {text!r} is not NAME=VALUE (e.g. majority.memory=12)')
    try:
        parsed = yaml.safe_load(value) if value.strip() else ''
    except yaml.YAMLError:
        parsed = value
    if isinstance(parsed, (dict, type(None))):
        parsed = value
    return name, parsed


#: What the tools take instead of the node's sonar cloud parameters.
CLOUD_OPTIONS = {'sonar_cloud_topic': 'the option --cloud-topic gives it',
                 'sonar_cloud_type': 'the bag gives it',
                 'sonar_max_range': 'the option --max-range gives it',
                 'sonar_cloud_tolerance': 'the option --axis-tolerance gives it (in degrees)',
                 'sonar_cloud_repeats': 'the option --cloud-repeats gives it',
                 'sonar_cloud_repeat_refresh': 'the option --repeat-refresh gives it'}


def _node_only(values: dict[str, Any], where: str) -> dict[str, Any]:
    """Leave out what only the node has: rclpy's own, and the cloud's at their defaults."""
    out = {}
    for name, value in values.items():
        if name in RCLPY_PARAMETERS or name.startswith('qos_overrides.'):
            continue
        if name in CLOUD_NODE_PARAMETERS:
            if value == CLOUD_NODE_PARAMETERS[name][1]:
                continue
            raise ParamError(f'{name}={value!r} ({where}) is a parameter of the node only: '
                             f'here {CLOUD_OPTIONS[name]}')
        out[name] = value
    return out


def build_config(*, rule: str | None = None, params: Sequence[str] = (),
                 params_file: str | None = None, sonar_topics: Sequence[str] | None = None,
                 odom_topic: str | None = None,
                 sonar_frames: Sequence[str] | None = None) -> MapperConfig:
    """
    Build the mapper's configuration the way the node does.

    Order of precedence: ``--params-file`` < ``--param`` < ``--rule`` and the
    topic options.

    :raises ParamError: naming a bad parameter.
    """
    values: dict[str, Any] = {}
    if params_file:
        values.update(_node_only(load_params_file(params_file), params_file))
    for text in params:
        name, value = parse_param(text)
        values.update(_node_only({name: value}, '--param'))
    if rule is not None:
        values['rule'] = rule
    if sonar_topics:
        values['sonar_topics'] = list(sonar_topics)
    if odom_topic:
        values['odom_topic'] = odom_topic
    if sonar_frames:
        values['sonar_frames'] = list(sonar_frames)
    return MapperConfig.from_parameters(values)


def add_config_arguments(parser: argparse.ArgumentParser, *, with_rule: bool = True) -> None:
    """Add the options that configure the mapper (shared by ``process`` and ``compare``)."""
    if with_rule:
        parser.add_argument('--rule', choices=list(RULES), default=None,
                            help="cell update rule, or nav2 (nav2 RangeSensorLayer's model, "
                                 'ported: a baseline) (default: from --params-file, else '
                                 'differential)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a node parameter, e.g. majority.memory=12 or resolution=0.1 '
                             "(repeatable; names as in the package's config/pioneer16.yaml, "
                             'listed by mapper --help)')
    parser.add_argument('--params-file', metavar='FILE',
                        help='a ros__parameters YAML file, as for the node')
    parser.add_argument('--sonar-topics', nargs='+', metavar='TOPIC',
                        help='the sensor_msgs/Range topics in ring order (default sonar_0 ... '
                             'sonar_15)')
    argtypes.add_any_order_argument(parser)
    parser.add_argument('--sonar-frames', nargs='+', metavar='FRAME',
                        help='one Range topic for the whole ring (--sonar-topics TOPIC), each '
                             "reading told by its header.frame_id: the ring's frame ids in "
                             'ring order (a reading of another frame is counted and said once)')
    parser.add_argument('--odom-topic', metavar='TOPIC', help='the odometry topic (odom)')
    parser.add_argument('--truth-topic', default='/ground_truth', metavar='TOPIC',
                        help='the ground-truth grid topic for metrics (default /ground_truth)')
    add_robot_arguments(parser)
    group = parser.add_argument_group(
        'RosAria sonar clouds (ROS 1 Pioneer logs)',
        'One sensor_msgs/PointCloud (or PointCloud2) per ring cycle, one point per '
        "transducer in ring order, or p2os's p2os_msgs/SonarArray (its ranges in ring order; "
        'see dyngrid_ros/data_io/rosaria.py); the odometry falls back '
        'to '
        f'{DEFAULT_ODOM_TOPIC} when the bag lacks --odom-topic.')
    group.add_argument('--sonar-format', choices=SONAR_FORMATS, default='auto',
                       help='range (the sonar topics), pointcloud (--cloud-topic) or auto '
                            '(the sonar topics if present, else the cloud; default)')
    add_cloud_topic_argument(group)
    group.add_argument('--max-range', type=float, default=5.0, metavar='M',
                       help='the driver\'s maximum range: a point at it is "no echo" (default 5)')
    group.add_argument('--axis-tolerance', type=float, default=math.degrees(AXIS_TOLERANCE),
                       metavar='DEG', help="largest angle of a point off its transducer's "
                                           'axis (default 10)')
    add_repeat_arguments(group)


def add_robot_arguments(parser: Any) -> None:
    """Add ``--namespace`` and ``--clock`` (which robot of a log, and how its clock is read)."""
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='the robot to map in a log of several: every topic read (sonar, '
                             "cloud, odometry, RosAria's pose) is looked up under NS, e.g. "
                             '--namespace /PIONIER1 reads /PIONIER1/RosAria/sonar (default: '
                             'the root; a log of several robots is refused without it)')
    parser.add_argument('--clock', choices=CLOCK_MODES, default=CLOCK_MODES[0],
                        help="how odometry header stamps are checked against the bag's time: "
                             'auto (a steady offset, a robot whose clock is set apart, is '
                             'said once and mapped on the stamps; a jump is refused), header '
                             '(no check), receive (stamps more than '
                             f"{ODOM_FUTURE_LIMIT:g} s after the bag's time are refused) "
                             '(default auto)')


def add_cloud_topic_argument(parser: Any, *, when: str = '') -> None:
    """Add ``--cloud-topic`` (the RosAria cloud; ``--sonar-topic``, its old name, still works)."""
    parser.add_argument('--cloud-topic', dest='cloud_topic', default=DEFAULT_CLOUD_TOPIC,
                        metavar='TOPIC',
                        help=f'{when}the sonar cloud topic (default {DEFAULT_CLOUD_TOPIC})')
    parser.add_argument('--sonar-topic', dest='cloud_topic', help=argparse.SUPPRESS)


def add_repeat_arguments(parser: Any) -> None:
    """Add ``--cloud-repeats`` and ``--repeat-refresh`` (what becomes of a repeated value)."""
    parser.add_argument('--cloud-repeats', choices=REPEAT_POLICIES, default=DEFAULT_REPEATS,
                        help="a repeat (a value equal to the same transducer's in the cloud "
                             'before: RosAria repeats the last range until the transducer '
                             'fires again) is a new reading (apply), no reading (drop), or '
                             'applied only once the value is --repeat-refresh seconds old '
                             f'(refresh) (default {DEFAULT_REPEATS})')
    parser.add_argument('--repeat-refresh', type=_seconds, default=DEFAULT_REPEAT_REFRESH,
                        metavar='S', help='with --cloud-repeats refresh: seconds after which a '
                                          f'repeated value is applied again (default '
                                          f'{DEFAULT_REPEAT_REFRESH:g})')


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'{text} is not allowed: expected seconds > 0')
    return value


def cloud_options(args: argparse.Namespace) -> CloudOptions:
    """Give the :class:`~dyngrid_ros.data_io.rosaria.CloudOptions` of the parsed arguments."""
    # RosAria's odometry topic stands in only when --odom-topic was not given.
    fallback = DEFAULT_ODOM_TOPIC if getattr(args, 'odom_topic', None) is None else ''
    return CloudOptions(sonar_format=args.sonar_format, cloud_topic=args.cloud_topic,
                        odom_fallback=fallback, max_range=args.max_range,
                        tolerance=math.radians(args.axis_tolerance),
                        repeats=args.cloud_repeats, repeat_refresh=args.repeat_refresh,
                        namespace=getattr(args, 'namespace', ''),
                        clock=getattr(args, 'clock', CLOCK_MODES[0]))


def sonar_plan(config: MapperConfig, info: dict[str, Any], *, truth: str | None = None,
               sonar: CloudOptions | None = None) -> Any:
    """
    Give the replay's topic plan for a bag: its sonar topics, or its RosAria cloud.

    :raises BagError: naming missing topics or wrong types (before anything is read).
    """
    from dyngrid_ros.data_io.replay import ReplayError, TopicPlan
    sonar = sonar or CloudOptions()
    types = {t: normalize_type(v['type']) for t, v in info['topics'].items()}
    counts = {t: v['count'] for t, v in info['topics'].items()}
    ns = sonar.namespace.strip('/')
    names = [*config.sonar_topics, config.odom_topic, sonar.cloud_topic, DEFAULT_CLOUD_TOPIC,
             CLOUD2_TOPIC, DEFAULT_ODOM_TOPIC]
    check_one_robot(info['path'], types, names, ns)
    plan = TopicPlan.from_config(config, truth=truth)
    cloud, fallback = sonar.cloud_topic, sonar.odom_fallback
    if ns:
        plan = replace(plan, sonars={in_namespace(t, ns): i for t, i in plan.sonars.items()},
                       odom=in_namespace(plan.odom, ns))
        cloud = in_namespace(cloud, ns)
        fallback = fallback and in_namespace(fallback, ns)
    try:
        if sonar.sonar_format != 'range':
            plan = plan.for_bag(types, sonar_format=sonar.sonar_format, cloud=cloud,
                                config=config, odom_fallback=fallback,
                                converter=sonar.converter(config.sensors,
                                                          config.sonar.field_of_view))
        plan.check(types, counts)
    except ReplayError as error:
        found = [] if ns else robot_namespaces(types, names)
        if found:
            raise ReplayError(f'{error}; the bag has a robot under {found[0]}: use '
                              f'--namespace {found[0]}') from None
        raise
    return plan


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'process', help='replay a sonar bag through the mapper offline',
        description=__doc__.split('\n\n')[0].strip('\n') + ' ' + ' '.join(
            __doc__.split('\n\n')[1].split()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='input rosbag2 directory (MCAP or sqlite3) or ROS 1 bag')
    add_config_arguments(parser)
    parser.add_argument('--out', metavar='OUTBAG',
                        help='output rosbag2 directory (MCAP) with /local_map (needed '
                             'unless --metrics, --render or --bench is given)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace existing outputs (only once the new ones are complete)')
    parser.add_argument('--metrics', metavar='FILE.json',
                        help='write the metrics: the scene metrics against the ground-truth '
                             'topic, or for a bag without it (a real log) the path metrics')
    parser.add_argument('--render', metavar='FILE.png|FILE.gif',
                        help='the final map beside the ground truth (.png) or the whole '
                             'run (.gif)')
    parser.add_argument('--gif-interval', type=argtypes.positive_up_to(3600.0, 'seconds'),
                        default=0.5, metavar='S',
                        help='seconds of bag time between GIF frames (default 0.5; longer '
                             f'on long bags, at most {MAX_GIF_FRAMES} frames)')
    parser.add_argument('--bench', action='store_true',
                        help='measure instead: process the bag with --rule (default every '
                             'rule) into a scratch directory, against only reading and '
                             'deserialising it with rosbags; print the figures')
    parser.add_argument('--json', action='store_true', help='with --bench: print JSON')
    parser.add_argument('--stages', action='store_true',
                        help='with --bench: one more run per rule with a timer on each stage '
                             '(reading, cone model, rule update, publishing, writing, ...)')
    parser.add_argument('--repeat', type=int, default=3, metavar='N',
                        help='with --bench: runs of each measurement, the shortest counts '
                             '(default 3)')
    parser.set_defaults(func=run)


def read_time(bag: str | os.PathLike[str], topics: Sequence[str] | None = None) -> float:
    """Seconds to read and deserialise the bag's messages (``topics``, or all) with rosbags."""
    from rosbags.highlevel import AnyReader
    from dyngrid_ros.data_io.bagio import TYPESTORE
    start = time.perf_counter()
    with AnyReader([Path(bag)], default_typestore=TYPESTORE) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection, _, rawdata in reader.messages(connections=connections):
            reader.deserialize(rawdata, connection.msgtype)
    return time.perf_counter() - start


def benchmark(bag: str | os.PathLike[str], rules: Sequence[str], *, params: Sequence[str] = (),
              params_file: str | None = None, sonar_topics: Sequence[str] | None = None,
              odom_topic: str | None = None, repeat: int = 3,
              stages: bool = False) -> dict[str, Any]:
    """
    Time ``dyngrid process`` on ``bag`` for each rule against reading the bag alone.

    Every figure is the shortest of ``repeat`` runs in this one process. ``read_s``
    opens the bag and reads and deserialises, with rosbags, the topics that the
    replay reads (sonars and odometry); ``read_all_topics_s`` the same for every
    topic of the bag (the ground truth too), the issue's "read the same bag".
    ``process_s`` is the whole of :func:`process` (open, check, read, map,
    write the MCAP output) for one rule, as ``dyngrid process`` runs it. The
    targets (:data:`TARGETS`): ``realtime_factor`` (bag seconds per wall
    second) at least 200, ``read_ratio`` (``process_s / read_all_topics_s``)
    at most 2; ``read_ratio_replayed`` divides by ``read_s`` instead, the
    stricter figure. With ``stages``, one more run per rule times each stage
    with a :class:`~dyngrid_ros.data_io.replay.StageTimer` (``stages``: label ->
    seconds, ``other`` the rest).
    """
    import shutil
    import tempfile
    from dyngrid_ros.data_io.replay import StageTimer, TopicPlan

    repeat = max(1, int(repeat))
    with open_bag(bag) as source:
        info = source.info()
    results: dict[str, Any] = {'bag': str(bag), 'duration_s': info['duration'],
                               'messages': info['message_count'], 'repeat': repeat,
                               'rules': {}}
    base = build_config(rule=rules[0], params=params, params_file=params_file,
                        sonar_topics=sonar_topics, odom_topic=odom_topic)
    plan = TopicPlan.from_config(base, truth=None)
    read_time(bag, plan.topics)  # warm the file cache and the typestore
    results['read_s'] = min(read_time(bag, plan.topics) for _ in range(repeat))
    results['read_all_topics_s'] = min(read_time(bag) for _ in range(repeat))
    scratch = Path(tempfile.mkdtemp(prefix='dyngrid-bench-'))
    try:
        for rule in rules:
            config = build_config(rule=rule, params=params, params_file=params_file,
                                  sonar_topics=sonar_topics, odom_topic=odom_topic)
            times = []
            for _ in range(repeat):
                start = time.perf_counter()
                summary = process(bag, config, scratch / rule)
                times.append(time.perf_counter() - start)
                shutil.rmtree(scratch / rule, ignore_errors=True)
            elapsed = min(times)
            if stages:
                timer = StageTimer()
                start = time.perf_counter()
                process(bag, config, scratch / rule, timer=timer)
                total = time.perf_counter() - start
                shutil.rmtree(scratch / rule, ignore_errors=True)
                totals = dict(timer.seconds, other=total - sum(timer.seconds.values()),
                              total=total)
            results['rules'][rule] = {
                'process_s': elapsed, 'process_runs_s': times, 'maps': summary['frames'],
                'realtime_factor': info['duration'] / elapsed if elapsed else None,
                'read_ratio': (elapsed / results['read_all_topics_s']
                               if results['read_all_topics_s'] else None),
                'read_ratio_replayed': elapsed / results['read_s'] if results['read_s'] else None}
            if stages:
                results['rules'][rule]['stages'] = totals
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return results


#: What ``--bench`` holds each rule to: (figure, comparison, value).
TARGETS = (('realtime_factor', '>=', 200.0), ('read_ratio', '<=', 2.0))


def _print_stages(results: dict[str, Any]) -> None:
    rules = [r for r, v in results['rules'].items() if 'stages' in v]
    if not rules:
        return
    labels = list(results['rules'][rules[0]]['stages'])
    print('\nwhere the time goes (s; one more run each, with timers)')
    print(f'{"stage":18s}' + ''.join(f'{r:>14s}' for r in rules))
    for label in labels:
        print(f'{label:18s}' + ''.join(
            f'{results["rules"][r]["stages"][label]:14.2f}' for r in rules))


def _print_bench(results: dict[str, Any]) -> None:
    print(f'{results["bag"]}: {results["duration_s"]:.0f} s of log, {results["messages"]} '
          f'messages; reading + deserialising with rosbags: the whole bag '
          f'{results["read_all_topics_s"]:.2f} s, only the replayed topics '
          f'{results["read_s"]:.2f} s (shortest of {results["repeat"]} runs, as below)')
    print(f'{"rule":14s} {"process s":>9s} {"x real time":>11s} {"x read (bag)":>12s} '
          f'{"x read (replayed)":>17s}  targets: >= 200x real time, <= 2x read time')
    for rule, r in results['rules'].items():
        ok = all(r[key] >= value if op == '>=' else r[key] <= value
                 for key, op, value in TARGETS)
        print(f'{rule:14s} {r["process_s"]:9.2f} {r["realtime_factor"]:11.0f} '
              f'{r["read_ratio"]:12.2f} {r["read_ratio_replayed"]:17.2f}  '
              f'{"ok" if ok else "MISSED"}')


class _Progress:
    """The position in the bag as a tqdm bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, start_ns: int, end_ns: int, stream: Any = None) -> None:
        from tqdm import tqdm
        self.start, self.span = start_ns, max(end_ns - start_ns, 1)
        # disable=None: drawn only on a terminal, not into a log or a pipe.
        self._bar = tqdm(total=round(self.span * 1e-9, 1), unit='s', desc='mapping',
                         disable=None, file=stream or sys.stderr, dynamic_ncols=True,
                         bar_format='{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s '
                                    'of bag [{elapsed}<{remaining}]')
        self.enabled = not self._bar.disable

    def __call__(self, now_ns: int) -> None:
        position = round(min(max(now_ns - self.start, 0), self.span) * 1e-9, 1)
        if self.enabled and position > self._bar.n:
            self._bar.update(position - self._bar.n)

    def close(self) -> None:
        if self.enabled:
            self._bar.update(self._bar.total - self._bar.n)
        self._bar.close()


def _check_output(path: str | None, suffixes: Sequence[str], what: str,
                  overwrite: bool) -> Path | None:
    if path is None:
        return None
    target = Path(path)
    if target.suffix.lower() not in suffixes:
        raise BagError(f'{what} {path} must end in {" or ".join(suffixes)}')
    if target.exists() and not overwrite:
        raise BagError(f'output {path} exists already (use --overwrite)')
    make_output_directory(what, path)
    return target


def make_output_directory(option: str, path: str | os.PathLike[str]) -> None:
    """
    Make the directory of an output file now, as :class:`BagWriter` makes a bag's.

    Now, not when the file is written after the whole run.

    :raises BagError: naming ``option`` and ``path`` if it cannot be made.
    """
    parent = Path(path).absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BagError(f'{option} {path}: cannot create its directory {parent}: '
                       f'{error.strerror or error}') from None


def process(bag: str | os.PathLike[str] | Bag, config: MapperConfig,
            out: str | os.PathLike[str] | None, *, metrics: str | os.PathLike[str] | None = None,
            render: str | os.PathLike[str] | None = None, overwrite: bool = False,
            truth_topic: str | None = '/ground_truth', gif_interval: float = 0.5,
            progress: Callable[[int], None] | None = None,
            sonar: CloudOptions | None = None, timer: Any = None) -> dict[str, Any]:
    """
    Replay ``bag`` (a path, or a :class:`~.data_io.bagio.Bag` open already) into ``out``.

    With ``out`` None no bag is written: only the metrics and the picture, if asked for.

    See the module docstring.

    :param sonar: How the sonar comes (Range topics or a RosAria cloud).
    :param timer: A :class:`~dyngrid_ros.data_io.replay.StageTimer` to time the stages with.
    :returns: A summary: ``frames`` written, reading ``counts``, the
        ``metrics`` as a dict (or None; for a bag without ground truth the
        path metrics under ``'path'``),
        ``clouds`` (what became of a RosAria cloud's points, or None), the
        output paths.
    :raises BagError: for a bad input bag (missing, empty, corrupt, missing
        topics, wrong types) or an output that exists already; nothing is left
        behind then.
    """
    metrics_path = _check_output(None if metrics is None else str(metrics), ('.json',),
                                 '--metrics', overwrite)
    render_path = _check_output(None if render is None else str(render), ('.png', '.gif'),
                                '--render', overwrite)
    out = None if out is None else Path(out)
    if out is not None and out.exists() and not overwrite:
        raise BagError(f'output {out} exists already (use --overwrite)')
    source = open_bag(bag)
    try:
        return _process(source, config, out, metrics_path=metrics_path, render_path=render_path,
                        overwrite=overwrite, truth_topic=truth_topic, gif_interval=gif_interval,
                        progress=progress, sonar=sonar, timer=timer)
    finally:
        if source is not bag:
            source.close()


def _process(source: Bag, config: MapperConfig, out: Path | None, *, metrics_path: Path | None,
             render_path: Path | None, overwrite: bool, truth_topic: str | None,
             gif_interval: float, progress: Callable[[int], None] | None,
             sonar: CloudOptions | None, timer: Any) -> dict[str, Any]:
    from dyngrid_ros.evaluation.echo import EchoScorer
    from dyngrid_ros.core.mapper import Mapper, ODOM_OUTCOMES
    from dyngrid_ros.evaluation.scene import SceneScorer
    from dyngrid_ros.evaluation.path import PathScorer
    from dyngrid_ros.evaluation.render import FrameRecorder, render_gif, render_png
    from dyngrid_ros.data_io.replay import MapFrame, ReadingFrame, replay
    from dyngrid_ros.sim.event_kinds import EventKinds

    bag = source.path
    info = source.info()
    if info['message_count'] == 0:
        raise BagError(f'bag {bag} is empty (no messages)')
    plan = sonar_plan(config, info, sonar=sonar)
    truth = None
    if truth_topic and (metrics_path is not None or render_path is not None):
        truth = normalize_topic(truth_topic)
        if truth not in info['topics']:
            truth = None            # --metrics: only the path metrics
    plan = replace(plan, truth=truth)
    scorer = (SceneScorer(kinds=EventKinds.from_bag_info(info))
              if metrics_path is not None and truth is not None else None)
    path_scorer = PathScorer() if metrics_path is not None and truth is None else None
    echoes = EchoScorer() if metrics_path is not None else None
    gif = render_path is not None and render_path.suffix.lower() == '.gif'
    # At most MAX_GIF_FRAMES frames: a long bag gets a longer interval.
    interval = max(gif_interval, info['duration'] / MAX_GIF_FRAMES) if gif else float('inf')
    recorder = FrameRecorder(interval) if render_path else None
    mapper = Mapper(config)
    frames = 0
    temps: list[tuple[Path, Path]] = []
    try:
        with ExitStack() as stack:
            writer = None
            if out is not None:
                writer = stack.enter_context(BagWriter(out, overwrite=overwrite))
                writer.add_topic(MAP_TOPIC, OCCUPANCY_GRID)
            frame_id = config.map_frame

            def write(frame: MapFrame) -> None:
                if writer is None:
                    return
                g = frame.grid
                writer.write(MAP_TOPIC, frame.stamp_ns, occupancy_grid_msg(
                    frame.header_ns, frame_id, g.origin_x, g.origin_y, g.resolution, g.width,
                    g.height, g.data, map_load_ns=frame.stamp_ns))
            if timer is not None:
                write = timer.timed('write bag', write)
            clock = ClockOffset((sonar or CloudOptions()).clock, source=plan.odom,
                                receiver="the bag's time")
            for frame in replay(source, config, plan=plan, progress=progress, mapper=mapper,
                                info=info, readings=echoes is not None, timer=timer,
                                clock=clock):
                if echoes is not None:
                    echoes.add(frame)
                    if isinstance(frame, ReadingFrame):
                        continue
                if isinstance(frame, MapFrame):
                    write(frame)
                    frames += 1
                if scorer is not None:
                    scorer.add(frame)
                if path_scorer is not None:
                    path_scorer.add(frame)
                if recorder is not None:
                    recorder.add(frame)
            if frames == 0:
                raise BagError(f'bag {bag} is too short to publish a single map '
                               f'(publish_rate {config.publish_rate:g} Hz)')
            clouds = plan.converter.stats.as_dict() if plan.converter is not None else None
            result = None
            if scorer is not None:
                result = scorer.result().as_dict()
            elif path_scorer is not None:
                # No ground truth (a real log): the path metrics.
                result = {'path': path_scorer.result().as_dict()}
            if echoes is not None:
                result['echo'] = echoes.result().as_dict()
            if result is not None and clouds is not None:
                result['clouds'] = clouds
            # Write the side outputs under temporary names while the bag is
            # still uncommitted: a failure here leaves no bag either.
            try:
                if metrics_path is not None:
                    tmp = metrics_path.with_name(f'.{metrics_path.name}.partial-{os.getpid()}')
                    temps.append((tmp, metrics_path))
                    summary = dict(result, rule=config.rule, bag=str(bag))
                    tmp.write_text(json.dumps(summary, indent=2) + '\n')
                if render_path is not None:
                    tmp = render_path.with_name(
                        f'.{render_path.stem}.partial-{os.getpid()}{render_path.suffix}')
                    temps.append((tmp, render_path))
                    title = f'{config.rule} map'
                    if gif:
                        render_gif(tmp, recorder.snapshots, title=title)
                    else:
                        render_png(tmp, recorder.final(), title=title)
            except OSError as error:
                raise BagError(f'cannot write {temps[-1][1]}: {error.strerror or error}'
                               ) from None
        for tmp, final in temps:
            os.replace(tmp, final)
    finally:
        for tmp, _ in temps:
            with suppress(OSError):  # never written, or cannot be
                tmp.unlink()
    return {'frames': frames, 'counts': dict(mapper.counts),
            'out': None if out is None else str(out),
            'odometry': {k: mapper.counts[k] for k in ODOM_OUTCOMES if mapper.counts[k]},
            'applied': mapper.applied, 'dropped': mapper.dropped_by_reason(),
            'metrics': result, 'clouds': clouds,
            'clock_summary': clock.describe(),
            'cloud_summary': None if plan.converter is None else
            f'RosAria clouds on {plan.cloud}: {plan.converter.stats.summary()}',
            'metrics_file': None if metrics_path is None else str(metrics_path),
            'render_file': None if render_path is None else str(render_path),
            'duration': info['duration']}


def run(args: argparse.Namespace) -> int:
    argtypes.check_ring_order(args.sonar_topics, args.any_order)
    if args.bench:
        if args.repeat < 1:
            raise ParamError(f'--repeat={args.repeat} is out of range: expected at least 1')
        rules = [args.rule] if args.rule else list(RULES)
        try:
            results = benchmark(args.bag, rules, params=args.param,
                                params_file=args.params_file, sonar_topics=args.sonar_topics,
                                odom_topic=args.odom_topic, repeat=args.repeat,
                                stages=args.stages)
        except BagError as error:
            print(f'dyngrid process: error: {error}', file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps(results, indent=2))
        else:
            _print_bench(results)
            _print_stages(results)
        return 0
    if not (args.out or args.metrics or args.render):
        raise ParamError('nothing to write: give --out OUTBAG (the maps as a bag), --metrics '
                         'FILE.json or --render FILE.png|.gif (or --bench)')
    config = build_config(rule=args.rule, params=args.param, params_file=args.params_file,
                          sonar_topics=args.sonar_topics,
                          sonar_frames=args.sonar_frames, odom_topic=args.odom_topic)
    progress = None
    try:
        with open_bag(args.bag) as source:
            info = source.info()
            progress = _Progress(info['start_ns'], info['end_ns'])
            summary = process(source, config, args.out, metrics=args.metrics,
                              render=args.render, overwrite=args.overwrite,
                              truth_topic=args.truth_topic, gif_interval=args.gif_interval,
                              progress=progress, sonar=cloud_options(args))
    except BagError as error:
        if progress is not None:
            progress.close()
        print(f'dyngrid process: error: {error}', file=sys.stderr)
        return 1
    progress.close()
    dropped = summary['dropped']
    words = ', '.join(f'{k} {n}' for k, n in dropped.items()) or 'none'
    print(f'{args.out or args.bag}: {summary["frames"]} maps over {summary["duration"]:.1f} s, '
          f'rule {config.rule}; readings applied {summary["applied"]}, dropped '
          f'{sum(dropped.values())} ({words})')
    odometry = summary['odometry']
    bad = {k: n for k, n in odometry.items() if k not in ('odom', 'odom_jump')}
    if bad or odometry.get('odom_jump'):
        words = ', '.join(f'{k} {n}' for k, n in bad.items()) or 'none'
        print(f'odometry: {odometry.get("odom", 0)} messages used (of which '
              f'{odometry.get("odom_jump", 0)} jumps that reset the grid), dropped '
              f'{sum(bad.values())} ({words})')
    if summary['counts'].get('unknown_frame'):
        print(f'{summary["counts"]["unknown_frame"]} readings of a frame not in --sonar-frames '
              'left out')
    if summary['clock_summary']:
        print(summary['clock_summary'] + ' (--clock receive refuses them)')
    if summary['cloud_summary']:
        print(summary['cloud_summary'])
    if summary['metrics'] is not None:
        m = summary['metrics']
        if 'occupied_precision' in m:
            print(f'{summary["metrics_file"]}: precision {_fmt(m["occupied_precision"])}, '
                  f'recall {_fmt(m["occupied_recall"])}, false-free '
                  f'{_fmt(m["false_free_rate"])}, TSO median {_fmt_s(m["tso"]["median"])}, '
                  f'TSH median {_fmt_s(m["tsh"]["median"])}')
        else:
            p = m['path']
            print(f'{summary["metrics_file"]}: no ground truth; footprint occupied '
                  f'{_fmt(p["footprint_occupied_fraction"])} (known '
                  f'{_fmt(p["footprint_known_fraction"])}), swept path occupied '
                  f'{_fmt(p["swept_occupied_fraction"])}, occupied of known '
                  f'{_fmt(p["occupied_fraction_of_known"])}')
        if m.get('echo') is not None:
            print(EchoMetrics(**m['echo']).summary())
    if summary['render_file']:
        print(f'{summary["render_file"]}: written')
    return 0


def _fmt(value: float | None) -> str:
    return '-' if value is None else f'{value:.3f}'


def _fmt_s(value: float | None) -> str:
    return 'never' if value is None else f'{value:.2f} s'
