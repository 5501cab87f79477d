"""
People who see the robot: the social force model (Helbing & Molnár, Phys. Rev. E 51, 1995).

A scene's people walk keyframes (:class:`~dyngrid_ros.sim.world.Person`)
whatever the robot does, as SocNavBench replays its pedestrians. A
:class:`Walker` keeps the same schedule as its keyframes (where to be when;
standing where they stand) but gets there by the social force model:

- a driving force ``(v_des - v) / tau`` towards the point of its keyframes
  ``lookahead`` seconds ahead, at no more than ``1.3 v0`` (the paper's
  ``v_max = 1.3 v_0``);
- a repulsion from the robot and from the other walkers, the paper's
  elliptical potential ``V(b) = V0 exp(-b / sigma)``, where ``2b`` is the sum
  of the distances from the walker to the other and to the other's position
  a step ``dt_ellipse`` ahead, less that step (so a walker keeps out of the
  way the other is going);
- a repulsion from walls, boxes and door leaves, ``U(d) = U0 exp(-d / R)``;
- forces from behind (outside a field of view of ``2 phi``) weigh ``c``;
- the push from the robot and from other walkers turned ``keep_right`` (10
  deg) to the walker's right, as people pass on one side: without it two
  walkers met exactly head on push straight back and never get by.

The paper's walkers are points; here distances are taken between the discs'
edges (the robot's footprint and the walker's radius), as crowd simulators
with bodies do, so that the repulsion at contact is the potential's
strength, not a fraction of it; and the plain distance's potential is added
to the ellipse's, as the ellipse is flat for a walker met head on.
Parameters are the paper's (V0 2.1 m^2/s^2, sigma 0.3 m, U0 10 m^2/s^2,
R 0.2 m, tau 0.5 s, 200 deg, c 0.5, step 2 s). The walkers are stepped at
``step`` seconds, semi-implicit Euler, and remember where they were, so that
:meth:`Walker.positions` answers for any instant already stepped, like a
blind person's keyframes. No ROS import.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Sequence

from dyngrid_ros.sim.world import Person, World
import numpy as np

__all__ = ['Crowd', 'SocialForceParams', 'Walker', 'describe', 'models']


@dataclass(frozen=True)
class SocialForceParams:
    """The model's constants (Helbing & Molnár 1995, section III)."""

    tau: float = 0.5                    # relaxation time (s)
    v0: float = 1.34                    # desired speed where the keyframes give none (m/s)
    speed_factor: float = 1.3           # v_max = 1.3 v0
    v_agent: float = 2.1                # V0 (m^2/s^2)
    sigma: float = 0.3                  # (m)
    dt_ellipse: float = 2.0             # the step of the elliptical potential (s)
    u_border: float = 10.0              # U0 (m^2/s^2)
    r_border: float = 0.2               # R (m)
    phi: float = math.radians(100.0)    # half the field of view
    behind: float = 0.5                 # c: weight of what is outside it
    lookahead: float = 1.0              # the keyframe point steered at, ahead (s)
    step: float = 0.04                  # integration step (s)
    reach: float = 3.0                  # others farther than this (m) exert nothing
    keep_right: float = math.radians(10.0)  # the push from others turned to the walker's right


