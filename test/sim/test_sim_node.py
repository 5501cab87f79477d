"""
``dyngrid sim``, the live simulator node: what it publishes, what drives it, and the loop.

The last test closes the loop over real DDS with three processes, as a user
would run them: ``dyngrid sim --clock``, ``mapper`` and ``avoider`` (both on
``use_sim_time:=true``), on this test run's own ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from processes import command, stop
import pytest
from rclpy.qos import qos_profile_sensor_data
from ros_graph import LATCHED, RosGraph
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

pytestmark = [pytest.mark.ros]


#: dyngrid sim's command line.
SIM = [sys.executable, '-m', 'dyngrid_ros.tools.cli', 'sim']


def events(log: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in log.read_text().splitlines() if line.startswith('{')]


def sim_process(env: dict[str, str], log: Path, *args: str) -> subprocess.Popen:
    with open(log, 'w') as out:
        return subprocess.Popen([*SIM, *args], env=env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def test_the_node_imports_no_bag_or_plot_library() -> None:
    code = ('import sys, dyngrid_ros.sim.node; '
            'print(sorted(({m.split(".")[0] for m in sys.modules} | set(sys.modules)) '
            '& {"rosbags", "mcap", "matplotlib", "dyngrid_ros.data_io.bagio"}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == '[]'


def test_a_bad_domain_is_refused_in_one_line(ros_env) -> None:
    done = subprocess.run([*SIM, '--scene', 'open'],
                          env=dict(ros_env, ROS_DOMAIN_ID='300'), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2 and 'ROS_DOMAIN_ID=300' in done.stderr, done.stderr


def test_bad_options_name_the_value() -> None:
    for args, word in ((['--scene', 'moon'], "'moon'"),
                       (['--scene', 'open', '--rate', '0'], '0'),
                       (['--scene', 'open', '--seed', '-2'], '-2')):
        done = subprocess.run([*SIM, *args],
                              capture_output=True, text=True)
        assert done.returncode == 2 and word in done.stderr, done.stderr


def test_ros_arguments_after_ros_args_reach_the_node(ros_env, tmp_path) -> None:
    # dyngrid sim --help offers --ros-args; argparse refused it as an unknown option.
    log = tmp_path / 'sim.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen(
            command('dyngrid') + ['sim', '--scene', 'open', '--clock', '--duration', '30',
                                  '--exit', '--ros-args', '-r', '__ns:=/robot1'],
            env=ros_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    graph = RosGraph('test_sim_namespace')
    try:
        assert graph.spin_until(lambda: proc.poll() is not None or '/robot1/odom' in dict(
            graph.node.get_topic_names_and_types())), log.read_text()
        names = dict(graph.node.get_topic_names_and_types())
        assert '/robot1/sonar_0' in names and '/odom' not in names, (names, log.read_text())
    finally:
        stop(proc)
        graph.close()
    done = subprocess.run(command('dyngrid') + ['sim', '--scene', 'open', '--ros-args', '-r'],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    ours = [line for line in done.stderr.splitlines() if line.startswith('dyngrid_sim:')]
    assert done.returncode == 2 and len(ours) == 1 and '-r' in ours[0], done.stderr
    assert 'Traceback' not in done.stderr


def test_publishes_the_robot_and_follows_cmd_vel(ros_env, tmp_path) -> None:
    log = tmp_path / 'sim.log'
    got: dict[str, list[Any]] = {'clock': [], 'odom': [], 'sonar': [], 'truth': [], 'goal': []}
    graph = RosGraph('test_sim_listener')
    node = graph.node
    proc = sim_process(ros_env, log, '--scene', 'open', '--clock', '--duration', '8', '--exit')
    try:
        node.create_subscription(Clock, '/clock', got['clock'].append, 10)
        node.create_subscription(Odometry, 'odom', got['odom'].append, qos_profile_sensor_data)
        node.create_subscription(Range, 'sonar_3', got['sonar'].append, qos_profile_sensor_data)
        node.create_subscription(OccupancyGrid, 'ground_truth', got['truth'].append, LATCHED)
        node.create_subscription(PoseStamped, 'goal_pose', got['goal'].append, 10)
        cmd = node.create_publisher(Twist, 'cmd_vel', 10)
        forward = Twist()
        forward.linear.x = 0.3
        node.create_timer(0.02, lambda: cmd.publish(forward))
        assert graph.spin_until(lambda: proc.poll() is not None, 120), log.read_text()
    finally:
        stop(proc)
        graph.close()
    assert got['clock'] and got['odom'] and got['sonar'] and got['truth'], log.read_text()
    assert got['goal'] and got['goal'][0].pose.position.x == pytest.approx(7.0)
    assert got['sonar'][0].radiation_type == Range.ULTRASOUND
    assert got['odom'][0].header.frame_id == 'odom'
    # Stamps are simulated time; the robot went forward (once discovery matched
    # the command's publisher), at 0.3 m/s at most.
    first, last = got['odom'][0], got['odom'][-1]
    assert last.header.stamp.sec > first.header.stamp.sec
    assert 0.1 < last.pose.pose.position.x < 0.3 * 8.0
    end = events(log)[-1]
    assert end['event'] == 'end' and end['collisions_static'] == 0


@pytest.mark.slow
def test_mapper_avoider_and_sim_reach_the_goal_of_the_static_scene(ros_env, tmp_path) -> None:
    logs = {name: tmp_path / f'{name}.log' for name in ('sim', 'mapper', 'avoider')}
    nodes = []
    for name in ('mapper', 'avoider'):
        with open(logs[name], 'w') as out:
            nodes.append(subprocess.Popen(
                command(name) + ['--ros-args', '-p', 'use_sim_time:=true'], env=ros_env,
                stdout=out, stderr=subprocess.STDOUT, start_new_session=True))
    sim = None
    graph = RosGraph('test_sim_watch')
    try:
        # Both nodes up, and on /clock, before the clock starts.
        assert graph.spin_until(lambda: any(p.poll() is not None for p in nodes) or (
            graph.node.count_subscribers('/clock') >= 2
            and graph.node.count_publishers('/cmd_vel') >= 1
            and graph.node.count_publishers('/local_map') >= 1), 60), [
                p.read_text() for p in logs.values()]
        sim = sim_process(ros_env, logs['sim'], '--scene', 'open', '--clock', '--exit')
        sim.wait(timeout=150)
    finally:
        for proc in [sim, *nodes]:
            if proc is not None:
                stop(proc)
        graph.close()
    said = events(logs['sim'])
    end = said[-1]
    report = '\n'.join(f'--- {n}\n{p.read_text()[-3000:]}' for n, p in logs.items())
    assert end['event'] == 'end', report
    assert end['reached'], report
    assert end['collisions_static'] == 0 and end['collisions_dynamic'] == 0, report
