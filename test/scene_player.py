"""
Play a scripted sonar scene to a running ``mapper`` node over DDS (for test_node.py).

Run as a separate process::

    python test/scene_player.py obstacle --range 1.0 --present 10 --absent 20

Every message sent is logged on stdout as one JSON object per line (``kind``,
``phase``, ``sensor``, ``stamp_ns``, ...), so that the test can tell which
readings a published grid includes from the grid's stamp (the stamp of the
newest reading the node applied). The robot's odometry is published at 20 Hz
all along, stamped with the publisher's clock, as a driver would do it.

Scenes:

- ``obstacle``: static robot at the origin; sonars 3 and 4 see an obstacle at
  ``--range`` for ``--present`` readings each, then it is gone (max-range
  readings) for ``--absent`` readings each.
- ``drive``: the robot sees an obstacle with sonar 3 while standing, then
  drives at ``--vx``, ``--vy`` for ``--drive`` seconds with the sonars silent,
  then stands again.
- ``malformed``: readings before any odometry, then every kind of bad reading
  and bad odometry, then valid readings again.

With ``--clock-start`` the player also publishes ``/clock`` starting at that
time and running ``--clock-speed`` times faster than the wall clock, and
stamps everything with that simulated time; with ``--no-clock`` too, it stamps
with that time but publishes no ``/clock`` (a bag's stamps, played without it).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import rclpy
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

FOV = math.radians(30.0)
MIN_RANGE = 0.1
MAX_RANGE = 5.0
ODOM_PERIOD = 0.05


class Player:
    """Publishers for the sonar ring and odometry, with a scheduler on the wall clock."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.node = rclpy.create_node('scene_player')
        self.sonars = [self.node.create_publisher(Range, f'sonar_{i}', qos_profile_sensor_data)
                       for i in range(16)]
        self.odom = self.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.clock = (self.node.create_publisher(Clock, '/clock', 10)
                      if args.clock_start is not None and not args.no_clock else None)
        self.counted: dict[str, int] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 10)
        self.pose = (0.0, 0.0, 0.0)
        self.odom_on = True
        self.t0 = time.monotonic()
        self.next_odom = 0.0
        self.next_clock = 0.0

    # -- time -------------------------------------------------------------

    def now_ns(self) -> int:
        if self.args.clock_start is None:
            return time.time_ns()
        elapsed = (time.monotonic() - self.t0) * self.args.clock_speed
        return int((self.args.clock_start + elapsed) * 1e9)

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': mapper'):
                for kv in status.values:
                    if kv.key.startswith('dropped.'):
                        self.counted[kv.key] = int(kv.value)

    def until_counted(self, key: str, n: int, send: Callable[[], Any],
                      timeout: float = 120.0) -> None:
        """
        Send (``send``) until the node's ``/diagnostics`` count ``key`` at ``n`` at least.

        Best-effort readings sent just after the publisher sees the subscription
        may be lost while the node's side of the match is not done yet.
        """
        end = time.monotonic() + timeout
        while self.counted.get(key, 0) < n:
            if time.monotonic() > end:
                sys.exit(f'scene_player: the node did not count {n} {key} within '
                         f'{timeout:.0f} s')
            send()
            rclpy.spin_once(self.node, timeout_sec=0.25)

    def wait_for_node(self, sensors: list[int], timeout: float = 60.0) -> None:
        """Block until the node subscribes to the publishers this scene uses."""
        pubs = [self.sonars[i] for i in sensors] + [self.odom]
        if self.clock is not None:
            pubs.append(self.clock)
        end = time.monotonic() + timeout
        while any(p.get_subscription_count() == 0 for p in pubs):
            if time.monotonic() > end:
                sys.exit('scene_player: the node did not subscribe within '
                         f'{timeout:.0f} s')
            time.sleep(0.05)

    def sleep(self, seconds: float) -> None:
        """Sleep, publishing odometry (and /clock) on time meanwhile."""
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if self.clock is not None and now - self.t0 >= self.next_clock:
                self.clock.publish(Clock(clock=_time_msg(self.now_ns())))
                self.next_clock = now - self.t0 + 0.005
            if self.odom_on and now - self.t0 >= self.next_odom:
                self.send_odometry(*self.pose)
                self.next_odom = now - self.t0 + ODOM_PERIOD
            if now >= end:
                return
            time.sleep(min(0.005, end - now))

    # -- messages ---------------------------------------------------------

    def send_odometry(self, x: float, y: float, yaw: float, *, q: Any = None,
                      stamp_ns: int | None = None, phase: str = 'odom', log: bool = False) -> None:
        msg = Odometry()
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        msg.header.stamp = _time_msg(stamp_ns)
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x = x
        msg.pose.pose.position.y = y
        if q is None:
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in q)
        self.odom.publish(msg)
        if log:
            _log(kind='odom', phase=phase, stamp_ns=stamp_ns, x=x, y=y, q=list(q))

    def send_range(self, sensor: int, range_: float, *, phase: str, fov: float = FOV,
                   min_range: float = MIN_RANGE, max_range: float = MAX_RANGE,
                   stamp_ns: int | None = None) -> int:
        msg = Range()
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        msg.header.stamp = _time_msg(stamp_ns)
        msg.header.frame_id = f'sonar_{sensor}'
        msg.radiation_type = Range.ULTRASOUND
        msg.field_of_view = fov
        msg.min_range = min_range
        msg.max_range = max_range
        msg.range = range_
        self.sonars[sensor].publish(msg)
        _log(kind='range', phase=phase, sensor=sensor, stamp_ns=stamp_ns, range=_num(range_),
             fov=_num(fov), min_range=_num(min_range), max_range=_num(max_range))
        return stamp_ns


