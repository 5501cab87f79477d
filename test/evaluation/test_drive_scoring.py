"""
Closed-loop scoring as the benchmarks score it: at fault or not, SPL, BARN, TTC, intervals.

Hand-made contacts (a scripted robot, people on keyframes) make the expected
split computable by hand; ``sonar_truth`` is checked against the cones the
run fired, recomputed here from each reading.
"""

from __future__ import annotations

import json
import math

from dyngrid_ros.core.ring import PIONEER_FOV
from dyngrid_ros.evaluation import closed_loop
from dyngrid_ros.evaluation.closed_loop import (
    GROUND_TRUTH, mean_interval, run_drive, SONAR_MEMORY, SONAR_TRUTH, summarize, wilson)
from dyngrid_ros.sim.drive_scenes import DriveScene
from dyngrid_ros.sim.stepper import AT_FAULT_SPEED, RobotParams
from dyngrid_ros.sim.world import Box, closed_polyline, Person, Rect, World
from dyngrid_ros.tools.cli import main
import numpy as np
import pytest

PERIOD = 0.1
RADIUS = RobotParams().radius


class Cmd:
    def __init__(self, v: float, w: float) -> None:
        self.v, self.w = v, w


class Script:
    """A planner that plays ``(seconds, v, w)`` commands and keeps the grids it was fed."""

    def __init__(self, *steps: tuple[float, float, float]) -> None:
        self.commands = []
        for seconds, v, w in steps:
            self.commands += [(v, w)] * int(round(seconds / PERIOD))
        self.grids: list[tuple[float, object]] = []

    def command(self, grid, *, pose, goal, velocity, stamp):
        self.grids.append((stamp, grid))
        v, w = self.commands[min(len(self.grids) - 1, len(self.commands) - 1)]
        return Cmd(v, w)


def room(*, boxes=(), people=(), goal=(20.0, 0.0), duration=20.0) -> DriveScene:
    walls = closed_polyline([(-1.025, -2.025), (30.025, -2.025), (30.025, 2.025),
                             (-1.025, 2.025)])
    world = World(walls=walls, boxes=list(boxes), people=list(people),
                  interior=[Rect(-1.025, -2.025, 30.025, 2.025)])
    return DriveScene('test_room', world, (0.0, 0.0, 0.0), goal, duration=duration)


# -- who hit whom ---------------------------------------------------------------


def test_a_person_walking_into_a_standing_robot_is_not_its_fault() -> None:
    person = Person(0.2, (((0.0, 4.0, 0.0), (4.0, 0.0, 0.0)),))
    result = run_drive(room(people=[person], duration=6.0), GROUND_TRUTH,
                       planner=Script((6.0, 0.0, 0.0)))
    assert result.collisions_dynamic == 1
    assert (result.collisions_at_fault, result.collisions_not_at_fault) == (0, 1)
    (contact,) = result.contacts
    assert contact[1] == 'dynamic' and abs(contact[5]) < 1e-6 and contact[6] is False


def test_driving_into_a_wall_is_at_fault_and_no_success() -> None:
    box = Box(2.0, 0.0, 0.4, 2.0)              # its near face at x = 1.8
    scene = room(boxes=[box], goal=(4.0, 0.0), duration=10.0)
    result = run_drive(scene, GROUND_TRUTH, planner=Script((10.0, 0.4, 0.0)))
    assert result.collisions_static == 1 and result.collisions_dynamic == 0
    (contact,) = result.contacts
    # Head on at 0.4 m/s: the robot closed the gap at its own speed.
    assert contact[5] == pytest.approx(0.4, abs=0.02) and contact[6] is True
    assert not result.success and result.timeout and result.spl == result.barn_score == 0.0


def test_driving_into_a_standing_person_is_at_fault() -> None:
    person = Person(0.2, (((0.0, 2.5, 0.0),),))
    result = run_drive(room(people=[person], duration=8.0), GROUND_TRUTH,
                       planner=Script((8.0, 0.3, 0.0)))
    assert (result.collisions_at_fault, result.collisions_not_at_fault) == (1, 0)
    assert result.contacts[0][5] > AT_FAULT_SPEED


