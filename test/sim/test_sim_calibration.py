"""The simulated corridor against the real Pioneer corridor log, and rough walls."""

from __future__ import annotations

import math

from dyngrid_ros.core.ring import PIONEER_16, SensorPose
from dyngrid_ros.sim.robot import drive_commands
from dyngrid_ros.sim.scenes import build_scene, SCENES
from dyngrid_ros.sim.simulator import sonar_run
from dyngrid_ros.sim.sonar_physics import fire, SonarModel
from dyngrid_ros.sim.world import Wall, World
import numpy as np
import pytest

#: The real corridor (RosAria, 8 front sonars, 66 s, fresh readings only: a value equal to
#: the same transducer's previous one is left out), per front transducer: yaw (deg) ->
#: (no-echo share in %, median echo range in m).
REAL_CORRIDOR = {90: (1.6, 1.05), 50: (2.8, 1.47), 30: (3.2, 2.27), 10: (9.6, 2.68),
                 -10: (9.7, 2.61), -30: (4.0, 1.67), -50: (1.6, 1.24), -90: (0.0, 0.99)}
#: The tolerances: share within 5 points, median within 25 %.
SHARE_POINTS = 5.0
MEDIAN_RATIO = 0.25
#: 120 s: one and a half round trips, about 375 readings per transducer (1 s to simulate).
DURATION = 120.0


def _front_table(seed: int) -> dict[int, tuple[float, float]]:
    run = sonar_run(build_scene('corridor', DURATION), DURATION, seed=seed)
    table = {}
    for i, pose in enumerate(PIONEER_16[:8]):
        r = run.ranges[run.sensors == i].astype(np.float32)
        r = r[np.concatenate([[True], r[1:] != r[:-1]])]          # fresh readings only
        echoes = r[np.isfinite(r)]
        table[round(math.degrees(pose.yaw))] = (100.0 * float(np.isposinf(r).mean()),
                                                float(np.median(echoes)))
    return table


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_corridor_matches_the_real_corridor(seed):
    table = _front_table(seed)
    assert set(table) == set(REAL_CORRIDOR)
    errors = []
    for yaw, (real_share, real_median) in REAL_CORRIDOR.items():
        share, median = table[yaw]
        if abs(share - real_share) > SHARE_POINTS:
            errors.append(f'{yaw} deg: no echo {share:.1f} %, real {real_share} %')
        if abs(median / real_median - 1.0) > MEDIAN_RATIO:
            errors.append(f'{yaw} deg: median {median:.2f} m, real {real_median} m')
    assert not errors, '; '.join(errors)


def test_corridor_is_the_real_ones_width_and_speed():
    scene = build_scene('corridor', 60.0)
    ys = sorted({w.y0 for w in scene.world.walls if w.y0 == w.y1 and w.x1 - w.x0 > 5.0})
    assert ys[-1] - ys[0] == pytest.approx(2.15)
    # Walls on cell centres of the 0.05 m ground truth: one cell thick.
    assert all(round(y / 0.025) % 2 == 1 for y in ys)
    assert np.abs(scene.truth.v).max() == pytest.approx(0.45)
    assert all(w.roughness == 1.0 for w in scene.world.walls)


def _oblique(roughness: float, model: SonarModel, n: int = 400) -> np.ndarray:
    # A wall 1.5 m ahead, seen at 40 degrees from its normal: beyond the critical angle.
    ring = [SensorPose(0.0, 0.0, math.radians(40.0))]
    world = World(walls=[Wall(1.5, -20.0, 1.5, 20.0, roughness)])
    truth = drive_commands([(1.0, 0.0, 0.0)], 2.0)
    return fire(world, truth, ring, np.linspace(0.0, 1.0, n), np.zeros((n, 1), dtype=int),
                model, np.random.default_rng(4))[:, 0]


def test_rough_wall_echoes_at_oblique_incidence_where_a_smooth_one_does_not():
    quiet = SonarModel(p_lost=0.0, p_crosstalk=0.0, critical_jitter=0.0)
    smooth, rough = _oblique(0.0, quiet), _oblique(1.0, quiet)
    assert np.isposinf(smooth).all()
    assert np.isfinite(rough).mean() > 0.9
    # From within the cone, no nearer than its near edge, no farther than its far edge.
    assert (rough[np.isfinite(rough)] > 1.5 / math.cos(math.radians(25.0)) - 0.05).all()
    assert (rough[np.isfinite(rough)] < 1.5 / math.cos(math.radians(55.0)) + 0.05).all()
    # Less rough: the first return strong enough comes from nearer the axis (farther),
    # then fewer readings have one at all; no backscatter: none.
    half, faint = _oblique(0.5, quiet), _oblique(0.05, quiet)
    assert np.median(half) > np.median(rough)
    assert np.isfinite(faint).mean() < 0.9 * np.isfinite(half).mean()
    assert np.isposinf(_oblique(1.0, SonarModel(p_lost=0.0, p_crosstalk=0.0, critical_jitter=0.0,
                                                backscatter=0.0))).all()
    # A wider beam reaches the near edge of the cone more often: shorter readings.
    wide = _oblique(1.0, SonarModel(p_lost=0.0, p_crosstalk=0.0, critical_jitter=0.0,
                                    beam_width=math.radians(30.0)))
    assert np.median(wide[np.isfinite(wide)]) < np.median(rough[np.isfinite(rough)])


@pytest.mark.parametrize('scene', [s for s in SCENES if s != 'corridor'])
def test_smooth_scenes_keep_their_physics(scene):
    # No rough surface: the diffuse model changes nothing, draw for draw.
    built = build_scene(scene, 20.0)
    assert not built.world.rough
    plain = sonar_run(built, 20.0, seed=3)
    specular = sonar_run(built, 20.0, seed=3, model=SonarModel(backscatter=0.0))
    assert np.array_equal(plain.ranges, specular.ranges)


def test_bad_roughness_is_refused():
    with pytest.raises(ValueError, match=r'wall roughness = 1.5 is out of range \[0, 1\]'):
        Wall(0.0, 0.0, 1.0, 0.0, 1.5)
    with pytest.raises(ValueError, match='sonar model beam_width = 0.0 is out of range'):
        SonarModel(beam_width=0.0)
