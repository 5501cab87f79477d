"""
Odometry history and pose interpolation (SPEC §7).

The pose of the robot at a reading's stamp is interpolated between the two
odometry poses around it: linear in x and y, along the shorter arc in yaw.
"""

from __future__ import annotations

from bisect import bisect_right
import math
from typing import NamedTuple

__all__ = ['HISTORY_SECONDS', 'OdometryHistory', 'Pose', 'odometry_yaw', 'wrap_angle',
           'yaw_from_quaternion']

#: How far back the history reaches, in seconds of odometry.
HISTORY_SECONDS = 5.0


class Pose(NamedTuple):
    """A robot pose in the map frame (metres, radians)."""

    x: float
    y: float
    yaw: float


_TWO_PI = 2.0 * math.pi


def _pose(values: tuple[float, float, float]) -> Pose:
    # A Pose without NamedTuple's keyword handling (a third of the cost).
    return tuple.__new__(Pose, values)


def wrap_angle(angle: float) -> float:
    """Return the same angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a quaternion, in radians."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_yaw(x: float, y: float, z: float, w: float) -> float | None:
    """
    Yaw of an odometry orientation as the node takes it: of the normalised quaternion.

    :returns: None for a quaternion that is not finite or is zero (the node
        drops such a message as ``odom_bad_quaternion``).
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(norm) and norm > 1e-9):
        return None
    return yaw_from_quaternion(x / norm, y / norm, z / norm, w / norm)


class OdometryHistory:
    """
    The last :data:`HISTORY_SECONDS` of odometry, with interpolation.

    :param tolerance: How much newer than the last odometry a stamp may be and
        still get the last pose (``odom_tolerance``).
    :param jump: A move longer than this between two consecutive poses is a
        jump (a reset or teleport): the history restarts at the new pose.
    :param history: Seconds of odometry kept.

    """

    def __init__(self, tolerance: float = 0.2, *, jump: float = math.inf,
                 history: float = HISTORY_SECONDS) -> None:
        self.tolerance = float(tolerance)
        self.jump = float(jump)
        self.history = float(history)
        self._t: list[float] = []
        self._x: list[float] = []
        self._y: list[float] = []
        self._yaw: list[float] = []

    def __len__(self) -> int:
        return len(self._t)

    @property
    def latest(self) -> tuple[float, Pose] | None:
        """(stamp, pose) of the newest odometry, or None."""
        if not self._t:
            return None
        return self._t[-1], Pose(self._x[-1], self._y[-1], self._yaw[-1])

    @property
    def oldest_stamp(self) -> float | None:
        return self._t[0] if self._t else None

    def clear(self) -> None:
        """Forget every pose."""
        self._t.clear()
        self._x.clear()
        self._y.clear()
        self._yaw.clear()

    def add(self, stamp: float, x: float, y: float, yaw: float) -> str | None:
        """
        Add one odometry pose.

        :returns: None when it was added and continues the history; ``'jump'``
            when it was added but moved more than ``jump`` from the previous
            pose, so the history restarted from it; otherwise the reason it was
            refused: ``'odom_not_finite'`` (a NaN or infinite value) or
            ``'odom_out_of_order'`` (a stamp older than the last one).

        """
        isfinite = math.isfinite
        if not (isfinite(stamp) and isfinite(x) and isfinite(y) and isfinite(yaw)):
            return 'odom_not_finite'
        t = self._t
        result = None
        yaw = (yaw + math.pi) % _TWO_PI - math.pi           # wrap_angle, inlined
        if t:
            if stamp < t[-1]:
                return 'odom_out_of_order'
            if math.hypot(x - self._x[-1], y - self._y[-1]) > self.jump:
                self.clear()
                result = 'jump'
            elif stamp == t[-1]:
                # A repeated stamp: the newer message wins.
                self._x[-1], self._y[-1], self._yaw[-1] = x, y, yaw
                return result
        t.append(stamp)
        self._x.append(x)
        self._y.append(y)
        self._yaw.append(yaw)
        # Drop what is older than the history, keeping the pose just before it
        # so that every stamp of the last `history` seconds can be interpolated.
        if len(t) > 64 and t[32] < stamp - self.history:
            cut = bisect_right(t, stamp - self.history) - 1
            if cut > 0:
                del t[:cut], self._x[:cut], self._y[:cut], self._yaw[:cut]
        return result

    def check(self, stamp: float) -> str | None:
        """
        Why no pose can be given at ``stamp``, or None when one can.

        ``'no_odometry'`` before the first pose, ``'too_old'`` for a stamp
        before the history, ``'too_new'`` for a stamp more than ``tolerance``
        after the last pose.
        """
        t = self._t
        if not t:
            return 'no_odometry'
        if stamp < t[0] or stamp < t[-1] - self.history:
            return 'too_old'
        if stamp > t[-1] + self.tolerance:
            return 'too_new'
        return None

    def lookup(self, stamp: float) -> Pose | str:
        """Return the pose at ``stamp``, or the reason of :meth:`check` when there is none."""
        t = self._t
        if not t:
            return 'no_odometry'
        last = t[-1]
        if stamp < t[0] or stamp < last - self.history:
            return 'too_old'
        if stamp > last + self.tolerance:
            return 'too_new'
        # As pose(stamp), inlined: this runs for every reading.
        i = bisect_right(t, stamp)
        if i >= len(t):
            return _pose((self._x[-1], self._y[-1], self._yaw[-1]))
        if i == 0:
            return _pose((self._x[0], self._y[0], self._yaw[0]))
        t0 = t[i - 1]
        f = (stamp - t0) / (t[i] - t0)
        xs, ys, yaws = self._x, self._y, self._yaw
        x0, y0, yaw0 = xs[i - 1], ys[i - 1], yaws[i - 1]
        dyaw = (yaws[i] - yaw0 + math.pi) % _TWO_PI - math.pi
        return _pose((x0 + f * (xs[i] - x0), y0 + f * (ys[i] - y0),
                      (yaw0 + f * dyaw + math.pi) % _TWO_PI - math.pi))

    def pose(self, stamp: float) -> Pose:
        """
        Interpolate the pose at ``stamp``.

        Call :meth:`check` first; a stamp after the last pose (within the
        tolerance) gets the last pose.
        """
        t = self._t
        i = bisect_right(t, stamp)
        if i >= len(t):
            return Pose(self._x[-1], self._y[-1], self._yaw[-1])
        if i == 0:
            return Pose(self._x[0], self._y[0], self._yaw[0])
        t0, t1 = t[i - 1], t[i]
        f = (stamp - t0) / (t1 - t0)
        x0, y0, yaw0 = self._x[i - 1], self._y[i - 1], self._yaw[i - 1]
        dyaw = wrap_angle(self._yaw[i] - yaw0)
        return Pose(x0 + f * (self._x[i] - x0), y0 + f * (self._y[i] - y0),
                    wrap_angle(yaw0 + f * dyaw))
