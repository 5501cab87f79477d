"""
A whole simulated run written to a rosbag2 (MCAP) directory.

Topics: ``/sonar_0`` … ``/sonar_15`` (sensor_msgs/msg/Range, frame ``sonar_<i>``;
``/sonar_0`` … ``/sonar_7`` with ``front_only``),
``/odom`` (nav_msgs/msg/Odometry, ``odom`` → ``base_link``) and
``/ground_truth`` (nav_msgs/msg/OccupancyGrid in ``odom``). Every message's log
time is its header stamp. The same seed gives the same bag, byte for byte (for
the same output directory name, which the storage file is named after). The
metadata's ``custom_data`` key ``dyngrid.simulate`` holds the run's settings and
its events (JSON): scene, duration, seed, sonar model, and e.g. the times the
person crosses or the boxes leave and arrive.

With ``sonar_format='rosaria'`` the sonar and odometry are written as the ROS 1
driver RosAria publishes them (:mod:`dyngrid_ros.data_io.rosaria` reads them back):
every :data:`ROSARIA_CYCLE_NS` (the robot's 10 Hz server cycle) one
``nav_msgs/msg/Odometry`` on ``/RosAria/pose`` and one
``sensor_msgs/msg/PointCloud`` on ``/RosAria/sonar`` (frame ``base_link``, the
same stamp) holding, for every transducer in ring order, ARIA's last range of
that transducer as a point along its axis: a transducer that has not fired
again since the last cycle repeats its last value (a stale repeat), as the real
driver does; one that never fired, or is absent (``front_only``: the rear
array of a robot with only the 8 front sonars), is a point at the origin; no
echo is a point at ``max_range``, too close one at the transducer. The
firmware fires on its schedule underneath (each transducer every 0.32 s), so
about 70 % of a cloud's values repeat the previous cloud's (the real log: 71-80 %).
"""

from __future__ import annotations

from dataclasses import replace
import json
import math
import os
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

from dyngrid_ros.core.ring import PIONEER_16, SensorPose
from dyngrid_ros.data_io.bagio import (BagWriter, ns_to_stamp, OCCUPANCY_GRID, occupancy_grid_msg,
                                       ODOMETRY, odometry_msg, RANGE, range_msg, TYPESTORE)
from dyngrid_ros.sim.groundtruth import GroundTruth
from dyngrid_ros.sim.robot import odometry
from dyngrid_ros.sim.scenes import build_scene, Scene, SCENES
from dyngrid_ros.sim.sonar_physics import fire, firing_schedule, SonarModel
import numpy as np

__all__ = ['MAX_DURATION', 'ROSARIA_CYCLE_NS', 'SONAR_OUTPUTS', 'START_NS', 'SonarRun',
           'rosaria_clouds', 'simulate', 'sonar_run', 'sonar_topic']

#: Bag time of the start of every run: 2026-01-01T00:00:00Z.
START_NS = 1_767_225_600 * 1_000_000_000
#: Longest run accepted (seconds): one day.
MAX_DURATION = 86_400.0
_BATCH = 128
#: RosAria publishes its pose and sonar cloud once per robot server cycle (100 ms).
ROSARIA_CYCLE_NS = 100_000_000
#: ``simulate``'s ``sonar_format`` choices.
SONAR_OUTPUTS = ('range', 'rosaria')
_CLOUD_TOPIC = '/RosAria/sonar'
_POSE_TOPIC = '/RosAria/pose'
_POINT_CLOUD = 'sensor_msgs/msg/PointCloud'


def sonar_topic(i: int) -> str:
    return f'/sonar_{i}'


class SonarRun(NamedTuple):
    """The sonar readings of a run, as :func:`simulate` writes them."""

    times_ns: np.ndarray        # (K,) firing instants from the start of the run
    sensors: np.ndarray         # (K, arrays) transducer fired, -1 for none
    ranges: np.ndarray          # (K, arrays) m, +inf no echo, -inf too close


def sonar_run(built: Scene, duration: float, *, seed: int = 0, model: SonarModel | None = None,
              ring: Sequence[SensorPose] = PIONEER_16,
              progress: Callable[[float], None] | None = None) -> SonarRun:
    """
    Fire the ring on the firmware's schedule through the scene ``built`` for ``duration`` s.

    The same seed gives the same readings as :func:`simulate`'s bag.
    """
    model = model or SonarModel()
    sonar_rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[0])
    fire_ns, sensors = firing_schedule(int(round(duration * 1e9)), n_sensors=len(ring))
    ranges = np.empty(sensors.shape)
    for b in range(0, len(fire_ns), _BATCH):
        sl = slice(b, b + _BATCH)
        ranges[sl] = fire(built.world, built.truth, ring, fire_ns[sl] * 1e-9, sensors[sl], model,
                          sonar_rng)
        if progress is not None:
            progress(min(1.0, (b + _BATCH) / max(1, len(fire_ns))))
    return SonarRun(fire_ns, sensors, ranges)


