"""The kind of thing behind each ground-truth change of a simulated scene."""

from __future__ import annotations

import json
import math

from dyngrid_ros.sim.event_kinds import EventKinds, OTHER
import numpy as np
import pytest

START = 1_767_225_600.0     # the simulator's first stamp (s)
TOL = 0.05


def _info(scene: str, duration: float, *, drift: bool = False) -> dict:
    settings = {'scene': scene, 'duration': duration, 'seed': 1, 'drift': drift}
    return {'custom_data': {'dyngrid.simulate': json.dumps(settings)},
            'start_ns': int(START * 1e9)}


def test_the_corridor_door_person_and_walls():
    kinds = EventKinds.from_bag_info(_info('corridor', 120.0))
    scene = kinds.scene
    door = scene.world.doors[0]
    # The closed leaf's middle as the door opens (10-12 s): a cell it leaves.
    leaf = door.segments(np.array([10.0]))[0]
    on_leaf = [(leaf[0] + leaf[2]) / 2, (leaf[1] + leaf[3]) / 2]
    # The person in mid-crossing, and a point of the right-hand wall far from both.
    crossing = scene.events['crossings'][0]
    person = scene.world.people[0].positions(np.array([crossing]))[0, :2].tolist()
    wall = [1.0, -1.025]
    assert list(kinds(np.array([on_leaf, wall]), START + 10.0, START + 10.5, None, TOL)) == \
        ['door', OTHER]
    assert list(kinds(np.array([person]), START + crossing - 0.5, START + crossing, None,
                      TOL)) == ['person']
    # Long after the crossing the person has gone: the same point is no one's change.
    assert list(kinds(np.array([person]), START + crossing + 10, START + crossing + 10.5, None,
                      TOL)) == [OTHER]


def test_a_box_that_leaves_and_one_that_stays():
    kinds = EventKinds.from_bag_info(_info('arrive_leave', 120.0))
    leaving = kinds.scene.events['leaving_box']
    corner = kinds.scene.world.boxes[2]            # stands all along: never a change
    face = [leaving.cx - leaving.width / 2, leaving.cy]
    t = kinds.scene.events['leave']
    assert list(kinds(np.array([face, [corner.cx, corner.cy]]), START + t - 0.5, START + t,
                      None, TOL)) == ['box', OTHER]


def test_with_drift_the_cells_are_taken_into_the_world():
    kinds = EventKinds.from_bag_info(_info('corridor', 120.0, drift=True))
    t = 10.5
    tx, ty, tyaw = (float(a) for a in kinds.scene.truth.at(np.array(t)))
    odom = (tx + 2.0, ty - 0.3, tyaw + 0.2)          # where the drifting odometry puts it
    leaf = kinds.scene.world.doors[0].segments(np.array([10.0]))[0]
    world = np.array([(leaf[0] + leaf[2]) / 2, (leaf[1] + leaf[3]) / 2])
    delta = odom[2] - tyaw
    c, s = math.cos(delta), math.sin(delta)
    rel = world - (tx, ty)
    in_odom = np.array([odom[0] + c * rel[0] - s * rel[1], odom[1] + s * rel[0] + c * rel[1]])
    assert list(kinds(in_odom[None], START + t - 0.5, START + t, odom, TOL)) == ['door']
    # The same cell read as if odometry were the world is off the leaf.
    assert list(kinds(in_odom[None], START + t - 0.5, START + t, None, TOL)) != ['door']


@pytest.mark.parametrize('custom', [{}, {'dyngrid.simulate': 'not json'},
                                    {'dyngrid.simulate': json.dumps({'scene': 'moon',
                                                                     'duration': 10})}])
def test_other_bags_have_no_kinds(custom):
    assert EventKinds.from_bag_info({'custom_data': custom, 'start_ns': 0}) is None


def test_the_scene_is_rebuilt_for_the_bags_own_duration_and_drift():
    # The person crosses twice in 60 s, four times in 180 s (a crossing every ~30-50 s).
    short = EventKinds.from_bag_info(_info('corridor', 60.0))
    long = EventKinds.from_bag_info(_info('corridor', 180.0, drift=True))
    assert len(short.scene.events['crossings']) == 2
    assert all(0.0 < t < 60.0 for t in short.scene.events['crossings'])
    assert len(long.scene.events['crossings']) == 4
    assert (short.drift, long.drift) == (False, True)
