"""
This process's side of the DDS tests: a node of its own that listens, publishes and calls.

:class:`RosGraph` is an rclpy node in a context of its own with an executor and
event-driven waits (:meth:`RosGraph.spin_until`: until a condition holds, failing
only past a bound that a loaded machine does not reach). :class:`Listener` is
the one that listens to the ``mapper`` node (``local_map``, ``/diagnostics``,
its services); ``conftest.py`` gives it as the ``listener`` fixture. The
helpers below start the mapper node and ``test/scene_player.py`` as processes.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable, Iterator, NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from dyngrid_ros.core.ring import PIONEER_16
from nav_msgs.msg import OccupancyGrid
import numpy as np
from processes import stop
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

HERE = Path(__file__).resolve().parent
PLAYER = HERE / 'scene_player.py'
NODE = 'dyngrid_mapper'
#: The mapper node's command line.
MAPPER = [sys.executable, '-m', 'dyngrid_ros.nodes.mapper']
#: A bound on waits for something that happens within a second on an idle machine.
WAIT = 30.0
THETA = 0.95
#: Published value at or below which a cell shows a hole (belief <= -theta), SPEC §2.
HOLE_VALUE = round(50 * (1 - THETA))
OCCUPIED_VALUE = 65
FREE_VALUE = 25
#: The QoS of ``local_map`` and other latched topics.
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RosGraph:
    """An rclpy node of this process, in a context of its own, with event-driven waits."""

    def __init__(self, name: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT) -> bool:
        """Spin until ``done()`` holds (True) or ``timeout`` seconds have passed (False)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` (to let messages in flight arrive; never a synchronisation)."""
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Grid(NamedTuple):
    """One received ``local_map``."""

    received: float
    stamp_ns: int
    load_ns: int
    origin_x: float
    origin_y: float
    resolution: float
    cells: np.ndarray       # (height, width) int8, row 0 at the lowest y
    frame_id: str

    def value_at(self, x: float, y: float) -> int:
        col = int(math.floor((x - self.origin_x) / self.resolution))
        row = int(math.floor((y - self.origin_y) / self.resolution))
        return int(self.cells[row, col])


class Listener(RosGraph):
    """The mapper node's other side: its grids, its diagnostics and its services."""

    def __init__(self, namespace: str = '') -> None:
        super().__init__('test_listener')
        self.namespace = namespace
        self.grids: list[Grid] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(OccupancyGrid, f'{namespace}/local_map', self._on_grid,
                                      LATCHED)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.diagnostics.append, 10)

    def _on_grid(self, msg: OccupancyGrid) -> None:
        info = msg.info
        cells = np.frombuffer(msg.data, dtype=np.int8)
        self.grids.append(Grid(
            time.monotonic(), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
            info.map_load_time.sec * 10**9 + info.map_load_time.nanosec,
            info.origin.position.x, info.origin.position.y, info.resolution,
            cells.reshape(info.height, info.width).copy(), msg.header.frame_id))

    def wait_grids(self, more: int = 1, timeout: float = WAIT) -> Grid:
        n = len(self.grids) + more
        assert self.spin_until(lambda: len(self.grids) >= n, timeout), 'no local_map received'
        return self.grids[-1]

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = WAIT) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            assert self.spin_until(client.service_is_ready, timeout), f'no service {name}'
            future = client.call_async(request)
            assert self.spin_until(future.done, timeout), f'{name} did not answer'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, name: str, value: Any) -> Any:
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=_value(value))])
        return self.call(SetParameters, f'{self.namespace}/{NODE}/set_parameters',
                         request).results[0]

    def get_parameter(self, name: str) -> Any:
        response = self.call(GetParameters, f'{self.namespace}/{NODE}/get_parameters',
                             GetParameters.Request(names=[name]))
        v = response.values[0]
        return {ParameterType.PARAMETER_STRING: v.string_value,
                ParameterType.PARAMETER_DOUBLE: v.double_value,
                ParameterType.PARAMETER_INTEGER: v.integer_value}.get(v.type)

    def statuses(self, timeout: float = WAIT) -> dict[str, Any]:
        """Give the node's statuses of its next ``/diagnostics``, by name (without the node's)."""
        n = len(self.diagnostics)
        prefix = f'{self.namespace}/{NODE}: '
        assert self.spin_until(lambda: any(
            s.name.startswith(prefix) for d in self.diagnostics[n:] for s in d.status),
            timeout), 'no /diagnostics of the node'
        array = next(d for d in self.diagnostics[n:]
                     if any(s.name.startswith(prefix) for s in d.status))
        return {s.name[len(prefix):]: s for s in array.status if s.name.startswith(prefix)}

    def mapper_status(self, timeout: float = WAIT) -> dict[str, str]:
        """Give the key-values of the node's next ``mapper`` diagnostic status."""
        status = self.statuses(timeout).get('mapper')
        assert status is not None, 'no mapper status in /diagnostics'
        return {kv.key: kv.value for kv in status.values} | {
            '_level': status.level, '_message': status.message}


def _value(value: Any) -> ParameterValue:
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


# -- processes --------------------------------------------------------------

@contextlib.contextmanager
def mapper_node(env: dict[str, str], log: Path, *params: str) -> Iterator[subprocess.Popen]:
    """Run the node with ``-p`` parameters; its output goes to ``log``."""
    cmd = [*MAPPER, '--ros-args']
    for p in params:
        cmd += ['-p', p]
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


@contextlib.contextmanager
def scene(env: dict[str, str], log: Path, *args: str) -> Iterator[subprocess.Popen]:
    """Start the scene player; its JSON lines go to ``log``."""
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, str(PLAYER), *args], env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


def played(log: Path) -> list[dict[str, Any]]:
    """Give the messages the scene player logged."""
    return [json.loads(line) for line in log.read_text().splitlines() if line.startswith('{')]


def wait_node_up(listener: Listener, proc: subprocess.Popen, log: Path) -> Grid:
    """Wait for the node's first grid (it publishes from the start)."""
    end = time.monotonic() + WAIT
    while time.monotonic() < end and not listener.grids:
        assert proc.poll() is None, f'the node exited: {log.read_text()}'
        listener.spin_for(0.1)
    assert listener.grids, f'the node published no local_map: {log.read_text()}'
    return listener.grids[-1]


def run_scene(listener: Listener, env: dict[str, str], log: Path, *args: str,
              timeout: float = 60.0) -> list[dict[str, Any]]:
    """Play a scene to the end while listening; return what it sent."""
    with scene(env, log, *args) as player:
        listener.spin_until(lambda: player.poll() is not None, timeout)
        assert player.poll() == 0, f'scene_player failed: {log.read_text()}'
    listener.spin_for(0.3)
    return played(log)


def sonar_point(sensor: int, distance: float, robot: tuple[float, float] = (0.0, 0.0),
                off_axis: float = 0.0) -> tuple[float, float]:
    """Map point at ``distance`` along sonar ``sensor``'s axis (robot at yaw 0)."""
    s = PIONEER_16[sensor]
    return (robot[0] + s.x + distance * math.cos(s.yaw + off_axis),
            robot[1] + s.y + distance * math.sin(s.yaw + off_axis))
