"""Small ROS 1 bags as RosAria records them, for the tests (rosbags' ROS 1 writer)."""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Callable

from dyngrid_ros.core.ring import PIONEER_16
import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

ROS1 = get_typestore(Stores.ROS1_NOETIC)
T = ROS1.types
CLOUD = 'sensor_msgs/msg/PointCloud'
CLOUD2 = 'sensor_msgs/msg/PointCloud2'
ODOM = 'nav_msgs/msg/Odometry'
MAX_RANGE = 5.0
#: The driver's own message a real RosAria log carries: no ROS 2 package has it.
BUMPER = 'rosaria_phi/msg/BumperState'
BUMPER_TOPIC = '/RosAria/bumper_state'
#: A ROS 1 typestore that also knows BUMPER (the module's ROS1 stays the stock one).
ROS1_DRIVER = get_typestore(Stores.ROS1_NOETIC)
ROS1_DRIVER.register(get_types_from_msg(
    'std_msgs/Header header\nbool[] front_bumpers\nbool[] rear_bumpers\n', BUMPER))
#: The room the robot drives in: x_min, y_min, x_max, y_max (m).
ROOM = (-1.0, -3.0, 9.0, 2.5)


@dataclass
class RosAriaLog:
    """What was written: per cloud its header stamp and the true range per transducer."""

    path: Path
    stamps_ns: list[int]
    ranges: np.ndarray          # (clouds, 16): m, inf for no echo, nan for no reading
    poses: list[tuple[float, float, float]]


def _ray_to_room(x: float, y: float, angle: float) -> float:
    c, s = math.cos(angle), math.sin(angle)
    x0, y0, x1, y1 = ROOM
    hits = []
    if c > 1e-12:
        hits.append((x1 - x) / c)
    if c < -1e-12:
        hits.append((x0 - x) / c)
    if s > 1e-12:
        hits.append((y1 - y) / s)
    if s < -1e-12:
        hits.append((y0 - y) / s)
    return min(hits)


def header(stamp_ns: int, frame: str, seq: int = 0):
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return T['std_msgs/msg/Header'](seq=seq, stamp=T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nsec), frame_id=frame)


