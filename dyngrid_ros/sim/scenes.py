"""
The simulator's scenes: a world, the robot's true trajectory, and what happens.

Coordinates are chosen so the robot starts at the odometry origin facing +x
and walls lie on cell centres of a 0.05 m grid (odd multiples of 0.025 m), so
that a wall is exactly one cell thick in the ground truth.

- ``static``: a furnished room; the robot turns on the spot, one turn each
  way. Nothing moves: every change in the map is noise.
- ``corridor``: the robot drives up and down a 23 m corridor 2.15 m wide at
  0.45 m/s, keeping 0.05 m right of the centre line; a person crosses in
  front of it at a junction each time it approaches, and a side door opens
  and closes once a minute. Its walls, door and furniture are rough (diffuse
  echoes, see :mod:`~dyngrid_ros.sim.sonar_physics`): calibrated against a
  real Pioneer corridor log.
- ``arrive_leave``: the robot stands still in a room. A box that stood in
  front of it from the start leaves at half time (the paper's sequence A: a
  long-occupied cell becomes empty), and two thirds in a second box arrives
  front left where there was free space (sequence B: a long-empty cell
  becomes occupied).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

from dyngrid_ros.sim.robot import drive_commands, follow_waypoints, Trajectory
from dyngrid_ros.sim.world import Box, closed_polyline, Door, Person, Rect, Wall, World
import numpy as np

__all__ = ['SCENES', 'Scene', 'SceneSpec', 'build_scene']

#: Margin of trajectory beyond the run, so interpolation never runs off its end.
_MARGIN = 1.0


@dataclass
class Scene:
    """A built scene: the world, the robot's true trajectory and notable events."""

    name: str
    world: World
    truth: Trajectory
    events: dict[str, object]


@dataclass(frozen=True)
class SceneSpec:
    build: Callable[[float], Scene]
    default_duration: float
    description: str


def _static(duration: float) -> Scene:
    room = closed_polyline([(-2.525, -2.025), (3.525, -2.025), (3.525, 2.475), (-2.525, 2.475)])
    boxes = [Box(1.775, 1.275, 0.6, 0.4),
             Box(-1.275, -1.075, 0.5, 0.5, yaw=0.3),
             Box(2.825, -1.275, 0.4, 0.9)]
    pillar = Person(0.15, (((0.0, -1.475, 1.475),),))
    world = World(walls=room, boxes=boxes, people=[pillar],
                  interior=[Rect(-2.525, -2.025, 3.525, 2.475)])
    turn = 2 * math.pi / 0.3
    truth = drive_commands([(turn, 0.0, 0.3), (turn, 0.0, -0.3)], duration + _MARGIN)
    return Scene('static', world, truth, {})


def _door_schedule(duration: float) -> tuple[tuple[float, float], ...]:
    keys: list[tuple[float, float]] = [(0.0, 0.0)]
    for start in np.arange(0.0, duration + 60.0, 60.0):
        keys += [(start + 10.0, 0.0), (start + 12.0, 1.0), (start + 40.0, 1.0),
                 (start + 42.0, 0.0)]
    return tuple(keys)


def _crossings(truth: Trajectory, duration: float, junction_x: float, lead: float,
               speed: float, half_span: float) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """
    Schedule walks across the junction, one each time the robot approaches it.

    The person is in the middle of the corridor when the robot, driving towards
    the junction, is ``lead`` metres before it; walks alternate direction.
    """
    times = []
    for line, heading in ((junction_x - lead, 1.0), (junction_x + lead, -1.0)):
        side = np.sign(truth.x - line)
        passing = np.nonzero((side[:-1] == -heading) & (side[1:] == heading))[0]
        times += [float(truth.t[i + 1]) for i in passing if truth.t[i + 1] <= duration]
    walks = []
    for n, tc in enumerate(sorted(times)):
        y0 = half_span if n % 2 else -half_span
        dt = half_span / speed
        walks.append(((tc - dt, junction_x, y0), (tc + dt, junction_x, -y0)))
    return tuple(walks)


#: The corridor's walls (m): 2.15 m apart, as the real Pioneer corridor log (about
#: 2.1 m), on odd multiples of 0.025 m; the robot drives ``CORRIDOR_KEEP_RIGHT`` right of the
#: centre line each way.
CORRIDOR_LEFT = 1.125
CORRIDOR_RIGHT = -1.025
CORRIDOR_KEEP_RIGHT = 0.05
#: The real corridor's speed (m/s).
CORRIDOR_SPEED = 0.45
#: Roughness of the corridor's painted walls, door leaf and furniture (see sonar_physics).
CORRIDOR_ROUGHNESS = 1.0


