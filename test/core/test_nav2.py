"""The nav2 baseline: nav2 RangeSensorLayer's sensor model and update (nav2_sonar, rules/nav2)."""

from __future__ import annotations

import math

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.grid import ScrollingGrid
from dyngrid_ros.core.mapper import Mapper
from dyngrid_ros.core.nav2_sonar import Nav2SonarModel, sensor_model
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, make_rule, RULES
from dyngrid_ros.core.rules.nav2 import bayes_cost, to_cost, to_prob
from dyngrid_ros.core.sonar import sensor_model as sensor_model_of
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

RES = 0.05
SIDE = 100                      # a 5 m buffer, the whole of it the window
FOV = 0.5
MAX_RANGE = 5.0
LIMITS = {'field_of_view': FOV, 'min_range': 0.1, 'max_range': MAX_RANGE}


def hand_delta(phi: float, phi_v: float = 1.2) -> float:
    """Compute the source's delta(phi) by hand."""
    return 1.0 - (1.0 + math.tanh(2.0 * (phi - phi_v))) / 2.0


def hand_gamma(theta: float, max_angle: float = FOV / 2) -> float:
    """Compute the source's gamma(theta) by hand."""
    return 0.0 if abs(theta) > max_angle else 1.0 - (theta / max_angle) ** 2


def hand_bayes(cost: int, sensor: float) -> int:
    """Compute the source's update_cell on one cost by hand: Bayes, p * 254 truncated."""
    prior = cost / 254.0
    new = sensor * prior / (sensor * prior + (1.0 - sensor) * (1.0 - prior))
    return int(new * 254.0)


def touch(rule, x: float, y: float, yaw: float, r: float, *, kind: str = 'echo',
          fov: float = FOV, window: tuple[int, int, int, int] = (0, SIDE, 0, SIDE),
          side: int = SIDE) -> tuple[np.ndarray, np.ndarray]:
    """
    Apply one reading as the mapper does: nav2's sensor model, then the rule.

    Give the distinct cells touched, in their first order, and their belief now.
    """
    model = Nav2SonarModel(rule.params, RES, side)
    model.set_window(*window)
    cells, obs = model.observe(kind, 0.0, 0, x, y, yaw, r, fov, 0.1, MAX_RANGE)
    rule.update(cells, obs)
    touched = np.array(list(dict.fromkeys(cells.tolist())), dtype=np.intp)
    return touched, rule.belief()[touched]


def centre(col: int) -> float:
    """Coordinate of the centre of cell ``col`` (or row)."""
    return (col + 0.5) * RES


def cell(col: int, row: int) -> int:
    return row * SIDE + col


# -- the source's formulas ---------------------------------------------------

def test_to_cost_truncates_p_times_254_and_to_prob_divides():
    assert [int(to_cost(p)) for p in (0.0, 0.2, 0.5, 0.8, 0.9999, 1.0)] == [
        0, 50, 127, 203, 253, 254]
    assert int(to_cost(249.99 / 254)) == 249                # truncated, not rounded
    assert to_prob(127) == 0.5 and to_prob(254) == 1.0


@pytest.mark.parametrize('phi, theta, expected', [
    # r = 2, resolution 0.05: bands of 0.1 m; half angle 0.25.
    (1.0, 0.1, (1 - hand_delta(1.0) * 0.84) / 2),                        # phi < r - 2b
    (1.85, 0.0, hand_delta(1.85) * 0.5 * 0.5 ** 2 + (1 - hand_delta(1.85)) / 2),
    (2.0, 0.0, hand_delta(2.0) * 0.5 + 0.5),                              # J = 0
    (2.05, 0.05, hand_delta(2.05) * 0.96 * (1 - 0.5 * 0.25 - 0.5) + 0.5),  # J = -1/2
    (2.1, 0.0, 0.5),                                                      # phi >= r + b
    (1.0, 0.3, 0.5),                                                      # outside the cone
    (2.0, -0.26, 0.5),
])
def test_sensor_model_equals_the_sources_formulas_by_hand(phi, theta, expected):
    assert float(sensor_model(2.0, phi, theta, resolution=RES, max_angle=FOV / 2)) == \
        pytest.approx(expected, rel=1e-12)


