"""
What the node and the bag tools share without a bag library: names and the bag error.

:mod:`dyngrid_ros.data_io.bagio` (rosbags) re-exports all of it; the node's path
(:mod:`dyngrid_ros.data_io.rosaria`'s cloud conversion) imports it from here, so the
``mapper`` node runs where only rclpy, numpy and PyYAML are installed.

Topic names are compared with a leading ``/`` added where missing (``odom`` and
``/odom`` are the same topic). Type names may be given as
``nav_msgs/msg/Odometry`` or ``nav_msgs/Odometry``.
"""

from __future__ import annotations

__all__ = ['BagError', 'OCCUPANCY_GRID', 'ODOMETRY', 'RANGE', 'normalize_topic',
           'normalize_type']

RANGE = 'sensor_msgs/msg/Range'
ODOMETRY = 'nav_msgs/msg/Odometry'
OCCUPANCY_GRID = 'nav_msgs/msg/OccupancyGrid'


class BagError(Exception):
    """A bag cannot be read or written; the message is one line naming the problem."""


def normalize_topic(topic: str) -> str:
    """Return ``topic`` with a leading ``/`` (``odom`` -> ``/odom``)."""
    return topic if topic.startswith('/') else '/' + topic


def normalize_type(msgtype: str) -> str:
    """Return the full type name (``nav_msgs/Odometry`` -> ``nav_msgs/msg/Odometry``)."""
    parts = msgtype.strip('/').split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return '/'.join(parts)
