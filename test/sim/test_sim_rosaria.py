"""Simulated RosAria clouds (stale repeats) and the cloud path's repeat policies."""

from __future__ import annotations

import math

from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.ring import PIONEER_16
from dyngrid_ros.data_io.bagio import bag_info, OCCUPANCY_GRID, ODOMETRY, read_messages
from dyngrid_ros.data_io.rosaria import (cloud_converter_from_parameters, CloudConverter,
                                         range_topic_names, REPEAT, REPEAT_POLICIES)
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
from dyngrid_ros.sim.scenes import build_scene
from dyngrid_ros.sim.simulator import ROSARIA_CYCLE_NS, simulate, sonar_run, START_NS
from dyngrid_ros.tools import cli
import numpy as np
import pytest
from rosaria_bags import ring_points

DURATION = 12.0


@pytest.fixture(scope='module')
def rosaria_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('rosaria') / 'corridor'
    summary = simulate(path, 'corridor', duration=DURATION, seed=4, sonar_format='rosaria',
                       front_only=True)
    return path, summary


def _clouds(path) -> list[tuple[int, np.ndarray]]:
    with read_messages(path) as messages:
        return [(stamp, np.array([(p.x, p.y, p.z) for p in msg.points]))
                for topic, stamp, msg in messages if topic == '/RosAria/sonar']


def test_rosaria_bag_topics_and_rates(rosaria_bag):
    path, summary = rosaria_bag
    info = bag_info(path)
    types = {t: v['type'] for t, v in info['topics'].items()}
    assert types == {'/RosAria/sonar': 'sensor_msgs/msg/PointCloud',
                     '/RosAria/pose': ODOMETRY, '/ground_truth': OCCUPANCY_GRID}
    cycles = round(DURATION * 1e9 / ROSARIA_CYCLE_NS)
    assert info['topics']['/RosAria/sonar']['count'] == cycles
    assert info['topics']['/RosAria/pose']['count'] == cycles
    with read_messages(path) as messages:
        poses = [s for t, s, _ in messages if t == '/RosAria/pose']
    clouds = _clouds(path)
    assert [s for s, _ in clouds] == poses                   # the pose's stamp
    assert all(b - a == ROSARIA_CYCLE_NS for a, b in zip(poses, poses[1:]))
    # 16 points, the rear array (absent) at the origin.
    assert all(pts.shape == (16, 3) and not pts[8:].any() for _, pts in clouds)


def test_rosaria_clouds_repeat_the_last_reading(rosaria_bag):
    path, summary = rosaria_bag
    run = sonar_run(build_scene('corridor', DURATION), DURATION, seed=4,
                    ring=PIONEER_16[:8])
    converter = CloudConverter(repeats='apply')             # every value, repeats included
    for stamp, pts in _clouds(path):
        cycle = stamp - START_NS
        got = converter.readings(pts)
        for i in range(8):
            fired = run.times_ns[(run.sensors[:, 0] == i) & (run.times_ns <= cycle)]
            if not fired.size:
                assert not pts[i].any()                  # not fired yet: no reading
                continue
            last = run.ranges[run.times_ns == fired[-1], 0][0]
            want = np.float32(last) if np.isfinite(last) else last
            if np.isneginf(want):
                assert got.ranges[i] == pytest.approx(0.0, abs=1e-6)
            else:
                assert got.ranges[i] == pytest.approx(want, abs=2e-5)
    assert converter.stats.off_axis == 0 and converter.stats.not_finite == 0
    # A transducer refreshes every 0.32 s, the cloud comes every 0.1 s: most values repeat.
    assert 0.6 < summary['repeat_fraction'] < 0.85


def test_drop_keeps_exactly_the_fresh_readings(rosaria_bag):
    path, _ = rosaria_bag
    run = sonar_run(build_scene('corridor', DURATION), DURATION, seed=4,
                    ring=PIONEER_16[:8])
    converter = CloudConverter(repeats='drop')
    with read_sonar_log(path, range_topics=range_topic_names(16), odom_topic='/RosAria/pose',
                        converter=converter) as log:
        got = [(t, s, m.range) for t, s, m in log.messages if t.startswith('/sonar_')]
    for i in range(8):
        fresh = run.ranges[run.sensors[:, 0] == i, 0].astype(np.float32)
        fresh = np.where(np.isneginf(fresh), 0.0, fresh)
        # A fresh reading equal to the one before is a repeat too (no echo twice, say).
        kept = [r for k, r in enumerate(fresh) if k == 0 or r != fresh[k - 1]]
        mine = [r for t, _, r in got if t == f'/sonar_{i}']
        # The last readings may fall after the last cloud.
        assert np.allclose(mine, kept[:len(mine)], atol=2e-5) and len(kept) - len(mine) <= 1
    assert converter.stats.repeat > 2 * converter.stats.readings


