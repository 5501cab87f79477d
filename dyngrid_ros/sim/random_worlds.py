"""
Worlds nobody tuned to: a seeded generator of closed-loop scenes, in the manner of BARN's.

BARN (Perille et al. 2020) draws its 300 worlds from a seed and keeps those
with a free path from the start to the goal. :func:`random_scene` does the
same for rooms a Pioneer drives through: world ``n`` is one of

- ``hall``: one room, 9-13 m by 5-8 m;
- ``rooms``: the same cut by one or two partitions, each with one or two
  doorways 1.0-1.6 m wide, a doorway's door open from the start or opening
  at a time of the run (a door leaf is a solid the sonar hears);
- ``corridor``: 12-14 m long and 1.8-2.6 m wide,

cluttered at random with boxes (0.3-1.0 m, any yaw), square pillars
(0.2-0.35 m) and tables that the sonar meets only as their four thin legs
(5 cm), with 0-3 people who walk to and fro between two far points of the
world along a free path (0.8-1.3 m/s, starting in the first 8 s). The robot
starts near one end facing the other, the goal near the other end. A world
is kept only when the robot's disc has a free path from start to goal past
the static structure with :data:`PASSAGE_MARGIN` to spare on each side (the
avoider's safety distance and half a cell: a gap the avoider's own rules
forbid is no test of a map); doors are left out, as they open
(:func:`~dyngrid_ros.sim.freepath.shortest_path`). Otherwise the generator
draws again from the same stream, so world ``n`` is always the same world. The scene's ``events``
hold its layout, the goal's straight-line distance and the shortest free
path's length (less the goal tolerance). No ROS import.
"""

from __future__ import annotations

import math

from dyngrid_ros.sim.drive_scene import DriveScene, DURATION, ROUGH
from dyngrid_ros.sim.freepath import free_cells, shortest_path
from dyngrid_ros.sim.world import Box, closed_polyline, Door, Person, Rect, Wall, World
import numpy as np

__all__ = ['LAYOUTS', 'MAX_ATTEMPTS', 'PASSAGE_MARGIN', 'random_scene']

#: The kinds of world.
LAYOUTS = ('hall', 'rooms', 'corridor')
#: Draws before a world number gives up (none has needed more than a few).
MAX_ATTEMPTS = 100
#: The robot's footprint for the free path (the Pioneer's swing radius, m).
ROBOT_RADIUS = 0.267
#: What a kept world's free path spares on each side of the robot's disc (m).
PASSAGE_MARGIN = 0.15
PERSON_RADIUS = 0.2


def _snap(v: float) -> float:
    # Odd multiples of 0.025 m: a wall is one cell thick in the ground truth.
    return round((v - 0.025) / 0.05) * 0.05 + 0.025


def _partitions(rng: np.random.Generator, x0: float, x1: float, y0: float, y1: float
                ) -> tuple[list[Wall], list[Door], list[float]]:
    count = int(rng.integers(1, 3))
    walls, doors, xs = [], [], []
    for k in range(count):
        x = _snap(x0 + (x1 - x0) * (k + 1) / (count + 1) + rng.uniform(-0.6, 0.6))
        xs.append(x)
        gaps = []
        for _ in range(int(rng.integers(1, 3))):
            width = float(rng.uniform(1.0, 1.6))
            low = float(rng.uniform(y0 + 0.3, y1 - 0.3 - width))
            if all(low + width + 0.4 < g0 or low > g1 + 0.4 for g0, g1 in gaps):
                gaps.append((_snap(low), _snap(low + width)))
        gaps.sort()
        y = y0
        for g0, g1 in gaps:
            walls.append(Wall(x, y, x, g0, ROUGH))
            y = g1
        walls.append(Wall(x, y, x, y1, ROUGH))
        for g0, g1 in gaps:
            if rng.random() < 0.5:
                continue
            swing = math.pi if rng.random() < 0.5 else 0.0
            opens = float(rng.uniform(0.0, 25.0)) if rng.random() < 0.6 else 0.0
            schedule = ((0.0, 0.0), (opens, 0.0), (opens + 2.0, 1.0)) if opens else ((0.0, 1.0),)
            doors.append(Door(x, g0, g1 - g0, math.pi / 2, swing, schedule, roughness=ROUGH))
    return walls, doors, xs


def _clutter(rng: np.random.Generator, layout: str, bounds: tuple[float, float, float, float],
             keep_clear: list[tuple[float, float]], walls: list[Wall]) -> list[Box]:
    x0, y0, x1, y1 = bounds
    boxes: list[Box] = []
    spots: list[tuple[float, float, float]] = []
    wall_array = np.array([(w.x0, w.y0, w.x1, w.y1) for w in walls])

    def fits(x: float, y: float, reach: float) -> bool:
        if not (x0 + reach + 0.05 < x < x1 - reach - 0.05 and y0 + reach + 0.05 < y < y1
                - reach - 0.05):
            return False
        if any(math.hypot(x - a, y - b) < reach + 0.9 for a, b in keep_clear):
            return False
        if any(math.hypot(x - a, y - b) < reach + r + 0.1 for a, b, r in spots):
            return False
        ax, ay = wall_array[:, 0], wall_array[:, 1]
        ex, ey = wall_array[:, 2] - ax, wall_array[:, 3] - ay
        f = np.clip(((x - ax) * ex + (y - ay) * ey) / np.maximum(ex * ex + ey * ey, 1e-18), 0, 1)
        return bool(np.hypot(x - ax - f * ex, y - ay - f * ey).min() > reach + 0.1)

    def place(reach: float) -> tuple[float, float] | None:
        for _ in range(30):
            x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
            if fits(x, y, reach):
                spots.append((x, y, reach))
                return x, y
        return None

    small = layout == 'corridor'
    for _ in range(int(rng.integers(0, 3) if small else rng.integers(2, 7))):
        w, d = float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.3, 1.0 if not small else 0.5))
        at = place(0.5 * math.hypot(w, d))
        if at:
            boxes.append(Box(*at, w, d, yaw=float(rng.uniform(-math.pi, math.pi)),
                             roughness=ROUGH))
    for _ in range(int(rng.integers(0, 2) if small else rng.integers(1, 5))):
        side = float(rng.uniform(0.2, 0.35))
        at = place(0.75 * side)
        if at:
            boxes.append(Box(*at, side, side, yaw=float(rng.uniform(0, math.pi / 2)),
                             roughness=ROUGH))
    for _ in range(0 if small else int(rng.integers(0, 3))):
        w, d = float(rng.uniform(1.0, 1.4)), float(rng.uniform(0.6, 0.8))
        at = place(0.5 * math.hypot(w, d))
        if not at:
            continue
        yaw = float(rng.uniform(-math.pi, math.pi))
        c, s = math.cos(yaw), math.sin(yaw)
        for lx, ly in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            px, py = lx * (w / 2 - 0.05), ly * (d / 2 - 0.05)
            boxes.append(Box(at[0] + c * px - s * py, at[1] + s * px + c * py, 0.05, 0.05,
                             yaw=yaw, roughness=ROUGH))
    return boxes