def test_sensor_model_values_worked_out():
    # lambda = delta(1) gamma(0.1) = 0.689974 * 0.84; (1 - lambda) / 2 = 0.210211.
    assert float(sensor_model(2.0, 1.0, 0.1, resolution=RES, max_angle=0.25)) == \
        pytest.approx(0.210211, abs=1e-6)
    # On the axis at the range: 1/2 + delta(2) / 2 = 0.519583.
    assert float(sensor_model(2.0, 2.0, 0.0, resolution=RES, max_angle=0.25)) == \
        pytest.approx(0.519583, abs=1e-6)
    # The band is resolution * r wide: at r = 4 it is 0.2 m, so 3.55 m is still
    # emptiness, 3.7 m (half way up the rising band) 1/2 - 3/8 lambda.
    assert float(sensor_model(4.0, 3.55, 0.0, resolution=RES, max_angle=0.25)) == \
        pytest.approx(0.5 - 0.5 * hand_delta(3.55), rel=1e-12)
    assert float(sensor_model(4.0, 3.7, 0.0, resolution=RES, max_angle=0.25)) == \
        pytest.approx(0.5 - 0.375 * hand_delta(3.7), rel=1e-12)


def test_parameters_have_ranges_and_nav2s_defaults():
    params = RULES['nav2'].Params()
    assert params.as_dict() == {'phi': 1.2, 'inflate_cone': 1.0, 'mark_threshold': 0.8,
                                'clear_threshold': 0.2, 'clear_on_max_reading': False}
    with pytest.raises(ParamError, match=r'nav2\.inflate_cone=1\.5 is out of range'):
        make_rule('nav2', 4, {'inflate_cone': 1.5})
    with pytest.raises(ParamError, match=r'nav2\.clear_threshold=0\.9 and nav2\.mark'):
        make_rule('nav2', 4, {'clear_threshold': 0.9})
    with pytest.raises(ParamError, match=r"unknown parameter 'nav2\.phi_v'.* nav2\.phi,"):
        make_rule('nav2', 4, {'phi_v': 1.0})


def test_nav2_is_a_rule_everywhere_but_not_a_cell_rule():
    assert list(RULES)[-1] == 'nav2' and 'nav2' not in CELL_RULES
    assert "nav2 RangeSensorLayer's update, ported" in (RULES['nav2'].__doc__ or '')


def test_the_grid_gives_nav2_its_own_sensor_model_and_the_others_the_cone():
    nav2 = ScrollingGrid(RES, 3.0, 'nav2', {'phi': 2.5, 'inflate_cone': 0.4})
    model = sensor_model_of(nav2)
    assert isinstance(model, Nav2SonarModel)
    assert (model.phi, model.inflate_cone) == (2.5, 0.4)
    assert not model.clear_on_max_reading and not model.marks_too_close
    for name in CELL_RULES:
        cone = sensor_model_of(ScrollingGrid(RES, 3.0, name))
        assert not isinstance(cone, Nav2SonarModel) and cone.marks_too_close


# -- one reading --------------------------------------------------------------

def box_cells(x: float, y: float, yaw: float, r: float, fov: float = FOV) -> set[int]:
    """Cells of the bounding box of the sensor and the cone's edges at 1.2 r, by hand."""
    points = [(x, y)] + [(x + 1.2 * r * math.cos(yaw + s * fov / 2),
                          y + 1.2 * r * math.sin(yaw + s * fov / 2)) for s in (-1, 1)]
    cols = [math.floor(px / RES) for px, _ in points]
    rows = [math.floor(py / RES) for _, py in points]
    return {cell(c, r_) for c in range(max(0, min(cols)), min(SIDE - 1, max(cols)) + 1)
            for r_ in range(max(0, min(rows)), min(SIDE - 1, max(rows)) + 1)}


