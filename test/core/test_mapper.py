"""The mapper pipeline end to end, without ROS (SPEC §5–§7)."""

from __future__ import annotations

import math

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import APPLIED, DROPPED, GridMessage, Mapper, TIME_JUMP_CONFIRM
from dyngrid_ros.core.ring import PIONEER_16, SensorPose
from dyngrid_ros.core.rules import CELL_RULES
from dyngrid_ros.core.sonar import SonarParams
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

FOV = math.radians(30)
LIMITS = {'field_of_view': FOV, 'min_range': 0.1, 'max_range': 5.0}
FRONT = (SensorPose(0.0, 0.0, 0.0),)


def one_sensor(rule: str, **kwargs) -> Mapper:
    # The paper's cone unless a test says otherwise: these tests check its geometry.
    kwargs.setdefault('sonar', SonarParams.paper())
    config = MapperConfig(rule=rule, size=8.0, sensors=FRONT, sonar_topics=('sonar',),
                          **kwargs)
    mapper = Mapper(config)
    assert mapper.add_odometry(0.0, 0.0, 0.0, 0.0) is None
    return mapper


def cells_by_geometry(message: GridMessage, x: float, y: float) -> dict[str, np.ndarray]:
    """Cell centres of the published grid, as distance and bearing from (x, y)."""
    col, row = np.meshgrid(np.arange(message.width), np.arange(message.height))
    cx = message.origin_x + (col.ravel() + 0.5) * message.resolution - x
    cy = message.origin_y + (row.ravel() + 0.5) * message.resolution - y
    return {'d': np.hypot(cx, cy), 'bearing': np.arctan2(cy, cx)}


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_wall_in_front_of_a_static_robot(rule):
    w = 0.15
    mapper = one_sensor(rule, sonar=SonarParams.paper(arc_width=w))
    for k in range(20):
        assert mapper.add_range(0.01 * k, 0, 2.0, **LIMITS) == 'echo'
    grid = mapper.occupancy()
    geo = cells_by_geometry(grid, 0.0, 0.0)
    d, bearing = geo['d'], np.abs(geo['bearing'])
    inner = bearing < FOV / 2 - 0.02                    # safely inside the cone
    arc = inner & (np.abs(d - 2.0) < w / 2 - 0.01)
    between = inner & (d > 0.2) & (d < 2.0 - w / 2 - 0.01)
    behind = inner & (d > 2.0 + w / 2 + 0.01)
    outside = bearing > FOV / 2 + 0.05
    assert arc.sum() > 20 and between.sum() > 300
    assert (grid.data[arc] > 50).all(), 'arc cells occupied'
    assert (grid.data[between] >= 0).all() and (grid.data[between] < 50).all(), 'free'
    assert (grid.data[behind] == -1).all(), 'behind the wall unknown'
    assert (grid.data[outside] == -1).all(), 'outside the cone unknown'
    assert mapper.counts['echo'] == 20 and mapper.applied == 20 and mapper.dropped == 0


def test_neighbouring_sonar_seeing_nothing_does_not_wipe_the_echo():
    mapper = Mapper(MapperConfig(rule='probabilistic', sonar=SonarParams.paper()))
    mapper.add_odometry(0.0, 0.0, 0.0, 0.0)
    s3, s4 = PIONEER_16[3], PIONEER_16[4]                 # +10 and -10 degrees
    for k in range(10):
        assert mapper.add_range(0.02 * k, 3, 1.0, **LIMITS) == 'echo'
        assert mapper.add_range(0.02 * k + 0.01, 4, math.inf, **LIMITS) == 'no_echo'
    grid = mapper.occupancy()
    geo3 = cells_by_geometry(grid, s3.x, s3.y)
    geo4 = cells_by_geometry(grid, s4.x, s4.y)
    off3 = np.abs(geo3['bearing'] - s3.yaw)
    off4 = np.abs(geo4['bearing'] - s4.yaw)
    echo = (off3 < FOV / 2) & (np.abs(geo3['d'] - 1.0) < 0.02)
    not_cleared = echo & (off4 > FOV / 2 + 0.01)        # outside sensor 4's cone
    assert not_cleared.sum() >= 5
    assert (grid.data[not_cleared] > 50).all()
    # The bounding box of sensor 4's cone covers them all: only the cone must count.
    bx = geo4['d'] * np.cos(geo4['bearing'])
    assert (bx[not_cleared] < 5.0).all()
    axis = mapper.grid.index_of(s3.x + math.cos(s3.yaw), s3.y + math.sin(s3.yaw))
    assert grid.data[axis] > 50


