"""
The ``avoider`` node: VFH+ (:mod:`dyngrid_ros.core.vfh`) on the mapper's ``local_map``.

A thin rclpy adapter: it turns ``nav_msgs/OccupancyGrid`` and
``nav_msgs/Odometry`` into plain values for :class:`~dyngrid_ros.core.vfh.VFHPlanner`
and its :class:`~dyngrid_ros.core.vfh.Command` into ``geometry_msgs/Twist`` (or
``TwistStamped``) on ``cmd_vel``, at ``control_rate`` on the node's clock (so
``use_sim_time`` works). The goal comes from ``goal_pose`` or the ``goal``
parameter.

It fails safe: with no goal, with a map or odometry missing, older than
``input_timeout`` (by its header stamp against the node's clock; stamped more
than that in the future of the clock too) or in another frame than
``map_frame``, it publishes zero velocity at its control rate and warns
(throttled). When the goal is reached it says so in the log
and on the latched ``goal_reached`` (``std_msgs/Bool``), and publishes zero
velocity until a new goal comes.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
import math
import sys
from typing import Any, NamedTuple, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dyngrid_ros.core.config import FLOAT_LIST, ParamInfo, shipped_path
from dyngrid_ros.core.params import param, ParamError, ParamSet, ParamSpec, unknown_names
from dyngrid_ros.core.vfh import Command, VFHParams, VFHPlanner
from dyngrid_ros.nodes.managed import Managed
from dyngrid_ros.nodes.ros_params import (declare_parameters, integers_as_doubles,
                                          parameter_lines, plain, run_node, stamp_seconds,
                                          StartupError, WarningThrottle)
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from std_msgs.msg import Bool

__all__ = ['AVOIDER_GROUPS', 'AVOIDER_PARAMETERS', 'AvoiderNode', 'AvoiderParams', 'LATCHED_QOS',
           'ManagedAvoiderNode', 'NODE_NAME', 'main', 'main_managed', 'usage']

NODE_NAME = 'dyngrid_avoider'

#: ``local_map`` as the mapper publishes it, and ``goal_reached``: reliable, latched.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Seconds between two warnings about the same kind of trouble.
WARN_PERIOD = 5.0
#: Period of ``/diagnostics`` (seconds, steady clock).
DIAGNOSTICS_PERIOD = 1.0
#: A map origin turned by more than this (rad) is refused: the planner reads the grid unrotated.
ORIGIN_YAW_LIMIT = 1e-3


@dataclass(frozen=True)
class AvoiderParams(ParamSet):
    """The node's own parameters (no prefix); the planner's are :class:`VFHParams`."""

    control_rate: float = param(10.0, 'rate of the cmd_vel publication (Hz)',
                                low=0.0, high=1000.0, low_open=True)
    input_timeout: float = param(
        1.0, 'a map or odometry older than this (s, by its stamp) stops the robot',
        low=0.0, high=3600.0, low_open=True)
    map_frame: str = param('odom', 'frame that local_map, odom and goal_pose must be in')
    cmd_vel_stamped: bool = param(False, 'publish geometry_msgs/TwistStamped on cmd_vel '
                                  'instead of Twist')
    base_frame: str = param('base_link', 'frame_id of a TwistStamped command')

    def _check_together(self) -> None:
        if not self.map_frame:
            self._refuse("map_frame='' is not allowed: expected a frame name")


#: The ``goal`` parameter: unset (or ``[]``) for none, else ``[x, y]`` in ``map_frame``.
GOAL = ParamInfo(FLOAT_LIST, [], ParamSpec(
    'goal [x, y] in map_frame (m); unset for none, [] clears it at run time (goal_pose sets '
    'one too)'))

#: The node's parameters as a user meets them: (heading, what the extras are for, names).
#: VFH+'s own first, then the extras, each group saying what it is for in its heading and,
#: as a prefix, in the description of each of its parameters (``ros2 param describe``); the
#: node's own last.
AVOIDER_GROUPS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("VFH+'s own (Ulrich and Borenstein 1998): the robot, the polar histogram and its "
     'thresholds, the valleys, the cost of a direction', '', (
         'vfh.robot_radius', 'vfh.safety_distance', 'vfh.sector_width', 'vfh.window_radius',
         'vfh.threshold_low', 'vfh.threshold_high', 'vfh.wide_valley', 'vfh.goal_weight',
         'vfh.heading_weight', 'vfh.previous_weight')),
    ('driving: the command from the chosen direction and the clearance ahead', '', (
        'vfh.max_speed', 'vfh.max_turn_rate', 'vfh.turn_gain', 'vfh.stop_distance',
        'vfh.slowdown_distance', 'vfh.goal_tolerance')),
    ('extra, for a sonar grid: which cells are obstacles', 'for a sonar grid', (
        'vfh.unknown_certainty', 'vfh.obstacle_certainty')),
    ('extra, for people and other moving things: seen farther, and coming before the map is '
     'sure of them', 'for moving things', (
         'vfh.moving_window', 'vfh.moving_memory', 'vfh.rise_value', 'vfh.rise_from',
         'vfh.rise_memory', 'vfh.rise_certainty')),
    ('extra, for a thin obstacle that a sonar map loses as the robot comes near: held for the '
     'clearance ahead', 'for obstacles a sonar map loses near the robot', ('vfh.hold_time',)),
    ('extra, for passing something moving on the side away from it (off by default)',
     'for passing something moving', ('vfh.pass_band', 'vfh.pass_window', 'vfh.pass_memory')),
    ('extra, for what the map does not show: a stall (driving on while the odometry stands '
     'still)', 'for what the map does not show', ('vfh.stall_time', 'vfh.stall_memory')),
    ('the node: its rate, its inputs, its frames and the goal', '', (
        'control_rate', 'input_timeout', 'map_frame', 'cmd_vel_stamped', 'base_frame', 'goal')),
)


def _avoider_parameters() -> dict[str, ParamInfo]:
    own = {cls.qualified(name): ParamInfo(*info)
           for cls in (AvoiderParams, VFHParams) for name, info in cls.specs().items()}
    own['goal'] = GOAL
    out = {}
    for _, purpose, names in AVOIDER_GROUPS:
        for name in names:
            info = own.pop(name)
            if purpose:
                info = info._replace(spec=replace(
                    info.spec, description=f'{purpose}: {info.spec.description}'))
            out[name] = info
    out.update(own)             # in no group yet: still declared (a test says to group it)
    return out


#: Every node parameter: name -> (type, default, spec), in the order of :data:`AVOIDER_GROUPS`.
AVOIDER_PARAMETERS: dict[str, ParamInfo] = _avoider_parameters()


def _goal_from(value: Any) -> tuple[float, float] | None:
    """Check a ``goal`` parameter value: ``[]`` is no goal, ``[x, y]`` a goal."""
    goal = list(value)
    if not goal:
        return None
    if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
        raise ParamError(f'goal={goal!r} is not allowed: expected [] or [x, y] (finite, m)')
    return float(goal[0]), float(goal[1])


def _yaw(x: float, y: float, z: float, w: float) -> float | None:
    """Yaw of a quaternion (normalised first), or None if it is zero or not finite."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        return None
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MapView(NamedTuple):
    """A received ``local_map`` as the plain values :class:`VFHPlanner` reads."""

    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int
    data: np.ndarray
    stamp: float
    frame_id: str


