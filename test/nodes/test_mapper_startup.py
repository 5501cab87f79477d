"""
What the ``mapper`` node says at start-up about its inputs, over real DDS.

Each test starts the node as a process and reads its log: the topics it
subscribes to (resolved, so a namespace shows), "waiting for /clock" on sim
time, the warning about readings stamped far from its clock, the warning
about no sonar naming the topics on the graph, and the first reading and map.
No timing is asserted: each waits for its line with a generous timeout.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
import re
import subprocess
import sys
import time
from typing import Iterator

from processes import stop
import pytest

pytestmark = [pytest.mark.ros]

HERE = Path(__file__).resolve().parents[1]
PLAYER = HERE / 'scene_player.py'
MAPPER = [sys.executable, '-m', 'dyngrid_ros.nodes.mapper']
#: Seconds to wait for a line of the log: far more than it takes.
PATIENCE = 60.0


@contextlib.contextmanager
def started(env: dict[str, str], log: Path, *args: str) -> Iterator[subprocess.Popen]:
    """Run a process with its output in ``log``; stop it at the end."""
    with open(log, 'w') as out:
        proc = subprocess.Popen(list(args), env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


def mapper(env: dict[str, str], log: Path, *ros_args: str) -> contextlib.AbstractContextManager:
    return started(env, log, *MAPPER, '--ros-args', *ros_args)


def wait_for(log: Path, text: str, proc: subprocess.Popen) -> str:
    """Wait for a line of ``log`` holding ``text``; give that line."""
    end = time.monotonic() + PATIENCE
    while time.monotonic() < end:
        for line in log.read_text().splitlines():
            if text in line:
                return line
        assert proc.poll() is None, f'the node ended:\n{log.read_text()}'
        time.sleep(0.1)
    raise AssertionError(f'no line with {text!r} in {PATIENCE:.0f} s:\n{log.read_text()}')


def test_the_node_names_its_resolved_topics_and_says_the_first_reading_and_map(
        ros_env, tmp_path):
    log, played = tmp_path / 'node.log', tmp_path / 'player.log'
    with mapper(ros_env, log, '-p', 'rule:=majority') as node:
        line = wait_for(log, 'subscribed to', node)
        assert '16 sensor_msgs/Range topics /sonar_0, /sonar_1, /sonar_2, ..., /sonar_15' in line
        assert '/odom (nav_msgs/Odometry)' in line and 'publishing /local_map' in line
        with started(ros_env, played, sys.executable, str(PLAYER), 'obstacle', '--present=5',
                     '--absent=0'):
            assert 'first sonar reading: /sonar_' in wait_for(log, 'first sonar reading', node)
            wait_for(log, 'first local_map with readings published', node)
    text = log.read_text()
    assert 'WARN' not in text, text
    assert text.count('first sonar reading') == 1


def test_sonar_topics_out_of_ring_order_are_warned_about(context, capfd):
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter

    text_order = sorted(f'sonar_{i}' for i in range(16))
    node = MapperNode(context=context,
                      parameter_overrides=[Parameter('sonar_topics', value=text_order)])
    node.destroy_node()
    warnings = [line for line in capfd.readouterr().err.splitlines() if 'ring order' in line]
    assert len(warnings) == 1 and '[WARN]' in warnings[0]
    assert 'sonar_topics: /sonar_10 is name 3 of the list where ring order has /sonar_2' \
        in warnings[0]


def test_a_namespace_shows_in_the_topics(ros_env, tmp_path):
    log = tmp_path / 'node.log'
    with mapper(ros_env, log, '-r', '__ns:=/robot1') as node:
        line = wait_for(log, 'subscribed to', node)
    assert '/robot1/sonar_0, /robot1/sonar_1' in line and '/robot1/odom' in line
    assert 'publishing /robot1/local_map' in line


def test_a_node_on_the_wall_clock_fed_sim_time_stamps_says_so(ros_env, tmp_path):
    log, played = tmp_path / 'node.log', tmp_path / 'player.log'
    with mapper(ros_env, log) as node:
        wait_for(log, 'subscribed to', node)
        # Stamped 1000 s after zero, as a simulator's bag is.
        with started(ros_env, played, sys.executable, str(PLAYER), 'obstacle', '--present=5',
                     '--absent=0', '--clock-start=1000', '--no-clock'):
            line = wait_for(log, 'sonar readings are stamped', node)
    assert '[WARN]' in line
    # 1000 s and the seconds the player ran before that reading.
    assert re.search(r'stamped 10\d\d\.\d{3} s, \d+ days before the clock of the node', line)
    assert 'UTC' in line and 'the wall clock' in line
    assert 'use_sim_time:=true' in line and 'dyngrid play BAG --clock' in line
    assert log.read_text().count('sonar readings are stamped') == 1


def test_a_node_on_sim_time_without_clock_waits_for_it_and_says_why_no_map(ros_env, tmp_path):
    log, played = tmp_path / 'node.log', tmp_path / 'player.log'
    with mapper(ros_env, log, '-p', 'use_sim_time:=true') as node:
        wait_for(log, 'waiting for /clock (use_sim_time is true)', node)
        # Readings stamped with the wall clock, and no /clock: play without --clock.
        with started(ros_env, played, sys.executable, str(PLAYER), 'obstacle', '--present=60',
                     '--absent=0'):
            line = wait_for(log, 'but no /clock', node)
    assert '[WARN]' in line and 'dyngrid play BAG --clock' in line
    assert 'without use_sim_time' in line
    assert '/clock is running' not in log.read_text()


def test_a_node_on_sim_time_says_when_the_clock_runs(ros_env, tmp_path):
    log, played = tmp_path / 'node.log', tmp_path / 'player.log'
    with mapper(ros_env, log, '-p', 'use_sim_time:=true') as node:
        wait_for(log, 'waiting for /clock', node)
        with started(ros_env, played, sys.executable, str(PLAYER), 'obstacle', '--present=5',
                     '--absent=0', '--clock-start=1000'):
            line = wait_for(log, '/clock is running', node)
            wait_for(log, 'first local_map with readings published', node)
    assert 'at 100' in line and 'UTC' not in line
    assert 'sonar readings are stamped' not in log.read_text()


def test_no_sonar_names_the_range_topics_on_the_graph_and_their_namespace(ros_env, tmp_path):
    log = tmp_path / 'node.log'
    # A robot's driver under /robot1: the node in the root namespace hears nothing.
    publisher = ('import time, rclpy; from sensor_msgs.msg import Range; rclpy.init(); '
                 "n = rclpy.create_node('robot1_driver'); "
                 "p = [n.create_publisher(Range, f'/robot1/sonar_{i}', 10) for i in range(16)]; "
                 'time.sleep(600)')
    with started(ros_env, tmp_path / 'driver.log', sys.executable, '-c', publisher):
        with mapper(ros_env, log) as node:
            line = wait_for(log, 'no sonar reading in', node)
    assert '[WARN]' in line
    assert '0 of 16 with a publisher' in line
    assert 'Range topics /robot1/sonar_0, /robot1/sonar_1, /robot1/sonar_2, ..., ' \
           '/robot1/sonar_15' in line
    assert '-r __ns:=/robot1' in line
