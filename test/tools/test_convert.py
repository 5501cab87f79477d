"""``dyngrid convert``: RosAria ROS 1 logs to the node's rosbag2, round trip and same maps."""

from __future__ import annotations

import math
from pathlib import Path

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.ring import PIONEER_FOV
from dyngrid_ros.data_io.bagio import bag_info, read_messages
from dyngrid_ros.data_io.replay import MapFrame, replay, replay_messages, TopicPlan
from dyngrid_ros.data_io.rosaria import range_topic_names
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.convert import convert
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosaria_bags import ROOM, write_rosaria_bag

SONARS = range_topic_names(16)


@pytest.fixture(scope='module')
def ros1_log(tmp_path_factory):
    return write_rosaria_bag(tmp_path_factory.mktemp('ros1') / 'pioneer.bag', duration=6.0)


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _messages(bag: Path) -> list[tuple[str, int, object]]:
    with read_messages(bag) as messages:
        return list(messages)


def test_round_trip(ros1_log, tmp_path):
    out = tmp_path / 'converted'
    summary = convert(ros1_log.path, out, repeats='apply')   # every value, repeats included
    info = bag_info(out)
    assert {t: v['type'] for t, v in info['topics'].items()} == dict(
        dict.fromkeys(SONARS, 'sensor_msgs/msg/Range'), **{'/odom': 'nav_msgs/msg/Odometry'})
    n = len(ros1_log.stamps_ns)
    assert summary['messages']['/odom'] == n
    assert [summary['messages'][t] for t in SONARS] == [n] * 8 + [0] * 8   # no rear array
    assert summary['clouds']['no_reading'] == 8 * n
    got = np.full_like(ros1_log.ranges, np.nan)
    index = {s: k for k, s in enumerate(ros1_log.stamps_ns)}
    poses = []
    for topic, log_ns, msg in _messages(out):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        k = index[stamp]
        if topic == '/odom':
            assert log_ns == stamp
            q = msg.pose.pose.orientation
            poses.append((msg.pose.pose.position.x, msg.pose.pose.position.y,
                          2 * math.atan2(q.z, q.w)))
            continue
        assert log_ns == stamp + 1_000_000
        assert msg.field_of_view == pytest.approx(PIONEER_FOV)
        assert (msg.min_range, msg.max_range) == (np.float32(0.1), 5.0)
        got[k, SONARS.index(topic)] = msg.range
    np.testing.assert_allclose(got, ros1_log.ranges, atol=1e-5)
    np.testing.assert_allclose(poses, ros1_log.poses, atol=1e-9)
    assert poses[0][:2] == pytest.approx((2.0, -1.0))              # not at the origin


def test_output_reads_with_the_independent_mcap_reader(ros1_log, tmp_path):
    out = tmp_path / 'converted'
    convert(ros1_log.path, out)
    [storage] = list(out.glob('*.mcap'))
    seen = {}
    with open(storage, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, decoded)
    assert seen['/sonar_3'].range == math.inf or seen['/sonar_3'].range < 5.0
    assert seen['/odom'].pose.pose.position.x == pytest.approx(2.0)
    assert len(seen) == 9


def _grids(frames) -> list[tuple]:
    return [(f.stamp_ns, f.header_ns, f.grid.origin_x, f.grid.origin_y, f.grid.data.copy())
            for f in frames if isinstance(f, MapFrame)]


@pytest.mark.parametrize('rule', ['differential', 'majority'])
def test_ros1_bag_and_its_conversion_give_the_same_grids(ros1_log, tmp_path, rule):
    out = tmp_path / 'converted'
    convert(ros1_log.path, out)
    config = MapperConfig.from_parameters({'rule': rule})
    direct = MapperConfig.from_parameters({'rule': rule, 'odom_topic': '/RosAria/pose'})
    with read_sonar_log(ros1_log.path, range_topics=SONARS, odom_topic='/RosAria/pose') as log:
        plan = TopicPlan.from_config(direct, truth=None)
        from_ros1 = _grids(replay_messages(log.messages, direct, plan=plan))
    from_ros2 = _grids(replay(out, config, plan=TopicPlan.from_config(config, truth=None)))
    assert len(from_ros1) == len(from_ros2) == 59
    for a, b in zip(from_ros1, from_ros2):
        assert a[:4] == b[:4]
        np.testing.assert_array_equal(a[4], b[4])
    # The map shows the room: occupied cells on or near its walls (the axis
    # range of an oblique wall puts part of the arc off it), free cells inside.
    _, _, x0, y0, final = from_ros1[-1]
    rows, cols = np.divmod(np.flatnonzero(final >= 65), 200)
    x, y = x0 + (cols + 0.5) * 0.05, y0 + (rows + 0.5) * 0.05
    wall = np.minimum.reduce([abs(x - ROOM[0]), abs(y - ROOM[1]), abs(x - ROOM[2]),
                              abs(y - ROOM[3])])
    assert x.size > 20 and np.median(wall) < 0.2 and np.quantile(wall, 0.9) < 0.5
    assert (final <= 35).sum() > 500


