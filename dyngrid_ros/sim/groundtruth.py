"""
The true occupancy around the robot, rasterised as an occupancy grid.

Every solid thing of the world is sampled as points (walls and door leaves
along their length, boxes and people over their area) a quarter of a cell
apart; a cell holding any of them is occupied (100). Other cells inside the
world's floor are free (0); cells outside it (inside walls, unmodelled space)
are unknown (-1). The window is square, axis-aligned in the odometry frame and
centred on the robot's cell as the mapper's is (SPEC §7); with odometry drift
the world is placed where the robot's odometry believes it to be, which is the
map a perfect mapper would build from that odometry, around the robot.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from dyngrid_ros.sim.world import World
import numpy as np

__all__ = ['GroundTruth', 'GroundTruthFrame']

OCCUPIED = 100
FREE = 0
UNKNOWN = -1


class GroundTruthFrame(NamedTuple):
    """One rasterised frame: origin of cell (0, 0) and row-major int8 data."""

    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int
    data: np.ndarray


def _segment_points(segments: np.ndarray, spacing: float) -> np.ndarray:
    points = []
    for x0, y0, x1, y1 in segments:
        if not np.isfinite([x0, y0, x1, y1]).all():
            continue
        n = max(2, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing)) + 1)
        s = np.linspace(0.0, 1.0, n)
        points.append(np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
    return np.concatenate(points) if points else np.empty((0, 2))


def _area_grid(half_x: float, half_y: float, spacing: float) -> np.ndarray:
    nx = max(2, int(math.ceil(2 * half_x / spacing)) + 1)
    ny = max(2, int(math.ceil(2 * half_y / spacing)) + 1)
    gx, gy = np.meshgrid(np.linspace(-half_x, half_x, nx), np.linspace(-half_y, half_y, ny))
    return np.column_stack([gx.ravel(), gy.ravel()])


class GroundTruth:
    """Rasterise ``world`` at ``resolution`` in a ``size`` metre window around the robot."""

    def __init__(self, world: World, *, resolution: float = 0.05, size: float = 10.0) -> None:
        if not (resolution > 0 and size >= resolution):
            raise ValueError(f'ground truth resolution {resolution} and size {size} must be '
                             f'positive with size >= resolution')
        self.world = world
        self.resolution = float(resolution)
        self.cells = int(round(size / resolution))
        spacing = resolution / 4
        walls = np.array([(w.x0, w.y0, w.x1, w.y1) for w in world.walls]).reshape(-1, 4)
        self._static = _segment_points(walls, spacing)
        self._spacing = spacing
        self._boxes = []
        for box in world.boxes:
            local = _area_grid(box.width / 2, box.depth / 2, spacing)
            c, s = math.cos(box.yaw), math.sin(box.yaw)
            pts = np.column_stack([box.cx + c * local[:, 0] - s * local[:, 1],
                                   box.cy + s * local[:, 0] + c * local[:, 1]])
            self._boxes.append((box, pts))
        self._people = []
        for person in world.people:
            local = _area_grid(person.radius, person.radius, spacing)
            local = local[np.hypot(local[:, 0], local[:, 1]) <= person.radius]
            ring = np.linspace(0, 2 * math.pi, max(8, int(2 * math.pi * person.radius / spacing)),
                               endpoint=False)
            edge = person.radius * np.column_stack([np.cos(ring), np.sin(ring)])
            self._people.append((person, np.concatenate([local, edge, [[0.0, 0.0]]])))
        self._interior = np.array([(r.x0, r.y0, r.x1, r.y1) for r in world.interior],
                                  dtype=float).reshape(-1, 4)

    def occupied_points(self, t: float) -> np.ndarray:
        """World points of everything solid at instant ``t``, shape (P, 2)."""
        parts = [self._static]
        tt = np.array([t], dtype=float)
        for box, pts in self._boxes:
            if box.active(tt)[0]:
                parts.append(pts)
        for door in self.world.doors:
            parts.append(_segment_points(door.segments(tt), self._spacing))
        for person, local in self._people:
            centre = person.positions(tt)[0]
            if np.isfinite(centre[0]):
                parts.append(local + centre[:2])
        return np.concatenate(parts)

    def frame(self, t: float, true_pose: tuple[float, float, float],
              odom_pose: tuple[float, float, float] | None = None) -> GroundTruthFrame:
        """
        Rasterise the window around the robot at instant ``t``, in the odometry frame.

        ``true_pose`` is the robot's pose in the world, ``odom_pose`` where its
        odometry puts it (the same without drift).
        """
        odom_pose = true_pose if odom_pose is None else odom_pose
        res, n = self.resolution, self.cells
        delta = odom_pose[2] - true_pose[2]
        c, s = math.cos(delta), math.sin(delta)
        origin_ix = math.floor(odom_pose[0] / res) - n // 2
        origin_iy = math.floor(odom_pose[1] / res) - n // 2
        origin_x, origin_y = origin_ix * res, origin_iy * res

        # Floor: cell centres taken back into the world and tested against the interior.
        centres = (np.arange(n) + 0.5) * res
        ox, oy = np.meshgrid(origin_x + centres - odom_pose[0], origin_y + centres - odom_pose[1])
        wx = c * ox + s * oy + true_pose[0]
        wy = -s * ox + c * oy + true_pose[1]
        inside = np.zeros((n, n), dtype=bool)
        for x0, y0, x1, y1 in self._interior:
            inside |= (wx >= x0 - 1e-9) & (wx <= x1 + 1e-9) & (wy >= y0 - 1e-9) & (wy <= y1 + 1e-9)
        grid = np.where(inside, np.int8(FREE), np.int8(UNKNOWN)).astype(np.int8)

        # Solids: world points carried into the odometry frame and binned.
        pts = self.occupied_points(t)
        px, py = pts[:, 0] - true_pose[0], pts[:, 1] - true_pose[1]
        qx = c * px - s * py + odom_pose[0]
        qy = s * px + c * py + odom_pose[1]
        col = np.floor((qx - origin_x) / res + 1e-9).astype(np.int64)
        row = np.floor((qy - origin_y) / res + 1e-9).astype(np.int64)
        ok = (col >= 0) & (col < n) & (row >= 0) & (row < n)
        grid[row[ok], col[ok]] = OCCUPIED
        return GroundTruthFrame(origin_x, origin_y, res, n, n, grid.reshape(-1))
