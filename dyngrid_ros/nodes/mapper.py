"""
The ``mapper`` node: a thin rclpy adapter over :class:`dyngrid_ros.core.mapper.Mapper` (SPEC §8).

The node turns ``sensor_msgs/Range`` and ``nav_msgs/Odometry`` messages into
plain numbers for the pipeline, and the pipeline's grid back into a
``nav_msgs/OccupancyGrid``. Everything else it adds is what a ROS user expects
of a node: declared parameters with ranges, refusal of bad values with a
reason, timers on the node's clock (so ``use_sim_time`` works), a ``~/clear``
service and ``/diagnostics``.

With ``sonar_cloud_topic`` set, the node reads the ring as one RosAria-style
cloud (``sensor_msgs/PointCloud`` or ``PointCloud2``, one point per transducer
in ring order) instead of the Range topics; :mod:`dyngrid_ros.data_io.rosaria` turns
each cloud into the Range readings that ``dyngrid process`` and ``dyngrid
convert`` make of it (``sonar_max_range``, ``sonar_cloud_tolerance``).

The published grid's ``header.stamp`` is the stamp of the newest reading
applied to it (the time of the data, or the node's clock before the first
reading); ``info.map_load_time`` is the node's clock when it was published.
"""

from __future__ import annotations

import array
from collections import Counter
from dataclasses import replace
import math
import sys
import time
from typing import Any, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dyngrid_ros.core import kernels
from dyngrid_ros.core.clock import ClockOffset
from dyngrid_ros.core.config import (declared_parameters, GridParams, listed_in, MapperConfig,
                                     NODE_NAME, NODE_PARAMETERS, PARAMETER_GROUPS,
                                     RULE_PARAMETERS, shipped_path, SONAR_MODEL)
from dyngrid_ros.core.mapper import (APPLIED, DROPPED, Mapper, ODOM_FUTURE_LIMIT, ODOM_NOTES,
                                     ODOM_OUTCOMES)
from dyngrid_ros.core.params import ParamError, ParamSpec, unknown_names
from dyngrid_ros.core.reading import Reading
from dyngrid_ros.core.rules import rule_class, RULES, warm_up
from dyngrid_ros.data_io.rosaria import (cloud_converter_from_parameters, CLOUD_NODE_PARAMETERS,
                                         CloudError)
from dyngrid_ros.nodes.managed import Managed
from dyngrid_ros.nodes.ros_params import (declare_parameters, describe, integers_as_doubles,
                                          parameter_lines, plain as _plain, ros_value, run_node,
                                          stamp_seconds as _stamp_seconds, StartupError,
                                          WarningThrottle)
from dyngrid_ros.nodes.watch import InputWatch, NO_SONAR_AFTER, STAMP_FAR
from nav_msgs.msg import OccupancyGrid, Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import PointCloud, PointCloud2, Range
from std_srvs.srv import Trigger

__all__ = ['MAP_QOS', 'MapperNode', 'NODE_NAME', 'StartupError', 'main']

#: The map is latched, as nav2's map server and costmap publisher do it.
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Seconds between two warnings about the same kind of bad input.
WARN_PERIOD = 5.0
#: Seconds without a reading after which a sensor is reported silent.
SILENT_AFTER = 1.0
#: Period of ``/diagnostics`` (seconds, steady clock).
DIAGNOSTICS_PERIOD = 1.0
#: Why a message was dropped, for the warnings.
_WHY = dict(DROPPED, **{
    'odom_not_finite': 'the pose holds NaN or infinity',
    'odom_out_of_order': 'its stamp is older than the last odometry',
    'odom_bad_quaternion': 'the orientation quaternion is not finite or is zero',
    'odom_future': f'its stamp is more than {ODOM_FUTURE_LIMIT:g} s after the clock of the node',
})


class _Stats:
    """Running count, sum and maximum of a duration, reset every diagnostics period."""

    __slots__ = ('count', 'total', 'peak')

    def __init__(self) -> None:
        self.count = 0
        self.total = 0.0
        self.peak = 0.0

    def add(self, seconds: float) -> None:
        self.count += 1
        self.total += seconds
        if seconds > self.peak:
            self.peak = seconds

    def mean_ms(self) -> str:
        return f'{1e3 * self.total / self.count:.3f}' if self.count else 'n/a'

    def peak_ms(self) -> str:
        return f'{1e3 * self.peak:.3f}' if self.count else 'n/a'


