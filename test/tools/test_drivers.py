"""Logs as real robots and drivers make them: clocks set apart, several robots in one log."""

from __future__ import annotations

import random

from driver_bags import local_maps, merge_bags, rewrite_bag, shift_header
from dyngrid_ros.core.clock import ClockOffset, OFFSET_MIN, SETTLE_COUNT
from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.data_io.bagio import BagError
from dyngrid_ros.data_io.rosaria import CloudOptions
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.process import process
import pytest
from scene_bags import scene_bag

SEC = 1_000_000_000


@pytest.fixture(scope='module')
def static(tmp_path_factory):
    return scene_bag(tmp_path_factory, 'static')


@pytest.fixture(scope='module')
def original(static, tmp_path_factory):
    out = tmp_path_factory.mktemp('original') / 'maps'
    summary = process(static, MapperConfig(), out)
    return summary, local_maps(out)


def _shifted(msg, offset_ns):
    return shift_header(msg, offset_ns) if hasattr(msg, 'header') else msg


def test_a_steady_offset_of_every_header_gives_the_same_maps(static, original, tmp_path):
    ahead = rewrite_bag(static, tmp_path / 'ahead',
                        lambda t, ns, m: [(t, ns, _shifted(m, 600 * SEC))])
    summary = process(ahead, MapperConfig(), tmp_path / 'maps')
    assert local_maps(tmp_path / 'maps') == original[1]
    assert summary['applied'] == original[0]['applied'] > 0
    assert 'odom_future' not in summary['counts']
    assert summary['clock_summary'].startswith(
        "clock: the header stamps of /odom are 600.000 s ahead of the bag's time")
    # On the receive time, as before: every odometry message is refused.
    refused = process(ahead, MapperConfig(), tmp_path / 'receive',
                      sonar=CloudOptions(clock='receive'))
    assert refused['applied'] == 0 and refused['counts']['odom_future'] > 0
    assert refused['clock_summary'] == ''


def test_the_offset_is_said_once_in_one_line(static, tmp_path, capsys):
    behind = rewrite_bag(static, tmp_path / 'behind',
                         lambda t, ns, m: [(t, ns, _shifted(m, -1335 * SEC))])
    capsys.readouterr()
    assert main(['process', str(behind), '--out', str(tmp_path / 'maps')]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith('clock:')]
    assert len(lines) == 1
    assert '1335.000 s behind the bag' in lines[0] and '--clock receive' in lines[0]


def test_random_jumps_are_refused_as_before(static, tmp_path):
    rng = random.Random(3)

    def jumps(topic, log_ns, msg):
        if topic == '/odom' and rng.random() < 0.2:
            msg = shift_header(msg, rng.choice((1, -1)) * rng.randint(20, 2000) * SEC)
        return [(topic, log_ns, msg)]
    jumpy = rewrite_bag(static, tmp_path / 'jumpy', jumps)
    auto = process(jumpy, MapperConfig(), tmp_path / 'auto')
    receive = process(jumpy, MapperConfig(), tmp_path / 'receive',
                      sonar=CloudOptions(clock='receive'))
    assert auto['counts']['odom_future'] == receive['counts']['odom_future'] > 0
    assert auto['counts'] == receive['counts']
    assert local_maps(tmp_path / 'auto') == local_maps(tmp_path / 'receive')
    assert auto['clock_summary'] == ''


def test_a_drifting_clock_is_refused_as_before(static, tmp_path):
    first = []

    def drift(topic, log_ns, msg):
        if hasattr(msg, 'header'):
            first.append(first[0] if first else log_ns)
            msg = shift_header(msg, log_ns - first[0])         # 1 s more every second
        return [(topic, log_ns, msg)]
    drifting = rewrite_bag(static, tmp_path / 'drifting', drift)
    auto = process(drifting, MapperConfig(), tmp_path / 'auto')
    receive = process(drifting, MapperConfig(), tmp_path / 'receive',
                      sonar=CloudOptions(clock='receive'))
    assert auto['counts'] == receive['counts'] and auto['counts']['odom_future'] > 0
    assert auto['clock_summary'] == ''


