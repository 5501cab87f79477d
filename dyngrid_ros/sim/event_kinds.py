"""
What changed, for each scene event of a simulated bag: the door, a person, a box.

``dyngrid simulate`` records the scene, its duration and whether odometry
drifts in the bag's metadata (``custom_data`` key ``dyngrid.simulate``);
:meth:`EventKinds.from_bag_info` rebuilds that scene and so knows its moving
things (the scene's time 0 is the bag's first message, the odometry at 0).
Called by :class:`dyngrid_ros.evaluation.scene.SceneScorer` with the cells whose true
state has just changed, it names for each the kind of the moving thing
(``door``, ``person``, ``box``: a box that comes or goes) nearest to it, within
the tolerance, in the truth frame before or at the change; ``other`` if none
is (a change no moving thing explains). Cells are in the odometry frame, as the
ground truth is; with drift they are taken into the world with the robot's
odometry pose and its true pose at the change.
"""

from __future__ import annotations

import json
import math
from typing import Any, Callable, Mapping, Sequence

from dyngrid_ros.sim.scenes import build_scene, Scene, SCENES
from dyngrid_ros.sim.world import Box, Door, Person
import numpy as np

__all__ = ['EventKinds', 'KINDS', 'OTHER']

#: The kinds of moving thing, in the order the tables list them.
KINDS = ('door', 'person', 'box')
#: A change no moving thing explains.
OTHER = 'other'

_Distance = Callable[[np.ndarray, float], np.ndarray]


def _segment_distance(xy: np.ndarray, seg: np.ndarray) -> np.ndarray:
    x0, y0, x1, y1 = seg
    d = np.array([x1 - x0, y1 - y0])
    rel = xy - (x0, y0)
    s = np.clip(rel @ d / max(float(d @ d), 1e-18), 0.0, 1.0)
    return np.hypot(*(rel - s[:, None] * d).T)


def _door(door: Door) -> _Distance:
    def distance(xy: np.ndarray, t: float) -> np.ndarray:
        return _segment_distance(xy, door.segments(np.array([t]))[0])
    return distance


def _person(person: Person) -> _Distance:
    def distance(xy: np.ndarray, t: float) -> np.ndarray:
        x, y, r = person.positions(np.array([t]))[0]
        if not math.isfinite(x):
            return np.full(len(xy), math.inf)
        return np.maximum(np.hypot(xy[:, 0] - x, xy[:, 1] - y) - r, 0.0)
    return distance


def _box(box: Box) -> _Distance:
    c, s = math.cos(box.yaw), math.sin(box.yaw)

    def distance(xy: np.ndarray, t: float) -> np.ndarray:
        if not box.active(np.array([t]))[0]:
            return np.full(len(xy), math.inf)
        dx, dy = xy[:, 0] - box.cx, xy[:, 1] - box.cy
        u = np.maximum(np.abs(c * dx + s * dy) - box.width / 2, 0.0)
        v = np.maximum(np.abs(-s * dx + c * dy) - box.depth / 2, 0.0)
        return np.hypot(u, v)
    return distance


class EventKinds:
    """Name the moving thing behind each change of a scene's ground truth (an EventLabeller)."""

    def __init__(self, scene: Scene, *, drift: bool = False, start: float = 0.0) -> None:
        """Label changes in ``scene``, whose time 0 is ``start`` in the stamps (s)."""
        self.scene = scene
        self.drift = drift
        self.start = float(start)
        world = scene.world
        self._things: list[tuple[str, _Distance]] = (
            [('door', _door(d)) for d in world.doors]
            + [('person', _person(p)) for p in world.people]
            + [('box', _box(b)) for b in world.boxes
               if tuple(map(tuple, b.present)) != ((0.0, math.inf),)])

    @classmethod
    def from_bag_info(cls, info: Mapping[str, Any]) -> EventKinds | None:
        """Rebuild the scene of a ``dyngrid simulate`` bag from its :func:`bag_info`; else None."""
        text = (info.get('custom_data') or {}).get('dyngrid.simulate')
        if text is None:
            return None
        try:
            settings: dict[str, Any] = json.loads(text)
            name, duration = settings['scene'], float(settings['duration'])
        except (ValueError, KeyError, TypeError):
            return None
        if name not in SCENES:
            return None
        return cls(build_scene(name, duration), drift=bool(settings.get('drift', False)),
                   start=info['start_ns'] * 1e-9)

    def _to_world(self, xy: np.ndarray, t: float,
                  pose: tuple[float, float, float] | None) -> np.ndarray:
        if not self.drift or pose is None:
            return xy
        tx, ty, tyaw = (float(a) for a in self.scene.truth.at(np.array(t)))
        delta = pose[2] - tyaw
        c, s = math.cos(delta), math.sin(delta)
        dx, dy = xy[:, 0] - pose[0], xy[:, 1] - pose[1]
        return np.column_stack([c * dx + s * dy + tx, -s * dx + c * dy + ty])

    def __call__(self, xy: np.ndarray, t_before: float, t_after: float,
                 pose: tuple[float, float, float] | None, tolerance: float) -> Sequence[str]:
        """Name the kind of each cell centre's change between the two truth frames."""
        t_before, t_after = t_before - self.start, t_after - self.start
        xy = self._to_world(np.asarray(xy, dtype=float).reshape(-1, 2), t_after, pose)
        if not self._things or not len(xy):
            return [OTHER] * len(xy)
        near = np.array([np.minimum(distance(xy, t_before), distance(xy, t_after))
                         for _, distance in self._things])
        best = near.argmin(axis=0)
        return [self._things[i][0] if near[i, k] <= tolerance else OTHER
                for k, i in enumerate(best.tolist())]
