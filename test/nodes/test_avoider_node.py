"""
The ``avoider`` node: its parameters in this process, its behaviour over real DDS.

The DDS tests start the node as a process of its own (the ``avoider`` console
script) on this run's ``ROS_DOMAIN_ID`` and play the mapper and the robot from
this process: they publish ``local_map``, ``odom`` and ``goal_pose`` and listen
to ``cmd_vel``, ``goal_reached`` and ``/diagnostics``.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
import subprocess
import time
from typing import Any, Callable, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from dyngrid_ros.nodes.avoider import AVOIDER_PARAMETERS, AvoiderNode, LATCHED_QOS, main
from dyngrid_ros.nodes.ros_params import StartupError
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from processes import command, stop
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_graph import RosGraph
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

pytestmark = [pytest.mark.ros]
slow = pytest.mark.slow

#: Simulated time (s) at which the sim-time test's /clock starts.
SIM_T0 = 1000.0
#: A bound on a wait for what takes a fraction of a second on an idle machine.
WAIT = 30.0


# -- the node in this process: parameters -------------------------------------------

def test_help_lists_the_interface_and_every_parameter(capsys):
    assert main(['--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: avoider')
    for name in ('local_map', 'odom', 'goal_pose', 'cmd_vel', 'goal_reached', '/diagnostics'):
        assert name in out
    for name, info in AVOIDER_PARAMETERS.items():
        line = next(line for line in out.splitlines() if line.startswith(f'  {name} = '))
        assert info.spec.description in line
    assert '  vfh.robot_radius = 0.27:' in out and '  input_timeout = 1.0:' in out


def test_parameters_in_groups_vfh_first_each_extra_saying_what_it_is_for(capsys):
    from dyngrid_ros.core.vfh import VFHParams
    from dyngrid_ros.nodes.avoider import AVOIDER_GROUPS, AvoiderParams

    grouped = [n for _, _, names in AVOIDER_GROUPS for n in names]
    every = [VFHParams.qualified(n) for n in VFHParams.specs()] + list(AvoiderParams.specs())
    assert sorted(grouped) == sorted(every + ['goal'])
    assert list(AVOIDER_PARAMETERS) == grouped
    assert AVOIDER_GROUPS[0][0].startswith("VFH+'s own")
    own = {VFHParams.qualified(n): spec for n, (_, _, spec) in VFHParams.specs().items()}
    for heading, purpose, names in AVOIDER_GROUPS:
        assert heading.startswith('extra, ') == bool(purpose), heading
        for name in names:
            if purpose:
                assert AVOIDER_PARAMETERS[name].spec.description == (
                    f'{purpose}: {own[name].description}')
    assert main(['--help']) == 0
    out = capsys.readouterr().out.splitlines()
    headings = [line.strip()[:-1] for line in out if line.startswith(' ') and not
                line.startswith('  ') and line.endswith(':')]
    assert headings == [h for h, _, _ in AVOIDER_GROUPS]


def test_parameters_declared_with_ranges(context):
    node = AvoiderNode(context=context)
    try:
        descriptor = node.describe_parameter('vfh.max_speed')
        assert descriptor.floating_point_range[0].to_value == 5.0
        assert 'forward speed' in descriptor.description
        assert node.goal is None
        assert node.set_parameters([Parameter('goal', value=[1.5, -0.5])])[0].successful
        assert node.goal == (1.5, -0.5)
        result = node.set_parameters([Parameter('goal', value=[1.5])])[0]
        assert not result.successful and result.reason.startswith('goal=[1.5]')
        result = node.set_parameters([Parameter('vfh.threshold_low', value=0.5)])[0]
        assert not result.successful and 'vfh.threshold_high=0.04' in result.reason
        assert node.planner.params.threshold_low == 0.02
        result = node.set_parameters_atomically([Parameter('vfh.threshold_low', value=0.5),
                                                 Parameter('vfh.threshold_high', value=0.9)])
        assert result.successful, result.reason
        assert (node.planner.params.threshold_low, node.planner.params.threshold_high) == (
            0.5, 0.9)
        assert node.goal == (1.5, -0.5)
        assert node.set_parameters([Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [])])[
            0].successful
        assert node.goal is None
    finally:
        node.destroy_node()


def test_goal_and_unknown_names_given_at_start_up(context, capfd):
    given = [Parameter('goal', value=[2.0, -1.0]), Parameter('vfh.max_speed', value=0.3),
             Parameter('qos_overrides./odom.depth', value=5)]
    node = AvoiderNode(context=context, parameter_overrides=given)
    try:
        assert node.goal == (2.0, -1.0)
        assert node.planner.params.max_speed == 0.3
        assert node.set_parameters([Parameter('goal', value=[0.5, 0.5])])[0].successful
        assert node.goal == (0.5, 0.5)
    finally:
        node.destroy_node()
    assert 'unknown' not in capfd.readouterr().err
    given = [Parameter('no_such_thing', value=1), Parameter('vfh.max_sped', value=0.3)]
    with pytest.raises(StartupError) as error:
        AvoiderNode(context=context, parameter_overrides=given)
    assert str(error.value).startswith(
        'unknown parameters no_such_thing, vfh.max_sped (did you mean vfh.max_speed?): refused')
    assert 'avoider --help' in str(error.value)


@pytest.mark.parametrize('override, words', [
    (('vfh.robot_radius', -0.1), ['vfh.robot_radius=-0.1', 'out of range']),
    (('vfh.sector_width', 7.0), ['vfh.sector_width=7.0', 'divides 360']),
    (('control_rate', 'fast'), ["control_rate='fast'", 'wrong type', 'a number']),
    (('goal', [1.0, 2.0, 3.0]), ['goal=[1.0, 2.0, 3.0]', '[x, y]']),
    (('map_frame', ''), ["map_frame=''"]),
])
def test_bad_value_at_start_up_in_process(override, words, context):
    with pytest.raises(StartupError) as error:
        name, value = override
        AvoiderNode(context=context, parameter_overrides=[Parameter(name, value=value)])
    text = str(error.value)
    assert '\n' not in text
    assert all(w in text for w in words), text


# -- the node as a process, over DDS ------------------------------------------------

@contextlib.contextmanager
def avoider(env: dict[str, str], log: Path, *params: str) -> Iterator[subprocess.Popen]:
    """Run the node with ``-p`` parameters; its output goes to ``log``."""
    cmd = command('avoider') + ['--ros-args']
    for p in params:
        cmd += ['-p', p]
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


def stamp_now(header: Any, frame: str) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(time.time_ns(), 10**9)
    header.frame_id = frame


def free_map(frame: str = 'odom', *, wall_x: float | None = None) -> OccupancyGrid:
    """Give a 6 m square grid around the origin seen empty, with a wall at x = ``wall_x``."""
    n, res = 120, 0.05
    cells = np.full((n, n), 10, dtype=np.int8)
    if wall_x is not None:
        cells[30:90, round((wall_x + 3.0) / res)] = 100
    msg = OccupancyGrid()
    stamp_now(msg.header, frame)
    msg.info.resolution = res
    msg.info.width = msg.info.height = n
    msg.info.origin.position.x = msg.info.origin.position.y = -3.0
    msg.info.origin.orientation.w = 1.0
    msg.data = cells.tobytes()
    return msg


def odometry(x: float = 0.0, y: float = 0.0, frame: str = 'odom') -> Odometry:
    msg = Odometry()
    stamp_now(msg.header, frame)
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.w = 1.0
    return msg


# -- the node in this process: zero velocity on every bad input -----------------------

class _Raising:
    """A planner that fails on every call, as a bug in it would."""

    params = None

    def reset(self) -> None:
        pass

    def command(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError('a planner bug')


def _stamped(msg: Any, offset: float = 0.0, frame: str = 'odom') -> Any:
    sec, nsec = divmod(time.time_ns() + round(offset * 1e9), 10**9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    msg.header.frame_id = frame
    return msg


def _unusable_map() -> OccupancyGrid:
    msg = free_map()
    msg.info.resolution = 0.0
    return msg


def _zero_quaternion() -> Odometry:
    msg = odometry()
    msg.pose.pose.orientation.w = 0.0
    return msg


#: What breaks, as (the map, the odometry) the robot side sends from then on, and words
#: of the node's diagnostic message. Stale and future by 5 s with input_timeout 0.5 s.
OLD, AHEAD = ' s old (input_timeout 0.5 s)', ' s after the clock of the node'
BAD_INPUTS = {
    'stale map': (lambda: _stamped(free_map(), -5.0), odometry, ('local_map is', OLD)),
    'future map': (lambda: _stamped(free_map(), 5.0), odometry, ('local_map is', AHEAD)),
    'map in another frame': (lambda: free_map('map'), odometry, ("local_map is in 'map'",)),
    'unusable map': (_unusable_map, odometry, ('unusable local_map: its resolution is 0.0',)),
    'stale odometry': (free_map, lambda: _stamped(odometry(), -5.0), ('odom is', OLD)),
    'future odometry': (free_map, lambda: _stamped(odometry(), 5.0), ('odom is', AHEAD)),
    'odometry in another frame': (free_map, lambda: odometry(frame='map'),
                                  ("odom is in 'map'",)),
    # Dropped: the last usable odometry grows old.
    'unusable odometry': (free_map, _zero_quaternion, ('the newest odom is', OLD)),
    'no more map': (None, odometry, ('the newest local_map is', OLD)),
    'planner raises': (free_map, odometry, ('error',)),
}


@pytest.mark.parametrize('bad', list(BAD_INPUTS))
def test_every_bad_input_gives_zero_velocity(bad, context):
    # Driving on good inputs first (so that zero is the node's answer to the bad
    # one), then the bad input: zero from then on, and the diagnostics say why.
    node = AvoiderNode(context=context, parameter_overrides=[
        Parameter('goal', value=[2.0, 0.0]), Parameter('control_rate', value=50.0),
        Parameter('input_timeout', value=0.5), Parameter('vfh.stall_time', value=0.0)])
    peer = rclpy.create_node('test_avoider_peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        executor.add_node(node)
        executor.add_node(peer)
        map_pub = peer.create_publisher(OccupancyGrid, 'local_map', LATCHED_QOS)
        odom_pub = peer.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        commands: list[tuple[float, float]] = []
        peer.create_subscription(Twist, 'cmd_vel',
                                 lambda m: commands.append((m.linear.x, m.angular.z)), 10)
        inputs: list[Any] = [free_map, odometry]
        peer.create_timer(0.02, lambda: [pub.publish(make()) for pub, make in
                                         zip((map_pub, odom_pub), inputs) if make is not None])

        def spin_until(done: Callable[[], bool], what: str) -> None:
            end = time.monotonic() + WAIT
            while not done():
                assert time.monotonic() < end, f'{what} within {WAIT} s ({bad})'
                executor.spin_once(timeout_sec=0.02)

        spin_until(lambda: commands and commands[-1][0] > 0.1, 'driving on good inputs')
        make_map, make_odom, words = BAD_INPUTS[bad]
        inputs[:] = [make_map, make_odom]
        if bad == 'planner raises':
            node.planner = _Raising()
        spin_until(lambda: commands[-1] == (0.0, 0.0), 'zero velocity')
        start = len(commands)
        spin_until(lambda: len(commands) >= start + 10, 'ten more commands')
        assert all(c == (0.0, 0.0) for c in commands[start:]), commands[start:]
        status = node.diagnostics().status[0]
        assert status.level == status.WARN
        assert all(w in status.message for w in words), status.message
        assert node.last is None            # the command published is not a planner's
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()


class Robot(RosGraph):
    """This process's side: plays mapper and robot, records what the node publishes."""

    def __init__(self, stamped: bool = False) -> None:
        super().__init__('test_avoider_robot')
        self.commands: list[tuple[float, float, float]] = []
        self.reached: list[bool] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'local_map', LATCHED_QOS)
        self.odom_pub = self.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', 10)
        kind = TwistStamped if stamped else Twist

        def on_cmd(msg: Any) -> None:
            twist = msg.twist if stamped else msg
            self.commands.append((time.monotonic(), twist.linear.x, twist.angular.z))

        self.node.create_subscription(kind, 'cmd_vel', on_cmd, 10)
        self.node.create_subscription(Bool, 'goal_reached', lambda m: self.reached.append(m.data),
                                      LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.diagnostics.append, 10)
        self.odom_at: tuple[float, float] | None = None
        self.map: Callable[[], OccupancyGrid] | None = None
        # With sim_start set: /clock from SIM_T0 on, inputs stamped on it.
        self.sim_start: float | None = None
        self.map_on_wall_time = False
        self.clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self.node.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        sim = None
        if self.sim_start is not None:
            sim = SIM_T0 + time.monotonic() - self.sim_start
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(round(sim * 1e9), 10**9)
            self.clock_pub.publish(clock)
        if self.odom_at is not None:
            msg = odometry(*self.odom_at)
            if sim is not None:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(sim * 1e9), 10**9)
            self.odom_pub.publish(msg)
        if self.map is not None:
            msg = self.map()
            if sim is not None and not self.map_on_wall_time:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(sim * 1e9), 10**9)
            self.map_pub.publish(msg)

    def wait(self, done: Callable[[], bool], what: str, log: Path, timeout: float = WAIT) -> None:
        """Spin until ``done()``; fail naming ``what`` only past ``timeout`` seconds."""
        assert self.spin_until(done, timeout), (
            f'{what} within {timeout} s; node log:\n' + log.read_text())

    def next_commands(self, n: int, log: Path) -> list[tuple[float, float]]:
        """Give the next ``n`` commands the node publishes, (v, w) each."""
        start = len(self.commands)
        self.wait(lambda: len(self.commands) >= start + n, f'{n} commands', log)
        return [(v, w) for _, v, w in self.commands[start:start + n]]

    def wait_log(self, words: str, log: Path) -> None:
        """Spin until the node has said ``words`` in its log (it has acted on an input)."""
        self.wait(lambda: words in log.read_text(), repr(words), log)

    def send_goal(self, x: float, y: float, frame: str = 'odom') -> None:
        msg = PoseStamped()
        stamp_now(msg.header, frame)
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)


