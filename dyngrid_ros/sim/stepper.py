"""
The simulator stepped on velocity commands: a Pioneer 3-DX that goes where it is told.

:class:`Simulation` advances a :class:`~dyngrid_ros.sim.drive_scenes.DriveScene`
one control interval at a time: the robot follows the command of the interval
within the differential-drive limits of :class:`RobotParams`, the sonar ring
fires on the firmware schedule (:func:`~dyngrid_ros.sim.sonar_physics.firing_schedule`,
:func:`~dyngrid_ros.sim.sonar_physics.fire`) from the poses driven so far, and
odometry is reported at a fixed rate. What comes out of an interval is a list
of :class:`Event` in time order, for the mapper in-process (``dyngrid drive``)
or as ROS messages (``dyngrid sim``).

The robot is a disc. A step that would push it into a true obstacle (deeper
than it already is) stops it at the point of contact, as a bumper or a motor
stall would; a person may still walk into it. Every contact of the footprint
with an obstacle is counted once, from touch (clearance below
:data:`TOUCH`) until the robot is clear again (above :data:`RELEASE`), split
into static structure (walls, boxes) and people or doors, and into *at
fault* or not: at fault when, at the instant of touch, the robot's own motion
was closing the gap at more than :data:`AT_FAULT_SPEED` (nuPlan's rule: a
collision of a stopped ego is not its fault). The least time to collision
seen is kept too: each object's clearance over the rate it was closing at,
both moving as they moved.

People come as they are in the scene (blind walkers on their keyframes) or,
with ``pedestrians='reactive'``, as :class:`~dyngrid_ros.sim.social_force.Crowd`
walkers that see the robot and avoid it; they are stepped ahead of each
interval from the robot's pose and speed at its start. No ROS import.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Sequence

from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.ring import PIONEER_16, SensorPose
from dyngrid_ros.sim.drive_scenes import DriveScene
from dyngrid_ros.sim.robot import Trajectory
from dyngrid_ros.sim.sonar_physics import fire, firing_schedule, SonarModel
from dyngrid_ros.sim.world import World
import numpy as np

__all__ = ['AT_FAULT_SPEED', 'Contact', 'Event', 'Obstacles', 'PEDESTRIANS', 'RELEASE',
           'RobotParams', 'Simulation', 'TOUCH']

#: A contact begins when the footprint comes this close (m) to an obstacle...
TOUCH = 0.005
#: ... and ends once it is this far (m) again.
RELEASE = 0.02
#: A contact is the robot's fault when it closed the gap faster than this (m/s).
AT_FAULT_SPEED = 0.05
#: How people walk: on their keyframes whatever the robot does, or seeing it.
PEDESTRIANS = ('blind', 'reactive')


@dataclass(frozen=True)
class RobotParams(ParamSet):
    """
    The Pioneer 3-DX as the simulator drives it.

    Top speeds from the Pioneer 3 Operations Manual's specifications of the
    P3-DX (1.2 m/s forward, 300 deg/s rotation); accelerations as the ARCOS
    firmware defaults (TransAcc = TransDecel = 300 mm/s^2, RotAcc = RotDecel =
    100 deg/s^2); the footprint a disc of the manual's swing radius, 26.7 cm
    (ARIA's ``p3dx.p`` has RobotRadius 250 mm).
    """

    prefix = 'robot'

    max_speed: float = param(1.2, 'top forward and backward speed (m/s)', low=0.0,
                             high=10.0, low_open=True)
    max_turn_rate: float = param(math.radians(300.0), 'top turn rate (rad/s)', low=0.0,
                                 high=20.0, low_open=True)
    acceleration: float = param(0.3, 'forward acceleration and deceleration (m/s^2)',
                                low=0.0, high=20.0, low_open=True)
    turn_acceleration: float = param(math.radians(100.0), 'turn acceleration (rad/s^2)',
                                     low=0.0, high=50.0, low_open=True)
    radius: float = param(0.267, 'radius of the disc footprint (m)', low=0.05, high=2.0)
    step: float = param(0.01, 'integration step (s)', low=0.001, high=0.05)
    odom_rate: float = param(20.0, 'odometry messages per second (Hz)', low=1.0, high=200.0)


class Contact(NamedTuple):
    """
    The start of one contact: when, with what (``'static'`` or ``'dynamic'``), where.

    ``closing`` is the speed (m/s) at which the robot's own motion closed the
    gap at touch (negative: it was moving away); ``at_fault`` is whether
    that was more than :data:`AT_FAULT_SPEED`.
    """

    t: float
    kind: str
    obstacle: str
    x: float
    y: float
    closing: float = 0.0
    at_fault: bool = False


class Event(NamedTuple):
    """
    Something the robot reports at ``stamp_ns``.

    ``kind`` is ``'odom'`` (``data`` = (x, y, yaw, v, w), the pose in the
    odometry frame, which is the world's) or ``'range'`` (``data`` = (sensor,
    range in m: +inf for no echo, -inf for too close)).
    """

    stamp_ns: int
    kind: str
    data: tuple


class Obstacles:
    """
    Every solid object of a world, for clearances: walls, boxes, doors, people.

    Columns of :meth:`clearance` come in that order, one per object;
    :attr:`static` marks the static structure (walls and boxes).
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self.walls = np.array([(w.x0, w.y0, w.x1, w.y1) for w in world.walls],
                              dtype=float).reshape(-1, 4)
        self.box_sides = np.array(
            [np.column_stack([b.corners(), np.roll(b.corners(), -1, axis=0)])
             for b in world.boxes], dtype=float).reshape(-1, 4)
        self.segments = np.concatenate([self.walls, self.box_sides])
        self._always = all(b.present == ((0.0, math.inf),) for b in world.boxes)
        self.static = np.zeros(len(world.walls) + len(world.boxes) + len(world.doors)
                               + len(world.people), dtype=bool)
        self.static[:len(world.walls) + len(world.boxes)] = True

    def name(self, k: int) -> str:
        """Name column ``k`` of :meth:`clearance` (``wall 3``, ``box 0``, ``person 1``)."""
        for kind, items in (('wall', self.world.walls), ('box', self.world.boxes),
                            ('door', self.world.doors), ('person', self.world.people)):
            if k < len(items):
                return f'{kind} {k}'
            k -= len(items)
        raise IndexError(k)

    def clearance(self, cx: np.ndarray, cy: np.ndarray, t: np.ndarray, radius: float
                  ) -> np.ndarray:
        """
        Clearance (m) of a disc of ``radius`` centred at (cx, cy) at instants ``t``, all (T,).

        :returns: (T, K), one column per object; negative is overlap; absent
            objects are infinitely far.
        """
        world = self.world
        px, py = cx[:, None], cy[:, None]
        n_walls, n_boxes = len(world.walls), len(world.boxes)
        d = _segment_distance(px, py, self.segments[None])
        parts = [d[:, :n_walls]]
        if n_boxes:
            sides = d[:, n_walls:].reshape(len(t), n_boxes, 4).min(axis=-1)
            if not self._always:
                present = np.column_stack([b.active(t) for b in world.boxes])
                sides = np.where(present, sides, np.inf)
            parts.append(sides)
        if world.doors:
            leaves = np.stack([door.segments(t) for door in world.doors], axis=1)
            parts.append(_segment_distance(px, py, leaves))
        if world.people:
            discs = np.stack([p.positions(t) for p in world.people], axis=1)
            parts.append(np.hypot(px - discs[..., 0], py - discs[..., 1]) - discs[..., 2])
        d = np.concatenate(parts, axis=1) - radius
        return np.where(np.isnan(d), np.inf, d)


