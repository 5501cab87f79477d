"""
Map quality without ground truth: what the map shows where the robot itself is.

A real log has no ground truth, but it has one certain fact: where the robot
is, there is no obstacle. Feed a :class:`PathScorer` the
:class:`~dyngrid_ros.data_io.replay.MapFrame` objects of a replay (other frames are
ignored) and read a :class:`PathMetrics`. No ROS import.

- *Footprint*: the cells whose centre lies within ``footprint_radius`` of the
  robot's pose (the frame's latest odometry). Default 0.15 m: inside a Pioneer
  3-DX's 0.38 m wide body around its centre of rotation, so every such cell is
  truly free. ``footprint_occupied_fraction`` is the fraction of those cells,
  summed over every frame, that the frame shows occupied (value at least
  ``occupied_above``, 65 as in :mod:`dyngrid_ros.evaluation.scene`); it should be
  about zero. Unknown cells count as not occupied (``footprint_known_fraction``
  says how many were known).
- *Swept path*: the union of the footprints of the last ``recent`` seconds
  (default 2 s) of poses, checked in the current frame: the map must not show
  an obstacle where the robot has just been (a phantom, or a stale echo that
  the dynamics of the rule never cleared). ``swept_occupied_fraction``.
- ``occupied_fraction_of_known``: occupied among the known cells, summed over
  every frame (and ``final_occupied_fraction_of_known`` of the last frame):
  how much of what the map knows it calls obstacle.

Fractions are None when their denominator is zero.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
import math
from typing import Any, Iterable

from dyngrid_ros.evaluation.echo import EchoMetrics
import numpy as np

__all__ = ['PathMetrics', 'PathMetricsConfig', 'PathScorer', 'footprint_cells', 'score_path']


@dataclass(frozen=True)
class PathMetricsConfig:
    """Settings of the path metrics (see the module docstring)."""

    footprint_radius: float = 0.15
    recent: float = 2.0
    occupied_above: int = 65

    def __post_init__(self) -> None:
        if not (math.isfinite(self.footprint_radius) and self.footprint_radius > 0):
            raise ValueError(f'footprint_radius {self.footprint_radius} is not allowed: '
                             f'expected a number > 0 (m)')
        if not (math.isfinite(self.recent) and self.recent >= 0):
            raise ValueError(f'recent {self.recent} is not allowed: expected a number >= 0 (s)')
        if not (0 <= self.occupied_above <= 100):
            raise ValueError(f'occupied_above {self.occupied_above} is not allowed: expected '
                             f'0..100')


@dataclass
class PathMetrics:
    """The path metrics of one run; :meth:`as_dict` for JSON."""

    frames: int = 0
    frames_with_pose: int = 0
    footprint_cells: int = 0
    footprint_known: int = 0
    footprint_occupied: int = 0
    footprint_occupied_fraction: float | None = None
    footprint_known_fraction: float | None = None
    frames_footprint_occupied: int = 0
    swept_cells: int = 0
    swept_occupied: int = 0
    swept_occupied_fraction: float | None = None
    known_cells: int = 0
    occupied_cells: int = 0
    occupied_fraction_of_known: float | None = None
    final_occupied_fraction_of_known: float | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    #: The echo test of the same run (:mod:`dyngrid_ros.evaluation.echo`), if scored.
    echo: EchoMetrics | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def footprint_cells(x: float, y: float, radius: float, resolution: float) -> np.ndarray:
    """
    Global cell indices ``(col, row)`` of the cells whose centre is within ``radius``.

    Cell ``(i, j)`` spans ``[i * resolution, (i + 1) * resolution)`` in x (and
    likewise in y), the lattice the scrolling grid's origin stays on (SPEC §7).
    At least the cell holding ``(x, y)`` is returned.
    """
    lo_c, hi_c = math.floor((x - radius) / resolution), math.floor((x + radius) / resolution)
    lo_r, hi_r = math.floor((y - radius) / resolution), math.floor((y + radius) / resolution)
    cols = np.arange(lo_c, hi_c + 1)
    rows = np.arange(lo_r, hi_r + 1)
    dx = (cols + 0.5) * resolution - x
    dy = (rows + 0.5) * resolution - y
    inside = (dy * dy)[:, None] + (dx * dx)[None, :] <= radius * radius
    rr, cc = np.nonzero(inside)
    cells = np.stack([cols[cc], rows[rr]], axis=1)
    if cells.size == 0:
        cells = np.array([[math.floor(x / resolution), math.floor(y / resolution)]])
    return cells.astype(np.int64)


class PathScorer:
    """Accumulate the path metrics of a replay, frame by frame."""

    def __init__(self, config: PathMetricsConfig | None = None) -> None:
        self.config = config or PathMetricsConfig()
        self.result_so_far = PathMetrics(settings=asdict(self.config))
        self._recent: deque[tuple[float, np.ndarray]] = deque()
        self._final: float | None = None

    def add(self, frame: Any) -> None:
        """Take the next frame of a replay (frames without a map are ignored)."""
        if not hasattr(frame, 'header_ns'):
            return
        self.add_map(frame.stamp_ns * 1e-9, frame.grid, frame.pose)

    def add_map(self, stamp: float, grid: Any, pose: tuple[float, float, float] | None) -> None:
        m = self.result_so_far
        cfg = self.config
        m.frames += 1
        data = np.asarray(grid.data).reshape(-1)
        known = int(np.count_nonzero(data >= 0))
        occupied = int(np.count_nonzero(data >= cfg.occupied_above))
        m.known_cells += known
        m.occupied_cells += occupied
        self._final = occupied / known if known else None
        if pose is None:
            return
        m.frames_with_pose += 1
        res = float(grid.resolution)
        here = footprint_cells(pose[0], pose[1], cfg.footprint_radius, res)
        values = _values(grid, data, here)
        m.footprint_cells += values.size
        m.footprint_known += int(np.count_nonzero(values >= 0))
        hits = int(np.count_nonzero(values >= cfg.occupied_above))
        m.footprint_occupied += hits
        m.frames_footprint_occupied += hits > 0
        self._recent.append((stamp, here))
        while self._recent and self._recent[0][0] < stamp - cfg.recent:
            self._recent.popleft()
        swept = np.unique(np.concatenate([c for _, c in self._recent]), axis=0)
        values = _values(grid, data, swept)
        m.swept_cells += values.size
        m.swept_occupied += int(np.count_nonzero(values >= cfg.occupied_above))

    def result(self) -> PathMetrics:
        """Give the metrics so far."""
        m = self.result_so_far
        return PathMetrics(**dict(
            asdict(m),
            footprint_occupied_fraction=_ratio(m.footprint_occupied, m.footprint_cells),
            footprint_known_fraction=_ratio(m.footprint_known, m.footprint_cells),
            swept_occupied_fraction=_ratio(m.swept_occupied, m.swept_cells),
            occupied_fraction_of_known=_ratio(m.occupied_cells, m.known_cells),
            final_occupied_fraction_of_known=self._final))


def _values(grid: Any, data: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Map values at global cells; -1 for cells outside the window."""
    res = float(grid.resolution)
    cols = cells[:, 0] - int(round(grid.origin_x / res))
    rows = cells[:, 1] - int(round(grid.origin_y / res))
    inside = (cols >= 0) & (cols < grid.width) & (rows >= 0) & (rows < grid.height)
    out = np.full(len(cells), -1, dtype=np.int16)
    out[inside] = data[rows[inside] * grid.width + cols[inside]]
    return out


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def score_path(frames: Iterable[Any], config: PathMetricsConfig | None = None) -> PathMetrics:
    """Score a whole replay."""
    scorer = PathScorer(config)
    for frame in frames:
        scorer.add(frame)
    return scorer.result()
