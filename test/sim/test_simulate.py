"""The sonar-world simulator: geometry, sonar physics, scenes and the bags it writes."""

from __future__ import annotations

import json
import math
from pathlib import Path

from dyngrid_ros.core.ring import PIONEER_FOV, SensorPose
from dyngrid_ros.data_io.bagio import (bag_info, OCCUPANCY_GRID, ODOMETRY, RANGE, read_messages,
                                       stamp_to_ns)
from dyngrid_ros.sim.robot import drive_commands, follow_waypoints, odometry
from dyngrid_ros.sim.scenes import build_scene, SCENES
from dyngrid_ros.sim.simulator import simulate, START_NS
from dyngrid_ros.sim.sonar_physics import fire, FIRING_PERIOD_NS, firing_schedule, SonarModel
from dyngrid_ros.sim.world import Box, cast_rays, Door, Person, Wall, World
from dyngrid_ros.tools import cli
import numpy as np
import pytest

QUIET = SonarModel(noise_sigma=0.0, noise_rel=0.0, p_lost=0.0, p_crosstalk=0.0,
                   critical_jitter=0.0, quantum=0.0)
#: Short runs: long enough for the events of each scene (the corridor's first
#: crossing is at about 20 s, its door opens at 10-12 s).
DURATIONS = {'static': 8.0, 'corridor': 30.0, 'arrive_leave': 12.0}


def _load(path: Path) -> dict[str, list[tuple[int, object]]]:
    topics: dict[str, list[tuple[int, object]]] = {}
    with read_messages(path) as messages:
        for topic, stamp, msg in messages:
            topics.setdefault(topic, []).append((stamp, msg))
    return topics


def _cell(grid: object, x: float, y: float) -> int:
    col = math.floor((x - grid.info.origin.position.x) / grid.info.resolution)
    row = math.floor((y - grid.info.origin.position.y) / grid.info.resolution)
    assert 0 <= col < grid.info.width and 0 <= row < grid.info.height
    return int(grid.data[row * grid.info.width + col])


def _grid_at(topics: dict, t: float) -> object:
    """Return the last ground truth at or before ``t`` seconds into the run."""
    frames = [msg for stamp, msg in topics['/ground_truth'] if stamp - START_NS <= t * 1e9]
    return frames[-1]


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    root = tmp_path_factory.mktemp('sim')
    out = {}
    for scene, duration in DURATIONS.items():
        path = root / scene
        summary = simulate(path, scene, duration=duration, seed=5)
        out[scene] = (path, _load(path), summary)
    return out


# --------------------------------------------------------------------------- geometry


def test_cast_rays_walls_and_discs():
    # A wall across x = 3 and a disc of radius 0.5 at (2, 2); rays from the origin.
    segments = np.array([[[3.0, -5.0, 3.0, 5.0]]])
    discs = np.array([[[2.0, 2.0, 0.5]]])
    angles = np.array([[0.0, math.pi / 4, math.radians(30.0), math.pi]])
    dist, cos_inc, nx, ny = cast_rays(np.zeros((1, 4)), np.zeros((1, 4)), np.cos(angles),
                                      np.sin(angles), segments, discs)
    assert dist[0, 0] == pytest.approx(3.0) and cos_inc[0, 0] == pytest.approx(1.0)
    assert (nx[0, 0], ny[0, 0]) == pytest.approx((-1.0, 0.0))      # facing the ray
    assert dist[0, 1] == pytest.approx(2 * math.sqrt(2) - 0.5)      # the disc, head on
    assert cos_inc[0, 1] == pytest.approx(1.0)
    assert dist[0, 2] == pytest.approx(3.0 / math.cos(math.radians(30.0)))
    assert cos_inc[0, 2] == pytest.approx(math.cos(math.radians(30.0)))
    assert dist[0, 3] == math.inf and cos_inc[0, 3] == 0.0
    # NaN geometry (an absent object) is never hit.
    dist, *_ = cast_rays(np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1)), np.zeros((1, 1)),
                         np.full((1, 1, 4), np.nan), np.full((1, 1, 3), np.nan))
    assert dist[0, 0] == math.inf


