"""VFH+ (dyngrid_ros.core.vfh) against hand-made grids: no ROS."""

from __future__ import annotations

import math
from typing import NamedTuple

from dyngrid_ros.core.mapper import GridMessage
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.vfh import Command, STALL_GAP, STATES, VFHParams, VFHPlanner
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

RES = 0.05
SIZE = 8.0
FREE = 10          # a cell seen empty
OCCUPIED = 100     # a cell seen occupied


def make_grid(boxes=(), *, fill: int = FREE, value: int = OCCUPIED, res: float = RES,
              size: float = SIZE, centre: tuple[float, float] = (0.0, 0.0)) -> GridMessage:
    """Build a square grid around ``centre`` of ``fill``, with ``boxes`` (x0, y0, x1, y1) set."""
    n = round(size / res)
    data = np.full((n, n), fill, dtype=np.int8)
    ox, oy = centre[0] - size / 2, centre[1] - size / 2
    cx = ox + (np.arange(n) + 0.5) * res
    cy = oy + (np.arange(n) + 0.5) * res
    for x0, y0, x1, y1 in boxes:
        cols = (cx >= x0) & (cx <= x1)
        rows = (cy >= y0) & (cy <= y1)
        data[np.ix_(rows, cols)] = value
    return GridMessage(ox, oy, res, n, n, data.ravel())


def wall(x: float, y0: float, y1: float) -> tuple[float, float, float, float]:
    """Give a wall one cell thick across the x axis at ``x``, from ``y0`` to ``y1``."""
    return (x, y0, x + RES, y1)


def test_free_grid_keeps_the_goal_direction():
    planner = VFHPlanner()
    goal = (3.0, 0.8)
    cmd = planner.command(make_grid(), (0.0, 0.0, 0.0), goal)
    assert cmd.state == 'driving'
    assert cmd.direction == pytest.approx(math.atan2(0.8, 3.0), abs=1e-9)
    assert cmd.w > 0.0
    assert 0.0 < cmd.v <= planner.params.max_speed


def test_goal_direction_kept_past_obstacles_beside_the_path():
    # Walls along both sides of a 1.6 m wide corridor: the goal straight down it is free.
    grid = make_grid([(-1.0, 0.8, 4.0, 0.85), (-1.0, -0.85, 4.0, -0.8)])
    cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert cmd.state == 'driving'
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)
    assert cmd.w == pytest.approx(0.0, abs=1e-9)
    assert cmd.v == pytest.approx(VFHParams().max_speed)


@pytest.mark.parametrize('open_side', [-1.0, 1.0])
def test_wall_ahead_turns_to_the_open_side(open_side):
    # A wall 1 m ahead, across the goal direction, that ends 0.3 m on the open side.
    y0, y1 = sorted((-0.3 * open_side, 2.0 * -open_side))
    grid = make_grid([wall(1.0, y0, y1)])
    cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert cmd.state == 'driving'
    assert math.copysign(1.0, cmd.direction) == open_side
    assert abs(cmd.direction) > math.radians(20)
    assert math.copysign(1.0, cmd.w) == open_side


def test_blocked_goal_direction_turns_also_when_heading_elsewhere():
    # The same wall seen by a robot already facing its open end: it keeps that way.
    grid = make_grid([wall(1.0, -0.3, 2.0)])
    cmd = VFHPlanner().command(grid, (0.0, 0.0, -0.8), (3.0, 0.0))
    assert cmd.direction < -math.radians(20)


def test_closed_room_is_blocked():
    grid = make_grid([wall(0.8, -0.8, 0.8), wall(-0.85, -0.8, 0.8),
                      (-0.8, 0.8, 0.8, 0.85), (-0.8, -0.85, 0.8, -0.8)])
    cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert cmd == Command(0.0, 0.0, 'blocked', None, cmd.clearance)
    assert cmd.clearance == pytest.approx(0.8 - VFHParams().robot_radius, abs=RES)


def test_obstacle_closer_than_the_stop_distance_stops_forward_motion():
    # An obstacle 0.1 m in front of the body, open space to the right.
    r = VFHParams().robot_radius
    grid = make_grid([(r + 0.1, 0.0, r + 0.3, 0.8)])
    cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert cmd.state == 'stopped'
    assert cmd.v == 0.0
    assert cmd.clearance == pytest.approx(0.1, abs=RES)
    # It turns on the spot towards a free direction, away from the obstacle.
    assert cmd.w < 0.0 and cmd.direction < 0.0


