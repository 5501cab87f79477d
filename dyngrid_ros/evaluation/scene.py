"""
Scene metrics: how well the published maps match the simulator's ground truth.

Feed a :class:`SceneScorer` the frames of a replay
(:class:`~dyngrid_ros.data_io.replay.MapFrame` and
:class:`~dyngrid_ros.data_io.replay.TruthFrame`, in time order) and read a
:class:`SceneMetrics`. No ROS import.

The ground truth is resampled onto the mapper's cells: each map cell takes the
truth of the ground-truth cell that holds its centre (the two grids may differ
in resolution and window). A map frame is compared with the latest truth at or
before its stamp. Classes: a map cell is *occupied* when its value is at least
``occupied_above`` (65, as nav2's ``occupied_thresh``), *free* when it is known
and at most ``free_below`` (35); a truth cell is occupied from 50.

Map quality, summed over every map frame and every *evaluated* cell (known in
the map, known in the truth, within ``view_range`` of the robot):

- occupied precision: truly occupied among the cells shown occupied;
- occupied recall: shown occupied among the truly occupied cells;
- false-free rate: shown free among the truly occupied cells (the error that
  lets an avoidance node drive into things);
- occupied fraction: truly occupied among the evaluated cells (the precision
  of a map that marks cells occupied at random);
- face recall and face false-free: recall and false-free rate over the truly
  occupied cells that a sonar could meet at that moment, the *visible faces*:
  occupied cells with a free 4-neighbour (a surface, not the inside of a box or
  door) that a straight ray from the robot reaches through the truth. The
  inside of an obstacle that arrives where the map saw free space stays free in
  the map for as long as nothing forgets it, and no reading can say otherwise:
  the plain rates count it, the face rates do not;
- face coverage: shown occupied among every visible face, known in the map
  or not (face recall takes the faces the map knows: a map that leaves them
  unknown does not lose recall, it loses coverage).

Scene TSO and TSH (seconds): an *event* is a change of a cell's true state
(free to occupied: TSO; occupied to free: TSH), detected at the ground-truth
frame that first shows it, for a cell that was *in view* at the truth frame
before (so the map had the chance to know the old state: the inside of a box
that leaves does not count, its faces do). In view: within ``view_range`` of
the robot and not hidden behind other truly occupied cells (a ray through the
truth grid). The event starts once the cell is in view with its new state.
Its latency is the time from its start to the first map frame that agrees
(occupied, resp. free). An event counts only if
its cell stays in view with the new state for at least ``min_dwell`` seconds:
this choice depends on the truth and the robot's path alone, so every rule is
scored on the same events. A counted event that the map never shows before
the state changes again, the cell leaves view or the log ends is *never*;
median and 90th percentile treat never as infinitely late (None when the
percentile falls on one).

Per kind of event: given an :data:`EventLabeller` (for a simulated bag,
:class:`dyngrid_ros.sim.event_kinds.EventKinds` names the thing that changed:
``door``, ``person``, ``box``, ``other``), every event also counts under its
kind, and :attr:`SceneMetrics.kinds` holds the TSO and TSH of each kind apart,
e.g. a side door opening apart from a person crossing in front of the robot.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
from typing import Any, Callable, Iterable, Sequence

from dyngrid_ros.data_io.replay import MapFrame, TruthFrame, TruthGrid
from dyngrid_ros.evaluation.echo import EchoMetrics
import numpy as np

__all__ = ['EventLabeller', 'LatencyStats', 'MetricsConfig', 'SceneMetrics', 'SceneScorer',
           'resample_truth', 'score', 'truth_classes']

UNKNOWN, FREE, OCCUPIED = -1, 0, 1

#: Names the kind of thing behind each new event: called with the cells' centres (N, 2) in
#: the map's frame, the times of the truth frames before and at the change, the robot's
#: pose then (None if unknown) and a distance tolerance (m); gives N kind names.
EventLabeller = Callable[[np.ndarray, float, float, 'tuple[float, float, float] | None', float],
                         Sequence[str]]


@dataclass(frozen=True)
class MetricsConfig:
    """Thresholds of the scene metrics (see the module docstring)."""

    occupied_above: int = 65
    free_below: int = 35
    view_range: float = 4.0
    min_dwell: float = 1.0


@dataclass
class LatencyStats:
    """
    Latencies of one kind of event (TSO or TSH), in seconds.

    :ivar events: Counted events (in view for ``min_dwell``).
    :ivar shown: Events the map agreed with.
    :ivar never: Counted events the map never agreed with.
    :ivar median: Median latency, never counting as infinite; None if infinite.
    :ivar p90: 90th percentile, likewise.
    :ivar mean_shown: Mean latency of the shown events.

    """

    events: int = 0
    shown: int = 0
    never: int = 0
    median: float | None = None
    p90: float | None = None
    mean_shown: float | None = None

    @classmethod
    def from_latencies(cls, latencies: Iterable[float | None]) -> LatencyStats:
        values = np.array([math.inf if v is None else v for v in latencies], dtype=float)
        shown = values[np.isfinite(values)]
        return cls(events=int(values.size), shown=int(shown.size),
                   never=int(values.size - shown.size),
                   median=_quantile(values, 0.5), p90=_quantile(values, 0.9),
                   mean_shown=float(shown.mean()) if shown.size else None)


def _quantile(values: np.ndarray, q: float) -> float | None:
    """Linear-interpolated quantile where +inf may occur; None if it lands on one."""
    if values.size == 0:
        return None
    ordered = np.sort(values)
    pos = q * (ordered.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    if not math.isfinite(ordered[hi]):
        return None
    return float(ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo))


@dataclass
class SceneMetrics:
    """
    The metrics of one run, JSON-able with :meth:`as_dict` / :meth:`to_json`.

    Rates are None when their denominator is zero.
    """

    frames: int = 0
    truth_frames: int = 0
    cells_evaluated: int = 0
    occupied_precision: float | None = None
    occupied_recall: float | None = None
    false_free_rate: float | None = None
    face_recall: float | None = None
    face_false_free: float | None = None
    #: Shown occupied among every visible face, known in the map or not (a map
    #: that leaves the faces unknown scores 0 here, not None).
    face_coverage: float | None = None
    occupied_fraction: float | None = None
    tso: LatencyStats = field(default_factory=LatencyStats)
    tsh: LatencyStats = field(default_factory=LatencyStats)
    settings: dict[str, Any] = field(default_factory=dict)
    #: The echo test of the same run (:mod:`dyngrid_ros.evaluation.echo`), if scored.
    echo: EchoMetrics | None = None
    #: Scene TSO and TSH per kind of event, ``{kind: {'tso': ..., 'tsh': ...}}`` (empty
    #: without an :data:`EventLabeller`); every event counts in ``tso``/``tsh`` too.
    kinds: dict[str, dict[str, LatencyStats]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self, **kwargs: Any) -> str:
        return json.dumps(self.as_dict(), **kwargs)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SceneMetrics:
        values = dict(values)
        values['tso'] = LatencyStats(**values.get('tso', {}))
        values['tsh'] = LatencyStats(**values.get('tsh', {}))
        if values.get('echo') is not None:
            values['echo'] = EchoMetrics(**values['echo'])
        values['kinds'] = {kind: {side: LatencyStats(**stats) for side, stats in sides.items()}
                           for kind, sides in values.get('kinds', {}).items()}
        return cls(**values)


def truth_classes(truth: TruthGrid) -> np.ndarray:
    """-1 unknown, 0 free, 1 occupied per truth cell, with one extra -1 at the end."""
    data = truth.data.astype(np.int16)
    classes = np.where(data < 0, UNKNOWN, np.where(data >= 50, OCCUPIED, FREE)).astype(np.int8)
    return np.append(classes, np.int8(UNKNOWN))


def truth_faces(truth: TruthGrid, classes: np.ndarray) -> np.ndarray:
    """
    Tell per truth cell whether it is occupied with a free 4-neighbour; one extra False.

    :param classes: The truth's :func:`truth_classes`.
    """
    cells = classes[:-1].reshape(truth.height, truth.width)
    occupied = cells == OCCUPIED
    free = cells == FREE
    beside_free = np.zeros_like(free)
    beside_free[1:, :] |= free[:-1, :]
    beside_free[:-1, :] |= free[1:, :]
    beside_free[:, 1:] |= free[:, :-1]
    beside_free[:, :-1] |= free[:, 1:]
    return np.append((occupied & beside_free).ravel(), False)


def resample_truth(origin_x: float, origin_y: float, resolution: float, width: int,
                   height: int, truth: TruthGrid) -> np.ndarray:
    """
    Index of the truth cell under each cell centre of a grid, row-major.

    Cells whose centre is outside the truth grid get ``truth.width *
    truth.height``, the index of the extra unknown entry of :func:`truth_classes`.
    """
    outside = truth.width * truth.height
    xs = origin_x + (np.arange(width) + 0.5) * resolution - truth.origin_x
    ys = origin_y + (np.arange(height) + 0.5) * resolution - truth.origin_y
    if abs(truth.yaw) < 1e-9:
        cols = np.floor(xs / truth.resolution).astype(np.int64)
        rows = np.floor(ys / truth.resolution).astype(np.int64)
        cols = np.where((cols >= 0) & (cols < truth.width), cols, -1)
        rows = np.where((rows >= 0) & (rows < truth.height), rows, -1)
        index = rows[:, None] * truth.width + cols[None, :]
        return np.where((rows[:, None] >= 0) & (cols[None, :] >= 0), index, outside).ravel()
    gx, gy = np.meshgrid(xs, ys)
    c, s = math.cos(truth.yaw), math.sin(truth.yaw)
    u, v = c * gx + s * gy, -s * gx + c * gy
    cols = np.floor(u / truth.resolution).astype(np.int64)
    rows = np.floor(v / truth.resolution).astype(np.int64)
    inside = (cols >= 0) & (cols < truth.width) & (rows >= 0) & (rows < truth.height)
    return np.where(inside, rows * truth.width + cols, outside).ravel()


class _Event:
    __slots__ = ('state', 't_change', 't_start', 'latency', 'qualified', 'kind')

    def __init__(self, state: int, t_change: float, kind: str | None = None) -> None:
        self.state = state
        self.t_change = t_change
        self.kind = kind
        self.t_start: float | None = None
        self.latency: float | None = None
        self.qualified = False


class SceneScorer:
    """
    Accumulate the metrics of a replay, frame by frame (see the module docstring).

    :param kinds: Names each event's kind, for :attr:`SceneMetrics.kinds`.
    :param faces: A dict that replays of one log share (through one configuration each):
        the visible faces of every published map, by its time, window and pose. They
        depend on the truth and where the robot is, not on the map's values, so a
        second replay looks them up instead of casting the rays again.
    """

    def __init__(self, config: MetricsConfig | None = None, *,
                 kinds: EventLabeller | None = None,
                 faces: dict[tuple, np.ndarray] | None = None) -> None:
        self.config = config or MetricsConfig()
        self._labeller = kinds
        self._faces_memo = faces
        self._by_kind: dict[str, tuple[list[float | None], list[float | None]]] = {}
        self._frames = 0
        self._truth_frames = 0
        self._evaluated = 0
        self._shown_occ = 0
        self._true_occ = 0
        self._hits = 0
        self._false_free = 0
        self._faces = self._face_hits = self._face_false_free = 0
        self._all_faces = self._all_face_hits = 0
        self._truth: TruthGrid | None = None
        self._truth_cls: np.ndarray | None = None
        self._truth_faces: np.ndarray | None = None
        self._truth_time = 0.0
        self._index_key: tuple | None = None
        self._index: np.ndarray | None = None
        self._resolution: float | None = None
        # The truth on the global lattice of map cells: (classes, col0, row0).
        self._lattice: tuple[np.ndarray, int, int] | None = None
        self._previous: tuple[TruthGrid, np.ndarray, Any] | None = None
        self._previous_time = 0.0
        self._events: dict[tuple[int, int], _Event] = {}
        self._watch: tuple[list, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._tso: list[float | None] = []
        self._tsh: list[float | None] = []
        self._last_time = 0.0

    # -- input -------------------------------------------------------------

    def add(self, frame: MapFrame | TruthFrame) -> None:
        """Take the next frame of a replay (frames of readings are ignored)."""
        if isinstance(frame, TruthFrame):
            self.add_truth(frame.stamp_ns * 1e-9, frame.grid, frame.pose)
        elif isinstance(frame, MapFrame):
            self.add_map(frame.stamp_ns * 1e-9, frame.grid, frame.pose)

    def add_truth(self, stamp: float, truth: TruthGrid,
                  pose: tuple[float, float, float] | None) -> None:
        self._truth_frames += 1
        self._truth, self._truth_cls, self._truth_time = truth, truth_classes(truth), stamp
        self._truth_faces = truth_faces(truth, self._truth_cls)
        self._last_time = max(self._last_time, stamp)
        if self._resolution is not None:
            self._track_changes(stamp, truth, pose)

    def add_map(self, stamp: float, grid: Any,
                pose: tuple[float, float, float] | None) -> None:
        self._frames += 1
        self._last_time = max(self._last_time, stamp)
        if self._resolution is None:
            self._resolution = float(grid.resolution)
        if self._truth is None or pose is None:
            return
        data = np.asarray(grid.data).reshape(-1)
        key = (grid.origin_x, grid.origin_y, grid.resolution, grid.width, grid.height,
               id(self._truth))
        if key != self._index_key:
            self._index = resample_truth(grid.origin_x, grid.origin_y, grid.resolution,
                                         grid.width, grid.height, self._truth)
            self._index_key = key
        xs = grid.origin_x + (np.arange(grid.width) + 0.5) * grid.resolution - pose[0]
        ys = grid.origin_y + (np.arange(grid.height) + 0.5) * grid.resolution - pose[1]
        near = ((ys * ys)[:, None] + (xs * xs)[None, :]).ravel() <= self.config.view_range ** 2
        truth = self._truth_cls[self._index]
        known = (data >= 0) & (truth >= 0) & near
        shown_occ = known & (data >= self.config.occupied_above)
        shown_free = known & (data <= self.config.free_below)
        true_occ = known & (truth == OCCUPIED)
        self._evaluated += int(np.count_nonzero(known))
        self._shown_occ += int(np.count_nonzero(shown_occ))
        self._true_occ += int(np.count_nonzero(true_occ))
        self._hits += int(np.count_nonzero(shown_occ & true_occ))
        self._false_free += int(np.count_nonzero(shown_free & true_occ))
        # Every visible face, known in the map or not; the face rates take the known ones.
        memo = self._faces_memo
        faces = None
        if memo is not None:
            face_key = (stamp, self._truth_time, key[:5], tuple(pose))
            faces = memo.get(face_key)
        if faces is None:
            faces = np.flatnonzero((truth >= 0) & near & self._truth_faces[self._index])
            if faces.size:
                xy = np.stack([xs[faces % grid.width], ys[faces // grid.width]], axis=1)
                xy += (pose[0], pose[1])
                faces = faces[_unoccluded(self._truth, self._truth_cls, pose[0], pose[1], xy,
                                          clearance=max(grid.resolution,
                                                        self._truth.resolution))]
            if memo is not None:
                memo[face_key] = faces
        self._all_faces += faces.size
        self._all_face_hits += int(np.count_nonzero(shown_occ[faces]))
        faces = faces[data[faces] >= 0]
        self._faces += faces.size
        self._face_hits += int(np.count_nonzero(shown_occ[faces]))
        self._face_false_free += int(np.count_nonzero(shown_free[faces]))
        self._check_events(stamp, grid, data)

    # -- events --------------------------------------------------------------

    def _track_changes(self, stamp: float, truth: TruthGrid,
                       pose: tuple[float, float, float] | None) -> None:
        res = self._resolution
        corners_x, corners_y = _corners(truth)
        col0 = int(math.floor(min(corners_x) / res))
        row0 = int(math.floor(min(corners_y) / res))
        width = int(math.ceil(max(corners_x) / res)) - col0
        height = int(math.ceil(max(corners_y) / res)) - row0
        index = resample_truth(col0 * res, row0 * res, res, width, height, truth)
        lattice = self._truth_cls[index].reshape(height, width)
        previous = self._lattice
        self._lattice = (lattice, col0, row0)
        if previous is not None:
            old, pcol0, prow0 = previous
            c_lo, c_hi = max(col0, pcol0), min(col0 + width, pcol0 + old.shape[1])
            r_lo, r_hi = max(row0, prow0), min(row0 + height, prow0 + old.shape[0])
            if c_lo < c_hi and r_lo < r_hi:
                a = old[r_lo - prow0:r_hi - prow0, c_lo - pcol0:c_hi - pcol0]
                b = lattice[r_lo - row0:r_hi - row0, c_lo - col0:c_hi - col0]
                rows, cols = np.nonzero((a >= 0) & (b >= 0) & (a != b))
                rows, cols = rows + r_lo, cols + c_lo
                seen = self._seen_before(cols, rows)
                kinds = self._kinds_of(cols, rows, seen, stamp, truth, pose)
                for r, c, before, kind in zip(rows.tolist(), cols.tolist(), seen.tolist(),
                                              kinds):
                    cell = (c, r)
                    old_event = self._events.pop(cell, None)
                    if old_event is not None:
                        self._close(old_event)
                        self._watch = None
                    if before:
                        self._events[cell] = _Event(int(lattice[r - row0, c - col0]), stamp,
                                                    kind)
                        self._watch = None
        self._previous = (truth, self._truth_cls, pose)
        self._previous_time = stamp
        if pose is not None and self._events:
            self._update_view(stamp, truth, pose)

    def _kinds_of(self, cols: np.ndarray, rows: np.ndarray, seen: np.ndarray, stamp: float,
                  truth: TruthGrid, pose: tuple[float, float, float] | None
                  ) -> list[str | None]:
        """Name the kind of the changes that become events (None without a labeller)."""
        kinds: list[str | None] = [None] * cols.size
        if self._labeller is None or not seen.any():
            return kinds
        xy = (np.stack([cols[seen], rows[seen]], axis=1).astype(float) + 0.5) * self._resolution
        named = iter(self._labeller(xy, self._previous_time, stamp, pose,
                                    max(self._resolution, truth.resolution)))
        return [next(named) if s else None for s in seen.tolist()]

    def _seen_before(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Tell which lattice cells were in view, with their old state, at the last truth."""
        truth, classes, pose = self._previous
        if pose is None or cols.size == 0:
            return np.zeros(cols.size, dtype=bool)
        xy = (np.stack([cols, rows], axis=1).astype(float) + 0.5) * self._resolution
        dx, dy = xy[:, 0] - pose[0], xy[:, 1] - pose[1]
        near = dx * dx + dy * dy <= self.config.view_range ** 2
        out = np.zeros(cols.size, dtype=bool)
        if near.any():
            out[near] = _unoccluded(truth, classes, pose[0], pose[1], xy[near],
                                    clearance=max(self._resolution, truth.resolution))
        return out

    def _update_view(self, stamp: float, truth: TruthGrid,
                     pose: tuple[float, float, float]) -> None:
        res = self._resolution
        cells = list(self._events)
        xy = (np.array(cells, dtype=float) + 0.5) * res
        dx, dy = xy[:, 0] - pose[0], xy[:, 1] - pose[1]
        near = dx * dx + dy * dy <= self.config.view_range ** 2
        started = np.array([self._events[c].t_start is not None for c in cells])
        # Cells that have not come into view yet: cast rays through the truth.
        look = near & ~started
        visible = np.zeros(len(cells), dtype=bool)
        if look.any():
            visible[look] = _unoccluded(truth, self._truth_cls, pose[0], pose[1],
                                        xy[look], clearance=max(res, truth.resolution))
        for i, cell in enumerate(cells):
            event = self._events[cell]
            if event.t_start is None:
                if visible[i]:
                    event.t_start = stamp
                    self._watch = None
                continue
            if not near[i]:
                del self._events[cell]
                self._close(event)
                self._watch = None
                continue
            if not event.qualified and stamp - event.t_start >= self.config.min_dwell:
                event.qualified = True
                if event.latency is not None:
                    del self._events[cell]
                    self._record(event)

    def _check_events(self, stamp: float, grid: Any, data: np.ndarray) -> None:
        if not self._events:
            return
        if self._watch is None:
            keys = [c for c, e in self._events.items() if e.t_start is not None
                    and e.latency is None]
            cells = np.array(keys, dtype=np.int64).reshape(-1, 2)
            self._watch = (keys, cells[:, 0], cells[:, 1],
                           np.array([self._events[c].state for c in keys], dtype=np.int8),
                           np.array([self._events[c].t_start for c in keys], dtype=float))
        keys, gc, gr, state, t_start = self._watch
        if not keys:
            return
        res = float(grid.resolution)
        col = gc - int(round(grid.origin_x / res))
        row = gr - int(round(grid.origin_y / res))
        inside = (col >= 0) & (col < grid.width) & (row >= 0) & (row < grid.height)
        values = np.where(inside, data[np.where(inside, row * grid.width + col, 0)], -1)
        agree = inside & (t_start <= stamp) & np.where(
            state == OCCUPIED, values >= self.config.occupied_above,
            (values >= 0) & (values <= self.config.free_below))
        if not agree.any():
            return
        for i in np.nonzero(agree)[0].tolist():
            cell = keys[i]
            event = self._events[cell]
            event.latency = stamp - event.t_start
            if event.qualified:
                del self._events[cell]
                self._record(event)
        self._watch = None

    def _close(self, event: _Event) -> None:
        """End an event (truth changed again, out of view, end of log)."""
        if event.qualified:
            self._record(event)

    def _record(self, event: _Event) -> None:
        _count(event, self._tso, self._tsh, self._by_kind)

    # -- output --------------------------------------------------------------

    def result(self) -> SceneMetrics:
        """Give the metrics so far; open events count if in view for min_dwell already."""
        tso, tsh = list(self._tso), list(self._tsh)
        by_kind = {kind: (list(o), list(h)) for kind, (o, h) in self._by_kind.items()}
        for event in self._events.values():
            if event.t_start is None:
                continue
            qualified = event.qualified or (
                self._last_time - event.t_start >= self.config.min_dwell)
            if qualified:
                _count(event, tso, tsh, by_kind)
        return SceneMetrics(
            frames=self._frames, truth_frames=self._truth_frames,
            cells_evaluated=self._evaluated,
            occupied_precision=_ratio(self._hits, self._shown_occ),
            occupied_recall=_ratio(self._hits, self._true_occ),
            false_free_rate=_ratio(self._false_free, self._true_occ),
            face_recall=_ratio(self._face_hits, self._faces),
            face_false_free=_ratio(self._face_false_free, self._faces),
            face_coverage=_ratio(self._all_face_hits, self._all_faces),
            occupied_fraction=_ratio(self._true_occ, self._evaluated),
            tso=LatencyStats.from_latencies(tso), tsh=LatencyStats.from_latencies(tsh),
            settings=asdict(self.config),
            kinds={kind: {'tso': LatencyStats.from_latencies(o),
                          'tsh': LatencyStats.from_latencies(h)}
                   for kind, (o, h) in sorted(by_kind.items())})


