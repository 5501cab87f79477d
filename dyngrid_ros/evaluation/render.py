"""
Pictures of maps: the final map beside the ground truth (PNG), a whole run (GIF).

Matplotlib with the Agg backend (no display needed); GIFs through
matplotlib's Pillow writer. Colours: free white, occupied black, the belief in
between in shades of grey (a colour bar under the panels gives the values),
unknown a blue-grey (distinct from "undecided", which is mid grey), the robot
a red triangle pointing along its heading.
Files are written to a temporary name and renamed, so a picture is complete
or absent.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ['FrameRecorder', 'Snapshot', 'UNKNOWN_RGB', 'grid_rgb', 'render_gif', 'render_png',
           'save_png']

#: Colour of unknown cells (RGB in 0..1).
UNKNOWN_RGB = (0.62, 0.68, 0.78)
ROBOT_COLOUR = '#d62728'


@dataclass(frozen=True)
class Snapshot:
    """
    A map (and the truth at the same time) to draw.

    :ivar data: int8 array of shape (height, width), row 0 at the lowest y.
    :ivar extent: (x_min, x_max, y_min, y_max) in metres.
    :ivar truth: The ground truth as (data (h, w), extent), or None.

    """

    stamp: float
    data: np.ndarray
    extent: tuple[float, float, float, float]
    pose: tuple[float, float, float] | None = None
    truth: tuple[np.ndarray, tuple[float, float, float, float]] | None = None


def grid_extent(origin_x: float, origin_y: float, resolution: float, width: int,
                height: int) -> tuple[float, float, float, float]:
    return (origin_x, origin_x + width * resolution, origin_y, origin_y + height * resolution)


def snapshot_of(stamp: float, grid: Any, pose: tuple[float, float, float] | None = None,
                truth: Any = None) -> Snapshot:
    """
    Copy a grid (anything with ``origin_x, origin_y, resolution, width, height, data``).

    ``truth`` is a :class:`~dyngrid_ros.data_io.replay.TruthGrid` or None.
    """
    data = np.array(grid.data, dtype=np.int8).reshape(int(grid.height), int(grid.width))
    extent = grid_extent(grid.origin_x, grid.origin_y, grid.resolution, grid.width, grid.height)
    truth_part = None
    if truth is not None:
        tdata = np.array(truth.data, dtype=np.int8).reshape(truth.height, truth.width)
        truth_part = (tdata, grid_extent(truth.origin_x, truth.origin_y, truth.resolution,
                                         truth.width, truth.height))
    return Snapshot(stamp, data, extent, pose, truth_part)


def grid_rgb(data: np.ndarray) -> np.ndarray:
    """Colour an occupancy array (-1 unknown, 0..100) as RGB floats, same shape plus 3."""
    data = np.asarray(data)
    level = 1.0 - np.clip(data.astype(np.float32), 0, 100) / 100.0
    rgb = np.repeat(level[..., None], 3, axis=-1)
    rgb[data < 0] = UNKNOWN_RGB
    return rgb


class FrameRecorder:
    """
    Keep snapshots of a replay at most every ``interval`` seconds, for a GIF.

    Feed it :class:`~dyngrid_ros.data_io.replay.MapFrame` and
    :class:`~dyngrid_ros.data_io.replay.TruthFrame` objects with :meth:`add`.
    """

    def __init__(self, interval: float = 0.5) -> None:
        self.interval = float(interval)
        self.snapshots: list[Snapshot] = []
        self.truth: Any = None
        self.last: Any = None
        self._next = -math.inf

    def add(self, frame: Any) -> None:
        stamp = frame.stamp_ns * 1e-9
        if not hasattr(frame, 'header_ns'):
            self.truth = frame.grid
            return
        self.last = frame
        if stamp >= self._next:
            self.snapshots.append(snapshot_of(stamp, frame.grid, frame.pose, self.truth))
            self._next = stamp + self.interval

    def final(self) -> Snapshot | None:
        """Give the last map seen, with the latest truth."""
        if self.last is None:
            return None
        return snapshot_of(self.last.stamp_ns * 1e-9, self.last.grid, self.last.pose,
                           self.truth)


def _figure(n_panels: int) -> Any:
    import matplotlib
    matplotlib.use('Agg', force=False)
    from matplotlib.figure import Figure
    # Tall enough for the square maps under their titles and over the colour bar and legend.
    fig = Figure(figsize=(5.0 * n_panels, 6.6), dpi=100, layout='constrained')
    axes = fig.subplots(1, n_panels, squeeze=False)[0]
    return fig, list(axes)


def _draw_robot(ax: Any, pose: tuple[float, float, float] | None) -> Any:
    if pose is None:
        return None
    x, y, yaw = pose
    (line,) = ax.plot([x], [y], linestyle='none', marker=(3, 0, math.degrees(yaw) - 90),
                      markersize=11, color=ROBOT_COLOUR, markeredgecolor='white',
                      label='robot')
    return line


def _key(fig: Any) -> None:
    """Say what the colours are: a colour bar of the cell values, and unknown and the robot."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Patch
    values = ScalarMappable(norm=Normalize(0, 100), cmap='gray_r')
    maps = list(fig.axes)
    bar = fig.colorbar(values, ax=maps, location='bottom', shrink=0.75 if len(maps) == 1 else 0.5,
                       aspect=30, pad=0.01, ticks=[0, 50, 100])
    bar.ax.set_xticklabels(['0: free', '50: undecided', '100: occupied'])
    bar.set_label('cell value as published (belief = value / 50 - 1)')
    handles = [Patch(facecolor=UNKNOWN_RGB, edgecolor='black', label='unknown (-1)'),
               Patch(facecolor=ROBOT_COLOUR, label='robot')]
    fig.legend(handles=handles, loc='outside lower center', ncols=2, frameon=False)