class MapperNode(Node):
    """
    The ``dyngrid_mapper`` node.

    :raises StartupError: if a parameter given at start-up is not allowed; the
        message is one line naming the parameter, its value and what is allowed.

    """

    #: Whether the node maps from its start; the managed node waits for its transitions.
    starts_active = True

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        # Every given parameter declared as given, to be read and checked (ros_params).
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(node_name, **kwargs)
        try:
            self._refuse_unknown(self._declare_parameters())
        except ParamError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        except StartupError:
            self.destroy_node()
            raise
        # What configure builds (the grid and the outputs) and activate starts.
        self.config: MapperConfig | None = None
        self.mapper: Mapper | None = None
        self._active = False
        self._map_pub: Any = None
        self._diag_pub: Any = None
        self._clear_srv: Any = None
        self._sonar_subs: list[Any] = []
        self._odom_sub: Any = None
        self._publish_timer: Any = None
        self._forget_timer: Any = None
        self._diag_timer: Any = None
        self._watch: InputWatch | None = None
        self._pending: MapperConfig | None = None
        self._pending_cloud: dict[str, Any] | None = None
        self._pending_rule: dict[str, Any] | None = None
        self._declaring = False
        self._fresh_grids = 0
        self.add_pre_set_parameters_callback(integers_as_doubles(self))
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if not self.starts_active:
            return
        try:
            kernels_s = self._configure()
        except ParamError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        self._activate()
        self.get_logger().info(
            f'rule {self.config.rule}, {self._grid_words()}, {len(self.config.sensors)} sonars, '
            f'publishing {self._map_pub.topic_name} at {self.config.publish_rate:g} Hz '
            f'(rule kernels {kernels.describe()}, ready in {kernels_s * 1000:.0f} ms)')
        self._watch.started()

    # -- states: configured (grid and outputs), active (inputs and timers) ---

    def _configure(self) -> float:
        """
        Check the parameters, build the grid and the outputs; give the kernels' warm-up (s).

        :raises ParamError: naming the first bad parameter; nothing is built then.
        """
        config = MapperConfig.from_parameters(self._parameter_values())
        cloud_values = self._cloud_parameter_values()
        self._converter = cloud_converter_from_parameters(
            cloud_values, config.sensors, config.sonar.field_of_view)
        self.config, self._cloud_values = config, cloud_values
        self.mapper = Mapper(self.config, on_warning=self._pipeline_warning)
        # The rule's compiled kernels, before the first reading.
        kernels_s = warm_up(self.config.rule, self.config.rule_params)

        # Bookkeeping for diagnostics and throttled warnings.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._node_counts: Counter[str] = Counter()
        self._warn = WarningThrottle(WARN_PERIOD)
        self._newest: Time | None = None
        self._clock_offset = ClockOffset(source=config.odom_topic, receiver="the node's clock")
        self._published = 0
        self._update_stats = _Stats()
        self._publish_stats = _Stats()
        self._forget_stats = _Stats()
        self._period_counts: Counter[str] = Counter()
        self._period_start = time.monotonic()
        self._reset_sensor_bookkeeping()

        self._map_pub = self.create_publisher(OccupancyGrid, 'local_map', MAP_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._clear_srv = self.create_service(Trigger, '~/clear', self._on_clear)
        return kernels_s

    def _activate(self) -> None:
        """Subscribe to the ring and the odometry and start publishing."""
        self._active = True
        self._watch = InputWatch(self, self._steady)
        self._subscribe()
        self._start_timers()
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics,
                                             clock=self._steady)

    def _deactivate(self) -> None:
        """Stop reading and publishing; the grid stays as it is."""
        self._active = False
        self._subscribe()
        self._start_timers()
        if self._watch is not None:
            self._watch.stop()
            self._watch = None
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = None

    def _cleanup(self) -> None:
        """Free the grid and the outputs (after :meth:`_deactivate`)."""
        if self._active:
            self._deactivate()
        for publisher in (self._map_pub, self._diag_pub):
            if publisher is not None:
                self.destroy_publisher(publisher)
        if self._clear_srv is not None:
            self.destroy_service(self._clear_srv)
        self._map_pub = self._diag_pub = self._clear_srv = None
        self.mapper = None
        self.config = None

    # -- parameters -------------------------------------------------------

    def _declare_parameters(self) -> list[str]:
        """
        Declare the parameters of the given rule (or the default one), the sonar model read-only.

        The other rules' parameters given at start-up (a params file that lists
        every rule's) are kept, checked with the configuration and declared
        when ``rule`` selects theirs.
        """
        given = self.get_parameters_by_prefix('')
        rule = _plain(given['rule'].value) if 'rule' in given else GridParams().rule
        declared = node_parameters(rule)
        rule_names = {n for names in RULE_PARAMETERS.values() for n in names}
        self._rule_values = {n: _plain(p.value) for n, p in given.items()
                             if n in rule_names and n not in declared}
        unknown = declare_parameters(self, declared, read_only=SONAR_MODEL)
        return [n for n in unknown if n not in rule_names]

    def _parameter_values(self) -> dict[str, Any]:
        values = {}
        for name in NODE_PARAMETERS:
            if not self.has_parameter(name):
                continue
            try:
                values[name] = _plain(self.get_parameter(name).value)
            except ParameterUninitializedException:       # an empty list, not given
                values[name] = []
        values.update(self._rule_values)
        return values

    def _cloud_parameter_values(self) -> dict[str, Any]:
        return {name: _plain(self.get_parameter(name).value) for name in CLOUD_NODE_PARAMETERS}

    @staticmethod
    def _refuse_unknown(unknown: list[str]) -> None:
        """Refuse unknown names as the tools do (``dyngrid process --params-file``)."""
        if unknown:
            raise unknown_names(unknown, [*NODE_PARAMETERS, *CLOUD_NODE_PARAMETERS], listed_in())

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole: open ranges and constraints between parameters."""
        if self._declaring:
            return SetParametersResult(successful=True)
        changes = {p.name: _plain(p.value) for p in parameters if p.name in NODE_PARAMETERS}
        cloud = {p.name: _plain(p.value) for p in parameters if p.name in CLOUD_NODE_PARAMETERS}
        self._pending = self._pending_cloud = self._pending_rule = None
        rule = changes.get('rule', self.get_parameter('rule').value)
        if rule != self.get_parameter('rule').value and rule in RULES:
            try:
                self._pending_rule = self._rule_parameters(rule)
            except ParamError as error:
                return SetParametersResult(successful=False, reason=str(error))
        if self.config is None:
            # Not configured (a managed node): configure checks them.
            return SetParametersResult(successful=True)
        if cloud:
            values = dict(self._cloud_values, **cloud)
            try:
                cloud_converter_from_parameters(values, self.config.sensors)
            except ParamError as error:
                return SetParametersResult(successful=False, reason=str(error))
            self._pending_cloud = values
        if not changes:
            return SetParametersResult(successful=True)
        values = self._parameter_values()
        values.update(changes)
        try:
            config = MapperConfig.from_parameters(values)
        except ParamError as error:
            self._pending_cloud = None
            return SetParametersResult(successful=False, reason=str(error))
        self._pending = config
        return SetParametersResult(successful=True)

    def _rule_parameters(self, rule: str) -> dict[str, Any]:
        """Give the values of ``rule``'s own parameters: as given or last set, else defaults."""
        params = rule_class(rule).Params
        values = params.from_mapping({n: self._rule_values[params.qualified(n)]
                                      for n in params.specs()
                                      if params.qualified(n) in self._rule_values})
        return {params.qualified(n): v for n, v in values.as_dict().items()}

    def _declare_rule(self, values: dict[str, Any]) -> None:
        """Declare the parameters of the rule now selected (``values``), undeclare the others'."""
        self._declaring = True
        try:
            for names in RULE_PARAMETERS.values():
                for name in names:
                    if self.has_parameter(name) and name not in values:
                        self._rule_values[name] = _plain(self.get_parameter(name).value)
                        self.undeclare_parameter(name)
            for name, value in values.items():
                self._rule_values.pop(name, None)
                info = NODE_PARAMETERS[name]
                descriptor = describe(name, info.kind, info.default, info.spec)
                self.declare_parameter(name, ros_value(descriptor.type, value), descriptor,
                                       ignore_override=True)
        finally:
            self._declaring = False

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """Put an accepted change into effect (the side effects of a parameter change)."""
        if self._declaring:
            return
        rule, self._pending_rule = self._pending_rule, None
        if rule is not None and any(p.name == 'rule' for p in parameters):
            self._declare_rule(rule)
        if self.config is None:
            return
        cloud, self._pending_cloud = self._pending_cloud, None
        if cloud is not None and any(p.name in CLOUD_NODE_PARAMETERS for p in parameters):
            old, self._cloud_values = self._cloud_values, cloud
            self._rebuild_converter()
            self.get_logger().info('sonar cloud: ' + ', '.join(
                f'{n}={v!r}' for n, v in cloud.items() if old.get(n) != v))
            if (old['sonar_cloud_topic'], old['sonar_cloud_type']) != (
                    cloud['sonar_cloud_topic'], cloud['sonar_cloud_type']):
                self._subscribe()
        config, self._pending = self._pending, None
        names = sorted(p.name for p in parameters if p.name in NODE_PARAMETERS)
        if config is None or not names:
            return
        self.reconfigure(config, names)

    def _rebuild_converter(self) -> None:
        """Build the cloud converter for the ring and parameters now (keeping its counts)."""
        stats = self._converter.stats
        self._converter = cloud_converter_from_parameters(
            self._cloud_values, self.config.sensors, self.config.sonar.field_of_view)
        self._converter.stats = stats

    def reconfigure(self, config: MapperConfig, names: Sequence[str] = ()) -> None:
        """
        Switch to ``config`` (``names``: the parameters that changed, for the log).

        Changing ``rule``, ``resolution`` or ``size`` (or a rule parameter)
        starts a fresh grid, as does any other parameter the pipeline uses
        (sonar model, ring, ``odom_tolerance``): the pipeline is rebuilt. Rates,
        topics and the map frame keep the grid.
        """
        old, self.config = self.config, config
        changed = ', '.join(f'{n}={_plain(v)!r}' for n, v in config.to_parameters().items()
                            if n in names) or 'new configuration'
        pipeline = [old.rule, old.rule_params, old.resolution, old.size, old.odom_tolerance,
                    old.sonar, old.sensors]
        if pipeline != [config.rule, config.rule_params, config.resolution, config.size,
                        config.odom_tolerance, config.sonar, config.sensors]:
            why = ('new rule or grid geometry' if old.needs_fresh_grid(config)
                   else 'pipeline rebuilt for the new sonar, ring or odometry parameters')
            self._fresh_mapper()
            self._rebuild_converter()
            self._fresh_grids += 1
            self.get_logger().info(
                f'{changed}: started a fresh grid ({why}; rule {config.rule}, '
                f'{self._grid_words()})')
        else:
            self.get_logger().info(f'{changed}: applied, grid kept')
        if (old.sonar_topics, old.sonar_frames, old.odom_topic) != (
                config.sonar_topics, config.sonar_frames, config.odom_topic):
            self._subscribe()
        if (old.publish_rate != config.publish_rate
                or old.forgetting_period != config.forgetting_period):
            self._start_timers()

    def _fresh_mapper(self) -> None:
        """Replace the pipeline by a new one for :attr:`config`, going on from its odometry."""
        self.mapper = self.mapper.with_config(self.config)
        warm_up(self.config.rule, self.config.rule_params)

    def _pipeline_warning(self, text: str) -> None:
        self.get_logger().warning(text)

    def _grid_words(self) -> str:
        c = self.config
        n = c.cells_per_side
        return f'{n}x{n} cells of {c.resolution:g} m in {c.map_frame!r}'

    # -- plumbing ---------------------------------------------------------

    def _subscribe(self) -> None:
        """Subscribe to the ring and the odometry anew if active; only unsubscribe if not."""
        for sub in self._sonar_subs:
            self.destroy_subscription(sub)
        if self._odom_sub is not None:
            self.destroy_subscription(self._odom_sub)
        self._sonar_subs, self._odom_sub = [], None
        if not self._active:
            return
        # Odometry first: the executor serves ready subscriptions in the order they
        # were created, so a reading that arrives with the odometry of its stamp
        # (RosAria publishes both at once) is applied after that odometry.
        self._odom_sub = self.create_subscription(Odometry, self.config.odom_topic,
                                                  self.on_odometry, qos_profile_sensor_data)
        cloud = self._cloud_values['sonar_cloud_topic']
        if cloud:
            kind = PointCloud2 if self._cloud_values['sonar_cloud_type'] == 'PointCloud2' \
                else PointCloud
            self._sonar_subs = [self.create_subscription(kind, cloud, self.on_cloud,
                                                         qos_profile_sensor_data)]
        elif self.config.sonar_frames:
            # One topic for the whole ring, each reading told by its frame id.
            self._sonar_subs = [self.create_subscription(
                Range, self.config.sonar_topics[0], self.on_ring_range, qos_profile_sensor_data)]
        else:
            self._sonar_subs = [
                self.create_subscription(Range, topic, self._range_callback(i),
                                         qos_profile_sensor_data)
                for i, topic in enumerate(self.config.sonar_topics)]
        self._reset_sensor_bookkeeping()
        self._watch.subscribed(self._sonar_subs, self._odom_sub,
                               [self._map_pub, self._diag_pub])

    def _reset_sensor_bookkeeping(self) -> None:
        n = len(self.config.sensors)
        self._frame_index = {f: i for i, f in enumerate(self.config.sonar_frames)}
        self._last_seen: list[float | None] = [None] * n
        self._per_sensor = [0] * n
        self._started = time.monotonic()

    def _start_timers(self) -> None:
        """Start the publication and forgetting timers anew if active; only stop them if not."""
        for timer in (self._publish_timer, self._forget_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._publish_timer = self._forget_timer = None
        if not self._active:
            return
        self._publish_timer = self.create_timer(1.0 / self.config.publish_rate, self._publish)
        self._forget_timer = self.create_timer(self.config.forgetting_period, self._forget)

    # -- input: what the subscriptions call (the tests call them directly) --

    def _range_callback(self, sensor: int) -> Any:
        def callback(msg: Range) -> None:
            self.on_range(sensor, msg)
        return callback

    def on_range(self, sensor: int, msg: Range) -> None:
        """Apply a ``Range`` reading of sensor ``sensor`` (what its subscription calls)."""
        stamp = msg.header.stamp
        self._apply_reading(Reading(sensor, stamp.sec * 1_000_000_000 + stamp.nanosec, msg.range,
                                    msg.field_of_view, msg.min_range, msg.max_range), stamp)

    def on_ring_range(self, msg: Range) -> None:
        """Apply a ``Range`` of the ring's one topic: its sensor is its ``header.frame_id``."""
        sensor = self._frame_index.get(msg.header.frame_id)
        if sensor is None:
            self._node_counts['unknown_frame'] += 1
            if self._node_counts['unknown_frame'] == 1:
                self.get_logger().warning(
                    f'{self.config.sonar_topics[0]}: a reading of frame '
                    f'{msg.header.frame_id!r}, not one of sonar_frames '
                    f'({", ".join(self.config.sonar_frames[:3])}, ...): left out and counted '
                    "(diagnostics' dropped.unknown_frame); said once")
            return
        self.on_range(sensor, msg)

    def _sensor_name(self, sensor: int) -> str:
        """Name sensor ``sensor`` as its input does: its topic, or the ring topic and frame."""
        c = self.config
        if self._cloud_values['sonar_cloud_topic']:
            return f'{self._cloud_values["sonar_cloud_topic"]}[{sensor}]'
        if c.sonar_frames:
            return f'{c.sonar_topics[0]}[{c.sonar_frames[sensor]}]'
        return c.sonar_topics[sensor]

    def _apply_reading(self, reading: Reading, stamp: Time) -> None:
        """Apply one reading (``stamp``: its header stamp) and keep the books of it."""
        sensor = reading.sensor
        self._last_seen[sensor] = time.monotonic()
        self._per_sensor[sensor] += 1
        self._watch.reading(sensor, _stamp_seconds(stamp))
        start = time.perf_counter()
        try:
            outcome = self.mapper.add_reading(reading)
        except Exception as error:  # noqa: B902 - bad input must never stop the node
            outcome = 'error'
            self._node_counts['reading_error'] += 1
            self._throttled('error', f'a reading from {self._sensor_name(sensor)} '
                            f'raised {type(error).__name__}: {error}')
        self._update_stats.add(time.perf_counter() - start)
        self._period_counts[outcome] += 1
        if outcome in APPLIED:
            newest = self._newest
            if newest is None or (stamp.sec, stamp.nanosec) > (newest.sec, newest.nanosec):
                self._newest = stamp
            elif (stamp.sec, stamp.nanosec) < (newest.sec, newest.nanosec):
                # Applied after a newer reading: the grid's stamp understates what it holds.
                self._node_counts['applied_late'] += 1
        elif outcome != 'error':
            self._throttled(
                outcome,
                f'dropped a reading from {self._sensor_name(sensor)}: '
                f'{_WHY.get(outcome, outcome)} (range={reading.range_:.6g}, limits '
                f'[{reading.min_range:.6g}, {reading.max_range:.6g}], '
                f'field_of_view={reading.field_of_view:.6g}, '
                f'stamp={_stamp_seconds(stamp):.3f})')

    def on_cloud(self, msg: Any) -> None:
        """Apply a sonar cloud as the Range readings of its transducers (data_io.rosaria)."""
        stats = self._converter.stats
        before = stats.dropped()
        try:
            readings = self._converter.range_readings(msg)
        except Exception as error:  # noqa: B902 - bad input must never stop the node
            self._node_counts['cloud_unreadable'] += 1
            why = error if isinstance(error, CloudError) else f'{type(error).__name__}: {error}'
            self._throttled('cloud_unreadable', f'dropped a sonar cloud: {why}')
            return
        after = stats.dropped()
        for reason in ('cloud_wrong_size', 'off_axis', 'not_finite'):
            if after.get(reason, 0) > before.get(reason, 0):
                size = len(getattr(msg, 'points', ())) or msg.width * msg.height
                self._throttled(reason, f'sonar cloud: dropped {reason.replace("_", " ")} '
                                f'({after[reason]} so far; this cloud has {size} points, the '
                                f'ring {len(self.config.sensors)} transducers)')
        for reading in readings:
            self._apply_reading(reading, msg.header.stamp)

    def on_odometry(self, msg: Odometry) -> None:
        """Add an ``Odometry`` message's pose (what the odometry subscription calls)."""
        pose = msg.pose.pose
        p, q = pose.position, pose.orientation
        now = self.get_clock().now().nanoseconds * 1e-9
        mapper = self.mapper
        counts = mapper.counts
        normalised, time_jumps = counts['odom_normalised'], mapper.time_jumps
        stamp = _stamp_seconds(msg.header.stamp)
        try:
            reason = mapper.add_odometry_message(
                stamp, p.x, p.y, q.x, q.y, q.z, q.w, clock=self._odometry_clock(stamp, now))
        except Exception as error:  # noqa: B902 - bad input must never stop the node
            self._node_counts['odom_error'] += 1
            self._throttled('odom_error', f'odometry raised {type(error).__name__}: {error}')
            return
        if mapper.time_jumps != time_jumps:
            self._newest = None             # a fresh grid: no reading applied to it yet
        if counts['odom_normalised'] != normalised:
            norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
            self._throttled('odom_normalised',
                            f'normalised an odometry quaternion of norm {norm:.6g}')
        if reason is not None:
            self._drop_odometry(reason, msg)

    def _odometry_clock(self, stamp: float, now: float) -> float | None:
        """Give the clock to check an odometry stamp against: the node's plus a steady offset."""
        if not now > 0.0:
            return None                     # use_sim_time before the first /clock
        offsets = self._clock_offset
        if offsets.observe(stamp, now):
            self.get_logger().warning(offsets.describe())
        return offsets.clock(now)

    def _clock_status(self) -> DiagnosticStatus:
        """Give the odometry's clock offset: a warning with the figure where there is one."""
        offsets = self._clock_offset
        if offsets.offset:
            level, message = DiagnosticStatus.WARN, offsets.describe()
        elif offsets.settled:
            level, message = DiagnosticStatus.OK, "header stamps agree with the node's clock"
        else:
            level, message = DiagnosticStatus.OK, 'no odometry received yet'
        return DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: clock', message=message,
            hardware_id='odometry', values=[
                KeyValue(key='odometry stamp offset (s)', value=f'{offsets.offset:.3f}'),
                KeyValue(key='settled', value=str(offsets.settled).lower())])

    def _drop_odometry(self, reason: str, msg: Odometry) -> None:
        p = msg.pose.pose
        self._throttled(
            reason,
            f'dropped odometry: {_WHY.get(reason, reason)} (position=({p.position.x:.6g}, '
            f'{p.position.y:.6g}), orientation=({p.orientation.x:.6g}, '
            f'{p.orientation.y:.6g}, {p.orientation.z:.6g}, {p.orientation.w:.6g}), '
            f'stamp={_stamp_seconds(msg.header.stamp):.3f})')

    def _throttled(self, key: str, text: str) -> None:
        """Warn about ``key`` at most once every :data:`WARN_PERIOD` seconds."""
        self._warn(self.get_logger(), key, text)

    # -- output -----------------------------------------------------------

    def _forget(self) -> None:
        start = time.perf_counter()
        self.mapper.forget()
        self._forget_stats.add(time.perf_counter() - start)

    def _publish(self) -> None:
        start = time.perf_counter()
        grid = self.mapper.occupancy()
        msg = OccupancyGrid()
        now = self.get_clock().now().to_msg()
        msg.header.frame_id = self.config.map_frame
        msg.header.stamp = self._newest if self._newest is not None else now
        info = msg.info
        info.map_load_time = now
        info.resolution = float(grid.resolution)
        info.width = int(grid.width)
        info.height = int(grid.height)
        info.origin.position.x = float(grid.origin_x)
        info.origin.position.y = float(grid.origin_y)
        info.origin.orientation.w = 1.0
        msg.data = array.array('b', grid.data.tobytes())
        self._map_pub.publish(msg)
        self._published += 1
        self._watch.published(self.mapper.applied)
        self._publish_stats.add(time.perf_counter() - start)

    def _on_clear(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.mapper.clear()
        self.get_logger().info('grid cleared on request (~/clear)')
        response.success = True
        response.message = 'grid cleared'
        return response

    def diagnostics(self) -> DiagnosticArray:
        """Build the diagnostics of the last period, as published on ``/diagnostics``."""
        now = time.monotonic()
        out = DiagnosticArray()
        out.header.stamp = self.get_clock().now().to_msg()
        out.status = ([self._mapper_status(now)] + self._sensor_statuses(now)
                      + [self._clock_status()])
        return out

    def _mapper_status(self, now: float) -> DiagnosticStatus:
        """Give the mapper's counts, timings and warnings since the last period."""
        period = max(now - self._period_start, 1e-9)
        mapper = self.mapper
        counts = mapper.counts
        dropped = mapper.dropped_by_reason()
        recent_drops = {k: n for k, n in sorted(self._period_counts.items())
                        if k not in APPLIED and n}
        recent_applied = sum(n for k, n in self._period_counts.items() if k in APPLIED)
        fqn = self.get_fully_qualified_name()

        values: list[tuple[str, Any]] = [
            ('rule', self.config.rule),
            ('grid', self._grid_words()),
            ('readings applied', mapper.applied),
            ('readings dropped', mapper.dropped),
        ]
        values += [(f'applied.{k}', counts.get(k, 0)) for k in APPLIED]
        values += [(f'dropped.{k}', n) for k, n in dropped.items()]
        if self._node_counts.get('reading_error'):
            values.append(('dropped.error', self._node_counts['reading_error']))
        if self._node_counts.get('unknown_frame'):
            values.append(('dropped.unknown_frame', self._node_counts['unknown_frame']))
        values.append(('readings per second', f'{recent_applied / period:.1f}'))
        cloud = self._cloud_values['sonar_cloud_topic']
        if cloud:
            stats = self._converter.stats
            values.append(('sonar cloud', f'{cloud} ({self._cloud_values["sonar_cloud_type"]})'))
            values.append(('cloud.clouds', stats.clouds))
            values += [(f'cloud.{k}', n) for k, n in stats.dropped().items()]
            if self._node_counts.get('cloud_unreadable'):
                values.append(('cloud.unreadable', self._node_counts['cloud_unreadable']))
        odometry = {k: counts[k] for k in ODOM_OUTCOMES + ODOM_NOTES if counts.get(k)}
        odometry.update((k, n) for k, n in self._node_counts.items()
                        if k.startswith('odom') and n)
        values.append(('odometry accepted', odometry.pop('odom', 0)))
        values += [(f'odometry.{k.removeprefix("odom_")}', n)
                   for k, n in sorted(odometry.items())]
        newest = self._newest
        values += [
            ('grid resets by odometry jumps', mapper.resets),
            ('fresh grids by parameter changes', self._fresh_grids),
            ('fresh grids by time going back', mapper.time_jumps),
            ('update time per reading mean (ms)', self._update_stats.mean_ms()),
            ('update time per reading max (ms)', self._update_stats.peak_ms()),
            ('publish time mean (ms)', self._publish_stats.mean_ms()),
            ('publish time max (ms)', self._publish_stats.peak_ms()),
            ('forgetting time mean (ms)', self._forget_stats.mean_ms()),
            ('grids published', self._published),
            ('readings applied after a newer one', self._node_counts.get('applied_late', 0)),
            ('last applied reading stamp',
             'none' if newest is None else f'{newest.sec}.{newest.nanosec:09d}'),
        ]
        if recent_drops:
            level = DiagnosticStatus.WARN
            message = (f'{sum(recent_drops.values())} reading(s) dropped in the last '
                       f'{period:.1f} s: '
                       + ', '.join(f'{k} {n}' for k, n in recent_drops.items()))
        else:
            level = DiagnosticStatus.OK
            message = f'{recent_applied / period:.1f} readings/s applied'
        return DiagnosticStatus(
            level=level, name=f'{fqn}: mapper', message=message, hardware_id='sonar ring',
            values=[KeyValue(key=k, value=str(v)) for k, v in values])

    def _sensor_statuses(self, now: float) -> list[DiagnosticStatus]:
        """Give one status per sonar: receiving, silent, or never heard from."""
        fqn = self.get_fully_qualified_name()
        statuses = []
        for i in range(len(self.config.sensors)):
            topic = self._sensor_name(i)
            seen = self._last_seen[i]
            silent = now - (self._started if seen is None else seen)
            if seen is None:
                level, message = DiagnosticStatus.WARN, 'no reading received yet'
            elif silent > SILENT_AFTER:
                level, message = DiagnosticStatus.WARN, f'silent for {silent:.1f} s'
            else:
                level, message = DiagnosticStatus.OK, 'receiving'
            statuses.append(DiagnosticStatus(
                level=level, name=f'{fqn}: {topic}', message=message, hardware_id=f'sonar {i}',
                values=[KeyValue(key='sensor', value=str(i)),
                        KeyValue(key='readings', value=str(self._per_sensor[i])),
                        KeyValue(key='time since last reading (s)',
                                 value='never' if seen is None else f'{now - seen:.3f}')]))
        return statuses

    def _publish_diagnostics(self) -> None:
        self._diag_pub.publish(self.diagnostics())
        self._period_counts.clear()
        self._update_stats = _Stats()
        self._publish_stats = _Stats()
        self._forget_stats = _Stats()
        self._period_start = time.monotonic()


class ManagedMapperNode(Managed, MapperNode, LifecycleNode):
    """
    The ``dyngrid_mapper`` node as a managed (lifecycle) node, for nav2's lifecycle manager.

    It starts unconfigured, with its parameters declared. ``configure`` checks
    them and builds the grid, ``local_map``, ``/diagnostics`` and ``~/clear``
    (a bad value fails the transition with the reason in the log);
    ``activate`` subscribes to the ring and the odometry and publishes;
    ``deactivate`` unsubscribes and stops publishing, keeping the grid;
    ``cleanup`` frees the grid and the outputs.
    """

    inactive_words = 'inactive: not reading nor publishing, the grid kept'
    cleaned_words = 'cleaned up: the grid freed'

    def _configured_words(self, kernels_s: float) -> str:
        return (f'rule {self.config.rule}, {self._grid_words()}, '
                f'{len(self.config.sensors)} sonars (rule kernels {kernels.describe()}, ready in '
                f'{kernels_s * 1000:.0f} ms); activate to map')

    def _active_words(self) -> str:
        self._watch.started()
        return (f'mapping, publishing {self._map_pub.topic_name} at '
                f'{self.config.publish_rate:g} Hz')


def node_parameters(rule: str) -> dict[str, tuple[Any, Any, ParamSpec]]:
    """
    Give what the node declares while ``rule`` is selected: name -> (kind, default, spec).

    The pipeline's (:func:`~dyngrid_ros.core.config.declared_parameters`), the
    sonar model's described as such, and the cloud ones.
    """
    declared: dict[str, tuple[Any, Any, ParamSpec]] = {}
    for name, info in declared_parameters(rule).items():
        spec = info.spec
        if name in SONAR_MODEL:
            spec = replace(spec, description=f'sonar model, read-only (set as a whole from a '
                           f'params file): {spec.description}')
        declared[name] = (info.kind, info.default, spec)
    declared.update(CLOUD_NODE_PARAMETERS)
    return declared


def usage(executable: str = 'mapper') -> str:
    """Say what the node does, its interface and every parameter with its default."""
    managed = executable.endswith('_managed')
    lines = [
        f'usage: {executable} [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]',
        '',
        'The dyngrid_ros mapper node: a robot-centred local occupancy grid from a sonar ring.',
        '',
    ]
    if managed:
        lines += [
            "A managed (lifecycle) node, for nav2's lifecycle manager (node_names: "
            f'[{NODE_NAME}]): it starts',
            'unconfigured; configure checks the parameters and builds the grid, activate maps '
            'and publishes,',
            'deactivate stops (the grid kept), cleanup frees the grid. `mapper` starts ready to '
            'map.',
            '',
        ]
    lines += [
        'subscribes  sonar_0 ... sonar_15 (sonar_topics)  sensor_msgs/Range, sensor data QoS',
        '            odom (odom_topic)                   nav_msgs/Odometry, sensor data QoS',
        '            (or sonar_cloud_topic: one RosAria-style PointCloud/PointCloud2 per cycle;',
        '            or sonar_frames: one Range topic for the ring, told by header.frame_id)',
        'publishes   local_map                           nav_msgs/OccupancyGrid, reliable, '
        'transient local',
        '            /diagnostics                        diagnostic_msgs/DiagnosticArray, 1 Hz',
        'service     ~/clear                             std_srvs/Trigger: a fresh grid',
    ]
    if managed:
        lines.append('            ~/change_state, ~/get_state, ...    lifecycle_msgs: the '
                     'transitions')
    lines += [
        '',
        'At start-up the node logs the topics as resolved (a namespace shows), "waiting for',
        '/clock" under use_sim_time until it runs, the first reading and the first map; it',
        f'warns once when readings are stamped over {STAMP_FAR:g} s from its clock '
        '(use_sim_time or',
        f'play --clock missing), and when no sonar reading came in {NO_SONAR_AFTER:g} s '
        '(naming the Range',
        'and sonar cloud topics on the graph).',
        '',
        f'parameters (name = default: description; {shipped_path()} lists all but the '
        "sonar cloud ones and the sonar model's):",
    ]
    for heading, names in PARAMETER_GROUPS:
        group: dict[str, Any] = {n: NODE_PARAMETERS[n] for n in names}
        if heading == 'topics and ring':
            group.update(CLOUD_NODE_PARAMETERS)
        lines += [f' {heading}:'] + parameter_lines(group)
    lines += ['', 'environment:',
              '  DYNGRID_KERNELS  auto (default): the kernels compiled ahead of time with the '
              'package if current, else numba JIT; aot: only those; jit: numba JIT',
              f'                   (this installation: {kernels.describe()})',
              '  NUMBA_CACHE_DIR  where numba JIT keeps what it compiles (default '
              '~/.cache/dyngrid_ros/numba)']
    lines += ['', f'example: {executable} --ros-args -p rule:=majority -p majority.memory:=12',
              f'         {executable} --ros-args --params-file config/pioneer16.yaml '
              "--params-file my_calibration.yaml   (a sonar model: after the robot's file)"]
    return '\n'.join(lines)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node; a bad parameter ends it with one line on stderr and status 2."""
    return run_node(NODE_NAME, MapperNode, usage, args)


def main_managed(args: Sequence[str] | None = None) -> int:
    """Run the managed node (``mapper_managed``): unconfigured until a lifecycle manager says."""
    return run_node(NODE_NAME, ManagedMapperNode, lambda: usage('mapper_managed'), args)


if __name__ == '__main__':
    sys.exit(main())