def test_clock_offset_settles_only_on_agreeing_stamps():
    clock = ClockOffset()
    for k in range(SETTLE_COUNT - 1):
        assert not clock.observe(100.0 + k, 40.0 + k)
        assert clock.clock(40.0 + k) == 40.0 + k            # not settled: the receive time
    assert clock.observe(100.0 + SETTLE_COUNT, 40.0 + SETTLE_COUNT)
    assert clock.offset == 60.0 and clock.clock(50.0) == 110.0
    jumpy = ClockOffset()
    for k in range(4 * SETTLE_COUNT):
        jumpy.observe(k + (500.0 if k % 3 == 0 else 0.0), k)
    assert not jumpy.settled and jumpy.offset == 0.0
    small = ClockOffset()
    for k in range(SETTLE_COUNT):
        small.observe(k + 0.5 * OFFSET_MIN, k)
    assert small.settled and small.offset == 0.0 and small.describe() == ''
    assert ClockOffset('header').clock(5.0) is None
    assert ClockOffset('receive').clock(5.0) == 5.0


def _two_robots(static, path):
    return rewrite_bag(static, path, lambda t, ns, m: [
        (f'/PIONIER1{t}', ns, m), (f'/PIONIER4{t}', ns, _shifted(m, 0))])


def test_a_log_of_two_robots_maps_each_by_its_namespace(static, original, tmp_path, capsys):
    both = _two_robots(static, tmp_path / 'both')
    with pytest.raises(BagError, match=r'holds 2 robots \(namespaces /PIONIER1, /PIONIER4\): '
                                       r'choose one with --namespace'):
        process(both, MapperConfig(), tmp_path / 'none')
    for ns in ('/PIONIER1', 'PIONIER4'):
        process(both, MapperConfig(), tmp_path / ns.strip('/'),
                sonar=CloudOptions(namespace=ns))
        assert local_maps(tmp_path / ns.strip('/')) == original[1]
    capsys.readouterr()
    assert main(['process', str(both), '--out', str(tmp_path / 'cli')]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '--namespace /PIONIER1' in err


def test_one_namespaced_robot_names_the_option(static, tmp_path):
    one = rewrite_bag(static, tmp_path / 'one', lambda t, ns, m: [(f'/robot{t}', ns, m)])
    with pytest.raises(BagError, match='the bag has a robot under /robot: use --namespace '
                                       '/robot'):
        process(one, MapperConfig(), tmp_path / 'none')


def test_one_range_topic_told_apart_by_frame_id_gives_the_same_maps(
        static, original, tmp_path, capsys, caplog):
    frames = [f'sonar_{i}_link' for i in range(16)]

    def one_topic(topic, log_ns, msg):
        if not topic.startswith('/sonar_'):
            return [(topic, log_ns, msg)]
        msg.header.frame_id = frames[int(topic.rsplit('_', 1)[1])]
        out = [('/sonars', log_ns, msg)]
        if topic == '/sonar_3':                 # another sensor on the same topic
            other = type(msg)(**{**msg.__dict__, 'header': type(msg.header)(
                stamp=msg.header.stamp, frame_id='bumper_link')})
            out.append(('/sonars', log_ns, other))
        return out
    merged = rewrite_bag(static, tmp_path / 'merged', one_topic,
                         types={'/sonars': 'sensor_msgs/msg/Range'})
    capsys.readouterr()
    assert main(['process', str(merged), '--sonar-topics', '/sonars', '--sonar-frames', *frames,
                 '--out', str(tmp_path / 'maps')]) == 0
    out = capsys.readouterr().out
    assert local_maps(tmp_path / 'maps') == original[1]
    unknown = [ln for ln in out.splitlines() if 'not in --sonar-frames' in ln]
    assert len(unknown) == 1 and int(unknown[0].split()[0]) > 0
    assert sum("frame 'bumper_link'" in r.getMessage() for r in caplog.records) == 1
    assert main(['process', str(merged), '--sonar-topics', '/sonars', '--sonar-frames',
                 *frames[:3], '--out', str(tmp_path / 'few')]) == 2
    assert 'sonar_frames has 3 frame ids (3 distinct): expected 16' in capsys.readouterr().err


def test_a_log_of_two_pioneers_one_clock_set_apart_maps_both(tmp_path, capsys):
    from rosaria_bags import write_rosaria_bag

    one = write_rosaria_bag(tmp_path / 'one.bag', duration=6.0)
    four = write_rosaria_bag(tmp_path / 'four.bag', duration=6.0, start=(3.0, 0.0, 1.0),
                             t0_ns=1_700_000_000_000_000_000 + 250_000_000)
    lab = merge_bags([
        (one.path, lambda t, ns, m: [(f'/PIONIER1{t}', ns, _shifted(m, 1335 * SEC))]),
        (four.path, lambda t, ns, m: [(f'/PIONIER4{t}', ns, m)])], tmp_path / 'lab1')
    capsys.readouterr()
    assert main(['process', str(lab), '--out', str(tmp_path / 'none')]) == 1
    assert 'choose one with --namespace' in capsys.readouterr().err
    for robot, ahead in (('/PIONIER1', True), ('/PIONIER4', False)):
        summary = process(lab, MapperConfig(), tmp_path / robot.strip('/'),
                          sonar=CloudOptions(namespace=robot))
        fresh = summary['applied'] + sum(summary['dropped'].values())
        assert summary['applied'] >= 0.95 * fresh > 0
        assert ('1335.000 s ahead' in summary['clock_summary']) == ahead
        assert summary['cloud_summary'].startswith(f'RosAria clouds on {robot}/RosAria/sonar')


def test_convert_takes_one_robot_of_a_log_by_its_namespace(tmp_path, capsys):
    from rosaria_bags import write_rosaria_bag

    one = write_rosaria_bag(tmp_path / 'one.bag', duration=2.0)
    lab = merge_bags([(one.path, lambda t, ns, m: [(f'/PIONIER1{t}', ns, m),
                                                   (f'/PIONIER4{t}', ns, m)])], tmp_path / 'lab')
    capsys.readouterr()
    assert main(['convert', str(lab), '--out', str(tmp_path / 'none')]) == 1
    err = capsys.readouterr().err
    assert 'holds 2 robots (namespaces /PIONIER1, /PIONIER4)' in err and len(err.splitlines()) == 1
    assert main(['convert', str(lab), '--namespace', 'PIONIER4',
                 '--out', str(tmp_path / 'p4')]) == 0
    assert main(['convert', str(one.path), '--out', str(tmp_path / 'plain')]) == 0
    with_ns = local_ranges(tmp_path / 'p4')
    assert with_ns == local_ranges(tmp_path / 'plain') and with_ns


def local_ranges(bag):
    from dyngrid_ros.data_io.bagio import read_messages
    with read_messages(bag) as messages:
        return [(t, ns, getattr(m, 'range', None)) for t, ns, m in messages]


P2OS = 'p2os_msgs/msg/SonarArray'


def _write_p2os_bag(cloud_log, path, *, empty_every: int = 0):
    """Write the RosAria log's ring as p2os publishes it: SonarArray on /sonar, odometry /pose."""
    import numpy as np
    from dyngrid_ros.core.ring import PIONEER_16
    from dyngrid_ros.data_io.bagio import read_messages
    from rosaria_bags import ODOM, ROS1
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import get_typestore, get_types_from_msg, Stores

    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg('Header header\nint32 ranges_count\nfloat64[] ranges\n',
                                      P2OS))
    pos = np.array([(s.x, s.y) for s in PIONEER_16])
    with read_messages(cloud_log) as messages, Writer(path) as writer:
        sonar = writer.add_connection('/sonar', P2OS, typestore=store)
        odom = writer.add_connection('/pose', ODOM, typestore=ROS1)
        k = 0
        for topic, log_ns, msg in messages:
            if topic == '/RosAria/pose':
                stamp = msg.header.stamp
                header = ROS1.types['std_msgs/msg/Header'](seq=k, stamp=ROS1.types[
                    'builtin_interfaces/msg/Time'](sec=stamp.sec, nanosec=stamp.nanosec),
                    frame_id='odom')
                p = msg.pose.pose
                back = ROS1.types[ODOM](header=header, child_frame_id='base_link',
                                        pose=ROS1.types['geometry_msgs/msg/PoseWithCovariance'](
                                            pose=ROS1.types['geometry_msgs/msg/Pose'](
                                                position=ROS1.types['geometry_msgs/msg/Point'](
                                                    x=p.position.x, y=p.position.y, z=0.0),
                                                orientation=ROS1.types[
                                                    'geometry_msgs/msg/Quaternion'](
                                                    x=0.0, y=0.0, z=p.orientation.z,
                                                    w=p.orientation.w)),
                                            covariance=np.zeros(36)),
                                        twist=ROS1.types['geometry_msgs/msg/TwistWithCovariance'](
                                            twist=ROS1.types['geometry_msgs/msg/Twist'](
                                                linear=ROS1.types['geometry_msgs/msg/Vector3'](
                                                    x=0.0, y=0.0, z=0.0),
                                                angular=ROS1.types['geometry_msgs/msg/Vector3'](
                                                    x=0.0, y=0.0, z=0.0)),
                                            covariance=np.zeros(36)))
                writer.write(odom, log_ns, ROS1.serialize_ros1(back, ODOM))
            elif topic == '/RosAria/sonar':
                xy = np.array([(p.x, p.y) for p in msg.points])
                ranges = np.hypot(*(xy - pos).T)
                if empty_every and k % empty_every == 0:
                    ranges = np.zeros(0)
                stamp = msg.header.stamp
                header = store.types['std_msgs/msg/Header'](seq=k, stamp=store.types[
                    'builtin_interfaces/msg/Time'](sec=stamp.sec, nanosec=stamp.nanosec),
                    frame_id='base_link')
                array = store.types[P2OS](header=header, ranges_count=len(ranges),
                                          ranges=ranges)
                writer.write(sonar, log_ns, store.serialize_ros1(array, P2OS))
                k += 1
    return path