def test_world_schedules():
    box = Box(1.0, 0.0, 0.4, 0.4, present=((2.0, 5.0),))
    person = Person(0.2, (((0.0, 0.0, -1.0), (2.0, 0.0, 1.0)),))
    door = Door(0.0, 0.0, 1.0, 0.0, math.pi / 2, ((1.0, 0.0), (2.0, 1.0)))
    world = World(walls=[Wall(0, 0, 1, 0)], boxes=[box], people=[person], doors=[door])
    t = np.array([0.0, 1.0, 3.0])
    segments = world.segments_at(t)
    assert segments.shape == (3, 1 + 4 + 1, 4)
    assert np.isnan(segments[0, 1:5]).all() and np.isfinite(segments[2, 1:5]).all()
    assert segments[2, 5] == pytest.approx([0.0, 0.0, 0.0, 1.0])     # door open
    assert segments[1, 5] == pytest.approx([0.0, 0.0, 1.0, 0.0])     # still closed
    discs = world.discs_at(t)
    assert discs[1, 0] == pytest.approx([0.0, 0.0, 0.2])             # half way
    assert np.isnan(discs[2, 0]).all()                               # walked off


def _lone_sensor_world(*objects) -> tuple[World, object]:
    world = World(walls=[Wall(3.0, -10.0, 3.0, 10.0)], people=list(objects))
    return world, drive_commands([(1.0, 0.0, 0.0)], 2.0)


def test_cone_first_return_anywhere_in_the_cone():
    ring = [SensorPose(0.0, 0.0, 0.0)]
    t, sensors = np.array([0.5]), np.array([[0]])
    rng = np.random.default_rng(0)
    world, truth = _lone_sensor_world()
    assert fire(world, truth, ring, t, sensors, QUIET, rng)[0, 0] == pytest.approx(3.0)
    # A pole 12 degrees off the axis, inside the 15-degree half cone: it answers first.
    b = math.radians(12.0)
    pole = Person(0.05, (((0.0, 1.5 * math.cos(b), 1.5 * math.sin(b)),),))
    world, truth = _lone_sensor_world(pole)
    assert fire(world, truth, ring, t, sensors, QUIET, rng)[0, 0] == pytest.approx(1.45, abs=0.01)
    # The same pole at 20 degrees is outside the cone.
    b = math.radians(20.0)
    pole = Person(0.05, (((0.0, 1.5 * math.cos(b), 1.5 * math.sin(b)),),))
    world, truth = _lone_sensor_world(pole)
    assert fire(world, truth, ring, t, sensors, QUIET, rng)[0, 0] == pytest.approx(3.0)
    # A narrower (Pioneer 2) cone misses the 12-degree pole.
    b = math.radians(12.0)
    pole = Person(0.05, (((0.0, 1.5 * math.cos(b), 1.5 * math.sin(b)),),))
    world, truth = _lone_sensor_world(pole)
    narrow = SonarModel(fov=math.radians(15.0), noise_sigma=0.0, noise_rel=0.0, p_lost=0.0,
                        p_crosstalk=0.0, critical_jitter=0.0, quantum=0.0)
    assert fire(world, truth, ring, t, sensors, narrow, rng)[0, 0] == pytest.approx(3.0)