def snapshot(mapper: Mapper):
    # Every state array, the hidden ones too (majority's votes): a dropped reading must
    # leave nothing that would show only in later maps.
    grid = mapper.occupancy()
    return grid.data.copy(), (grid.origin_x, grid.origin_y), [
        a.copy() for a, _ in mapper.rule.state_arrays()]


def same(a, b) -> bool:
    return np.array_equal(a[0], b[0]) and a[1] == b[1] and all(
        np.array_equal(x, y) for x, y in zip(a[2], b[2]))


@pytest.mark.parametrize('reading, outcome', [
    ({'range_': math.nan}, 'nan'),
    ({'range_': 0.05}, 'below_min'),
    ({'range_': math.inf, 'clear': False}, 'clear_off'),
    ({'range_': 5.0, 'clear': False}, 'clear_off'),
    ({'range_': 1.0, 'sensor': 16}, 'bad_sensor'),
    ({'range_': 1.0, 'sensor': -1}, 'bad_sensor'),
    ({'range_': 1.0, 'fov': 0.0}, 'bad_fov'),
    ({'range_': 1.0, 'fov': math.nan}, 'bad_fov'),
    ({'range_': 1.0, 'fov': 7.0}, 'bad_fov'),
    ({'range_': 1.0, 'max_range': math.inf}, 'bad_limits'),
    ({'range_': 1.0, 'min_range': 6.0}, 'bad_limits'),
    ({'range_': 1.0, 'stamp': 0.5}, 'too_old'),
    ({'range_': 1.0, 'stamp': 2.0 + 0.21}, 'too_new'),
    ({'range_': 1.0, 'stamp': math.nan}, 'bad_stamp'),
])
def test_dropped_readings_are_counted_and_change_nothing(reading, outcome):
    reading = dict(reading)
    sonar = SonarParams.paper(clear_on_max_reading=reading.pop('clear', True))
    mapper = Mapper(MapperConfig(rule='majority', sonar=sonar))
    mapper.add_odometry(1.0, 0.0, 0.0, 0.0)
    mapper.add_odometry(2.0, 0.1, 0.0, 0.1)
    mapper.add_range(1.5, 2, 2.0, **LIMITS)
    before = snapshot(mapper)
    counts = dict(mapper.counts)
    limits = {'field_of_view': reading.pop('fov', FOV),
              'min_range': reading.pop('min_range', 0.1),
              'max_range': reading.pop('max_range', 5.0)}
    got = mapper.add_range(reading.pop('stamp', 1.9), reading.pop('sensor', 3),
                           reading.pop('range_'), **limits)
    assert got == outcome and outcome in DROPPED
    assert mapper.counts[outcome] == counts.get(outcome, 0) + 1
    assert sum(mapper.counts.values()) == sum(counts.values()) + 1
    assert mapper.dropped == 1 and mapper.applied == 1
    assert same(snapshot(mapper), before)


def test_no_odometry_yet_is_counted():
    mapper = Mapper(MapperConfig())
    assert mapper.add_range(0.0, 0, 1.0, **LIMITS) == 'no_odometry'
    assert mapper.counts == {'no_odometry': 1}
    assert (mapper.occupancy().data == -1).all()


@pytest.mark.parametrize('r', [math.inf, 5.0, 5.0 * (1 - 1e-7), 7.5])
def test_no_echo_clears_up_to_max_range_without_an_arc(r):
    mapper = one_sensor('probabilistic')
    assert mapper.add_range(0.0, 0, r, **LIMITS) == 'no_echo'
    grid = mapper.occupancy()
    geo = cells_by_geometry(grid, 0.0, 0.0)
    inner = np.abs(geo['bearing']) < FOV / 2 - 0.02
    known = grid.data >= 0
    assert (grid.data[known] < 50).all()                 # no surface evidence at all
    assert known[inner & (geo['d'] < 3.9)].all()          # cleared as far as the window goes
    assert mapper.counts['no_echo'] == 1 and mapper.counts['echo'] == 0


