"""
The sonar observation model: which cells one reading touches (SPEC §5).

A reading from a sensor at (x, y, yaw) with range r and half-angle a touches
the cells whose centres lie in the cone: within bearing a of the acoustic axis,
and at distance d from the sensor with d < r - w/2 (emptiness evidence) or
r - w/2 <= d <= r + w/2 (surface evidence, the *arc*), w the arc width. The
cell on the axis at distance r always gets surface evidence, however narrow
the cone.

One compiled kernel, :func:`cone_cells`, finds the cells that can lie in
the cone: row by row over the cone's bounding box cut to the window, in each
row the columns whose centres lie where the row's line crosses the cone
(between its edges and its arc). It then measures all of them in loops
without branches, which the compiler turns into vector instructions
(distance, angle, the two tests, the observation), and keeps each cell by
those tests. The sensor is where the reading says; nothing is kept between
readings, so memory does not grow with the input.

The options of :class:`SonarParams` narrow what a cell gets: surface evidence
only within ``arc_fraction`` of the half-angle, emptiness only within
``clear_fraction`` of it and, off the axis, only inside the *lobe*
``d < reach (1 - (1 - clear_edge) (theta / a)**2)`` (reach = r - w/2, or the
range a reading without echo clears), theta the cell's angle from the axis.
The ``tapered`` evidence profile gives a cell the strength
``|o| = max(TAPER_FLOOR, (1 - (theta / a)**2) (1 - d / (2 max_range)))``; the
cell on the axis at distance r, added when the cone does not hold it, gets
|o| = 1. The ``axis`` beam keeps only the cells the acoustic axis passes
through, with theta = 0 (no lobe, no fractions).

An echo is the nearest surface in the cone. When the map already shows an
occupied cell in the part of the cone that the echo gives no evidence
(nearer than the arc outside the lobe, or beside the arc beyond
``arc_fraction``), that surface may have sent it: :func:`explain_arc`
gives the arc's cells that the map does not show occupied
``explained_weight`` of their evidence. In a corridor, the front
transducers hear the walls at the edge of their cones, and an arc drawn
across the corridor ahead is a ghost that later readings see through.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.nav2_sonar import Nav2SonarModel
from dyngrid_ros.core.params import param, ParamSet
import numpy as np

__all__ = ['BEAMS', 'cone_cells', 'EchoHold', 'explain_arc', 'Footprint', 'OCCUPIED_VALUE',
           'PROFILES', 'sensor_model', 'SENSOR_MODELS', 'SonarModel', 'SonarParams',
           'TAPER_FLOOR']

BEAMS = ('cone', 'axis')
PROFILES = ('uniform', 'tapered')

#: The published value from which a cell is shown occupied (nav2's occupied_thresh 0.65).
OCCUPIED_VALUE = 65
#: Smallest |o| that the tapered profile gives (observations are never 0).
TAPER_FLOOR = 0.05
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SonarParams(ParamSet):
    """How one sonar reading becomes evidence (SPEC §5)."""

    prefix = 'sonar'

    arc_width: float = param(
        0.15, 'width w (m) of the band of surface evidence around the range; '
        '0 = one cell, max(resolution, 0.05) (the paper)', low=0.0, high=10.0)
    field_of_view: float = param(
        0.0, "full cone angle (rad) used instead of the message's; 0 = from the message",
        low=0.0, high=_TWO_PI, high_open=True)
    clear_on_max_reading: bool = param(
        True, 'a reading at or beyond max_range (or +inf) clears the cone up to max_range; '
        'false drops it')
    beam: str = param('cone', 'cells touched: the whole cone, or only those on the '
                      'acoustic axis (Borenstein)', choices=BEAMS)
    evidence_profile: str = param(
        'tapered', 'uniform: |o| = 1 in the whole cone (the paper); tapered: |o| falls off '
        'with the angle from the axis and with range', choices=PROFILES)
    arc_behind: float = param(
        0.625, 'share of the arc width that lies beyond the range (0.5 = centred on it, the '
        'paper): the echo is the nearest surface in the cone, so the obstacle is at the range '
        'or behind it', low=0.0, high=1.0)
    arc_fraction: float = param(
        0.75, 'fraction of the cone angle, centred on the acoustic axis, that gets surface '
        'evidence on the arc (1 = the whole cone, the paper; the cell on the axis always does)',
        low=0.0, low_open=True, high=1.0)
    clear_fraction: float = param(
        1.0, 'fraction of the cone angle, centred on the acoustic axis, that gets emptiness '
        'evidence (1 = the whole cone, the paper); the arc always spans the whole cone',
        low=0.0, low_open=True, high=1.0)
    clear_edge: float = param(
        0.5, 'how far emptiness evidence reaches at the edge of the cone, as a fraction of '
        'how far it reaches on the axis (up to the arc); in between it falls '
        'with the square of the angle (1 = the whole cone, the paper)', low=0.0, low_open=True,
        high=1.0)
    no_echo_range: float = param(
        2.0, 'how far (m) a reading without echo clears, at most max_range; '
        '0 = up to max_range', low=0.0, high=100.0)
    explained_weight: float = param(
        0.5, 'share of its surface evidence that an arc cell the map does not show occupied '
        'gets when the map shows an occupied cell where the echo gives no evidence in its '
        'cone (outside the lobe, beside the arc): the echo is the nearest surface in the '
        'cone, and that one may have sent it (1 = off, the paper)', low=0.0, high=1.0)
    echo_hold: float = param(
        0.0, 'seconds during which a cell on the arc of an echo takes no emptiness evidence '
        'from the other transducers (0 = off)', low=0.0, high=60.0)

    @classmethod
    def paper(cls, **changes: Any) -> SonarParams:
        """Give the paper's cone: a one-cell arc, |o| = 1, the whole cone to max range."""
        values = {'arc_width': 0.0, 'arc_behind': 0.5, 'evidence_profile': 'uniform',
                  'arc_fraction': 1.0,
                  'clear_fraction': 1.0, 'clear_edge': 1.0, 'no_echo_range': 0.0,
                  'explained_weight': 1.0, 'echo_hold': 0.0}
        values.update(changes)
        return cls(**values)