def test_clearance_is_the_free_distance_ahead_of_the_body():
    p = VFHParams()
    grid = make_grid([wall(1.2, -0.5, 0.5)])
    cmd = VFHPlanner(p).command(grid, (0.0, 0.0, 0.0), (1.0, 0.0))
    assert cmd.clearance == pytest.approx(1.2 - p.robot_radius, abs=RES)
    # Facing away from it, nothing is in the window ahead.
    cmd = VFHPlanner(p).command(grid, (0.0, 0.0, math.pi), (1.0, 0.0))
    assert cmd.clearance == pytest.approx(p.window_radius - p.robot_radius)


def test_speed_grows_with_the_clearance():
    p = VFHParams()
    speeds = []
    for x in (0.6, 0.9, 1.2, 1.8):
        # A wall beyond the goal: it slows the robot but does not turn it.
        grid = make_grid([wall(x, -1.0, 1.0)])
        cmd = VFHPlanner(p).command(grid, (-0.05, 0.0, 0.0), (x - 0.45, 0.0))
        speeds.append(cmd.v)
    assert speeds == sorted(speeds)
    assert speeds[0] < speeds[-1]


@pytest.mark.parametrize('offset', [(0.0, 0.0), (0.15, -0.1), (-0.19, 0.0)])
def test_goal_reached_stops(offset):
    planner = VFHPlanner()
    goal = (1.0, 2.0)
    pose = (goal[0] + offset[0], goal[1] + offset[1], 0.3)
    cmd = planner.command(make_grid(), pose, goal, (0.3, 0.2))
    assert cmd.state == 'goal_reached'
    assert (cmd.v, cmd.w, cmd.direction) == (0.0, 0.0, None)
    # Just outside the tolerance it drives.
    cmd = planner.command(make_grid(), (goal[0] - 0.25, goal[1], 0.0), goal)
    assert cmd.state == 'driving' and cmd.v > 0.0


@pytest.mark.parametrize('certainty, state', [(0.0, 'driving'), (1.0, 'blocked')])
def test_unknown_cells_count_as_the_parameter_says(certainty, state):
    grid = make_grid(fill=-1)
    planner = VFHPlanner(VFHParams(unknown_certainty=certainty))
    cmd = planner.command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert cmd.state == state


def test_unknown_cells_in_the_way_are_avoided_when_counted():
    # An unknown patch straight ahead, seen-empty space elsewhere.
    grid = make_grid([(0.9, -0.4, 1.3, 1.5)], value=-1)
    free = VFHPlanner(VFHParams(unknown_certainty=0.0)).command(grid, (0, 0, 0), (3.0, 0.0))
    wary = VFHPlanner(VFHParams(unknown_certainty=0.8)).command(grid, (0, 0, 0), (3.0, 0.0))
    assert free.direction == pytest.approx(0.0, abs=1e-9)
    assert wary.direction < -math.radians(20)


def test_cells_outside_the_grid_are_unknown():
    # A robot at the edge of a small grid, the goal beyond it.
    grid = make_grid(size=2.0)
    goal = (3.0, 0.0)
    assert VFHPlanner().command(grid, (0.5, 0.0, 0.0), goal).state == 'driving'
    wary = VFHPlanner(VFHParams(unknown_certainty=1.0)).command(grid, (0.5, 0.0, 0.0), goal)
    assert wary.state != 'driving' or abs(wary.direction) > math.radians(45)


def test_undecided_and_empty_cells_weigh_nothing():
    for value in (0, 30, 50):
        grid = make_grid([wall(1.0, -2.0, 2.0)], value=value)
        cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
        assert cmd.direction == pytest.approx(0.0, abs=1e-9), value