def odometry(stamp_ns: int, x: float, y: float, yaw: float, seq: int = 0):
    P = T['geometry_msgs/msg/Point']
    Q = T['geometry_msgs/msg/Quaternion']
    V = T['geometry_msgs/msg/Vector3']
    pose = T['geometry_msgs/msg/Pose'](
        position=P(x=x, y=y, z=0.0),
        orientation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
    twist = T['geometry_msgs/msg/Twist'](linear=V(x=0.3, y=0.0, z=0.0),
                                         angular=V(x=0.0, y=0.0, z=0.2))
    return T[ODOM](header=header(stamp_ns, 'odom', seq), child_frame_id='base_link',
                   pose=T['geometry_msgs/msg/PoseWithCovariance'](
                       pose=pose, covariance=np.zeros(36)),
                   twist=T['geometry_msgs/msg/TwistWithCovariance'](
                       twist=twist, covariance=np.zeros(36)))


def point_cloud(stamp_ns: int, points: np.ndarray, seq: int = 0):
    p32 = T['geometry_msgs/msg/Point32']
    return T[CLOUD](header=header(stamp_ns, 'base_link', seq),
                    points=[p32(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points],
                    channels=[])


def point_cloud2(stamp_ns: int, points: np.ndarray, seq: int = 0, *, padded: bool = False):
    """As ``convertPointCloudToPointCloud2`` makes it, or with a padded, shuffled layout."""
    pf = T['sensor_msgs/msg/PointField']
    points = np.asarray(points, dtype=np.float32)
    n = len(points)
    if padded:
        # 20-byte points: z at 0, x at 8, y at 12, an unused float at 4 and 16.
        step, offsets = 20, {'z': 0, 'x': 8, 'y': 12}
        buf = np.zeros((n, 5), dtype=np.float32)
        buf[:, 2], buf[:, 3], buf[:, 0] = points[:, 0], points[:, 1], points[:, 2]
        buf[:, 1] = buf[:, 4] = 99.0
    else:
        step, offsets = 12, {'x': 0, 'y': 4, 'z': 8}
        buf = points
    data = np.frombuffer(np.ascontiguousarray(buf).tobytes(), dtype=np.uint8)
    fields = [pf(name=k, offset=v, datatype=7, count=1) for k, v in offsets.items()]
    return T[CLOUD2](header=header(stamp_ns, 'base_link', seq), height=1, width=n,
                     fields=fields, is_bigendian=False, point_step=step, row_step=step * n,
                     data=data.copy(), is_dense=True)


def ring_points(ranges: np.ndarray, ring=PIONEER_16) -> np.ndarray:
    """Place ARIA's readings: the transducer plus the range along its axis; origin if NaN."""
    pts = np.zeros((len(ring), 3))
    for i, (s, r) in enumerate(zip(ring, ranges)):
        if r != r:
            continue
        r = min(r, MAX_RANGE)
        pts[i, 0] = s.x + r * math.cos(s.yaw)
        pts[i, 1] = s.y + r * math.sin(s.yaw)
    return pts


def write_rosaria_bag(path: Path, *, duration: float = 4.0, rate: float = 10.0,
                      start: tuple[float, float, float] = (2.0, -1.0, 0.3),
                      speed: float = 0.3, turn: float = 0.2, rear: bool = False,
                      cloud2: bool = False, padded: bool = False,
                      t0_ns: int = 1_700_000_000_000_000_000, cloud_delay_ns: int = 1_000_000,
                      tamper: Callable[[int, np.ndarray], np.ndarray | None] | None = None,
                      bumpers: bool = False) -> RosAriaLog:
    """
    Write a RosAria log: ``/RosAria/pose`` and ``/RosAria/sonar`` at ``rate`` Hz.

    The robot drives a circle arc from ``start`` in :data:`ROOM`; the ranges
    are the axis distances to the walls, at most 5 m (then the point is at
    5 m: no echo). Without ``rear`` the rear array is missing (points at the
    origin). ``tamper(k, points)`` may change (or return None to keep) the
    points of cloud ``k``. Each cloud is logged ``cloud_delay_ns`` after its
    odometry. Also writes unrelated topics a real log has; with ``bumpers``,
    :data:`BUMPER_TOPIC` too, of the driver's own type :data:`BUMPER`.
    """
    path = Path(path)
    x, y, yaw = start
    dt = 1.0 / rate
    stamps, truth, poses = [], [], []
    topic = '/RosAria/sonar_pointcloud2' if cloud2 else '/RosAria/sonar'
    with Writer(path) as writer:
        odom = writer.add_connection('/RosAria/pose', ODOM, typestore=ROS1)
        sonar = writer.add_connection(topic, CLOUD2 if cloud2 else CLOUD, typestore=ROS1)
        volts = writer.add_connection('/RosAria/battery_voltage', 'std_msgs/msg/Float64',
                                      typestore=ROS1)
        bumper = (writer.add_connection(BUMPER_TOPIC, BUMPER, typestore=ROS1_DRIVER)
                  if bumpers else None)
        for k in range(int(round(duration * rate))):
            stamp = t0_ns + int(round(k * dt * 1e9))
            writer.write(odom, stamp, ROS1.serialize_ros1(odometry(stamp, x, y, yaw, k), ODOM))
            ranges = np.full(len(PIONEER_16), np.nan)
            c, s = math.cos(yaw), math.sin(yaw)
            for i, sp in enumerate(PIONEER_16):
                if i >= 8 and not rear:
                    continue
                r = _ray_to_room(x + c * sp.x - s * sp.y, y + s * sp.x + c * sp.y, yaw + sp.yaw)
                ranges[i] = math.inf if r >= MAX_RANGE else r
            pts = ring_points(ranges)
            if tamper is not None:
                changed = tamper(k, pts)
                pts = pts if changed is None else changed
            msg = (point_cloud2(stamp, pts, k, padded=padded) if cloud2
                   else point_cloud(stamp, pts, k))
            writer.write(sonar, stamp + cloud_delay_ns,
                         ROS1.serialize_ros1(msg, CLOUD2 if cloud2 else CLOUD))
            writer.write(volts, stamp + 2_000_000, ROS1.serialize_ros1(
                T['std_msgs/msg/Float64'](data=12.5), 'std_msgs/msg/Float64'))
            if bumper is not None:
                state = ROS1_DRIVER.types[BUMPER](header=header(stamp, 'base_link', k),
                                                  front_bumpers=np.zeros(5, dtype=bool),
                                                  rear_bumpers=np.zeros(5, dtype=bool))
                writer.write(bumper, stamp + 3_000_000, ROS1_DRIVER.serialize_ros1(state, BUMPER))
            stamps.append(stamp)
            truth.append(ranges)
            poses.append((x, y, yaw))
            x += speed * dt * math.cos(yaw)
            y += speed * dt * math.sin(yaw)
            yaw += turn * dt
    return RosAriaLog(path, stamps, np.array(truth), poses)