def _time_msg(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _num(value: float) -> Any:
    return value if math.isfinite(value) else str(value)


def _log(**fields: Any) -> None:
    print(json.dumps(fields), flush=True)


# -- scenes ---------------------------------------------------------------

def obstacle(p: Player) -> None:
    a = p.args
    p.wait_for_node([3, 4])
    p.sleep(a.lead_in)
    for phase, count, range_ in (('present', a.present, a.range), ('absent', a.absent, math.inf)):
        for _ in range(count):
            p.send_range(3, range_, phase=phase)
            p.sleep(a.period / 2)
            p.send_range(4, range_, phase=phase)
            p.sleep(a.period / 2)
    p.sleep(a.tail)


def drive(p: Player) -> None:
    a = p.args
    p.wait_for_node([3])
    p.pose = (a.x0, a.y0, 0.0)
    p.sleep(a.lead_in)
    for _ in range(a.present):
        p.send_range(3, a.range, phase='standing')
        p.sleep(a.period)
    _log(kind='pose', phase='start', x=p.pose[0], y=p.pose[1], time_ns=p.now_ns())
    start = time.monotonic()
    while True:
        t = min(time.monotonic() - start, a.drive)
        p.pose = (a.x0 + a.vx * t, a.y0 + a.vy * t, 0.0)
        if t >= a.drive:
            break
        p.sleep(ODOM_PERIOD)
    _log(kind='pose', phase='end', x=p.pose[0], y=p.pose[1], time_ns=p.now_ns())
    p.sleep(a.tail)


def malformed(p: Player) -> None:
    a = p.args
    p.wait_for_node([3])
    p.odom_on = False
    # Readings before any odometry, until the node has counted them (its diagnostics).
    p.until_counted('dropped.no_odometry', a.repeat,
                    lambda: p.send_range(3, 1.0, phase='no_odometry'))
    p.odom_on = True
    p.sleep(a.lead_in)
    p.send_range(3, 1.0, phase='valid')
    p.sleep(0.05)
    now = p.now_ns
    bad: list[tuple[str, Callable[[], Any]]] = [
        ('nan', lambda: p.send_range(3, math.nan, phase='nan')),
        ('below_min', lambda: p.send_range(3, 0.05, phase='below_min')),
        ('zero_fov', lambda: p.send_range(3, 1.0, phase='zero_fov', fov=0.0)),
        ('negative_fov', lambda: p.send_range(3, 1.0, phase='negative_fov', fov=-0.5)),
        ('nan_fov', lambda: p.send_range(3, 1.0, phase='nan_fov', fov=math.nan)),
        ('far_past', lambda: p.send_range(3, 1.0, phase='far_past',
                                          stamp_ns=now() - 1000 * 10**9)),
        ('far_future', lambda: p.send_range(3, 1.0, phase='far_future',
                                            stamp_ns=now() + 1000 * 10**9)),
        ('zero_stamp', lambda: p.send_range(3, 1.0, phase='zero_stamp', stamp_ns=0)),
        ('above_max', lambda: p.send_range(3, 7.0, phase='above_max')),
        ('plus_inf', lambda: p.send_range(3, math.inf, phase='plus_inf')),
        ('minus_inf', lambda: p.send_range(3, -math.inf, phase='minus_inf')),
        ('nan_limits', lambda: p.send_range(3, 1.0, phase='nan_limits', min_range=math.nan,
                                            max_range=math.nan)),
        ('swapped_limits', lambda: p.send_range(3, 1.0, phase='swapped_limits',
                                                min_range=5.0, max_range=0.1)),
        ('odom_nan_position', lambda: p.send_odometry(math.nan, 0.0, 0.0, log=True,
                                                      phase='odom_nan_position')),
        ('odom_inf_position', lambda: p.send_odometry(0.0, math.inf, 0.0, log=True,
                                                      phase='odom_inf_position')),
        ('odom_nan_quaternion', lambda: p.send_odometry(
            0.0, 0.0, 0.0, q=(0.0, 0.0, math.nan, 1.0), log=True, phase='odom_nan_quaternion')),
        ('odom_zero_quaternion', lambda: p.send_odometry(
            0.0, 0.0, 0.0, q=(0.0, 0.0, 0.0, 0.0), log=True, phase='odom_zero_quaternion')),
        ('odom_far_past', lambda: p.send_odometry(
            0.0, 0.0, 0.0, stamp_ns=now() - 1000 * 10**9, log=True, phase='odom_far_past')),
        ('odom_far_future', lambda: p.send_odometry(
            0.0, 0.0, 0.0, stamp_ns=now() + 1000 * 10**9, log=True, phase='odom_far_future')),
        ('odom_unnormalised', lambda: p.send_odometry(
            0.0, 0.0, 0.0, q=(0.0, 0.0, 0.0, 3.0), log=True, phase='odom_unnormalised')),
    ]
    for _ in range(a.repeat):
        for _name, send in bad:
            send()
            p.sleep(0.01)
    p.sleep(0.1)
    for _ in range(a.present):
        p.send_range(3, 1.0, phase='valid_after')
        p.sleep(a.period)
    p.sleep(a.tail)


SCENES = {'obstacle': obstacle, 'drive': drive, 'malformed': malformed}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scene', choices=sorted(SCENES))
    parser.add_argument('--range', type=float, default=1.0, help='obstacle range (m)')
    parser.add_argument('--present', type=int, default=10,
                        help='readings per sensor with the obstacle')
    parser.add_argument('--absent', type=int, default=20,
                        help='readings per sensor after the obstacle is gone')
    parser.add_argument('--period', type=float, default=0.2,
                        help='seconds between two readings of one sensor')
    parser.add_argument('--lead-in', type=float, default=0.5,
                        help='seconds of odometry before the first reading')
    parser.add_argument('--tail', type=float, default=0.5,
                        help='seconds of odometry after the last reading')
    parser.add_argument('--repeat', type=int, default=3, help='copies of each bad message')
    parser.add_argument('--x0', type=float, default=0.0)
    parser.add_argument('--y0', type=float, default=0.0)
    parser.add_argument('--vx', type=float, default=0.5, help='m/s')
    parser.add_argument('--vy', type=float, default=0.25, help='m/s')
    parser.add_argument('--drive', type=float, default=2.0, help='seconds of driving')
    parser.add_argument('--clock-start', type=float, default=None,
                        help='publish /clock from this time (s) and stamp with it')
    parser.add_argument('--clock-speed', type=float, default=1.0)
    parser.add_argument('--no-clock', action='store_true',
                        help='with --clock-start: stamp with that time, publish no /clock')
    args = parser.parse_args(argv)
    rclpy.init()
    try:
        player = Player(args)
        SCENES[args.scene](player)
        player.node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