def _cloud(ranges: list[float]) -> np.ndarray:
    full = np.full(16, np.nan)
    full[:len(ranges)] = ranges
    return ring_points(full).astype(np.float32)


def test_repeat_policies():
    sequence = [([1.0, 2.0], 0.0), ([1.0, 2.5], 0.1), ([1.0, 2.5], 0.2), ([1.0, math.inf], 0.7),
                ([1.0, math.inf], 1.2), ([1.0, math.inf], 1.3)]
    applied = {}
    for policy in REPEAT_POLICIES:
        converter = CloudConverter(repeats=policy, repeat_refresh=0.5)
        applied[policy] = []
        for ranges, t in sequence:
            result = converter.readings(_cloud(ranges), int(t * 1e9))
            applied[policy].append(list(result.usable()))
        counts = (converter.stats.readings, converter.stats.repeat)
        applied[policy].append(counts)
    # apply: every value; drop: only changes; refresh: a repeat once the value is 0.5 s old.
    assert applied['apply'][:-1] == [[0, 1]] * 6 and applied['apply'][-1] == (12, 0)
    assert applied['drop'][:-1] == [[0, 1], [1], [], [1], [], []]
    assert applied['drop'][-1] == (4, 8)
    assert applied['refresh'][:-1] == [[0, 1], [1], [], [0, 1], [0, 1], []]
    assert applied['refresh'][-1] == (7, 5)
    # A dropped repeat has its own status and no range.
    converter = CloudConverter(repeats='drop')
    converter.readings(_cloud([1.0]))
    again = converter.readings(_cloud([1.0]))
    assert again.status[0] == REPEAT and math.isnan(again.ranges[0])
    assert converter.stats.dropped() == {'no_reading': 30, 'repeat': 1}


def test_repeat_options_are_checked():
    with pytest.raises(ValueError, match="repeats 'keep' is not allowed: expected one of apply"):
        CloudConverter(repeats='keep')
    with pytest.raises(ValueError, match='repeat refresh 0.0 is not allowed'):
        CloudConverter(repeat_refresh=0.0)
    with pytest.raises(ParamError, match="sonar_cloud_repeats='keep' is not allowed"):
        cloud_converter_from_parameters({'sonar_cloud_repeats': 'keep'}, PIONEER_16)
    converter = cloud_converter_from_parameters(
        {'sonar_cloud_repeats': 'refresh', 'sonar_cloud_repeat_refresh': 2.0}, PIONEER_16)
    assert (converter.repeats, converter.repeat_refresh) == ('refresh', 2.0)


def test_cli_rosaria_and_repeat_options(tmp_path, capsys):
    out = tmp_path / 'bag'
    assert cli.main(['simulate', '--scene', 'arrive_leave', '--duration', '3', '--rosaria',
                     '--out', str(out)]) == 0
    line = capsys.readouterr().out
    assert line.startswith(f'wrote {out}: arrive_leave, 3 s, 30 sonar clouds (')
    assert '% of the values repeats), 30 odometry' in line
    clouds = _clouds(out)
    assert clouds[-1][1][8:].any()                       # the full ring by default
    for policy in REPEAT_POLICIES:
        assert cli.main(['convert', str(out), '--out', str(tmp_path / policy),
                         '--cloud-repeats', policy]) == 0
    counts = {p: sum(v['count'] for t, v in bag_info(tmp_path / p)['topics'].items()
                     if t.startswith('/sonar_')) for p in REPEAT_POLICIES}
    assert counts['apply'] == 30 * 16 - _unfired(clouds)
    assert counts['drop'] < counts['refresh'] < counts['apply']   # standing still: refresh
    capsys.readouterr()
    with pytest.raises(SystemExit):
        cli.main(['compare', str(out), '--cloud-repeats', 'keep'])
    assert "invalid choice: 'keep'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(['process', str(out), '--repeat-refresh', '-1', '--out', str(tmp_path / 'x')])
    assert 'expected seconds > 0' in capsys.readouterr().err


def _unfired(clouds: list[tuple[int, np.ndarray]]) -> int:
    return sum(int((np.abs(pts[:, :2]).sum(axis=1) == 0).sum()) for _, pts in clouds)