def test_steep_incidence_loses_the_echo_or_folds_it():
    # A wall met at 60 degrees from its normal: no ray of a 30-degree cone is within
    # the 22-degree critical angle, so the wall itself never answers.
    ring = [SensorPose(0.0, 0.0, 0.0)]
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    wall = Wall(2.0 - 5 * c, -5 * s, 2.0 + 5 * c, 5 * s)   # through (2, 0), 30 deg to the x axis
    world = World(walls=[wall])
    truth = drive_commands([(1.0, 0.0, 0.0)], 2.0)
    t, sensors, rng = np.array([0.5]), np.array([[0]]), np.random.default_rng(0)
    assert fire(world, truth, ring, t, sensors, QUIET, rng)[0, 0] == math.inf
    # The axis ray is mirrored to 60 degrees; a wall square to that path 1.5 m on
    # sends the sound back the same way: the reading is the folded path, 2 + 1.5 m,
    # longer than the distance to anything in the cone.
    px, py = 2.0 + 1.5 * math.cos(math.pi / 3), 1.5 * math.sin(math.pi / 3)
    ux, uy = math.cos(math.radians(150.0)) / 2, math.sin(math.radians(150.0)) / 2
    mirror = Wall(px - ux, py - uy, px + ux, py + uy)
    world = World(walls=[wall, mirror])
    assert fire(world, truth, ring, t, sensors, QUIET, rng)[0, 0] == pytest.approx(3.5)
    no_bounce = SonarModel(**{**QUIET.__dict__, 'multipath': False})
    assert fire(world, truth, ring, t, sensors, no_bounce, rng)[0, 0] == math.inf


def test_square_corner_echoes_when_its_apex_is_in_the_cone():
    # Facing a square corner 5 degrees off its diagonal: the walls are met at 40 and
    # 50 degrees (no direct echo), but the corner mirrors the sound straight back.
    ring = [SensorPose(0.0, 0.0, math.radians(40.0))]
    truth = drive_commands([(1.0, 0.0, 0.0)], 2.0)
    t, sensors, rng = np.array([0.5]), np.array([[0]]), np.random.default_rng(0)
    corner = World(walls=[Wall(2.0, -5.0, 2.0, 2.0), Wall(-5.0, 2.0, 2.0, 2.0)])
    assert fire(corner, truth, ring, t, sensors, QUIET, rng)[0, 0] == pytest.approx(
        2 * math.sqrt(2), abs=0.02)
    # The apex at (2, 4) is 63 degrees off the x axis, outside the 40 +- 15 degree
    # cone: the twice-mirrored sound passes well to the side, and nothing comes back.
    far = World(walls=[Wall(2.0, -5.0, 2.0, 4.0), Wall(-5.0, 4.0, 2.0, 4.0)])
    assert fire(far, truth, ring, t, sensors, QUIET, rng)[0, 0] == math.inf


def test_noise_crosstalk_and_rep117_limits():
    ring = [SensorPose(0.0, 0.0, 0.0)]
    world, truth = _lone_sensor_world()
    t = np.linspace(0.0, 1.0, 400)
    sensors = np.zeros((400, 1), dtype=int)
    noisy = fire(world, truth, ring, t, sensors, SonarModel(p_crosstalk=0.0, p_lost=0.0),
                 np.random.default_rng(1))[:, 0]
    assert 0.01 < noisy.std() < 0.08 and abs(noisy.mean() - 3.0) < 0.01
    assert np.allclose(noisy, np.round(noisy, 3))                   # millimetres
    crosstalk = fire(world, truth, ring, t, sensors, SonarModel(p_crosstalk=1.0, p_lost=0.0),
                     np.random.default_rng(1))[:, 0]
    # Spurious echoes fall anywhere between min range and the true one.
    assert (crosstalk >= 0.1).all() and (crosstalk < 3.1).all()
    assert 1.2 < crosstalk.mean() < 1.9
    lost = fire(world, truth, ring, t, sensors, SonarModel(p_lost=1.0, p_crosstalk=0.0),
                np.random.default_rng(1))[:, 0]
    assert np.isposinf(lost).all()
    # Beyond max range: no echo (+inf); closer than min range: -inf.
    far = World(walls=[Wall(6.0, -10, 6.0, 10)])
    assert np.isposinf(fire(far, truth, ring, t[:5], sensors[:5], QUIET,
                            np.random.default_rng(1))).all()
    near = World(walls=[Wall(0.05, -10, 0.05, 10)])
    assert np.isneginf(fire(near, truth, ring, t[:5], sensors[:5], QUIET,
                            np.random.default_rng(1))).all()


