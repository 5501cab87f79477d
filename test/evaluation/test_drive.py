"""
Closed-loop runs (``dyngrid drive``): determinism, the robot's limits, contacts, scoring.

Scripted planners (a fixed list of commands, one per control interval) make
the expected score computable by hand; the avoider's own planner drives the
determinism and reference tests.
"""

from __future__ import annotations

import json
import math
from typing import NamedTuple

from dyngrid_ros.core.vfh import VFHParams, VFHPlanner
from dyngrid_ros.evaluation.closed_loop import GROUND_TRUTH, run_drive, summarize, TruthWindow
from dyngrid_ros.sim.drive_scenes import build_drive_scene, DRIVE_SCENES, DriveScene
from dyngrid_ros.sim.groundtruth import GroundTruth
from dyngrid_ros.sim.stepper import RobotParams, Simulation
from dyngrid_ros.sim.world import Box, closed_polyline, Person, Rect, World
from dyngrid_ros.tools.cli import main
import numpy as np
import pytest

PERIOD = 0.1        # the mapper's default publish period: one planner call each


class Cmd(NamedTuple):
    v: float
    w: float
    state: str = 'driving'
    direction: float | None = None
    clearance: float = math.inf


class Script:
    """A planner that plays ``(seconds, v, w)`` commands, one call per control interval."""

    def __init__(self, *steps: tuple[float, float, float]) -> None:
        self.commands = []
        for seconds, v, w in steps:
            self.commands += [(v, w)] * int(round(seconds / PERIOD))
        self.calls = 0

    def command(self, grid, *, pose, goal, velocity, stamp):
        assert grid.width > 0 and len(grid.data) == grid.width * grid.height
        v, w = self.commands[min(self.calls, len(self.commands) - 1)]
        self.calls += 1
        return Cmd(v, w)


def room(*, boxes=(), people=(), goal=(20.0, 0.0), duration=20.0) -> DriveScene:
    walls = closed_polyline([(-1.025, -2.025), (30.025, -2.025), (30.025, 2.025),
                             (-1.025, 2.025)])
    world = World(walls=walls, boxes=list(boxes), people=list(people),
                  interior=[Rect(-1.025, -2.025, 30.025, 2.025)])
    return DriveScene('test_room', world, (0.0, 0.0, 0.0), goal, duration=duration)


def test_same_seed_same_run() -> None:
    a = run_drive('step_out', 'majority', 3, duration=8.0)
    b = run_drive('step_out', 'majority', 3, duration=8.0)
    assert a.path_length > 1.0
    assert {**a.as_dict(), 'wall_time': 0, 'cpu_time': 0} == \
        {**b.as_dict(), 'wall_time': 0, 'cpu_time': 0}


def test_scenes_vary_with_the_seed_and_not_with_the_rule() -> None:
    one, other = build_drive_scene('cluttered', 1), build_drive_scene('cluttered', 2)
    assert [b.cx for b in one.world.boxes] != [b.cx for b in other.world.boxes]
    assert [b.cx for b in one.world.boxes] == [b.cx for b in build_drive_scene(
        'cluttered', 1).world.boxes]


def test_speed_and_acceleration_stay_within_the_pioneer_limits() -> None:
    robot = RobotParams()
    sim = Simulation(room(), sonar=False)
    sim.advance(0, (0.0, 0.0))
    for k in range(1, 80):
        sim.advance(int(k * PERIOD * 1e9), (5.0, 0.0))
    track = sim.trajectory()
    assert track.v.max() == pytest.approx(robot.max_speed)
    assert np.diff(track.v).max() <= robot.acceleration * robot.step + 1e-12
    # 1.2 m/s is reached after 4 s at 0.3 m/s^2: 2.4 m, then 3.9 s at full speed.
    assert sim.pose[0] == pytest.approx(2.4 + 1.2 * 3.9, abs=0.02)


def test_a_push_against_a_wall_is_one_collision_and_stops_there() -> None:
    box = Box(2.0, 0.0, 0.4, 2.0)              # its near face at x = 1.8
    scene = room(boxes=[box], duration=14.0)
    script = Script((8.0, 0.4, 0.0), (2.0, -0.3, 0.0), (4.0, 0.4, 0.0))
    result = run_drive(scene, GROUND_TRUTH, planner=script)
    # Two approaches, two contacts, however long the robot pushes each time.
    assert result.collisions_static == 2
    assert result.collisions_dynamic == 0
    assert result.min_clearance == pytest.approx(0.0, abs=0.01)
    # It never went through: the footprint stopped at the face.
    assert 1.8 - RobotParams().radius - result.path_length < 5.0


