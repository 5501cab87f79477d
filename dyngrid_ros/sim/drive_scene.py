"""
What a closed-loop scene is: a world, a start pose, a goal and the triggers that change the world.

The scenes themselves are made in :mod:`~dyngrid_ros.sim.drive_scenes` (the
named ones) and :mod:`~dyngrid_ros.sim.random_worlds` (the seeded ones);
both take these from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple

from dyngrid_ros.sim.scenes import CORRIDOR_ROUGHNESS
from dyngrid_ros.sim.world import World

__all__ = ['DURATION', 'DriveScene', 'ROUGH', 'Trigger']

#: Default length of a closed-loop run (s).
DURATION = 60.0
#: Every wall, box and door is painted plaster, as the calibrated corridor's.
ROUGH = CORRIDOR_ROUGHNESS


class Trigger(NamedTuple):
    """A change of the world once the robot comes within ``radius`` of (x, y)."""

    name: str
    x: float
    y: float
    radius: float
    apply: Callable[[World, float], World]


@dataclass
class DriveScene:
    """A scene to drive through: the world, the start pose, the goal and the triggers."""

    name: str
    world: World
    start: tuple[float, float, float]
    goal: tuple[float, float]
    duration: float = DURATION
    goal_tolerance: float = 0.3
    triggers: list[Trigger] = field(default_factory=list)
    events: dict[str, float] = field(default_factory=dict)