def test_firing_schedule_is_the_pioneer_firmware():
    times, sensors = firing_schedule(1_000_000_000)
    assert FIRING_PERIOD_NS == 40_000_000
    assert np.all(np.diff(times) == 40_000_000)
    assert sensors.shape == (len(times), 2)
    assert list(sensors[:9, 0]) == [0, 1, 2, 3, 4, 5, 6, 7, 0]
    assert np.all(sensors[:, 1] == sensors[:, 0] + 8)             # both arrays at once
    assert times[-1] < 1_000_000_000 <= times[-1] + 40_000_000


def test_robot_follows_waypoints_and_odometry_drifts():
    truth = follow_waypoints([(4.0, 0.0), (4.0, 2.0)], 40.0, loop=False)
    assert (truth.x[-1], truth.y[-1]) == pytest.approx((4.0, 2.0), abs=0.06)
    assert np.abs(truth.v).max() <= 0.4 + 1e-12 and np.abs(truth.w).max() <= 0.6 + 1e-12
    assert odometry(truth) is truth
    drifting = odometry(truth, drift=True, rng=np.random.default_rng(3))
    error = np.hypot(drifting.x - truth.x, drifting.y - truth.y)
    assert error[0] == 0.0 and 0.001 < error[-1] < 0.5


# --------------------------------------------------------------------------- bags


@pytest.mark.parametrize('scene', list(SCENES))
def test_scene_bag_topics_and_types(bags, scene):
    path, topics, summary = bags[scene]
    info = bag_info(path)
    types = {name: t['type'] for name, t in info['topics'].items()}
    assert types == {**{f'/sonar_{i}': RANGE for i in range(16)}, '/odom': ODOMETRY,
                     '/ground_truth': OCCUPANCY_GRID}
    duration = DURATIONS[scene]
    assert info['duration'] == pytest.approx(duration, abs=0.06)
    # 20 Hz odometry, each sonar every 8 x 40 ms.
    assert info['topics']['/odom']['count'] == round(duration * 20)
    for i in range(16):
        assert abs(info['topics'][f'/sonar_{i}']['count'] - duration / 0.32) <= 1
    assert summary['counts']['/odom'] == info['topics']['/odom']['count']
    # The run's settings and events travel in the metadata.
    provenance = json.loads(info['custom_data']['dyngrid.simulate'])
    assert (provenance['scene'], provenance['seed'], provenance['duration']) == (
        scene, 5, duration)
    assert provenance['events'] == summary['events']


@pytest.mark.parametrize('scene', list(SCENES))
def test_messages_are_well_formed(bags, scene):
    _, topics, _ = bags[scene]
    finite = 0
    for i in range(16):
        for stamp, msg in topics[f'/sonar_{i}']:
            assert stamp_to_ns(msg.header.stamp) == stamp
            assert msg.header.frame_id == f'sonar_{i}'
            assert msg.radiation_type == msg.ULTRASOUND
            assert (msg.min_range, msg.max_range) == (np.float32(0.1), 5.0)
            assert msg.field_of_view == np.float32(PIONEER_FOV)
            r = msg.range
            assert math.isinf(r) or 0.1 <= r < 5.0, r               # REP 117
            finite += math.isfinite(r)
    assert finite > 0
    for stamp, msg in topics['/odom'] + topics['/ground_truth']:
        assert stamp_to_ns(msg.header.stamp) == stamp
        assert msg.header.frame_id == 'odom'


@pytest.mark.parametrize('scene', list(SCENES))
def test_bag_follows_the_firing_schedule(bags, scene):
    _, topics, _ = bags[scene]
    fired = sorted((stamp, i) for i in range(16) for stamp, _ in topics[f'/sonar_{i}'])
    by_stamp: dict[int, list[int]] = {}
    for stamp, i in fired:
        by_stamp.setdefault(stamp, []).append(i)
    stamps = sorted(by_stamp)
    assert all(b - a == 40_000_000 for a, b in zip(stamps, stamps[1:]))
    for k, stamp in enumerate(stamps):
        assert by_stamp[stamp] == [k % 8, 8 + k % 8]          # front and rear together
    for i in range(16):
        own = [s for s, _ in topics[f'/sonar_{i}']]
        assert all(b - a == 320_000_000 for a, b in zip(own, own[1:]))