def _people(rng: np.random.Generator, world: World, start: tuple[float, float],
            duration: float) -> list[Person]:
    free, ox, oy = free_cells(world, PERSON_RADIUS + 0.05, resolution=0.1)
    rows, cols = np.nonzero(free)
    if rows.size == 0:
        return []
    points = np.column_stack([ox + (cols + 0.5) * 0.1, oy + (rows + 0.5) * 0.1])
    far = np.hypot(points[:, 0] - start[0], points[:, 1] - start[1]) > 1.5
    points = points[far]
    people = []
    for _ in range(int(rng.integers(0, 4))):
        for _ in range(20):
            a, b = points[rng.integers(len(points))], points[rng.integers(len(points))]
            if math.dist(a, b) < 3.0:
                continue
            path = shortest_path(world, a, b, PERSON_RADIUS, resolution=0.1, margin=0.05)
            if math.isfinite(path.length):
                break
        else:
            continue
        way = path.points[::4]
        if not np.allclose(way[-1], path.points[-1]):
            way = np.vstack([way, path.points[-1]])
        speed = float(rng.uniform(0.8, 1.3))
        t = float(rng.uniform(0.0, 8.0))
        keys = [(t, float(way[0, 0]), float(way[0, 1]))]
        leg = way
        while t < duration + 5.0:
            for p, q in zip(leg[:-1], leg[1:]):
                t += math.dist(p, q) / speed
                keys.append((t, float(q[0]), float(q[1])))
            t += float(rng.uniform(0.0, 2.0))               # a pause at the end
            keys.append((t, float(leg[-1, 0]), float(leg[-1, 1])))
            leg = leg[::-1]
        people.append(Person(PERSON_RADIUS, (tuple(keys),)))
    return people


def _attempt(rng: np.random.Generator, number: int, duration: float) -> DriveScene:
    layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
    if layout == 'corridor':
        length, width = float(rng.uniform(12.0, 14.0)), float(rng.uniform(1.8, 2.6))
    else:
        length, width = float(rng.uniform(9.0, 13.0)), float(rng.uniform(5.0, 8.0))
    x0, x1 = -1.025, _snap(length - 1.0)
    y0, y1 = _snap(-width / 2), _snap(width / 2)
    walls = closed_polyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], roughness=ROUGH)
    doors: list[Door] = []
    if layout == 'rooms':
        inner, doors, _ = _partitions(rng, x0, x1, y0, y1)
        walls += inner
    margin = 0.7
    start = (0.0, float(rng.uniform(y0 + margin, y1 - margin)), 0.0)
    goal = (float(x1 - rng.uniform(0.8, 1.5)), float(rng.uniform(y0 + margin, y1 - margin)))
    boxes = _clutter(rng, layout, (x0, y0, x1, y1), [start[:2], goal], walls)
    world = World(walls=walls, boxes=boxes, doors=doors, interior=[Rect(x0, y0, x1, y1)])
    people = _people(rng, world, start[:2], duration)
    world = World(walls=walls, boxes=boxes, doors=doors, people=people,
                  interior=[Rect(x0, y0, x1, y1)])
    return DriveScene('random', world, start, goal, duration=duration,
                      events={'world': number, 'layout': layout, 'boxes': len(boxes),
                              'doors': len(doors), 'people': len(people)})


def random_scene(number: int, *, duration: float | None = None) -> DriveScene:
    """
    Build random world ``number`` (any integer >= 0): the same world for the same number.

    :raises ValueError: when no draw of :data:`MAX_ATTEMPTS` has a free path.
    """
    if number < 0:
        raise ValueError(f'world {number} is negative')
    rng = np.random.default_rng(np.random.SeedSequence([int(number), 23]))
    for attempt in range(MAX_ATTEMPTS):
        scene = _attempt(rng, number, DURATION if duration is None else float(duration))
        if not math.isfinite(shortest_path(scene.world, scene.start, scene.goal, ROBOT_RADIUS,
                                           margin=PASSAGE_MARGIN).length):
            continue
        path = shortest_path(scene.world, scene.start, scene.goal, ROBOT_RADIUS)
        if math.isfinite(path.length):
            scene.events.update({
                'attempt': attempt,
                'straight_distance': math.dist(scene.start[:2], scene.goal),
                'optimal_length': max(0.0, path.length - scene.goal_tolerance)})
            return scene
    raise ValueError(f'world {number}: no free path in {MAX_ATTEMPTS} draws')
