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
perfect map would allow. A run ends when the robot is within the scene's goal
tolerance of the goal, or at the scene's duration. The same scene, rule and
seed give the same run. No ROS import.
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
from dyngrid_ros.sim.groundtruth import GroundTruth, GroundTruthFrame
from dyngrid_ros.sim.stepper import Event, RobotParams, Simulation
from dyngrid_ros.sim.world import World
import numpy as np

__all__ = ['DriveResult', 'GROUND_TRUTH', 'Planner', 'STOPPED_TURN', 'STOPPED_SPEED',
           'TruthWindow', 'default_planner', 'run_drive', 'summarize']

#: The name of the reference run fed the true occupancy grid.
GROUND_TRUTH = 'ground_truth'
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
    the obstacle, x, y).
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
    contacts: tuple[tuple[float, str, str, float, float], ...] = ()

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


class _Truth:
    """The true grid around the robot, rebuilt when a trigger changes the world."""

    def __init__(self, config: MapperConfig) -> None:
        self.resolution, self.size = config.resolution, config.size
        self.world: Any = None
        self.raster: TruthWindow | None = None

    def frame(self, simulation: Simulation, t: float, pose: tuple[float, float, float]) -> Any:
        if simulation.world is not self.world:
            self.world = simulation.world
            self.raster = TruthWindow(self.world, resolution=self.resolution, size=self.size)
        return self.raster.frame(t, pose)


class _MapSide:
    """
    The mapper as the node runs it: readings and odometry in stamp order, its timers.

    Both timers fire at every whole multiple of their period after the first
    message (at 0); a forgetting deadline fires before a message stamped after
    it, and after the publish due at the same time (as :mod:`dyngrid_ros.data_io.replay`
    fires them). With ``mapper`` None (the reference) the grid is the truth.
    """

    def __init__(self, config: MapperConfig, mapper: Mapper | None, truth: _Truth) -> None:
        self.mapper, self.truth = mapper, truth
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

    def publish(self, sim: Simulation) -> Any:
        """Give the grid published at ``sim.now_ns`` (a publish deadline)."""
        now = sim.now_ns
        self.next_publish += self.publish_ns
        if self.mapper is None:
            return self.truth.frame(sim, sim.t, self.odom[:3])
        self._forget_before(now)
        grid = self.mapper.occupancy()
        if self.next_forget == now:         # due with the publish: after it
            self._forget_before(now + 1)
        return grid


def run_drive(scene: str | DriveScene, rule: str, seed: int = 0, *,
              config: MapperConfig | None = None,
              planner: Planner | Callable[[], Planner] | None = None,
              robot: RobotParams | None = None, duration: float | None = None,
              record: list[Snapshot] | None = None, record_interval: float = 0.5
              ) -> DriveResult:
    """
    Drive ``scene`` once with the map of ``rule`` (or :data:`GROUND_TRUTH`).

    :param config: The mapper's configuration (defaults; ``rule`` replaces its rule).
    :param planner: A planner, or a callable that makes one (the avoider's by default).
    :param record: If a list, snapshots of the map, the truth and the robot are
        appended to it every ``record_interval`` seconds (for a GIF).
    """
    started = time.perf_counter(), time.process_time()
    if isinstance(scene, str):
        scene = build_drive_scene(scene, seed, duration=duration)
    elif duration is not None:
        scene.duration = float(duration)
    reference = rule == GROUND_TRUTH
    base = config or MapperConfig()
    config = base if reference or base.rule == rule else MapperConfig.from_parameters(
        {'rule': rule}, base=base)
    planner = planner if planner is not None else default_planner
    if not hasattr(planner, 'command'):
        planner = planner()
    sim = Simulation(scene, seed=seed, robot=robot, sonar=not reference)
    truth = _Truth(config)
    side = _MapSide(config, None if reference else Mapper(config), truth)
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
    return _score(scene, rule, seed, sim, reached_at,
                  (time.perf_counter() - started[0], time.process_time() - started[1]))


def _score(scene: DriveScene, rule: str, seed: int, sim: Simulation, reached_at: float | None,
           cost: tuple[float, float]) -> DriveResult:
    track = sim.trajectory()
    n = min(track.v.size, int(round(sim.t / track.dt)))
    still = (np.abs(track.v[:n]) < STOPPED_SPEED) & (np.abs(track.w[:n]) < STOPPED_TURN)
    steps = np.hypot(np.diff(track.x[:n + 1]), np.diff(track.y[:n + 1]))
    x, y, _ = sim.pose
    return DriveResult(
        scene=scene.name, rule=rule, seed=int(seed), reached=reached_at is not None,
        time_to_goal=reached_at, collisions_static=sim.contacts['static'],
        collisions_dynamic=sim.contacts['dynamic'],
        min_clearance=float(sim.min_clearance), time_stopped=float(still.sum() * track.dt),
        duration=sim.t, path_length=float(steps.sum()),
        final_distance=float(math.hypot(x - scene.goal[0], y - scene.goal[1])),
        wall_time=float(cost[0]), cpu_time=float(cost[1]),
        contacts=tuple(tuple(c) for c in sim.contact_log))


def summarize(results: Sequence[DriveResult]) -> dict[str, Any]:
    """
    Aggregate runs of one rule on one scene.

    :returns: runs, reached (count and fraction), median time to goal of the
        runs that reached it, collisions with static structure and with people
        or doors (totals, and runs with any), the smallest clearance, the mean
        time stopped and the mean wall and CPU time of a run.
    """
    n = len(results)
    times = [r.time_to_goal for r in results if r.time_to_goal is not None]
    return {
        'runs': n,
        'reached': sum(r.reached for r in results),
        'reached_fraction': sum(r.reached for r in results) / n if n else math.nan,
        'time_to_goal_median': float(np.median(times)) if times else None,
        'collisions_static': sum(r.collisions_static for r in results),
        'collisions_dynamic': sum(r.collisions_dynamic for r in results),
        'runs_with_static_collision': sum(r.collisions_static > 0 for r in results),
        'runs_with_dynamic_collision': sum(r.collisions_dynamic > 0 for r in results),
        'min_clearance': min((r.min_clearance for r in results), default=math.nan),
        'time_stopped_mean': float(np.mean([r.time_stopped for r in results])) if n else None,
        'wall_time_mean': float(np.mean([r.wall_time for r in results])) if n else None,
        'cpu_time_mean': float(np.mean([r.cpu_time for r in results])) if n else None,
    }