def test_minus_inf_is_an_object_at_min_range():
    mapper = one_sensor('probabilistic')
    assert mapper.add_range(0.0, 0, -math.inf, **LIMITS) == 'too_close'
    grid = mapper.occupancy()
    geo = cells_by_geometry(grid, 0.0, 0.0)
    known = grid.data >= 0
    assert known.any() and (grid.data[known] > 50).all()  # only surface evidence
    assert (geo['d'][known] <= 0.1 + 0.05).all()
    assert grid.data[mapper.grid.index_of(0.1, 0.0)] > 50


def test_window_follows_odometry_and_readings_land_at_their_own_pose():
    mapper = one_sensor('probabilistic')
    origin0 = mapper.grid.origin
    mapper.add_odometry(1.0, 1.0, 0.5, math.pi / 2)
    # The newest odometry is where the robot is: the window is centred on it.
    assert mapper.grid.origin != origin0
    assert mapper.grid.index_of(1.0, 0.5) == mapper.grid.centre * (mapper.grid.n + 1)
    origin1 = mapper.grid.origin
    # A reading from halfway (robot at (0.5, 0.25), yaw 45 degrees) lands where
    # its interpolated pose puts it, and does not drag the window back.
    assert mapper.add_range(0.5, 0, 1.0, **LIMITS) == 'echo'
    assert mapper.grid.origin == origin1
    grid = mapper.occupancy(0.5)
    hit = mapper.grid.index_of(0.5 + math.cos(math.pi / 4), 0.25 + math.sin(math.pi / 4))
    assert grid.data[hit] > 50
    # A reading newer than the odometry (within odom_tolerance) takes its pose.
    assert mapper.add_range(1.1, 0, 1.0, **LIMITS) == 'echo'
    assert mapper.grid.origin == origin1
    ahead = mapper.grid.index_of(1.0, 1.5)
    assert mapper.occupancy(1.1).data[ahead] > 50


def test_window_follows_the_robot_and_keeps_what_it_saw():
    mapper = one_sensor('histogramic')
    for k in range(5):
        mapper.add_range(0.01 * k, 0, 2.0, **LIMITS)
    wall = mapper.grid.index_of(2.0, 0.0)
    value = mapper.occupancy().data[wall]
    for k in range(1, 11):
        mapper.add_odometry(0.1 * k, 0.05 * k, 0.0, 0.0)      # half a metre forward
    grid = mapper.occupancy()
    assert grid.origin_x == pytest.approx(-4.0 + 0.5)
    assert grid.data[mapper.grid.index_of(2.0, 0.0)] == value > 50


def test_an_odometry_jump_resets_the_grid_with_a_warning():
    warnings = []
    config = MapperConfig(sensors=FRONT, sonar_topics=('s',))
    mapper = Mapper(config, on_warning=warnings.append)
    mapper.add_odometry(0.0, 0.0, 0.0, 0.0)
    mapper.add_range(0.0, 0, 2.0, **LIMITS)
    assert (mapper.occupancy().data >= 0).any()
    assert mapper.add_odometry(0.1, 4.9, 0.0, 0.0) is None     # < size / 2: no jump
    assert mapper.resets == 0
    assert mapper.add_odometry(0.2, 10.0, 0.0, 0.0) is None
    assert mapper.resets == 1 and mapper.counts['odom_jump'] == 1
    assert len(warnings) == 1 and 'reset' in warnings[0]
    grid = mapper.occupancy()
    assert (grid.data == -1).all()
    assert mapper.grid.index_of(10.0, 0.0) == mapper.grid.centre * (mapper.grid.n + 1)
    assert mapper.add_range(0.15, 0, 2.0, **LIMITS) == 'too_old'   # before the jump
    assert mapper.add_range(0.2, 0, 2.0, **LIMITS) == 'echo'


