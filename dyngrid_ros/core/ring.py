"""Sonar ring geometry: where each transducer sits on the robot (SPEC §6)."""

from __future__ import annotations

import math
import re
from typing import Iterable, NamedTuple, Sequence

__all__ = ['PIONEER_16', 'PIONEER_FOV', 'PIONEER_MAX_RANGE', 'PIONEER_MIN_RANGE',
           'SensorPose', 'ring_from_lists', 'ring_order_key', 'ring_order_problem', 'ring_sorted',
           'span_words', 'topic_index']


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


_INDEX = re.compile(r'^(.*?)(\d+)$')


def topic_index(name: str) -> int | None:
    """Give the index a topic name ends with (``/robot1/sonar_7`` -> 7), or None."""
    match = _INDEX.match(name)
    return int(match.group(2)) if match else None


def ring_order_key(name: str) -> tuple[str, int, str]:
    """Sort key of topic names in ring order: ``sonar_2`` before ``sonar_10``."""
    match = _INDEX.match(name)
    if match is None:
        return (name, -1, name)
    return (match.group(1), int(match.group(2)), name)


def ring_sorted(names: Iterable[str]) -> list[str]:
    """Sort topic names in numeric order of their indices (``sonar_0, sonar_1, sonar_2, ...``)."""
    return sorted(names, key=ring_order_key)


def ring_order_problem(names: Sequence[str]) -> str | None:
    """
    Say how a list of sonar topics is out of ring order, or None if it is not.

    A list is in ring order when the names that carry an index, taken with
    the same stem (``/robot1/sonar_``), come in increasing order of it: the
    i-th name is the i-th transducer's. A list none of whose names carries
    an index says nothing about the ring, and passes.
    """
    stems: dict[str, list[str]] = {}
    for name in names:
        match = _INDEX.match(name)
        if match is not None:
            stems.setdefault(match.group(1), []).append(name)
    for listed in stems.values():
        expected = ring_sorted(listed)
        if listed != expected:
            at = next(i for i, (a, b) in enumerate(zip(listed, expected)) if a != b)
            return (f'{listed[at]} is name {at + 1} of the list where ring order has '
                    f'{expected[at]}: expected the numeric order {span_words(expected)}')
    return None


def span_words(names: Sequence[str], *, shown: int = 4, count: bool = True) -> str:
    """Give a list of names in a few words: ``a, b, c, ..., z (16 names)`` when long."""
    names = list(names)
    if len(names) <= shown + 1:
        return ', '.join(names) or 'none'
    more = f' ({len(names)} names)' if count else ''
    return ', '.join(names[:shown - 1]) + f', ..., {names[-1]}{more}'