def _corridor(duration: float) -> Scene:
    yl, yr, rough = CORRIDOR_LEFT, CORRIDOR_RIGHT, CORRIDOR_ROUGHNESS
    walls = [
        # Left wall, with the side door's gap at 6.025..6.925 and the junction at 10..11.
        Wall(-3.025, yl, 6.025, yl, rough), Wall(6.925, yl, 10.025, yl, rough),
        Wall(11.025, yl, 20.025, yl, rough),
        # Right wall with the junction.
        Wall(-3.025, yr, 10.025, yr, rough), Wall(11.025, yr, 20.025, yr, rough),
        # Ends.
        Wall(-3.025, yr, -3.025, yl, rough), Wall(20.025, yr, 20.025, yl, rough),
        # The side room behind the door.
        *closed_polyline([(5.025, yl), (5.025, yl + 3.0), (8.025, yl + 3.0), (8.025, yl)],
                         closed=False, roughness=rough),
        # The junction's two alcoves, where the person comes from and goes to.
        *closed_polyline([(10.025, yl), (10.025, yl + 2.0), (11.025, yl + 2.0), (11.025, yl)],
                         closed=False, roughness=rough),
        *closed_polyline([(10.025, yr), (10.025, yr - 2.0), (11.025, yr - 2.0), (11.025, yr)],
                         closed=False, roughness=rough),
    ]
    boxes = [Box(3.025, yr + 0.2, 0.8, 0.3, roughness=rough),
             Box(7.275, yl + 2.25, 0.6, 0.6, roughness=rough),
             Box(15.025, yl - 0.2, 1.2, 0.3, roughness=rough)]
    door = Door(6.025, yl, 0.9, 0.0, math.pi / 2, _door_schedule(duration), roughness=rough)
    back = 2 * CORRIDOR_KEEP_RIGHT
    truth = follow_waypoints([(16.0, 0.0), (16.0, back), (0.0, back), (0.0, 0.0)],
                             duration + _MARGIN, v_max=CORRIDOR_SPEED, w_max=0.5)
    centre = (yl + yr) / 2
    walks = _crossings(truth, duration, 10.525, 2.5, 1.2, 2.75)
    walks = tuple(tuple((t, x, y + centre) for t, x, y in walk) for walk in walks)
    person = Person(0.2, walks)
    world = World(walls=walls, boxes=boxes, people=[person] if walks else [], doors=[door],
                  interior=[Rect(-3.025, yr, 20.025, yl), Rect(5.025, yl, 8.025, yl + 3.0),
                            Rect(10.025, yr - 2.0, 11.025, yl + 2.0)])
    return Scene('corridor', world, truth,
                 {'crossings': [w[0][0] + (w[1][0] - w[0][0]) / 2 for w in walks],
                  'door': door, 'person_x': 10.525})


def _arrive_leave(duration: float) -> Scene:
    room = closed_polyline([(-2.025, -2.525), (3.525, -2.525), (3.525, 2.525), (-2.025, 2.525)])
    leave = 0.5 * duration
    arrive = 2.0 * duration / 3.0
    bearing = math.radians(50.0)
    old = Box(1.525, 0.0, 0.4, 0.75, present=((0.0, leave),))
    new = Box(1.5 * math.cos(bearing), 1.5 * math.sin(bearing), 0.4, 0.75, yaw=bearing,
              present=((arrive, math.inf),))
    corner = Box(-1.275, -1.775, 0.6, 0.5)
    world = World(walls=room, boxes=[old, new, corner],
                  interior=[Rect(-2.025, -2.525, 3.525, 2.525)])
    truth = drive_commands([(1.0, 0.0, 0.0)], duration + _MARGIN)
    return Scene('arrive_leave', world, truth,
                 {'leave': leave, 'arrive': arrive, 'leaving_box': old, 'arriving_box': new})


SCENES: dict[str, SceneSpec] = {
    'static': SceneSpec(_static, 60.0, 'a furnished room, the robot turning on the spot'),
    'corridor': SceneSpec(_corridor, 120.0, 'driving up and down a corridor; a person '
                          'crosses in front, a side door opens and closes'),
    'arrive_leave': SceneSpec(_arrive_leave, 120.0, 'standing still: a long-standing box '
                              'leaves at half time, another arrives at two thirds'),
}


def build_scene(name: str, duration: float) -> Scene:
    """
    Build scene ``name`` for a run of ``duration`` seconds.

    :raises ValueError: for an unknown scene name.
    """
    try:
        spec = SCENES[name]
    except KeyError:
        raise ValueError(f'unknown scene {name!r} (choose from {", ".join(SCENES)})') from None
    return spec.build(float(duration))
