"""The node reads a RosAria sonar cloud (``sonar_cloud_topic``) and maps as the replay does."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import Mapper
from dyngrid_ros.core.odometry import yaw_from_quaternion
from dyngrid_ros.data_io.bagio import read_messages, TYPESTORE
from dyngrid_ros.data_io.replay import MapFrame, replay, TopicPlan
from dyngrid_ros.data_io.rosaria import range_topic_names
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
import numpy as np
from processes import play_into_node
import pytest
from rosaria_bags import BUMPER, BUMPER_TOPIC, write_rosaria_bag

pytestmark = [pytest.mark.ros]

CLOUD_PARAMS = {'sonar_cloud_topic': '/RosAria/sonar', 'odom_topic': '/RosAria/pose'}


def _rclpy_messages(bag: Path) -> list[tuple[str, Any]]:
    """Read the bag's messages as rclpy messages (through CDR, as DDS delivers them)."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud, PointCloud2
    classes = {'nav_msgs/msg/Odometry': Odometry, 'sensor_msgs/msg/PointCloud': PointCloud,
               'sensor_msgs/msg/PointCloud2': PointCloud2}
    out = []
    with read_messages(bag) as messages:
        for topic, _, msg in messages:
            kind = msg.__msgtype__
            if kind in classes:
                out.append((topic, deserialize_message(
                    bytes(TYPESTORE.serialize_cdr(msg, kind)), classes[kind])))
    return out


def _offline_grid(bag: Path, cloud_topic: str = '/RosAria/sonar') -> np.ndarray:
    """Feed a mapper the readings rosaria makes of the bag, in order, without forgetting."""
    mapper = Mapper(MapperConfig())
    with read_sonar_log(bag, range_topics=range_topic_names(16), odom_topic='/RosAria/pose',
                        cloud_topic=cloud_topic) as log:
        for topic, _, msg in log.messages:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if topic == '/RosAria/pose':
                q = msg.pose.pose.orientation
                mapper.add_odometry(stamp, msg.pose.pose.position.x, msg.pose.pose.position.y,
                                    yaw_from_quaternion(q.x, q.y, q.z, q.w))
            else:
                mapper.add_range(stamp, int(topic.rsplit('_', 1)[1]), msg.range,
                                 field_of_view=msg.field_of_view, min_range=msg.min_range,
                                 max_range=msg.max_range)
    return mapper.occupancy().data.copy()


@pytest.mark.parametrize('cloud2', [False, True])
def test_node_maps_a_cloud_as_the_replay_does(context, tmp_path, cloud2):
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter

    log = write_rosaria_bag(tmp_path / 'log.bag', duration=3.0, cloud2=cloud2, padded=cloud2)
    topic = '/RosAria/sonar_pointcloud2' if cloud2 else '/RosAria/sonar'
    params = dict(CLOUD_PARAMS, sonar_cloud_topic=topic,
                  sonar_cloud_type='PointCloud2' if cloud2 else 'PointCloud')
    node = MapperNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    try:
        assert node.count_subscribers(topic) == 1
        assert node.count_subscribers('sonar_0') == 0
        for name, msg in _rclpy_messages(log.path):
            (node.on_odometry if name == '/RosAria/pose' else node.on_cloud)(msg)
        live = node.mapper.occupancy().data
        np.testing.assert_array_equal(live, _offline_grid(log.path, topic))
        assert (live >= 65).sum() > 10
        counts = node.mapper.counts
        status = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
        repeats = int(status['cloud.repeat'])               # skipped by the default refresh
        assert repeats > 0
        assert counts['echo'] + counts['no_echo'] + repeats == 8 * len(log.stamps_ns)
        assert status['cloud.clouds'] == str(len(log.stamps_ns))
        assert status['cloud.no_reading'] == str(8 * len(log.stamps_ns))
        assert node.diagnostics().status[1].name.endswith(f'{topic}[0]')
    finally:
        node.destroy_node()


