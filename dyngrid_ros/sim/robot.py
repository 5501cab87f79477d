"""
A differential-drive robot: its true trajectory and the odometry it reports.

The trajectory is integrated at a fixed step from velocity commands, either a
script of ``(duration, v, w)`` commands or a waypoint follower (turn on the
spot towards the next waypoint, then drive with heading correction). Odometry
integrates the measured wheel velocities; with drift they carry a scale error
and noise, so the odometry pose wanders from the true pose as on a real robot.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

__all__ = ['Trajectory', 'drive_commands', 'follow_waypoints', 'odometry']


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class Trajectory:
    """
    Poses sampled every ``dt`` seconds from t = 0.

    ``yaw`` is unwrapped (continuous), so interpolation is shortest-arc;
    ``v`` and ``w`` are the forward and turning speeds over each step.
    """

    dt: float
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.x.size) * self.dt

    @property
    def duration(self) -> float:
        return (self.x.size - 1) * self.dt

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses ``(x, y, yaw)`` at the instants ``t`` (linear interpolation)."""
        times = self.t
        return (np.interp(t, times, self.x), np.interp(t, times, self.y),
                np.interp(t, times, self.yaw))

    def velocity_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded ``(v, w)`` at the instants ``t`` (the step they fall in)."""
        i = np.clip((np.asarray(t) / self.dt).astype(int), 0, self.v.size - 1)
        return self.v[i], self.w[i]


def _integrate(v: np.ndarray, w: np.ndarray, dt: float, start: Sequence[float]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Exact for each constant-velocity step taken at its midpoint heading.
    yaw = start[2] + np.concatenate([[0.0], np.cumsum(w * dt)])
    mid = yaw[:-1] + 0.5 * w * dt
    x = start[0] + np.concatenate([[0.0], np.cumsum(v * dt * np.cos(mid))])
    y = start[1] + np.concatenate([[0.0], np.cumsum(v * dt * np.sin(mid))])
    return x, y, yaw


def drive_commands(commands: Sequence[tuple[float, float, float]], duration: float, *,
                   dt: float = 0.01, start: Sequence[float] = (0.0, 0.0, 0.0),
                   repeat: bool = True) -> Trajectory:
    """
    Drive a script of ``(seconds, v, w)`` commands for ``duration`` seconds.

    With ``repeat`` the script starts again when it ends; otherwise the robot
    stops.
    """
    steps = int(round(duration / dt))
    v = np.zeros(steps)
    w = np.zeros(steps)
    i = 0
    while i < steps:
        for seconds, cv, cw in commands:
            n = max(1, int(round(seconds / dt)))
            v[i:i + n] = cv
            w[i:i + n] = cw
            i += n
            if i >= steps:
                break
        if not repeat:
            break
    x, y, yaw = _integrate(v, w, dt, start)
    return Trajectory(dt, x, y, yaw, v, w)


def follow_waypoints(waypoints: Sequence[tuple[float, float]], duration: float, *,
                     v_max: float = 0.4, w_max: float = 0.6, dt: float = 0.01,
                     start: Sequence[float] = (0.0, 0.0, 0.0), loop: bool = True,
                     tolerance: float = 0.05) -> Trajectory:
    """
    Follow ``waypoints`` (cyclically with ``loop``) for ``duration`` seconds.

    The robot turns on the spot while the heading error exceeds 0.15 rad, then
    drives at up to ``v_max`` steering towards the waypoint.
    """
    steps = int(round(duration / dt))
    v = np.zeros(steps)
    w = np.zeros(steps)
    x, y, yaw = (float(s) for s in start)
    xs, ys, yaws = np.empty(steps + 1), np.empty(steps + 1), np.empty(steps + 1)
    xs[0], ys[0], yaws[0] = x, y, yaw
    target = 0
    for i in range(steps):
        if target >= len(waypoints):
            xs[i + 1:], ys[i + 1:], yaws[i + 1:] = x, y, yaw
            break
        gx, gy = waypoints[target]
        dist = math.hypot(gx - x, gy - y)
        if dist < tolerance:
            target += 1
            if loop and target == len(waypoints):
                target = 0
            if target >= len(waypoints):
                xs[i + 1:], ys[i + 1:], yaws[i + 1:] = x, y, yaw
                break
            gx, gy = waypoints[target]
            dist = math.hypot(gx - x, gy - y)
        error = _wrap(math.atan2(gy - y, gx - x) - yaw)
        cw = max(-w_max, min(w_max, 2.0 * error))
        cv = 0.0 if abs(error) > 0.15 else min(v_max, 0.8 * dist + 0.05)
        v[i], w[i] = cv, cw
        mid = yaw + 0.5 * cw * dt
        x += cv * dt * math.cos(mid)
        y += cv * dt * math.sin(mid)
        yaw += cw * dt
        xs[i + 1], ys[i + 1], yaws[i + 1] = x, y, yaw
    return Trajectory(dt, xs, ys, yaws, v, w)


def odometry(truth: Trajectory, *, drift: bool = False,
             rng: np.random.Generator | None = None, scale_error: float = 0.02,
             turn_error: float = 0.03, noise: float = 0.05) -> Trajectory:
    """
    Return the trajectory the robot's odometry reports.

    Without drift it is the true trajectory. With drift the measured speeds
    carry a constant scale error (drawn once, up to ``scale_error`` for v and
    ``turn_error`` for w) and white noise of relative size ``noise``, and are
    integrated from the same start: the odometry pose drifts away from the
    true one, slowly, as wheel odometry does.
    """
    if not drift:
        return truth
    rng = rng if rng is not None else np.random.default_rng(0)
    kv = 1.0 + rng.uniform(-scale_error, scale_error)
    kw = 1.0 + rng.uniform(-turn_error, turn_error)
    n = truth.v.size
    v = truth.v * kv * (1.0 + noise * rng.standard_normal(n))
    w = truth.w * kw * (1.0 + noise * rng.standard_normal(n)) + 0.002 * rng.standard_normal(n)
    x, y, yaw = _integrate(v, w, truth.dt, (truth.x[0], truth.y[0], truth.yaw[0]))
    return Trajectory(truth.dt, x, y, yaw, v, w)