def rosaria_clouds(run: SonarRun, cycles_ns: np.ndarray, ring: Sequence[SensorPose], *,
                   max_range: float, present: Sequence[bool] | None = None) -> np.ndarray:
    """
    Give the points RosAria would publish at each cycle: ``(C, len(ring), 3)`` float32.

    Transducer ``i`` at cycle ``c`` holds its last reading fired at or before
    ``cycles_ns[c]``; never fired or not ``present``: the origin.
    """
    n = len(ring)
    present = np.ones(n, dtype=bool) if present is None else np.asarray(present, dtype=bool)
    pose = np.asarray(ring, dtype=float).reshape(n, 3)
    points = np.zeros((len(cycles_ns), n, 3), dtype=np.float32)
    times = np.repeat(run.times_ns, run.sensors.shape[1])
    sensors, ranges = run.sensors.reshape(-1), run.ranges.reshape(-1)
    for i in np.flatnonzero(present):
        own = sensors == i
        t, r = times[own], ranges[own].astype(np.float32).astype(float)
        last = np.searchsorted(t, cycles_ns, side='right') - 1
        fired = last >= 0
        value = np.where(fired, r[np.maximum(last, 0)], np.nan)
        value = np.where(np.isposinf(value), max_range, np.where(np.isneginf(value), 0.0, value))
        x = pose[i, 0] + value * math.cos(pose[i, 2])
        y = pose[i, 1] + value * math.sin(pose[i, 2])
        points[fired, i, 0] = x[fired]
        points[fired, i, 1] = y[fired]
    return points


def _check(name: str, value: float, ok: bool, allowed: str) -> None:
    if not ok:
        raise ValueError(f'{name} = {value} is out of range {allowed}')


def _checked_duration(scene: str, duration: float | None, *, seed: int, odom_rate: float,
                      gt_rate: float, sonar_format: str, fov: float | None) -> float:
    """Check :func:`simulate`'s arguments; give the duration (the scene's if None)."""
    if scene not in SCENES:
        raise ValueError(f'unknown scene {scene!r} (choose from {", ".join(SCENES)})')
    duration = SCENES[scene].default_duration if duration is None else float(duration)
    _check('duration', duration, math.isfinite(duration) and 0 < duration <= MAX_DURATION,
           f'(0, {MAX_DURATION:g}] seconds')
    _check('seed', seed, isinstance(seed, (int, np.integer)) and seed >= 0, 'integers >= 0')
    _check('odom_rate', odom_rate, 0 < odom_rate <= 1000, '(0, 1000] Hz')
    _check('gt_rate', gt_rate, 0 < gt_rate <= 100, '(0, 100] Hz')
    if sonar_format not in SONAR_OUTPUTS:
        raise ValueError(f'sonar_format = {sonar_format!r} is out of range '
                         f'({", ".join(SONAR_OUTPUTS)})')
    if fov is not None:
        _check('fov', fov, 0 < fov < math.pi, '(0, pi) radians')
    return duration


#: The kinds of message of a run, in the order they go at equal stamps.
_ODOMETRY, _TRUTH, _SONAR, _CLOUD = range(4)