def test_bad_clouds_are_counted_and_survived(context, tmp_path):
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    log = write_rosaria_bag(tmp_path / 'log.bag', duration=1.0,
                            tamper=lambda k, pts: pts[:15] if k == 4 else None)
    node = MapperNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in CLOUD_PARAMS.items()])
    try:
        for name, msg in _rclpy_messages(log.path):
            (node.on_odometry if name == '/RosAria/pose' else node.on_cloud)(msg)
        broken = PointCloud2(width=16, height=1, point_step=12, row_step=192)
        node.on_cloud(broken)                           # no fields: unreadable
        status = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
        assert status['cloud.clouds'] == '10' and status['cloud.cloud_wrong_size'] == '1'
        assert status['cloud.unreadable'] == '1'
        assert (node.mapper.counts['echo'] + node.mapper.counts['no_echo']
                + int(status['cloud.repeat'])) == 9 * 8
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, words', [
    ('sonar_max_range', 0.0, 'sonar_max_range=0.0'),
    ('sonar_cloud_type', 'Laser', "sonar_cloud_type='Laser'"),
    ('sonar_cloud_tolerance', 0.0, 'sonar_cloud_tolerance=0.0'),
])
def test_bad_cloud_parameters(context, name, value, words):
    from dyngrid_ros.nodes.mapper import MapperNode, StartupError
    from geometry_msgs.msg import Point32
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud

    with pytest.raises(StartupError, match=words.replace('(', r'\(')):
        MapperNode(context=context, parameter_overrides=[Parameter(name, value=value)])
    node = MapperNode(context=context)
    try:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and words in result.reason
        assert node.set_parameters([Parameter('sonar_cloud_topic', value='/cloud')])[0].successful
        assert node.count_subscribers('/cloud') == 1 and node.count_subscribers('sonar_3') == 0
        # A cloud of points 4 m out along each transducer: echoes at 5 m, no echoes at 3 m.
        cloud = PointCloud(points=[Point32(x=s.x + 4.0 * math.cos(s.yaw),
                                           y=s.y + 4.0 * math.sin(s.yaw))
                                   for s in node.config.sensors])
        for max_range, kind in ((None, 'echo'), (3.0, 'no_echo')):
            if max_range is not None:
                assert node.set_parameters([Parameter('sonar_max_range',
                                                      value=max_range)])[0].successful
            before = node.mapper.counts[kind]
            cloud.header.stamp.sec += 1
            odometry = Odometry()
            odometry.header.stamp = cloud.header.stamp
            node.on_odometry(odometry)
            node.on_cloud(cloud)
            assert node.mapper.counts[kind] == before + len(node.config.sensors), kind
        assert node.set_parameters([Parameter('sonar_cloud_topic', value='')])[0].successful
        assert node.count_subscribers('sonar_3') == 1
    finally:
        node.destroy_node()


@pytest.mark.slow
@pytest.mark.parametrize('mode', ['cloud', 'to_range'])
def test_play_a_ros1_log_into_the_node(ros_env, tmp_path, mode):
    """
    ``dyngrid play`` a RosAria ROS 1 log into the node; the map is the offline one.

    ``cloud``: the node reads ``/RosAria/sonar`` (``sonar_cloud_topic``);
    ``to_range``: the player turns the cloud into Range topics (``--to-range``)
    for a node in its default configuration.
    """
    # The cloud is logged 30 ms after the odometry of its stamp. (RosAria publishes
    # them within a millisecond; then DDS, which keeps no order across topics,
    # sometimes delivers the cloud first, and the mapper applies it with the
    # previous pose: 93-98 % of the cells agreed in trials.)
    # A real log also carries the driver's own messages: they are skipped, the rest plays.
    log = write_rosaria_bag(tmp_path / 'pioneer.bag', duration=8.0, cloud_delay_ns=30_000_000,
                            bumpers=True)
    node_args = [a for k, v in CLOUD_PARAMS.items() for a in ('-p', f'{k}:={v}')]
    live, printed = play_into_node(
        log.path, ros_env, tmp_path / 'node.log',
        node_args=[] if mode == 'to_range' else node_args,
        play_args=['--rate', '2', '--wait', '10'] + (['--to-range'] if mode == 'to_range' else []))

    if mode == 'cloud':
        assert 'skipping 1 of 4 topics' in printed and f'{BUMPER_TOPIC} ({BUMPER})' in printed
    config = MapperConfig.from_parameters({'odom_topic': '/RosAria/pose'})
    plan = TopicPlan.from_config(config, truth=None, cloud='/RosAria/sonar')
    offline = [f for f in replay(log.path, config, plan=plan) if isinstance(f, MapFrame)]
    assert len(live) >= len(offline) - 5, (len(live), len(offline))
    last, want = live[-1], offline[-1].grid
    assert (last.info.origin.position.x, last.info.origin.position.y) == \
        pytest.approx((want.origin_x, want.origin_y))
    data = np.asarray(last.data, dtype=np.int8)
    same = np.mean(data == want.data)
    print(f'{mode}: {same:.2%} of the cells agree with the offline map')
    assert same >= 0.95, f'only {same:.1%} of the cells agree'
    assert (data >= 65).sum() > 10 and math.isfinite(same)