@pytest.fixture
def robot() -> Iterator[Robot]:
    r = Robot()
    try:
        yield r
    finally:
        r.close()


def zero(commands: list[tuple[float, float]]) -> bool:
    return bool(commands) and all(c == (0.0, 0.0) for c in commands)


def is_zero(command: tuple[float, float, float]) -> bool:
    return command[1:] == (0.0, 0.0)


@slow
def test_inputs_missing_or_stale_give_zero_and_a_goal_drives_it(ros_env, robot, tmp_path):
    log = tmp_path / 'avoider.log'
    # The fake robot never moves: no stall memory, which would stop it after 1 s.
    with avoider(ros_env, log, 'goal:=[2.0, 0.0]', 'control_rate:=20.0',
                 'vfh.stall_time:=0.0') as proc:
        robot.wait(lambda: len(robot.commands) >= 3, 'cmd_vel', log)
        assert robot.reached and robot.reached[-1] is False

        # No map, no odometry: zero at the control rate.
        assert zero(robot.next_commands(12, log))

        # Odometry only: still zero.
        robot.odom_at = (0.0, 0.0)
        robot.wait(lambda: any(s.values and {k.key: k.value for k in s.values}.get(
            'odometry received', '0') != '0' for d in robot.diagnostics for s in d.status),
            'the node saying it got odometry', log)
        assert zero(robot.next_commands(5, log))

        # Both fresh: it drives straight to the goal.
        robot.map = free_map
        robot.wait(lambda: any(v > 0.1 for _, v, _ in robot.commands[-3:]), 'a forward command',
                   log)
        v, w = robot.next_commands(1, log)[0]
        assert v > 0.1 and abs(w) < 1e-6

        # The odometry stops: zero once it is older than input_timeout, and zero it stays.
        robot.odom_at = None
        robot.wait(lambda: is_zero(robot.commands[-1]), 'zero after the odometry stopped', log)
        assert zero(robot.next_commands(5, log))

        # Odometry back: driving again; then the map stops: zero again.
        robot.odom_at = (0.0, 0.0)
        robot.wait(lambda: robot.commands[-1][1] > 0.1, 'driving with odometry back', log)
        robot.map = None
        robot.wait(lambda: is_zero(robot.commands[-1]), 'zero after the map stopped', log)
        assert zero(robot.next_commands(5, log))

        # A map in another frame: zero.
        robot.map = lambda: free_map('map')
        robot.wait_log("local_map is in 'map', expected 'odom'", log)
        assert zero(robot.next_commands(5, log))
        assert proc.poll() is None
    text = log.read_text()
    for words in ('no local_map received yet', 'the newest odom is', 'the newest local_map is'):
        assert words in text, text