@pytest.mark.parametrize('x, y, yaw, r', [
    (1.02, 1.03, 0.0, 1.0), (2.51, 2.47, 0.7, 1.5), (2.5, 2.5, -2.2, 0.8),
    (4.9, 0.2, 0.3, 2.0),                    # clipped by the window's edge
    (0.3, 4.7, 1.9, 3.0),
])
def test_a_reading_updates_exactly_the_bounding_box(x, y, yaw, r):
    rule = make_rule('nav2', SIDE * SIDE)
    cells, belief = touch(rule, x, y, yaw, r)
    assert len(set(cells.tolist())) == len(cells)
    assert set(cells.tolist()) == box_cells(x, y, yaw, r)
    assert np.array_equal(np.flatnonzero(rule.known), np.sort(cells))
    assert np.array_equal(belief, rule.belief()[cells])
    # Outside the box every cost is still 127.
    rest = np.ones(SIDE * SIDE, bool)
    rest[cells] = False
    assert (rule.cost[rest] == 127).all()


def hand_sensor(r: float, phi: float, theta: float, max_angle: float) -> float:
    """Compute the source's sensor_model by hand, one cell."""
    lam = hand_delta(phi) * hand_gamma(theta, max_angle)
    b = RES * r
    if phi < r - 2 * b:
        return (1 - lam) * 0.5
    if phi < r - b:
        return lam * 0.5 * ((phi - (r - 2 * b)) / b) ** 2 + (1 - lam) * 0.5
    if phi < r + b:
        return lam * ((1 - 0.5 * ((r - phi) / b) ** 2) - 0.5) + 0.5
    return 0.5


@settings(max_examples=30, deadline=None)
@given(x=st.floats(0.5, 4.5), y=st.floats(0.5, 4.5), yaw=st.floats(-4.0, 4.0),
       r=st.floats(0.15, 3.0), fov=st.floats(0.1, 1.5), before=st.integers(0, 5))
