"""Path metrics: obstacles shown under the robot and where it has just been, known cells."""

from __future__ import annotations

import math

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import GridMessage
from dyngrid_ros.data_io.replay import MapFrame, replay_messages, TopicPlan, TruthFrame
from dyngrid_ros.data_io.rosaria import range_topic_names
from dyngrid_ros.data_io.rosaria_log import read_sonar_log
from dyngrid_ros.evaluation.path import footprint_cells, PathMetricsConfig, PathScorer
import numpy as np
import pytest
from rosaria_bags import write_rosaria_bag

RES = 0.05
SIDE = 40                                    # a 2 m window


def _grid(origin: tuple[float, float], fill: int = 0) -> np.ndarray:
    return np.full((SIDE, SIDE), fill, dtype=np.int8)


def _frame(t: float, data: np.ndarray, origin: tuple[float, float], pose) -> MapFrame:
    g = GridMessage(origin[0], origin[1], RES, SIDE, SIDE, data.reshape(-1))
    return MapFrame(int(round(t * 1e9)), g, pose, int(round(t * 1e9)))


def _cell(data: np.ndarray, origin, x: float, y: float, value: int) -> None:
    data[int(math.floor((y - origin[1]) / RES)), int(math.floor((x - origin[0]) / RES))] = value


@pytest.mark.parametrize('x, y, radius', [(0.0, 0.0, 0.15), (1.23, -0.51, 0.15),
                                          (-3.01, 2.0, 0.3), (0.51, 0.52, 0.01)])
def test_footprint_cells_match_brute_force(x, y, radius):
    cells = footprint_cells(x, y, radius, RES)
    brute = {(i, j) for i in range(-100, 100) for j in range(-100, 100)
             if math.hypot((i + 0.5) * RES - x, (j + 0.5) * RES - y) <= radius}
    if not brute:
        brute = {(math.floor(x / RES), math.floor(y / RES))}
    assert {tuple(c) for c in cells} == brute
    assert len(cells) == len(brute)


def test_occupied_under_the_robot_is_counted():
    origin = (-1.0, -1.0)
    clean = _grid(origin)
    dirty = _grid(origin)
    _cell(dirty, origin, 0.02, 0.02, 100)                # under the robot
    _cell(dirty, origin, 0.6, 0.6, 100)                  # elsewhere: not on the path
    scorer = PathScorer()
    scorer.add(_frame(0.1, clean, origin, (0.0, 0.0, 0.0)))
    scorer.add(_frame(0.2, dirty, origin, (0.0, 0.0, 0.0)))
    scorer.add(_frame(0.3, dirty, origin, None))         # no pose yet: only known cells
    scorer.add(TruthFrame(0, None, None))                # ignored
    m = scorer.result()
    n = len(footprint_cells(0.0, 0.0, 0.15, RES))
    assert (m.frames, m.frames_with_pose, m.footprint_cells) == (3, 2, 2 * n)
    assert m.footprint_occupied == 1 and m.frames_footprint_occupied == 1
    assert m.footprint_occupied_fraction == pytest.approx(1 / (2 * n))
    assert m.footprint_known_fraction == 1.0
    assert m.occupied_fraction_of_known == pytest.approx(4 / (3 * SIDE * SIDE))
    assert m.final_occupied_fraction_of_known == pytest.approx(2 / (SIDE * SIDE))
    assert m.settings['footprint_radius'] == 0.15


def test_unknown_cells_are_not_occupied_and_outside_the_window_is_unknown():
    origin = (-1.0, -1.0)
    scorer = PathScorer()
    scorer.add(_frame(0.1, _grid(origin, -1), origin, (0.0, 0.0, 0.0)))
    scorer.add(_frame(0.2, _grid(origin, 100), origin, (5.0, 5.0, 0.0)))   # off the window
    m = scorer.result()
    assert m.footprint_occupied == 0 and m.footprint_known_fraction == 0.0
    assert m.occupied_fraction_of_known == 1.0 and m.known_cells == SIDE * SIDE


def test_swept_path_checks_where_the_robot_has_just_been():
    origin = (-1.0, -1.0)
    scorer = PathScorer(PathMetricsConfig(recent=1.0))
    free = _grid(origin)
    for k in range(6):                                   # drives 0.5 m along x in 0.5 s
        scorer.add(_frame(0.1 * k, free, origin, (0.1 * k, 0.0, 0.0)))
    behind = _grid(origin)
    _cell(behind, origin, 0.12, 0.0, 100)                # where it was at t=0.1
    scorer.add(_frame(0.6, behind, origin, (0.6, 0.0, 0.0)))
    m = scorer.result()
    assert m.footprint_occupied == 0 and m.swept_occupied == 1
    assert 0 < m.swept_occupied_fraction < 0.02
    # Long after, the old path is no longer "just been".
    scorer.add(_frame(3.0, behind, origin, (0.6, 0.0, 0.0)))
    assert scorer.result().swept_occupied == 1


@pytest.mark.parametrize('kwargs', [{'footprint_radius': 0.0}, {'recent': -1.0},
                                    {'occupied_above': 101}])
def test_bad_settings(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        PathMetricsConfig(**kwargs)


def test_rosaria_log_shows_no_obstacle_under_the_robot(tmp_path):
    log = write_rosaria_bag(tmp_path / 'log.bag', duration=8.0, rear=True)
    config = MapperConfig.from_parameters({'odom_topic': '/RosAria/pose'})
    scorer = PathScorer()
    with read_sonar_log(log.path, range_topics=range_topic_names(16),
                        odom_topic='/RosAria/pose') as sonar:
        for frame in replay_messages(sonar.messages, config,
                                     plan=TopicPlan.from_config(config, truth=None)):
            scorer.add(frame)
    m = scorer.result()
    assert m.frames == 79 and m.frames_with_pose == 79
    assert m.footprint_known_fraction > 0.5
    assert m.footprint_occupied_fraction == 0.0 and m.swept_occupied_fraction == 0.0
    assert 0.01 < m.occupied_fraction_of_known < 0.5
