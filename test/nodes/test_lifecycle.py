"""
The managed nodes (``mapper_managed``, ``avoider_managed``), driven as a lifecycle manager does.

Each test starts the node as a process of its own and, from this process,
calls its lifecycle services (``~/change_state``, ``~/get_state``) over DDS
on this run's ``ROS_DOMAIN_ID``, feeds it and listens to what it publishes;
what it subscribes to and publishes is read from the ROS graph.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
import subprocess
import time
from typing import Any, Callable, Iterator

from dyngrid_ros.core.ring import PIONEER_16
from geometry_msgs.msg import Twist
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from processes import command, stop
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from ros_graph import LATCHED, RosGraph, WAIT
from sensor_msgs.msg import Range

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: The sonar that sees the obstacle, and how far.
SONAR, RANGE = 3, 1.5
#: Long enough for several publications at the nodes' 10 Hz, to see that none comes.
QUIET = 1.5


@contextlib.contextmanager
def managed(name: str, env: dict[str, str], log: Path, *params: str
            ) -> Iterator[subprocess.Popen]:
    """Run the managed node ``name`` with ``-p`` parameters; its output goes to ``log``."""
    cmd = command(name) + ['--ros-args']
    for p in params:
        cmd += ['-p', p]
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


def _stamp(header: Any, frame: str = 'odom') -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(time.time_ns(), 10**9)
    header.frame_id = frame


class Manager(RosGraph):
    """This process's side: a lifecycle manager's calls, the robot's inputs, what comes out."""

    def __init__(self, node_name: str, log: Path) -> None:
        super().__init__('test_lifecycle_manager')
        self.target = f'/{node_name}'
        self.log = log
        self.grids: list[OccupancyGrid] = []
        self.commands: list[Twist] = []
        self.node.create_subscription(OccupancyGrid, '/local_map', self.grids.append, LATCHED)
        self.node.create_subscription(Twist, '/cmd_vel', self.commands.append, 10)
        self.odom_pub = self.node.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
        self.range_pub = self.node.create_publisher(Range, f'/sonar_{SONAR}',
                                                    qos_profile_sensor_data)
        self.map_pub = self.node.create_publisher(OccupancyGrid, '/local_map', LATCHED)
        self.feed_ring = False
        self.feed_map = False
        self.node.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        """Odometry at the origin always; an echo and a free map when asked."""
        odom = Odometry()
        _stamp(odom.header)
        odom.child_frame_id = 'base_link'
        odom.pose.pose.orientation.w = 1.0
        self.odom_pub.publish(odom)
        if self.feed_ring:
            reading = Range(radiation_type=Range.ULTRASOUND, field_of_view=0.3, min_range=0.1,
                            max_range=5.0, range=RANGE)
            _stamp(reading.header, f'sonar_{SONAR}')
            self.range_pub.publish(reading)
        if self.feed_map:
            self.map_pub.publish(free_map())

    def expect(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``done()`` holds; fail past ``timeout`` with ``what`` and the node's log."""
        assert self.spin_until(done, timeout), f'{what} within {timeout} s; node log:\n' + \
            self.log.read_text()

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = WAIT) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            self.expect(client.service_is_ready, timeout, f'service {name}')
            future = client.call_async(request)
            self.expect(future.done, timeout, f'an answer of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def state(self) -> str:
        return self.call(GetState, f'{self.target}/get_state',
                         GetState.Request()).current_state.label

    def transition(self, transition: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition
        return self.call(ChangeState, f'{self.target}/change_state', request).success

    def set_parameter(self, name: str, value: float) -> bool:
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        return self.call(SetParameters, f'{self.target}/set_parameters',
                         request).results[0].successful

    # -- the graph ----------------------------------------------------------

    def _graph_name(self) -> str:
        """Give the node's name once this process's graph has it (its services may come first)."""
        name = self.target.rpartition('/')[2]
        self.expect(lambda: name in self.node.get_node_names(), WAIT, f'{name} on the graph')
        return name

    def subscriptions(self) -> list[str]:
        """Give the topics the node subscribes to (a graph query)."""
        return sorted(topic for topic, _ in
                      self.node.get_subscriber_names_and_types_by_node(self._graph_name(), '/'))

    def publishes(self, topic: str) -> bool:
        return topic in {t for t, _ in self.node.get_publisher_names_and_types_by_node(
            self._graph_name(), '/')}


def free_map() -> OccupancyGrid:
    """Give a 6 m square grid around the origin, seen empty."""
    n, res = 120, 0.05
    msg = OccupancyGrid()
    _stamp(msg.header)
    msg.info.resolution = res
    msg.info.width = msg.info.height = n
    msg.info.origin.position.x = msg.info.origin.position.y = -3.0
    msg.info.origin.orientation.w = 1.0
    msg.data = np.full(n * n, 10, dtype=np.int8).tobytes()
    return msg


def echo_value(grid: OccupancyGrid) -> int:
    """Give the published value of the cell where the echo of the fed sonar is."""
    pose = PIONEER_16[SONAR]
    x = pose.x + (RANGE + 0.02) * math.cos(pose.yaw)
    y = pose.y + (RANGE + 0.02) * math.sin(pose.yaw)
    info = grid.info
    col = int(math.floor((x - info.origin.position.x) / info.resolution))
    row = int(math.floor((y - info.origin.position.y) / info.resolution))
    return int(np.frombuffer(grid.data, dtype=np.int8)[row * info.width + col])


@pytest.fixture
def manager(request, tmp_path) -> Iterator[Manager]:
    m = Manager(request.param, tmp_path / 'node.log')
    try:
        yield m
    finally:
        m.close()


@pytest.mark.parametrize('manager', ['dyngrid_mapper'], indirect=True)
def test_the_mapper_publishes_only_while_active_and_cleanup_leaves_nothing(ros_env, manager):
    m = manager
    ring = {f'/sonar_{i}' for i in range(16)} | {'/odom'}
    with managed('mapper_managed', ros_env, m.log, 'size:=150.0', 'resolution:=0.01') as proc:
        assert m.state() == 'unconfigured'
        assert m.subscriptions() == [] and not m.publishes('/local_map')

        # configure checks the parameters: 15,000 cells a side fails, and says why.
        assert not m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.state() == 'unconfigured'
        assert 'cannot configure: size=150.0 and resolution=0.01' in m.log.read_text()
        assert m.set_parameter('size', 10.0) and m.set_parameter('resolution', 0.05)

        # Configured: the grid and local_map exist, nothing is read nor published.
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.state() == 'inactive'
        m.expect(lambda: m.publishes('/local_map'), WAIT, 'local_map advertised')
        m.feed_ring = True
        m.spin_for(QUIET)
        assert m.grids == [] and m.subscriptions() == []

        # Active: it reads the ring and the odometry, and maps the echo.
        assert m.transition(Transition.TRANSITION_ACTIVATE)
        assert m.state() == 'active'
        m.expect(lambda: ring <= set(m.subscriptions()), WAIT, 'subscribed to the ring')
        m.expect(lambda: m.grids and echo_value(m.grids[-1]) > 50, 30, 'the echo mapped')
        mapped = echo_value(m.grids[-1])

        # Inactive: no reading, no map; the grid is kept.
        assert m.transition(Transition.TRANSITION_DEACTIVATE)
        assert m.state() == 'inactive'
        m.expect(lambda: not set(m.subscriptions()) & ring, WAIT, 'unsubscribed')
        m.spin_for(0.3)                 # what was on its way before the transition
        published = len(m.grids)
        m.spin_for(QUIET)
        assert len(m.grids) == published, 'local_map published while inactive'
        m.feed_ring = False
        assert m.transition(Transition.TRANSITION_ACTIVATE)
        m.expect(lambda: len(m.grids) > published, WAIT, 'local_map again once active')
        assert echo_value(m.grids[published]) >= mapped - 5, 'the grid was not kept'

        # Cleaned up: no subscription, no publisher of local_map, no ~/clear.
        assert m.transition(Transition.TRANSITION_DEACTIVATE)
        assert m.transition(Transition.TRANSITION_CLEANUP)
        assert m.state() == 'unconfigured'
        m.expect(lambda: m.subscriptions() == [] and not m.publishes('/local_map'), WAIT,
                 'nothing left after cleanup')
        services = {s for s, _ in m.node.get_service_names_and_types_by_node(
            'dyngrid_mapper', '/')}
        assert '/dyngrid_mapper/clear' not in services
        assert '/dyngrid_mapper/change_state' in services

        # Configured and active again: a fresh grid, without the echo of before.
        m.grids.clear()
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.transition(Transition.TRANSITION_ACTIVATE)
        m.expect(lambda: m.grids, WAIT, 'local_map after a new configure')
        assert echo_value(m.grids[0]) == -1, 'cleanup did not free the grid'
        assert proc.poll() is None


@pytest.mark.parametrize('manager', ['dyngrid_avoider'], indirect=True)
def test_the_avoider_drives_only_while_active_and_stops_on_deactivate(ros_env, manager):
    m = manager
    inputs = {'/local_map', '/odom', '/goal_pose'}
    with managed('avoider_managed', ros_env, m.log, 'goal:=[2.0, 0.0]') as proc:
        m.feed_map = True
        assert m.state() == 'unconfigured'
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        m.expect(lambda: m.publishes('/cmd_vel'), WAIT, 'cmd_vel advertised')
        m.spin_for(QUIET)
        assert m.commands == [] and m.subscriptions() == []

        assert m.transition(Transition.TRANSITION_ACTIVATE)
        m.expect(lambda: inputs <= set(m.subscriptions()), WAIT, 'subscribed')
        m.expect(lambda: any(c.linear.x > 0.0 for c in m.commands), 30, 'driving')

        assert m.transition(Transition.TRANSITION_DEACTIVATE)
        m.spin_for(0.3)
        assert m.commands[-1].linear.x == 0.0 and m.commands[-1].angular.z == 0.0, \
            'no zero velocity on deactivate'
        sent = len(m.commands)
        m.spin_for(QUIET)
        assert len(m.commands) == sent, 'cmd_vel published while inactive'

        assert m.transition(Transition.TRANSITION_CLEANUP)
        m.expect(lambda: m.subscriptions() == [] and not m.publishes('/cmd_vel'), WAIT,
                 'nothing left after cleanup')
        assert m.state() == 'unconfigured' and proc.poll() is None