def test_the_robot_stops_at_the_point_of_contact() -> None:
    scene = room(boxes=[Box(2.0, 0.0, 0.4, 2.0)], duration=10.0)
    sim = Simulation(scene, sonar=False)
    sim.advance(0, (0.0, 0.0))
    for k in range(1, 100):
        sim.advance(int(k * PERIOD * 1e9), (0.4, 0.0))
    assert sim.pose[0] == pytest.approx(1.8 - RobotParams().radius, abs=0.01)
    assert sim.contacts == {'static': 1, 'dynamic': 0}
    assert sim.v == 0.0


def test_a_person_walking_into_a_standing_robot_is_a_collision_with_people() -> None:
    person = Person(0.2, (((0.0, 4.0, 0.0), (4.0, 0.0, 0.0)),))
    result = run_drive(room(people=[person], duration=6.0), GROUND_TRUTH,
                       planner=Script((6.0, 0.0, 0.0)))
    assert (result.collisions_static, result.collisions_dynamic) == (0, 1)
    assert result.min_clearance < -0.1          # it walked right into the footprint
    assert result.time_stopped == pytest.approx(6.0, abs=0.01)
    assert not result.reached and result.time_to_goal is None


def test_scoring_of_a_scripted_run_to_the_goal() -> None:
    # 0.4 m/s, a 3 s halt, 0.4 m/s on to x = 6 along the centre of a 4 m room.
    script = Script((5.0, 0.4, 0.0), (3.0, 0.0, 0.0), (30.0, 0.4, 0.0))
    result = run_drive(room(goal=(6.0, 0.0)), GROUND_TRUTH, planner=script)
    assert result.reached
    ramp = 0.4 / 0.3                   # seconds to reach 0.4 m/s, and to stop from it
    # The first command comes with the first map, at 0.1 s. By the halt the robot did
    # 0.4 m/s x 5 s (the ramps up and down cancel out); it starts again at 8.1 s.
    rest = 6.0 - 0.3 - 0.4 * 5.0      # to the goal tolerance
    expected = 8.1 + ramp / 2 + rest / 0.4
    assert result.time_to_goal == pytest.approx(expected, abs=0.1)
    assert result.path_length == pytest.approx(5.7, abs=0.04)   # checked every 0.1 s
    # Standing still: the first 0.1 s, the halt less its braking, and the instants
    # below 0.02 m/s at each of the four ends of a ramp.
    stopped = 0.1 + (3.0 - ramp) + 4 * 0.02 / 0.3
    assert result.time_stopped == pytest.approx(stopped, abs=0.08)
    assert result.min_clearance == pytest.approx(1.025 - 0.267, abs=1e-6)   # the wall behind
    assert result.collisions_static == result.collisions_dynamic == 0


def test_the_door_opens_only_after_the_robot_arrived() -> None:
    scene = build_drive_scene('door', 4)
    delay = scene.events['door_delay']
    sim = Simulation(scene, sonar=False)
    sim.advance(0, (0.0, 0.0))
    k = 0
    while not sim.fired:
        k += 1
        sim.advance(int(k * PERIOD * 1e9), (0.4, 0.0))
    arrived = sim.fired[0][0]
    door = sim.world.doors[0]
    assert door.opening(np.array([arrived + delay - 0.1]))[0] == 0.0
    assert door.opening(np.array([arrived + delay + 2.0]))[0] == 1.0
    assert arrived > 5.0                     # not before the robot got there


def test_the_ground_truth_reference_crosses_the_static_room_without_a_collision() -> None:
    result = run_drive('cluttered', GROUND_TRUTH, 0)
    assert result.reached
    assert result.collisions_static == result.collisions_dynamic == 0


@pytest.mark.parametrize('seed', [1, 3, 4])
def test_the_ground_truth_reference_lets_an_oncoming_person_pass(seed) -> None:
    # Seeds whose person the avoider walked into when it looked 1.5 m ahead for everything.
    result = run_drive('oncoming', GROUND_TRUTH, seed)
    assert result.reached
    assert result.collisions_static == result.collisions_dynamic == 0, result.contacts
    assert result.min_clearance > 0.0


def test_without_the_look_ahead_for_what_moves_the_person_is_hit() -> None:
    # The same run as above, seed 4, with nothing counted as moving.
    blind = VFHPlanner(VFHParams(moving_memory=0.0))
    result = run_drive('oncoming', GROUND_TRUTH, 4, planner=blind)
    assert result.collisions_dynamic == 1


def test_summary_counts_runs_and_collisions() -> None:
    runs = [run_drive(room(boxes=[Box(2.0, 0.0, 0.4, 2.0)], duration=6.0), GROUND_TRUTH,
                      planner=Script((6.0, 0.4, 0.0)))
            for _ in range(2)]
    s = summarize(runs)
    assert (s['runs'], s['reached'], s['collisions_static'],
            s['runs_with_static_collision']) == (2, 0, 2, 2)
    assert s['time_to_goal_median'] is None


