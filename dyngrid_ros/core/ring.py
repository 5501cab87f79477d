"""Sonar ring geometry: where each transducer sits on the robot (SPEC §6)."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

__all__ = ['PIONEER_16', 'PIONEER_FOV', 'PIONEER_MAX_RANGE', 'PIONEER_MIN_RANGE',
           'SensorPose', 'ring_from_lists']


class SensorPose(NamedTuple):
    """A transducer's pose in the robot's base frame (metres, radians; x forward, y left)."""

    x: float
    y: float
    yaw: float


def _pioneer() -> tuple[SensorPose, ...]:
    # Pioneer 3-DX ring: (x, y, yaw in degrees), front array 0-7, rear array 8-15.
    table = [
        (0.069, 0.136, 90), (0.114, 0.119, 50), (0.148, 0.078, 30), (0.166, 0.027, 10),
        (0.166, -0.027, -10), (0.148, -0.078, -30), (0.114, -0.119, -50),
        (0.069, -0.136, -90),
        (-0.157, -0.136, -90), (-0.203, -0.119, -130), (-0.237, -0.078, -150),
        (-0.255, -0.027, -170), (-0.255, 0.027, 170), (-0.237, 0.078, 150),
        (-0.203, 0.119, 130), (-0.157, 0.136, 90),
    ]
    return tuple(SensorPose(x, y, math.radians(yaw)) for x, y, yaw in table)


#: The 16 sonars of a Pioneer 3-DX.
PIONEER_16: tuple[SensorPose, ...] = _pioneer()
#: Field of view of a Pioneer 3 transducer (radians); Pioneer 2 models have 15°.
PIONEER_FOV = math.radians(30.0)
PIONEER_MIN_RANGE = 0.1
PIONEER_MAX_RANGE = 5.0


def ring_from_lists(xs: Sequence[float], ys: Sequence[float],
                    yaws: Sequence[float]) -> tuple[SensorPose, ...]:
    """
    Build a ring from the node's ``sensor_x``, ``sensor_y``, ``sensor_yaw`` lists.

    :raises ValueError: if the lists differ in length, are empty or hold a
        value that is not finite.
    """
    if not (len(xs) == len(ys) == len(yaws)) or len(xs) == 0:
        raise ValueError(
            f'sensor_x, sensor_y and sensor_yaw must have the same non-zero length, '
            f'got {len(xs)}, {len(ys)} and {len(yaws)}')
    ring = []
    for i, (x, y, yaw) in enumerate(zip(xs, ys, yaws)):
        if not all(math.isfinite(float(v)) for v in (x, y, yaw)):
            raise ValueError(f'sensor {i} has a pose that is not finite: ({x}, {y}, {yaw})')
        ring.append(SensorPose(float(x), float(y), float(yaw)))
    return tuple(ring)