def test_a_person_walking_into_the_side_of_a_moving_robot_is_not_its_fault() -> None:
    # The robot drives along x at 0.3 m/s; the person comes straight down across
    # its way and meets its flank, behind its centre: the robot drives away from it.
    t_meet = 4.0
    x_meet = 0.3 * (t_meet - PERIOD) - 0.5 * 0.3 * (0.3 / 0.3) - 0.2   # ramp: 1 s to 0.3
    person = Person(0.2, (((0.0, x_meet, 4.0), (t_meet + 0.3, x_meet, -0.2)),))
    result = run_drive(room(people=[person], duration=8.0), GROUND_TRUTH,
                       planner=Script((8.0, 0.3, 0.0)))
    assert result.collisions_dynamic == 1, result.contacts
    (contact,) = result.contacts
    assert contact[5] < AT_FAULT_SPEED and contact[6] is False
    assert (result.collisions_at_fault, result.collisions_not_at_fault) == (0, 1)


def test_the_least_time_to_collision_of_a_person_who_stops_short() -> None:
    # 1 m/s at the standing robot, stopping with 1.533 m between the discs' edges.
    person = Person(0.2, (((0.0, 6.0, 0.0), (4.0, 2.0, 0.0)),))
    result = run_drive(room(people=[person], duration=6.0), GROUND_TRUTH,
                       planner=Script((6.0, 0.0, 0.0)))
    assert result.collisions_dynamic == 0
    assert result.min_ttc == pytest.approx(2.0 - 0.2 - RADIUS, abs=0.02)


# -- the benchmark scores --------------------------------------------------------------


def test_spl_and_barn_score_of_a_straight_run() -> None:
    result = run_drive(room(goal=(6.0, 0.0), duration=30.0), GROUND_TRUTH,
                       planner=Script((30.0, 0.4, 0.0)))
    assert result.success and not result.timeout
    assert result.straight_distance == pytest.approx(6.0)
    assert result.optimal_length == pytest.approx(5.7, abs=0.01)    # less the tolerance
    assert result.spl == pytest.approx(5.7 / result.path_length, abs=0.01)
    optimal_time = 5.7 / RobotParams().max_speed
    # 0.4 m/s is a third of the top speed: between 2 and 8 optimal times.
    assert 2 * optimal_time < result.time_to_goal < 8 * optimal_time
    assert result.barn_score == pytest.approx(optimal_time / result.time_to_goal, rel=1e-6)


def test_wilson_and_t_intervals() -> None:
    assert wilson(0, 20) == pytest.approx((0.0, 0.1611), abs=1e-4)
    assert wilson(20, 20) == pytest.approx((0.8389, 1.0), abs=1e-4)
    low, high = wilson(10, 20)
    assert low == pytest.approx(0.2993, abs=1e-4) and high == pytest.approx(0.7007, abs=1e-4)
    mean, low, high = mean_interval([1.0, 2.0, 3.0, 4.0])
    # t(0.975, 3) = 3.182, s = 1.291
    assert (mean, high - mean) == pytest.approx((2.5, 3.182 * 1.2910 / 2), abs=1e-3)


def test_summary_intervals_and_the_split() -> None:
    person = Person(0.2, (((0.0, 4.0, 0.0), (4.0, 0.0, 0.0)),))
    runs = [run_drive(room(people=[person], duration=5.0), GROUND_TRUTH,
                      planner=Script((5.0, 0.0, 0.0))) for _ in range(2)]
    s = summarize(runs)
    assert (s['collisions_at_fault'], s['collisions_not_at_fault']) == (0, 2)
    assert s['runs_not_at_fault']['count'] == 2
    assert s['runs_not_at_fault']['low'] == pytest.approx(wilson(2, 2)[0])
    assert s['success']['count'] == 0 and s['timeout']['count'] == 2


# -- sonar_truth -------------------------------------------------------------------------