def map_view(msg: OccupancyGrid) -> MapView:
    """Convert an ``OccupancyGrid``; :class:`ValueError` (one line) if it cannot be used."""
    info = msg.info
    q = info.origin.orientation
    yaw = _yaw(q.x, q.y, q.z, q.w)
    if yaw is None or abs(yaw) > ORIGIN_YAW_LIMIT or abs(q.x) + abs(q.y) > ORIGIN_YAW_LIMIT:
        raise ValueError('its origin is rotated (only an axis-aligned grid is read)')
    if not (math.isfinite(info.resolution) and info.resolution > 0.0):
        raise ValueError(f'its resolution is {info.resolution}')
    data = np.frombuffer(msg.data, dtype=np.int8) if len(msg.data) else np.zeros(0, np.int8)
    if data.size != info.width * info.height or data.size == 0:
        raise ValueError(f'it holds {data.size} cells for {info.width}x{info.height}')
    p = info.origin.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise ValueError('its origin is not finite')
    return MapView(float(p.x), float(p.y), float(info.resolution), int(info.width),
                   int(info.height), data, stamp_seconds(msg.header.stamp), msg.header.frame_id)


class _Odometry(NamedTuple):
    pose: tuple[float, float, float]
    velocity: tuple[float, float]
    stamp: float
    frame_id: str