def test_hysteresis_keeps_a_sector_between_the_thresholds():
    # Four cells straight ahead: certain ones weigh above tau_high, half-certain ones
    # (value 75, c = 0.5) between the thresholds.
    params = VFHParams(threshold_low=0.02, threshold_high=0.08, window_radius=2.0)
    strong = make_grid([wall(1.0, -0.12, 0.12)])
    weak = make_grid([wall(1.0, -0.12, 0.12)], value=75)
    pose, goal = (0.0, 0.0, 0.0), (3.0, 0.0)

    fresh = VFHPlanner(params)
    assert fresh.command(weak, pose, goal).direction == pytest.approx(0.0, abs=1e-9)

    planner = VFHPlanner(params)
    assert abs(planner.command(strong, pose, goal).direction) > math.radians(10)
    assert abs(planner.command(weak, pose, goal).direction) > math.radians(10)
    planner.reset()
    assert planner.command(weak, pose, goal).direction == pytest.approx(0.0, abs=1e-9)


def test_turning_limits_mask_directions_behind_a_near_obstacle():
    # An obstacle ahead-left; the goal back to the left. Standing, the robot may turn
    # left on the spot; at speed its left turning circle runs into the obstacle.
    grid = make_grid([(0.45, 0.5, 0.55, 0.6)])
    pose, goal = (0.0, 0.0, 0.0), (-0.5, 2.0)
    limit = math.atan2(0.5, 0.55)               # the obstacle's near corner
    standing = VFHPlanner().command(grid, pose, goal, (0.0, 0.0))
    moving = VFHPlanner().command(grid, pose, goal, (0.4, 0.0))
    assert standing.direction > math.radians(90)
    assert not limit < moving.direction < math.pi - 1e-9


def test_the_previous_direction_breaks_ties():
    # A wall straight across, symmetric: both ends are as good; the robot keeps the side
    # it chose (here the right one, it was heading there).
    grid = make_grid([wall(1.0, -0.8, 0.8)])
    planner = VFHPlanner()
    first = planner.command(grid, (0.0, 0.0, -0.1), (3.0, 0.0))
    assert first.direction < 0.0
    again = planner.command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert again.direction == pytest.approx(first.direction)


def person(x: float, y: float, r: float = 0.2) -> tuple[float, float, float, float]:
    """Give a square about the size of a person centred at (x, y)."""
    return (x - r, y - r, x + r, y + r)


def test_something_moving_counts_beyond_the_window():
    # A person 3 m ahead, beyond the 1.5 m window, a little left of the way to the goal.
    p = VFHParams()
    assert p.window_radius < 3.0 - 0.2 < p.moving_window
    before, now = make_grid(), make_grid([person(3.0, 0.3)])
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    # It was not there a moment ago: something moving, the robot moves over now.
    planner = VFHPlanner(p)
    assert planner.command(before, pose, goal, stamp=10.0).direction == pytest.approx(0.0)
    moved = planner.command(now, pose, goal, stamp=10.5)
    assert moved.state == 'driving' and moved.direction < -math.radians(5)
    # Always there (furniture), or with no time to tell: the goal direction is kept.
    still = VFHPlanner(p)
    for t in (10.0, 10.5):
        cmd = still.command(now, pose, goal, stamp=t)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)
    blind = VFHPlanner(p)
    blind.command(before, pose, goal)
    assert blind.command(now, pose, goal).direction == pytest.approx(0.0, abs=1e-9)


def test_what_moved_too_long_ago_or_beyond_the_moving_window_is_furniture():
    p = VFHParams()
    before = make_grid()
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    late = VFHPlanner(p)
    late.command(before, pose, goal, stamp=10.0)
    cmd = late.command(make_grid([person(3.0, 0.3)]), pose, goal,
                       stamp=10.0 + p.moving_memory + 0.1)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)
    far = VFHPlanner(p)
    far.command(before, pose, goal, stamp=10.0)
    cmd = far.command(make_grid([person(p.moving_window + 0.5, 0.3)]), pose, goal, stamp=10.5)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)
    off = VFHPlanner(VFHParams(moving_memory=0.0))
    off.command(before, pose, goal, stamp=10.0)
    cmd = off.command(make_grid([person(3.0, 0.3)]), pose, goal, stamp=10.5)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)


def test_the_moving_memory_follows_the_grid_as_it_scrolls():
    # The same world seen through grids centred on the robot as it drives: what
    # stands still stays furniture, what steps in moves.
    p = VFHParams()
    goal = (8.0, 0.0)
    planner = VFHPlanner(p)
    box = (3.5, 0.1, 3.9, 0.5)                  # always there
    for k in range(6):
        x = 0.1 * k
        cmd = planner.command(make_grid([box], centre=(round(x, 2), 0.0)), (x, 0.0, 0.0),
                              goal, stamp=0.1 * k)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)
    cmd = planner.command(make_grid([box, person(3.6, -0.3)], centre=(0.6, 0.0)),
                          (0.6, 0.0, 0.0), goal, stamp=0.6)
    assert abs(cmd.direction) > math.radians(5)


