"""The sonar cone model against a brute-force cone (SPEC §5)."""

from __future__ import annotations

import math

from compiled import ahead_of_time
from dyngrid_ros.core import sonar
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.sonar import cone_cells, SonarModel, SonarParams, TAPER_FLOOR
from hypothesis import given, settings, strategies as st
from numba import njit
import numpy as np
import pytest

RES = 0.05
N = 120          # a 6 m window: long readings leave it, short ones do not


def brute_force(model: SonarModel, x: float, y: float, yaw: float, r: float, fov: float,
                echo: bool = True, window: tuple[int, int, int, int] = (0, N, 0, N)
                ) -> tuple[set[int], set[int], set[int]]:
    """
    Compute the cone cell by cell from the definition (SPEC §5).

    Only cells of ``window`` (c0, c1, r0, r1) count.

    :returns: (empty, arc, ambiguous): cells within 1e-9 of a boundary are ambiguous.

    """
    sx, sy = x, y
    beyond = model.arc_width * model.params.arc_behind
    near, far = (r - (model.arc_width - beyond), r + beyond) if echo else (r, r)
    fraction = model.params.clear_fraction
    arc_fraction = model.params.arc_fraction
    col, row = np.meshgrid(np.arange(N), np.arange(N))
    cx, cy = (col + 0.5) * RES - sx, (row + 0.5) * RES - sy
    d = np.hypot(cx, cy)
    off = np.abs((np.arctan2(cy, cx) - yaw + math.pi) % (2 * math.pi) - math.pi)
    a = fov / 2
    flat = (row * N + col).ravel()
    c0, c1, r0, r1 = window
    in_cone = ((off <= a) & (col >= c0) & (col < c1) & (row >= r0) & (row < r1)).ravel()
    d = d.ravel()
    # Emptiness only within clear_fraction of the cone around the axis, and
    # off the axis only to a fraction of near falling to clear_edge at the edge.
    edge = model.params.clear_edge
    lobe = near * (1.0 - (1.0 - edge) * (off.ravel() / a) ** 2)
    empty = in_cone & (d < lobe) & (off.ravel() <= a * fraction)
    arc = (in_cone & (d >= near) & (d <= far) & (off.ravel() <= a * arc_fraction) if echo
           else np.zeros_like(empty))
    eps = 1e-9
    # A cell whose centre is the sensor has no bearing: either way is right.
    ambiguous = (d < eps) | (np.abs(off.ravel() - a) < eps) | (np.abs(d - near) < eps) | (
        np.abs(d - far) < eps) | (np.abs(off.ravel() - a * fraction) < eps) | (
        np.abs(off.ravel() - a * arc_fraction) < eps) | (np.abs(d - lobe) < eps)
    return set(flat[empty]), set(flat[arc]), set(flat[ambiguous & (d <= far + eps)])


def tapered_strength(model: SonarModel, x: float, y: float, yaw: float, fov: float,
                     max_range: float) -> np.ndarray:
    """Compute |o| of the tapered profile for every cell of the grid, from its definition."""
    sx, sy = x, y
    col, row = np.meshgrid(np.arange(N), np.arange(N))
    cx, cy = (col + 0.5) * RES - sx, (row + 0.5) * RES - sy
    off = np.abs((np.arctan2(cy, cx) - yaw + math.pi) % (2 * math.pi) - math.pi)
    strength = (1 - (off / (fov / 2)) ** 2) * (1 - np.hypot(cx, cy) / (2 * max_range))
    return np.clip(strength, TAPER_FLOOR, 1.0).ravel()


def axis_cell(x: float, y: float, yaw: float, r: float,
              window: tuple[int, int, int, int] = (0, N, 0, N)) -> int:
    c = math.floor((x + r * math.cos(yaw)) / RES)
    w = math.floor((y + r * math.sin(yaw)) / RES)
    c0, c1, r0, r1 = window
    return w * N + c if c0 <= c < c1 and r0 <= w < r1 else -1


poses = st.tuples(st.floats(-0.5, N * RES + 0.5), st.floats(-0.5, N * RES + 0.5),
                  st.floats(-4 * math.pi, 4 * math.pi))


@settings(max_examples=300, deadline=None)
@given(pose=poses, r=st.floats(0.05, 7.0), fov=st.floats(1e-4, 2 * math.pi - 1e-3),
       profile=st.sampled_from(['uniform', 'tapered']), echo=st.booleans(),
       fraction=st.sampled_from([1.0, 0.6, 0.25]), arc_fraction=st.sampled_from([1.0, 0.5]),
       edge=st.sampled_from([1.0, 0.6]))