class Walker:
    """
    A person of ``radius`` who follows ``person``'s keyframes by the social force.

    :attr:`walks` is the schedule (the blind person's keyframes);
    :meth:`positions` gives where the walker was, as stepped by :class:`Crowd`.
    """

    model = 'reactive'

    def __init__(self, person: Person) -> None:
        self.radius = person.radius
        self.follow(person)
        self._t = np.empty(256)
        self._xy = np.empty((256, 2))
        self._n = 0
        self.velocity = np.zeros(2)

    # -- the schedule -------------------------------------------------------------

    def scheduled(self, t: float) -> np.ndarray | None:
        """Where the keyframes put the person at ``t`` (None when absent)."""
        found = None
        for keys in self._keys:
            if t < keys[0, 0] or (len(keys) > 1 and t > keys[-1, 0]):
                continue
            if len(keys) == 1:
                found = keys[0, 1:]
            else:
                k = min(int(np.searchsorted(keys[:, 0], t, side='right')) - 1, len(keys) - 2)
                span = keys[k + 1, 0] - keys[k, 0]
                f = 0.0 if span <= 0 else (t - keys[k, 0]) / span
                found = keys[k, 1:] + f * (keys[k + 1, 1:] - keys[k, 1:])
        return None if found is None else np.array(found, dtype=float)

    def ahead(self, t: float, dt: float) -> np.ndarray | None:
        """Where the keyframes put the person ``dt`` after ``t``, within the walk of ``t``."""
        for keys in self._keys:
            if keys[0, 0] <= t and (len(keys) == 1 or t <= keys[-1, 0]):
                return self.scheduled(min(t + dt, keys[-1, 0]) if len(keys) > 1 else t)
        return self.scheduled(t + dt)

    def follow(self, person: Person) -> None:
        """Take ``person``'s keyframes as the schedule from now on (a scene's trigger)."""
        self.walks = person.walks
        self._keys = [np.asarray(w, dtype=float).reshape(-1, 3) for w in person.walks if w]

    # -- where it was -----------------------------------------------------------------

    @property
    def position(self) -> np.ndarray | None:
        if not self._n or not np.isfinite(self._xy[self._n - 1, 0]):
            return None
        return self._xy[self._n - 1].copy()

    @property
    def stepped(self) -> bool:
        return self._n > 0

    def record(self, t: float, xy: np.ndarray | None) -> None:
        if self._n == len(self._t):
            self._t = np.concatenate([self._t, np.empty(len(self._t))])
            self._xy = np.concatenate([self._xy, np.empty_like(self._xy)])
        self._t[self._n] = t
        self._xy[self._n] = (math.nan, math.nan) if xy is None else xy
        self._n += 1

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Positions ``(T, 3)`` as (x, y, radius), NaN where absent (as :class:`Person`)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.full((t.size, 3), np.nan)
        if not self._n:
            return out
        times = self._t[:self._n]
        xy = self._xy[:self._n]
        k = np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 1)
        j = np.minimum(k + 1, len(times) - 1)
        span = np.where(j > k, times[j] - times[k], 1.0)
        f = np.clip((t - times[k]) / span, 0.0, 1.0)
        # Between two present samples, linear; next to an absent one, the present one held.
        a, b = xy[k], xy[j]
        b = np.where(np.isfinite(b), b, a)
        a = np.where(np.isfinite(a), a, b)
        pos = a + f[:, None] * (b - a)
        ok = np.isfinite(pos[:, 0]) & (t >= times[0])
        out[ok, :2] = pos[ok]
        out[ok, 2] = self.radius
        return out


