"""
Live replay: ``dyngrid play --clock`` into the running node gives the offline map.

The node runs with ``use_sim_time:=true`` as its own process (the ``mapper``
console script), the player as another, on this test run's DDS domain (the
``ros_env`` fixture); this process records ``/local_map``.
"""

from __future__ import annotations


from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.data_io.replay import MapFrame, replay
import numpy as np
from processes import play_into_node
import pytest
from rosaria_bags import BUMPER, BUMPER_TOPIC, write_rosaria_bag
from scene_bags import scene_bag


def test_play_refuses_bad_bags_and_topics_in_one_line(capsys, tmp_path, tmp_path_factory):
    from dyngrid_ros.tools.cli import main
    bag = scene_bag(tmp_path_factory, 'static')
    capsys.readouterr()
    for argv, word in (([str(tmp_path / 'nope')], 'not found'),
                       ([str(bag), '--topics', '/sonar_0', '/nope'], '/nope'),
                       ([str(bag), '--rate', '0'], '--rate')):
        assert main(['play', *argv, '--wait', '0']) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('dyngrid play: error:') and word in err[0]


def test_play_skips_the_topics_whose_types_are_not_installed(capsys, tmp_path):
    # A RosAria ROS 1 log with the driver's own BumperState: no ROS 2 package has it.
    from dyngrid_ros.tools.cli import main
    bag = write_rosaria_bag(tmp_path / 'pioneer.bag', duration=0.5, bumpers=True).path
    capsys.readouterr()
    assert main(['play', str(bag), '--wait', '0', '--rate', '50']) == 0
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == [
        f'dyngrid play: skipping 1 of 4 topics, their message types are not installed here: '
        f'{BUMPER_TOPIC} ({BUMPER})']
    assert 'published 15 messages on 3 topics' in out       # 5 odometry, clouds, voltages
    # Asked for by name, it is an error.
    assert main(['play', str(bag), '--wait', '0', '--topics', BUMPER_TOPIC]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f'topic {BUMPER_TOPIC}: message type {BUMPER} is not installed' \
        in err[0]


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize('rule', ['majority'])
def test_play_with_clock_into_the_node_matches_offline(rule, ros_env, tmp_path,
                                                       tmp_path_factory):
    # The corridor's first 20 s: the robot drives and the window scrolls.
    bag = scene_bag(tmp_path_factory, 'corridor', duration=20.0)
    live, printed = play_into_node(bag, ros_env, tmp_path / 'node.log',
                                   node_args=['-p', f'rule:={rule}'],
                                   play_args=['--rate', '3', '--wait', '10'], depth=50)
    assert 'published' in printed

    # The replay's grids may be views of the mapper's buffer: keep copies.
    offline = [(f.header_ns, f.grid._replace(data=f.grid.data.copy()))
               for f in replay(bag, MapperConfig.from_parameters({'rule': rule}))
               if isinstance(f, MapFrame)]
    # The node publishes on every multiple of 0.1 s of bag time (plus once at the first
    # clock, on the empty map), as the replay does; allow a few missed ones.
    assert len(live) >= len(offline) - 5, (len(live), len(offline))
    # Clock and messages reach the node on separate topics, so at a deadline it may
    # not yet have applied the odometry the replay has (the robot is one cell on):
    # compare the last live grid with the offline grid of the same scroll among
    # those published within 0.3 s of its stamp (the newest applied reading's).
    last = live[-1]
    stamp_ns = last.header.stamp.sec * 10**9 + last.header.stamp.nanosec
    origin = (last.info.origin.position.x, last.info.origin.position.y)
    near = [g for header_ns, g in offline if abs(header_ns - stamp_ns) <= 300_000_000]
    assert near, f'no offline grid within 0.3 s of the last live one ({stamp_ns} ns)'
    same_scroll = [g for g in near
                   if (g.origin_x, g.origin_y) == pytest.approx(origin, abs=1e-6)]
    assert same_scroll, (origin, [(g.origin_x, g.origin_y) for g in near])
    want = same_scroll[-1]
    assert (last.info.width, last.info.height) == (want.width, want.height)
    same = np.mean(np.asarray(last.data, dtype=np.int8) == want.data)
    assert same >= 0.95, f'only {same:.1%} of the cells agree'
