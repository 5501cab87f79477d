"""
The simulator as a live ROS node (``dyngrid sim``): a Pioneer 3-DX driven by ``cmd_vel``.

The same :class:`~dyngrid_ros.sim.stepper.Simulation` that ``dyngrid drive``
steps in-process, advanced here one odometry period at a time on a wall timer
(``--rate`` times real time), so that ``mapper``, ``avoider`` and this node run
as three processes over DDS and can be watched in RViz or Foxglove:

- publishes ``sonar_0`` ... ``sonar_15`` (``sensor_msgs/Range``, sensor-data
  QoS, frames ``sonar_<i>``) fired on the firmware schedule, ``odom``
  (``nav_msgs/Odometry``, ``odom`` -> ``base_link``, 20 Hz), ``ground_truth``
  (``nav_msgs/OccupancyGrid`` of the true occupancy around the robot, 2 Hz)
  and the scene's goal on ``goal_pose`` (``geometry_msgs/PoseStamped``,
  volatile as RViz sends it: once to every subscriber that appears);
- with ``--clock``, publishes ``/clock`` at every step, from 2026-01-01T00:00:00Z
  (the simulated bags' start), for nodes run with ``use_sim_time:=true``;
  without it, stamps are the wall clock and the rate is 1;
- subscribes ``cmd_vel`` (``geometry_msgs/Twist``); a command older than
  :data:`COMMAND_TIMEOUT` seconds of simulated time is dropped and the robot
  brakes, as a base does when its driver goes quiet.

Contacts and the goal are printed as JSON lines on stdout (``{"event":
"contact", ...}``, ``{"event": "goal_reached", ...}``), and a summary when the
scene ends. Imports rclpy, the message packages and numpy only.
"""

from __future__ import annotations

import argparse
import array
import json
import math
import sys
import time
from typing import Any, Sequence

from builtin_interfaces.msg import Time
from dyngrid_ros.nodes.domain import check_domain_id, DomainIdError
from dyngrid_ros.nodes.ros_params import init_problem
from dyngrid_ros.sim.drive_scenes import build_drive_scene
from dyngrid_ros.sim.groundtruth import GroundTruth
from dyngrid_ros.sim.stepper import Simulation
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

__all__ = ['COMMAND_TIMEOUT', 'SimNode', 'START_NS', 'run']

NODE_NAME = 'dyngrid_sim'
#: Simulated time of the first step, as the simulated bags have it: 2026-01-01T00:00:00Z.
START_NS = 1_767_225_600 * 1_000_000_000
#: Seconds of simulated time a ``cmd_vel`` holds.
COMMAND_TIMEOUT = 0.5
#: The ground truth's rate (Hz).
TRUTH_RATE = 2.0
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _stamp(ns: int) -> Time:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _quaternion(yaw: float) -> tuple[float, float]:
    return math.sin(yaw / 2), math.cos(yaw / 2)