@slow
def test_goal_pose_drives_it_and_goal_reached_stops_it(ros_env, robot, tmp_path):
    log = tmp_path / 'avoider.log'
    # The fake robot moves only when told to: no stall memory, which would turn it away.
    with avoider(ros_env, log, 'control_rate:=20.0', 'vfh.stall_time:=0.0'):
        robot.odom_at = (0.0, 0.0)
        robot.map = free_map
        robot.wait(lambda: len(robot.commands) >= 3, 'cmd_vel', log)
        assert zero(robot.next_commands(5, log))           # no goal yet

        # A goal to the left: it turns left; a goal in another frame is ignored.
        robot.wait(lambda: robot.node.count_subscribers('goal_pose') > 0, 'goal_pose matched',
                   log)
        robot.send_goal(0.0, 2.0, frame='map')
        robot.wait_log("ignored a goal_pose in 'map'", log)
        assert zero(robot.next_commands(5, log))
        robot.send_goal(0.0, 2.0)
        robot.wait(lambda: robot.commands[-1][2] > 0.5, 'a left turn', log)

        # The robot arrives: goal_reached, zero from then on.
        robot.odom_at = (0.05, 1.9)
        robot.wait(lambda: robot.reached[-1:] == [True], 'goal_reached', log)
        robot.odom_at = (0.0, 0.0)                      # even if it is pushed away
        robot.next_commands(2, log)                     # (one may have been on its way)
        assert zero(robot.next_commands(8, log))

        # A new goal: goal_reached false, driving again; diagnostics say why.
        robot.send_goal(2.0, 0.0)
        robot.wait(lambda: robot.commands[-1][1] > 0.1, 'driving again', log)
        assert robot.reached[-1] is False
        robot.wait(lambda: any({k.key: k.value for k in s.values}.get('state') == 'driving'
                               for d in robot.diagnostics for s in d.status),
                   'diagnostics saying driving', log)
        status = [s for d in robot.diagnostics for s in d.status
                  if {k.key: k.value for k in s.values}.get('state') == 'driving'][-1]
        values = {k.key: k.value for k in status.values}
        assert status.name == '/dyngrid_avoider: avoider'
        assert status.level == status.OK
        assert float(values['chosen direction (deg)']) == pytest.approx(0.0, abs=0.01)
        assert float(values['clearance ahead (m)']) > 1.0
        # The inputs were fresh (input_timeout 1 s) when it drove.
        assert float(values['map age (s)']) < 1.0 and float(values['odometry age (s)']) < 1.0
        assert values['goal'] == "(2.000, 0.000) in 'odom'"
    text = log.read_text()
    assert 'reached at (0.050, 1.900)' in text


