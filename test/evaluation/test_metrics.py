"""Scene metrics: resampling, map quality, scene TSO/TSH, on hand-made runs and on scenes."""

from __future__ import annotations

import json

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import GridMessage
from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.replay import replay, TruthGrid
from dyngrid_ros.evaluation.scene import (LatencyStats, MetricsConfig, resample_truth,
                                          SceneMetrics, SceneScorer)
import numpy as np
import pytest
from scene_bags import scene_bag

RES = 0.1
N = 20          # a 2 m x 2 m window at 0.1 m, origin (-1, -1), robot at the centre
ORIGIN = -1.0
POSE = (0.0, 0.0, 0.0)


def _truth(occupied: list[tuple[float, float]], *, res: float = RES, n: int = N,
           origin: float = ORIGIN) -> TruthGrid:
    data = np.zeros((n, n), np.int8)
    for x, y in occupied:
        data[int((y - origin) // res), int((x - origin) // res)] = 100
    return TruthGrid(origin, origin, res, n, n, data.ravel())


def _map(values: dict[tuple[float, float], int], *, fill: int = 0) -> GridMessage:
    data = np.full((N, N), fill, np.int8)
    for (x, y), v in values.items():
        data[int((y - ORIGIN) // RES), int((x - ORIGIN) // RES)] = v
    return GridMessage(ORIGIN, ORIGIN, RES, N, N, data.ravel())


# A 2 x 2 box with its near face at x = 0.5; seen from the robot, the x = 0.6 column hides
# behind the x = 0.5 one.
BOX = [(0.55, 0.05), (0.55, 0.15), (0.65, 0.05), (0.65, 0.15)]
FACE = BOX[:2]


def _run(truth_at, map_at, *, end: float = 10.0, config: MetricsConfig | None = None,
         kinds=None) -> SceneMetrics:
    """Truth frames at 2 Hz, map frames at 10 Hz, from t = 0 to ``end``."""
    scorer = SceneScorer(config, kinds=kinds)
    for k in range(int(round(end * 10)) + 1):
        t = k / 10
        if k % 5 == 0:
            scorer.add_truth(t, truth_at(t), POSE)
        scorer.add_map(t, map_at(t), POSE)
    return scorer.result()


def test_resampling_onto_finer_cells_and_outside_the_truth():
    truth = _truth([(0.55, 0.05)])
    # Map at 0.05 m, 4 x 4 cells from (0.5, 0.0): the first 2 x 2 lie in the truth cell.
    index = resample_truth(0.5, 0.0, 0.05, 4, 4, truth).reshape(4, 4)
    cell = 10 * N + 15
    assert (index[:2, :2] == cell).all()
    assert index[0, 2] == cell + 1 and index[2, 0] == cell + N
    outside = resample_truth(0.95, 0.95, 0.05, 2, 2, truth)  # right/top edge of the truth
    assert outside[0] == N * N - 1 and (outside[1:] == N * N).all()


def test_a_perfect_map_and_an_inverted_one():
    truth = _truth(BOX)
    perfect = _run(lambda t: truth, lambda t: _map(dict.fromkeys(BOX, 100)))
    assert perfect.occupied_precision == 1.0 and perfect.occupied_recall == 1.0
    assert perfect.false_free_rate == 0.0
    assert perfect.occupied_fraction == pytest.approx(len(BOX) / (N * N))
    wrong = _run(lambda t: truth, lambda t: _map({(-0.55, 0.05): 100}))
    assert wrong.occupied_precision == 0.0 and wrong.occupied_recall == 0.0
    assert wrong.false_free_rate == 1.0
    unknown = _run(lambda t: truth, lambda t: _map({}, fill=-1))
    assert unknown.cells_evaluated == 0 and unknown.occupied_precision is None


def test_face_rates_count_only_the_faces_a_sonar_can_meet():
    # A solid 3 x 3 box: from the robot only its near face (x = 0.55) is seen; the
    # centre is inside, the far cells hide behind the near face.
    box = [(x, y) for x in (0.55, 0.65, 0.75) for y in (0.05, 0.15, 0.25)]
    truth = _truth(box)
    inside_free = dict.fromkeys(box, 100)
    inside_free[(0.65, 0.15)] = 0
    m = _run(lambda t: truth, lambda t: _map(inside_free))
    assert m.false_free_rate == pytest.approx(1 / 9)
    assert m.face_false_free == 0.0 and m.face_recall == 1.0
    face_free = dict.fromkeys(box, 100)
    for y in (0.05, 0.15, 0.25):
        face_free[(0.55, y)] = 0
    m = _run(lambda t: truth, lambda t: _map(face_free))
    assert m.false_free_rate == pytest.approx(3 / 9)
    assert m.face_false_free == 1.0 and m.face_recall == 0.0


def test_scene_tso_and_tsh_are_the_time_until_the_map_agrees():
    def truth_at(t):  # the box arrives at 3 s and leaves at 7 s
        return _truth(BOX if 3.0 <= t < 7.0 else [])

    def map_at(t):  # the map shows it from 4.2 s and the hole from 7.5 s
        return _map(dict.fromkeys(BOX, 100) if 4.2 <= t < 7.5 else {})

    m = _run(truth_at, map_at)
    # Only the face is in view after the arrival (TSO) and before the departure (TSH).
    assert m.tso.events == m.tso.shown == len(FACE)
    assert m.tso.median == pytest.approx(1.2) and m.tso.p90 == pytest.approx(1.2)
    assert m.tsh.events == m.tsh.shown == len(FACE)
    assert m.tsh.median == pytest.approx(0.5)


def test_never_and_brief_changes():
    def truth_at(t):  # a long stay from 2 s, and a brief one (0.5 s) of another cell
        cells = list(FACE) if t >= 2.0 else []
        return _truth(cells + ([(-0.45, 0.05)] if 5.0 <= t < 5.5 else []))

    m = _run(truth_at, lambda t: _map({}))
    # The map never agrees; the brief change does not count, whatever the map does.
    assert (m.tso.events, m.tso.shown, m.tso.never) == (len(FACE), 0, len(FACE))
    assert m.tso.median is None and m.tso.p90 is None
    m = _run(truth_at, lambda t: _map({(-0.45, 0.05): 100}))
    assert m.tso.events == len(FACE)


def test_a_cell_hidden_when_it_changes_is_counted_from_when_it_comes_into_view():
    blocker = [(0.35, 0.05)]

    def truth_at(t):  # a box behind a blocker, the blocker goes at 5 s
        return _truth(FACE + (blocker if t < 5.0 else []))

    def map_at(t):
        return _map({FACE[0]: 100} if t >= 5.3 else {})

    # The box face is there from the start (no change), so only the blocker's leaving is an
    # event: the face cell behind it was hidden and does not count before it was seen.
    m = _run(truth_at, map_at)
    assert m.tso.events == 0
    assert m.tsh.events == 1 and m.tsh.median == 0.0  # map shows the blocker cell free at once


def test_latency_stats_quantiles_with_never():
    s = LatencyStats.from_latencies([1.0, 2.0, 3.0, None])
    assert (s.events, s.shown, s.never) == (4, 3, 1)
    assert s.median == pytest.approx(2.5) and s.p90 is None and s.mean_shown == 2.0
    assert LatencyStats.from_latencies([]).median is None


def test_metrics_round_trip_through_json():
    m = _run(lambda t: _truth(BOX), lambda t: _map(dict.fromkeys(BOX, 100)))
    again = SceneMetrics.from_dict(json.loads(m.to_json()))
    assert again == m


# A door cell in front of the robot, a person cell behind it (both in view).
DOOR, PERSON = (0.55, 0.05), (-0.45, 0.05)


def _by_place(xy, t_before, t_after, pose, tolerance):
    """Name an event by where it is: the door ahead, a person behind."""
    assert t_after - t_before == pytest.approx(0.5) and pose == POSE and tolerance == RES
    return ['door' if x > 0 else 'person' for x, _ in xy]


def test_events_counted_by_kind_and_in_the_totals():
    def truth_at(t):  # the door closes at 2 s and opens at 6 s; a person stands 4-8 s
        return _truth(([DOOR] if 2.0 <= t < 6.0 else []) + ([PERSON] if 4.0 <= t < 8.0 else []))

    def map_at(t):  # the door shown 1 s late, its opening 0.5 s late; the person never
        return _map({DOOR: 100} if 3.0 <= t < 6.5 else {})

    m = _run(truth_at, map_at, kinds=_by_place)
    door, person = m.kinds['door'], m.kinds['person']
    assert list(m.kinds) == ['door', 'person']
    assert (door['tso'].events, door['tso'].median) == (1, pytest.approx(1.0))
    assert (door['tsh'].events, door['tsh'].median) == (1, pytest.approx(0.5))
    assert (person['tso'].events, person['tso'].never) == (1, 1)
    assert person['tsh'].events == 1 and person['tsh'].median == 0.0   # shown free all along
    assert m.tso.events == door['tso'].events + person['tso'].events == 2
    assert m.tsh.events == 2 and m.tso.never == 1
    assert SceneMetrics.from_dict(json.loads(m.to_json())) == m
    # Without a labeller, the same totals and no kinds.
    plain = _run(truth_at, map_at)
    assert plain.kinds == {} and (plain.tso, plain.tsh) == (m.tso, m.tsh)


# -- on the simulated scenes ---------------------------------------------------------

_SCORES: dict[tuple[str, str], SceneMetrics] = {}


def _scores(factory, scene: str, rule: str) -> SceneMetrics:
    if (scene, rule) not in _SCORES:
        bag = scene_bag(factory, scene)
        scorer = SceneScorer()
        for frame in replay(bag, MapperConfig.from_parameters({'rule': rule})):
            scorer.add(frame)
        _SCORES[scene, rule] = scorer.result()
    return _SCORES[scene, rule]


@pytest.mark.parametrize('rule', list(RULES))
@pytest.mark.parametrize('scene', ['static', 'corridor', 'arrive_leave'])
def test_every_rule_maps_every_scene_better_than_chance(scene, rule, tmp_path_factory):
    m = _scores(tmp_path_factory, scene, rule)
    assert m.frames > 0 and m.truth_frames > 0 and m.cells_evaluated > 0
    # A map that marked cells occupied at random would have a precision equal to the
    # fraction of truly occupied cells (about 7 % here). The sonar arc smears each echo over
    # the whole arc, so precision stays far from 1 (measured 0.25-0.8), but every rule must
    # clearly beat chance.
    assert m.occupied_precision >= 2 * m.occupied_fraction
    # Lost echoes at grazing incidence come back as max range and clear whole cones through
    # the walls, so many truly occupied cells are shown free. These bags are the same on
    # every run (seeded): measured, recall 0.07-0.56 and false-free rate 0.08-0.68 over
    # every rule and scene; a map that never marks an obstacle, or clears every one,
    # is outside both bounds.
    assert m.occupied_recall >= 0.05
    assert m.false_free_rate <= 0.8


@pytest.mark.parametrize('rule', ['differential', 'majority'])
def test_dynamic_rules_show_the_box_leaving_and_arriving(rule, tmp_path_factory):
    m = _scores(tmp_path_factory, 'arrive_leave', rule)
    # The box faces in view when it leaves and the new box's faces when it arrives. With a
    # sonar fired every 0.32 s, the rules need a few readings (differential: saturation and
    # sequence, majority: |S| > noise_th): a few seconds at most (measured 1-3.5 s).
    assert m.tsh.events > 0 and m.tso.events > 0
    assert m.tsh.median is not None and m.tsh.median < 4.0
    assert m.tsh.never == 0
    assert m.tso.median is not None and m.tso.median < 6.0


def test_clamped_probabilistic_takes_measurably_longer(tmp_path_factory):
    slow = _scores(tmp_path_factory, 'arrive_leave', 'probabilistic')
    # The box stood for 20 s, so the log-odds of its faces sit at the clamp
    # (logit(1 - 1e-7) = 16.1); each emptiness reading takes off only logit(0.7) = 0.85, about
    # 20 readings before the map shows the hole, against 4-7 for the dynamic rules. The paper's
    # claim, on a scene: at least twice as long (measured 3-6x), or never.
    for rule in ('differential', 'majority'):
        fast = _scores(tmp_path_factory, 'arrive_leave', rule)
        assert slow.tsh.events == fast.tsh.events, 'every rule is scored on the same events'
        assert slow.tsh.median is None or slow.tsh.median >= 2 * fast.tsh.median
        # Arrival: the free space the new box lands on was saturated free for 26 s.
        assert slow.tso.median is None or slow.tso.median >= 1.5 * fast.tso.median