class SimNode(Node):
    """The live simulator; see the module docstring."""

    def __init__(self, scene: str, *, seed: int = 0, clock: bool = False, rate: float = 1.0,
                 duration: float | None = None, goal: bool = True) -> None:
        super().__init__(NODE_NAME)
        self.scene = build_drive_scene(scene, seed, duration=duration)
        self.sim = Simulation(self.scene, seed=seed)
        self.truth = GroundTruth(self.sim.world)
        self._truth_world = self.sim.world
        self.use_clock = clock
        self.rate = rate if clock else 1.0
        self.base_ns = START_NS if clock else time.time_ns()
        self.step_ns = self.sim.odom_period_ns
        self.command = (0.0, 0.0)
        self.command_ns = -math.inf
        self.reached: float | None = None
        self.finished = False
        self.contacts = dict(self.sim.contacts)
        n = len(self.sim.ring)
        self.sonar_pubs = [self.create_publisher(Range, f'sonar_{i}', qos_profile_sensor_data)
                           for i in range(n)]
        self.odom_pub = self.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.truth_pub = self.create_publisher(OccupancyGrid, 'ground_truth', LATCHED)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if clock else None
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, 10)
        # goal_pose is volatile, as RViz publishes it: sent to every new subscriber.
        self.goal_pub = self.create_publisher(PoseStamped, 'goal_pose', 10) if goal else None
        self._goal_subscribers = 0
        self._next_truth = 0
        self._publish(self.sim.advance(0, self.command))
        self.timer = self.create_timer(self.step_ns * 1e-9 / self.rate, self._step)
        self.say(event='start', scene=scene, seed=seed, goal=list(self.scene.goal),
                 duration=self.scene.duration, clock=clock, rate=self.rate)

    # -- output -----------------------------------------------------------------

    def say(self, **fields: Any) -> None:
        print(json.dumps(fields), flush=True)

    def _publish_goal(self) -> None:
        count = self.goal_pub.get_subscription_count()
        if count <= self._goal_subscribers:
            self._goal_subscribers = count
            return
        self._goal_subscribers = count
        msg = PoseStamped()
        msg.header.stamp = _stamp(self.base_ns + self.sim.now_ns)
        msg.header.frame_id = 'odom'
        msg.pose.position.x, msg.pose.position.y = map(float, self.scene.goal)
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def _publish(self, events: Sequence[Any]) -> None:
        model = self.sim.model
        for event in events:
            stamp = _stamp(self.base_ns + event.stamp_ns)
            if event.kind == 'range':
                sensor, r = event.data
                msg = Range()
                msg.header.stamp = stamp
                msg.header.frame_id = f'sonar_{sensor}'
                msg.radiation_type = Range.ULTRASOUND
                msg.field_of_view = float(model.fov)
                msg.min_range = float(model.min_range)
                msg.max_range = float(model.max_range)
                msg.range = float(r)
                self.sonar_pubs[sensor].publish(msg)
            else:
                x, y, yaw, v, w = event.data
                msg = Odometry()
                msg.header.stamp = stamp
                msg.header.frame_id = 'odom'
                msg.child_frame_id = 'base_link'
                msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
                msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = _quaternion(yaw)
                msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(v), float(w)
                self.odom_pub.publish(msg)

    def _publish_truth(self, now_ns: int) -> None:
        if self.sim.world is not self._truth_world:
            self._truth_world = self.sim.world
            self.truth = GroundTruth(self.sim.world)
        frame = self.truth.frame(now_ns * 1e-9, self.sim.pose)
        msg = OccupancyGrid()
        msg.header.stamp = _stamp(self.base_ns + now_ns)
        msg.header.frame_id = 'odom'
        msg.info.map_load_time = msg.header.stamp
        msg.info.resolution = float(frame.resolution)
        msg.info.width, msg.info.height = int(frame.width), int(frame.height)
        msg.info.origin.position.x = float(frame.origin_x)
        msg.info.origin.position.y = float(frame.origin_y)
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array('b', frame.data.astype('int8').tobytes())
        self.truth_pub.publish(msg)

    # -- input and stepping --------------------------------------------------------

    def _on_cmd_vel(self, msg: Twist) -> None:
        self.command = (float(msg.linear.x), float(msg.angular.z))
        self.command_ns = self.sim.now_ns

    def _step(self) -> None:
        sim = self.sim
        if sim.done:
            self.timer.cancel()
            self.finish()
            return
        if self.goal_pub is not None:
            self._publish_goal()
        fresh = sim.now_ns - self.command_ns <= COMMAND_TIMEOUT * 1e9
        command = self.command if fresh else (0.0, 0.0)
        events = sim.advance(sim.now_ns + self.step_ns, command)
        self._publish(events)
        if sim.now_ns >= self._next_truth:
            self._publish_truth(sim.now_ns)
            self._next_truth += int(round(1e9 / TRUTH_RATE))
        if self.clock_pub is not None:
            msg = Clock()
            msg.clock = _stamp(self.base_ns + sim.now_ns)
            self.clock_pub.publish(msg)
        for kind, count in sim.contacts.items():
            if count > self.contacts[kind]:
                self.say(event='contact', kind=kind, t=round(sim.t, 3),
                         pose=[round(p, 3) for p in sim.pose])
        self.contacts = dict(sim.contacts)
        gx, gy = self.scene.goal
        if self.reached is None and math.hypot(sim.pose[0] - gx, sim.pose[1] - gy) <= \
                self.scene.goal_tolerance:
            self.reached = sim.t
            self.say(event='goal_reached', t=round(sim.t, 3))

    def finish(self) -> None:
        """Print the summary of the run (once)."""
        if self.finished:
            return
        self.finished = True
        self.say(event='end', t=round(self.sim.t, 3), reached=self.reached is not None,
                 time_to_goal=self.reached, collisions_static=self.sim.contacts['static'],
                 collisions_dynamic=self.sim.contacts['dynamic'],
                 min_clearance=round(self.sim.min_clearance, 4))


def run(args: argparse.Namespace, ros_args: Sequence[str] = ()) -> int:
    """Run the node until interrupted (or, with ``--exit``, until the scene ends)."""
    try:
        check_domain_id()
    except DomainIdError as error:
        print(f'{NODE_NAME}: error: {error}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=['dyngrid_sim', '--ros-args', *ros_args] if ros_args else None)
    except Exception as error:  # noqa: B902 - rcl reports bad arguments as RCLError
        print(f'{NODE_NAME}: error: {init_problem(error)}', file=sys.stderr)
        return 2
    node = None
    try:
        node = SimNode(args.scene, seed=args.seed, clock=args.clock, rate=args.rate,
                       duration=args.duration, goal=args.goal)
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            if args.exit and (node.sim.done or node.reached is not None):
                node.finish()
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
