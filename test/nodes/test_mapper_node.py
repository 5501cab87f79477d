"""
End-to-end tests of the ``mapper`` node: real processes talking over real DDS.

Each test starts the node (``python -m dyngrid_ros.nodes.mapper``, the code behind the
``mapper`` entry point) and, where it needs input, ``test/scene_player.py`` as
a second process; this process listens to ``local_map`` and ``/diagnostics``
and calls the node's services. All of them run on this test run's own
``ROS_DOMAIN_ID`` (the ``ros_env`` fixture).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus
from dyngrid_ros.core.config import load_params_file
from dyngrid_ros.core.params import RCLPY_PARAMETERS
from dyngrid_ros.nodes.mapper import node_parameters
import numpy as np
from processes import stop
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, ListParameters
from rclpy.qos import qos_profile_sensor_data
from ros_graph import (FREE_VALUE, Grid, HOLE_VALUE, Listener, MAPPER, mapper_node, NODE,
                       OCCUPIED_VALUE, run_scene, scene, sonar_point, wait_node_up)
from sensor_msgs.msg import Range
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.ros]
OK, WARN = DiagnosticStatus.OK, DiagnosticStatus.WARN
slow = pytest.mark.slow

CONFIG = Path(__file__).resolve().parents[2] / 'config'

# -- expectations ----------------------------------------------------------------

#: The emptiness readings a cell needs to show a hole after ten echoes (TSH, SPEC §4),
#: worked by hand: differential's e reaches 0.989 and falls below -0.95 after 9;
#: histogramic's CV is at 15 and falls by 1 a reading to 0 (belief -1) after 15.
TSH_AFTER_TEN = {'differential': 9, 'histogramic': 15}


# -- tests -------------------------------------------------------------------

@slow
@pytest.mark.parametrize('rule', [pytest.param('differential', marks=pytest.mark.stock),
                                  'histogramic'])
def test_obstacle_then_hole(rule, ros_env, listener, tmp_path):
    r, present = 1.0, 10
    tsh = TSH_AFTER_TEN[rule]
    absent = tsh + 4
    with mapper_node(ros_env, tmp_path / 'node.log', f'rule:={rule}', 'publish_rate:=20.0') \
            as node:
        wait_node_up(listener, node, tmp_path / 'node.log')
        sent = run_scene(listener, ros_env, tmp_path / 'scene.log', 'obstacle',
                         f'--range={r}', f'--present={present}', f'--absent={absent}',
                         '--period=0.2')
        assert node.poll() is None
    readings = [m for m in sent if m['kind'] == 'range']
    assert len(readings) == 2 * (present + absent)
    last_present = max(m['stamp_ns'] for m in readings if m['phase'] == 'present')
    absent3 = sorted(m['stamp_ns'] for m in readings
                     if m['phase'] == 'absent' and m['sensor'] == 3)

    # The grid just after the obstacle was last seen.
    grid = next(g for g in listener.grids if g.stamp_ns >= last_present)
    echo = sonar_point(3, r)
    assert grid.value_at(*echo) > OCCUPIED_VALUE, 'no obstacle where sonar 3 saw it'
    assert grid.value_at(*sonar_point(4, r)) > OCCUPIED_VALUE
    for d in (0.3, 0.5, 0.7):
        assert 0 <= grid.value_at(*sonar_point(3, d)) < FREE_VALUE, f'not free at {d} m'
    for point in (sonar_point(3, r + 0.3), sonar_point(3, 2.0), (-1.0, 0.0), (0.0, 1.5),
                  (0.0, -1.5), sonar_point(3, 0.5, off_axis=math.radians(40))):
        assert grid.value_at(*point) == -1, f'{point} should be unknown'

    # The hole: count the readings of sonar 3 (the only one whose cone holds
    # the echo cell) applied before the first grid that shows it.
    hole = next((g for g in listener.grids if g.stamp_ns > last_present
                 and g.value_at(*echo) <= HOLE_VALUE), None)
    assert hole is not None, 'the hole never appeared'
    needed = sum(1 for s in absent3 if s <= hole.stamp_ns)
    assert abs(needed - tsh) <= 1, f'hole after {needed} readings, {rule} predicts {tsh}'


@slow
def test_frame_diagnostic_levels_and_silent_sensors_over_dds(ros_env, listener, tmp_path):
    # What a user's rqt_robot_monitor shows: the mapper OK while it applies readings, WARN
    # when it drops one; a sonar OK while it is heard from, WARN when silent or never
    # heard from. And the grid in the map_frame asked for.
    log = tmp_path / 'node.log'

    def sensor(statuses: dict[str, Any], name: str) -> tuple[int, str]:
        status = statuses[name]
        return status.level, status.message

    def seen(what: Callable[[dict[str, Any]], bool]) -> bool:
        return listener.spin_until(lambda: any(what(statuses) for statuses in (
            _statuses(listener, d) for d in listener.diagnostics[start:])))

    with mapper_node(ros_env, log, 'map_frame:=robot1_odom', 'publish_rate:=10.0') as node:
        assert wait_node_up(listener, node, log).frame_id == 'robot1_odom'
        start = len(listener.diagnostics)
        with scene(ros_env, tmp_path / 'scene.log', 'obstacle', '--present=60', '--absent=0',
                   '--period=0.1'):
            assert seen(lambda st: sensor(st, 'sonar_3') == (OK, 'receiving')
                        and st['mapper'].level == OK
                        and st['mapper'].message.endswith('readings/s applied')
                        and sensor(st, 'sonar_0') == (WARN, 'no reading received yet')), (
                log.read_text())
            # Readings that cannot be used, sent beside the scene's (best effort, so a few
            # times a second until one arrives): the mapper warns, naming why.
            bad = listener.node.create_publisher(Range, 'sonar_3', qos_profile_sensor_data)

            def send_nan() -> None:
                nan = Range(range=math.nan, field_of_view=0.5, min_range=0.1, max_range=5.0)
                nan.header.stamp = listener.node.get_clock().now().to_msg()
                bad.publish(nan)

            timer = listener.node.create_timer(0.2, send_nan)
            assert seen(lambda st: st['mapper'].level == WARN and ' nan ' in st[
                'mapper'].message), log.read_text()
            listener.node.destroy_timer(timer)
        # The scene is over: sonar 3 falls silent.
        start = len(listener.diagnostics)
        assert seen(lambda st: st['sonar_3'].level == WARN
                    and st['sonar_3'].message.startswith('silent for')), log.read_text()
        assert listener.grids[-1].frame_id == 'robot1_odom'
        assert node.poll() is None


def _statuses(listener: Listener, array: Any) -> dict[str, Any]:
    prefix = f'/{NODE}: '
    return {s.name[len(prefix):]: s for s in array.status if s.name.startswith(prefix)}


@slow
def test_rule_nav2_maps_with_nav2s_own_sensor_model(ros_env, listener, tmp_path):
    # nav2 RangeSensorLayer's model, ported: the echo's target cell lethal, the
    # cone before it free, the no-echo readings after it dropped (not cleared).
    node_log = tmp_path / 'node.log'
    with mapper_node(ros_env, node_log, 'rule:=nav2', 'publish_rate:=20.0') as node:
        wait_node_up(listener, node, node_log)
        assert listener.get_parameter('rule') == 'nav2'
        assert listener.get_parameter('nav2.phi') == pytest.approx(1.2)
        result = listener.set_parameter('nav2.clear_threshold', 0.9)
        assert not result.successful and 'nav2.clear_threshold=0.9' in result.reason
        sent = run_scene(listener, ros_env, tmp_path / 'scene.log', 'obstacle', '--range=1.0',
                         '--present=8', '--absent=6', '--period=0.1')
        grid = listener.wait_grids()
        status = listener.mapper_status()
        assert node.poll() is None
    absent = [m for m in sent if m['kind'] == 'range' and m['phase'] == 'absent']
    assert len(absent) == 12
    assert status['rule'] == 'nav2' and status['dropped.clear_off'] == '12'
    for sensor in (3, 4):
        assert grid.value_at(*sonar_point(sensor, 1.0)) == 100, f'sonar {sensor} echo'
        for d in (0.3, 0.5):
            assert grid.value_at(*sonar_point(sensor, d)) == 0, f'not free at {d} m'
    assert set(np.unique(grid.cells).tolist()) <= {-1, 0, 50, 100}
    assert grid.value_at(*sonar_point(3, 2.0)) == -1            # beyond the box


@slow
def test_forgetting_timer_returns_cells_to_unknown(ros_env, listener, tmp_path):
    # Fast forgetting: e halves every 0.1 s, so a cell is unknown again (|e| < 1e-3)
    # about a second after its last reading.
    node_log = tmp_path / 'node.log'
    with mapper_node(ros_env, node_log, 'differential.forgetting:=0.5',
                     'forgetting_period:=0.1', 'publish_rate:=20.0') as node:
        wait_node_up(listener, node, node_log)
        sent = run_scene(listener, ros_env, tmp_path / 'scene.log', 'obstacle', '--present=5',
                         '--absent=0', '--period=0.1', '--tail=2.0')
        assert node.poll() is None
    last = max(m['stamp_ns'] for m in sent if m['kind'] == 'range')
    echo = sonar_point(3, 1.0)
    after = [g.value_at(*echo) for g in listener.grids if g.stamp_ns >= last]
    assert after[0] > 50, 'the echo was not in the grid'
    assert after[-1] == -1, 'forgetting did not return the cell to unknown'
    known = [v for v in after if v != -1]
    assert all(b <= a for a, b in zip(known, known[1:])), 'belief did not decay'
    # Not too fast for a 0.1 s timer: from e > 0.5 to |e| < 1e-3 takes at least nine
    # halvings, 0.9 s on the node's clock (a loaded machine makes it later, never sooner).
    gone = next(g for g in listener.grids if g.stamp_ns >= last and g.value_at(*echo) == -1)
    assert (gone.load_ns - last) * 1e-9 >= 0.8, 'forgot faster than its timer allows'


@slow
def test_grid_follows_the_robot(ros_env, listener, tmp_path):
    x0, y0, vx, vy, drive = 0.02, 0.03, 0.5, 0.25, 2.0
    res = 0.05
    with mapper_node(ros_env, tmp_path / 'node.log', f'resolution:={res}', 'size:=6.0') \
            as node:
        wait_node_up(listener, node, tmp_path / 'node.log')
        sent = run_scene(listener, ros_env, tmp_path / 'scene.log', 'drive',
                         f'--x0={x0}', f'--y0={y0}', f'--vx={vx}', f'--vy={vy}',
                         f'--drive={drive}', '--present=5', '--period=0.2')
        assert node.poll() is None
    start = next(m for m in sent if m['kind'] == 'pose' and m['phase'] == 'start')
    end = next(m for m in sent if m['kind'] == 'pose' and m['phase'] == 'end')
    grids = [g for g in listener.grids if g.stamp_ns > 0]
    n = grids[-1].cells.shape[0]
    centre = n // 2

    def robot_cell(g: Grid, x: float, y: float) -> tuple[int, int]:
        return (int(math.floor((x - g.origin_x) / res)), int(math.floor((y - g.origin_y) / res)))

    for g in grids:
        assert abs(g.origin_x / res - round(g.origin_x / res)) < 1e-6
        assert abs(g.origin_y / res - round(g.origin_y / res)) < 1e-6
    # The last grid before the robot moved, and the last one after it stopped.
    first = [g for g in grids if g.load_ns < start['time_ns']][-1]
    last = grids[-1]
    assert last.load_ns > end['time_ns']
    assert robot_cell(first, start['x'], start['y']) == (centre, centre)
    assert robot_cell(last, end['x'], end['y']) == (centre, centre)
    moved = (round((last.origin_x - first.origin_x) / res),
             round((last.origin_y - first.origin_y) / res))
    assert moved == (math.floor(end['x'] / res) - math.floor(start['x'] / res),
                     math.floor(end['y'] / res) - math.floor(start['y'] / res))
    assert moved[0] >= 15 and moved[1] >= 7
    origins = [(g.origin_x, g.origin_y) for g in grids]
    assert all(b[0] >= a[0] - 1e-9 and b[1] >= a[1] - 1e-9 for a, b in zip(origins, origins[1:]))
    # What the sonar saw while standing stays where it was in the map frame.
    echo = sonar_point(3, 1.0, robot=(start['x'], start['y']))
    assert first.value_at(*echo) > OCCUPIED_VALUE
    assert last.value_at(*echo) > OCCUPIED_VALUE
    known_first = np.argwhere(first.cells != -1)
    known_last = np.argwhere(last.cells != -1)
    assert len(known_first) == len(known_last)
    assert (known_first - known_last == [moved[1], moved[0]]).all()


@slow
def test_malformed_input_is_counted_and_survived(ros_env, listener, tmp_path):
    repeat = 3
    with mapper_node(ros_env, tmp_path / 'node.log') as node:
        wait_node_up(listener, node, tmp_path / 'node.log')
        sent = run_scene(listener, ros_env, tmp_path / 'scene.log', 'malformed',
                         f'--repeat={repeat}', '--present=5', '--period=0.1')
        status = listener.mapper_status()
        before = len(listener.grids)
        listener.wait_grids(3)
        assert len(listener.grids) > before
        assert node.poll() is None, 'the node stopped'
    log = (tmp_path / 'node.log').read_text()
    assert 'Traceback' not in log

    def count(key: str) -> int:
        return int(status.get(key, 0))

    phases = {m['phase'] for m in sent}
    assert 'valid_after' in phases
    assert count('dropped.no_odometry') >= repeat
    assert count('dropped.nan') >= repeat
    assert count('dropped.below_min') >= repeat
    assert count('dropped.bad_fov') >= 3 * repeat      # zero, negative and NaN
    assert count('dropped.bad_limits') >= 2 * repeat   # NaN and swapped limits
    assert count('dropped.too_old') >= 2 * repeat      # far past and zero stamp
    assert count('dropped.too_new') >= repeat
    assert count('odometry.not_finite') >= 2 * repeat
    assert count('odometry.bad_quaternion') >= 2 * repeat
    assert count('odometry.normalised') >= repeat
    assert count('odometry.future') >= repeat
    assert count('odometry.out_of_order') >= repeat
    # A stray old stamp is not a bag loop: the grid was kept.
    assert count('fresh grids by time going back') == 0
    # Over-range, +inf and -inf are valid readings (SPEC §5), so are the last ones.
    valid = [m for m in sent if m['kind'] == 'range' and m['phase'] in (
        'valid', 'valid_after', 'above_max', 'plus_inf', 'minus_inf')]
    assert count('readings applied') == len(valid)
    assert count('applied.no_echo') == 2 * repeat
    assert count('applied.too_close') == repeat
    last_valid = max(m['stamp_ns'] for m in valid)
    assert listener.grids[-1].stamp_ns == last_valid
    # Each kind of problem was warned about, but not once per message.
    warnings = [line for line in log.splitlines() if '[WARN]' in line]
    assert any('NaN' in line for line in warnings)
    assert len(warnings) < 20


@slow
def test_parameters_at_run_time(ros_env, listener, tmp_path):
    node_log = tmp_path / 'node.log'
    with mapper_node(ros_env, node_log, 'publish_rate:=10.0') as node:
        wait_node_up(listener, node, node_log)
        run_scene(listener, ros_env, tmp_path / 'scene1.log', 'obstacle', '--present=5',
                  '--absent=0', '--tail=0.3')
        echo = sonar_point(3, 1.0)
        assert listener.wait_grids().value_at(*echo) > OCCUPIED_VALUE

        refused = {
            # Another rule's parameters are declared only while it is the rule.
            'majority.memory': (12, 'undeclared'),
            'differential.speed': (0.0, 'differential.speed=0.0 is out of range'),
            'rule': ('bogus', "rule='bogus' is not allowed"),
            'size': (-1.0, 'size'),
            'resolution': ('1', 'type'),
        }
        for name, (value, reason) in refused.items():
            result = listener.set_parameter(name, value)
            assert not result.successful, f'{name}={value!r} was accepted'
            assert reason in result.reason, result.reason
        assert listener.get_parameter('rule') == 'differential'
        assert listener.get_parameter('differential.speed') == pytest.approx(0.4)
        assert listener.wait_grids().value_at(*echo) > OCCUPIED_VALUE, 'grid lost'

        # A good value takes effect; a new rule starts a fresh grid.
        assert listener.set_parameter('rule', 'majority').successful
        assert listener.get_parameter('rule') == 'majority'
        assert (listener.wait_grids(2).cells == -1).all(), 'no fresh grid for the new rule'
        status = listener.mapper_status()
        assert status['rule'] == 'majority'
        assert status['fresh grids by parameter changes'] == '1'

        run_scene(listener, ros_env, tmp_path / 'scene2.log', 'obstacle', '--present=10',
                  '--absent=0', '--tail=0.3')
        assert listener.wait_grids().value_at(*echo) > OCCUPIED_VALUE
        assert listener.set_parameter('majority.memory', 12).successful
        assert listener.get_parameter('majority.memory') == 12
        result = listener.set_parameter('majority.noise_th', 20)
        assert not result.successful and 'majority.noise_th=20' in result.reason
        listed = set(listener.call(ListParameters, f'/{NODE}/list_parameters',
                                   ListParameters.Request()).result.names)
        assert 'majority.memory' in listed and 'differential.speed' not in listed

        # New grid geometry: a fresh grid of the new size.
        assert listener.set_parameter('size', 6.0).successful
        grid = listener.wait_grids(2)
        assert grid.cells.shape == (120, 120)
        assert (grid.cells == -1).all()

        # ~/clear empties the grid.
        run_scene(listener, ros_env, tmp_path / 'scene3.log', 'obstacle', '--present=10',
                  '--absent=0', '--tail=0.3')
        assert listener.wait_grids().value_at(*echo) > OCCUPIED_VALUE
        response = listener.call(Trigger, f'/{NODE}/clear', Trigger.Request())
        assert response.success
        assert (listener.wait_grids(2).cells == -1).all()

        # The publish timer follows publish_rate (periods read on the node's clock): at
        # 10 Hz they were 0.1 s; at 4 Hz no shorter than 0.25 s on the whole (a timer can
        # be late, which a loaded machine makes longer, never sooner).
        assert listener.set_parameter('publish_rate', 4.0).successful
        listener.wait_grids(2)
        start = len(listener.grids)
        listener.wait_grids(6)
        loads = [g.load_ns for g in listener.grids[start:]]
        assert (loads[-1] - loads[0]) * 1e-9 / (len(loads) - 1) >= 0.2, np.diff(loads)
        assert node.poll() is None
    log = node_log.read_text()
    assert 'fresh grid' in log and "rule='majority'" in log


@slow
def test_sim_time(ros_env, listener, tmp_path):
    start, speed = 1000.0, 2.0
    node_log = tmp_path / 'node.log'
    # odom_tolerance in simulated seconds: twice as tight in wall time, so be generous
    # for a loaded machine.
    with mapper_node(ros_env, node_log, 'use_sim_time:=true', 'publish_rate:=5.0',
                     'odom_tolerance:=1.0') as node:
        # No grid before /clock runs: wait for the node's publisher instead.
        sub = listener.node.get_subscriptions_info_by_topic
        assert listener.spin_until(lambda: listener.node.count_publishers('/local_map') > 0
                                   and sub('/local_map'), 20), node_log.read_text()
        listener.spin_for(0.5)
        run_scene(listener, ros_env, tmp_path / 'scene.log', 'obstacle', '--present=10',
                  '--absent=0', f'--clock-start={start}', f'--clock-speed={speed}',
                  '--period=0.1', '--tail=1.0')
        # Stamped on the simulated clock (wall time is 1.7e9 s), between its start and
        # its end.
        played_to = start + 1e3
        grids = [g for g in listener.grids if start * 1e9 < g.load_ns < played_to * 1e9]
        assert len(grids) >= 4, 'the node did not publish on simulated time'
        # 5 Hz on the simulated clock, which runs twice as fast as the wall clock: at
        # 5 Hz of wall time they would be 0.4 s of it apart, never less (load makes a
        # timer late, not early).
        periods = np.diff([g.load_ns for g in grids]) * 1e-9
        assert (grids[-1].load_ns - grids[0].load_ns) * 1e-9 / (len(grids) - 1) >= 0.15, periods
        assert np.median(periods) < 0.4, periods
        assert grids[-1].value_at(*sonar_point(3, 1.0)) > OCCUPIED_VALUE, (
            listener.mapper_status(), [(g.load_ns, g.stamp_ns, (g.cells != -1).sum(), g.origin_x)
                                       for g in grids])

        # The bag starts again (time goes back): a fresh grid, and mapping goes on.
        again = 500.0
        count = len(listener.grids)
        run_scene(listener, ros_env, tmp_path / 'scene2.log', 'obstacle', '--present=10',
                  '--absent=0', f'--clock-start={again}', f'--clock-speed={speed}',
                  '--range=2.0', '--period=0.1', '--tail=1.0')
        later = [g for g in listener.grids[count:] if again * 1e9 < g.load_ns < start * 1e9]
        assert len(later) >= 4, 'the node stopped publishing after time went back'
        assert later[-1].value_at(*sonar_point(3, 2.0)) > OCCUPIED_VALUE
        assert later[-1].value_at(*sonar_point(3, 1.0)) != -1   # seen free now
        assert node.poll() is None
    assert 'went back in time' in node_log.read_text()


@slow
def test_namespace(ros_env, tmp_path):
    listener = Listener('/robot1')
    log = tmp_path / 'node.log'
    try:
        with open(log, 'w') as out:
            # The robot's file lists every rule's parameters: taken without a warning.
            proc = subprocess.Popen(
                [*MAPPER, '--ros-args', '-r', '__ns:=/robot1', '--params-file',
                 str(CONFIG / 'pioneer16.yaml'), '--params-file',
                 str(CONFIG / 'sonar_default.yaml')],
                env=ros_env,
                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            wait_node_up(listener, proc, log)
            assert listener.spin_until(
                lambda: '/robot1/sonar_15' in dict(listener.node.get_topic_names_and_types()),
                10)
            names = dict(listener.node.get_topic_names_and_types())
            assert names['/robot1/local_map'] == ['nav_msgs/msg/OccupancyGrid']
            assert names['/robot1/odom'] == ['nav_msgs/msg/Odometry']
            assert names['/robot1/sonar_0'] == ['sensor_msgs/msg/Range']
            # What a user of the rule needs is declared (its own rule's parameters, not the
            # seven others'), each with a description and its range.
            listed = listener.call(ListParameters, '/robot1/dyngrid_mapper/list_parameters',
                                   ListParameters.Request()).result.names
            names = list(node_parameters('differential'))
            assert set(listed) == set(names) | set(RCLPY_PARAMETERS)
            described = listener.call(
                DescribeParameters, '/robot1/dyngrid_mapper/describe_parameters',
                DescribeParameters.Request(names=names)).descriptors
            by_name = dict(zip(names, described))
            assert all(d.description for d in described)
            run = by_name['differential.seq_length'].integer_range[0]
            assert (run.from_value, run.to_value) == (1, 1000)
            # The sonar model's: read-only, and saying so.
            beam = by_name['sonar.beam']
            assert beam.read_only and beam.description.startswith('sonar model, read-only')
            speed = by_name['differential.speed']
            assert speed.floating_point_range[0].to_value == 1.0
            assert '(0.0, 1.0]' in speed.additional_constraints
            assert by_name['sensor_yaw'].type == ParameterType.PARAMETER_DOUBLE_ARRAY
            assert by_name['sonar_topics'].type == ParameterType.PARAMETER_STRING_ARRAY
            response = listener.call(Trigger, '/robot1/dyngrid_mapper/clear', Trigger.Request())
            assert response.success
            assert listener.mapper_status()['rule'] == 'differential'
            assert listener.get_parameter('rule') == 'differential'
        finally:
            stop(proc)
    finally:
        listener.close()
    assert '[WARN]' not in log.read_text()


@slow
@pytest.mark.parametrize('param, words', [
    ('rule:=bogus', ['rule', 'bogus', 'majority']),
    ('majority.noise_th:=20', ['majority.noise_th', '20', 'saturation_th']),
    # rcl gives [] no type: rclpy's own error named no parameter.
    ('sensor_x:=[]', ['sensor_x=[]', 'leave sensor_x out']),
])
def test_bad_start_up_parameter(param, words, ros_env, tmp_path):
    result = subprocess.run(
        [*MAPPER, '--ros-args', '-p', param], env=ros_env,
        capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert len(lines) == 1, lines
    assert all(w in lines[0] for w in words), lines[0]
    assert 'Traceback' not in result.stderr


@slow
def test_a_params_file_that_is_not_yaml_is_one_line(ros_env, tmp_path):
    # rcl said it in two: an [ERROR] log line of its own, then ours.
    path = tmp_path / 'params.yaml'
    path.write_text('dyngrid_mapper:\n  ros__parameters:\n    sensor_x: [0.1, 0.2\n    rule: x\n')
    result = subprocess.run(
        [*MAPPER, '--ros-args', '--params-file', str(path)],
        env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f'dyngrid_mapper: error: --params-file {path} is not valid YAML at line 4'), lines


@slow
@pytest.mark.parametrize('section, applies', [
    ('mapper', False),                  # the executable's name, not the node's
    ('dyngrid_mapper', False),          # the node's, but not under the namespace
    ('robot1/dyngrid_mapper', True),
    ('/**/dyngrid_mapper', True),
])
def test_a_params_file_for_another_node_is_warned_about(section, applies, ros_env, tmp_path):
    # rcl ignores a file without a section for the node, silently.
    path = tmp_path / 'params.yaml'
    path.write_text(f'"{section}":\n  ros__parameters:\n    rule: majority\n')
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen(
            [*MAPPER, '--ros-args', '--params-file', str(path),
             '-r', '__ns:=/robot1'], env=ros_env, stdout=out, stderr=subprocess.STDOUT,
            start_new_session=True)
    warning = (f'--params-file {path} has no section for /robot1/dyngrid_mapper (its '
               f'sections: {section}): none of its parameters apply')
    # The warning comes once the node is built, after its start-up line.
    expected = 'publishing /robot1/local_map at' if applies else warning
    try:
        deadline = time.monotonic() + 60
        while expected not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
    finally:
        stop(proc)
    text = log.read_text()
    assert ('rule majority,' in text) == applies, text
    assert (warning in text) != applies, text


@slow
def test_live_bench_runs(ros_env, tmp_path):
    # A short run of `dyngrid bench --live`: the figures are there and consistent.
    dyngrid = Path(sys.executable).parent / 'dyngrid'
    result = subprocess.run(
        [str(dyngrid), 'bench', '--live', '--duration=2', '--warmup=0.5', '--json',
         '-p', 'map_frame:=odom'],
        env=ros_env, capture_output=True, text=True, timeout=90, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    # The node's -p went to the node only, not to rcl of the bench as a remapping.
    assert 'remap' not in result.stderr, result.stderr
    # Consistent figures; how many and how fast is the benchmark's to say (its targets).
    figures = json.loads(result.stdout)
    assert figures['readings_published'] > 0
    counted = figures['readings_counted_by_node']
    assert counted == figures['readings_applied'] + figures['readings_dropped_by_node']
    assert counted + figures['readings_lost_in_transport'] == figures['readings_published']
    assert counted > 0 and figures['readings_applied'] > 0
    assert figures['grids_received'] >= 1
    assert 0 < figures['latency_ms_p50'] <= figures['latency_ms_p99'] <= figures['latency_ms_max']
    assert 0 < figures['node_rss_mb'] <= figures['node_rss_peak_mb']
    assert figures['node_cpu_percent'] > 0
    assert set(figures['targets']) == {'no_drop', 'latency_p99', 'rss'}


# -- the node in this process (no other process, no traffic) ---------------------

def test_set_parameters_in_process(context):
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter

    node = MapperNode(context=context, parameter_overrides=[Parameter('rule', value='majority')])
    try:
        assert node.config.rule == 'majority'
        result = node.set_parameters([Parameter('majority.noise_th', value=20)])[0]
        assert not result.successful
        assert result.reason.startswith('majority.noise_th=20, majority.saturation_th=8')
        assert node.get_parameter('majority.noise_th').value == 2
        # One at a time this change is refused (memory 5 < saturation_th 8); atomically not.
        assert not node.set_parameters([Parameter('majority.memory', value=5)])[0].successful
        result = node.set_parameters_atomically([Parameter('majority.memory', value=5),
                                                 Parameter('majority.saturation_th', value=4)])
        assert result.successful, result.reason
        assert (node.config.rule_params.memory, node.config.rule_params.saturation_th) == (5, 4)
        assert node.mapper.config is node.config
        # The sonar model comes as a whole from a params file, not one value at a time.
        result = node.set_parameters([Parameter('sonar.beam', value='axis')])[0]
        assert not result.successful and 'read-only' in result.reason
        assert node.config.sonar.beam == 'cone'
        result = node.set_parameters([Parameter('sensor_x', value=[0.0, 0.1])])[0]
        assert not result.successful and 'sensor_x' in result.reason
        assert node.set_parameters([Parameter('publish_rate', value=2.5)])[0].successful
        assert node.config.publish_rate == 2.5
    finally:
        node.destroy_node()


def test_a_robot_file_of_every_rule_declares_the_selected_rules_and_keeps_the_others(
        context, capfd):
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter

    given = load_params_file(CONFIG / 'pioneer16.yaml') | load_params_file(
        CONFIG / 'sonar_default.yaml') | {'majority.memory': 12, 'differential.speed': 0.5}
    node = MapperNode(context=context,
                      parameter_overrides=[Parameter(n, value=v) for n, v in given.items()])
    try:
        assert '[WARN]' not in capfd.readouterr().err
        declared = set(node.get_parameters_by_prefix(''))
        assert declared == set(node_parameters('differential')) | set(RCLPY_PARAMETERS)
        assert node.config.rule_params.speed == 0.5
        # A new rule: its parameters declared, as the file gave them; the old rule's not.
        assert node.set_parameters([Parameter('rule', value='majority')])[0].successful
        assert node.get_parameter('majority.memory').value == 12
        assert node.config.rule_params.memory == 12
        assert not node.has_parameter('differential.speed')
        assert node.set_parameters([Parameter('majority.memory', value=14)])[0].successful
        # Back again: each rule's values as they were last set.
        assert node.set_parameters([Parameter('rule', value='differential')])[0].successful
        assert node.get_parameter('differential.speed').value == 0.5
        assert node.set_parameters([Parameter('rule', value='majority')])[0].successful
        assert node.config.rule_params.memory == 14
    finally:
        node.destroy_node()


def test_the_managed_node_takes_parameters_before_configure_and_checks_them_then(context):
    from dyngrid_ros.nodes.mapper import ManagedMapperNode
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    node = ManagedMapperNode(context=context)
    try:
        assert node.config is None and node.mapper is None
        assert node.get_parameters_by_prefix('majority') == {}
        assert node.set_parameters([Parameter('rule', value='majority')])[0].successful
        assert node.set_parameters([Parameter('majority.memory', value=5)])[0].successful
        # Accepted unconfigured, refused by configure: memory 5 < saturation_th 8.
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node.config is None and node.mapper is None
        assert node.set_parameters([Parameter('majority.saturation_th', value=4)])[0].successful
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.config.rule_params.memory == 5 and node.mapper is not None
    finally:
        node.destroy_node()


def test_another_rules_bad_value_in_a_file_is_refused_at_start_up(context):
    from dyngrid_ros.nodes.mapper import MapperNode, StartupError
    from rclpy.parameter import Parameter

    with pytest.raises(StartupError, match='majority.noise_th=20, majority.saturation_th=8'):
        MapperNode(context=context, parameter_overrides=[Parameter('majority.noise_th',
                                                                   value=20)])


@pytest.mark.parametrize('override, words', [
    (('size', -1.0), ['size=-1.0', 'out of range']),
    (('differential.speed', 1.5), ['differential.speed=1.5', '(0.0, 1.0]']),
    (('majority.memory', 2000), ['majority.memory=2000', '[1, 1000]']),
    (('resolution', True), ['resolution=True', 'wrong type', 'a number']),
    (('sensor_x', ['a'] * 16), ['sensor_x=', 'wrong type', 'a list of numbers']),
    (('sonar.beam', 'pencil'), ["sonar.beam='pencil'", "'cone'"]),
])
def test_bad_value_at_start_up_in_process(override, words, context):
    from dyngrid_ros.nodes.mapper import MapperNode, StartupError
    from rclpy.parameter import Parameter

    with pytest.raises(StartupError) as error:
        name, value = override
        MapperNode(context=context, parameter_overrides=[Parameter(name, value=value)])
    text = str(error.value)
    assert '\n' not in text
    assert all(w in text for w in words), text


def test_integers_are_taken_where_doubles_are_declared(context):
    # As ROS users write them: -p resolution:=1, sensor_x:=[0, 1, ...].
    from dyngrid_ros.nodes.mapper import MapperNode
    from rclpy.parameter import Parameter

    given = [Parameter('resolution', value=1), Parameter('size', value=20),
             Parameter('sensor_x', value=[0] * 16)]
    node = MapperNode(context=context, parameter_overrides=given)
    try:
        assert node.config.resolution == 1.0 and node.config.size == 20.0
        assert node.get_parameter('resolution').type_ == Parameter.Type.DOUBLE
        assert node.get_parameter('resolution').value == 1.0
        assert [s.x for s in node.config.sensors] == [0.0] * 16
        # At run time too (ros2 param set /dyngrid_mapper resolution 2).
        assert node.set_parameters([Parameter('resolution', value=2)])[0].successful
        assert node.config.resolution == 2.0
        assert node.get_parameter('resolution').type_ == Parameter.Type.DOUBLE
        refused = node.set_parameters([Parameter('resolution', value='fine')])[0]
        assert not refused.successful
    finally:
        node.destroy_node()


@pytest.mark.parametrize('given, words', [
    ({'majoraty.memory': 3, 'no_such_thing': 1},
     'unknown parameters majoraty.memory (did you mean majority.memory?), no_such_thing: '
     'refused'),
    ({'memory': 12}, 'unknown parameter memory (did you mean majority.memory?): refused'),
])
def test_a_misspelt_parameter_is_refused_with_the_name_it_is_close_to(given, words, context):
    from dyngrid_ros.nodes.mapper import MapperNode, StartupError
    from rclpy.parameter import Parameter

    with pytest.raises(StartupError) as error:
        MapperNode(context=context,
                   parameter_overrides=[Parameter(n, value=v) for n, v in given.items()])
    assert words in str(error.value) and 'config/pioneer16.yaml' in str(error.value)


def test_malformed_messages_in_process(context):
    from dyngrid_ros.nodes.mapper import MapperNode
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range

    node = MapperNode(context=context)
    try:
        now = time.time_ns()

        def odom(q: tuple[float, float, float, float], x: float = 0.0) -> Odometry:
            msg = Odometry()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 10**9)
            msg.pose.pose.position.x = x
            o = msg.pose.pose.orientation
            o.x, o.y, o.z, o.w = q
            return msg

        def reading(r: float, fov: float = 0.5) -> Range:
            msg = Range(range=r, field_of_view=fov, min_range=0.1, max_range=5.0)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now + 1000, 10**9)
            return msg

        node.on_range(3, reading(1.0))
        node.on_odometry(odom((0.0, 0.0, 0.0, 0.0)))
        node.on_odometry(odom((0.0, 0.0, math.nan, 1.0)))
        node.on_odometry(odom((0.0, 0.0, 0.0, 1.0), x=math.nan))
        assert node.mapper.pose is None
        # Not normalised: normalised, and its yaw kept (90 degrees here).
        node.on_odometry(odom((0.0, 0.0, 2.0, 2.0)))
        assert node.mapper.pose.yaw == pytest.approx(math.pi / 2)
        for r, fov in ((math.nan, 0.5), (1.0, 0.0), (1.0, -1.0), (0.01, 0.5), (1.0, 0.5)):
            node.on_range(3, reading(r, fov))
        counts = node.mapper.counts
        assert (counts['no_odometry'], counts['nan'], counts['bad_fov'], counts['below_min'],
                counts['echo']) == (1, 1, 2, 1, 1)
        values = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
        assert values['odometry.bad_quaternion'] == '2'
        assert values['odometry.not_finite'] == '1'
        assert values['odometry.normalised'] == '1'
        assert values['readings applied'] == '1' and values['readings dropped'] == '5'
        # One odometry from the past is dropped; three in a row are time going back.
        node.on_odometry(odom((0.0, 0.0, 0.0, 1.0), x=0.5))
        now -= 100 * 10**9
        node.on_odometry(odom((0.0, 0.0, 0.0, 1.0)))

        def time_jumps() -> str:
            values = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
            return values['fresh grids by time going back']

        assert node.mapper.pose.x == 0.5 and time_jumps() == '0'
        for _ in range(2):
            now += 10**8
            node.on_odometry(odom((0.0, 0.0, 0.0, 1.0), x=0.25))
        assert node.mapper.pose.x == 0.25 and time_jumps() == '1'
        assert node.mapper.counts['odom_out_of_order'] == 3   # the third confirmed it
        sensors = node.diagnostics().status[1:-1]           # the last: the clock
        assert len(sensors) == 16
        assert sensors[3].level == sensors[3].OK and sensors[0].level == sensors[0].WARN
    finally:
        node.destroy_node()


def test_a_robot_clock_set_apart_is_mapped_and_reported(context, capfd):
    from dyngrid_ros.core.clock import SETTLE_COUNT
    from dyngrid_ros.nodes.mapper import MapperNode
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range

    ahead = 1335 * 10**9                    # the robot's clock, 22 minutes ahead of the node's
    node = MapperNode(context=context)
    try:
        def stamped(msg):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns() + ahead,
                                                                    10**9)
            return msg

        for _ in range(SETTLE_COUNT + 3):
            odom = stamped(Odometry())
            odom.pose.pose.orientation.w = 1.0
            node.on_odometry(odom)
        node.on_range(3, stamped(Range(range=1.0, field_of_view=0.5, min_range=0.1,
                                       max_range=5.0)))
        counts = node.mapper.counts
        # Refused while the offset settles, as before; then mapped on the stamps.
        assert counts['odom_future'] == SETTLE_COUNT - 1 and counts['odom'] == 4
        assert counts['echo'] == 1
        clock = node.diagnostics().status[-1]
        assert clock.name.endswith(': clock') and clock.level == clock.WARN
        assert clock.message.startswith('clock: the header stamps of odom are 1335.0')
        assert "s ahead of the node's clock" in clock.message
        values = {kv.key: kv.value for kv in clock.values}
        assert float(values['odometry stamp offset (s)']) == pytest.approx(1335.0, abs=0.1)
        said = [ln for ln in capfd.readouterr().err.splitlines() if 'clock: the header' in ln]
        assert len(said) == 1
    finally:
        node.destroy_node()


def test_one_range_topic_for_the_ring_told_apart_by_frame_id(context, capfd):
    from dyngrid_ros.nodes.mapper import MapperNode
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Range

    frames = [f'sonar_{i}_link' for i in range(16)]
    node = MapperNode(context=context, parameter_overrides=[
        Parameter('sonar_topics', value=['sonars']), Parameter('sonar_frames', value=frames)])
    try:
        assert [s.topic_name for s in node._sonar_subs] == ['/sonars']
        now = time.time_ns()
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(now, 10**9)
        odom.pose.pose.orientation.w = 1.0
        node.on_odometry(odom)
        for frame in ('sonar_5_link', 'bumper', 'bumper'):
            msg = Range(range=1.0, field_of_view=0.5, min_range=0.1, max_range=5.0)
            msg.header.stamp = odom.header.stamp
            msg.header.frame_id = frame
            node.on_ring_range(msg)
        assert node.mapper.counts['echo'] == 1 and node._per_sensor[5] == 1
        status = node.diagnostics().status
        values = {kv.key: kv.value for kv in status[0].values}
        assert values['dropped.unknown_frame'] == '2'
        assert status[6].name.endswith(': sonars[sonar_5_link]')
        assert status[6].message == 'receiving'
        said = [ln for ln in capfd.readouterr().err.splitlines() if "frame 'bumper'" in ln]
        assert len(said) == 1
    finally:
        node.destroy_node()
    with pytest.raises(Exception, match='with sonar_frames, expected the one Range topic'):
        MapperNode(context=context, parameter_overrides=[Parameter('sonar_frames', value=frames)])
