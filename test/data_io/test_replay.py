"""Offline replay: the node's timer schedule on bag time, message routing, bad topics."""

from __future__ import annotations

import math

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import GridMessage
from dyngrid_ros.data_io.bagio import bag_info, odometry_msg, range_msg, read_messages
from dyngrid_ros.data_io.replay import (MapFrame, replay, replay_messages, ReplayError,
                                        resolve_topic, TopicPlan, TruthFrame)
import numpy as np
import pytest
from scene_bags import scene_bag

SEC = 1_000_000_000
# Deliberately not a multiple of the periods: the phase comes from the clock (k * period).
T0 = 1_000 * SEC + 50_000_000


class RecordingMapper:
    """Stands in for the Mapper and records every call, in order."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def add_reading(self, reading):
        self.calls.append(('range', reading.stamp, *reading[:1], *reading[2:]))
        return 'echo'

    def add_odometry_message(self, stamp, x, y, qx, qy, qz, qw, *, clock=None):
        self.calls.append(('odom', stamp, x, y, (qx, qy, qz, qw), clock))
        self.pose = (x, y, 0.0)
        return None

    def forget(self):
        self.calls.append(('forget',))

    def occupancy(self, stamp=None):
        self.calls.append(('publish',))
        return GridMessage(0.0, 0.0, 0.05, 2, 2, np.full(4, -1, np.int8))


def _stream(n: int, step_ns: int, *, start: int = T0) -> list[tuple[str, int, object]]:
    out = []
    for k in range(n):
        t = start + k * step_ns
        if k % 2 == 0:
            out.append(('/odom', t, odometry_msg(t, 0.0, 0.0, 0.0, 0.0, 0.0)))
        else:
            out.append((f'/sonar_{k % 16}', t, range_msg(t, 's', 1.0, 0.5, 0.1, 5.0)))
    return out


def test_timers_fire_at_multiples_of_their_period_on_bag_time():
    config = MapperConfig(publish_rate=10.0, forgetting_period=1.0)
    messages = _stream(60, 40_000_000)  # 2.36 s, a message at every whole 200 ms
    mapper = RecordingMapper()
    frames = list(replay_messages(messages, config, mapper=mapper))
    last = messages[-1][1]
    period, forget = SEC // 10, SEC
    want_publish = [k * period for k in range(T0 // period + 1, last // period + 1)]
    assert [f.stamp_ns for f in frames] == want_publish
    # Replay the calls against the message times: every deadline fires after all messages
    # logged before or at it and before any later one; at equal deadlines publish, then forget.
    times = iter(want_publish)
    forgets = iter(k * forget for k in range(T0 // forget + 1, last // forget + 1))
    clock = None
    n_forget = 0
    for call in mapper.calls:
        if call[0] == 'publish':
            clock = next(times)
        elif call[0] == 'forget':
            deadline = next(forgets)
            assert deadline == clock, 'forgetting at a whole second follows that publish'
            n_forget += 1
        else:
            stamp_ns = round(call[1] * SEC)
            if clock is not None:
                assert stamp_ns > clock
    assert n_forget == len(range(T0 // forget + 1, last // forget + 1)) == 2
    assert next(times, None) is None


def test_a_message_at_a_deadline_is_applied_before_that_deadline_fires():
    config = MapperConfig(publish_rate=10.0)
    t = 1_000 * SEC
    messages = [('/odom', t, odometry_msg(t, 0, 0, 0, 0, 0)),
                ('/odom', t + 100_000_000, odometry_msg(t + 100_000_000, 0, 0, 0, 0, 0)),
                ('/sonar_0', t + 100_000_000, range_msg(t + 100_000_000, 's', 1.0, 0.5, 0.1, 5))]
    mapper = RecordingMapper()
    frames = list(replay_messages(messages, config, mapper=mapper))
    assert [f.stamp_ns for f in frames] == [t + 100_000_000]
    assert [c[0] for c in mapper.calls] == ['odom', 'odom', 'range', 'publish']


def test_readings_go_to_the_sensor_of_their_topic_and_odometry_as_it_comes():
    config = MapperConfig.from_parameters({'sonar_topics': ['front', '/robot/back'],
                                           'sensor_x': [0.1, -0.1], 'sensor_y': [0.0, 0.0],
                                           'sensor_yaw': [0.0, math.pi],
                                           'odom_topic': 'wheel/odom'})
    plan = TopicPlan.from_config(config)
    assert plan.sonars == {'/front': 0, '/robot/back': 1}
    assert plan.odom == '/wheel/odom'
    t = T0
    messages = [('/wheel/odom', t, odometry_msg(t, 1.0, 2.0, 2.5, 0, 0)),
                ('/robot/back', t + 1, range_msg(t + 1, 's', 1.5, 0.3, 0.2, 4.0)),
                ('/front', t + 2, range_msg(t + 2, 's', 0.7, 0.4, 0.1, 5.0)),
                ('/sonar_0', t + 3, range_msg(t + 3, 's', 0.7, 0.4, 0.1, 5.0))]
    mapper = RecordingMapper()
    list(replay_messages(messages, config, plan=plan, mapper=mapper))
    odom, back, front = mapper.calls
    # The pose as it comes, with the log time as the clock (the mapper's policy decides).
    assert odom[2:4] == (1.0, 2.0) and odom[5] == pytest.approx(t / SEC)
    assert odom[4] == pytest.approx((0.0, 0.0, math.sin(1.25), math.cos(1.25)))
    assert back[2] == 1 and back[3:] == pytest.approx((1.5, 0.3, 0.2, 4.0))
    assert front[2] == 0 and front[1] == pytest.approx((t + 2) / SEC)


def test_resolve_topic():
    assert resolve_topic('sonar_0') == '/sonar_0'
    assert resolve_topic('/abs') == '/abs'
    assert resolve_topic('odom', '/robot1') == '/robot1/odom'


def test_wrong_type_and_missing_topics_are_refused():
    config = MapperConfig()
    t = T0
    wrong = [('/odom', t, range_msg(t, 's', 1.0, 0.5, 0.1, 5.0))]
    with pytest.raises(ReplayError, match=r'/odom has type sensor_msgs/msg/Range, expected '
                                          r'nav_msgs/msg/Odometry'):
        list(replay_messages(wrong, config, mapper=RecordingMapper()))
    no_odom = [('/sonar_0', t, range_msg(t, 's', 1.0, 0.5, 0.1, 5.0))]
    with pytest.raises(ReplayError, match='no odometry'):
        list(replay_messages(no_odom, config, mapper=RecordingMapper()))
    no_sonar = [('/odom', t, odometry_msg(t, 0, 0, 0, 0, 0))]
    with pytest.raises(ReplayError, match='no sonar messages'):
        list(replay_messages(no_sonar, config, mapper=RecordingMapper()))
    with pytest.raises(ReplayError, match='no sonar messages'):
        TopicPlan.from_config(config).check({'/odom': 'nav_msgs/msg/Odometry',
                                             '/sonar_0': 'sensor_msgs/msg/Range'},
                                            {'/odom': 5, '/sonar_0': 0})
    with pytest.raises(ReplayError, match='/ground_truth has type'):
        TopicPlan.from_config(config).check({'/odom': 'nav_msgs/msg/Odometry',
                                             '/ground_truth': 'sensor_msgs/msg/Range'})


@pytest.mark.parametrize('scene', ['static', 'corridor', 'arrive_leave'])
def test_replay_of_a_simulated_bag(scene, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, scene)
    info = bag_info(bag)
    config = MapperConfig.from_parameters({'rule': 'majority'})
    frames = list(replay(bag, config))
    maps = [f for f in frames if isinstance(f, MapFrame)]
    truths = [f for f in frames if isinstance(f, TruthFrame)]
    period = SEC // 10
    assert len(maps) == info['end_ns'] // period - info['start_ns'] // period
    assert len(truths) == info['topics']['/ground_truth']['count']
    assert [f.stamp_ns for f in frames] == sorted(f.stamp_ns for f in frames)
    n = config.cells_per_side
    last = maps[-1].grid
    assert (last.width, last.height, len(last.data)) == (n, n, n * n)
    assert last.data.min() >= -1 and last.data.max() <= 100
    assert np.count_nonzero(last.data >= 0) > n * n // 20, 'a map after a whole log is not empty'
    assert maps[-1].pose is not None
    # Header stamps are the newest applied reading's, never later than the publish time.
    assert all(f.header_ns <= f.stamp_ns for f in maps)
    with read_messages(bag, {'/odom': 'nav_msgs/msg/Odometry'}) as messages:
        x, y = [(m.pose.pose.position.x, m.pose.pose.position.y) for *_, m in messages][-1]
    # The window is centred on the robot (its cell is the centre cell).
    assert abs(last.origin_x + n * last.resolution / 2 - x) <= last.resolution
    assert abs(last.origin_y + n * last.resolution / 2 - y) <= last.resolution


def test_replay_is_deterministic(tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    config = MapperConfig.from_parameters({'rule': 'differential'})
    one = [f.grid.data.copy() for f in replay(bag, config) if isinstance(f, MapFrame)]
    two = [f.grid.data.copy() for f in replay(bag, config) if isinstance(f, MapFrame)]
    assert len(one) == len(two) and all(np.array_equal(a, b) for a, b in zip(one, two))