@pytest.mark.parametrize('args, words', [
    (['--scene', 'nowhere', '--rule', 'majority'], ["'nowhere'"]),
    (['--scene', 'door', '--rule', 'nope'], ["'nope'"]),
    (['--scene', 'door', '--rule', 'majority', '--seeds', '0'], ['--seeds', '0']),
    (['--scene', 'door', '--rule', 'majority', '--seeds', 'many'], ["'many'"]),
    (['--scene', 'door', '--rule', 'majority', '--render', 'run.png'], ["'run.png'"]),
    (['--scene', 'door', '--rule', 'majority', '--duration', '-3'], ['-3']),
])
def test_cli_errors_name_the_bad_value(args, words, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(['drive', *args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


@pytest.mark.parametrize('param, words', [
    ('vfh.max_speed=-1', ['vfh.max_speed', '-1']),
    ('robot.radius=9', ['robot.radius', '9']),
    ('majority.memory=0', ['majority.memory', '0']),
    ('vfh.nonsense=1', ['vfh.nonsense']),
])
def test_cli_errors_name_the_bad_parameter(param, words, capsys) -> None:
    assert main(['drive', '--scene', 'door', '--rule', 'majority', '--param', param]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_cli_json_and_table(capsys) -> None:
    assert main(['drive', '--scene', 'cluttered', '--rule', GROUND_TRUTH, '--seeds', '2',
                 '--duration', '5', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r['seed'] for r in out['runs']] == [0, 1]
    assert out['summaries']['cluttered'][GROUND_TRUTH]['runs'] == 2
    assert main(['drive', '--scene', 'cluttered', '--rule', GROUND_TRUTH,
                 '--duration', '3']) == 0
    text = capsys.readouterr().out
    assert 'ground_truth (ref)' in text and 'at fault' in text and 'BARN' in text


def test_the_table_is_printed_again_from_the_json(tmp_path, capsys) -> None:
    from dyngrid_ros.tools.drive import main as reprint
    assert main(['drive', '--scene', 'open', '--rule', 'all', '--duration', '2',
                 '--json']) == 0
    path = tmp_path / 'drive.json'
    path.write_text(capsys.readouterr().out)
    assert reprint([str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith('scene open: 1 seed(s) from 0')
    assert 'ground_truth (ref)' in out and 'targets for differential' in out
    assert '0/1' in out                         # 2 s: nobody gets there
    path.write_text('{"runs": []}')
    assert reprint([str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err, err


def test_every_scene_has_a_goal_inside_its_world() -> None:
    for name in DRIVE_SCENES:
        scene = build_drive_scene(name, 0)
        gx, gy = scene.goal
        assert any(r.x0 < gx < r.x1 and r.y0 < gy < r.y1 for r in scene.world.interior)
        assert math.hypot(gx - scene.start[0], gy - scene.start[1]) > 5.0


@pytest.mark.parametrize('name', list(DRIVE_SCENES))
def test_the_fast_truth_window_is_the_ground_truth(name) -> None:
    scene = build_drive_scene(name, 3)
    world = scene.triggers[0].apply(scene.world, 2.0) if scene.triggers else scene.world
    fast, reference = TruthWindow(world), GroundTruth(world)
    rng = np.random.default_rng(1)
    for _ in range(25):
        t = rng.uniform(0.0, 30.0)
        pose = (rng.uniform(-1.0, 12.0), rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0))
        a, b = fast.frame(t, pose), reference.frame(t, pose)
        assert (a.origin_x, a.origin_y, a.width, a.height) == \
            (b.origin_x, b.origin_y, b.width, b.height)
        assert np.array_equal(a.data, b.data)


def test_cli_render_draws_the_first_run(tmp_path, capsys) -> None:
    gif = tmp_path / 'run.gif'
    assert main(['drive', '--scene', 'open', '--rule', 'majority', '--duration', '2',
                 '--render', str(gif)]) == 0
    from PIL import Image
    with Image.open(gif) as image:
        assert image.n_frames == 4              # one every 0.5 s of the 2 s


def test_cli_render_where_it_cannot_be_written_is_one_line(tmp_path, capsys) -> None:
    (tmp_path / 'file').write_text('not a directory')
    long_name = 'r' * 250 + '.gif'      # a valid name, too long for its temporary name
    for target, words in ((tmp_path / 'file' / 'run.gif', ['--render', 'directory']),
                          (tmp_path / long_name, ['cannot write', long_name])):
        status = main(['drive', '--scene', 'open', '--rule', GROUND_TRUTH, '--duration', '1',
                       '--render', str(target)])
        lines = capsys.readouterr().err.strip().splitlines()
        assert status == 1 and len(lines) == 1, lines
        assert lines[0].startswith('dyngrid drive: error: ')
        assert all(w in lines[0] for w in words), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ['file']