class Footprint(NamedTuple):
    """
    The cells one reading touches and their observations.

    :ivar empty: Distinct flat indices of cells with emptiness evidence.
    :ivar arc: Distinct flat indices of cells with surface evidence (disjoint
        from ``empty``).
    :ivar empty_obs: -1.0, or one negative float per cell of ``empty``.
    :ivar arc_obs: +1.0, or one positive float per cell of ``arc``.

    The arrays of :meth:`SonarModel.footprint` are new ones that nobody else
    holds: callers may keep them.

    """

    empty: np.ndarray
    arc: np.ndarray
    empty_obs: float | np.ndarray
    arc_obs: float | np.ndarray

    @property
    def cells(self) -> np.ndarray:
        """Every touched cell, empty ones first."""
        return np.concatenate([self.empty, self.arc])


#: Cones at most this half-angle (atan 0.66, 33 degrees) take :func:`_atan` for their angles.
_NEAR_AXIS = math.atan(0.66)


@njit(error_model='numpy')
def _atan(t: float) -> float:
    """
    Give ``atan(t)`` for |t| <= 0.66, as exact as the C library's and vectorisable.

    The core of Cephes' ``atan`` (S. L. Moshier): a rational function of t.
    """
    z = t * t
    p = ((((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z
           - 7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z
         - 6.485021904942025371773e1)
    q = (((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z
           + 4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z
         + 1.945506571482613964425e2)
    return t + t * z * p / q


@njit(error_model='numpy')
def _angles(dx, dy, ux, uy, half):
    """
    Give the signed angle from the axis of the cells at (``dx[k]``, ``dy[k]``) from the sensor.

    Zeros when ``half`` < 0 (no angle needed). In a loop without branches,
    which the compiler turns into vector instructions, for a cone within 33
    degrees of its axis: :func:`_atan`, clipped (cells beyond that are
    outside the cone, whatever their angle says).
    """
    angle = np.zeros(dx.shape[0])
    if 0.0 <= half <= _NEAR_AXIS:
        for k in range(dx.shape[0]):
            along = dx[k] * ux + dy[k] * uy
            t = (dy[k] * ux - dx[k] * uy) / along if along > 0.0 else 0.0
            angle[k] = _atan(min(max(t, -0.66), 0.66))
    elif half >= 0.0:
        for k in range(dx.shape[0]):
            angle[k] = math.atan2(dy[k] * ux - dx[k] * uy, dx[k] * ux + dy[k] * uy)
    return angle


@njit(error_model='numpy')
def _on_axis(dx: float, dy: float, ux: float, uy: float, far: float, half_cell: float) -> bool:
    """Whether the axis, from the sensor to distance ``far``, crosses the cell at (dx, dy)."""
    t0, t1 = 0.0, far                   # the part of the axis inside both slabs of the cell
    for centre, u in ((dx, ux), (dy, uy)):
        if u == 0.0:
            if abs(centre) > half_cell:
                return False
        else:
            a, b = (centre - half_cell) / u, (centre + half_cell) / u
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


@njit(error_model='numpy')
def _floor_within(v: float, lo: int, hi: int) -> int:
    """Give ``floor(v)`` clipped to [lo, hi]; ``v`` may be far beyond either."""
    return int(math.floor(min(max(v, float(lo)), float(hi))))


@njit(error_model='numpy')
def _crossing(dy: float, far: float, ux: float, uy: float, cos_half: float, edges: tuple,
              convex: bool, resolution: float) -> tuple[float, float]:
    """
    Give the interval of x where the line at height ``dy`` above the sensor crosses the cone.

    An empty interval (lo > hi) when it does not. A ``convex`` cone (at most a
    half-turn) crosses it between the points where the line meets its
    ``edges`` (their unit vectors) and its arc. Any other (a wider cone, the
    axis beam, whose cells reach beyond the line) gets the crossing of the
    circle of radius ``far``, widened by a cell.
    """
    if not convex:
        if abs(dy) > far + resolution:
            return 1.0, -1.0
        reach = math.sqrt(max(far * far - dy * dy, 0.0)) + resolution
        return -reach, reach
    lo, hi = math.inf, -math.inf
    for ex, ey in edges:
        if ey != 0.0 and 0.0 <= dy / ey <= far:
            lo, hi = min(lo, dy / ey * ex), max(hi, dy / ey * ex)
    if abs(dy) <= far:
        s = math.sqrt(far * far - dy * dy)
        for sx in (-s, s):
            if sx * ux + dy * uy >= far * cos_half:
                lo, hi = min(lo, sx), max(hi, sx)
    return lo, hi


#: How far beyond a row's crossing of the cone (in cells) :func:`cone_cells` looks.
_SLACK = 1e-6
#: The kinds of cell of :func:`cone_cells`' rows (bits): emptiness, surface, in the cone.
_EMPTY, _ARC, _INSIDE = 1, 2, 4


@njit(error_model='numpy', inline='always')
def _axis_cell(x, y, ux, uy, axis_range, resolution, width, c0, c1, r0, r1):
    """Give the flat index of the cell on the axis at ``axis_range``; -1 if none or outside."""
    if axis_range < 0.0:
        return -1
    col = _floor_within((x + axis_range * ux) / resolution, c0 - 1, c1)
    row = _floor_within((y + axis_range * uy) / resolution, r0 - 1, r1)
    return row * width + col if c0 <= col < c1 and r0 <= row < r1 else -1


@njit(error_model='numpy', inline='always')
def _spans(x, y, yaw, half, far, resolution, c0, c1, r0, r1, convex):
    """
    Give the rows of the cone's bounding box in the window, and each row's columns in the cone.

    The box is the cone's apex, the ends of its edges and the points of its
    arc that face along a grid axis; a row's columns are those whose centres
    lie where the row's line crosses the cone (:func:`_crossing`), and those
    a millionth of a cell beyond (far more than the rounding of either
    side): the tests of :func:`_evidence` decide.

    :returns: (first row, the (first, last) column of each row, the number
        of cells).
    """
    ux, uy, cos_half = math.cos(yaw), math.sin(yaw), math.cos(half)
    edges = ((math.cos(yaw - half), math.sin(yaw - half)),
             (math.cos(yaw + half), math.sin(yaw + half)))
    ys = (0.0, far * edges[0][1], far * edges[1][1])
    y_lo = -far if -uy >= cos_half else min(ys)
    y_hi = far if uy >= cos_half else max(ys)
    row_lo = _floor_within((y + y_lo) / resolution - 0.5, r0, r1)
    row_hi = _floor_within((y + y_hi) / resolution + 0.5, r0 - 1, r1 - 1)
    spans = np.empty((max(row_hi - row_lo + 1, 0), 2), np.int64)
    n = 0
    for i in range(spans.shape[0]):
        dy = (row_lo + i + 0.5) * resolution - y
        x_lo, x_hi = _crossing(dy, far, ux, uy, cos_half, edges, convex, resolution)
        spans[i, 0] = _floor_within((x + x_lo) / resolution - 0.5 - _SLACK, c0 - 1, c1) + 1
        spans[i, 1] = _floor_within((x + x_hi) / resolution - 0.5 + _SLACK, c0 - 1, c1 - 1)
        n += max(spans[i, 1] - spans[i, 0] + 1, 0)
    return row_lo, spans, n


@njit(error_model='numpy', inline='always')
def _candidates(x, y, resolution, width, row_lo, spans, n, axis_cell):
    """
    Give the cells of the rows' spans, row by row: flat index and centre from the sensor.

    And where ``axis_cell`` is among them (-1 if it is not).
    """
    index, dx, dy = np.empty(n, np.intp), np.empty(n), np.empty(n)
    axis_row, axis_col = divmod(axis_cell, width) if axis_cell >= 0 else (-1, -1)
    axis_at = -1
    m = 0
    for i in range(spans.shape[0]):
        row, col_lo = row_lo + i, spans[i, 0]
        n_cols = max(spans[i, 1] - col_lo + 1, 0)
        if row == axis_row and col_lo <= axis_col < col_lo + n_cols:
            axis_at = m + axis_col - col_lo
        for k in range(n_cols):
            index[m + k] = row * width + col_lo + k
            dx[m + k] = (col_lo + k + 0.5) * resolution - x
            dy[m + k] = (row + 0.5) * resolution - y
        m += n_cols
    return index, dx, dy, axis_at


@njit(error_model='numpy', inline='always')
def _evidence(dx, dy, ux, uy, half, near, far, max_range, echo, axis_beam, tapered,
              arc_fraction, clear_fraction, clear_edge, resolution):
    """
    Give each cell's kind (bits EMPTY, ARC, INSIDE) and its strength |o|.

    In the cone: within bearing ``half`` of the axis (the axis beam: crossed
    by the axis) and no farther than ``far``. Emptiness: nearer than
    ``near``, within ``clear_fraction`` and inside the lobe. Surface: from
    ``near`` to ``far`` within ``arc_fraction``, when there is an ``echo``.
    In loops without branches, which the compiler turns into vector
    instructions.
    """
    cos_half = math.cos(half)
    # The fractions' bearing limits as cosines: |theta| <= b when along >= d cos(b).
    cos_clear = -1.0 if axis_beam else math.cos(half * clear_fraction)
    cos_arc = -1.0 if axis_beam else math.cos(half * arc_fraction)
    inv_half = 1.0 / half if half > 0.0 else 0.0        # a cone too narrow to taper
    need_angle = not axis_beam and (tapered or clear_edge < 1.0)     # else theta = 0
    angle = _angles(dx, dy, ux, uy, half if need_angle else -1.0)
    m = dx.shape[0]
    on_axis = np.empty(m if axis_beam else 0, np.bool_)
    if axis_beam:
        for k in range(m):
            on_axis[k] = _on_axis(dx[k], dy[k], ux, uy, far, 0.5 * resolution)
    kind, strength = np.empty(m, np.int8), np.empty(m)
    lobe = 1.0 - clear_edge
    taper = 0.5 / max_range
    for k in range(m):
        d = math.sqrt(dx[k] * dx[k] + dy[k] * dy[k])
        along = dx[k] * ux + dy[k] * uy                         # d cos(theta)
        off = (angle[k] * inv_half) ** 2                        # (theta / a)^2
        inside = (d <= far) & (on_axis[k] if axis_beam else along >= d * cos_half)
        empty = inside & (d < near) & (along >= d * cos_clear) & (
            d < near * (1.0 - lobe * off))
        on_arc = inside & echo & (d >= near) & (along >= d * cos_arc)
        kind[k] = _EMPTY * empty + _ARC * on_arc + _INSIDE * inside
        # The tapered profile's |o|: across the cone, times along it.
        strength[k] = max((1.0 - off) * (1.0 - d * taper), TAPER_FLOOR) if tapered else 1.0
    return kind, strength


@njit(error_model='numpy', inline='always')
def _gather(index, kind, strength, axis_cell, axis_at, cells, obs):
    """
    Write the empty cells, then those of the arc, then the silent ones, into ``cells`` and ``obs``.

    The cell on the axis at the range, ``axis_cell`` (-1 for none; at
    ``axis_at`` among the candidates, or -1), is on the arc: with its
    strength when the cone holds it, else added with |o| = 1. The empty
    cells are gathered without branches: each cell is written, and the count
    moves on for those of the kind.

    :returns: (n_empty, total, end), as :func:`cone_cells` gives them.
    """
    m = index.shape[0]
    if cells.shape[0] < m + 1 or obs.shape[0] < cells.shape[0]:
        raise ValueError('cone_cells: cells and obs are shorter than the cells of the window')
    if axis_at >= 0 and kind[axis_at] & _INSIDE:
        kind[axis_at] = _ARC                                    # the cone holds the axis cell
        axis_cell = -1
    arc, arc_obs = np.empty(m + 1, np.intp), np.empty(m + 1)
    silent = np.empty(m, np.intp)
    n_empty = n_arc = n_silent = 0
    for k in range(m):
        cells[n_empty] = index[k]
        obs[n_empty] = -strength[k]
        n_empty += int(kind[k] & _EMPTY)       # int8 as plain Python (the reference test)
        if kind[k] & _ARC:
            arc[n_arc] = index[k]
            arc_obs[n_arc] = strength[k]
            n_arc += 1
        elif kind[k] == _INSIDE:
            silent[n_silent] = index[k]
            n_silent += 1
    if axis_cell >= 0:
        arc[n_arc] = axis_cell
        arc_obs[n_arc] = 1.0
        n_arc += 1
    total = n_empty + n_arc
    cells[n_empty:total] = arc[:n_arc]
    obs[n_empty:total] = arc_obs[:n_arc]
    cells[total:total + n_silent] = silent[:n_silent]
    return n_empty, total, total + n_silent


@kernel('UniTuple(int64, 3)(float64, float64, float64, float64, float64, float64, float64, '
        'float64, float64, int64, int64, int64, int64, int64, boolean, boolean, float64, '
        'float64, float64, intp[::1], float64[::1])', error_model='numpy')
def cone_cells(x, y, yaw, half, near, far, axis_range, max_range, resolution, width, c0, c1,
               r0, r1, axis_beam, tapered, arc_fraction, clear_fraction, clear_edge, cells, obs):
    """
    Give the cells of one reading's cone inside the window, and their observations.

    The sensor is at (x, y) metres from the corner of cell (0, 0), its axis
    at ``yaw``, the cone's half-angle ``half``. Cells nearer than ``near``
    (inside the lobe) get emptiness evidence, those from ``near`` to ``far``
    surface evidence when ``axis_range`` >= 0, and so does the cell on the
    axis at ``axis_range``. Only cells with c0 <= column < c1 and r0 <= row <
    r1 count; flat index = row * width + column.

    The cells go into ``cells`` and their observations into ``obs`` (with
    the uniform profile -1 and +1), both at least as long as the window has
    cells plus one, so that a reading allocates no output.

    :returns: (n_empty, total, end): ``cells[:total]`` are distinct flat
        indices, the first ``n_empty`` with emptiness evidence, the rest with
        surface evidence; ``cells[total:end]`` are the other cells of the cone
        up to ``far``, which get no evidence (outside the lobe, the fractions).
    """
    # The rows and columns the cone can reach, their cells, each cell's evidence by
    # SPEC section 5 (bearing within the half-angle, distance against the range and
    # the arc), then the cells by kind.
    ux, uy = math.cos(yaw), math.sin(yaw)
    if axis_beam:
        half = 0.0
    axis_cell = _axis_cell(x, y, ux, uy, axis_range, resolution, width, c0, c1, r0, r1)
    convex = not axis_beam and half <= 0.5 * math.pi
    row_lo, spans, n = _spans(x, y, yaw, half, far, resolution, c0, c1, r0, r1, convex)
    index, dx, dy, axis_at = _candidates(x, y, resolution, width, row_lo, spans, n, axis_cell)
    kind, strength = _evidence(dx, dy, ux, uy, half, near, far, max_range, axis_range >= 0.0,
                               axis_beam, tapered, arc_fraction, clear_fraction, clear_edge,
                               resolution)
    return _gather(index, kind, strength, axis_cell, axis_at, cells, obs)


@kernel('boolean(intp[::1], float64[::1], int64, int64, int64, int8[::1], int64, float64)')
def explain_arc(cells, obs, n_empty, total, end, published, occupied, weight):
    """
    Weaken the arc of an echo that a surface the map already holds may explain.

    When a cell of the cone that this echo gives no evidence at all
    (``cells[total:end]``, as :func:`cone_cells` gives them: outside the
    lobe, beside the arc) is shown occupied (``published`` >= ``occupied``),
    the arc cells not shown occupied get ``weight`` times their observation:
    the echo is the nearest surface in the cone, and that one may have sent
    it. A cell the reading clears cannot be what it heard.

    :returns: Whether the arc was weakened.
    """
    for k in range(total, end):
        if published[cells[k]] >= occupied:
            for i in range(n_empty, total):
                if published[cells[i]] < occupied:
                    obs[i] *= weight
            return True
    return False


class SonarModel:
    """
    The cone model of SPEC §5 over a grid of ``width`` x ``height`` cells.

    Positions given to :meth:`footprint` are in metres from the corner of cell
    (0, 0); flat index = row * width + column, row 0 at the lowest y. A model
    calls its kernels once when it is made, so the first reading is not late.

    :ivar params: The :class:`SonarParams`.
    :ivar resolution: Metres per cell.
    :ivar arc_width: The arc width w in metres, ``arc_width`` or its automatic value.
    :ivar clear_on_max_reading: Whether a reading without echo is applied
        (``sonar.clear_on_max_reading``).
    :ivar marks_too_close: True: a reading of an object too close marks its arc.
    :ivar hold: The :class:`EchoHold` that :meth:`observe` applies, or None.

    """

    marks_too_close = True

    def __init__(self, params: SonarParams | None, resolution: float, width: int,
                 height: int | None = None) -> None:
        self.params = SonarParams() if params is None else params
        self.resolution = float(resolution)
        self.width = int(width)
        self.height = self.width if height is None else int(height)
        self.clear_on_max_reading = self.params.clear_on_max_reading
        self.hold: EchoHold | None = None
        # Where the kernel writes a reading's cells and observations.
        self._cells, self._obs = np.empty(0, np.intp), np.empty(0)
        self.set_window(0, self.width, 0, self.height)
        self.arc_width = self.params.arc_width or max(self.resolution, 0.05)
        # The arc runs from the range less _arc_before to the range plus _arc_beyond.
        self._arc_beyond = self.arc_width * self.params.arc_behind
        self._arc_before = self.arc_width - self._arc_beyond
        p = self.params
        self._options = (p.beam == 'axis', p.evidence_profile == 'tapered',
                         float(p.arc_fraction), float(p.clear_fraction), float(p.clear_edge))
        # Call the kernels once now (explain_arc too, which only an echo with the map's
        # values calls): numba's first call of a kernel compiled at import still takes
        # about 10 ms, which the first reading must not pay.
        self.observations(0.0, 0.0, 0.0, self.resolution, 0.5, max_range=1.0,
                          shown=np.full(self.width * self.height, -1, np.int8))

    @classmethod
    def for_grid(cls, grid: Any, params: SonarParams | None) -> SonarModel:
        """Give the model over ``grid``'s buffer, with its :class:`EchoHold` if ``echo_hold``."""
        model = cls(params, grid.resolution, grid.side)
        if model.params.echo_hold:
            model.hold = EchoHold(grid, model.params.echo_hold)
        return model

    def set_window(self, c0: int, c1: int, r0: int, r1: int) -> None:
        """
        Touch only cells with c0 <= column < c1 and r0 <= row < r1.

        The whole grid by default; the scrolling grid sets its window.
        """
        if not (0 <= c0 < c1 <= self.width and 0 <= r0 < r1 <= self.height):
            raise ValueError(f'window {(c0, c1, r0, r1)} is not inside the grid')
        self._window = (int(c0), int(c1), int(r0), int(r1))
        if len(self._cells) <= (c1 - c0) * (r1 - r0):
            self._cells = np.empty((c1 - c0) * (r1 - r0) + 1, np.intp)
            self._obs = np.empty(len(self._cells))

    def field_of_view(self, message_fov: float) -> float:
        """Return the full cone angle for a reading whose message says ``message_fov``."""
        return self.params.field_of_view or message_fov

    def footprint(self, x: float, y: float, yaw: float, range_: float, field_of_view: float,
                  *, max_range: float, echo: bool = True, clear: bool = True) -> Footprint:
        """
        Cells touched by one reading.

        :param x: Sensor position in metres from the grid's corner.
        :param y: Sensor position in metres from the grid's corner.
        :param yaw: Direction of the acoustic axis (radians, map frame).
        :param range_: Distance r of the echo, or how far to clear when ``echo``
            is false.
        :param field_of_view: Full cone angle in (0, 2 pi) radians.
        :param max_range: The sensor's maximum range (scales the tapered profile).
        :param echo: True for an echo at ``range_`` (empty cells before the arc,
            the arc); false for no echo (empty cells up to ``range_``, no arc).
        :param clear: False to give only the arc (an object too close).
        :returns: A :class:`Footprint`; every index is inside the window and no
            cell appears twice.

        """
        cells, obs, n_empty = self.observations(x, y, yaw, range_, field_of_view,
                                                max_range=max_range, echo=echo, clear=clear)
        cells, obs = cells.copy(), obs.copy()
        if not self._options[1]:
            return Footprint(cells[:n_empty], cells[n_empty:], -1.0, 1.0)
        return Footprint(cells[:n_empty], cells[n_empty:], obs[:n_empty], obs[n_empty:])

    def observe(self, kind: str, stamp: float, sensor: int, x: float, y: float, yaw: float,
                range_: float, field_of_view: float, min_range: float, max_range: float,
                shown: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """
        Give one reading's cells and observations, as the mapper hands them to the rule.

        :param kind: ``'echo'`` (at ``range_``), ``'no_echo'`` (cleared up to
            ``no_echo_range``, at most ``max_range``) or ``'too_close'`` (the
            arc at ``min_range``).
        :param stamp: The reading's time (s), for :attr:`hold`.
        :param sensor: The transducer's index in the ring, for :attr:`hold`.
        :param shown: The published values of the map, for ``explained_weight``.
        :returns: ``(cells, obs)``: the emptiness evidence then the arc, as
            :meth:`observations` gives them, less what :attr:`hold` holds.
        """
        if kind == 'echo':
            cells, obs, n_empty = self.observations(x, y, yaw, range_, field_of_view,
                                                    max_range=max_range, shown=shown)
        elif kind == 'no_echo':
            reach = min(self.params.no_echo_range or max_range, max_range)
            cells, obs, n_empty = self.observations(x, y, yaw, reach, field_of_view,
                                                    max_range=max_range, echo=False)
        else:
            cells, obs, n_empty = self.observations(x, y, yaw, min_range, field_of_view,
                                                    max_range=max_range, clear=False)
        if self.hold is not None:
            return self.hold.apply(cells, obs, n_empty, stamp, sensor)
        return cells, obs

    def observations(self, x: float, y: float, yaw: float, range_: float,
                     field_of_view: float, *, max_range: float, echo: bool = True,
                     clear: bool = True, shown: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, int]:
        """
        Give the :meth:`footprint` as one array of cells and one of observations.

        The same reading in the form a rule's update takes it, without
        allocating: ``(cells, obs, n_empty)``, the footprint's ``empty`` cells
        then its ``arc``, one observation each (-1 and +1 with the uniform
        profile), the first ``n_empty`` of them emptiness evidence. Both
        arrays are views of the model's own, which the next call overwrites:
        copy them to keep them.

        ``shown``, the published values of the map the reading goes into
        (:attr:`Rule.published <dyngrid_ros.core.rules.base.Rule.published>`),
        lets ``explained_weight`` weaken an echo's arc (:func:`explain_arc`).
        """
        near, far = (range_ - self._arc_before, range_ + self._arc_beyond) if echo else (
            range_, range_)
        if not clear:
            near = -1.0
        n_empty, total, end = cone_cells(
            float(x), float(y), float(yaw), 0.5 * field_of_view, near, far,
            float(range_) if echo else -1.0, float(max_range), self.resolution, self.width,
            *self._window, *self._options, self._cells, self._obs)
        if shown is not None and echo and self.params.explained_weight < 1.0:
            explain_arc(self._cells, self._obs, n_empty, total, end, shown, OCCUPIED_VALUE,
                        self.params.explained_weight)
        return self._cells[:total], self._obs[:total], n_empty


class EchoHold:
    """
    ``sonar.echo_hold``: no emptiness evidence from others on a recent echo's arc.

    A cell on the arc of an echo of the last ``hold`` seconds takes no
    emptiness evidence from the other transducers.

    The transducer that heard the echo may clear it (it hears through it now:
    the object left); another one that hears through it sees the cell at
    another angle, where a smooth surface sends its echo away. The stamp and
    the transducer of each cell's last echo are layers of the grid, so they
    scroll with the map.
    """

    def __init__(self, grid: Any, hold: float) -> None:
        self.hold = hold
        self.time = grid.add_layer(np.float64, -math.inf)
        self.sensor = grid.add_layer(np.int16, -1)

    def apply(self, cells: np.ndarray, obs: np.ndarray, n_empty: int, stamp: float,
              sensor: int) -> tuple[np.ndarray, np.ndarray]:
        """Give the cells and observations less the held emptiness; stamp the arc."""
        empty, arc = cells[:n_empty], cells[n_empty:]
        free = None
        if n_empty:
            free = (self.time[empty] < stamp - self.hold) | (self.sensor[empty] == sensor)
        if arc.size:
            self.time[arc] = stamp
            self.sensor[arc] = sensor
        if free is None or free.all():
            return cells, obs
        keep = np.concatenate((free, np.ones(arc.size, bool)))
        return cells[keep], obs[keep]


#: The sensor models by name (:attr:`Rule.sensor <dyngrid_ros.core.rules.base.Rule.sensor>`):
#: the cone of SPEC §5, and nav2 RangeSensorLayer's (``core/nav2_sonar.py``).
SENSOR_MODELS = {'cone': SonarModel, 'nav2': Nav2SonarModel}


def sensor_model(grid: Any, params: SonarParams | None = None
                 ) -> SonarModel | Nav2SonarModel:
    """
    Give the sensor model that ``grid``'s rule takes, over the grid's buffer.

    :param grid: The :class:`~dyngrid_ros.core.grid.ScrollingGrid` (its rule,
        resolution and buffer; the window is the caller's to set).
    :param params: The cone's :class:`SonarParams` (``sonar.*``); the nav2
        model takes the rule's own parameters instead.
    """
    return SENSOR_MODELS[grid.rule.sensor].for_grid(grid, params)