def test_a_rising_cell_counts_as_something_moving():
    # A person 1.5 m ahead, a little left, that the map shows only as cells risen from
    # clearly empty (2) to 30, still below even (50): weightless, unless rising.
    p = VFHParams()
    assert 2 <= p.rise_from < 20 and p.rise_value <= 30 < 50
    empty, risen = make_grid(fill=2), make_grid([person(1.5, 0.2)], fill=2, value=30)
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    planner = VFHPlanner(p)
    assert planner.command(empty, pose, goal, stamp=10.0).direction == pytest.approx(0.0)
    moved = planner.command(risen, pose, goal, stamp=10.1)
    assert moved.state == 'driving' and moved.direction < -math.radians(5)
    # The same cells without the rise (off, or never shown clearly empty) weigh nothing.
    for params, before in ((VFHParams(rise_value=101.0), empty), (p, make_grid(fill=20))):
        still = VFHPlanner(params)
        still.command(before, pose, goal, stamp=10.0)
        cmd = still.command(risen, pose, goal, stamp=10.1)
        assert cmd.direction == pytest.approx(0.0, abs=1e-9)


def test_a_rise_is_forgotten_after_the_rise_memory():
    # Shown clearly empty, then risen and left there: it counts while the empty grid is
    # within rise_memory, and not after (a sonar's stray echo, not something coming).
    p = VFHParams()
    empty, risen = make_grid(fill=2), make_grid([person(1.5, 0.2)], fill=2, value=30)
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    planner = VFHPlanner(p)
    planner.command(empty, pose, goal, stamp=10.0)
    assert planner.command(risen, pose, goal, stamp=10.0 + 0.5 * p.rise_memory).direction < 0.0
    cmd = planner.command(risen, pose, goal, stamp=10.0 + p.rise_memory + 0.05)
    assert cmd.direction == pytest.approx(0.0, abs=1e-9)


def test_a_rising_cell_counts_with_at_least_the_rise_certainty():
    # Four rising cells 0.6 m ahead on the goal line weigh 4 rise_certainty^2 (1 - d / 4)
    # times the cell side: above tau_high with 0.8, below tau_low with 0.1.
    empty = make_grid(fill=2)
    risen = make_grid([(0.55, -0.03, 0.65, 0.03)], fill=2, value=30)
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    for certainty, turns in ((0.8, True), (0.1, False)):
        planner = VFHPlanner(VFHParams(rise_certainty=certainty))
        planner.command(empty, pose, goal, stamp=1.0)
        cmd = planner.command(risen, pose, goal, stamp=1.1)
        assert (abs(cmd.direction) > math.radians(5)) == turns


CORRIDOR = [(-1.0, 0.95, 6.0, 1.0), (-1.0, -1.0, 6.0, -0.95)]    # walls 1 m to either side


def passing_run(params: VFHParams, *people: tuple[float, ...]) -> list[Command]:
    """Stand in a 2 m corridor, clearly empty at 10.0, then (t, x, y[, r]): a person risen."""
    planner = VFHPlanner(params)
    pose, goal = (0.0, 0.0, 0.0), (6.0, 0.0)
    commands = [planner.command(make_grid(CORRIDOR, fill=2), pose, goal, stamp=10.0)]
    for t, *where in people:
        grid = make_grid(CORRIDOR, fill=2)
        risen = make_grid([person(*where)], fill=2, value=30)
        data = np.maximum(np.asarray(grid.data), np.asarray(risen.data)).astype(np.int8)
        grid = GridMessage(grid.origin_x, grid.origin_y, grid.resolution, grid.width,
                           grid.height, data)
        commands.append(planner.command(grid, pose, goal, stamp=t))
    return commands