def _count(event: _Event, tso: list[float | None], tsh: list[float | None],
           by_kind: dict[str, tuple[list[float | None], list[float | None]]]) -> None:
    """Count a finished event's latency in TSO or TSH, and under its kind if it has one."""
    side = 0 if event.state == OCCUPIED else 1
    (tso, tsh)[side].append(event.latency)
    if event.kind is not None:
        by_kind.setdefault(event.kind, ([], []))[side].append(event.latency)


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def _corners(truth: TruthGrid) -> tuple[list[float], list[float]]:
    c, s = math.cos(truth.yaw), math.sin(truth.yaw)
    w, h = truth.width * truth.resolution, truth.height * truth.resolution
    pts = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
    return ([truth.origin_x + c * u - s * v for u, v in pts],
            [truth.origin_y + s * u + c * v for u, v in pts])


def _unoccluded(truth: TruthGrid, classes: np.ndarray, x0: float, y0: float,
                targets: np.ndarray, *, clearance: float) -> np.ndarray:
    """Tell for each target point whether a straight ray from (x0, y0) reaches it."""
    step = truth.resolution / 2
    dx, dy = targets[:, 0] - x0, targets[:, 1] - y0
    dist = np.hypot(dx, dy)
    n = max(1, int(math.ceil(dist.max() / step)))
    s = np.arange(1, n + 1) * step
    reach = s[None, :] <= (dist - clearance)[:, None]
    ux = np.where(dist > 0, dx / np.maximum(dist, 1e-12), 0.0)
    uy = np.where(dist > 0, dy / np.maximum(dist, 1e-12), 0.0)
    px = x0 + ux[:, None] * s[None, :] - truth.origin_x
    py = y0 + uy[:, None] * s[None, :] - truth.origin_y
    if abs(truth.yaw) >= 1e-9:
        c, sn = math.cos(truth.yaw), math.sin(truth.yaw)
        px, py = c * px + sn * py, -sn * px + c * py
    cols = np.floor(px / truth.resolution).astype(np.int64)
    rows = np.floor(py / truth.resolution).astype(np.int64)
    inside = (cols >= 0) & (cols < truth.width) & (rows >= 0) & (rows < truth.height)
    index = np.where(inside, rows * truth.width + cols, truth.width * truth.height)
    blocked = (classes[index] == OCCUPIED) & reach
    return ~blocked.any(axis=1)


def score(frames: Iterable[MapFrame | TruthFrame],
          config: MetricsConfig | None = None, *,
          kinds: EventLabeller | None = None) -> SceneMetrics:
    """Score a whole replay (``kinds``: see :class:`SceneScorer`)."""
    scorer = SceneScorer(config, kinds=kinds)
    for frame in frames:
        scorer.add(frame)
    return scorer.result()
