"""The echo test (dyngrid_ros.evaluation.echo) on hand-made maps and on a replayed scene."""

from __future__ import annotations

import math

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import GridMessage
from dyngrid_ros.data_io.replay import MapFrame, ReadingFrame, replay
from dyngrid_ros.evaluation.echo import arc_and_path_cells, EchoScorer, EchoTestConfig
import numpy as np
import pytest
from scene_bags import scene_bag

RES = 0.05
N = 100          # a 5 m grid with its corner at (-2.5, -2.5)
ORIGIN = -2.5


def grid_of(fill: int) -> GridMessage:
    return GridMessage(ORIGIN, ORIGIN, RES, N, N, np.full(N * N, fill, np.int8))


def cell(x: float, y: float) -> int:
    return int((y - ORIGIN) // RES) * N + int((x - ORIGIN) // RES)


def map_frame(grid: GridMessage, header_ns: int) -> MapFrame:
    return MapFrame(header_ns, grid, (0.0, 0.0, 0.0), header_ns)


def reading(stamp_ns: int, range_: float, *, sensor: int = 0, yaw: float = 0.0,
            pose: tuple | None = (0.0, 0.0, None)) -> ReadingFrame:
    if pose is not None:
        pose = (pose[0], pose[1], yaw)
    return ReadingFrame(stamp_ns, sensor, range_, 0.1, 5.0, pose, 'echo')


def score(*frames) -> object:
    scorer = EchoScorer()
    for frame in frames:
        scorer.add(frame)
    return scorer.result()


def test_arc_and_path_cells_follow_the_geometry():
    arc, path = arc_and_path_cells(0.0, 0.0, 0.0, 1.0, ORIGIN, ORIGIN, RES, N, N)
    for cells, near, far, angle in ((arc, 1.0 - 0.075, 1.0 + 0.075, 15.0),
                                    (path, 0.25, 0.75, 4.0)):
        cols, rows = cells % N, cells // N
        x = ORIGIN + (cols + 0.5) * RES
        y = ORIGIN + (rows + 0.5) * RES
        d = np.hypot(x, y)
        assert cells.size > 0
        assert (d >= near - 1e-9).all() and (d <= far + 1e-9).all()
        assert (np.degrees(np.abs(np.arctan2(y, x))) <= angle + 1e-9).all()
    assert cell(1.0, 0.0) in arc
    assert cell(0.5, 0.0) in path
    assert not set(arc) & set(path)
    # Turned by 90 degrees the arc is straight ahead in y.
    arc90, _ = arc_and_path_cells(0.0, 0.0, math.pi / 2, 1.0, ORIGIN, ORIGIN, RES, N, N)
    assert cell(0.0, 1.0) in arc90 and cell(1.0, 0.0) not in arc90


@pytest.mark.parametrize('fill, key', [(10, 'contradicted'), (-1, 'uncertain'),
                                       (50, 'uncertain')])
def test_an_arc_shown_free_is_contradicted_unknown_is_uncertain(fill, key):
    m = score(map_frame(grid_of(fill), 10), reading(20, 1.0))
    assert m.scored == 1 and getattr(m, key) == 1
    assert m.supported == 0


def test_one_occupied_arc_cell_supports_and_one_unknown_cell_is_not_a_contradiction():
    grid = grid_of(10)
    grid.data[cell(1.0, 0.0)] = 90
    assert score(map_frame(grid, 10), reading(20, 1.0)).supported == 1
    grid = grid_of(10)
    grid.data[cell(1.0, 0.0)] = -1
    assert score(map_frame(grid, 10), reading(20, 1.0)).uncertain == 1


def test_phantom_when_the_path_holds_an_obstacle():
    grid = grid_of(10)
    grid.data[cell(0.5, 0.0)] = 100
    m = score(map_frame(grid, 10), reading(20, 1.0))
    assert m.with_path == 1 and m.phantom == 1 and m.phantom_share == 1.0
    # An echo too short for a path (0.25 m .. r - 0.25 m) has none.
    m = score(map_frame(grid, 10), reading(20, 0.4))
    assert m.with_path == 0 and m.phantom_share is None


def test_the_map_just_before_the_reading_is_the_one_scored():
    free, occupied = grid_of(10), grid_of(10)
    occupied.data[cell(1.0, 0.0)] = 100
    # The occupied map is stamped at the reading: not older than it, not used.
    m = score(map_frame(free, 10), map_frame(occupied, 20), reading(20, 1.0))
    assert m.contradicted == 1
    m = score(map_frame(free, 10), map_frame(occupied, 19), reading(20, 1.0))
    assert m.supported == 1


def test_repeats_no_echo_and_unplaceable_readings_are_counted_not_scored():
    m = score(reading(5, 1.0), map_frame(grid_of(10), 10), reading(20, 1.0), reading(30, 1.0),
              reading(40, math.inf), reading(50, 5.0), reading(60, 1.2, pose=None),
              reading(70, 1.0, sensor=1), reading(80, 4.0, yaw=math.pi, pose=(-2.4, 0.0)))
    assert m.readings == 8
    assert m.before_first_map == 1       # the first, at 5
    assert m.repeats == 2                # 20 and 30 repeat sensor 0's 1.0
    assert m.echoes == 6                 # inf and 5.0 (max range) are no echo
    assert m.no_pose == 1
    assert m.outside_window == 1         # looking out of the window from its edge
    assert m.scored == 1                 # sensor 1's first 1.0


def test_shares_sum_to_one_over_a_replayed_corridor(tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'corridor')
    scorer = EchoScorer()
    kinds = set()
    for frame in replay(bag, MapperConfig(rule='majority'), readings=True):
        kinds.add(type(frame).__name__)
        scorer.add(frame)
    m = scorer.result()
    assert kinds == {'MapFrame', 'TruthFrame', 'ReadingFrame'}
    assert m.scored > 500
    assert m.supported + m.contradicted + m.uncertain == m.scored
    assert (m.scored + m.repeats + m.before_first_map + m.outside_window + m.no_pose
            == m.echoes)
    assert 0.0 <= m.phantom_share <= 1.0
    # A map that keeps nothing contradicts nothing and supports nothing.
    assert m.supported > 0


def test_config_thresholds_are_used():
    grid = grid_of(50)
    cfg = EchoTestConfig(occupied_above=50)
    scorer = EchoScorer(cfg)
    scorer.add(map_frame(grid, 10))
    scorer.add(reading(20, 1.0))
    assert scorer.result().supported == 1
