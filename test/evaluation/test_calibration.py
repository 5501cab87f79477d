"""The calibration objective: the forward-model likelihood, the search space, the spans."""

from __future__ import annotations

from dataclasses import replace
import math
from types import SimpleNamespace

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import RULES
from dyngrid_ros.core.sonar import SonarParams
from dyngrid_ros.data_io.bagio import open_bag
from dyngrid_ros.data_io.replay import load_messages
from dyngrid_ros.evaluation.calibration import (apply_values, CONE, default_space, default_values,
                                                evaluate, evaluate_all, ForwardScorer,
                                                load_space, OBJECTIVE, parse_span, RAYS,
                                                ReplayCache, SpanScorer, spearman, truth_score)
from dyngrid_ros.tools.process import sonar_plan
import numpy as np
import pytest
from scene_bags import scene_bag

RES, SIDE = 0.05, 200          # a 10 m window, robot at its centre facing +x


def _grid(fill: int) -> SimpleNamespace:
    return SimpleNamespace(origin_x=-5.0, origin_y=-5.0, resolution=RES, width=SIDE,
                           height=SIDE, data=np.full(SIDE * SIDE, fill, np.int8))


def _wall(grid: SimpleNamespace, x: float, value: int = 100) -> SimpleNamespace:
    data = grid.data.reshape(SIDE, SIDE).copy()
    col = int((x + 5.0) / RES)
    data[:, col] = value
    return replace_grid(grid, data.ravel())


