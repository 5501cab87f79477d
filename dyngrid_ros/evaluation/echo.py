"""
The echo test: does the map keep what the sonar just heard? (no ROS import).

It needs no ground truth, so it scores real logs and simulated ones alike. For
every *fresh echo* — a reading with a finite range in ``[min_range,
max_range)`` whose value differs from the same transducer's previous value (a
driver such as RosAria repeats a transducer's last range in every cloud until
it fires again: a repeat is not a new reading and is not scored) — it looks at
the newest published map whose ``header.stamp`` is older than the reading,
that is, the map an avoidance node was driving by when the echo came:

- *arc cells*: the cells whose centre lies within ``arc_halfwidth`` (0.075 m)
  of the range from the transducer and within ``arc_angle`` (15 deg) of its
  acoustic axis. The echo is **supported** when one arc cell is shown
  occupied (>= 65), **contradicted** when every arc cell is known and shown
  free (<= 35): the map said "nothing there" where the sonar just heard
  something; **uncertain** otherwise.
- *path cells*: centre between ``path_start`` (0.25 m) and range -
  ``path_margin`` (0.25 m) from the transducer and within ``path_angle``
  (4 deg) of the axis: the sound went through them, so none of them can be an
  obstacle. Among the echoes whose path holds a cell, **phantom** is the share
  with a path cell shown occupied (the map shows an obstacle that the sonar
  saw through).

Echoes before the first map, or whose arc lies wholly outside the map's
window, are not scored; they are counted (``before_first_map``,
``outside_window``), as are repeats, readings without a pose and readings
that are no echo. Feed an :class:`EchoScorer` the frames of a replay
(:class:`~dyngrid_ros.data_io.replay.MapFrame` and
:class:`~dyngrid_ros.data_io.replay.ReadingFrame`, in log order; others are ignored)
and read an :class:`EchoMetrics`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
import math
from typing import Any, Callable, Iterable

import numpy as np

__all__ = ['EchoMetrics', 'EchoScorer', 'EchoTestConfig', 'arc_and_path_cells', 'score_echoes']


@dataclass(frozen=True)
class EchoTestConfig:
    """The echo test's geometry and thresholds (see the module docstring)."""

    arc_halfwidth: float = 0.075
    arc_angle: float = math.radians(15.0)
    path_start: float = 0.25
    path_margin: float = 0.25
    path_angle: float = math.radians(4.0)
    occupied_above: int = 65
    free_below: int = 35


@dataclass
class EchoMetrics:
    """
    The echo test of one run; :meth:`as_dict` for JSON.

    Shares are of the scored echoes (phantom: of the echoes whose path holds a
    cell) and None when there is none.
    """

    readings: int = 0
    echoes: int = 0
    repeats: int = 0
    no_pose: int = 0
    before_first_map: int = 0
    outside_window: int = 0
    scored: int = 0
    supported: int = 0
    contradicted: int = 0
    uncertain: int = 0
    with_path: int = 0
    phantom: int = 0
    supported_share: float | None = None
    contradicted_share: float | None = None
    uncertain_share: float | None = None
    phantom_share: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        """One line: the shares and what was not scored."""
        def pct(value: float | None) -> str:
            return '-' if value is None else f'{100.0 * value:.1f} %'

        return (f'echo test: {self.scored} fresh echoes scored: supported '
                f'{pct(self.supported_share)}, contradicted {pct(self.contradicted_share)}, '
                f'uncertain {pct(self.uncertain_share)}; phantom on the path '
                f'{pct(self.phantom_share)} (of {self.with_path}); not scored: '
                f'{self.repeats} repeats, {self.before_first_map} before the first map, '
                f'{self.outside_window} outside the window, {self.no_pose} without pose')