def test_p2os_sonar_array_gives_the_same_maps_as_the_cloud(tmp_path):
    from rosaria_bags import write_rosaria_bag

    log = write_rosaria_bag(tmp_path / 'rosaria.bag', duration=5.0, rear=True)
    p2os = _write_p2os_bag(log.path, tmp_path / 'p2os.bag')
    cloud = process(log.path, MapperConfig(), tmp_path / 'cloud',
                    sonar=CloudOptions(cloud_topic='/RosAria/sonar',
                                       odom_fallback='/RosAria/pose'))
    array = process(p2os, MapperConfig(), tmp_path / 'array',
                    sonar=CloudOptions(cloud_topic='/sonar', odom_fallback='/pose'))
    assert array['applied'] == cloud['applied'] > 0
    assert local_maps(tmp_path / 'array') == local_maps(tmp_path / 'cloud')


def test_an_empty_p2os_array_is_counted_and_said_once(tmp_path, capsys):
    from rosaria_bags import write_rosaria_bag

    log = write_rosaria_bag(tmp_path / 'rosaria.bag', duration=5.0, rear=True)
    p2os = _write_p2os_bag(log.path, tmp_path / 'p2os.bag', empty_every=5)
    capsys.readouterr()
    assert main(['process', str(p2os), '--cloud-topic', '/sonar', '--odom-topic', '/pose',
                 '--out', str(tmp_path / 'maps')]) == 0
    out = capsys.readouterr().out
    said = [ln for ln in out.splitlines() if 'empty arrays' in ln]
    assert len(said) == 1 and '10 empty arrays (the sonars switched off) left out' in said[0]


