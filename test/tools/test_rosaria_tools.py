"""``dyngrid process`` and ``compare`` on RosAria ROS 1 logs: same maps as the converted bag."""

from __future__ import annotations

import json
from pathlib import Path

from dyngrid_ros.data_io.bagio import read_messages
from dyngrid_ros.tools.cli import main
import numpy as np
import pytest
from rosaria_bags import write_rosaria_bag


@pytest.fixture(scope='module')
def logs(tmp_path_factory):
    base = tmp_path_factory.mktemp('rosaria')
    cloud = write_rosaria_bag(base / 'pioneer.bag', duration=5.0)
    cloud2 = write_rosaria_bag(base / 'pioneer2.bag', duration=5.0, cloud2=True)
    return cloud, cloud2


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _maps(bag: Path) -> list[tuple[int, int, float, float, np.ndarray]]:
    with read_messages(bag, {'/local_map': 'nav_msgs/msg/OccupancyGrid'}) as messages:
        return [(log_ns, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                 msg.info.origin.position.x, msg.info.origin.position.y,
                 np.asarray(msg.data).copy()) for _, log_ns, msg in messages]


@pytest.mark.parametrize('rule', ['differential', 'histogramic'])
def test_process_ros1_bag_equals_process_of_its_conversion(logs, tmp_path, capsys, rule):
    log = logs[0]
    status, out, err = _run(capsys, 'process', str(log.path), '--rule', rule, '--out',
                            str(tmp_path / 'direct'))
    assert status == 0, err
    assert 'RosAria' in out and '50 clouds' in out and 'no_reading 400' in out
    status, _, err = _run(capsys, 'convert', str(log.path), '--out', str(tmp_path / 'ros2'))
    assert status == 0, err
    status, _, err = _run(capsys, 'process', str(tmp_path / 'ros2'), '--rule', rule, '--out',
                          str(tmp_path / 'converted'))
    assert status == 0, err
    direct, converted = _maps(tmp_path / 'direct'), _maps(tmp_path / 'converted')
    assert len(direct) == len(converted) == 49
    for a, b in zip(direct, converted):
        assert a[:4] == b[:4]
        np.testing.assert_array_equal(a[4], b[4])
    assert (direct[-1][4] >= 65).sum() > 20


def test_point_cloud2_topic_gives_the_same_maps(logs, tmp_path, capsys):
    status, _, err = _run(capsys, 'process', str(logs[0].path), '--out', str(tmp_path / 'a'))
    assert status == 0, err
    status, _, err = _run(capsys, 'process', str(logs[1].path), '--out', str(tmp_path / 'b'),
                          '--sonar-topic', '/RosAria/sonar_pointcloud2',
                          '--sonar-format', 'pointcloud', '--odom-topic', '/RosAria/pose')
    assert status == 0, err
    a, b = _maps(tmp_path / 'a'), _maps(tmp_path / 'b')
    assert len(a) == len(b) and all(np.array_equal(x[4], y[4]) for x, y in zip(a, b))


def test_metrics_without_ground_truth(logs, tmp_path, capsys):
    metrics = tmp_path / 'm.json'
    status, out, err = _run(capsys, 'process', str(logs[0].path), '--out',
                            str(tmp_path / 'out'), '--metrics', str(metrics))
    assert status == 0, err
    data = json.loads(metrics.read_text())
    path = data['path']
    assert path['frames'] == 49 and path['footprint_cells'] > 49 * 20
    assert path['footprint_occupied_fraction'] == 0.0
    assert 0.0 < path['occupied_fraction_of_known'] < 0.5
    assert data['rule'] == 'differential' and data['clouds']['clouds'] == 50
    assert 'no ground truth; footprint occupied 0.000' in out


@pytest.mark.parametrize('argv, words', [
    (['--sonar-format', 'range'], 'none of the 16 sonar topics'),
    (['--sonar-topic', '/nothing'], 'no sonar'),
    (['--odom-topic', '/odom'], 'no odometry'),
    (['--max-range', '0'], 'max range'),
])
def test_process_errors_are_one_line(logs, tmp_path, capsys, argv, words):
    status, out, err = _run(capsys, 'process', str(logs[0].path), '--out',
                            str(tmp_path / 'out'), *argv)
    assert status in (1, 2) and out == ''
    assert err.count('\n') == 1 and words in err, err
    assert not (tmp_path / 'out').exists()


def test_wrong_cloud_size_everywhere_is_an_error_not_an_empty_map(tmp_path, capsys):
    log = write_rosaria_bag(tmp_path / 'p.bag', duration=2.0, tamper=lambda k, pts: pts[:8])
    status, out, err = _run(capsys, 'process', str(log.path), '--out', str(tmp_path / 'out'))
    assert status == 1 and 'wrong number of points' in err and err.count('\n') == 1
    assert not (tmp_path / 'out').exists()


def test_compare_without_ground_truth_scores_the_path(logs, capsys):
    status, out, err = _run(capsys, 'compare', str(logs[0].path), '--rules',
                            'differential,majority', '--json')
    assert status == 0, err
    data = json.loads(out)
    assert list(data['rules']) == ['differential', 'majority']
    for m in data['rules'].values():
        assert m['path']['footprint_occupied_fraction'] == 0.0
        assert m['path']['frames'] == 49