def test_touched_cells_are_the_cone_inside_the_grid_once(pose, r, fov, profile, echo, fraction,
                                                         arc_fraction, edge):
    x, y, yaw = pose
    model = SonarModel(SonarParams.paper(evidence_profile=profile, clear_fraction=fraction,
                                         arc_fraction=arc_fraction, clear_edge=edge), RES, N)
    fp = model.footprint(x, y, yaw, r, fov, max_range=5.0, echo=echo)
    cells = np.concatenate([fp.empty, fp.arc])
    assert cells.dtype.kind == 'i'
    assert ((cells >= 0) & (cells < N * N)).all()
    assert len(np.unique(cells)) == len(cells)              # no cell touched twice
    empty, arc, ambiguous = brute_force(model, x, y, yaw, r, fov, echo)
    axis = axis_cell(x, y, yaw, r) if echo else -1
    if axis >= 0:
        assert axis in set(fp.arc.tolist())                 # the axis cell, however narrow
        arc.add(axis)
        empty.discard(axis)
    assert set(fp.empty.tolist()) ^ empty <= ambiguous
    assert set(fp.arc.tolist()) ^ arc <= ambiguous
    if not echo:
        assert len(fp.arc) == 0
    if profile == 'tapered':
        assert np.shape(fp.empty_obs) == fp.empty.shape or len(fp.empty) == 0
        assert np.shape(fp.arc_obs) == fp.arc.shape or len(fp.arc) == 0
        assert np.all((fp.empty_obs >= -1) & (fp.empty_obs < 0))
        assert np.all((fp.arc_obs > 0) & (fp.arc_obs <= 1))
    else:
        assert fp.empty_obs == -1.0 and fp.arc_obs == 1.0