class AvoiderNode(Node):
    """
    The ``dyngrid_avoider`` node.

    :raises StartupError: if a parameter given at start-up is not allowed; the
        message is one line naming the parameter, its value and what is allowed.

    """

    #: Whether the node drives from its start; the managed node waits for its transitions.
    starts_active = True

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        # Every given parameter declared as given, to be read and checked (ros_params).
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(node_name, **kwargs)
        try:
            self._declare_parameters()
        except ParamError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        except StartupError:
            self.destroy_node()
            raise
        # What configure builds (the planner and the outputs) and activate starts.
        self.params: AvoiderParams | None = None
        self.planner: VFHPlanner | None = None
        self._active = False
        self._pending: tuple[AvoiderParams, VFHParams, tuple[float, float] | None] | None = None
        self._map: MapView | None = None
        self._map_problem: str | None = None
        self._odom: _Odometry | None = None
        self.goal: tuple[float, float] | None = None
        self.reached = False
        self.last: Command | None = None
        self.state = 'no_goal'
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warn = WarningThrottle(WARN_PERIOD)
        self.counts: Counter[str] = Counter()
        self._cmd_pub: Any = None
        self._reached_pub: Any = None
        self._diag_pub: Any = None
        self._subs: list[Any] = []
        self._control_timer: Any = None
        self._diag_timer: Any = None
        self.add_pre_set_parameters_callback(integers_as_doubles(self))
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if not self.starts_active:
            return
        try:
            self._configure()
        except ParamError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        self._activate()
        self.get_logger().info(
            f'VFH+ on local_map in {self.params.map_frame!r}, cmd_vel '
            f'({"TwistStamped" if self.params.cmd_vel_stamped else "Twist"}) at '
            f'{self.params.control_rate:g} Hz, '
            + ('no goal yet' if self.goal is None else f'goal {self._goal_words()}'))

    # -- states: configured (planner and outputs), active (inputs and control) --

    def _configure(self) -> None:
        """
        Check the parameters, build the planner and the outputs.

        :raises ParamError: naming the first bad parameter; nothing is built then.
        """
        self.params, vfh, goal = self._read_parameters(self._parameter_values())
        self.planner = VFHPlanner(vfh)
        self._make_cmd_publisher()
        self._reached_pub = self.create_publisher(Bool, 'goal_reached', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.set_goal(goal, 'the goal parameter')
        self._reached_pub.publish(Bool(data=False))

    def _activate(self) -> None:
        """Subscribe to the map, the odometry and the goal; start the control."""
        self._active = True
        self._subs = [
            self.create_subscription(OccupancyGrid, 'local_map', self._on_map, LATCHED_QOS),
            self.create_subscription(Odometry, 'odom', self._on_odometry,
                                     qos_profile_sensor_data),
            self.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, 10)]
        self._start_timer()
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics,
                                             clock=self._steady)

    def _deactivate(self) -> None:
        """Stop the robot (one zero command), the control and the inputs; the goal stays."""
        if self._active:
            self._publish(0.0, 0.0)
        self._active = False
        self._start_timer()
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = None
        # What was received is stale by the next activation.
        self._map = self._odom = self._map_problem = None

    def _cleanup(self) -> None:
        """Free the planner and the outputs (after :meth:`_deactivate`)."""
        if self._active:
            self._deactivate()
        for publisher in (self._cmd_pub, self._reached_pub, self._diag_pub):
            if publisher is not None:
                self.destroy_publisher(publisher)
        self._cmd_pub = self._reached_pub = self._diag_pub = None
        self.params = self.planner = None
        self.goal, self.reached = None, False

    # -- parameters -------------------------------------------------------

    def _declare_parameters(self) -> None:
        unknown = declare_parameters(self, AVOIDER_PARAMETERS)
        if unknown:
            # Refused as the mapper refuses them.
            raise unknown_names(unknown, list(AVOIDER_PARAMETERS), 'avoider --help and '
                                f'{shipped_path("config/avoider.yaml")}')

    def _parameter_values(self) -> dict[str, Any]:
        values = {}
        for name in AVOIDER_PARAMETERS:
            try:
                values[name] = plain(self.get_parameter(name).value)
            except ParameterUninitializedException:
                values[name] = []
        return values

    @staticmethod
    def _read_parameters(values: dict[str, Any]
                         ) -> tuple[AvoiderParams, VFHParams, tuple[float, float] | None]:
        own = {n: values[n] for n in AvoiderParams.specs()}
        prefix = VFHParams.prefix + '.'
        vfh = {n[len(prefix):]: v for n, v in values.items() if n.startswith(prefix)}
        return (AvoiderParams.from_mapping(own), VFHParams.from_mapping(vfh),
                _goal_from(values['goal']))

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole: open ranges and constraints between parameters."""
        changes = {p.name: plain(p.value) for p in parameters if p.name in AVOIDER_PARAMETERS}
        self._pending = None
        if not changes or self.params is None:
            # Not configured (a managed node): configure checks them.
            return SetParametersResult(successful=True)
        values = self._parameter_values()
        values.update(changes)
        try:
            self._pending = self._read_parameters(values)
        except ParamError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """Put an accepted change into effect."""
        pending, self._pending = self._pending, None
        names = {p.name for p in parameters}
        if pending is None or self.params is None or not names & AVOIDER_PARAMETERS.keys():
            return
        old, (self.params, vfh, goal) = self.params, pending
        if vfh != self.planner.params:
            self.planner = VFHPlanner(vfh)
        if old.control_rate != self.params.control_rate:
            self._start_timer()
        if old.cmd_vel_stamped != self.params.cmd_vel_stamped:
            self._make_cmd_publisher()
        if 'goal' in names:
            self.set_goal(goal, 'the goal parameter')
        changed = ', '.join(sorted(names & AVOIDER_PARAMETERS.keys()))
        self.get_logger().info(f'applied {changed}')

    # -- input ------------------------------------------------------------

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            self._map = map_view(msg)
            self._map_problem = None
        except ValueError as error:
            self._map = None
            self._map_problem = f'unusable local_map: {error}'
            self.counts['map_unusable'] += 1
        self.counts['maps'] += 1

    def _on_odometry(self, msg: Odometry) -> None:
        pose, q = msg.pose.pose, msg.pose.pose.orientation
        yaw = _yaw(q.x, q.y, q.z, q.w)
        values = (pose.position.x, pose.position.y, msg.twist.twist.linear.x,
                  msg.twist.twist.angular.z)
        if yaw is None or not all(math.isfinite(v) for v in values):
            self.counts['odom_unusable'] += 1
            self._throttled('odom_unusable', 'dropped odometry: its pose or twist is not '
                            'finite, or its quaternion is zero')
            return
        self._odom = _Odometry((pose.position.x, pose.position.y, yaw),
                               (msg.twist.twist.linear.x, msg.twist.twist.angular.z),
                               stamp_seconds(msg.header.stamp), msg.header.frame_id)
        self.counts['odoms'] += 1

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        p = msg.pose.position
        if frame not in ('', self.params.map_frame):
            self._throttled('goal_frame', f'ignored a goal_pose in {frame!r}: expected '
                            f'{self.params.map_frame!r} (map_frame)')
            return
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            self._throttled('goal_bad', 'ignored a goal_pose that is not finite')
            return
        self.set_goal((p.x, p.y), 'goal_pose')

    def set_goal(self, goal: tuple[float, float] | None, source: str) -> None:
        """Drive to ``goal`` (map frame), or stop if None; the hysteresis starts afresh."""
        self.goal = goal
        self.planner.reset()
        if self.reached:
            self._reached_pub.publish(Bool(data=False))
        self.reached = False
        if goal is not None:
            self.get_logger().info(f'new goal {self._goal_words()} from {source}')

    def _goal_words(self) -> str:
        return 'none' if self.goal is None else (
            f'({self.goal[0]:.3f}, {self.goal[1]:.3f}) in {self.params.map_frame!r}')

    # -- control ----------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def input_problem(self, now: float) -> tuple[str, str] | None:
        """Say why the map or the odometry cannot be used now: (key, one line), or None."""
        p = self.params
        if self._map_problem is not None:
            return 'map_unusable', self._map_problem
        checks = (('map', 'local_map', self._map), ('odom', 'odom', self._odom))
        for key, topic, got in checks:
            if got is None:
                return f'{key}_missing', f'no {topic} received yet'
            if got.frame_id != p.map_frame:
                return (f'{key}_frame', f'{topic} is in {got.frame_id!r}, expected '
                        f'{p.map_frame!r} (map_frame)')
            age = now - got.stamp
            if age > p.input_timeout:
                return (f'{key}_stale', f'the newest {topic} is {age:.2f} s old '
                        f'(input_timeout {p.input_timeout:g} s)')
            if age < -p.input_timeout:
                return (f'{key}_future', f'the newest {topic} is stamped {-age:.2f} s after '
                        'the clock of the node (use_sim_time on one side only?)')
        return None

    def _control(self) -> None:
        """Publish one command: the planner's, or zero if anything is missing."""
        command = None
        if self.goal is None:
            self.state = 'no_goal'
        elif self.reached:
            self.state = 'goal_reached'
        else:
            problem = self.input_problem(self._now())
            if problem is not None:
                self.state = 'no_input'
                self.counts[problem[0]] += 1
                self._throttled(problem[0], f'publishing zero velocity: {problem[1]}')
            else:
                command = self._plan()
        self.last = command
        if command is None:
            self._publish(0.0, 0.0)
        else:
            self._publish(command.v, command.w)

    def _plan(self) -> Command | None:
        odom = self._odom
        try:
            command = self.planner.command(self._map, odom.pose, self.goal, odom.velocity)
        except Exception as error:  # noqa: B902 - bad input must never stop the node
            self.state = 'error'
            self.counts['planner_error'] += 1
            self._throttled('planner_error', f'publishing zero velocity: the planner raised '
                            f'{type(error).__name__}: {error}')
            return None
        if command.state != self.state and command.state in ('blocked', 'stopped'):
            self.get_logger().info(f'{command.state}: clearance ahead {command.clearance:.2f} m'
                                   + (', no free direction' if command.state == 'blocked'
                                      else ''))
        self.state = command.state
        self.counts[command.state] += 1
        if command.state == 'goal_reached':
            self.reached = True
            x, y, _ = odom.pose
            self.get_logger().info(f'goal {self._goal_words()} reached at ({x:.3f}, {y:.3f})')
            self._reached_pub.publish(Bool(data=True))
        return command

    # -- output -----------------------------------------------------------

    def _make_cmd_publisher(self) -> None:
        if self._cmd_pub is not None:
            self.destroy_publisher(self._cmd_pub)
        kind = TwistStamped if self.params.cmd_vel_stamped else Twist
        self._cmd_pub = self.create_publisher(kind, 'cmd_vel', 10)

    def _start_timer(self) -> None:
        """Start the control timer anew if active; only stop it if not."""
        if self._control_timer is not None:
            self.destroy_timer(self._control_timer)
        self._control_timer = None
        if not self._active:
            return
        self._control_timer = self.create_timer(1.0 / self.params.control_rate, self._control)

    def _publish(self, v: float, w: float) -> None:
        twist = Twist()
        twist.linear.x = float(v)
        twist.angular.z = float(w)
        if self.params.cmd_vel_stamped:
            msg = TwistStamped(twist=twist)
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.params.base_frame
            self._cmd_pub.publish(msg)
        else:
            self._cmd_pub.publish(twist)
        self.counts['commands'] += 1

    def _throttled(self, key: str, text: str) -> None:
        """Warn about ``key`` at most once every :data:`WARN_PERIOD` seconds."""
        self._warn(self.get_logger(), key, text)

    def diagnostics(self) -> DiagnosticArray:
        """Build the status published on ``/diagnostics``."""
        now = self._now()
        last = self.last
        problem = None if self.goal is None or self.reached else self.input_problem(now)

        def age(got: Any) -> str:
            return 'never' if got is None else f'{now - got.stamp:.3f}'

        values = [
            ('state', self.state),
            ('goal', self._goal_words()),
            ('chosen direction (deg)', 'none' if last is None or last.direction is None
             else f'{math.degrees(last.direction):.1f}'),
            ('clearance ahead (m)', 'n/a' if last is None else f'{last.clearance:.3f}'),
            ('v (m/s)', f'{0.0 if last is None else last.v:.3f}'),
            ('w (rad/s)', f'{0.0 if last is None else last.w:.3f}'),
            ('map age (s)', age(self._map)),
            ('odometry age (s)', age(self._odom)),
            ('map frame', self.params.map_frame),
            ('commands published', self.counts['commands']),
            ('maps received', self.counts['maps']),
            ('odometry received', self.counts['odoms']),
        ]
        values += [(f'count.{k}', n) for k, n in sorted(self.counts.items())
                   if k not in ('commands', 'maps', 'odoms')]
        if problem is not None:
            level, message = DiagnosticStatus.WARN, f'zero velocity: {problem[1]}'
        elif self.state in ('blocked', 'stopped', 'error'):
            level, message = DiagnosticStatus.WARN, self.state
        else:
            level, message = DiagnosticStatus.OK, self.state
        out = DiagnosticArray()
        out.header.stamp = self.get_clock().now().to_msg()
        out.status = [DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: avoider', message=message,
            hardware_id='avoider', values=[KeyValue(key=k, value=str(v)) for k, v in values])]
        return out

    def _publish_diagnostics(self) -> None:
        self._diag_pub.publish(self.diagnostics())