def replace_grid(grid: SimpleNamespace, data: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(**{**vars(grid), 'data': data})


def _score(grid: SimpleNamespace, range_: float, config=None) -> float:
    scorer = ForwardScorer(config)
    scorer.add(SimpleNamespace(header_ns=0, grid=grid))
    scorer.add_reading(1, 0, range_, 0.1, 5.0, (0.0, 0.0, 0.0))
    return scorer.result().log_likelihood


def test_the_likelihood_prefers_the_map_that_predicts_the_echo():
    free = _grid(0)
    right = _wall(free, 2.0)
    wrong = _wall(free, 1.0)
    assert _score(right, 2.0) > _score(wrong, 2.0)
    assert _score(right, 2.0) > _score(free, 2.0)       # free where the echo came from


@pytest.mark.parametrize('config', [None, CONE, RAYS])
def test_the_likelihood_does_not_reward_hiding(config):
    # A map that says "unknown" everywhere loses to the one that knows, for an
    # echo and for a reading without echo.
    unknown = _grid(-1)
    known = _wall(_grid(0), 2.0)
    assert _score(known, 2.0, config) > _score(unknown, 2.0, config) + 1.0
    assert _score(_grid(0), math.inf, config) > _score(unknown, math.inf, config) + 1.0
    # Unknown in front of a known wall costs too.
    hidden = _wall(_grid(-1), 2.0)
    assert _score(known, 2.0, config) > _score(hidden, 2.0, config) + 1.0
    assert _score(known, 2.0, config) > _score(_wall(_grid(0), 1.0), 2.0, config)


def test_the_ray_mixture_does_not_ask_the_cone_to_be_empty():
    # An oblique surface occupied off the axis, nearer than the range: the sonar
    # missed it (specular), which the nearest-in-the-cone model calls improbable.
    grid = _wall(_grid(0), 2.0)
    data = grid.data.reshape(SIDE, SIDE).copy()
    data[int(5.25 / RES):int(5.45 / RES), int(6.1 / RES):int(6.3 / RES)] = 100  # 15 deg off
    oblique = replace_grid(grid, data.ravel())
    assert _score(oblique, 2.0, CONE) < _score(grid, 2.0, CONE) - 1.0
    assert _score(oblique, 2.0, RAYS) > _score(grid, 2.0, RAYS) - 0.3


def test_repeats_and_readings_before_the_first_map_are_not_scored():
    scorer = ForwardScorer()
    scorer.add_reading(1, 0, 2.0, 0.1, 5.0, (0.0, 0.0, 0.0))      # no map yet
    scorer.add(SimpleNamespace(header_ns=2, grid=_wall(_grid(0), 2.0)))
    scorer.add_reading(3, 0, 2.0, 0.1, 5.0, (0.0, 0.0, 0.0))      # a repeat of 2.0
    scorer.add_reading(4, 0, 2.01, 0.1, 5.0, (0.0, 0.0, 0.0))
    assert scorer.result().readings == 1


@pytest.mark.parametrize('config', [None, CONE, RAYS])
def test_the_cache_of_the_rays_is_keyed_by_the_window_and_the_pose(config):
    # One reading against two windows (the robot moved the map between them), and
    # two poses: what the cache gives is what a scorer without one computes.
    cache = ReplayCache()
    wall = _wall(_grid(0), 2.0)
    moved = SimpleNamespace(**{**vars(_wall(_grid(0), 1.0)), 'origin_x': -4.0})
    for grid, pose in ((wall, (0.0, 0.0, 0.0)), (moved, (0.0, 0.0, 0.0)),
                       (wall, (0.0, 0.0, 0.3)), (wall, (0.0, 0.0, 0.0))):
        for range_ in (2.0, math.inf):
            fresh, cached = ForwardScorer(config), ForwardScorer(config, cache=cache.forward)
            for scorer in (fresh, cached):
                scorer.add(SimpleNamespace(header_ns=0, grid=grid))
                scorer.add_reading(1, 0, range_, 0.1, 5.0, pose)
            assert cached.result().log_likelihood == fresh.result().log_likelihood
    assert len(cache.forward) == 6        # the last window and pose are looked up


def test_a_replay_cache_gives_the_figures_of_a_fresh_replay(tmp_path_factory):
    # Replays of one log through several configurations share a cache (the
    # trials of a search): each gives the figures a replay without it gives.
    bag = scene_bag(tmp_path_factory, 'static')
    base = MapperConfig()
    with open_bag(bag) as source:
        info = source.info()
        plan = replace(sonar_plan(base, info), truth='/ground_truth')
    messages = load_messages(bag, plan)
    start, end = info['start_ns'], info['end_ns']
    spans = [(start, start + (end - start) // 2), (start + (end - start) // 2, end + 1)]
    cache = ReplayCache()
    for values in ({}, {'sonar.arc_width': 0.35, 'differential.speed': 0.9}, {'rule': 'nav2'},
                   {}):
        config = apply_values(base, values)
        cached = evaluate(messages, config, plan, spans, truth=True, cache=cache)
        fresh = evaluate(messages, config, plan, spans, truth=True)
        assert [f.as_dict() for f in cached] == [f.as_dict() for f in fresh], values
        assert cached[0].echoes > 50 and cached[1].truth['face_coverage'] is not None
    assert len(cache) > 0


def test_the_objective_counts_an_echo_whose_axis_the_map_shows_free():
    # A wall at 2 m in front, occupied off the axis but swept free within 4 deg
    # of it: the echo test supports the echo (an arc cell is occupied), the echo
    # test on the axis contradicts it, and the objective pays for it.
    wall = _wall(_grid(0), 2.0)
    data = wall.data.reshape(SIDE, SIDE).copy()
    col, row = int(7.0 / RES), int(5.0 / RES)
    data[row - 3:row + 4, col - 3:col + 4] = 0          # +-0.15 m around the axis at 2 m
    swept = replace_grid(wall, data.ravel())
    figures = {}
    for name, grid in (('wall', wall), ('swept', swept)):
        scorer = SpanScorer(likelihood=False)
        scorer.add(SimpleNamespace(header_ns=0, grid=grid))
        scorer.add(SimpleNamespace(stamp_ns=1, sensor=0, range_=2.0, min_range=0.1,
                                   max_range=5.0, sensor_pose=(0.0, 0.0, 0.0)))
        figures[name] = scorer.result('axis_strict')
    assert figures['wall'].supported == figures['swept'].supported == 100.0
    assert figures['wall'].axis_contradicted == 0.0
    assert figures['swept'].axis_contradicted == 100.0
    assert figures['swept'].log_likelihood is None
    assert figures['wall'].objective == pytest.approx(1.0)
    assert figures['swept'].objective == pytest.approx(1.0 - 2.0)


def test_spearman():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 2, 3], [1, 2, 2, 3]) == pytest.approx(1.0)


@pytest.mark.parametrize('text, span', [('0:0.5', (0.0, 0.5)), ('0.25:1', (0.25, 1.0))])
def test_spans(text, span):
    assert parse_span(text) == span


@pytest.mark.parametrize('text', ['0.5', '0.5:0.5', '0.6:0.2', '-0.1:0.5', '0:1.5', 'a:b'])
def test_bad_spans_are_one_line_naming_the_option(text):
    with pytest.raises(ParamError, match='--test'):
        parse_span(text, '--test')


@pytest.mark.parametrize('rule', list(RULES))
def test_every_point_of_the_default_space_is_a_valid_configuration(rule):
    space = default_space(rule)
    assert space, rule
    assert any(d.name.startswith(f'{rule}.') for d in space)
    if rule != 'nav2':
        assert {'sonar.arc_width', 'sonar.arc_behind', 'sonar.clear_fraction'} <= {
            d.name for d in space}
    base = MapperConfig.from_parameters({'rule': rule})
    low = {d.name: d.choices[0] if d.choices else d.low for d in space}
    high = {d.name: d.choices[-1] if d.choices else d.high for d in space}
    for values in (low, high, default_values(base, space)):
        values = dict(values)
        if rule == 'majority':
            values['majority.noise_th'] = 0
        apply_values(base, values)


def test_a_rules_decay_is_searched():
    names = {d.name for d in default_space('probabilistic')}
    assert 'probabilistic.decay' in names


def test_a_space_file_narrows_and_drops(tmp_path):
    path = tmp_path / 'space.yaml'
    path.write_text('sonar.arc_width: [0.05, 0.2]\nsonar.beam: [cone]\nsonar.echo_hold: null\n'
                    'majority.memory: [3, 5]\n')
    space = {d.name: d for d in load_space(str(path), 'differential')}
    assert (space['sonar.arc_width'].low, space['sonar.arc_width'].high) == (0.05, 0.2)
    assert space['sonar.beam'].choices == ('cone',)
    assert 'sonar.echo_hold' not in space
    assert 'majority.memory' not in space          # another rule's: skipped


@pytest.mark.parametrize('text, words', [
    ('sonar.arc_width: [0.05, 20]\n', 'sonar.arc_width=20'),
    ('sonar.nope: [0, 1]\n', "'sonar.nope' is not a parameter"),
    ('sonar.beam: [cone, round]\n', 'not allowed'),
    ('sonar.arc_width: [0.3, 0.1]\n', 'empty'),
])
def test_a_bad_space_file_is_one_line(tmp_path, text, words):
    path = tmp_path / 'space.yaml'
    path.write_text(text)
    with pytest.raises(ParamError, match=words):
        load_space(str(path), 'differential')


@pytest.mark.slow
def test_the_objective_ranks_maps_as_the_ground_truth_does(tmp_path_factory):
    # A small version of the study (python -m dyngrid_ros.tools.calibration_study):
    # the objective must rank parameter sets of a simulated corridor about as its
    # ground truth does, and the hiding ones low.
    bag = scene_bag(tmp_path_factory, 'corridor')
    base = MapperConfig()
    with open_bag(bag) as source:
        info = source.info()
        plan = replace(sonar_plan(base, info), truth='/ground_truth')
    messages = load_messages(bag, plan)
    start, end = info['start_ns'], info['end_ns']
    span = (start + (end - start) // 10, end + 1)
    paper = {f'sonar.{k}': v for k, v in SonarParams.paper().as_dict().items()}
    sets = [{}, {'differential.speed': 0.02, 'differential.seq_length': 40},
            {'sonar.beam': 'axis'}, paper, {'sonar.arc_width': 0.4, 'sonar.arc_behind': 0.0},
            {'sonar.clear_fraction': 0.2, 'sonar.clear_edge': 0.2},
            {'differential.speed': 1.0, 'differential.seq_length': 1}]
    combined, chosen, truth = [], [], []
    cache = ReplayCache()
    for values in sets:
        objectives, figures = evaluate_all(messages, apply_values(base, values), plan, span,
                                           cache=cache)
        combined.append(objectives['combined'])
        chosen.append(objectives[OBJECTIVE])
        truth.append(truth_score(figures.truth))
    assert spearman(combined, truth) >= 0.5, (combined, truth)
    # The defaults beat the two that hide and the paper's model (which clears the faces).
    assert combined[0] > max(combined[1], combined[2], combined[3]), combined
    # The chosen objective: the slow rule that hides and the paper's model lose to
    # the defaults, and the paper's model loses to the ground truth's best.
    assert chosen[0] > max(chosen[1], chosen[3]), chosen
    assert chosen[int(np.argmax(truth))] > chosen[3], (chosen, truth)