def test_bad_odometry_is_refused_and_counted():
    mapper = Mapper(MapperConfig())
    assert mapper.add_odometry(0.0, math.nan, 0.0, 0.0) == 'odom_not_finite'
    assert mapper.add_odometry(0.0, 'x', None, 0.0) == 'odom_not_finite'
    assert mapper.pose is None
    assert mapper.add_odometry(1.0, 0.0, 0.0, 0.0) is None
    assert mapper.add_odometry(0.5, 0.0, 0.0, 0.0) == 'odom_out_of_order'
    assert mapper.counts['odom_not_finite'] == 2 and mapper.counts['odom_out_of_order'] == 1
    assert mapper.pose == (0.0, 0.0, 0.0) and mapper.dropped == 0


def test_odometry_messages_as_they_come():
    # The quaternion's yaw, normalised; bad quaternions and stamps far ahead of the clock dropped.
    mapper = Mapper(MapperConfig())
    half = 0.5 * math.pi / 2
    assert mapper.add_odometry_message(1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0) == 'odom_bad_quaternion'
    assert mapper.add_odometry_message(1.0, 0.5, 0.0, 0.0, 0.0, math.nan, 1.0,
                                       clock=0.0) == 'odom_bad_quaternion'
    assert mapper.add_odometry_message(11.5, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0,
                                       clock=1.0) == 'odom_future'
    assert mapper.pose is None
    assert mapper.add_odometry_message(1.0, 0.5, 0.0, 0.0, 0.0, 2 * math.sin(half),
                                       2 * math.cos(half), clock=1.0) is None
    assert mapper.pose.x == 0.5 and mapper.pose.yaw == pytest.approx(math.pi / 2)
    assert mapper.add_odometry_message(10.9, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, clock=1.0) is None
    counts = mapper.counts
    assert (counts['odom_bad_quaternion'], counts['odom_future'], counts['odom_normalised'],
            counts['odom']) == (2, 1, 1, 2)


def test_time_going_back_starts_afresh():
    # One message from the past is dropped; TIME_JUMP_CONFIRM in a row start a fresh grid.
    warnings = []
    config = MapperConfig(sensors=FRONT, sonar_topics=('s',))
    mapper = Mapper(config, on_warning=warnings.append)
    mapper.add_odometry(100.0, 0.0, 0.0, 0.0)
    assert mapper.add_range(100.0, 0, 2.0, **LIMITS) == 'echo'
    assert mapper.add_odometry(50.0, 0.5, 0.0, 0.0) == 'odom_out_of_order'
    assert mapper.add_odometry(100.5, 0.0, 0.0, 0.0) is None        # the streak is broken
    assert (mapper.occupancy().data >= 0).any() and mapper.time_jumps == 0
    for k in range(TIME_JUMP_CONFIRM):
        outcome = mapper.add_odometry(10.0 + k, 0.25, 0.0, 0.0)
    assert outcome is None and mapper.time_jumps == 1
    assert 'went back in time' in warnings[-1]
    assert mapper.pose.x == 0.25 and (mapper.occupancy().data == -1).all()
    assert mapper.counts['odom_out_of_order'] == 1 + TIME_JUMP_CONFIRM
    # Every message counted once: the one that confirmed the jump is not also an 'odom'.
    assert mapper.counts['odom'] == 2
    assert mapper.add_range(10.0 + TIME_JUMP_CONFIRM - 1, 0, 2.0, **LIMITS) == 'echo'
    assert mapper.add_range(11.0 + TIME_JUMP_CONFIRM, 0, 2.0, **LIMITS) == 'too_new'