@pytest.mark.parametrize('scene', list(SCENES))
def test_ground_truth_rate_and_window(bags, scene):
    _, topics, _ = bags[scene]
    frames = topics['/ground_truth']
    stamps = [s for s, _ in frames]
    assert stamps[0] == START_NS
    assert max(b - a for a, b in zip(stamps, stamps[1:])) <= 500_000_000   # >= 2 Hz
    odom = dict(topics['/odom'])
    for stamp, grid in frames:
        assert (grid.info.width, grid.info.height) == (200, 200)
        assert grid.info.resolution == np.float32(0.05)
        assert set(np.unique(grid.data)) <= {-1, 0, 100}
        pose = odom[stamp].pose.pose.position
        # The robot is in the window's centre cell.
        col = math.floor((pose.x - grid.info.origin.position.x) / 0.05)
        row = math.floor((pose.y - grid.info.origin.position.y) / 0.05)
        assert (col, row) == (100, 100)


def test_ground_truth_matches_the_world(bags):
    _, topics, _ = bags['corridor']
    grid = _grid_at(topics, 0.0)
    assert _cell(grid, 2.0, 1.125) == 100          # left wall
    assert _cell(grid, 2.0, -1.025) == 100         # right wall
    assert _cell(grid, 3.025, -0.825) == 100       # the cabinet against the right wall
    assert _cell(grid, 1.0, 0.0) == 0              # corridor floor
    assert _cell(grid, 2.0, 1.075) == 0            # the cell beside the wall is free
    assert _cell(grid, 2.0, 1.6) == -1             # inside the wall / outside the world
    # The side door: closed at 5 s, open (swung into the side room) at 20 s.
    closed, opened = _grid_at(topics, 5.0), _grid_at(topics, 20.0)
    assert _cell(closed, 6.5, 1.125) == 100 and _cell(opened, 6.5, 1.125) == 0
    assert _cell(closed, 6.025, 1.7) == 0 and _cell(opened, 6.025, 1.7) == 100
    # The grid is in the odometry frame: the window moves with the robot.
    later = _grid_at(topics, 25.0)
    assert later.info.origin.position.x > grid.info.origin.position.x + 3.0


def test_person_crosses_in_front_in_corridor(bags):
    _, topics, summary = bags['corridor']
    (crossing,) = [t for t in summary['events']['crossings'] if t < DURATIONS['corridor']]
    x = summary['events']['person_x']
    # Ground truth: the person's cells in the junction, on one side, then the other.
    sides = []
    nearest = round(crossing * 2) / 2                  # the ground truth comes at 2 Hz
    for t in (nearest - 0.5, nearest, nearest + 0.5):
        grid = _grid_at(topics, t)
        ys = [y for y in np.arange(-0.9, 0.91, 0.05) if _cell(grid, x, y) == 100]
        assert ys, f'no person at {t:.1f} s'
        sides.append(np.mean(ys))
    assert sides[0] < -0.3 and abs(sides[1]) < 0.3 and sides[2] > 0.3
    # The robot is driving towards it: odometry x about 2.5 m before the junction.
    odom = [(s, m) for s, m in topics['/odom'] if abs((s - START_NS) * 1e-9 - crossing) < 0.03]
    assert odom and abs(odom[0][1].pose.pose.position.x - (x - 2.5)) < 0.1
    # The front sonars see it (without it they see the far corridor end: no echo).
    seen = [m.range for i in (2, 3, 4, 5) for s, m in topics[f'/sonar_{i}']
            if abs((s - START_NS) * 1e-9 - crossing) < 1.0]
    assert any(1.5 < r < 2.6 for r in seen), seen


