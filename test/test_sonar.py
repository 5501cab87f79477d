"""The sonar cone model against a brute-force cone (SPEC §5)."""

from __future__ import annotations

import math

from dyngrid_ros.params import ParamError
from dyngrid_ros.sonar import SonarModel, SonarParams, SUBCELL
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

RES = 0.05
N = 120          # a 6 m window: long readings leave it, short ones do not


def brute_force(model: SonarModel, x: float, y: float, yaw: float, r: float, fov: float,
                echo: bool = True) -> tuple[set[int], set[int], set[int]]:
    """
    Compute the cone cell by cell from the definition, at the template's sensor position.

    :returns: (empty, arc, ambiguous): cells within 1e-9 of a boundary are ambiguous.

    """
    sx, sy = model.sensor_cell_position(x, y)
    w2 = model.arc_width / 2
    near, far = (r - w2, r + w2) if echo else (r, r)
    col, row = np.meshgrid(np.arange(N), np.arange(N))
    cx, cy = (col + 0.5) * RES - sx, (row + 0.5) * RES - sy
    d = np.hypot(cx, cy)
    off = np.abs((np.arctan2(cy, cx) - yaw + math.pi) % (2 * math.pi) - math.pi)
    a = fov / 2
    flat = (row * N + col).ravel()
    in_cone = (off <= a).ravel()
    d = d.ravel()
    empty = in_cone & (d < near)
    arc = in_cone & (d >= near) & (d <= far) if echo else np.zeros_like(empty)
    eps = 1e-9
    ambiguous = (np.abs(off.ravel() - a) < eps) | (np.abs(d - near) < eps) | (
        np.abs(d - far) < eps)
    return set(flat[empty]), set(flat[arc]), set(flat[ambiguous & (d <= far + eps)])


def axis_cell(x: float, y: float, yaw: float, r: float) -> int:
    c = math.floor((x + r * math.cos(yaw)) / RES)
    w = math.floor((y + r * math.sin(yaw)) / RES)
    return w * N + c if 0 <= c < N and 0 <= w < N else -1


poses = st.tuples(st.floats(-0.5, N * RES + 0.5), st.floats(-0.5, N * RES + 0.5),
                  st.floats(-4 * math.pi, 4 * math.pi))


@settings(max_examples=300, deadline=None)
@given(pose=poses, r=st.floats(0.05, 7.0), fov=st.floats(1e-4, 2 * math.pi - 1e-3),
       profile=st.sampled_from(['uniform', 'tapered']), echo=st.booleans())
def test_touched_cells_are_the_cone_inside_the_grid_once(pose, r, fov, profile, echo):
    x, y, yaw = pose
    model = SonarModel(SonarParams(evidence_profile=profile), RES, N)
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


@given(x=st.floats(0, 6), y=st.floats(0, 6))
def test_sensor_position_is_rounded_less_than_a_sub_cell(x, y):
    model = SonarModel(None, RES, N)
    sx, sy = model.sensor_cell_position(x, y)
    assert abs(sx - x) <= RES / (2 * SUBCELL) + 1e-12
    assert abs(sy - y) <= RES / (2 * SUBCELL) + 1e-12


def test_arc_is_a_band_of_arc_width_around_the_range():
    model = SonarModel(SonarParams(arc_width=0.2), RES, N)
    fp = model.footprint(3.0, 3.0, 0.0, 2.0, math.radians(30), max_range=5.0)
    sx, sy = model.sensor_cell_position(3.0, 3.0)
    for cells, lo, hi in ((fp.arc, 1.9, 2.1), (fp.empty, 0.0, 1.9)):
        cx = (cells % N + 0.5) * RES - sx
        cy = (cells // N + 0.5) * RES - sy
        d = np.hypot(cx, cy)
        assert d.min() >= lo - 1e-9 and d.max() <= hi + 1e-9
    assert len(fp.arc) > 3 * 2.0 * math.radians(30) / RES      # about 4 cells deep


def test_auto_arc_width_is_resolution_but_at_least_5_cm():
    assert SonarModel(None, 0.05, 10).arc_width == 0.05
    assert SonarModel(None, 0.02, 10).arc_width == 0.05
    assert SonarModel(None, 0.1, 10).arc_width == 0.1
    assert SonarModel(SonarParams(arc_width=0.3), 0.05, 10).arc_width == 0.3


def test_too_close_gives_only_the_arc():
    model = SonarModel(None, RES, N)
    fp = model.footprint(3.0, 3.0, 1.0, 0.1, 0.5, max_range=5.0, clear=False)
    assert len(fp.empty) == 0 and len(fp.arc) >= 1


def test_tapered_evidence_falls_off_from_the_axis_and_with_range():
    model = SonarModel(SonarParams(evidence_profile='tapered'), RES, N)
    fp = model.footprint(3.0, 3.0, 0.0, 2.5, math.radians(30), max_range=5.0)
    sx, sy = model.sensor_cell_position(3.0, 3.0)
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
    model = SonarModel(SonarParams(beam='axis'), RES, N)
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
    cone = SonarModel(None, RES, N).footprint(3.0, 3.0, 0.5, 2.5, 0.5, max_range=5.0)
    axis_model = SonarModel(SonarParams(beam='axis'), RES, N)
    axis = axis_model.footprint(3.0, 3.0, 0.5, 2.5, 0.5, max_range=5.0)
    assert 2.5 / RES <= len(axis.empty) + len(axis.arc) < 2 * 2.5 / RES * math.sqrt(2)
    assert len(cone.empty) > 5 * len(axis.empty)


def test_sensor_far_outside_the_grid_touches_nothing():
    fp = SonarModel(None, RES, N).footprint(-50.0, 3.0, 0.0, 2.0, 0.5, max_range=5.0)
    assert len(fp.empty) == 0 and len(fp.arc) == 0


@pytest.mark.parametrize('name, value', [('beam', 'fan'), ('evidence_profile', 'gaussian'),
                                         ('arc_width', -0.1), ('field_of_view', 7.0)])
def test_bad_sonar_parameters_are_refused_by_name(name, value):
    with pytest.raises(ParamError, match=f'sonar.{name}'):
        SonarParams(**{name: value})


@pytest.mark.parametrize('beam', ['cone', 'axis'])
@pytest.mark.parametrize('echo', [True, False])
def test_a_range_far_beyond_the_grid_is_cut_at_the_grid(beam, echo):
    model = SonarModel(SonarParams(beam=beam), RES, N)
    huge = model.footprint(3.0, 3.0, 0.2, 1e6, 0.5, max_range=2e6, echo=echo)
    small = model.footprint(3.0, 3.0, 0.2, 20.0, 0.5, max_range=2e6, echo=echo)
    assert np.array_equal(np.sort(huge.empty), np.sort(small.empty))
    assert len(huge.arc) == len(small.arc) == 0
    assert len(huge.empty) > 0