def centred_origin(x: float, y: float, resolution: float = 0.05,
                   n: int = 160) -> tuple[float, float]:
    """Corner of an ``n``-cell window whose centre cell holds (x, y), worked out by hand."""
    return ((math.floor(x / resolution) - n // 2) * resolution,
            (math.floor(y / resolution) - n // 2) * resolution)


def origin_of(message: GridMessage) -> tuple[float, float]:
    return message.origin_x, message.origin_y


def test_the_window_follows_the_poses_after_time_went_back():
    # A bag replayed from its start somewhere else: the fresh grid is centred on the
    # confirming pose, stamped with it, and follows every pose accepted after it, also
    # one that arrives after a reading stamped past it (within odom_tolerance).
    warnings = []
    mapper = Mapper(MapperConfig(size=8.0, sensors=FRONT, sonar_topics=('s',)),
                    on_warning=warnings.append)
    for k in range(5):
        assert mapper.add_odometry(100.0 + 0.1 * k, 0.1 * k, 0.0, 0.0) is None
    assert mapper.add_range(100.4, 0, 2.0, **LIMITS) == 'echo'
    for k in range(TIME_JUMP_CONFIRM):
        mapper.add_odometry(10.0 + 0.1 * k, 20.02, -5.02, 0.0)
    t = 10.0 + 0.1 * (TIME_JUMP_CONFIRM - 1)
    assert mapper.time_jumps == 1 and len(warnings) == 1
    grid = mapper.occupancy()
    assert origin_of(grid) == pytest.approx(centred_origin(20.02, -5.02))
    assert grid.stamp == t and (grid.data == -1).all()
    x = 20.02
    for k in range(6):
        # The sonar message stamped 0.15 s after the last pose comes before the pose
        # stamped 0.1 s after it.
        assert mapper.add_range(t + 0.15, 0, 2.0, **LIMITS) == 'echo'
        t, x = t + 0.1, x + 0.3
        assert mapper.add_odometry(t, x, -5.02, 0.0) is None
        grid = mapper.occupancy()
        assert origin_of(grid) == pytest.approx(centred_origin(x, -5.02)), k
        assert grid.stamp == pytest.approx(t + 0.05)
    assert mapper.time_jumps == 1 and mapper.resets == 0
    assert (mapper.counts['odom'], mapper.counts['odom_out_of_order'],
            mapper.counts['echo']) == (5 + 6, TIME_JUMP_CONFIRM, 1 + 6)
    # The last echo, 2 m ahead of the pose before the last (it held past its stamp).
    assert grid.data[mapper.grid.index_of(x - 0.3 + 2.0, -5.02)] > 50


def test_stray_old_poses_between_good_ones_never_confirm_that_time_went_back():
    # Each accepted pose breaks the streak of old ones: stray old messages (a late
    # publisher) are dropped one by one however many come, and the window follows
    # the good poses with what it saw.
    warnings = []
    mapper = Mapper(MapperConfig(size=8.0, sensors=FRONT, sonar_topics=('s',)),
                    on_warning=warnings.append)
    assert mapper.add_odometry(100.0, 0.0, 0.0, 0.0) is None
    assert mapper.add_range(100.0, 0, 2.0, **LIMITS) == 'echo'
    strays = 3 * TIME_JUMP_CONFIRM
    for k in range(1, strays + 1):
        assert mapper.add_odometry(50.0 + k, 30.0, 30.0, 0.0) == 'odom_out_of_order'
        x = 0.1 * k
        assert mapper.add_odometry(100.0 + 0.1 * k, x, 0.0, 0.0) is None
        grid = mapper.occupancy()
        assert origin_of(grid) == pytest.approx(centred_origin(x, 0.0)), k
        assert grid.stamp == pytest.approx(100.0 + 0.1 * k)
    assert mapper.time_jumps == 0 and mapper.resets == 0 and not warnings
    assert (mapper.counts['odom'], mapper.counts['odom_out_of_order']) == (1 + strays, strays)
    assert mapper.pose.x == pytest.approx(0.1 * strays)
    assert grid.data[mapper.grid.index_of(2.0, 0.0)] > 50


def test_a_new_config_goes_on_from_the_odometry():
    mapper = one_sensor('differential')
    mapper.add_odometry(0.5, 1.0, 0.0, 0.0)
    mapper.add_range(0.5, 0, 2.0, **LIMITS)
    fresh = mapper.with_config(MapperConfig(rule='majority', size=8.0, sensors=FRONT,
                                            sonar_topics=('sonar',), sonar=mapper.config.sonar))
    assert fresh.config.rule == 'majority' and (fresh.occupancy().data == -1).all()
    assert fresh.counts == mapper.counts and fresh.pose == mapper.pose
    assert fresh.add_range(0.5, 0, 2.0, **LIMITS) == 'echo'
    assert fresh.counts['echo'] == 2


def test_forget_clear_and_the_message_shape():
    mapper = one_sensor('differential')
    mapper.add_range(0.0, 0, 2.0, **LIMITS)
    grid = mapper.occupancy()
    assert isinstance(grid, GridMessage)
    assert grid.data.dtype == np.int8 and grid.data.shape == (grid.width * grid.height,)
    assert grid.width == grid.height == 160 and grid.resolution == 0.05
    assert grid.frame_id == 'odom' and grid.stamp == 0.0
    assert grid.origin_x == -4.0 and grid.origin_y == -4.0
    known = (grid.data >= 0).sum()
    for _ in range(400):
        mapper.forget()
    assert (mapper.occupancy().data >= 0).sum() < known
    mapper.add_range(0.0, 0, 2.0, **LIMITS)
    mapper.clear()
    assert (mapper.occupancy().data == -1).all()
    assert mapper.counts['echo'] == 2 and mapper.last_stamp == 0.0


@pytest.mark.parametrize('sonar', [SonarParams.paper(beam='axis'),
                                   SonarParams.paper(evidence_profile='tapered'),
                                   SonarParams.paper(field_of_view=math.radians(10))])
def test_sonar_options_reach_the_grid(sonar):
    wide = one_sensor('probabilistic')
    other = one_sensor('probabilistic', sonar=sonar)
    for m in (wide, other):
        m.add_range(0.0, 0, 2.0, **LIMITS)
    a, b = wide.occupancy().data, other.occupancy().data
    assert (b >= 0).sum() > 0
    if sonar.beam == 'axis' or sonar.field_of_view:
        assert (b >= 0).sum() < (a >= 0).sum() / 2
    else:
        assert ((b >= 0) == (a >= 0)).all() and not np.array_equal(a, b)
    assert b[other.grid.index_of(2.0, 0.0)] > 50


def test_every_outcome_is_applied_or_dropped():
    assert not set(APPLIED) & set(DROPPED)


@pytest.mark.parametrize('args, outcome', [
    (('t', 0, 1.0, FOV, 0.1, 5.0), 'bad_stamp'),
    ((1.0, 'front', 1.0, FOV, 0.1, 5.0), 'bad_sensor'),
    ((1.0, 1.5, 1.0, FOV, 0.1, 5.0), 'bad_sensor'),
    ((1.0, 0, None, FOV, 0.1, 5.0), 'nan'),
    ((1.0, 0, 1.0, 'wide', 0.1, 5.0), 'bad_fov'),
    ((1.0, 0, 1.0, FOV, None, 5.0), 'bad_limits'),
])
def test_values_that_are_not_numbers_are_dropped_not_raised(args, outcome):
    mapper = Mapper(MapperConfig())
    mapper.add_odometry(1.0, 0.0, 0.0, 0.0)
    stamp, sensor, r, fov, lo, hi = args
    assert mapper.add_range(stamp, sensor, r, field_of_view=fov, min_range=lo,
                            max_range=hi) == outcome
    assert mapper.counts[outcome] == 1 and mapper.dropped == 1


events = st.lists(st.one_of(
    st.tuples(st.just('odom'), st.floats(-0.5, 0.5), st.floats(-3, 3), st.floats(-3, 3),
              st.floats(-10, 10)),
    st.tuples(st.just('range'), st.floats(-0.5, 0.5), st.integers(-1, 16),
              st.one_of(st.floats(0.0, 6.0), st.sampled_from([math.inf, -math.inf, math.nan])),
              st.floats(0.0, 1.0)),
    st.tuples(st.just('forget'), st.just(0.0), st.just(0), st.just(0.0), st.just(0.0)),
    st.tuples(st.just('publish'), st.just(0.0), st.just(0), st.just(0.0), st.just(0.0))),
    max_size=40)


def recomputed(mapper: Mapper) -> np.ndarray:
    """Compute the published values afresh from the rule's belief (SPEC §2)."""
    value = np.clip(np.rint(50.0 * (mapper.grid.belief() + 1.0)), 0, 100).astype(np.int8)
    return np.where(mapper.grid.known(), value, np.int8(-1))


@pytest.mark.parametrize('rule', ['differential', 'majority', 'evidence', 'probabilistic'])
@settings(max_examples=40, deadline=None)
@given(script=events)
def test_any_sequence_of_inputs_keeps_a_valid_grid_and_counts_every_reading(rule, script):
    mapper = Mapper(MapperConfig(rule=rule, size=4.0))
    t, readings, odometry = 0.0, 0, 0
    for kind, dt, a, b, c in script:
        t += dt
        if kind == 'odom':
            odometry += 1
            mapper.add_odometry(t, a, b, c)
        elif kind == 'range':
            readings += 1
            outcome = mapper.add_range(t, a, b, field_of_view=c, min_range=0.1, max_range=5.0)
            assert outcome in APPLIED or outcome in DROPPED
        elif kind == 'publish':
            # Only the cells changed since the last publish are recomputed.
            assert np.array_equal(mapper.occupancy().data, recomputed(mapper))
        else:
            mapper.forget()
    grid = mapper.occupancy()
    assert np.array_equal(grid.data, recomputed(mapper))
    assert grid.data.dtype == np.int8 and len(grid.data) == grid.width * grid.height == 80 * 80
    assert ((grid.data == -1) | ((grid.data >= 0) & (grid.data <= 100))).all()
    assert mapper.applied + mapper.dropped == readings
    odometry_outcomes = [k for k in mapper.counts if k.startswith('odom') and k != 'odom_jump']
    assert sum(mapper.counts[k] for k in odometry_outcomes) == odometry
    assert mapper.counts['odom_jump'] == mapper.resets
    if mapper.pose is not None:
        # The published window is centred on the latest pose.
        x, y, _ = mapper.pose
        assert mapper.grid.index_of(x, y) == mapper.grid.centre * (mapper.grid.n + 1)


def test_no_echo_clears_only_to_no_echo_range():
    for reach in (0.0, 1.5):
        mapper = one_sensor('majority', sonar=SonarParams.paper(no_echo_range=reach))
        assert mapper.add_range(0.01, 0, math.inf, **LIMITS) == 'no_echo'
        grid = mapper.occupancy()
        d = cells_by_geometry(grid, 0.0, 0.0)['d']
        touched = grid.data >= 0
        assert (grid.data[touched] <= 50).all()
        if reach:
            assert d[touched].max() == pytest.approx(reach, abs=0.06)
        else:
            assert d[touched].max() > 4.0      # to the 8 m window's corner, before 5 m


def two_sensors(**sonar) -> Mapper:
    # Two transducers at the same place, facing the same way.
    config = MapperConfig(rule='majority', size=8.0, sensors=FRONT * 2, sonar_topics=('a', 'b'),
                          sonar=SonarParams.paper(arc_width=0.15, **sonar))
    mapper = Mapper(config)
    mapper.add_odometry(0.0, 0.0, 0.0, 0.0)
    mapper.add_odometry(5.0, 0.0, 0.0, 0.0)
    return mapper


def arc_values(mapper: Mapper, stamp: float, r: float = 2.0) -> np.ndarray:
    grid = mapper.occupancy(stamp)
    arc = np.abs(cells_by_geometry(grid, 0.0, 0.0)['d'] - r) < 0.05
    values = grid.data[arc]
    assert (values >= 0).sum() > 10
    return values[values >= 0]


def test_echo_hold_keeps_other_transducers_emptiness_off_a_recent_arc():
    mapper = two_sensors(echo_hold=1.0)
    for k in range(8):
        assert mapper.add_range(0.01 * k, 0, 2.0, **LIMITS) == 'echo'
    assert (arc_values(mapper, 0.1) > 50).all()
    # The other transducer hears through the arc 0.5 s later: held.
    for k in range(8):
        mapper.add_range(0.5 + 0.01 * k, 1, 3.0, **LIMITS)
    assert (arc_values(mapper, 0.6) > 50).all()
    # Past the hold, the same readings clear it.
    for k in range(8):
        mapper.add_range(1.5 + 0.01 * k, 1, 3.0, **LIMITS)
    assert (arc_values(mapper, 1.6) < 50).all()


@pytest.mark.parametrize('hold, sensor', [(0.0, 1), (1.0, 0)])
def test_without_hold_or_from_the_same_transducer_emptiness_clears_at_once(hold, sensor):
    mapper = two_sensors(echo_hold=hold)
    for k in range(8):
        mapper.add_range(0.01 * k, 0, 2.0, **LIMITS)
    for k in range(8):
        mapper.add_range(0.5 + 0.01 * k, sensor, 3.0, **LIMITS)
    assert (arc_values(mapper, 0.6) < 50).all()