def test_arrive_leave_boxes_really_move(bags):
    _, topics, summary = bags['arrive_leave']
    leave, arrive = summary['events']['leave'], summary['events']['arrive']
    assert leave < arrive < DURATIONS['arrive_leave']
    scene = build_scene('arrive_leave', DURATIONS['arrive_leave'])
    old, new = scene.events['leaving_box'], scene.events['arriving_box']
    before, between, after = (_grid_at(topics, t)
                              for t in (leave - 0.5, leave + 1.0, arrive + 1.0))
    assert _cell(before, old.cx, old.cy) == 100 and _cell(between, old.cx, old.cy) == 0
    assert _cell(between, new.cx, new.cy) == 0 and _cell(after, new.cx, new.cy) == 100
    assert _cell(after, old.cx, old.cy) == 0

    def median(sensor: int, t0: float, t1: float) -> float:
        return float(np.median([m.range for s, m in topics[f'/sonar_{sensor}']
                                if t0 <= (s - START_NS) * 1e-9 < t1]))

    # Sonar 3 (10 degrees right of ahead) sees the old box's face at x = 1.325, then
    # the wall at x = 3.525; sonar 1 (50 degrees) sees nothing, then the new box.
    assert median(3, 0.0, leave) == pytest.approx(1.325 - 0.166, abs=0.03)
    assert median(3, leave + 0.5, arrive) == pytest.approx(3.525 - 0.166, abs=0.05)
    assert median(1, 0.0, arrive) == math.inf
    assert median(1, arrive + 0.5, 99.0) == pytest.approx(1.3 - 0.165, abs=0.05)


def test_static_robot_turns_on_the_spot(bags):
    _, topics, _ = bags['static']
    poses = [m.pose.pose for _, m in topics['/odom']]
    assert max(abs(p.position.x) + abs(p.position.y) for p in poses) < 1e-9
    yaws = np.unwrap([2 * math.atan2(p.orientation.z, p.orientation.w) for p in poses])
    assert yaws[-1] - yaws[0] == pytest.approx(0.3 * DURATIONS['static'], rel=0.02)
    assert np.array_equal(topics['/ground_truth'][0][1].data, topics['/ground_truth'][-1][1].data)


def test_deterministic_for_a_seed(tmp_path):
    for name in ('a', 'b'):
        (tmp_path / name).mkdir()
        simulate(tmp_path / name / 'bag', 'corridor', duration=6.0, seed=11)
    simulate(tmp_path / 'other', 'corridor', duration=6.0, seed=12)
    files = [tmp_path / n / 'bag' / 'bag.mcap' for n in ('a', 'b')]
    assert files[0].read_bytes() == files[1].read_bytes()
    a, other = _load(tmp_path / 'a' / 'bag'), _load(tmp_path / 'other')
    ranges = [[m.range for _, m in t['/sonar_0']] for t in (a, other)]
    assert ranges[0] != ranges[1]                      # the noise is the seed's
    # Without drift, the seed touches only the sonar noise.
    assert [s for s, _ in a['/odom']] == [s for s, _ in other['/odom']]
    assert all(np.array_equal(x.data, y.data)
               for (_, x), (_, y) in zip(a['/ground_truth'], other['/ground_truth']))


def test_drift_and_fov_options(tmp_path):
    summary = simulate(tmp_path / 'drift', 'corridor', duration=20.0, seed=2, drift=True,
                       fov=math.radians(15.0))
    assert summary['fov'] == pytest.approx(math.radians(15.0))
    plain = _load(tmp_path / 'drift')
    simulate(tmp_path / 'nodrift', 'corridor', duration=20.0, seed=2)
    clean = _load(tmp_path / 'nodrift')
    assert plain['/sonar_0'][0][1].field_of_view == np.float32(math.radians(15.0))
    first = (plain['/odom'][0][1].pose.pose.position, clean['/odom'][0][1].pose.pose.position)
    last = (plain['/odom'][-1][1].pose.pose.position, clean['/odom'][-1][1].pose.pose.position)
    assert (first[0].x, first[0].y) == (first[1].x, first[1].y)
    assert 0.001 < math.hypot(last[0].x - last[1].x, last[0].y - last[1].y) < 1.0


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=r"unknown scene 'garden' \(choose from static, "):
        simulate(tmp_path / 'x', 'garden')
    for duration in (0.0, -1.0, math.inf, math.nan, 1e9):
        with pytest.raises(ValueError, match=r'duration = .* is out of range'):
            simulate(tmp_path / 'x', 'static', duration=duration)
    with pytest.raises(ValueError, match=r'fov = 4.0 is out of range'):
        simulate(tmp_path / 'x', 'static', duration=1.0, fov=4.0)
    assert list(tmp_path.iterdir()) == []