def test_arc_is_a_band_of_arc_width_around_the_range():
    model = SonarModel(SonarParams.paper(arc_width=0.2), RES, N)
    fp = model.footprint(3.0, 3.0, 0.0, 2.0, math.radians(30), max_range=5.0)
    sx, sy = 3.0, 3.0
    for cells, lo, hi in ((fp.arc, 1.9, 2.1), (fp.empty, 0.0, 1.9)):
        cx = (cells % N + 0.5) * RES - sx
        cy = (cells // N + 0.5) * RES - sy
        d = np.hypot(cx, cy)
        assert d.min() >= lo - 1e-9 and d.max() <= hi + 1e-9
    assert len(fp.arc) > 3 * 2.0 * math.radians(30) / RES      # about 4 cells deep


def test_arc_behind_shifts_the_arc_beyond_the_range():
    model = SonarModel(SonarParams.paper(arc_width=0.2, arc_behind=0.75), RES, N)
    fp = model.footprint(3.0, 3.0, 0.0, 2.0, math.radians(30), max_range=5.0)
    for cells, lo, hi in ((fp.arc, 1.95, 2.15), (fp.empty, 0.0, 1.95)):
        d = np.hypot((cells % N + 0.5) * RES - 3.0, (cells // N + 0.5) * RES - 3.0)
        assert d.min() >= lo - 1e-9 and d.max() <= hi + 1e-9
    assert SonarParams().arc_behind == 0.625 and SonarParams.paper().arc_behind == 0.5


def test_auto_arc_width_is_resolution_but_at_least_5_cm():
    auto = SonarParams(arc_width=0.0)
    assert SonarModel(auto, 0.05, 10).arc_width == 0.05
    assert SonarModel(auto, 0.02, 10).arc_width == 0.05
    assert SonarModel(auto, 0.1, 10).arc_width == 0.1
    assert SonarModel(None, 0.05, 10).arc_width == 0.15     # the default
    assert SonarModel(SonarParams(arc_width=0.3), 0.05, 10).arc_width == 0.3


def test_too_close_gives_only_the_arc():
    model = SonarModel(SonarParams.paper(), RES, N)
    fp = model.footprint(3.0, 3.0, 1.0, 0.1, 0.5, max_range=5.0, clear=False)
    assert len(fp.empty) == 0 and len(fp.arc) >= 1


def test_tapered_evidence_falls_off_from_the_axis_and_with_range():
    model = SonarModel(SonarParams.paper(evidence_profile='tapered'), RES, N)
    sx, sy = 3.025, 3.025                                   # a cell's centre: a row on the axis
    fp = model.footprint(sx, sy, 0.0, 2.5, math.radians(30), max_range=5.0)
    cx = (fp.empty % N + 0.5) * RES - sx
    cy = (fp.empty // N + 0.5) * RES - sy
    strength = -fp.empty_obs
    angle = np.abs(np.arctan2(cy, cx))
    d = np.hypot(cx, cy)
    near_axis = (angle < math.radians(3)) & (d > 1.0) & (d < 1.5)
    near_edge = (angle > math.radians(12)) & (d > 1.0) & (d < 1.5)
    assert strength[near_axis].min() > strength[near_edge].max()
    close = (angle < math.radians(3)) & (d < 0.5)
    far = (angle < math.radians(3)) & (d > 2.0)
    assert strength[close].min() > strength[far].max()


@settings(max_examples=100, deadline=None)
@given(pose=poses, r=st.floats(0.1, 5.0))
def test_axis_beam_touches_only_cells_on_the_axis(pose, r):
    x, y, yaw = pose
    model = SonarModel(SonarParams.paper(beam='axis'), RES, N)
    fp = model.footprint(x, y, yaw, r, math.radians(30), max_range=5.0)
    cells = np.concatenate([fp.empty, fp.arc])
    assert len(np.unique(cells)) == len(cells)
    assert ((cells >= 0) & (cells < N * N)).all()
    # Every cell is crossed by the axis: its centre within half a diagonal of the line.
    cx = (cells % N + 0.5) * RES - x
    cy = (cells // N + 0.5) * RES - y
    across = np.abs(-cx * math.sin(yaw) + cy * math.cos(yaw))
    along = cx * math.cos(yaw) + cy * math.sin(yaw)
    assert (across <= RES * math.sqrt(0.5) + 1e-9).all()
    assert (along >= -RES).all() and (along <= r + RES).all()
    axis = axis_cell(x, y, yaw, r)
    if axis >= 0:
        assert axis in set(fp.arc.tolist())


def test_axis_beam_is_much_thinner_than_the_cone():
    paper = SonarModel(SonarParams.paper(), RES, N)
    cone = paper.footprint(3.0, 3.0, 0.5, 2.5, 0.5, max_range=5.0)
    axis_model = SonarModel(SonarParams.paper(beam='axis'), RES, N)
    axis = axis_model.footprint(3.0, 3.0, 0.5, 2.5, 0.5, max_range=5.0)
    assert 2.5 / RES <= len(axis.empty) + len(axis.arc) < 2 * 2.5 / RES * math.sqrt(2)
    assert len(cone.empty) > 5 * len(axis.empty)


def test_sensor_far_outside_the_grid_touches_nothing():
    paper = SonarModel(SonarParams.paper(), RES, N)
    fp = paper.footprint(-50.0, 3.0, 0.0, 2.0, 0.5, max_range=5.0)
    assert len(fp.empty) == 0 and len(fp.arc) == 0


@pytest.mark.parametrize('name, value', [('beam', 'fan'), ('evidence_profile', 'gaussian'),
                                         ('arc_width', -0.1), ('field_of_view', 7.0)])
def test_bad_sonar_parameters_are_refused_by_name(name, value):
    with pytest.raises(ParamError, match=f'sonar.{name}'):
        SonarParams.paper(**{name: value})


@pytest.mark.parametrize('beam', ['cone', 'axis'])
@pytest.mark.parametrize('echo', [True, False])
def test_a_range_far_beyond_the_grid_is_cut_at_the_grid(beam, echo):
    model = SonarModel(SonarParams.paper(beam=beam), RES, N)
    huge = model.footprint(3.0, 3.0, 0.2, 1e6, 0.5, max_range=2e6, echo=echo)
    small = model.footprint(3.0, 3.0, 0.2, 20.0, 0.5, max_range=2e6, echo=echo)
    assert np.array_equal(np.sort(huge.empty), np.sort(small.empty))
    assert len(huge.arc) == len(small.arc) == 0
    assert len(huge.empty) > 0


@st.composite
def windows(draw: st.DrawFn) -> tuple[int, int, int, int]:
    c0 = draw(st.integers(0, N - 1))
    r0 = draw(st.integers(0, N - 1))
    return c0, draw(st.integers(c0 + 1, N)), r0, draw(st.integers(r0 + 1, N))


def check_footprint(model: SonarModel, fp, x: float, y: float, yaw: float, r: float,
                    fov: float, max_range: float, echo: bool,
                    window: tuple[int, int, int, int]) -> None:
    """Assert that ``fp`` is the brute-force cone in ``window``, with the right observations."""
    c0, c1, r0, r1 = window
    cells = np.concatenate([fp.empty, fp.arc])
    assert cells.dtype == np.intp
    assert len(np.unique(cells)) == len(cells)              # distinct, empty and arc disjoint
    col, row = cells % N, cells // N
    assert ((col >= c0) & (col < c1) & (row >= r0) & (row < r1)).all()
    empty, arc, ambiguous = brute_force(model, x, y, yaw, r, fov, echo, window)
    axis = axis_cell(x, y, yaw, r, window) if echo else -1
    if axis >= 0:
        assert axis in set(fp.arc.tolist())
        arc.add(axis)
        empty.discard(axis)
    assert set(fp.empty.tolist()) ^ empty <= ambiguous
    assert set(fp.arc.tolist()) ^ arc <= ambiguous
    if model.params.evidence_profile == 'uniform':
        assert fp.empty_obs == -1.0 and fp.arc_obs == 1.0
        return
    strength = tapered_strength(model, x, y, yaw, fov, max_range)
    assert np.allclose(-np.asarray(fp.empty_obs) * np.ones(len(fp.empty)),
                       strength[fp.empty], atol=1e-9)
    arc_obs = np.asarray(fp.arc_obs) * np.ones(len(fp.arc))
    others = fp.arc != axis
    assert np.allclose(arc_obs[others], strength[fp.arc[others]], atol=1e-9)
    assert (arc_obs[~others] > 0).all()


@settings(max_examples=300, deadline=None)
@given(pose=poses, window=windows(), r=st.floats(0.05, 7.0),
       fov=st.floats(1e-3, 2 * math.pi - 1e-3), profile=st.sampled_from(['uniform', 'tapered']),
       kind=st.sampled_from(['echo', 'no_echo', 'clear_to_max_range']),
       fraction=st.sampled_from([1.0, 0.5]), arc_fraction=st.sampled_from([1.0, 0.4]),
       edge=st.sampled_from([1.0, 0.5]))
def test_the_cone_in_a_window_is_the_brute_force_cone(pose, window, r, fov, profile, kind,
                                                      fraction, arc_fraction, edge):
    # Also the fast paths: a reading without echo at the maximum range (no
    # distance cut), and the window's sides tested only where the cone nears them.
    x, y, yaw = pose
    model = SonarModel(SonarParams.paper(evidence_profile=profile, clear_fraction=fraction,
                                         arc_fraction=arc_fraction, clear_edge=edge), RES, N)
    model.set_window(*window)
    max_range = r if kind == 'clear_to_max_range' else 7.0
    echo = kind == 'echo'
    fp = model.footprint(x, y, yaw, r, fov, max_range=max_range, echo=echo)
    check_footprint(model, fp, x, y, yaw, r, fov, max_range, echo, window)


@pytest.mark.parametrize('profile', ['uniform', 'tapered'])
@pytest.mark.parametrize('yaw', [0.0, 0.3, math.pi / 2, 2.0, math.pi, -2.5, -math.pi / 2])
@pytest.mark.parametrize('where', ['centre', 'near the side it faces'])
def test_clearing_to_the_maximum_range_inside_and_across_the_window(profile, yaw, where):
    model = SonarModel(SonarParams.paper(evidence_profile=profile), RES, N)
    window = (10, 110, 15, 105)
    model.set_window(*window)
    x, y = 3.01, 3.02
    if where != 'centre':
        x, y = x + 0.8 * math.cos(yaw), y + 0.8 * math.sin(yaw)
    for echo, r in ((False, 4.5), (True, 2.0), (True, 4.3)):
        fp = model.footprint(x, y, yaw, r, math.radians(30), max_range=4.5, echo=echo)
        check_footprint(model, fp, x, y, yaw, r, math.radians(30), 4.5, echo, window)
        if where == 'centre' and r < 2.5:
            assert len(fp.empty) > 0.9 * math.radians(15) * (r - 0.025) ** 2 / RES ** 2


@settings(max_examples=30, deadline=None)
@given(readings=st.lists(st.tuples(poses, st.floats(0.05, 9.0), st.booleans(),
                                   st.sampled_from([0.4, 0.5236, 1.0])), min_size=2, max_size=8))
def test_footprints_do_not_depend_on_the_readings_before(readings):
    # Nothing carries over from one reading to the next: in whatever order two
    # models see the readings, they give the same.
    def run(model: SonarModel, order: list) -> list:
        return [model.footprint(x, y, yaw, r, fov, max_range=9.0 if echo else r, echo=echo)
                for (x, y, yaw), r, echo, fov in order]

    params = SonarParams.paper(evidence_profile='tapered')
    forward = run(SonarModel(params, RES, N), readings)
    backward = run(SonarModel(params, RES, N), readings[::-1])[::-1]
    for a, b in zip(forward, backward):
        for u, v in zip(a, b):
            assert np.array_equal(u, v)


@pytest.mark.parametrize('yaw', [0.0, 0.2, math.pi / 2, 2.6, math.pi, -math.pi / 2, -1.0])
@pytest.mark.parametrize('sweep', ['along the axis', 'across it'])
def test_cones_crossing_a_side_of_the_window_by_a_few_cells(yaw, sweep):
    # The sides are tested only where the cone's cells may cross them: move the
    # sensor in small steps until the cone crosses the side it faces (or the
    # one beside it) by a few cells, short cones and long ones.
    window = (5, 115, 10, 110)
    model = SonarModel(SonarParams.paper(), RES, N)
    model.set_window(*window)
    ux, uy = math.cos(yaw), math.sin(yaw)
    if sweep == 'across it':
        ux, uy = -uy, ux
    # Where the ray from the window's centre along (ux, uy) leaves it.
    cx, cy = 60 * RES, 60 * RES
    to_side = min(abs((window[1] if ux > 0 else window[0]) * RES - cx) / abs(ux) if ux
                  else math.inf,
                  abs((window[3] if uy > 0 else window[2]) * RES - cy) / abs(uy) if uy
                  else math.inf)
    half = math.radians(15)
    for echo, r, max_range in ((False, 4.5, 4.5), (True, 0.95, 5.0), (True, 4.2, 5.0)):
        reach = r if sweep == 'along the axis' else r * math.sin(half)
        for t in np.arange(-0.1, 0.1, 0.004):
            x, y = cx + (to_side - reach + t) * ux, cy + (to_side - reach + t) * uy
            fp = model.footprint(x, y, yaw, r, 2 * half, max_range=max_range, echo=echo)
            check_footprint(model, fp, x, y, yaw, r, 2 * half, max_range, echo, window)


def test_a_window_cuts_the_cone_exactly_where_the_whole_grid_has_it():
    # Cheap enough to try many readings near the sides of many windows: the
    # cone in a window is the cone of a model without a window, cut to it.
    rng = np.random.default_rng(5)
    side = 600                      # 30 m: no reading leaves the grid
    params = SonarParams.paper(evidence_profile='tapered')
    whole = SonarModel(params, RES, side)
    part = SonarModel(params, RES, side)
    for _ in range(6000):
        c0, r0 = (int(v) for v in rng.integers(200, 300, 2))
        c1, r1 = c0 + int(rng.integers(1, 120)), r0 + int(rng.integers(1, 120))
        part.set_window(c0, c1, r0, r1)
        x, y = rng.uniform(c0 - 20, c1 + 20) * RES, rng.uniform(r0 - 20, r1 + 20) * RES
        yaw, fov = rng.uniform(-4, 4), rng.choice([0.3, 0.5236, 1.2])
        echo = bool(rng.integers(2))
        r = rng.uniform(0.1, 6.0) if echo else rng.choice([4.5, 5.0, rng.uniform(0.1, 6.0)])
        max_range = 6.0 if echo else r
        fp = part.footprint(x, y, yaw, r, fov, max_range=max_range, echo=echo)
        ref = whole.footprint(x, y, yaw, r, fov, max_range=max_range, echo=echo)
        for cells, obs, ref_cells, ref_obs in ((fp.empty, fp.empty_obs, ref.empty, ref.empty_obs),
                                               (fp.arc, fp.arc_obs, ref.arc, ref.arc_obs)):
            col, row = ref_cells % side, ref_cells // side
            inside = (col >= c0) & (col < c1) & (row >= r0) & (row < r1)
            ref_obs = np.broadcast_to(ref_obs, ref_cells.shape)[inside]
            obs = np.broadcast_to(obs, cells.shape)
            mine, theirs = np.argsort(cells), np.argsort(ref_cells[inside])
            assert np.array_equal(cells[mine], ref_cells[inside][theirs])
            assert np.array_equal(obs[mine], ref_obs[theirs])


@pytest.mark.parametrize('profile', ['uniform', 'tapered'])
@pytest.mark.parametrize('r', [0.97, 0.999, 1.0, 1.001, 1.99, 2.0, 2.98, 3.0, 3.99, 4.0, 4.01,
                               4.5, 4.9999])
def test_ranges_at_whole_metres_and_at_the_maximum_range(profile, r):
    # Ranges just below, at and above whole metres, the maximum range among them.
    model = SonarModel(SonarParams.paper(evidence_profile=profile), RES, N)
    for x, y in ((3.0, 3.0), (3.013, 2.991), (2.97, 3.04)):
        for yaw in (0.0, 0.7, 2.0, -2.6):
            for echo, max_range in ((False, r), (False, 5.0), (True, 5.0), (True, r)):
                fp = model.footprint(x, y, yaw, r, 1.0, max_range=max_range, echo=echo)
                check_footprint(model, fp, x, y, yaw, r, 1.0, max_range, echo, (0, N, 0, N))


@pytest.mark.parametrize('profile', ['uniform', 'tapered'])
def test_footprint_arrays_are_new_and_can_be_kept(profile):
    # The mapper keeps a reading's arrays until the next publication.
    model = SonarModel(SonarParams.paper(evidence_profile=profile), RES, 300)
    model.set_window(5, 295, 10, 290)
    readings = [((7.5, 7.5, 0.3, 4.5, 0.5), {'max_range': 4.5, 'echo': False}),   # inside
                ((13.0, 7.5, 0.0, 4.5, 0.5), {'max_range': 4.5, 'echo': False}),  # clipped
                ((7.5, 7.5, 0.3, 0.9, 0.5), {'max_range': 5.0}),
                ((7.5, 7.5, 0.3, 3.5, 0.5), {'max_range': 5.0}),
                ((14.0, 7.5, 0.0, 2.0, 0.5), {'max_range': 5.0})]
    first = [model.footprint(*args, **kw) for args, kw in readings]
    assert all(len(fp.empty) for fp in first)
    kept = [[np.array(a, copy=True) for a in fp] for fp in first]
    for fp in first:
        for a in fp:
            if isinstance(a, np.ndarray) and len(a):
                a += 1 if a.dtype.kind == 'i' else 0.5
    second = [model.footprint(*args, **kw) for args, kw in readings]
    for old, fp, copies in zip(first, second, kept):
        for a, b, c in zip(old, fp, copies):
            assert np.array_equal(b, c)
            if isinstance(b, np.ndarray) and len(b):
                assert not np.shares_memory(a, b)


@njit
def axis_crosses(dx, dy, ux, uy, far, h):
    """Whether the axis from the sensor along (ux, uy) to ``far`` meets the cell at (dx, dy)."""
    lo, hi = 0.0, far
    for c, u in ((dx, ux), (dy, uy)):
        if u == 0.0:
            if c - h > 0.0 or c + h < 0.0:
                return False
            continue
        t_a, t_b = (c - h) / u, (c + h) / u
        if t_a > t_b:
            t_a, t_b = t_b, t_a
        lo, hi = max(lo, t_a), min(hi, t_b)
    return lo <= hi


@njit
def cell_evidence(dx, dy, ux, uy, half, near, far, echo, max_range, resolution, axis_beam,
                  tapered, arc_fraction, clear_fraction, clear_edge):
    """
    Give one cell's evidence by SPEC §5 (the module's docstring), written from it.

    The cell's centre is at (dx, dy) from the sensor. None of the module's
    helpers: the kernel's own arctangent is a rational approximation, this
    one is the C library's, so strengths agree to the last few bits.
    ``(kind, strength)``: kind 0 for none, 1 emptiness, 2 surface, and 3 for
    a cell of the cone that takes surface evidence only as the axis cell.
    """
    d = math.sqrt(dx * dx + dy * dy)
    along = dx * ux + dy * uy
    if d > far:
        return 0, 0.0
    if axis_beam:
        half = 0.0
        if not axis_crosses(dx, dy, ux, uy, far, 0.5 * resolution):
            return 0, 0.0
    elif along < d * math.cos(half):
        return 0, 0.0
    angle = 0.0
    if not axis_beam and (tapered or clear_edge < 1.0):
        if half <= math.atan(0.66):
            # A narrow cone: the angle off the axis clipped to +-atan(0.66) (a cell
            # past it is outside the cone and its strength is not used).
            t = (dy * ux - dx * uy) / along if along > 0.0 else 0.0
            angle = math.atan(min(max(t, -0.66), 0.66))
        else:
            angle = math.atan2(dy * ux - dx * uy, along)
    off = (angle * (1.0 / half if half > 0.0 else 0.0)) ** 2
    strength = max((1.0 - off) * (1.0 - d * (0.5 / max_range)), TAPER_FLOOR) \
        if tapered else 1.0
    cos_clear = -1.0 if axis_beam else math.cos(half * clear_fraction)
    cos_arc = -1.0 if axis_beam else math.cos(half * arc_fraction)
    if d < near:
        if along >= d * cos_clear and d < near * (1.0 - (1.0 - clear_edge) * off):
            return 1, strength
        return 3, strength
    if echo and along >= d * cos_arc:
        return 2, strength
    return 3, strength


def cone_cell_by_cell(x, y, yaw, half, near, far, axis_range, max_range, resolution, width,
                      c0, c1, r0, r1, axis_beam, tapered, arc_fraction, clear_fraction,
                      clear_edge):
    """
    Give :func:`cone_cells` by testing every cell of the window, row by row.

    :func:`cell_evidence` on each cell, without the kernel's walk (which rows
    and columns can hold the cone, and which cells it visits).
    """
    ux, uy = math.cos(yaw), math.sin(yaw)
    echo = axis_range >= 0.0
    axis = -1
    if echo:
        col = math.floor(min(max((x + axis_range * ux) / resolution, c0 - 1.0), float(c1)))
        row = math.floor(min(max((y + axis_range * uy) / resolution, r0 - 1.0), float(r1)))
        if c0 <= col < c1 and r0 <= row < r1:
            axis = row * width + col
    empty, arc, silent = [], [], []
    for row in range(r0, r1):
        dy = (row + 0.5) * resolution - y
        for col in range(c0, c1):
            kind, strength = cell_evidence(
                (col + 0.5) * resolution - x, dy, ux, uy, half, near, far, echo, max_range,
                resolution, axis_beam, tapered, arc_fraction, clear_fraction, clear_edge)
            cell = row * width + col
            if kind and cell == axis:
                arc.append((cell, strength))                # the cone holds the axis cell
                axis = -1
            elif kind == 1:
                empty.append((cell, -strength))
            elif kind == 2:
                arc.append((cell, strength))
            elif kind == 3:
                silent.append(cell)
    if axis >= 0:
        arc.append((axis, 1.0))
    cells = [c for c, _ in empty + arc]
    return (np.array(cells, np.intp), np.array([o for _, o in empty + arc]), len(empty),
            np.array(silent, np.intp))


def random_cones(rng: np.random.Generator, count: int, side: int):
    """Give ``count`` random arguments of :func:`cone_cells`: any angle, range, window, options."""
    for _ in range(count):
        half = float(rng.choice([0.2618, rng.uniform(1e-4, 0.6), rng.uniform(0.6, 3.14)]))
        r = float(rng.uniform(0.05, 3.0))
        echo = bool(rng.random() < 0.8)
        arc_width = float(rng.choice([0.15, 0.05]))
        near, far = (r - 0.375 * arc_width, r + 0.625 * arc_width) if echo else (r, r)
        if rng.random() < 0.05:
            near = -1.0                                     # too close: the arc only
        c0, r0 = (int(v) for v in rng.integers(0, 40, 2))
        c1, r1 = c0 + int(rng.integers(1, 41)), r0 + int(rng.integers(1, 41))
        yield (float(rng.uniform(-0.5, 4.5)), float(rng.uniform(-0.5, 4.5)),
               float(rng.uniform(-7, 7)), half, near, far, r if echo else -1.0,
               float(rng.choice([5.0, r + 1.0])), RES, side, c0, c1, r0, r1,
               bool(rng.random() < 0.1), bool(rng.random() < 0.7),
               float(rng.choice([1.0, 0.75, 0.4])), float(rng.choice([1.0, 0.6])),
               float(rng.choice([1.0, 0.5])))


def test_the_kernel_walks_exactly_the_cells_of_the_cell_by_cell_cone():
    # The kernel visits only the rows and columns that can hold the cone:
    # cells and order are those of testing every cell, observations to the last
    # bits, on random readings (any angle, range, window, options).
    side = 80
    for args in random_cones(np.random.default_rng(12), 400, side):
        cells, obs = np.empty(side * side + 1, np.intp), np.empty(side * side + 1)
        n_empty, total, end = cone_cells(*args, cells, obs)
        silent, cells, obs = cells[total:end], cells[:total], obs[:total]
        ref_cells, ref_obs, ref_empty, ref_silent = cone_cell_by_cell(*args)
        assert np.array_equal(silent, ref_silent)
        assert n_empty == ref_empty
        assert np.array_equal(cells, ref_cells)
        np.testing.assert_allclose(obs, ref_obs, rtol=1e-12, atol=1e-15)


def test_the_kernels_compiled_ahead_of_time_equal_numbas():
    # The cone and the explained arc, numba's and compiled ahead of time
    # (numba.pycc, setup.py), on the same random readings and maps: the same
    # cells, observations and counts, bit for bit. (The cone is held to a
    # reference written from SPEC §5 above.)
    module = ahead_of_time()
    side = 80
    rng = np.random.default_rng(7)
    ways = {'jit': (cone_cells, sonar.explain_arc),
            'aot': (module.sonar__cone_cells, module.sonar__explain_arc)}
    for args in random_cones(rng, 150, side):
        shown = rng.choice(np.array([-1, 0, 50, 70, 100], np.int8), side * side)
        weight = float(rng.uniform(0.0, 1.0))
        results = {}
        for how, (cone, explain) in ways.items():
            cells, obs = np.zeros(side * side + 1, np.intp), np.zeros(side * side + 1)
            counts = cone(*args, cells, obs)
            explained = explain(cells, obs, *counts, shown, sonar.OCCUPIED_VALUE, weight)
            results[how] = (tuple(counts), bool(explained), cells[:counts[2]], obs[:counts[2]])
        for how in ('aot',):
            assert results[how][:2] == results['jit'][:2], how
            for a, b in zip(results[how][2:], results['jit'][2:]):
                np.testing.assert_array_equal(a, b, err_msg=how)


def _echo(model, shown=None):
    cells, obs, n_empty = model.observations(2.0, 2.0, 0.0, 2.0, 0.5236, max_range=5.0,
                                             shown=shown)
    return cells.copy(), obs.copy(), n_empty


def test_an_arc_keeps_its_evidence_while_the_map_shows_nothing_else_in_the_cone():
    model = SonarModel(SonarParams(), RES, 100)
    cells, obs, n_empty = _echo(model)
    shown = np.full(100 * 100, -1, np.int8)
    shown[cells] = 20                                   # all of the reading's cells, free
    assert np.array_equal(_echo(model, shown)[1], obs)
    shown[cells[n_empty:]] = 90                         # its arc, occupied: nothing weakens
    assert np.array_equal(_echo(model, shown)[1], obs)


def test_an_occupied_cell_beside_the_arc_explains_the_echo_and_weakens_its_arc():
    # A surface the map holds where the echo gives its cone no evidence
    # (here at the cone's edge, beside the arc) may have sent the echo: the
    # arc's cells that are not shown occupied get half their evidence, the
    # occupied ones all of it, and emptiness is untouched.
    model = SonarModel(SonarParams(), RES, 100)
    cells, obs, n_empty = _echo(model)
    arc = cells[n_empty:]
    shown = np.full(100 * 100, -1, np.int8)
    shown[_beside_the_arc(model)] = 80
    shown[arc[0]] = 70
    _, weakened, _ = _echo(model, shown)
    assert np.array_equal(weakened[:n_empty], obs[:n_empty])
    assert weakened[n_empty] == obs[n_empty]            # arc[0], shown occupied
    assert np.allclose(weakened[n_empty + 1:], 0.5 * obs[n_empty + 1:])
    off = SonarModel(SonarParams(explained_weight=1.0), RES, 100)
    assert np.array_equal(_echo(off, shown)[1], obs)


def test_a_cell_the_reading_clears_does_not_explain_its_echo():
    # The echo says the cells before its arc are empty: an occupied one
    # there is a surface that has gone, not the one it heard.
    model = SonarModel(SonarParams(), RES, 100)
    cells, obs, n_empty = _echo(model)
    shown = np.full(100 * 100, -1, np.int8)
    shown[cells[:n_empty]] = 90
    assert np.array_equal(_echo(model, shown)[1], obs)


def _beside_the_arc(model):
    """Give a cell at the range, in the cone but beyond arc_fraction: no evidence of its own."""
    c, s = math.cos(0.24), math.sin(0.24)                # 13.75 degrees, the cone's 15
    col, row = int((2.0 + 2.0 * c) / RES), int((2.0 + 2.0 * s) / RES)
    cell = row * 100 + col
    cells, _, _ = _echo(model)
    assert cell not in cells
    return cell


def test_observe_gives_each_kind_of_reading_as_the_mapper_hands_it_to_the_rule():
    model = SonarModel(SonarParams(no_echo_range=1.5), 0.05, 120)
    args = (3.0, 3.0, 0.4)

    def cells(*a, **k):
        return set(model.observations(*args, *a, max_range=5.0, **k)[0].tolist())

    echo = set(model.observe('echo', 0.0, 0, *args, 2.0, 0.5, 0.1, 5.0, None)[0].tolist())
    assert echo == cells(2.0, 0.5)
    # No echo: cleared up to no_echo_range, not to max_range.
    none = set(model.observe('no_echo', 0.0, 0, *args, math.inf, 0.5, 0.1, 5.0, None)[0].tolist())
    assert none == cells(1.5, 0.5, echo=False) and none < cells(5.0, 0.5, echo=False)
    # Too close: the arc at min_range, no emptiness.
    close = model.observe('too_close', 0.0, 0, *args, -math.inf, 0.5, 0.1, 5.0, None)
    assert set(close[0].tolist()) == cells(0.1, 0.5, clear=False) and (close[1] > 0).all()
    assert model.clear_on_max_reading and model.marks_too_close
    assert not SonarModel(SonarParams(clear_on_max_reading=False), 0.05, 120).clear_on_max_reading