def _segment_distance(px: np.ndarray, py: np.ndarray, segments: np.ndarray) -> np.ndarray:
    # Distance of points (T, 1) to segments (T or 1, N, 4); NaN for NaN segments.
    ax, ay = segments[..., 0], segments[..., 1]
    ex, ey = segments[..., 2] - ax, segments[..., 3] - ay
    with np.errstate(invalid='ignore'):
        s = np.clip(((px - ax) * ex + (py - ay) * ey) / np.maximum(ex * ex + ey * ey, 1e-18),
                    0.0, 1.0)
        return np.hypot(px - ax - s * ex, py - ay - s * ey)


class Simulation:
    """
    One run of a scene, advanced by :meth:`advance` with the command of each interval.

    :param scene: The scene (its world, start, goal and triggers).
    :param seed: Seed of the sonar noise.
    :param sonar: False to fire no sonar (a run fed the ground truth needs none).
    :param pedestrians: ``'blind'`` (the scene's keyframes) or ``'reactive'`` (the
        social force: people who see the robot and avoid it).
    """

    def __init__(self, scene: DriveScene, *, seed: int = 0, robot: RobotParams | None = None,
                 model: SonarModel | None = None, ring: Sequence[SensorPose] = PIONEER_16,
                 sonar: bool = True, pedestrians: str = 'blind') -> None:
        if pedestrians not in PEDESTRIANS:
            raise ValueError(f'pedestrians = {pedestrians!r}: expected one of '
                             f'{", ".join(PEDESTRIANS)}')
        self.scene = scene
        self.robot = robot or RobotParams()
        self.model = model or SonarModel()
        self.ring = tuple(ring)
        self.crowd = None
        if pedestrians == 'reactive':
            from dyngrid_ros.sim.social_force import Crowd
            self.crowd = Crowd(self.robot.radius)
        self.world = self.crowd.adopt(scene.world, 0.0) if self.crowd else scene.world
        self.sonar = sonar
        self._rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(1)[0])
        self.dt_ns = int(round(self.robot.step * 1e9))
        self.duration_ns = int(round(scene.duration * 1e9))
        steps = self.duration_ns // self.dt_ns + 2
        self._x, self._y, self._yaw = np.empty(steps), np.empty(steps), np.empty(steps)
        self._v, self._w = np.zeros(steps), np.zeros(steps)
        self._x[0], self._y[0], self._yaw[0] = scene.start
        self.steps = 0                      # poses known: 0 .. steps
        self.v = self.w = 0.0               # the wheels' speed now
        self.now_ns = 0                     # events reported up to here
        self._fire_ns, self._sensors = firing_schedule(self.duration_ns, n_sensors=len(ring))
        self._next_slot = 0
        self._odom_ns = int(round(1e9 / self.robot.odom_rate))
        self._next_odom = 0
        self._pending = list(scene.triggers)
        self.fired: list[tuple[float, str]] = []
        self.contacts = {'static': 0, 'dynamic': 0}
        self.contact_log: list[Contact] = []
        self.min_clearance = math.inf
        self.min_ttc = math.inf
        self._last_clearance: np.ndarray | None = None
        self._touching = np.zeros(0, dtype=bool)
        self._geometry: Obstacles | None = None
        self.pose = tuple(scene.start)
        self._check_contacts(np.array([0.0]), np.array([scene.start[0]]),
                             np.array([scene.start[1]]))

    # -- state ------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Give the simulated time reported so far (s)."""
        return self.now_ns * 1e-9

    @property
    def done(self) -> bool:
        return self.now_ns >= self.duration_ns

    @property
    def odom_period_ns(self) -> int:
        """Give the period of the odometry (ns)."""
        return self._odom_ns

    def trajectory(self) -> Trajectory:
        """Give the true trajectory driven so far (views of the run's arrays)."""
        n = self.steps + 1
        return Trajectory(self.robot.step, self._x[:n], self._y[:n], self._yaw[:n],
                          self._v[:max(1, n - 1)], self._w[:max(1, n - 1)])

    def pose_at(self, t: float) -> tuple[float, float, float]:
        """Give the true pose at ``t`` (linear between steps; held after the last)."""
        k = min(max(0.0, t / self.robot.step), float(self.steps))
        i = min(int(k), max(0, self.steps - 1))
        f = k - i
        j = min(i + 1, self.steps)
        return tuple(float(a[i] + f * (a[j] - a[i])) for a in (self._x, self._y, self._yaw))

    def velocity_at(self, t: float) -> tuple[float, float]:
        i = min(max(0, int(t / self.robot.step)), max(0, self.steps - 1))
        return float(self._v[i]), float(self._w[i])

    # -- stepping -----------------------------------------------------------------

    def advance(self, until_ns: int, command: tuple[float, float]) -> list[Event]:
        """
        Drive with ``command`` = (v, w) until ``until_ns``; give the events since the last call.

        The command applies from the first integration step that has not yet
        begun; the robot is driven to the step at or after ``until_ns``.
        """
        until_ns = min(int(until_ns), self.duration_ns)
        last = -(-until_ns // self.dt_ns)
        if last > self.steps:
            if self.crowd is not None:
                i = self.steps
                self.crowd.step(i * self.robot.step, last * self.robot.step,
                                (self._x[i], self._y[i], self._yaw[i]), self.v, self.world)
            self._drive(last - self.steps, command)
        events = self._odometry(until_ns)
        if self.sonar:
            events += self._fire(until_ns)
        events.sort(key=lambda e: (e.stamp_ns, e.kind != 'odom'))
        self.now_ns = until_ns
        self.pose = self.pose_at(until_ns * 1e-9)
        self._trigger(until_ns * 1e-9)
        return events

    def _ramp(self, n: int, command: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        r = self.robot
        v_cmd = max(-r.max_speed, min(r.max_speed, float(command[0])))
        w_cmd = max(-r.max_turn_rate, min(r.max_turn_rate, float(command[1])))
        k = np.arange(1, n + 1) * r.step
        v = self.v + np.clip(v_cmd - self.v, -r.acceleration * k, r.acceleration * k)
        w = self.w + np.clip(w_cmd - self.w, -r.turn_acceleration * k, r.turn_acceleration * k)
        return v, w

    def _drive(self, n: int, command: tuple[float, float]) -> None:
        v, w = self._ramp(n, command)
        dt = self.robot.step
        i0 = self.steps
        x0, y0, yaw0 = self._x[i0], self._y[i0], self._yaw[i0]
        # Exact for each constant-velocity step taken at its midpoint heading.
        yaw = yaw0 + np.cumsum(w * dt)
        mid = yaw - 0.5 * w * dt
        x = x0 + np.cumsum(v * dt * np.cos(mid))
        y = y0 + np.cumsum(v * dt * np.sin(mid))
        t = (i0 + 1 + np.arange(n)) * dt
        # Would a step push the footprint deeper into something?
        r = self.robot.radius
        cx = np.concatenate([[x0], x])
        cy = np.concatenate([[y0], y])
        obstacles = self._obstacles()
        after = obstacles.clearance(x, y, t, r)
        new = after.min(axis=1)
        bad = np.zeros(0, dtype=int)
        speed = v.copy()                    # as commanded, before a contact stops it
        if new.min() < 0.0:
            stay = obstacles.clearance(cx[:-1], cy[:-1], t, r).min(axis=1)
            bad = np.nonzero((new < 0.0) & (new < stay - 1e-9))[0]
        if bad.size:
            j = int(bad[0])
            f = self._contact_fraction(cx[j], cy[j], x[j] - cx[j], y[j] - cy[j], t[j])
            x[j:] = cx[j] + f * (x[j] - cx[j])
            y[j:] = cy[j] + f * (y[j] - cy[j])
            yaw[j:] = yaw[j]
            v[j:] = 0.0
            w[j:] = 0.0
        sl = slice(i0 + 1, i0 + 1 + n)
        self._x[sl], self._y[sl], self._yaw[sl] = x, y, yaw
        self._v[i0:i0 + n], self._w[i0:i0 + n] = v, w
        self.v, self.w = float(v[-1]), float(w[-1])
        self.steps += n
        self._check_contacts(t, x, y, None if bad.size else after, speed, yaw - 0.5 * w * dt)

    def _contact_fraction(self, x0: float, y0: float, dx: float, dy: float, t: float) -> float:
        # The largest fraction of the step (in 1/64ths) that keeps the footprint out.
        f = np.linspace(0.0, 1.0, 65)
        c = self._obstacles().clearance(x0 + f * dx, y0 + f * dy, np.full(f.size, t),
                                        self.robot.radius).min(axis=1)
        out = np.nonzero(c < 0.0)[0]
        return float(f[max(0, out[0] - 1)]) if out.size else 1.0

    def _obstacles(self) -> Obstacles:
        if self._geometry is None or self._geometry.world is not self.world:
            self._geometry = Obstacles(self.world)
        return self._geometry

    def _check_contacts(self, t: np.ndarray, x: np.ndarray, y: np.ndarray,
                        c: np.ndarray | None = None, v: np.ndarray | None = None,
                        heading: np.ndarray | None = None) -> None:
        obstacles = self._obstacles()
        static = obstacles.static
        if c is None:
            c = obstacles.clearance(x, y, t, self.robot.radius)
        if self._touching.size != c.shape[1]:
            self._touching = np.zeros(c.shape[1], dtype=bool)
            self._last_clearance = None
        self.min_clearance = min(self.min_clearance, float(c.min()))
        self._time_to_collision(c)
        for k, row in enumerate(c):
            began = ~self._touching & (row < TOUCH)
            self._touching = np.where(self._touching, row <= RELEASE, row < TOUCH)
            if began.any():
                self.contacts['static'] += int(began[static].sum())
                self.contacts['dynamic'] += int(began[~static].sum())
                for j in np.nonzero(began)[0]:
                    closing = 0.0 if v is None else self._closing(
                        int(j), float(t[k]), float(x[k]), float(y[k]), float(v[k]),
                        float(heading[k]))
                    self.contact_log.append(Contact(
                        round(float(t[k]), 3), 'static' if static[j] else 'dynamic',
                        obstacles.name(int(j)), round(float(x[k]), 3), round(float(y[k]), 3),
                        round(closing, 3), closing > AT_FAULT_SPEED))

    def _closing(self, j: int, t: float, x: float, y: float, v: float, heading: float) -> float:
        # The robot's own share of the rate its clearance to object j falls at: its
        # velocity against the clearance's gradient (the object held where it is at t).
        e = 1e-3
        px = np.array([x - e, x + e, x, x])
        py = np.array([y, y, y - e, y + e])
        c = self._obstacles().clearance(px, py, np.full(4, t), self.robot.radius)[:, j]
        if not np.isfinite(c).all():
            return 0.0
        gx, gy = (c[1] - c[0]) / (2 * e), (c[3] - c[2]) / (2 * e)
        return -float(v * (math.cos(heading) * gx + math.sin(heading) * gy))

    def _time_to_collision(self, c: np.ndarray) -> None:
        # Clearance over the rate it falls at, step to step, while clear.
        both = np.concatenate([self._last_clearance[None], c]) \
            if self._last_clearance is not None else c
        self._last_clearance = c[-1].copy()
        if both.shape[0] < 2:
            return
        before, now = both[:-1], both[1:]
        with np.errstate(invalid='ignore'):
            rate = (before - now) / self.robot.step
            ok = np.isfinite(before) & np.isfinite(now) & (now > TOUCH) & (rate > 1e-6)
        if ok.any():
            self.min_ttc = min(self.min_ttc, float((now[ok] / rate[ok]).min()))

    def _odometry(self, until_ns: int) -> list[Event]:
        events = []
        while self._next_odom <= until_ns:
            t = self._next_odom * 1e-9
            x, y, yaw = self.pose_at(t)
            v, w = self.velocity_at(t)
            events.append(Event(self._next_odom, 'odom', (x, y, yaw, v, w)))
            self._next_odom += self._odom_ns
        return events

    def _fire(self, until_ns: int) -> list[Event]:
        start = self._next_slot
        stop = int(np.searchsorted(self._fire_ns, until_ns, side='right'))
        if stop <= start:
            return []
        self._next_slot = stop
        times = self._fire_ns[start:stop]
        sensors = self._sensors[start:stop]
        ranges = fire(self.world, self.trajectory(), self.ring, times * 1e-9, sensors,
                      self.model, self._rng)
        events = []
        for k in range(len(times)):
            for s, r in zip(sensors[k], ranges[k]):
                if s >= 0:
                    events.append(Event(int(times[k]), 'range', (int(s), float(r))))
        return events

    def _trigger(self, t: float) -> None:
        # Scene events that wait for the robot (a door that opens after it arrives).
        x, y = self.pose[0], self.pose[1]
        for trigger in list(self._pending):
            if math.hypot(x - trigger.x, y - trigger.y) <= trigger.radius:
                self._pending.remove(trigger)
                self.world = trigger.apply(self.world, t)
                if self.crowd is not None:
                    self.world = self.crowd.adopt(self.world, t)
                self.fired.append((t, trigger.name))