def _message_order(odom_ns: np.ndarray, gt_ns: np.ndarray, fire_ns: np.ndarray,
                   sensors: np.ndarray, n_clouds: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Give every message of a run in log-time order: ``(kinds, index, stamps, order)``.

    Message ``order[n]`` is number ``index`` of its kind (a reading counts
    each array of a firing), at ``stamps`` ns from the start; at equal
    stamps odometry first, then the ground truth, then the sonars (a cloud
    has the stamp of the odometry of its cycle).
    """
    kinds = np.concatenate([np.full(odom_ns.size, _ODOMETRY), np.full(gt_ns.size, _TRUTH),
                            np.full(sensors.size, _SONAR), np.full(n_clouds, _CLOUD)])
    index = np.concatenate([np.arange(odom_ns.size), np.arange(gt_ns.size),
                            np.arange(sensors.size), np.arange(n_clouds)])
    stamps = np.concatenate([odom_ns, gt_ns, np.repeat(fire_ns, sensors.shape[1]),
                             odom_ns[:n_clouds]])
    return kinds, index, stamps, np.lexsort((index, kinds, stamps))


class _Messages:
    """Build and write message ``i`` of each kind of a run into ``bag``."""

    def __init__(self, bag: BagWriter, *, model: SonarModel, ring: Sequence[SensorPose],
                 run: SonarRun, clouds: np.ndarray | None, truth: Any, odom: Any,
                 truth_gt: GroundTruth, odom_ns: np.ndarray, gt_ns: np.ndarray,
                 odom_topic: str) -> None:
        self.bag, self.model, self.clouds, self.odom_topic = bag, model, clouds, odom_topic
        self.truth, self.odom, self.truth_gt, self.gt_ns = truth, odom, truth_gt, gt_ns
        self.ox, self.oy, self.oyaw = odom.at(odom_ns * 1e-9)
        self.ov, self.ow = odom.velocity_at(odom_ns * 1e-9)
        self.sensors = run.sensors.reshape(-1)
        self.ranges = run.ranges.reshape(-1).astype(np.float32)
        finite = np.isfinite(self.ranges)
        self.variance = np.where(
            finite, model.sigma(np.where(finite, self.ranges, 0.0)) ** 2, 0.0)
        self.frames = [f'sonar_{i}' for i in range(len(ring))]
        self._point32 = TYPESTORE.types['geometry_msgs/msg/Point32']
        self._cloud_type = TYPESTORE.types[_POINT_CLOUD]
        self.write = (self.odometry, self.ground_truth, self.sonar, self.cloud)

    def odometry(self, i: int, stamp: int) -> None:
        self.bag.write(self.odom_topic, stamp, odometry_msg(
            stamp, self.ox[i], self.oy[i], _wrap(self.oyaw[i]), self.ov[i], self.ow[i]))

    def ground_truth(self, i: int, stamp: int) -> None:
        t = self.gt_ns[i] * 1e-9
        tx, ty, tyaw = (float(a[0]) for a in self.truth.at(np.array([t])))
        qx, qy, qyaw = (float(a[0]) for a in self.odom.at(np.array([t])))
        frame = self.truth_gt.frame(t, (tx, ty, tyaw), (qx, qy, qyaw))
        self.bag.write('/ground_truth', stamp, occupancy_grid_msg(
            stamp, 'odom', frame.origin_x, frame.origin_y, frame.resolution, frame.width,
            frame.height, frame.data))

    def sonar(self, i: int, stamp: int) -> None:
        sensor = int(self.sensors[i])
        if sensor >= 0:
            m = self.model
            self.bag.write(sonar_topic(sensor), stamp, range_msg(
                stamp, self.frames[sensor], self.ranges[i], m.fov, m.min_range, m.max_range,
                variance=float(self.variance[i])))

    def cloud(self, i: int, stamp: int) -> None:
        point32 = self._point32
        self.bag.write(_CLOUD_TOPIC, stamp, self._cloud_type(
            header=_header_msg(stamp, 'base_link'),
            points=[point32(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                    for p in self.clouds[i]],
            channels=[]))


def simulate(out: str | os.PathLike[str], scene: str = 'corridor', *,
             duration: float | None = None, seed: int = 0, fov: float | None = None,
             drift: bool = False, model: SonarModel | None = None,
             ring: Sequence[SensorPose] = PIONEER_16, odom_rate: float = 20.0,
             gt_rate: float = 2.0, gt_resolution: float = 0.05, gt_size: float = 10.0,
             start_ns: int = START_NS, overwrite: bool = False,
             sonar_format: str = 'range', front_only: bool = False,
             progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """
    Simulate ``scene`` for ``duration`` seconds (the scene's default if None) into ``out``.

    ``fov`` overrides the model's field of view (radians). ``sonar_format``
    ``'rosaria'`` writes the sonar and odometry as RosAria does (module
    docstring; ``odom_rate`` is then RosAria's 10 Hz), ``front_only`` fires only
    the front array (transducers 0-7). ``progress`` is called with the
    fraction done. The bag appears only once complete.

    :returns: a summary: scene, duration, seed, message counts per topic, bag
        size in bytes, and the fractions of no-echo and too-close readings.
    :raises ValueError: for an unknown scene or a value out of range.
    :raises dyngrid_ros.data_io.bagio.BagError: if the bag cannot be written.
    """
    duration = _checked_duration(scene, duration, seed=seed, odom_rate=odom_rate,
                                 gt_rate=gt_rate, sonar_format=sonar_format, fov=fov)
    rosaria = sonar_format == 'rosaria'
    model = model or SonarModel()
    if fov is not None:
        model = replace(model, fov=float(fov))

    built = build_scene(scene, duration)
    seeds = np.random.SeedSequence(int(seed)).spawn(2)
    odom = odometry(built.truth, drift=drift, rng=np.random.default_rng(seeds[1]))
    duration_ns = int(round(duration * 1e9))
    odom_step = ROSARIA_CYCLE_NS if rosaria else int(round(1e9 / odom_rate))
    odom_ns = np.arange(0, duration_ns, odom_step, dtype=np.int64)
    gt_ns = np.arange(0, duration_ns, int(round(1e9 / gt_rate)), dtype=np.int64)
    fired_ring = list(ring[:8]) if front_only else list(ring)
    run = sonar_run(built, duration, seed=seed, model=model, ring=fired_ring,
                    progress=None if progress is None else (lambda f: progress(0.5 * f)))
    clouds = None
    fire_ns, sensors = run.times_ns, run.sensors
    if rosaria:
        clouds = rosaria_clouds(run, odom_ns, ring, max_range=model.max_range,
                                present=[i < len(fired_ring) for i in range(len(ring))])
        # One cloud per cycle, after the pose at the same stamp.
        sensors = np.empty((0, 1), dtype=int)
        fire_ns = np.empty(0, dtype=np.int64)
    kinds, index, stamps, order = _message_order(
        odom_ns, gt_ns, fire_ns, sensors, 0 if clouds is None else len(clouds))

    out = Path(out)
    step = max(1, len(order) // 200)
    events = {k: v for k, v in built.events.items() if isinstance(v, (float, list))}
    provenance = {'scene': scene, 'duration': duration, 'seed': int(seed), 'drift': bool(drift),
                  'fov': model.fov, 'model': dict(model.__dict__),
                  'events': events}
    if rosaria or front_only:
        provenance.update(sonar_format=sonar_format, front_only=bool(front_only))
    odom_topic = _POSE_TOPIC if rosaria else '/odom'
    with BagWriter(out, overwrite=overwrite,
                   custom_data={'dyngrid.simulate': json.dumps(provenance, sort_keys=True)}
                   ) as bag:
        if rosaria:
            bag.add_topic(_CLOUD_TOPIC, _POINT_CLOUD)
        else:
            for i in range(len(fired_ring)):
                bag.add_topic(sonar_topic(i), RANGE)
        bag.add_topic(odom_topic, ODOMETRY)
        bag.add_topic('/ground_truth', OCCUPANCY_GRID)
        messages = _Messages(bag, model=model, ring=ring, run=run, clouds=clouds,
                             truth=built.truth, odom=odom,
                             truth_gt=GroundTruth(built.world, resolution=gt_resolution,
                                                  size=gt_size),
                             odom_ns=odom_ns, gt_ns=gt_ns, odom_topic=odom_topic)
        for n, j in enumerate(order):
            messages.write[kinds[j]](int(index[j]), start_ns + int(stamps[j]))
            if progress is not None and n % step == 0:
                progress(0.5 + 0.5 * n / len(order))
        counts = dict(bag.counts)
    if progress is not None:
        progress(1.0)
    valid = run.ranges.reshape(-1)[run.sensors.reshape(-1) >= 0]
    size = sum(f.stat().st_size for f in out.iterdir() if f.is_file())
    return {'scene': scene, 'duration': duration, 'seed': int(seed), 'drift': bool(drift),
            'fov': model.fov, 'path': str(out), 'counts': counts, 'messages': sum(counts.values()),
            'size_bytes': size,
            'no_echo_fraction': float(np.isposinf(valid).sum() / max(1, valid.size)),
            'too_close_fraction': float(np.isneginf(valid).sum() / max(1, valid.size)),
            'events': events, 'sonar_format': sonar_format,
            'repeat_fraction': None if clouds is None else _repeat_fraction(clouds)}


def _header_msg(stamp_ns: int, frame_id: str) -> Any:
    return TYPESTORE.types['std_msgs/msg/Header'](stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def _repeat_fraction(clouds: np.ndarray) -> float:
    """Share of the values with a reading that equal the same transducer's in the cloud before."""
    if len(clouds) < 2:
        return 0.0
    have = np.hypot(clouds[..., 0], clouds[..., 1]) > 0
    both = have[1:] & have[:-1]
    same = (clouds[1:] == clouds[:-1]).all(axis=-1) & both
    return float(same.sum() / max(1, both.sum()))


def _wrap(angle: float) -> float:
    return (float(angle) + math.pi) % (2 * math.pi) - math.pi
