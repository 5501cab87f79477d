"""People who see the robot (the social force model): they keep apart and out of its way."""

from __future__ import annotations

from dyngrid_ros.sim.drive_scenes import build_drive_scene, DriveScene
from dyngrid_ros.sim.social_force import Crowd, Walker
from dyngrid_ros.sim.stepper import Simulation
from dyngrid_ros.sim.world import closed_polyline, Person, Rect, World
import numpy as np
import pytest

PERIOD = 0.1


def hall(people, *, duration=14.0) -> DriveScene:
    walls = closed_polyline([(-1.025, -3.025), (14.025, -3.025), (14.025, 3.025),
                             (-1.025, 3.025)])
    world = World(walls=walls, people=list(people),
                  interior=[Rect(-1.025, -3.025, 14.025, 3.025)])
    # The robot stands far from the people's way, at the far end.
    return DriveScene('hall', world, (0.0, -2.5, 0.0), (13.0, -2.5), duration=duration)


def head_on() -> list[Person]:
    # Two people on one line towards each other at 1 m/s: blind, they walk through each other.
    return [Person(0.2, (((0.0, 2.0, 0.5), (10.0, 12.0, 0.5)),)),
            Person(0.2, (((0.0, 12.0, 0.5), (10.0, 2.0, 0.5)),))]


def centres(sim: Simulation, t: np.ndarray) -> np.ndarray:
    return sim.world.discs_at(t)


def drive(sim: Simulation, seconds: float, command=(0.0, 0.0)) -> None:
    sim.advance(0, command)
    for k in range(1, int(round(seconds / PERIOD)) + 1):
        sim.advance(int(round(k * PERIOD * 1e9)), command)


@pytest.mark.parametrize('pedestrians', ['blind', 'reactive'])
def test_two_people_head_on(pedestrians) -> None:
    sim = Simulation(hall(head_on()), sonar=False, pedestrians=pedestrians)
    drive(sim, 10.0)
    t = np.arange(0.0, 10.0, 0.05)
    d = centres(sim, t)
    gap = np.hypot(d[:, 0, 0] - d[:, 1, 0], d[:, 0, 1] - d[:, 1, 1]) - 0.4
    if pedestrians == 'blind':
        assert gap.min() < -0.3                      # straight through each other
    else:
        assert gap.min() > 0.0                       # they kept apart
        # ... and still got where their keyframes go, about when they go there.
        end = centres(sim, np.array([10.0]))[0]
        assert abs(end[0, 0] - 12.0) < 0.6 and abs(end[1, 0] - 2.0) < 0.6


def test_a_reactive_person_walks_round_a_standing_robot() -> None:
    walls = closed_polyline([(-3.025, -3.025), (14.025, -3.025), (14.025, 3.025),
                             (-3.025, 3.025)])
    person = Person(0.2, (((0.0, 8.0, 0.05), (10.0, -2.0, 0.05)),))
    world = World(walls=walls, people=[person], interior=[Rect(-3.025, -3.025, 14.025, 3.025)])
    scene = DriveScene('hall', world, (0.0, 0.0, 0.0), (12.0, 0.0), duration=12.0)
    blind = Simulation(scene, sonar=False)
    drive(blind, 11.0)
    assert blind.contacts['dynamic'] == 1
    seeing = Simulation(scene, sonar=False, pedestrians='reactive')
    drive(seeing, 11.0)
    assert seeing.contacts['dynamic'] == 0 and seeing.min_clearance > 0.05


def test_a_walker_is_where_its_keyframes_are_when_nothing_is_in_the_way() -> None:
    person = Person(0.2, (((1.0, 2.0, 1.5), (9.0, 10.0, 1.5)),))
    sim = Simulation(hall([person]), sonar=False, pedestrians='reactive')
    drive(sim, 12.0)
    walker = sim.world.people[0]
    assert isinstance(walker, Walker) and walker.model == 'reactive'
    assert np.isnan(walker.positions(np.array([0.5, 11.0]))[:, 0]).all()   # not there, gone
    at = walker.positions(np.array([5.0, 8.95]))
    assert at[0, 0] == pytest.approx(6.0, abs=0.5) and at[1, 0] == pytest.approx(9.95, abs=0.3)
    assert at[0, 2] == 0.2


def test_a_trigger_gives_the_same_walker_new_keyframes() -> None:
    scene = build_drive_scene('step_out', 1)
    sim = Simulation(scene, sonar=False, pedestrians='reactive')
    before = sim.world.people[0]
    sim.advance(0, (0.0, 0.0))
    k = 0
    while not sim.fired and k < 200:
        k += 1
        sim.advance(int(k * PERIOD * 1e9), (0.5, 0.0))
    assert sim.fired and sim.world.people[0] is before
    assert before.walks == scene.triggers[0].apply(scene.world, sim.fired[0][0]).people[0].walks


def test_the_crowd_refuses_nothing_and_steps_nobody_without_people() -> None:
    crowd = Crowd(0.267)
    world = crowd.adopt(World(), 0.0)
    crowd.step(0.0, 1.0, (0.0, 0.0, 0.0), 0.5, world)
    assert world.people == []