def test_cli(tmp_path, capsys):
    out = tmp_path / 'bag'
    assert cli.main(['simulate', '--scene', 'static', '--duration', '2', '--seed', '1',
                     '--out', str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f'wrote {out}: static, 2 s, 100 sonar readings')
    assert captured.err == ''                          # no progress line off a terminal
    assert bag_info(out)['message_count'] == 100 + 40 + 4
    # An existing output: one line, status 1, the old bag untouched.
    before = (out / 'bag.mcap').read_bytes()
    assert cli.main(['simulate', '--scene', 'corridor', '--duration', '2',
                     '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'exists already' in err
    assert (out / 'bag.mcap').read_bytes() == before
    for argv, message in ((['--scene', 'garden'], "invalid choice: 'garden'"),
                          (['--scene', 'static', '--duration', '-5'], '-5 is out of range'),
                          (['--scene', 'static', '--duration', 'soon'], "not a number: 'soon'"),
                          (['--scene', 'static', '--seed', '-1'], 'negative'),
                          (['--scene', 'static', '--gt-rate', '0'], '0 is out of range')):
        with pytest.raises(SystemExit) as exit_:
            cli.main(['simulate', *argv, '--out', str(tmp_path / 'never')])
        assert exit_.value.code == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / 'never').exists()
    # The ground truth's rate, resolution and window are settable.
    assert cli.main(['simulate', '--scene', 'static', '--duration', '2', '--gt-rate', '4',
                     '--gt-resolution', '0.1', '--gt-size', '6', '--out',
                     str(tmp_path / 'coarse')]) == 0
    grids = _load(tmp_path / 'coarse')['/ground_truth']
    assert len(grids) == 8
    assert (grids[0][1].info.width, grids[0][1].info.resolution) == (60, np.float32(0.1))


def test_independent_reader_reads_simulated_bag(bags):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, topics, _ = bags['arrive_leave']
    ours = [(t, s, m) for t, items in topics.items() for s, m in items]
    ours.sort(key=lambda x: x[1])
    with next(path.glob('*.mcap')).open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        theirs = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    assert len(theirs) == len(ours)
    for (topic, stamp, got), (o_topic, o_stamp, want) in zip(theirs, ours):
        assert (topic, stamp) == (o_topic, o_stamp)
        if topic.startswith('/sonar'):
            assert np.float32(got.range) == np.float32(want.range)
        elif topic == '/ground_truth':
            assert np.array_equal(np.asarray(got.data, dtype=np.int8), want.data)
        else:
            assert got.pose.pose.position.x == want.pose.pose.position.x


def test_unknown_scene_from_build_scene():
    with pytest.raises(ValueError, match='unknown scene'):
        build_scene('nowhere', 1.0)


@pytest.mark.slow
def test_ten_minute_corridor_bag_stays_small(tmp_path):
    summary = simulate(tmp_path / 'long', 'corridor', duration=600.0, seed=0)
    raw = 0
    with read_messages(tmp_path / 'long', raw=True) as messages:
        for _, _, _, data in messages:
            raw += len(data)
    size = summary['size_bytes']
    print(f'\n10-minute corridor bag: {summary["messages"]} messages, {size / 1e6:.2f} MB on '
          f'disk, {raw / 1e6:.1f} MB of CDR ({raw / size:.0f}x compression)')
    assert summary['counts']['/ground_truth'] == 1200
    # The 1200 ground-truth frames alone are 48 MB of CDR; chunk compression must
    # bring the whole bag well under a tenth of that.
    assert raw > 40e6 and size < raw / 10
    assert len(summary['events']['crossings']) >= 10
