"""
Live replay: ``dyngrid play --clock`` into the running node gives the offline map.

The node runs with ``use_sim_time:=true`` as its own process (the ``mapper``
console script), the player as another, on this test run's DDS domain (the
``ros_env`` fixture); this process records ``/local_map``.
"""

from __future__ import annotations

import subprocess
import time

from dyngrid_ros.config import MapperConfig
from dyngrid_ros.replay import MapFrame, replay
import numpy as np
from processes import command, stop
import pytest
from scene_bags import scene_bag


def test_play_refuses_bad_bags_and_topics_in_one_line(capsys, tmp_path, tmp_path_factory):
    from dyngrid_ros.cli import main
    bag = scene_bag(tmp_path_factory, 'static')
    capsys.readouterr()
    for argv, word in (([str(tmp_path / 'nope')], 'not found'),
                       ([str(bag), '--topics', '/sonar_0', '/nope'], '/nope'),
                       ([str(bag), '--rate', '0'], '--rate')):
        assert main(['play', *argv, '--wait', '0']) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('dyngrid play: error:') and word in err[0]


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize('rule', ['majority'])
def test_play_with_clock_into_the_node_matches_offline(rule, ros_env, tmp_path,
                                                       tmp_path_factory):
    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    bag = scene_bag(tmp_path_factory, 'corridor')
    grids: list[OccupancyGrid] = []
    context = rclpy.Context()
    rclpy.init(context=context)
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        node_proc = subprocess.Popen(
            command('mapper') + ['--ros-args', '-p', f'rule:={rule}', '-p',
                                 'use_sim_time:=true'],
            env=ros_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    player = None
    try:
        node = rclpy.create_node('test_play_listener', context=context)
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(OccupancyGrid, '/local_map', grids.append, qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30
        while node.count_publishers('/local_map') == 0:
            assert node_proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, 'the node did not come up: ' + log.read_text()
            executor.spin_once(timeout_sec=0.1)
        before = len(grids)  # at most the transient-local grid of the start
        player = subprocess.Popen(
            command('dyngrid') + ['play', str(bag), '--clock', '--rate', '3', '--wait', '10'],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert player.returncode == 0, player.stdout.read()
        assert 'published' in player.stdout.read()
    finally:
        if player is not None:
            stop(player)
        stop(node_proc)
        rclpy.try_shutdown(context=context)

    offline = [f for f in replay(bag, MapperConfig.from_parameters({'rule': rule}))
               if isinstance(f, MapFrame)]
    live = grids[before:]
    # The node publishes on every multiple of 0.1 s of bag time (plus once at the first
    # clock, on the empty map), as the replay does; allow a few missed ones.
    assert len(live) >= len(offline) - 5, (len(live), len(offline))
    last, want = live[-1], offline[-1].grid
    assert (last.info.width, last.info.height) == (want.width, want.height)
    assert (last.info.origin.position.x, last.info.origin.position.y) == \
        pytest.approx((want.origin_x, want.origin_y))
    same = np.mean(np.asarray(last.data, dtype=np.int8) == want.data)
    assert same >= 0.95, f'only {same:.1%} of the cells agree'