@slow
def test_wall_ahead_stops_forward_motion(ros_env, robot, tmp_path):
    # A wall 0.35 m ahead of the centre (0.09 m ahead of the body): no forward motion.
    log = tmp_path / 'avoider.log'
    with avoider(ros_env, log, 'goal:=[2.0, 0.0]', 'control_rate:=20.0'):
        robot.odom_at = (0.0, 0.0)
        robot.map = lambda: free_map(wall_x=0.35)
        robot.wait(lambda: robot.commands and robot.commands[-1][2] != 0.0, 'a turn', log)
        turning = robot.next_commands(8, log)
        assert all(v == 0.0 and abs(w) > 0.1 for v, w in turning), turning
    assert 'stopped: clearance ahead 0.0' in log.read_text()


@slow
def test_sim_time(ros_env, robot, tmp_path):
    log = tmp_path / 'avoider.log'
    with avoider(ros_env, log, 'use_sim_time:=true', 'goal:=[2.0, 0.0]'):
        robot.sim_start = time.monotonic()
        robot.odom_at = (0.0, 0.0)
        robot.map = free_map
        robot.wait(lambda: any(v > 0.1 for _, v, _ in robot.commands),
                   'a forward command on sim time', log)
        # A map stamped on wall time is ~1.8e9 s in the future of the sim clock: zero.
        robot.map_on_wall_time = True
        robot.wait_log('after the clock of the node (use_sim_time on one side only?)', log)
        robot.wait(lambda: is_zero(robot.commands[-1]), 'zero on a map from the future', log)
        assert zero(robot.next_commands(5, log))


