"""The seeded world generator: the same world for the same number, a free path in every one."""

from __future__ import annotations

import math

from dyngrid_ros.sim.drive_scenes import build_drive_scene
from dyngrid_ros.sim.freepath import shortest_path
from dyngrid_ros.sim.random_worlds import LAYOUTS, PASSAGE_MARGIN, random_scene, ROBOT_RADIUS
from dyngrid_ros.sim.stepper import Obstacles
from dyngrid_ros.sim.world import Box, closed_polyline, Rect, Wall, World
import numpy as np
import pytest


def layout(scene) -> tuple:
    w = scene.world
    return (scene.start, scene.goal, w.walls, w.boxes, w.doors, [p.walks for p in w.people],
            scene.events)


def test_the_same_number_gives_the_same_world() -> None:
    assert layout(random_scene(7)) == layout(random_scene(7))
    assert layout(random_scene(7)) != layout(random_scene(8))
    # The seed of a run picks the world unless one is named.
    assert layout(build_drive_scene('random', 7)) == layout(random_scene(7))
    assert layout(build_drive_scene('random', 3, world=7)) == layout(random_scene(7))


def _check_free_path(number: int) -> str:
    scene = random_scene(number)
    path = shortest_path(scene.world, scene.start, scene.goal, ROBOT_RADIUS)
    assert math.isfinite(path.length), number
    assert scene.events['optimal_length'] == pytest.approx(path.length - scene.goal_tolerance)
    assert scene.events['straight_distance'] == pytest.approx(
        math.dist(scene.start[:2], scene.goal))
    assert path.length >= scene.events['straight_distance'] - 0.15
    # Every point of it keeps the disc off the static structure (checked here apart
    # from the search: the simulator's own clearance, people and doors left out).
    static = World(walls=scene.world.walls, boxes=scene.world.boxes)
    c = Obstacles(static).clearance(path.points[:, 0], path.points[:, 1],
                                    np.zeros(len(path.points)), ROBOT_RADIUS)
    assert c.min() > 0.0, number
    # ... and a path with room to spare for the avoider's safety distance.
    wide = shortest_path(scene.world, scene.start, scene.goal, ROBOT_RADIUS,
                         margin=PASSAGE_MARGIN)
    c = Obstacles(static).clearance(wide.points[:, 0], wide.points[:, 1],
                                    np.zeros(len(wide.points)), ROBOT_RADIUS)
    assert c.min() > PASSAGE_MARGIN - 0.01, number
    return scene.events['layout']


def test_every_world_has_a_free_path_from_start_to_goal() -> None:
    kinds = {_check_free_path(n) for n in range(12)}
    assert kinds == set(LAYOUTS)


@pytest.mark.slow
def test_the_first_hundred_worlds_have_a_free_path() -> None:
    for n in range(100):
        _check_free_path(n)


def test_worlds_have_clutter_doors_and_people_between_them() -> None:
    scenes = [random_scene(n) for n in range(30)]
    assert any(s.world.doors for s in scenes)
    counts = {len(s.world.people) for s in scenes}
    assert counts == {0, 1, 2, 3}
    legs = [b for s in scenes for b in s.world.boxes if b.width == 0.05]
    assert legs and len(legs) % 4 == 0                  # tables: four thin legs each
    for s in scenes:
        for b in s.world.boxes:
            r = s.world.interior[0]
            assert r.x0 < b.cx < r.x1 and r.y0 < b.cy < r.y1


def test_the_grid_search_finds_the_way_round_and_none_through_a_wall() -> None:
    walls = closed_polyline([(-1.025, -2.025), (8.025, -2.025), (8.025, 2.025),
                             (-1.025, 2.025)])
    room = [Rect(-1.025, -2.025, 8.025, 2.025)]
    # A box across the middle, a 1 m gap at the top.
    box = Box(3.0, -0.525, 0.4, 3.0)
    path = shortest_path(World(walls=walls, boxes=[box], interior=room), (0.0, 0.0),
                         (6.0, 0.0), ROBOT_RADIUS)
    assert math.isfinite(path.length) and path.length > 6.3
    assert path.points[:, 1].max() > 1.0 - 0.05            # it went over the top
    wall = Wall(3.025, -2.025, 3.025, 2.025)
    blocked = shortest_path(World(walls=[*walls, wall], interior=room), (0.0, 0.0), (6.0, 0.0),
                            ROBOT_RADIUS)
    assert blocked.length == math.inf and len(blocked.points) == 0
    straight = shortest_path(World(walls=walls, interior=room), (0.05, 0.05), (6.05, 2.05 - 0.6),
                             ROBOT_RADIUS)
    assert straight.length == pytest.approx(math.hypot(6.0, 1.4), rel=0.03)