@pytest.mark.parametrize('side', [1.0, -1.0])
def test_something_moving_in_the_way_is_passed_on_the_side_away_from_it(side):
    # A person 1.5 m ahead, 0.2 m off the goal line, that the map shows as risen cells.
    # Without passing, VFH+ takes the middle of the valley between the person and the
    # wall; with it, the direction away from the person as far as the valley allows.
    off = passing_run(VFHParams(), (10.1, 1.5, 0.2 * side))[-1]
    on = passing_run(VFHParams(pass_band=0.5), (10.1, 1.5, 0.2 * side))[-1]
    assert on.state == 'driving'
    assert math.copysign(1.0, on.direction) == -side
    assert abs(on.direction) >= abs(off.direction) + math.radians(5) - 1e-9
    # Beyond pass_window, or with passing off, the same grids give VFH+'s direction.
    far = passing_run(VFHParams(pass_band=0.5, pass_window=1.0), (10.1, 1.5, 0.2 * side))
    assert far[-1].direction == pytest.approx(off.direction)


def test_the_side_to_pass_on_is_kept_while_the_evidence_fades():
    # Risen cells well left of the goal line, then a few cells a little right of it
    # (as a sonar arc spreads a person's echo): the side chosen on the first stays (pass
    # right), unless the first evidence has faded (a short pass_memory).
    strong = (10.1, 1.5, 0.25)
    weak = (10.3, 1.4, -0.1, 0.1)
    kept = passing_run(VFHParams(pass_band=0.5), strong, weak)
    assert kept[1].direction < 0.0 and kept[2].direction < 0.0
    faded = passing_run(VFHParams(pass_band=0.5, pass_memory=0.02), strong, weak)
    assert faded[1].direction < 0.0 and faded[2].direction > 0.0


def test_an_obstacle_the_map_lets_go_of_is_held_for_the_clearance():
    # A pillar 0.8 m ahead, certain, then undecided (45: weightless) as a sonar map shows a
    # thin pillar once near: the clearance ahead still ends at it for hold_time, and the
    # robot slows down for it; the histogram (the direction) goes by the grid as it is.
    p = VFHParams()
    pillar = (0.8, -0.1, 0.95, 0.1)
    seen, faded = make_grid([pillar]), make_grid([pillar], value=45)
    pose, goal = (0.0, 0.0, 0.0), (3.0, 0.0)
    planner = VFHPlanner(p)
    near = planner.command(seen, pose, goal, stamp=10.0)
    assert near.clearance < 0.6 and near.v < p.max_speed
    held = planner.command(faded, pose, goal, stamp=10.0 + p.hold_time - 0.1)
    assert held.clearance == pytest.approx(near.clearance)
    room = (held.clearance - p.stop_distance) / (p.slowdown_distance - p.stop_distance)
    assert 0.0 < held.v <= p.max_speed * room + 1e-9
    fresh = VFHPlanner(p).command(faded, pose, goal, stamp=10.0)
    assert held.direction == pytest.approx(fresh.direction)
    assert fresh.clearance == pytest.approx(p.window_radius - p.robot_radius)
    assert fresh.v == pytest.approx(p.max_speed)
    # Let go after hold_time, at once when a grid shows it free, never held when off.
    late = planner.command(faded, pose, goal, stamp=10.0 + p.hold_time + 0.1)
    assert late.clearance == pytest.approx(p.window_radius - p.robot_radius)
    for params, between in ((p, make_grid([pillar], value=20)), (VFHParams(hold_time=0.0), faded)):
        cleared = VFHPlanner(params)
        cleared.command(seen, pose, goal, stamp=10.0)
        cleared.command(between, pose, goal, stamp=10.5)
        cmd = cleared.command(faded, pose, goal, stamp=11.0)
        assert cmd.clearance == pytest.approx(p.window_radius - p.robot_radius)


def test_a_stall_remembers_an_unseen_obstacle_in_front():
    # The map shows nothing, yet the robot does not move on its forward commands.
    p = VFHParams()
    grid = make_grid()
    pose, goal = (0.0, 0.0, 0.0), (3.0, 0.0)
    planner = VFHPlanner(p)
    t = 0.0
    cmd = planner.command(grid, pose, goal, (0.0, 0.0), stamp=t)
    assert cmd.state == 'driving' and cmd.v > 0.0
    while t < p.stall_time + 0.15:
        t += 0.1
        cmd = planner.command(grid, pose, goal, (0.0, 0.0), stamp=t)
    assert cmd.state == 'stopped' and cmd.v == 0.0
    assert abs(cmd.direction) > math.radians(90)        # it turns away
    # Turned round, it drives off; back the same way, the obstacle is still there ...
    away = planner.command(grid, (0.0, 0.0, math.pi), goal, (0.0, 0.0), stamp=t + 0.1)
    assert away.state == 'driving' and away.v > 0.0
    back = planner.command(grid, (-0.3, 0.0, 0.0), goal, (0.0, 0.0), stamp=t + 0.2)
    assert back.clearance == pytest.approx(0.3 - STALL_GAP, abs=RES)
    # ... until stall_memory has passed.
    later = planner.command(grid, (-0.3, 0.0, 0.0), goal, (0.0, 0.0),
                            stamp=t + p.stall_memory + 0.5)
    assert later.clearance == pytest.approx(p.window_radius - p.robot_radius)