@slow
def test_stamped_commands(ros_env, tmp_path):
    log = tmp_path / 'avoider.log'
    robot = Robot(stamped=True)
    try:
        with avoider(ros_env, log, 'goal:=[2.0, 0.0]', 'cmd_vel_stamped:=true'):
            robot.odom_at = (0.0, 0.0)
            robot.map = free_map
            robot.wait(lambda: any(v > 0.1 for _, v, _ in robot.commands),
                       'a TwistStamped forward command', log)
    finally:
        robot.close()


@slow
def test_bad_start_up_parameter_exits_2(ros_env):
    done = subprocess.run(command('avoider') + ['--ros-args', '-p', 'vfh.stop_distance:=-1.0'],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'dyngrid_avoider: error: vfh.stop_distance=-1.0 is out of range: expected a number '
        'in [0.0, 5.0]']


@slow
@pytest.mark.parametrize('given', ['-p', '--params-file'])
def test_empty_goal_at_start_up_exits_2_naming_it(given, ros_env, tmp_path):
    # rcl gives [] no type: rclpy's own error was a traceback naming no parameter.
    if given == '--params-file':
        path = tmp_path / 'goal.yaml'
        path.write_text('dyngrid_avoider:\n  ros__parameters:\n    goal: []\n')
        args = ['--params-file', str(path)]
    else:
        args = ['-p', 'goal:=[]']
    done = subprocess.run(command('avoider') + ['--ros-args'] + args,
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'dyngrid_avoider: error: goal=[] cannot be given at start-up (ROS cannot tell the '
        'type of an empty list): leave goal out for its default']


def test_params_file_holds_every_parameter_at_its_default():
    from dyngrid_ros.core.config import load_params_file

    path = Path(__file__).resolve().parents[2] / 'config' / 'avoider.yaml'
    values = load_params_file(path, 'dyngrid_avoider')
    expected = {name: info.default for name, info in AVOIDER_PARAMETERS.items() if name != 'goal'}
    assert values == expected
