"""RosAria sonar clouds: points to ranges per transducer, counted drops, clear errors."""

from __future__ import annotations

import math

from dyngrid_ros.core.ring import PIONEER_16, ring_from_lists
from dyngrid_ros.data_io.bagio import TYPESTORE
from dyngrid_ros.data_io.rosaria import (cloud_points, CloudConverter, CloudError,
                                         detect_sonar_format, NO_READING, OFF_AXIS,
                                         range_topic_names)
from dyngrid_ros.data_io.rosaria_log import expand_clouds, range_messages, read_sonar_log
import numpy as np
import pytest
from rosaria_bags import (MAX_RANGE, point_cloud, point_cloud2, ring_points, write_rosaria_bag)

RNG = np.random.default_rng(11)


def _true_ranges(rear: bool = False) -> np.ndarray:
    ranges = RNG.uniform(0.15, 4.9, len(PIONEER_16))
    ranges[[3, 12]] = math.inf                 # no echo: the point at 5 m
    if not rear:
        ranges[8:] = np.nan
    return ranges


def _jazzy_cloud(points: np.ndarray):
    p32 = TYPESTORE.types['geometry_msgs/msg/Point32']
    return TYPESTORE.types['sensor_msgs/msg/PointCloud'](
        header=TYPESTORE.types['std_msgs/msg/Header'](
            stamp=TYPESTORE.types['builtin_interfaces/msg/Time'](sec=5, nanosec=7),
            frame_id='base_link'),
        points=[p32(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points],
        channels=[])


def test_ranges_recovered_per_transducer_with_rear_array_missing():
    truth = _true_ranges(rear=False)
    converter = CloudConverter()
    result = converter.readings(ring_points(truth).astype(np.float32))
    echo = np.isfinite(truth)
    np.testing.assert_allclose(result.ranges[echo], truth[echo], atol=2e-6)
    assert np.all(np.isinf(result.ranges[[3]]))
    assert np.all(np.isnan(result.ranges[8:]))
    assert list(result.usable()) == list(range(8))
    assert set(result.status[8:]) == {NO_READING}
    stats = converter.stats
    assert (stats.echo, stats.no_echo, stats.no_reading, stats.off_axis) == (7, 1, 8, 0)
    assert stats.dropped() == {'no_reading': 8}
    assert stats.worst_off_axis < math.radians(0.01)   # float32 rounding only
    stats.check()


def test_full_ring_and_range_messages():
    truth = _true_ranges(rear=True)
    converter = CloudConverter(field_of_view=0.3, min_range=0.12)
    pairs = range_messages(converter, _jazzy_cloud(ring_points(truth)))
    assert [i for i, _ in pairs] == list(range(16))
    for i, msg in pairs:
        assert msg.header.stamp.sec == 5 and msg.header.stamp.nanosec == 7
        assert msg.header.frame_id == f'sonar_{i}'
        assert (msg.field_of_view, msg.min_range, msg.max_range) == (
            np.float32(0.3), np.float32(0.12), MAX_RANGE)
        assert msg.radiation_type == msg.ULTRASOUND
        if math.isinf(truth[i]):
            assert msg.range == math.inf
        else:
            assert msg.range == pytest.approx(truth[i], abs=1e-5)


def test_max_range_option_and_slack():
    ranges = np.full(16, 2.0)
    ranges[0] = 3.0
    ranges[1] = 3.0 - 5e-4                     # within the 1 mm slack of a 3 m maximum
    ranges[2] = 2.99                           # a real echo just below it
    result = CloudConverter(max_range=3.0).readings(ring_points(ranges))
    assert result.ranges[0] == math.inf and result.ranges[1] == math.inf
    assert result.ranges[2] == pytest.approx(2.99)
    # With the default 5 m maximum, 3 m is an echo.
    assert CloudConverter().readings(ring_points(ranges)).ranges[0] == pytest.approx(3.0)


def test_point_cloud2_any_layout_gives_the_same_points():
    pts = ring_points(_true_ranges()).astype(np.float32)
    plain = cloud_points(point_cloud2(0, pts))
    padded = cloud_points(point_cloud2(0, pts, padded=True))
    listed = cloud_points(point_cloud(0, pts))
    np.testing.assert_array_equal(plain, listed)
    np.testing.assert_array_equal(padded, listed)
    # Big-endian float64, two rows with padding at the end of each row.
    msg = point_cloud2(0, pts)
    rows = pts.astype('>f8').reshape(2, 8, 3)
    row_bytes = [r.tobytes() + b'\xee' * 5 for r in rows]
    msg.fields = [type(f)(name=f.name, offset=8 * i, datatype=8, count=1)
                  for i, f in enumerate(msg.fields)]
    msg.is_bigendian, msg.point_step, msg.height, msg.width = True, 24, 2, 8
    msg.row_step = 8 * 24 + 5
    msg.data = np.frombuffer(b''.join(row_bytes), dtype=np.uint8)
    np.testing.assert_array_equal(cloud_points(msg), listed)


@pytest.mark.parametrize('change, words', [
    (lambda m: setattr(m, 'fields', m.fields[:2]), "no field 'z'"),
    (lambda m: setattr(m.fields[0], 'datatype', 2), "field 'x' has datatype 2"),
    (lambda m: setattr(m, 'data', m.data[:-1]), 'data bytes'),
    (lambda m: setattr(m.fields[1], 'offset', 10), "field 'y' at offset 10"),
    (lambda m: setattr(m, 'row_step', 12), 'row_step 12'),
])
def test_unreadable_point_cloud2_is_a_clear_error(change, words):
    msg = point_cloud2(0, ring_points(_true_ranges()))
    change(msg)
    with pytest.raises(CloudError, match='PointCloud2') as info:
        CloudConverter().convert(msg)
    assert words in str(info.value) and '\n' not in str(info.value)


def test_wrong_number_of_points_is_a_counted_drop_then_an_error():
    converter = CloudConverter()
    good = ring_points(_true_ranges())
    assert converter.readings(good[:15]) is None
    assert converter.readings(np.vstack([good, good[:1]])) is None
    assert converter.readings(good) is not None
    stats = converter.stats
    assert (stats.clouds, stats.wrong_size, stats.points, stats.readings) == (3, 2, 16, 8)
    assert stats.dropped()['cloud_wrong_size'] == 2
    with pytest.raises(CloudError, match=r'2 of 3 clouds .* wrong number of points '
                                         r'\(1 with 15 points, 1 with 16 points, 1 with 17'):
        stats.check('/RosAria/sonar', 16)
    converter.readings(good)
    converter.readings(good)
    converter.stats.check()                     # 2 of 5: a minority, counted only


def test_point_off_its_axis_by_more_than_the_tolerance_is_dropped():
    pts = ring_points(np.full(16, 2.0))

    def at(i: int, angle_deg: float) -> list[float]:
        s = PIONEER_16[i]
        a = s.yaw + math.radians(angle_deg)
        return [s.x + 2.0 * math.cos(a), s.y + 2.0 * math.sin(a), 0.0]

    pts[5] = at(5, 12.0)
    pts[2] = at(2, -8.0)
    converter = CloudConverter()
    result = converter.readings(pts)
    assert result.status[5] == OFF_AXIS and math.isnan(result.ranges[5])
    assert result.ranges[2] == pytest.approx(2.0)      # 8 deg: within 10
    assert math.degrees(result.off_axis[5]) == pytest.approx(12.0)
    assert converter.stats.off_axis == 1 and converter.stats.readings == 15
    assert math.degrees(converter.stats.worst_off_axis) == pytest.approx(12.0)
    # A wider tolerance keeps it, a narrower one drops the 8 deg point too.
    assert CloudConverter(tolerance=math.radians(15)).readings(pts).status[5] == 0
    assert CloudConverter(tolerance=math.radians(5)).readings(pts).status[2] == OFF_AXIS


@pytest.mark.parametrize('shift', [1, -1, 8])
def test_cloud_in_another_order_is_caught(shift):
    converter = CloudConverter()
    pts = ring_points(RNG.uniform(0.5, 4.0, 16))
    result = converter.readings(np.roll(pts, shift, axis=0))
    # Neighbours 0/15 and 7/8 face the same way: only they may pass.
    assert converter.stats.off_axis >= 14
    assert set(np.flatnonzero(result.status != OFF_AXIS)) <= {0, 7, 8, 15}
    with pytest.raises(CloudError, match='off their transducer.s axis'):
        converter.stats.check()


def test_non_finite_points_and_points_at_the_sensor():
    pts = ring_points(np.full(16, 1.0))
    pts[4] = [math.nan, 0.0, 0.0]
    pts[9] = [PIONEER_16[9].x, PIONEER_16[9].y, 0.0]       # range 0: no bearing to check
    converter = CloudConverter()
    result = converter.readings(pts)
    assert converter.stats.not_finite == 1 and math.isnan(result.ranges[4])
    assert result.ranges[9] == pytest.approx(0.0) and result.status[9] == 0


def test_custom_ring():
    ring = ring_from_lists([0.1, 0.0, -0.1], [0.0, 0.1, 0.0], [0.0, math.pi / 2, math.pi])
    converter = CloudConverter(ring)
    pts = ring_points(np.array([1.0, 2.0, 3.0]), ring)
    np.testing.assert_allclose(converter.readings(pts).ranges, [1.0, 2.0, 3.0])
    assert converter.readings(ring_points(np.ones(16))) is None


@pytest.mark.parametrize('kwargs, words', [
    ({'max_range': 0.0}, 'max range'), ({'min_range': 6.0}, 'min range'),
    ({'field_of_view': 0.0}, 'field of view'), ({'tolerance': 0.0}, 'tolerance'),
    ({'ring': ()}, 'no transducers'),
])
def test_bad_options(kwargs, words):
    with pytest.raises(ValueError, match=words):
        CloudConverter(**kwargs)


def test_detect_sonar_format():
    ranges = range_topic_names(16)
    cloud = {'/RosAria/sonar': 'sensor_msgs/PointCloud', '/RosAria/pose': 'nav_msgs/Odometry'}
    assert detect_sonar_format(cloud, cloud_topic='/RosAria/sonar',
                               range_topics=ranges) == 'pointcloud'
    both = dict(cloud, **{'/sonar_3': 'sensor_msgs/msg/Range'})
    assert detect_sonar_format(both, cloud_topic='/RosAria/sonar',
                               range_topics=ranges) == 'range'
    assert detect_sonar_format(both, cloud_topic='/RosAria/sonar', range_topics=ranges,
                               requested='pointcloud') == 'pointcloud'
    with pytest.raises(CloudError, match='use --cloud-topic'):
        detect_sonar_format(cloud, cloud_topic='/sonar', range_topics=ranges)
    with pytest.raises(CloudError, match='has type nav_msgs/msg/Odometry'):
        detect_sonar_format(cloud, cloud_topic='/RosAria/pose', range_topics=ranges)
    with pytest.raises(CloudError, match='--sonar-format'):
        detect_sonar_format(cloud, cloud_topic='/RosAria/sonar', range_topics=ranges,
                            requested='laser')


@pytest.mark.parametrize('cloud2, padded', [(False, False), (True, False), (True, True)])
def test_ros1_bag_ranges_per_transducer(tmp_path, cloud2, padded):
    log = write_rosaria_bag(tmp_path / 'log.bag', cloud2=cloud2, padded=padded)
    topic = '/RosAria/sonar_pointcloud2' if cloud2 else '/RosAria/sonar'
    topics = range_topic_names(16)
    # Every value out, repeats included (the default refresh skips most repeats).
    with read_sonar_log(log.path, range_topics=topics, odom_topic='/RosAria/pose',
                        cloud_topic=topic, converter=CloudConverter(repeats='apply')) as sonar:
        assert sonar.sonar_format == 'pointcloud'
        messages = list(sonar.messages)
    got = np.full_like(log.ranges, np.nan)
    stamps = {s: k for k, s in enumerate(log.stamps_ns)}
    poses = []
    for name, log_ns, msg in messages:
        if name == '/RosAria/pose':
            p = msg.pose.pose.position
            poses.append((p.x, p.y))
            continue
        k = stamps[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec]
        assert log_ns == log.stamps_ns[k] + 1_000_000      # the cloud's log time
        got[k, topics.index(name)] = msg.range
    np.testing.assert_allclose(got, log.ranges, atol=1e-5)   # nan and inf where expected
    assert np.isinf(log.ranges).sum() > 10 and np.isfinite(log.ranges).sum() > 100
    np.testing.assert_allclose(poses, [p[:2] for p in log.poses])
    stats = sonar.converter.stats
    assert stats.clouds == len(log.stamps_ns) and stats.no_reading == 8 * stats.clouds


def test_expand_clouds_error_names_topic_and_time():
    bad = point_cloud2(0, ring_points(np.ones(16)))
    bad.fields = bad.fields[:1]
    msg = TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(
        _jazzy_cloud(ring_points(np.ones(16))), 'sensor_msgs/msg/PointCloud'),
        'sensor_msgs/msg/PointCloud')
    stream = [('/RosAria/sonar', 1_000_000_000, msg), ('/RosAria/sonar', 2_500_000_000, bad)]
    out = expand_clouds(iter(stream), 'RosAria/sonar', CloudConverter(), range_topic_names(16))
    with pytest.raises(CloudError, match=r'^/RosAria/sonar at t=2.500 s: PointCloud2 has no '):
        list(out)