def test_no_stall_while_the_robot_moves_or_when_off():
    grid = make_grid()
    pose, goal = (0.0, 0.0, 0.0), (3.0, 0.0)
    moving, off = VFHPlanner(), VFHPlanner(VFHParams(stall_time=0.0))
    for k in range(30):
        assert moving.command(grid, pose, goal, (0.3, 0.0), stamp=0.1 * k).state == 'driving'
        assert off.command(grid, pose, goal, (0.0, 0.0), stamp=0.1 * k).state == 'driving'


def test_two_certain_cells_in_the_way_turn_the_robot():
    # A thin pillar, two cells of the map, 0.7 m ahead on the way to the goal.
    grid = make_grid([(0.7, -0.05, 0.75, 0.05)])
    assert (np.asarray(grid.data) == OCCUPIED).sum() == 2
    cmd = VFHPlanner().command(grid, (0.0, 0.0, 0.0), (3.0, 0.0))
    assert abs(cmd.direction) > math.radians(10)


def test_deterministic():
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([-1, 0, 20, 50, 80, 100], dtype=np.int8), size=160 * 160)
    grid = GridMessage(-4.0, -4.0, RES, 160, 160, data)
    a, b = VFHPlanner(), VFHPlanner()
    for step in range(5):
        pose = (0.1 * step, 0.0, 0.2 * step)
        assert a.command(grid, pose, (3.0, 1.0), (0.2, 0.0)) == b.command(
            grid, pose, (3.0, 1.0), (0.2, 0.0))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0),
       yaw=st.floats(-4.0, 4.0), gx=st.floats(-5.0, 5.0), gy=st.floats(-5.0, 5.0),
       v=st.floats(0.0, 1.0), unknown=st.floats(0.0, 1.0), fill=st.floats(0.0, 0.3))
def test_commands_stay_within_the_limits(seed, x, y, yaw, gx, gy, v, unknown, fill):
    rng = np.random.default_rng(seed)
    data = np.where(rng.random(80 * 80) < fill, 100, 10).astype(np.int8)
    data[rng.random(80 * 80) < 0.2] = -1
    grid = GridMessage(-4.0, -4.0, 0.1, 80, 80, data)
    p = VFHParams(unknown_certainty=unknown)
    cmd = VFHPlanner(p).command(grid, (x, y, yaw), (gx, gy), (v, 0.0))
    assert cmd.state in STATES
    assert 0.0 <= cmd.v <= p.max_speed
    assert abs(cmd.w) <= p.max_turn_rate
    assert 0.0 <= cmd.clearance <= p.window_radius - p.robot_radius
    if cmd.state in ('blocked', 'goal_reached'):
        assert (cmd.v, cmd.w, cmd.direction) == (0.0, 0.0, None)
    else:
        assert -math.pi <= cmd.direction < math.pi
    if cmd.state == 'stopped':
        assert cmd.v == 0.0 and cmd.clearance < p.stop_distance


@pytest.mark.parametrize('values, words', [
    ({'sector_width': 7.0}, 'vfh.sector_width=7.0'),
    ({'threshold_low': 0.5, 'threshold_high': 0.2}, 'vfh.threshold_low=0.5'),
    ({'stop_distance': 0.5, 'slowdown_distance': 0.4}, 'vfh.slowdown_distance=0.4'),
    ({'window_radius': 0.3}, 'vfh.window_radius=0.3'),
    ({'unknown_certainty': 1.5}, 'vfh.unknown_certainty=1.5'),
    ({'robot_radius': 0.0}, 'vfh.robot_radius=0.0'),
    ({'rise_value': 5.0, 'rise_from': 8.0}, 'vfh.rise_value=5'),
    ({'rise_certainty': 1.2}, 'vfh.rise_certainty=1.2'),
    ({'pass_band': -0.1}, 'vfh.pass_band=-0.1'),
    ({'pass_window': 0.0}, 'vfh.pass_window=0.0'),
    ({'pass_memory': 0.0}, 'vfh.pass_memory=0.0'),
])
def test_bad_parameters_are_refused_in_one_line(values, words):
    with pytest.raises(ParamError) as error:
        VFHParams(**values)
    assert words in str(error.value)
    assert '\n' not in str(error.value)