def test_a_reading_equals_the_sources_loop_cell_by_cell(x, y, yaw, r, fov, before):
    rule = make_rule('nav2', SIDE * SIDE)
    for k in range(before):                              # some costs other than 127
        touch(rule, 2.5, 2.5, 1.3 * k, 0.4 + 0.5 * k)
    costs = rule.cost.copy()
    target = cell(math.floor((x + r * math.cos(yaw)) / RES),
                  math.floor((y + r * math.sin(yaw)) / RES))
    if 0 <= x + r * math.cos(yaw) < SIDE * RES and 0 <= y + r * math.sin(yaw) < SIDE * RES:
        costs[target] = 233
    for index in box_cells(x, y, yaw, r, fov):
        dx, dy = centre(index % SIDE) - x, centre(index // SIDE) - y
        theta = math.remainder(math.atan2(dy, dx) - yaw, 2 * math.pi)
        s = hand_sensor(r, math.sqrt(dx * dx + dy * dy), theta, fov / 2)
        costs[index] = hand_bayes(int(costs[index]), s)
    touch(rule, x, y, yaw, r, fov=fov)
    differ = np.flatnonzero(rule.cost != costs)
    # Only where float rounding differs on a truncation boundary, by one.
    assert len(differ) <= 1 and (np.abs(rule.cost[differ] - costs[differ].astype(int)) <= 1).all()


def test_a_sensor_value_of_one_half_leaves_every_cost_as_it_is():
    costs = np.arange(255).astype(np.uint8)
    assert np.array_equal(bayes_cost(costs, 0.5), costs)


def test_the_window_limits_the_box():
    rule = make_rule('nav2', SIDE * SIDE)
    window = (20, 60, 30, 70)
    cells, _ = touch(rule, 2.0, 2.5, 0.2, 3.0, window=window)
    col, row = cells % SIDE, cells // SIDE
    assert col.min() >= 20 and col.max() == 59 and row.min() >= 30 and row.max() < 70
    assert set(cells.tolist()) == {c for c in box_cells(2.0, 2.5, 0.2, 3.0)
                                   if 20 <= c % SIDE < 60 and 30 <= c // SIDE < 70}


def test_inflate_cone_keeps_only_cells_near_the_triangle():
    x, y, yaw, r = 1.025, 2.525, 0.0, 2.0
    box = box_cells(x, y, yaw, r, fov=1.0)
    sets = {}
    for inflate in (0.0, 0.5, 1.0):
        rule = make_rule('nav2', SIDE * SIDE, {'inflate_cone': inflate})
        sets[inflate] = set(touch(rule, x, y, yaw, r, fov=1.0)[0].tolist())
    assert sets[0.0] < sets[0.5] < sets[1.0] == box
    # On the axis, inside the triangle: updated even with 0; the box's corner: not.
    assert cell(40, 50) in sets[0.0] and cell(20, 50) in sets[0.0]
    corner = cell(math.floor(x / RES) + 1, math.floor((y + 2.4 * math.sin(0.5)) / RES) - 1)
    assert corner in box and corner not in sets[0.0]


def test_the_target_cell_is_set_to_233_then_updated():
    rule = make_rule('nav2', SIDE * SIDE)
    # The sensor at the centre of cell (20, 50), the echo at the centre of cell (40, 50).
    touch(rule, centre(20), centre(50), 0.0, 1.0)
    s = 0.5 + 0.5 * hand_delta(1.0)                       # phi = r, theta = 0: J = 0
    assert hand_bayes(233, s) == 249                      # 249.87, truncated
    assert rule.cost[cell(40, 50)] == 249
    # Its neighbour on the axis is only Bayes from 127 (no 233 first).
    s_next = float(sensor_model(1.0, 1.05, 0.0, resolution=RES, max_angle=FOV / 2))
    assert rule.cost[cell(41, 50)] == hand_bayes(127, s_next) == int(254 * s_next)
    # The target is set to 233 first whatever it held: a second echo gives 249 again.
    touch(rule, centre(20), centre(50), 0.0, 1.0)
    assert rule.cost[cell(40, 50)] == 249


def test_the_8_bit_bayes_truncates_and_never_clamps():
    rule = make_rule('nav2', SIDE * SIDE)
    near = cell(30, 50)                               # 0.5 m on the axis of a 2 m echo
    s = (1.0 - hand_delta(0.5)) / 2.0                 # 0.028662
    costs = []
    for _ in range(3):
        touch(rule, centre(20), centre(50), 0.0, 2.0)
        costs.append(int(rule.cost[near]))
    assert costs[0] == hand_bayes(127, s) == 7        # 7.28
    assert costs[1] == hand_bayes(7, s) == 0          # no clamp: straight to 0
    assert costs[2] == 0


def test_repeated_echoes_stop_at_253_and_a_cleared_cell_never_comes_back():
    rule = make_rule('nav2', SIDE * SIDE)
    x, y = centre(20), centre(50)
    for _ in range(60):
        touch(rule, x, y, 0.0, 1.0)
    # The surface band saturates at 253: sensor_model < 1, so p stays below 1.
    assert rule.cost.max() == 253 and (rule.cost == 253).sum() >= 5
    assert rule.cost[cell(40, 51)] == 253 and rule.cost[cell(40, 50)] == 249  # the target
    # Lethal (published 100) there; the cells before the arc free (0).
    belief = rule.belief()
    assert belief[cell(40, 51)] == 1.0 and belief[cell(30, 50)] == -1.0
    # A cell cleared to 0 stays 0 under any echo that is not its own target:
    # here 0.5 m on the old axis, then echoes at 0.5 m with the cell 0.1 rad off
    # the new axis, on the arc (sensor 0.90), the target the cell above it.
    cleared = cell(30, 50)
    assert rule.cost[cleared] == 0
    for _ in range(60):
        touch(rule, x, y, 0.1, 0.5)
    assert rule.cost[cleared] == 0
    assert rule.belief()[cell(30, 51)] == 1.0


def test_a_far_lethal_cell_holds_for_tens_of_readings_that_see_through_it():
    rule = make_rule('nav2', SIDE * SIDE)
    x, y = centre(10), centre(50)
    far = cell(60, 50)                                   # 2.5 m on the axis
    touch(rule, x, y, 0.0, 2.5)
    assert rule.cost[far] == hand_bayes(233, 0.5 + 0.5 * hand_delta(2.5)) == 233
    see_through = 0
    while rule.belief()[far] == 1.0:
        touch(rule, x, y, 0.0, 4.0)       # the cell 2.5 m into a 4 m cone
        see_through += 1
    # One cost step (truncation) per reading, and a little more: 233 -> 203.
    assert 25 <= see_through <= 30
    assert rule.belief()[cell(20, 50)] == -1.0           # 0.5 m: free long since


def test_a_cost_of_254_never_lets_go():
    # Only where delta rounds to 1 (phi 8 m beyond the cell) and on a cell
    # centre exactly on the axis at the range is the sensor value 1: p = 1.
    rule = make_rule('nav2', SIDE * SIDE, {'phi': 20.0})
    x, y = centre(20), centre(50)
    touch(rule, x, y, 0.0, 1.0)
    assert rule.cost[cell(40, 50)] == 254
    for k in range(40):
        # Emptiness readings through it, off the axis (sensor in (0, 1)).
        touch(rule, x, y, 0.02 + 0.001 * k, 2.0)
    assert rule.cost[cell(40, 50)] == 254


def test_no_echo_is_dropped_unless_clear_on_max_reading():
    # The mapper drops what the model says it does not take (a mapper test counts them).
    assert not Nav2SonarModel(make_rule('nav2', 4).params, RES, SIDE).clear_on_max_reading
    clearing = make_rule('nav2', SIDE * SIDE, {'clear_on_max_reading': True})
    assert Nav2SonarModel(clearing.params, RES, SIDE).clear_on_max_reading
    cells, belief = touch(clearing, 0.5, 2.5, 0.0, math.inf, kind='no_echo')
    # Sensor 0 in the whole box of a cone at max_range (outside the cone too), target included.
    assert set(cells.tolist()) == box_cells(0.5, 2.5, 0.0, MAX_RANGE)
    assert (clearing.cost[cells] == 0).all() and (belief == -1.0).all()


# -- through the mapper -------------------------------------------------------

def nav2_mapper(**params) -> Mapper:
    values = {'rule': 'nav2', 'size': 6.0} | {f'nav2.{k}': v for k, v in params.items()}
    return Mapper(MapperConfig.from_parameters(values))


def test_the_mapper_counts_no_echo_and_too_close_as_dropped():
    mapper = nav2_mapper()
    mapper.add_odometry(0.0, 0.0, 0.0, 0.0)
    assert mapper.add_range(0.0, 3, MAX_RANGE, **LIMITS) == 'clear_off'
    assert mapper.add_range(0.0, 3, math.inf, **LIMITS) == 'clear_off'
    assert mapper.add_range(0.0, 3, -math.inf, **LIMITS) == 'below_min'
    assert mapper.add_range(0.0, 3, 0.05, **LIMITS) == 'below_min'
    assert (mapper.occupancy().data == -1).all() and mapper.applied == 0
    clearing = nav2_mapper(clear_on_max_reading=True)
    clearing.add_odometry(0.0, 0.0, 0.0, 0.0)
    assert clearing.add_range(0.0, 3, math.inf, **LIMITS) == 'no_echo'
    data = clearing.occupancy().data
    assert set(np.unique(data).tolist()) == {-1, 0}


def expected_data(mapper: Mapper) -> np.ndarray:
    """Recompute the published values from the costs: -1 unknown, 100 / 0 / 50."""
    grid = mapper.grid
    cost = grid.view(mapper.rule.cost).ravel()
    known = grid.known()
    values = np.where(cost > 203, 100, np.where(cost < 50, 0, 50))
    return np.where(known, values, -1).astype(np.int8)


def test_replay_of_a_corridor_drive_through_the_mapper():
    # Walls at y = +-1.05 m; the robot drives 4 m along x, sonars 0 and 7 look at them.
    mapper = nav2_mapper()
    stamp, shifts = 0.0, 0
    for k in range(200):
        x = 0.02 * k
        mapper.add_odometry(stamp, x, 0.0, 0.0)
        for sensor, wall in ((0, 1.05), (7, -1.05)):
            offset = abs(wall) - abs([0.136, -0.136][sensor // 7])
            assert mapper.add_range(stamp, sensor, offset, **LIMITS) == 'echo'
        if k % 5 == 0:
            data = mapper.occupancy(stamp).data
            assert np.array_equal(data, expected_data(mapper))
        stamp += 0.1
    shifts = mapper.grid.origin_col
    assert shifts > 0
    grid = mapper.occupancy()
    data = grid.data.reshape(grid.height, grid.width)
    assert set(np.unique(data).tolist()) <= {-1, 0, 50, 100}

    def value(px: float, py: float) -> int:
        col = math.floor((px - grid.origin_x) / grid.resolution)
        row = math.floor((py - grid.origin_y) / grid.resolution)
        return int(data[row, col])

    # Both walls lethal along the path, the corridor between them free.
    xs = np.arange(1.0, 3.5, 0.25)
    assert all(value(px, 1.075) == 100 for px in xs)
    assert all(value(px, -1.075) == 100 for px in xs)
    assert all(value(px, 0.5) == 0 and value(px, -0.5) == 0 for px in xs)
    # Every cell outside the window's buffer part is still initial.
    inside = np.zeros((mapper.grid.side, mapper.grid.side), bool)
    c0, c1, r0, r1 = mapper.grid.window
    inside[r0:r1, c0:c1] = True
    for array, initial in mapper.rule.state_arrays():
        assert (array.reshape(mapper.grid.side, -1)[~inside] == initial).all()
    mapper.clear()
    assert (mapper.occupancy().data == -1).all()
    assert (mapper.rule.cost == 127).all() and not mapper.rule.known.any()


@given(moves=st.lists(st.tuples(st.integers(-5, 5), st.integers(-5, 5),
                                st.floats(-math.pi, math.pi), st.floats(0.2, 2.5)),
                      min_size=1, max_size=10))
@settings(max_examples=25, deadline=None)
def test_scrolling_a_buffered_window_equals_copying_it_at_every_shift(moves):
    buffered = ScrollingGrid(RES, 3.0, 'nav2', margin=3)
    plain = ScrollingGrid(RES, 3.0, 'nav2', margin=0)
    for dc, dr, yaw, r in moves:
        for grid in (buffered, plain):
            grid.shift(dc, dr)
            bx, by = grid.buffer_origin
            x, y = 0.7123 - bx, 1.9137 - by             # the sensor in buffer coordinates
            touch(grid.rule, x, y, yaw, r, side=grid.side, window=grid.window)
        assert np.array_equal(buffered.occupancy_data(), plain.occupancy_data())
        assert buffered.origin == plain.origin


def test_compare_has_a_nav2_row_with_all(tmp_path_factory):
    from dyngrid_ros.tools.compare import compare, parse_rules
    from scene_bags import scene_bag

    assert parse_rules('all')[-1] == 'nav2' and parse_rules('nav2') == ['nav2']
    results = compare(scene_bag(tmp_path_factory, 'static'), ['nav2'])
    m = results['nav2']
    assert m.frames > 0 and m.cells_evaluated > 0
    assert m.occupied_precision >= 2 * m.occupied_fraction and m.occupied_recall > 0


def test_mapper_help_names_the_baseline():
    from dyngrid_ros.nodes.mapper import usage

    text = usage()
    assert "nav2 = nav2 RangeSensorLayer's model, ported (a baseline)" in text
    for name in ('nav2.phi', 'nav2.inflate_cone', 'nav2.mark_threshold',
                 'nav2.clear_threshold', 'nav2.clear_on_max_reading'):
        assert f'  {name} = ' in text