def test_sonar_truth_shows_only_cells_a_recent_cone_reached(monkeypatch) -> None:
    stamps = []
    original = closed_loop.ConeReach.stamp

    def spy(self, t, x, y, heading, reading):
        stamps.append((t, x, y, heading, reading))
        return original(self, t, x, y, heading, reading)

    monkeypatch.setattr(closed_loop.ConeReach, 'stamp', spy)
    box = Box(3.0, 0.8, 0.6, 0.6)
    script = Script((3.0, 0.3, 0.0), (2.0, 0.0, 0.8), (3.0, 0.3, 0.0))
    run_drive(room(boxes=[box], duration=8.0), SONAR_TRUTH, planner=script)
    truth = Script((8.0, 0.0, 0.0))
    run_drive(room(boxes=[box], duration=1.0), GROUND_TRUTH, planner=truth)
    assert len(stamps) > 100
    readings = np.array(stamps)
    known_total = obstacles = 0
    for stamp, grid in script.grids[::7]:
        data = np.asarray(grid.data).reshape(grid.height, grid.width)
        rows, cols = np.nonzero(data >= 0)
        cx = grid.origin_x + (cols + 0.5) * grid.resolution
        cy = grid.origin_y + (rows + 0.5) * grid.resolution
        recent = readings[(readings[:, 0] <= stamp + 1e-9)
                          & (readings[:, 0] >= stamp - SONAR_MEMORY - 1e-9)]
        reached = np.zeros(cx.size, dtype=bool)
        for _, x, y, heading, r in recent:
            length = 5.0 if r == math.inf else (0.1 if r == -math.inf else r + 0.05)
            d = np.hypot(cx - x, cy - y)
            off = np.abs((np.arctan2(cy - y, cx - x) - heading + math.pi) % (2 * math.pi)
                         - math.pi)
            reached |= (d <= length + 1e-6) & ((off <= PIONEER_FOV / 2 + 1e-6)
                                               | (d <= 0.05))
        assert reached.all(), f'{(~reached).sum()} cells shown at {stamp:.1f} s, no cone'
        known_total += cx.size
        obstacles += int((data == 100).sum())
    # Not a grid of nothing: the reachable floor and the box and walls are shown...
    assert known_total > 1000 and obstacles > 10
    # ... and less than the ground truth's: at the first grid (0.1 s, a few readings)
    # far less, and never all of it.
    full = int((np.asarray(truth.grids[0][1].data) >= 0).sum())
    first = int((np.asarray(script.grids[0][1].data) >= 0).sum())
    assert first < 0.3 * full
    assert known_total / len(script.grids[::7]) < 0.95 * full


# -- the command ---------------------------------------------------------------------------


def test_cli_random_world_json_names_the_world_and_the_people(capsys) -> None:
    assert main(['drive', '--scene', 'random', '--world', '1', '--rule', GROUND_TRUTH,
                 '--pedestrians', 'reactive', '--duration', '2', '--seeds', '2',
                 '--jobs', '1', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['pedestrians'] == 'reactive' and out['world'] == 1
    first, second = out['runs']
    assert first['world'] == second['world'] == 1
    assert first['optimal_length'] >= first['straight_distance'] - 0.3 - 0.05
    assert first['people'] and all(p['model'] == 'reactive' for p in first['people'])
    assert 'success' in out['summaries']['random'][GROUND_TRUTH]


@pytest.mark.parametrize('args, words', [
    (['--scene', 'door', '--rule', 'majority', '--world', '3'], ['--world', 'random']),
])
def test_cli_world_needs_the_random_scene(args, words, capsys) -> None:
    assert main(['drive', *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


@pytest.mark.parametrize('args, words', [
    (['--jobs', '0'], ['--jobs', '0']),
    (['--pedestrians', 'polite'], ['--pedestrians', "'polite'"]),
])
def test_cli_errors_name_the_bad_option(args, words, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(['drive', '--scene', 'open', '--rule', 'majority', *args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


def test_parallel_runs_are_the_serial_runs(capsys) -> None:
    argv = ['drive', '--scene', 'step_out', '--rule', 'majority', '--duration', '3',
            '--seeds', '3', '--json']
    outputs = []
    for jobs in ('1', '2'):
        assert main([*argv, '--jobs', jobs]) == 0
        runs = json.loads(capsys.readouterr().out)['runs']
        outputs.append([{k: v for k, v in r.items() if k not in ('wall_time', 'cpu_time')}
                        for r in runs])
    assert outputs[0] == outputs[1]
    assert [r['seed'] for r in outputs[1]] == [0, 1, 2]


def test_outputs_of_one_rule_each_are_merged_into_one_table(tmp_path, capsys) -> None:
    from dyngrid_ros.tools.drive import main as reprint
    paths = []
    for rule in ('differential', SONAR_TRUTH):
        assert main(['drive', '--scene', 'open', '--rule', rule, '--duration', '2',
                     '--jobs', '1', '--json']) == 0
        paths.append(tmp_path / f'{rule}.json')
        paths[-1].write_text(capsys.readouterr().out)
    assert reprint([str(p) for p in paths]) == 0
    out = capsys.readouterr().out
    assert out.count('scene open:') == 1
    assert 'differential ' in out and 'sonar_truth (ref)' in out
    assert 'targets for differential (the default rule) against sonar_truth' in out