class Run(NamedTuple):
    """How a drive went: the last command, the steps, how near and how far the robot got."""

    command: Command
    steps: int
    nearest: float      # least distance from the robot's centre to an occupied cell's centre
    furthest_x: float   # the largest x the robot's centre reached


def drive(grid: GridMessage, start: tuple[float, float, float], goal: tuple[float, float],
          steps: int = 600, dt: float = 0.1) -> Run:
    """Drive a unicycle by the planner's commands on a fixed grid."""
    planner = VFHPlanner()
    n = grid.width
    cells = np.asarray(grid.data).reshape(grid.height, n)
    rows, cols = np.nonzero(cells >= 75)
    ox = grid.origin_x + (cols + 0.5) * grid.resolution
    oy = grid.origin_y + (rows + 0.5) * grid.resolution
    x, y, yaw = start
    v = w = 0.0
    nearest, furthest = math.inf, x
    for step in range(steps):
        cmd = planner.command(grid, (x, y, yaw), goal, (v, w))
        if cmd.state == 'goal_reached':
            return Run(cmd, step, nearest, furthest)
        v, w = cmd.v, cmd.w
        for _ in range(5):
            yaw += w * dt / 5
            x += v * dt / 5 * math.cos(yaw)
            y += v * dt / 5 * math.sin(yaw)
            nearest = min(nearest, float(np.hypot(ox - x, oy - y).min()))
            furthest = max(furthest, x)
    return Run(cmd, steps, nearest, furthest)


#: The walls of a room just inside the grid: nothing can go round outside it.
ROOM = [(-3.9, -3.9, 3.9, -3.85), (-3.9, 3.85, 3.9, 3.9), (-3.9, -3.9, -3.85, 3.9),
        (3.85, -3.9, 3.9, 3.9)]


@pytest.mark.parametrize('name, boxes, start, goal', [
    ('door off the straight line', [wall(0.5, -4.0, 0.3), wall(0.5, 1.5, 4.0)],
     (-2.5, -1.0, 0.0), (3.0, -1.0)),
    ('box in the way', [(-0.4, -0.5, 0.4, 0.5)], (-2.5, 0.0, 0.0), (2.5, 0.0)),
    ('corner of a corridor', [(-3.0, 0.8, 1.2, 0.85), (-3.0, -0.85, 2.9, -0.8),
                              (1.15, 0.8, 1.2, 3.0), (2.85, -0.8, 2.9, 3.0)],
     (-2.5, 0.0, 0.0), (2.0, 2.5)),
])
def test_drives_around_obstacles_to_the_goal(name, boxes, start, goal):
    run = drive(make_grid(ROOM + boxes), start, goal)
    assert run.command.state == 'goal_reached', (name, run)
    # The robot's body never touches an occupied cell (the cell's centre is half a
    # cell inside it).
    assert run.nearest > VFHParams().robot_radius + RES / 2, (name, run)


@pytest.mark.parametrize('gap, taken', [(0.40, False), (0.60, False), (1.0, True)])
def test_a_gap_is_taken_only_when_the_robot_fits(gap, taken):
    # A wall across the room at x = 0.5 with a gap on the straight line to the goal;
    # the robot is 0.54 m wide, and keeps 0.1 m from obstacles.
    half = gap / 2
    grid = make_grid(ROOM + [wall(0.5, -4.0, -half), wall(0.5, half, 4.0)])
    run = drive(grid, (-2.5, 0.0, 0.0), (3.0, 0.0), steps=300)
    assert (run.command.state == 'goal_reached') == taken, run
    assert run.nearest > VFHParams().robot_radius + RES / 2, run
    if not taken:
        # Its body never went into the gap.
        assert run.furthest_x < 0.5 - VFHParams().robot_radius, run