class Crowd:
    """
    The walkers of a world, stepped together with the robot as one more body to avoid.

    :param robot_radius: The robot's footprint radius (m).
    """

    def __init__(self, robot_radius: float, params: SocialForceParams | None = None) -> None:
        self.robot_radius = float(robot_radius)
        self.params = params or SocialForceParams()
        self.walkers: list[Walker] = []
        self.t = 0.0
        self._world: World | None = None
        self._fixed = np.zeros((0, 4))

    def adopt(self, world: World, t: float) -> World:
        """
        Give ``world`` with its people as walkers (the same walkers, by index, as before).

        A person that replaces the i-th one (a trigger's new keyframes) becomes
        that walker's schedule from ``t`` on.
        """
        people = []
        for i, person in enumerate(world.people):
            if isinstance(person, Walker):
                walker = person
            elif i < len(self.walkers):
                walker = self.walkers[i]
                walker.follow(person)
            else:
                walker = Walker(person)
            people.append(walker)
        self.walkers = people
        return replace(world, people=list(people))

    def step(self, t0: float, t1: float, robot_pose: Sequence[float], robot_speed: float,
             world: World) -> None:
        """Step every walker from ``t0`` to ``t1``, the robot driving on as it drives at ``t0``."""
        if not self.walkers:
            return
        p = self.params
        rx, ry, ryaw = (float(a) for a in robot_pose)
        rv = np.array([math.cos(ryaw), math.sin(ryaw)]) * float(robot_speed)
        t = max(self.t, t0)
        if not self.walkers[0].stepped:
            self._place(t, world)
        while t < t1 - 1e-9:
            dt = min(p.step, t1 - t)
            robot = np.array([rx, ry]) + rv * (t - t0)
            self._advance(t, dt, robot, rv, world)
            t += dt
        self.t = t

    def _place(self, t: float, world: World) -> None:
        for walker in self.walkers:
            walker.record(t, walker.scheduled(t))

    def _advance(self, t: float, dt: float, robot: np.ndarray, robot_v: np.ndarray,
                 world: World) -> None:
        p = self.params
        segments = self._segments(world, t)
        states = [(w, w.position) for w in self.walkers]
        new = []
        for i, (walker, pos) in enumerate(states):
            goal = walker.scheduled(t + dt)
            if goal is None:
                new.append(None)
                continue
            if pos is None:                       # (re)enters where its keyframes say
                walker.velocity = np.zeros(2)
                new.append(goal)
                continue
            top = p.speed_factor * max(p.v0, self._schedule_speed(walker, t))
            force = self._drive(walker, pos, t, top)
            others = [(robot, robot_v, self.robot_radius)]
            others += [(q, w.velocity, w.radius) for j, (w, q) in enumerate(states)
                       if j != i and q is not None]
            for q, qv, qr in others:
                if abs(q[0] - pos[0]) < p.reach and abs(q[1] - pos[1]) < p.reach:
                    force += self._weigh(walker, self._repulsion(pos, walker.radius, q, qv, qr))
            force += self._walls(pos, walker, segments)
            v = walker.velocity + dt * force
            speed = float(np.hypot(*v))
            if speed > top:
                v *= top / speed
            walker.velocity = v
            new.append(pos + dt * v)
        for walker, xy in zip(self.walkers, new):
            walker.record(t + dt, xy)

    def _segments(self, world: World, t: float) -> np.ndarray:
        # Walls and boxes that stand for ever once per world; the rest at t.
        if world is not self._world:
            self._world = world
            always = World(walls=world.walls, boxes=[
                b for b in world.boxes if b.present == ((0.0, math.inf),)])
            self._fixed = always.segments_at(np.zeros(1))[0]
            self._rest = World(boxes=[b for b in world.boxes
                                      if b.present != ((0.0, math.inf),)], doors=world.doors)
        if not self._rest.n_segments:
            return self._fixed
        rest = self._rest.segments_at(np.array([t]))[0]
        return np.concatenate([self._fixed, rest[np.isfinite(rest).all(axis=1)]])

    def _schedule_speed(self, walker: Walker, t: float) -> float:
        a, b = walker.scheduled(t), walker.scheduled(t + 0.1)
        if a is None or b is None:
            return 0.0
        return float(np.hypot(*(b - a))) / 0.1

    def _drive(self, walker: Walker, pos: np.ndarray, t: float, top: float) -> np.ndarray:
        p = self.params
        target = walker.ahead(t, p.lookahead)
        if target is None:
            return -walker.velocity / p.tau
        desired = (target - pos) / p.lookahead
        speed = float(np.hypot(*desired))
        if speed > top:
            desired *= top / speed
        return (desired - walker.velocity) / p.tau

    def _repulsion(self, pos: np.ndarray, radius: float, other: np.ndarray, other_v: np.ndarray,
                   other_radius: float) -> np.ndarray:
        # -grad of V0 exp(-b / sigma), b the semi-minor axis of the ellipse through pos
        # with foci at the other and at the other one step ahead, taken edge to edge;
        # and the same potential of the plain distance between the edges, so that a
        # walker met head on (where the ellipse is flat) still pushes.
        p = self.params
        step = other_v * p.dt_ellipse
        s = float(np.hypot(*step))

        def potential(q: np.ndarray) -> float:
            r = q - other
            d = float(np.hypot(*r))
            ahead = float(np.hypot(*(r - step)))
            b = 0.5 * math.sqrt(max((d + ahead) ** 2 - s * s, 0.0))
            edge = radius + other_radius
            return p.v_agent * (math.exp(-max(b - edge, -0.2) / p.sigma)
                                + math.exp(-max(d - edge, -0.2) / p.sigma))

        e = 1e-4
        gx = (potential(pos + (e, 0.0)) - potential(pos - (e, 0.0))) / (2 * e)
        gy = (potential(pos + (0.0, e)) - potential(pos - (0.0, e))) / (2 * e)
        force = -np.array([gx, gy])
        # People pass on their right: the push turned a little that way (left alone, two
        # walkers met exactly head on push straight back and never get by).
        c, si = math.cos(p.keep_right), math.sin(p.keep_right)
        return np.array([c * force[0] - si * force[1], si * force[0] + c * force[1]])

    def _weigh(self, walker: Walker, force: np.ndarray) -> np.ndarray:
        p = self.params
        v = walker.velocity
        speed, size = float(np.hypot(*v)), float(np.hypot(*force))
        if speed < 1e-6 or size < 1e-12:
            return force
        # In view when the force pushes back against the way it walks (the paper's e . (-f)).
        seen = float(np.dot(v / speed, -force)) >= size * math.cos(p.phi)
        return force if seen else p.behind * force

    def _walls(self, pos: np.ndarray, walker: Walker, segments: np.ndarray) -> np.ndarray:
        if not len(segments):
            return np.zeros(2)
        p = self.params
        ax, ay = segments[:, 0], segments[:, 1]
        ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
        along = (pos[0] - ax) * ex + (pos[1] - ay) * ey
        s = np.clip(along / np.maximum(ex * ex + ey * ey, 1e-18), 0.0, 1.0)
        dx, dy = pos[0] - (ax + s * ex), pos[1] - (ay + s * ey)
        d = np.maximum(np.hypot(dx, dy), 1e-6)
        gap = np.maximum(d - walker.radius, -0.1)
        size = p.u_border / p.r_border * np.exp(-gap / p.r_border)
        near = d < 2.0
        return np.array([np.sum((size * dx / d)[near]), np.sum((size * dy / d)[near])])


def models(world: World) -> list[str]:
    """Each person's model in ``world``: ``'blind'`` or ``'reactive'``."""
    return [getattr(person, 'model', 'blind') for person in world.people]


def describe(world: Any) -> list[dict[str, Any]]:
    """Each person of ``world`` for the JSON: its model, radius and first keyframe."""
    out = []
    for person in world.people:
        first = person.walks[0][0] if person.walks and person.walks[0] else None
        out.append({'model': getattr(person, 'model', 'blind'), 'radius': person.radius,
                    'appears': None if first is None else [round(v, 3) for v in first]})
    return out
