"""
Closed-loop runs: the simulator, the mapper and the avoider stepped together.

One process, no DDS, simulated time. Every control interval (one publish
period of the mapper) goes the way it goes on the robot:

1. the robot drives the interval with the avoider's last command, within the
   Pioneer 3-DX's limits (:class:`~dyngrid_ros.sim.stepper.Simulation`); the
   sonar ring fires on the firmware schedule and odometry comes at 20 Hz;
2. the readings and odometry go to a :class:`~dyngrid_ros.core.mapper.Mapper` (the
   code the node runs) in stamp order, with the node's forgetting timer
   between them as :mod:`dyngrid_ros.data_io.replay` fires it;
3. at the publish deadline the mapper's grid goes to the planner with the
   latest odometry pose and speed; its command holds for the next interval.

The reference ``ground_truth`` feeds the planner the true occupancy grid
(:class:`~dyngrid_ros.sim.groundtruth.GroundTruth`) instead of a map: what a
perfect map would allow, through walls. The reference ``sonar_truth`` feeds
it the true grid only where a cone of the ring reached within the last
:data:`SONAR_MEMORY` seconds (up to its echo, or its whole range when none
came back), unknown elsewhere: what a perfect sonar mapper could know. The
same planner on the two tells the map's misses from the planner's.

A run ends when the robot is within the scene's goal tolerance of the goal,
or at the scene's duration (a timeout). It is scored as navigation
benchmarks score runs: success (the goal reached with no collision the robot
is at fault for: none with static structure, none with people or doors while
closing on them at more than 0.05 m/s, nuPlan's rule), time to goal, path
length, SPL (Anderson et al. 2018: success times the shortest free path's
length over the longer of it and the path driven), BARN's score (success
times the optimal time over the time taken clipped to [2, 8] optimal times,
the optimal time being the shortest path at the robot's top speed, 1.2 m/s
for the Pioneer as BARN takes the Jackal's 2 m/s), the
least distance and the least time to collision. The same scene, rule, seed
and pedestrians give the same run. No ROS import.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
import time
from typing import Any, Callable, Protocol, Sequence

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import Mapper
from dyngrid_ros.core.reading import Reading
from dyngrid_ros.evaluation.render import Snapshot, snapshot_of
from dyngrid_ros.sim.drive_scenes import build_drive_scene, DriveScene
from dyngrid_ros.sim.freepath import shortest_path
from dyngrid_ros.sim.groundtruth import GroundTruth, GroundTruthFrame
from dyngrid_ros.sim.social_force import describe
from dyngrid_ros.sim.stepper import Event, RobotParams, Simulation
from dyngrid_ros.sim.world import World
import numpy as np

__all__ = ['BARN_CLIP', 'ConeReach', 'DriveResult', 'GROUND_TRUTH', 'Planner', 'REFERENCES',
           'SONAR_MEMORY', 'SONAR_TRUTH', 'STOPPED_TURN', 'STOPPED_SPEED', 'TruthWindow',
           'default_planner', 'mean_interval', 'optimal_length', 'run_drive', 'summarize',
           'wilson']

#: The name of the reference run fed the true occupancy grid.
GROUND_TRUTH = 'ground_truth'
#: The name of the reference run fed the true grid where the sonar cones reached.
SONAR_TRUTH = 'sonar_truth'
#: The references, fed the truth instead of a map.
REFERENCES = (SONAR_TRUTH, GROUND_TRUTH)
#: How long (s) a cell a cone reached stays known to ``sonar_truth``.
SONAR_MEMORY = 1.0
#: Shortest free paths of the scenes built by name, per process.
_OPTIMAL: dict[tuple[Any, ...], float] = {}
#: BARN's score clips the time taken to these multiples of the optimal time.
BARN_CLIP = (2.0, 8.0)
#: The robot counts as stopped below this speed (m/s) and turn rate (rad/s).
STOPPED_SPEED = 0.02
STOPPED_TURN = 0.05


class Planner(Protocol):
    """What the loop needs of a planner (the avoider's :class:`~.core.vfh.VFHPlanner`)."""

    def command(self, grid: Any, *, pose: tuple[float, float, float],
                goal: tuple[float, float], velocity: tuple[float, float],
                stamp: float) -> Any: ...


def default_planner() -> Planner:
    """Give the avoider's VFH+ planner with its default parameters."""
    from dyngrid_ros.core.vfh import VFHParams, VFHPlanner
    return VFHPlanner(VFHParams())


@dataclass(frozen=True)
class DriveResult:
    """
    The score of one run.

    ``time_to_goal`` is None when the goal was not reached; collisions are
    contacts of the footprint with true obstacles, each counted once;
    ``min_clearance`` is the smallest distance (m) of the footprint to any
    true obstacle (0 at contact, negative when a person walked into it);
    ``time_stopped`` the seconds the robot stood still before the run ended;
    ``wall_time`` and ``cpu_time`` what the run cost this process (s);
    ``contacts`` the start of each contact: (t, ``'static'`` or ``'dynamic'``,
    the obstacle, x, y, the speed the robot closed on it at, at fault).
    ``success``: reached with no static contact and no dynamic one at fault;
    ``timeout``: not reached in the scene's time; ``collisions_at_fault`` and
    ``collisions_not_at_fault`` split ``collisions_dynamic``; ``min_ttc`` the
    least time to collision seen (s, inf when nothing ever closed in);
    ``straight_distance`` and ``optimal_length`` the goal's distance from the
    start, straight and along the shortest free path (less the goal
    tolerance; inf when there is none); ``spl`` and ``barn_score`` as the
    benchmarks define them; ``world`` the random world's number;
    ``pedestrians`` how people walk and ``people`` each one's model.
    """

    scene: str
    rule: str
    seed: int
    reached: bool
    time_to_goal: float | None
    collisions_static: int
    collisions_dynamic: int
    min_clearance: float
    time_stopped: float
    duration: float
    path_length: float
    final_distance: float
    wall_time: float
    cpu_time: float
    contacts: tuple[tuple[Any, ...], ...] = ()
    success: bool = False
    timeout: bool = False
    collisions_at_fault: int = 0
    collisions_not_at_fault: int = 0
    min_ttc: float = math.inf
    straight_distance: float = math.nan
    optimal_length: float = math.nan
    spl: float = 0.0
    barn_score: float = 0.0
    world: int | None = None
    pedestrians: str = 'blind'
    people: tuple[dict[str, Any], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class TruthWindow:
    """
    :meth:`GroundTruth.frame <dyngrid_ros.sim.groundtruth.GroundTruth.frame>` without drift, fast.

    What never moves (the floor, the walls, the boxes that stand for ever) is
    rasterised once over the whole world by :class:`GroundTruth` itself; a
    frame is a window of that, with the things that move (people, doors, boxes
    that come and go) binned on top as :class:`GroundTruth` bins them. The
    same cells as ``GroundTruth(world).frame(t, pose)`` (held by test).
    """

    def __init__(self, world: World, *, resolution: float = 0.05, size: float = 10.0) -> None:
        self.world = world
        res = self.resolution = float(resolution)
        self.cells = int(round(size / res))
        always = [b for b in world.boxes if b.present == ((0.0, math.inf),)]
        moving = [b for b in world.boxes if b.present != ((0.0, math.inf),)]
        fixed = World(walls=list(world.walls), boxes=always, interior=list(world.interior))
        self._moving = GroundTruth(World(boxes=moving, people=list(world.people),
                                         doors=list(world.doors)), resolution=res, size=size)
        edges = np.array([(w.x0, w.y0, w.x1, w.y1) for w in world.walls]
                         + [(r.x0, r.y0, r.x1, r.y1) for r in world.interior]).reshape(-1, 4)
        xs, ys = edges[:, [0, 2]], edges[:, [1, 3]]
        x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
        # A window centred anywhere in the world stays inside the static raster.
        side = max(x1 - x0, y1 - y0) + size + 4 * res
        whole = GroundTruth(fixed, resolution=res, size=side).frame(
            0.0, (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0))
        self._static = whole.data.reshape(whole.height, whole.width)
        self._col0 = int(round(whole.origin_x / res))
        self._row0 = int(round(whole.origin_y / res))

    def frame(self, t: float, pose: tuple[float, float, float]) -> GroundTruthFrame:
        """Give the true grid of the window centred on the robot at ``pose``, at ``t``."""
        res, n = self.resolution, self.cells
        ix = math.floor(pose[0] / res) - n // 2
        iy = math.floor(pose[1] / res) - n // 2
        c, r = ix - self._col0, iy - self._row0
        grid = np.full((n, n), -1, dtype=np.int8)
        h, w = self._static.shape
        cs, rs = max(0, c), max(0, r)
        ce, re_ = min(w, c + n), min(h, r + n)
        if cs < ce and rs < re_:
            grid[rs - r:re_ - r, cs - c:ce - c] = self._static[rs:re_, cs:ce]
        origin_x, origin_y = ix * res, iy * res
        pts = self._moving.occupied_points(t)
        if len(pts):
            col = np.floor((pts[:, 0] - origin_x) / res + 1e-9).astype(np.int64)
            row = np.floor((pts[:, 1] - origin_y) / res + 1e-9).astype(np.int64)
            ok = (col >= 0) & (col < n) & (row >= 0) & (row < n)
            grid[row[ok], col[ok]] = 100
        return GroundTruthFrame(origin_x, origin_y, res, n, n, grid.reshape(-1))


class ConeReach:
    """
    When a sonar cone last reached each cell of a :class:`TruthWindow`'s raster.

    A reading reaches the cells of its cone (``fov`` wide, from the
    transducer) up to its echo and the cell beyond it, its whole range when no
    echo came back, its minimum range when it was too close.
    """

    def __init__(self, window: TruthWindow, *, fov: float, min_range: float,
                 max_range: float) -> None:
        self.resolution = window.resolution
        self.col0, self.row0 = window._col0, window._row0
        self.last = np.full(window._static.shape, -np.inf)
        self.fov, self.min_range, self.max_range = fov, min_range, max_range

    def stamp(self, t: float, x: float, y: float, heading: float, reading: float) -> None:
        """Mark the cone of a reading of range ``reading`` from (x, y) along ``heading``."""
        res = self.resolution
        if reading == math.inf:
            length = self.max_range
        elif reading == -math.inf:
            length = self.min_range
        else:
            length = min(reading, self.max_range) + res
        c0 = max(0, math.floor((x - length) / res) - self.col0)
        c1 = min(self.last.shape[1], math.floor((x + length) / res) - self.col0 + 1)
        r0 = max(0, math.floor((y - length) / res) - self.row0)
        r1 = min(self.last.shape[0], math.floor((y + length) / res) - self.row0 + 1)
        if c0 >= c1 or r0 >= r1:
            return
        cx = (np.arange(c0, c1) + self.col0 + 0.5) * res - x
        cy = (np.arange(r0, r1) + self.row0 + 0.5) * res - y
        dx, dy = np.meshgrid(cx, cy)
        d = np.hypot(dx, dy)
        off = np.abs((np.arctan2(dy, dx) - heading + math.pi) % (2 * math.pi) - math.pi)
        inside = (d <= length) & ((off <= 0.5 * self.fov) | (d <= 0.75 * res))
        self.last[r0:r1, c0:c1][inside] = t

    def window(self, frame: GroundTruthFrame) -> np.ndarray:
        """Give the last times of the cells of ``frame`` (-inf outside the raster)."""
        res = self.resolution
        n = frame.width
        c = int(round(frame.origin_x / res)) - self.col0
        r = int(round(frame.origin_y / res)) - self.row0
        out = np.full((frame.height, n), -np.inf)
        h, w = self.last.shape
        cs, rs = max(0, c), max(0, r)
        ce, re_ = min(w, c + n), min(h, r + frame.height)
        if cs < ce and rs < re_:
            out[rs - r:re_ - r, cs - c:ce - c] = self.last[rs:re_, cs:ce]
        return out


class _Truth:
    """The true grid around the robot, rebuilt when a trigger changes the world."""

    def __init__(self, config: MapperConfig) -> None:
        self.resolution, self.size = config.resolution, config.size
        self.world: Any = None
        self.raster: TruthWindow | None = None

    def window(self, simulation: Simulation) -> TruthWindow:
        if simulation.world is not self.world:
            self.world = simulation.world
            self.raster = TruthWindow(self.world, resolution=self.resolution, size=self.size)
        return self.raster

    def frame(self, simulation: Simulation, t: float, pose: tuple[float, float, float]) -> Any:
        return self.window(simulation).frame(t, pose)


class _MapSide:
    """
    The mapper as the node runs it: readings and odometry in stamp order, its timers.

    Both timers fire at every whole multiple of their period after the first
    message (at 0); a forgetting deadline fires before a message stamped after
    it, and after the publish due at the same time (as :mod:`dyngrid_ros.data_io.replay`
    fires them). With ``mapper`` None (the reference) the grid is the truth.
    """

    def __init__(self, config: MapperConfig, mapper: Mapper | None, truth: _Truth,
                 reach: ConeReach | None = None, sim: Simulation | None = None) -> None:
        self.mapper, self.truth, self.reach, self.sim = mapper, truth, reach, sim
        self.publish_ns = int(round(1e9 / config.publish_rate))
        self.forget_ns = int(round(config.forgetting_period * 1e9))
        self.next_publish, self.next_forget = self.publish_ns, self.forget_ns
        self.odom: tuple[float, ...] = ()

    def _forget_before(self, stamp_ns: int) -> None:
        while self.next_forget < stamp_ns:
            self.mapper.forget()
            self.next_forget += self.forget_ns

    def feed(self, events: Sequence[Event], model: Any) -> None:
        mapper = self.mapper
        for event in events:
            if event.kind == 'odom':
                self.odom = event.data
            elif self.reach is not None:
                self._stamp(event)
            if mapper is None:
                continue
            self._forget_before(event.stamp_ns)
            if event.kind == 'odom':
                x, y, yaw = event.data[:3]
                mapper.add_odometry(event.stamp_ns * 1e-9, x, y, yaw)
            else:
                sensor, r = event.data
                mapper.add_reading(Reading(sensor, event.stamp_ns, r, model.fov,
                                           model.min_range, model.max_range))

    def _stamp(self, event: Event) -> None:
        sensor, r = event.data
        t = event.stamp_ns * 1e-9
        x, y, yaw = self.sim.pose_at(t)
        s = self.sim.ring[sensor]
        c, si = math.cos(yaw), math.sin(yaw)
        self.reach.stamp(t, x + c * s.x - si * s.y, y + si * s.x + c * s.y, yaw + s.yaw, r)

    def publish(self, sim: Simulation) -> Any:
        """Give the grid published at ``sim.now_ns`` (a publish deadline)."""
        now = sim.now_ns
        self.next_publish += self.publish_ns
        if self.mapper is None:
            frame = self.truth.frame(sim, sim.t, self.odom[:3])
            if self.reach is not None:
                seen = self.reach.window(frame) >= sim.t - SONAR_MEMORY
                data = np.where(seen.reshape(-1), frame.data, np.int8(-1)).astype(np.int8)
                frame = frame._replace(data=data)
            return frame
        self._forget_before(now)
        grid = self.mapper.occupancy()
        if self.next_forget == now:         # due with the publish: after it
            self._forget_before(now + 1)
        return grid


def run_drive(scene: str | DriveScene, rule: str, seed: int = 0, *,
              config: MapperConfig | None = None,
              planner: Planner | Callable[[], Planner] | None = None,
              robot: RobotParams | None = None, duration: float | None = None,
              record: list[Snapshot] | None = None, record_interval: float = 0.5,
              pedestrians: str = 'blind', world: int | None = None) -> DriveResult:
    """
    Drive ``scene`` once with the map of ``rule`` (or a reference of :data:`REFERENCES`).

    :param config: The mapper's configuration (defaults; ``rule`` replaces its rule).
    :param planner: A planner, or a callable that makes one (the avoider's by default).
    :param record: If a list, snapshots of the map, the truth and the robot are
        appended to it every ``record_interval`` seconds (for a GIF).
    :param pedestrians: ``'blind'`` or ``'reactive'`` (:mod:`~dyngrid_ros.sim.social_force`).
    :param world: The random world's number (``scene`` ``'random'``; the seed's by default).
    """
    started = time.perf_counter(), time.process_time()
    if isinstance(scene, str):
        key = (scene, int(seed), world)
        scene = build_drive_scene(scene, seed, duration=duration, world=world)
        if 'optimal_length' not in scene.events:
            radius = (robot or RobotParams()).radius
            if (*key, radius) not in _OPTIMAL:
                _OPTIMAL[(*key, radius)] = optimal_length(scene, radius)
            scene.events['optimal_length'] = _OPTIMAL[(*key, radius)]
    elif duration is not None:
        scene.duration = float(duration)
    reference = rule in REFERENCES
    base = config or MapperConfig()
    config = base if reference or base.rule == rule else MapperConfig.from_parameters(
        {'rule': rule}, base=base)
    planner = planner if planner is not None else default_planner
    if not hasattr(planner, 'command'):
        planner = planner()
    sim = Simulation(scene, seed=seed, robot=robot, sonar=rule != GROUND_TRUTH,
                     pedestrians=pedestrians)
    truth = _Truth(config)
    reach = None
    if rule == SONAR_TRUTH:
        model = sim.model
        reach = ConeReach(truth.window(sim), fov=model.fov, min_range=model.min_range,
                          max_range=model.max_range)
    side = _MapSide(config, None if reference else Mapper(config), truth, reach, sim)
    command = (0.0, 0.0)
    next_snapshot = 0.0
    goal = scene.goal
    reached_at = None
    events = sim.advance(0, command)
    while True:
        side.feed(events, sim.model)
        if math.hypot(sim.pose[0] - goal[0], sim.pose[1] - goal[1]) <= scene.goal_tolerance:
            reached_at = sim.t
            break
        if sim.done:
            break
        if sim.now_ns == side.next_publish:
            grid = side.publish(sim)
            odom = side.odom
            cmd = planner.command(grid, pose=tuple(odom[:3]), goal=goal,
                                  velocity=tuple(odom[3:5]), stamp=sim.t)
            command = (float(cmd.v), float(cmd.w))
            if record is not None and sim.t >= next_snapshot:
                record.append(snapshot_of(sim.t, grid, sim.pose,
                                          truth.frame(sim, sim.t, sim.pose)))
                next_snapshot = sim.t + record_interval
        events = sim.advance(side.next_publish, command)
    return _score(scene, rule, seed, sim, reached_at, sim.robot.max_speed, pedestrians,
                  (time.perf_counter() - started[0], time.process_time() - started[1]))


def optimal_length(scene: DriveScene, radius: float) -> float:
    """
    Give the shortest free path's length from the start to the goal tolerance (m).

    The path of a disc of ``radius`` past the static structure
    (:func:`~dyngrid_ros.sim.freepath.shortest_path`), less the goal tolerance;
    a scene that knows its own (a random world, measured when made) gives that.
    """
    known = scene.events.get('optimal_length')
    if known is not None:
        return float(known)
    path = shortest_path(scene.world, scene.start, scene.goal, radius)
    return max(0.0, path.length - scene.goal_tolerance)


def _score(scene: DriveScene, rule: str, seed: int, sim: Simulation, reached_at: float | None,
           top_speed: float, pedestrians: str, cost: tuple[float, float]) -> DriveResult:
    track = sim.trajectory()
    n = min(track.v.size, int(round(sim.t / track.dt)))
    still = (np.abs(track.v[:n]) < STOPPED_SPEED) & (np.abs(track.w[:n]) < STOPPED_TURN)
    steps = np.hypot(np.diff(track.x[:n + 1]), np.diff(track.y[:n + 1]))
    x, y, _ = sim.pose
    contacts = sim.contact_log
    at_fault = sum(c.kind == 'dynamic' and c.at_fault for c in contacts)
    dynamic = sim.contacts['dynamic']
    reached = reached_at is not None
    success = reached and sim.contacts['static'] == 0 and at_fault == 0
    length = float(steps.sum())
    best = optimal_length(scene, sim.robot.radius)
    spl = barn = 0.0
    if success and math.isfinite(best):
        spl = best / max(length, best, 1e-9)
        optimal_time = best / top_speed
        low, high = BARN_CLIP
        barn = optimal_time / min(max(reached_at, low * optimal_time), high * optimal_time) \
            if optimal_time > 0 else 0.0
    return DriveResult(
        scene=scene.name, rule=rule, seed=int(seed), reached=reached,
        time_to_goal=reached_at, collisions_static=sim.contacts['static'],
        collisions_dynamic=dynamic,
        min_clearance=float(sim.min_clearance), time_stopped=float(still.sum() * track.dt),
        duration=sim.t, path_length=length,
        final_distance=float(math.hypot(x - scene.goal[0], y - scene.goal[1])),
        wall_time=float(cost[0]), cpu_time=float(cost[1]),
        contacts=tuple(tuple(c) for c in contacts), success=success, timeout=not reached,
        collisions_at_fault=int(at_fault), collisions_not_at_fault=int(dynamic - at_fault),
        min_ttc=float(sim.min_ttc),
        straight_distance=float(math.hypot(scene.goal[0] - scene.start[0],
                                           scene.goal[1] - scene.start[1])),
        optimal_length=float(best), spl=float(spl), barn_score=float(barn),
        world=scene.events.get('world'), pedestrians=pedestrians,
        people=tuple(describe(sim.world)))


#: Student's t, 97.5 % quantile, for 1 .. 30 degrees of freedom (then 1.96).
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Give the Wilson score interval (95 % by default) of ``k`` successes in ``n`` trials."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Give the mean and its 95 % interval (Student's t) of ``values``; NaN when empty."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(v.mean())
    if v.size == 1:
        return mean, math.nan, math.nan
    t = _T975[v.size - 2] if v.size - 1 <= len(_T975) else 1.96
    half = t * float(v.std(ddof=1)) / math.sqrt(v.size)
    return mean, mean - half, mean + half


def _rate(k: int, n: int) -> dict[str, float]:
    low, high = wilson(k, n)
    return {'count': int(k), 'rate': k / n if n else math.nan, 'low': low, 'high': high}


def _mean(values: Sequence[float]) -> dict[str, float]:
    mean, low, high = mean_interval(values)
    return {'mean': mean, 'low': low, 'high': high}


def summarize(results: Sequence[DriveResult]) -> dict[str, Any]:
    """
    Aggregate runs of one rule on one scene.

    :returns: runs, reached (count and fraction), median time to goal of the
        runs that reached it, collisions with static structure and with people
        or doors (totals, and runs with any), the smallest clearance, the mean
        time stopped and the mean wall and CPU time of a run; and with 95 %
        intervals over the runs: ``success``, ``timeout`` and the runs with
        each kind of collision as rates (count, rate, Wilson low and high),
        collisions per run, time to goal, path length, SPL, BARN score, the
        least distance and the least time to collision as means (mean, low and
        high, Student's t).
    """
    n = len(results)
    times = [r.time_to_goal for r in results if r.time_to_goal is not None]
    out = {
        'runs': n,
        'reached': sum(r.reached for r in results),
        'reached_fraction': sum(r.reached for r in results) / n if n else math.nan,
        'time_to_goal_median': float(np.median(times)) if times else None,
        'collisions_static': sum(r.collisions_static for r in results),
        'collisions_dynamic': sum(r.collisions_dynamic for r in results),
        'collisions_at_fault': sum(r.collisions_at_fault for r in results),
        'collisions_not_at_fault': sum(r.collisions_not_at_fault for r in results),
        'runs_with_static_collision': sum(r.collisions_static > 0 for r in results),
        'runs_with_dynamic_collision': sum(r.collisions_dynamic > 0 for r in results),
        'min_clearance': min((r.min_clearance for r in results), default=math.nan),
        'min_ttc': min((r.min_ttc for r in results), default=math.nan),
        'time_stopped_mean': float(np.mean([r.time_stopped for r in results])) if n else None,
        'wall_time_mean': float(np.mean([r.wall_time for r in results])) if n else None,
        'cpu_time_mean': float(np.mean([r.cpu_time for r in results])) if n else None,
        'success': _rate(sum(r.success for r in results), n),
        'reached_rate': _rate(sum(r.reached for r in results), n),
        'timeout': _rate(sum(r.timeout for r in results), n),
        'runs_static': _rate(sum(r.collisions_static > 0 for r in results), n),
        'runs_at_fault': _rate(sum(r.collisions_at_fault > 0 for r in results), n),
        'runs_not_at_fault': _rate(sum(r.collisions_not_at_fault > 0 for r in results), n),
        'static_per_run': _mean([r.collisions_static for r in results]),
        'at_fault_per_run': _mean([r.collisions_at_fault for r in results]),
        'not_at_fault_per_run': _mean([r.collisions_not_at_fault for r in results]),
        'time_to_goal': _mean(times),
        'path_length': _mean([r.path_length for r in results]),
        'spl': _mean([r.spl for r in results]),
        'barn_score': _mean([r.barn_score for r in results]),
        'min_distance': _mean([r.min_clearance for r in results]),
        'least_ttc': _mean([min(r.min_ttc, 60.0) for r in results]),
        'optimal_length': _mean([r.optimal_length for r in results]),
    }
    return out
