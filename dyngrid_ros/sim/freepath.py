"""
The shortest free path of a disc through a world's static structure: a grid search.

Cells of ``resolution`` are free when their centre is at least the disc's
radius plus ``margin`` from every wall and every box that stands for the
whole run (people and doors are left out: people move, and doors open). The
distance from the start spreads over the free cells along 16 moves (the
eight neighbours and the eight knight's moves, each through free cells only),
so a path's length is within about 3 % of the straight one's, relaxed with
numpy until nothing changes. No ROS import.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from dyngrid_ros.sim.world import World
import numpy as np

__all__ = ['FreePath', 'free_cells', 'shortest_path']

# (drow, dcol) of the 16 moves.
_MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)] + [
    (dr, dc) for dr in (-2, -1, 1, 2) for dc in (-2, -1, 1, 2) if abs(dr) != abs(dc)]


class FreePath(NamedTuple):
    """The length (m; inf when there is none) and the cells' centres of a path."""

    length: float
    points: np.ndarray


def _static_segments(world: World) -> np.ndarray:
    walls = [(w.x0, w.y0, w.x1, w.y1) for w in world.walls]
    for box in world.boxes:
        if box.present != ((0.0, math.inf),):
            continue
        c = box.corners()
        walls += [(*c[i], *c[(i + 1) % 4]) for i in range(4)]
    return np.array(walls, dtype=float).reshape(-1, 4)


def _bounds(world: World) -> tuple[float, float, float, float]:
    edges = np.array([(w.x0, w.y0, w.x1, w.y1) for w in world.walls]
                     + [(r.x0, r.y0, r.x1, r.y1) for r in world.interior]).reshape(-1, 4)
    return (float(edges[:, [0, 2]].min()), float(edges[:, [1, 3]].min()),
            float(edges[:, [0, 2]].max()), float(edges[:, [1, 3]].max()))


def free_cells(world: World, radius: float, *, resolution: float = 0.1, margin: float = 0.03
               ) -> tuple[np.ndarray, float, float]:
    """
    Give the free cells (rows along y) and the grid's origin (x, y of cell (0, 0)'s corner).

    A cell is free inside the world's interior and at least ``radius + margin``
    from the static structure.
    """
    x0, y0, x1, y1 = _bounds(world)
    cols = int(math.ceil((x1 - x0) / resolution))
    rows = int(math.ceil((y1 - y0) / resolution))
    cx = x0 + (np.arange(cols) + 0.5) * resolution
    cy = y0 + (np.arange(rows) + 0.5) * resolution
    px, py = np.meshgrid(cx, cy)
    px, py = px.ravel(), py.ravel()
    inside = np.zeros(px.size, dtype=bool)
    for r in world.interior:
        inside |= (px >= r.x0) & (px <= r.x1) & (py >= r.y0) & (py <= r.y1)
    seg = _static_segments(world)
    d = np.full(px.size, np.inf)
    for chunk in range(0, len(seg), 32):
        s = seg[chunk:chunk + 32]
        ax, ay = s[:, 0], s[:, 1]
        ex, ey = s[:, 2] - ax, s[:, 3] - ay
        qx, qy = px[:, None] - ax, py[:, None] - ay
        f = np.clip((qx * ex + qy * ey) / np.maximum(ex * ex + ey * ey, 1e-18), 0.0, 1.0)
        d = np.minimum(d, np.hypot(qx - f * ex, qy - f * ey).min(axis=1))
    free = inside & (d >= radius + margin)
    return free.reshape(rows, cols), x0, y0


def _shift(a: np.ndarray, dr: int, dc: int, fill: float | bool) -> np.ndarray:
    # out[r, c] = a[r - dr, c - dc]
    out = np.full_like(a, fill)
    rows, cols = a.shape
    out[max(0, dr):rows + min(0, dr), max(0, dc):cols + min(0, dc)] = \
        a[max(0, -dr):rows - max(0, dr), max(0, -dc):cols - max(0, dc)]
    return out


def shortest_path(world: World, start: Sequence[float], goal: Sequence[float], radius: float,
                  *, resolution: float = 0.1, margin: float = 0.03) -> FreePath:
    """
    Find the shortest free path of a disc of ``radius`` from ``start`` to ``goal``.

    :returns: its length from the start's cell centre to the goal's (inf and no
        points when the goal's cell cannot be reached or either end is not free).
    """
    free, ox, oy = free_cells(world, radius, resolution=resolution, margin=margin)
    rows, cols = free.shape

    def cell(p: Sequence[float]) -> tuple[int, int]:
        return (min(rows - 1, max(0, int((p[1] - oy) / resolution))),
                min(cols - 1, max(0, int((p[0] - ox) / resolution))))

    s, g = cell(start), cell(goal)
    if not (free[s] and free[g]):
        return FreePath(math.inf, np.zeros((0, 2)))
    moves = []
    for dr, dc in _MOVES:
        ok = free & _shift(free, dr, dc, False)
        sr, sc = int(np.sign(dr)), int(np.sign(dc))
        if abs(dr) == 2:                    # a knight's move crosses two cells on its way
            ok &= _shift(free, dr - sr, dc, False) & _shift(free, dr - sr, 0, False)
        elif abs(dc) == 2:
            ok &= _shift(free, dr, dc - sc, False) & _shift(free, 0, dc - sc, False)
        elif dr and dc:
            ok &= _shift(free, dr, 0, False) & _shift(free, 0, dc, False)
        moves.append((dr, dc, ok, resolution * math.hypot(dr, dc)))
    dist = np.full(free.shape, np.inf)
    dist[s] = 0.0
    for _ in range(4 * (rows + cols) + 16):
        best = dist
        for dr, dc, ok, step in moves:
            best = np.minimum(best, np.where(ok, _shift(dist, dr, dc, np.inf) + step, np.inf))
        if np.array_equal(best, dist):
            break
        dist = best
    if not np.isfinite(dist[g]):
        return FreePath(math.inf, np.zeros((0, 2)))
    # Walk back down the distances.
    path = [g]
    while path[-1] != s:
        r, c = path[-1]
        options = []
        for dr, dc, ok, step in moves:
            pr, pc = r - dr, c - dc
            if 0 <= pr < rows and 0 <= pc < cols and ok[r, c] and \
                    math.isclose(dist[pr, pc] + step, dist[r, c], abs_tol=1e-9):
                options.append((dist[pr, pc], (pr, pc)))
        path.append(min(options)[1])
    cells = np.array(path[::-1], dtype=float)
    points = np.column_stack([ox + (cells[:, 1] + 0.5) * resolution,
                              oy + (cells[:, 0] + 0.5) * resolution])
    return FreePath(float(dist[g]), points)