def test_point_cloud2_input_converts_to_the_same_bag(tmp_path):
    one = write_rosaria_bag(tmp_path / 'a.bag')
    two = write_rosaria_bag(tmp_path / 'b.bag', cloud2=True, padded=True)
    convert(one.path, tmp_path / 'one')
    convert(two.path, tmp_path / 'two', sonar_topic='/RosAria/sonar_pointcloud2')
    a, b = _messages(tmp_path / 'one'), _messages(tmp_path / 'two')
    assert len(a) == len(b)
    for (ta, la, ma), (tb, lb, mb) in zip(a, b):
        assert (ta, la) == (tb, lb)
        if ta != '/odom':
            assert ma.range == mb.range


def test_converting_the_output_again_as_range_input_changes_nothing(ros1_log, tmp_path):
    convert(ros1_log.path, tmp_path / 'once')
    summary = convert(tmp_path / 'once', tmp_path / 'twice', odom_topic='/odom')
    assert summary['sonar_format'] == 'range' and summary['clouds'] is None
    a, b = _messages(tmp_path / 'once'), _messages(tmp_path / 'twice')
    assert [(t, n, getattr(m, 'range', None)) for t, n, m in a] == \
        [(t, n, getattr(m, 'range', None)) for t, n, m in b]


def test_cli_summary_and_counted_drops(tmp_path, capsys):
    def tamper(k, pts):
        if k == 3:
            return pts[:12]                       # a cloud with a missing point
        if k == 5:
            s = math.radians(25.0)                # point 2 rotated 25 deg about its sensor
            x, y = pts[2, 0] - 0.148, pts[2, 1] - 0.078
            pts[2, :2] = (0.148 + x * math.cos(s) - y * math.sin(s),
                          0.078 + x * math.sin(s) + y * math.cos(s))
        return None

    log = write_rosaria_bag(tmp_path / 'log.bag', tamper=tamper)
    status, out, err = _run(capsys, 'convert', str(log.path), '--out', str(tmp_path / 'out'),
                            '--cloud-repeats', 'apply')
    assert status == 0, err
    assert out.count('\n') == 1
    assert '40 clouds -> 311 readings' in out
    assert 'cloud_wrong_size 1' in out and 'off_axis 1' in out and 'no_reading 312' in out
    counts = bag_info(tmp_path / 'out')['topics']
    assert counts['/sonar_2']['count'] == 38 and counts['/sonar_0']['count'] == 39


def test_cli_fov_and_max_range_options(ros1_log, tmp_path, capsys):
    status, out, err = _run(capsys, 'convert', str(ros1_log.path), '--out',
                            str(tmp_path / 'out'), '--fov', '0.2618', '--max-range', '4.0',
                            '--cloud-repeats', 'apply')
    assert status == 0, err
    fovs, ranges = set(), []
    for topic, _, msg in _messages(tmp_path / 'out'):
        if topic != '/odom':
            fovs.add(msg.field_of_view)
            ranges.append(msg.range)
    assert fovs == {float(np.float32(0.2618))}
    ranges = np.array(ranges)
    assert ranges[np.isfinite(ranges)].max() < 4.0
    assert np.isinf(ranges).sum() > (np.isinf(ros1_log.ranges)).sum()


def _all_wrong(k, pts):
    return pts[:8]


@pytest.mark.parametrize('make, argv, words', [
    (None, ['--sonar-topic', '/sonar'], 'no sonar: neither Range topics'),
    (None, ['--odom-topic', '/pose'], 'no odometry topic /pose'),
    (None, ['--sonar-topic', '/RosAria/pose'], 'has type nav_msgs/msg/Odometry'),
    (None, ['--sonar-format', 'range'], 'none of the 16 Range topics'),
    (_all_wrong, [], '40 of 40 clouds on /RosAria/sonar have the wrong number of points '
                     '(40 with 8 points); the ring has 16 transducers'),
    ('rotated', [], 'off their transducer'),
    ('missing', [], 'bag not found'),
    ('exists', [], 'exists already'),
])
def test_cli_errors_are_one_line_and_leave_nothing(tmp_path, capsys, make, argv, words):
    bag = tmp_path / 'log.bag'
    if make == 'rotated':
        write_rosaria_bag(bag, rear=True, tamper=lambda k, pts: np.roll(pts, 2, axis=0))
    elif make != 'missing':
        write_rosaria_bag(bag, tamper=None if make == 'exists' else make)
    out = tmp_path / 'out'
    if make == 'exists':
        out.mkdir()
    status, stdout, err = _run(capsys, 'convert', str(bag), '--out', str(out), *argv)
    assert status == 1 and stdout == ''
    assert err.startswith('dyngrid convert: error: ') and err.count('\n') == 1
    assert words in err
    left = ['log.bag'] * (make != 'missing') + ['out'] * (make == 'exists')
    assert sorted(p.name for p in tmp_path.iterdir()) == left


@pytest.mark.parametrize('argv, words', [
    (['--max-range', '-1'], 'max range -1'),
    (['--tolerance', '0'], 'tolerance'),
    (['--param', 'sensor_x=[1.0]'], 'sensor_x'),
])
def test_cli_bad_options(ros1_log, tmp_path, capsys, argv, words):
    status, _, err = _run(capsys, 'convert', str(ros1_log.path), '--out',
                          str(tmp_path / 'out'), *argv)
    assert status == 2 and words in err and err.count('\n') == 1
    assert not (tmp_path / 'out').exists()