def _panels(snapshot: Snapshot, title: str, truth_title: str) -> tuple[Any, list[Any]]:
    has_truth = snapshot.truth is not None
    fig, axes = _figure(2 if has_truth else 1)
    images = []
    x0, x1, y0, y1 = snapshot.extent
    panels = [(axes[0], snapshot.data, snapshot.extent, title)]
    if has_truth:
        panels.append((axes[1], snapshot.truth[0], snapshot.truth[1], truth_title))
    for ax, data, extent, name in panels:
        images.append(ax.imshow(grid_rgb(data), origin='lower', extent=extent,
                                interpolation='nearest'))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect('equal')
        ax.set_title(name)
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        ax.set_facecolor(UNKNOWN_RGB)
    return fig, images


def _atomic_target(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f'.{path.stem}.partial-{os.getpid()}{path.suffix}')


def render_png(path: str | os.PathLike[str], snapshot: Snapshot, *, title: str = 'map',
               truth_title: str = 'ground truth') -> Path:
    """Draw ``snapshot`` (and its truth, side by side) to a PNG at ``path``."""
    path = Path(path)
    fig, _ = _panels(snapshot, title, truth_title)
    for ax in fig.axes:
        _draw_robot(ax, snapshot.pose)
    _key(fig)
    return save_png(fig, path)


def save_png(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as a PNG at ``path``: complete or absent (a temporary name, renamed)."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        fig.savefig(tmp, format='png')
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def render_gif(path: str | os.PathLike[str], snapshots: Sequence[Snapshot], *,
               title: str = 'map', fps: float = 5.0) -> Path:
    """Animate ``snapshots`` (map beside truth where known) into a GIF at ``path``."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    path = Path(path)
    if not snapshots:
        raise ValueError('no frames to render')
    first = snapshots[0]
    # Give every frame the same layout: a truth panel if any frame has truth.
    truth_seen = next((s.truth for s in snapshots if s.truth is not None), None)
    if first.truth is None and truth_seen is not None:
        first = Snapshot(first.stamp, first.data, first.extent, first.pose, truth_seen)
    fig, images = _panels(first, title, 'ground truth')
    robots = [_draw_robot(ax, first.pose or (0.0, 0.0, 0.0)) for ax in fig.axes]
    _key(fig)
    label = fig.suptitle('')
    t0 = snapshots[0].stamp

    def draw(i: int) -> Iterable[Any]:
        snap = snapshots[i]
        x0, x1, y0, y1 = snap.extent
        images[0].set_data(grid_rgb(snap.data))
        images[0].set_extent(snap.extent)
        if len(images) > 1 and snap.truth is not None:
            images[1].set_data(grid_rgb(snap.truth[0]))
            images[1].set_extent(snap.truth[1])
        for ax in fig.axes:
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
        for robot in robots:
            if robot is not None and snap.pose is not None:
                robot.set_data([snap.pose[0]], [snap.pose[1]])
                robot.set_marker((3, 0, math.degrees(snap.pose[2]) - 90))
        label.set_text(f't = {snap.stamp - t0:.1f} s')
        return images

    animation = FuncAnimation(fig, draw, frames=len(snapshots), blit=False)
    tmp = _atomic_target(path)
    try:
        animation.save(tmp, writer=PillowWriter(fps=fps))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