class ManagedAvoiderNode(Managed, AvoiderNode, LifecycleNode):
    """
    The ``dyngrid_avoider`` node as a managed (lifecycle) node, for nav2's lifecycle manager.

    It starts unconfigured, with its parameters declared. ``configure`` checks
    them and builds the planner, ``cmd_vel``, ``goal_reached`` and
    ``/diagnostics``; ``activate`` subscribes to ``local_map``, ``odom`` and
    ``goal_pose`` and drives; ``deactivate`` publishes one zero command and
    stops (the goal kept); ``cleanup`` frees the planner and the outputs.
    """

    inactive_words = 'inactive: zero velocity published once, no more commands'
    cleaned_words = 'cleaned up: the planner freed'

    def _configured_words(self, _: object) -> str:
        return (f'VFH+ on local_map in {self.params.map_frame!r}, goal '
                f'{self._goal_words()}; activate to drive')

    def _active_words(self) -> str:
        return f'cmd_vel at {self.params.control_rate:g} Hz'


def usage(executable: str = 'avoider') -> str:
    """Say what the node does, its interface and every parameter with its default."""
    managed = executable.endswith('_managed')
    lines = [
        f'usage: {executable} [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]',
        '',
        'The dyngrid_ros avoider node: VFH+ obstacle avoidance on the local occupancy grid.',
        '',
    ]
    if managed:
        lines += [
            "A managed (lifecycle) node, for nav2's lifecycle manager (node_names: "
            f'[{NODE_NAME}]): it starts',
            'unconfigured; configure checks the parameters, activate drives, deactivate '
            'publishes zero velocity once',
            'and stops, cleanup frees the planner. `avoider` starts driving.',
            '',
        ]
    lines += [
        'subscribes  local_map     nav_msgs/OccupancyGrid, reliable, transient local',
        '            odom          nav_msgs/Odometry, sensor data QoS',
        '            goal_pose     geometry_msgs/PoseStamped in map_frame: a new goal',
        'publishes   cmd_vel       geometry_msgs/Twist (TwistStamped if cmd_vel_stamped)',
        '            goal_reached  std_msgs/Bool, reliable, transient local',
        '            /diagnostics  diagnostic_msgs/DiagnosticArray, 1 Hz',
    ]
    if managed:
        lines.append('service     ~/change_state, ~/get_state, ...  lifecycle_msgs: the '
                     'transitions')
    lines += [
        '',
        'Zero velocity without a goal, after the goal is reached, and while local_map or',
        'odom is missing, older than input_timeout or not in map_frame.',
        '',
        "parameters (name = default: description): VFH+'s own first, then the extras, each "
        "group saying what it is for, then the node's own:",
    ]
    for heading, _, names in AVOIDER_GROUPS:
        lines += [f' {heading}:'] + parameter_lines(
            {n: AVOIDER_PARAMETERS[n] for n in names})
    lines += ['', f'example: {executable} --ros-args -p goal:="[3.0, 0.5]" '
              '-p vfh.max_speed:=0.3']
    return '\n'.join(lines)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node; a bad parameter ends it with one line on stderr and status 2."""
    return run_node(NODE_NAME, AvoiderNode, usage, args)


def main_managed(args: Sequence[str] | None = None) -> int:
    """Run the managed node (``avoider_managed``): unconfigured until a lifecycle manager says."""
    return run_node(NODE_NAME, ManagedAvoiderNode, lambda: usage('avoider_managed'), args)


if __name__ == '__main__':
    sys.exit(main())
