"""
Scenes for closed-loop runs: a world, where the robot starts, where it must go.

Unlike :mod:`~dyngrid_ros.sim.scenes`, the robot's path is not known in
advance: it is wherever the avoider takes it. Things that must happen when
the robot gets somewhere (a person stepping out in front of it, a door that
opens some seconds after it arrived) are :class:`Trigger` objects: when the
robot's true position first comes within ``radius`` of (x, y), ``apply``
gives the world from then on.

Walls lie on odd multiples of 0.025 m, as in the other scenes, so that a wall
is one cell thick in the ground truth; walls, furniture and doors have the
roughness of the calibrated ``corridor`` (painted plaster: a diffuse echo
besides the specular one, as a real Pioneer hears it). A seed varies each scene a little (a
person's speed and line, a door's delay, where the furniture stands), so that
twenty seeds are twenty different runs, with and without sonar noise.

- ``oncoming``: a person walks down a 2 m corridor towards the robot, a little
  off its centre line; the person does not give way.
- ``step_out``: a person steps out of a side passage into the robot's way,
  stands there, then walks on to the far wall.
- ``door``: a door across the corridor is closed when the robot gets there
  and opens some seconds later; the robot must wait (or turn back) and go
  through once it is open.
- ``cluttered``: a furnished room to cross; nothing moves.
- ``open``: a room with a box beside the way to the goal; nothing moves (the
  end-to-end test over DDS drives it).

Beside these, :data:`RANDOM` names the seeded worlds of
:mod:`~dyngrid_ros.sim.random_worlds`, which nobody tuned to.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Callable

from dyngrid_ros.sim.drive_scene import DriveScene, ROUGH, Trigger
from dyngrid_ros.sim.world import Box, closed_polyline, Door, Person, Rect, Wall, World
import numpy as np

__all__ = ['DRIVE_SCENES', 'DriveScene', 'RANDOM', 'SceneInfo', 'Trigger', 'build_drive_scene']

#: The name of the generated worlds (:mod:`~dyngrid_ros.sim.random_worlds`).
RANDOM = 'random'


@dataclass(frozen=True)
class SceneInfo:
    build: Callable[[np.random.Generator], DriveScene]
    description: str
    static: bool = False


def _jitter(rng: np.random.Generator, low: float, high: float) -> float:
    return float(rng.uniform(low, high))


def _oncoming(rng: np.random.Generator) -> DriveScene:
    y = 1.025
    walls = closed_polyline([(-1.025, -y), (14.025, -y), (14.025, y), (-1.025, y)],
                            roughness=ROUGH)
    speed = _jitter(rng, 0.8, 1.1)
    # Off the centre line, to one side or the other: there is room to pass if
    # the robot moves over in time (it and the person need 0.47 m between centres).
    line = _jitter(rng, 0.25, 0.45) * (1.0 if rng.random() < 0.5 else -1.0)
    t0 = _jitter(rng, 1.0, 3.0)
    x0, x1 = 13.5, -0.6
    person = Person(0.2, (((t0, x0, line), (t0 + (x0 - x1) / speed, x1, line)),))
    world = World(walls=walls, people=[person], interior=[Rect(-1.025, -y, 14.025, y)])
    return DriveScene('oncoming', world, (0.0, 0.0, 0.0), (12.0, 0.0),
                      events={'person_starts': t0, 'person_speed': speed})


def _step_out(rng: np.random.Generator) -> DriveScene:
    y = 1.525
    gap0, gap1 = 4.525, 5.525
    px = 0.5 * (gap0 + gap1)
    walls = [
        Wall(-1.025, y, gap0, y, ROUGH), Wall(gap1, y, 11.025, y, ROUGH),
        Wall(-1.025, -y, 11.025, -y, ROUGH),
        Wall(-1.025, -y, -1.025, y, ROUGH), Wall(11.025, -y, 11.025, y, ROUGH),
        *closed_polyline([(gap0, y), (gap0, 3.525), (gap1, 3.525), (gap1, y)], closed=False,
                         roughness=ROUGH),
    ]
    hidden = (px, 2.6)
    person = Person(0.2, (((0.0, *hidden),),))
    speed = _jitter(rng, 1.0, 1.4)
    stand = _jitter(rng, 2.0, 4.0)
    line = _jitter(rng, -0.2, 0.2)

    def step_out(world: World, t: float) -> World:
        t1 = t + (hidden[1] - line) / speed
        t2 = t1 + stand
        t3 = t2 + (line + 1.1) / speed
        walks = (((0.0, *hidden), (t, *hidden), (t1, px, line), (t2, px, line), (t3, px, -1.1)),
                 ((t3, px, -1.1),))
        return replace(world, people=[Person(0.2, walks)])

    radius = _jitter(rng, 2.8, 3.6)
    world = World(walls=walls, people=[person],
                  interior=[Rect(-1.025, -y, 11.025, y), Rect(gap0, y, gap1, 3.525)])
    return DriveScene('step_out', world, (0.0, 0.0, 0.0), (9.5, 0.0),
                      triggers=[Trigger('person steps out', px, 0.0, radius, step_out)],
                      events={'trigger_distance': radius, 'person_speed': speed,
                              'person_stands': stand})


def _door(rng: np.random.Generator) -> DriveScene:
    y = 1.025
    dx = 5.025
    low, high = -0.475, 0.525
    walls = [*closed_polyline([(-1.025, -y), (11.025, -y), (11.025, y), (-1.025, y)],
                              roughness=ROUGH),
             Wall(dx, -y, dx, low, ROUGH), Wall(dx, high, dx, y, ROUGH)]
    closed = Door(dx, low, high - low, math.pi / 2, 0.0, ((0.0, 0.0),), roughness=ROUGH)
    delay = _jitter(rng, 6.0, 12.0)

    def opens(world: World, t: float) -> World:
        door = replace(closed, schedule=((0.0, 0.0), (t + delay, 0.0), (t + delay + 2.0, 1.0)))
        return replace(world, doors=[door])

    world = World(walls=walls, doors=[closed], interior=[Rect(-1.025, -y, 11.025, y)])
    return DriveScene('door', world, (0.0, 0.0, 0.0), (9.0, 0.0),
                      triggers=[Trigger('door opens later', dx, 0.0, 1.8, opens)],
                      events={'door_delay': delay})


def _cluttered(rng: np.random.Generator) -> DriveScene:
    x0, y0, x1, y1 = -1.025, -2.525, 8.025, 2.525
    walls = closed_polyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], roughness=ROUGH)

    def near(x: float, y: float, spread: float = 0.1) -> tuple[float, float]:
        return x + _jitter(rng, -spread, spread), y + _jitter(rng, -spread, spread)

    boxes = [Box(*near(1.8, 0.45), 0.6, 0.6, roughness=ROUGH),
             Box(*near(3.2, -0.9), 0.8, 0.5, yaw=0.3, roughness=ROUGH),
             Box(*near(3.6, 1.4), 0.5, 0.9, roughness=ROUGH),
             Box(*near(5.0, 0.2), 0.4, 1.2, yaw=-0.2, roughness=ROUGH),
             Box(*near(6.3, -1.5), 0.9, 0.6, roughness=ROUGH),
             Box(*near(0.6, -1.9), 1.2, 0.5, roughness=ROUGH),
             # Two square pillars.
             Box(*near(2.5, 1.9), 0.3, 0.3, roughness=ROUGH),
             Box(*near(6.0, 1.2), 0.3, 0.3, yaw=0.5, roughness=ROUGH)]
    world = World(walls=walls, boxes=boxes, interior=[Rect(x0, y0, x1, y1)])
    return DriveScene('cluttered', world, (0.0, 0.0, 0.0), (7.0, 0.0))


def _open(rng: np.random.Generator) -> DriveScene:
    # The simple static scene of the end-to-end test: the way is clear, a box
    # stands beside it (0.4-0.6 m from the footprint's path), walls 2.5 m away.
    x0, y0, x1, y1 = -1.525, -2.525, 8.525, 2.525
    walls = closed_polyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], roughness=ROUGH)
    side = 1.0 if rng.random() < 0.5 else -1.0
    box = Box(3.5 + _jitter(rng, -0.3, 0.3), side * _jitter(rng, 1.1, 1.3), 0.8, 0.8,
              yaw=_jitter(rng, -0.4, 0.4), roughness=ROUGH)
    world = World(walls=walls, boxes=[box], interior=[Rect(x0, y0, x1, y1)])
    return DriveScene('open', world, (0.0, 0.0, 0.0), (7.0, 0.0))


DRIVE_SCENES: dict[str, SceneInfo] = {
    'oncoming': SceneInfo(_oncoming, 'a person walks down a 2 m corridor towards the robot'),
    'step_out': SceneInfo(_step_out, 'a person steps out of a side passage in front of the '
                          'robot, stands, then walks on'),
    'door': SceneInfo(_door, 'a door across the corridor is closed when the robot arrives '
                      'and opens some seconds later'),
    'cluttered': SceneInfo(_cluttered, 'a furnished room to cross; nothing moves',
                           static=True),
    'open': SceneInfo(_open, 'a room with a box beside the way to the goal; nothing moves '
                      '(the live end-to-end test)', static=True),
}


def build_drive_scene(name: str, seed: int = 0, *, duration: float | None = None,
                      world: int | None = None) -> DriveScene:
    """
    Build scene ``name`` as seed ``seed`` varies it.

    For :data:`RANDOM`, the world is ``world``, or the seed's own when None.

    :raises ValueError: for an unknown scene name.
    """
    if name == RANDOM:
        from dyngrid_ros.sim.random_worlds import random_scene
        return random_scene(int(seed) if world is None else int(world), duration=duration)
    try:
        info = DRIVE_SCENES[name]
    except KeyError:
        raise ValueError(f'unknown scene {name!r} (choose from {", ".join(DRIVE_SCENES)}, '
                         f'{RANDOM})') from None
    # The scene's own stream, apart from the sonar's: the same layout whatever the rule.
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
    scene = info.build(rng)
    if duration is not None:
        scene.duration = float(duration)
    return scene