def arc_and_path_cells(x: float, y: float, yaw: float, range_: float, origin_x: float,
                       origin_y: float, resolution: float, width: int, height: int,
                       config: EchoTestConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Give the flat indices of a grid's arc cells and path cells for one echo.

    The transducer is at (x, y) with its axis at ``yaw`` (map frame); the grid
    has its corner of cell (0, 0) at (``origin_x``, ``origin_y``). Cells
    outside the grid are left out.
    """
    cfg = config or EchoTestConfig()
    reach = range_ + cfg.arc_halfwidth
    c0 = max(0, int(math.floor((x - reach - origin_x) / resolution)))
    c1 = min(width, int(math.floor((x + reach - origin_x) / resolution)) + 1)
    r0 = max(0, int(math.floor((y - reach - origin_y) / resolution)))
    r1 = min(height, int(math.floor((y + reach - origin_y) / resolution)) + 1)
    if c0 >= c1 or r0 >= r1:
        empty = np.zeros(0, np.intp)
        return empty, empty
    cols = np.arange(c0, c1)
    rows = np.arange(r0, r1)
    dx = origin_x + (cols + 0.5) * resolution - x
    dy = origin_y + (rows + 0.5) * resolution - y
    dist = np.hypot(dx[None, :], dy[:, None])
    angle = np.abs((np.arctan2(dy[:, None], dx[None, :]) - yaw + math.pi)
                   % (2.0 * math.pi) - math.pi)
    flat = rows[:, None] * width + cols[None, :]
    arc = (np.abs(dist - range_) <= cfg.arc_halfwidth) & (angle <= cfg.arc_angle)
    path = ((dist >= cfg.path_start) & (dist <= range_ - cfg.path_margin)
            & (angle <= cfg.path_angle))
    return flat[arc], flat[path]


class EchoScorer:
    """Accumulate the echo test over a replay, frame by frame."""

    #: Maps kept to find the newest one older than a reading.
    KEEP = 8

    def __init__(self, config: EchoTestConfig | None = None, *,
                 cells: Callable[..., tuple[np.ndarray, np.ndarray]] = arc_and_path_cells
                 ) -> None:
        self.config = config or EchoTestConfig()
        # What gives an echo's arc and path cells: arc_and_path_cells, or a memo of it
        # that replays of one log share (the geometry does not depend on the map's values).
        self._cells = cells
        self._m = EchoMetrics()
        self._maps: deque[tuple[int, Any, np.ndarray]] = deque(maxlen=self.KEEP)
        self._previous: dict[int, float] = {}

    def add(self, frame: Any) -> None:
        """Take the next frame of a replay: a map or a reading (others are ignored)."""
        if hasattr(frame, 'header_ns'):
            # The data may be a view of the mapper's buffer: keep a copy.
            self._maps.append((frame.header_ns, frame.grid,
                               np.array(frame.grid.data, np.int8).reshape(-1)))
        elif hasattr(frame, 'range_'):
            self.add_reading(frame.stamp_ns, frame.sensor, frame.range_, frame.min_range,
                             frame.max_range, frame.sensor_pose)

    def add_reading(self, stamp_ns: int, sensor: int, range_: float, min_range: float,
                    max_range: float, sensor_pose: tuple[float, float, float] | None) -> None:
        """Score one reading against the newest map whose header is older than it."""
        m = self._m
        m.readings += 1
        previous = self._previous.get(sensor)
        self._previous[sensor] = range_
        if not (math.isfinite(range_) and min_range <= range_ < max_range * (1.0 - 1e-6)):
            return
        m.echoes += 1
        if previous == range_:
            m.repeats += 1
            return
        if sensor_pose is None:
            m.no_pose += 1
            return
        chosen = None
        for header_ns, grid, data in reversed(self._maps):
            if header_ns < stamp_ns:
                chosen = grid, data
                break
        if chosen is None:
            m.before_first_map += 1
            return
        grid, data = chosen
        arc, path = self._cells(*sensor_pose, range_, grid.origin_x, grid.origin_y,
                                grid.resolution, grid.width, grid.height, self.config)
        if arc.size == 0:
            m.outside_window += 1
            return
        cfg = self.config
        m.scored += 1
        values = data[arc]
        if (values >= cfg.occupied_above).any():
            m.supported += 1
        elif (values >= 0).all() and (values <= cfg.free_below).all():
            m.contradicted += 1
        else:
            m.uncertain += 1
        if path.size:
            m.with_path += 1
            if (data[path] >= cfg.occupied_above).any():
                m.phantom += 1

    def result(self) -> EchoMetrics:
        """Give the metrics so far."""
        m = self._m
        share = (lambda n: n / m.scored if m.scored else None)
        return EchoMetrics(**dict(
            asdict(m), supported_share=share(m.supported),
            contradicted_share=share(m.contradicted), uncertain_share=share(m.uncertain),
            phantom_share=m.phantom / m.with_path if m.with_path else None))


def score_echoes(frames: Iterable[Any], config: EchoTestConfig | None = None) -> EchoMetrics:
    """Score a whole replay (run with ``readings=True``)."""
    scorer = EchoScorer(config)
    for frame in frames:
        scorer.add(frame)
    return scorer.result()