def test_play_takes_one_robot_of_a_log_by_its_namespace(tmp_path):
    import argparse
    from dyngrid_ros.tools.play import _robot_topics
    from rosaria_bags import write_rosaria_bag

    one = write_rosaria_bag(tmp_path / 'one.bag', duration=1.0)
    lab = merge_bags([(one.path, lambda t, ns, m: [(f'/PIONIER1{t}', ns, m),
                                                   (f'/PIONIER4{t}', ns, m)])], tmp_path / 'lab')

    def args(**given):
        values = {'bag': str(lab), 'namespace': '', 'to_range': True, 'topics': None,
                  'cloud_topic': '/RosAria/sonar', 'odom_topic': '/RosAria/pose'}
        return argparse.Namespace(**(values | given))
    with pytest.raises(BagError, match='holds 2 robots'):
        _robot_topics(args())
    chosen = _robot_topics(args(namespace='/PIONIER4'))[:2]
    assert chosen == ('/PIONIER4/RosAria/sonar', '/PIONIER4/RosAria/pose')
    topics = _robot_topics(args(namespace='PIONIER1', to_range=False))[2]
    assert topics and all(t.startswith('/PIONIER1/') for t in topics)


def test_compare_says_a_steady_offset_once(static, tmp_path, capsys):
    ahead = rewrite_bag(static, tmp_path / 'ahead',
                        lambda t, ns, m: [(t, ns, _shifted(m, 600 * SEC))])
    capsys.readouterr()
    assert main(['compare', str(ahead), '--rules', 'differential,majority']) == 0
    said = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith('clock:')]
    assert len(said) == 1 and '600.000 s ahead' in said[0]
