"""Properties of every rule over random series of readings and forgetting steps."""

from __future__ import annotations

from dyngrid_ros.core.rules import CELL_RULES, make_rule
from hypothesis import given, strategies as st
import numpy as np
import pytest
from rule_cases import apply_events, LIGHT, N_CELLS, OBS, ONE, PROPERTY, random_series, VARIANTS
from rule_reference import reference


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_belief_is_finite_and_bounded(rule, data):
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(random_series(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    for event in events:
        apply_events(cells, [event])
        belief = cells.belief()
        assert belief.dtype == np.float64 and belief.shape == (N_CELLS,)
        assert np.all(np.isfinite(belief))
        assert np.all((belief >= -1.0) & (belief <= 1.0))


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_vectorised_update_equals_cells_one_at_a_time(rule, data):
    # The whole state through state_arrays(), the part that belief() does not show too
    # (votes, runs, rates): what differs there shows only in later readings.
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(random_series(), label='events')
    grid = make_rule(rule, N_CELLS, values)
    singles = [make_rule(rule, 1, values) for _ in range(N_CELLS)]
    apply_events(grid, events)
    for event in events:
        if event is None:
            for single in singles:
                single.forget()
            continue
        cells, obs = event
        for i, cell in enumerate(cells.tolist()):
            o = obs if np.ndim(obs) == 0 else float(obs[i])
            singles[cell].update(ONE, o)
    assert grid.known.tolist() == [bool(s.known[0]) for s in singles]
    expected = np.array([s.belief()[0] for s in singles])
    np.testing.assert_allclose(grid.belief(), expected, rtol=1e-9, atol=1e-12)
    for k, (array, _) in enumerate(grid.state_arrays()):
        single = np.stack([s.state_arrays()[k][0][..., 0] for s in singles], axis=-1)
        if array.dtype.kind == 'f':
            np.testing.assert_allclose(array, single, rtol=1e-9, atol=1e-12)
        else:
            assert np.array_equal(array, single)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_forgetting_alone_returns_every_cell_to_unknown(rule, data):
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(random_series(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    apply_events(cells, events)
    if not cells.forgets:
        before = [a.copy() for a, _ in cells.state_arrays()]
        cells.forget()
        assert all(np.array_equal(a, b) for (a, _), b in zip(cells.state_arrays(), before))
        return
    for _ in range(2000):
        if not cells.known.any():
            break
        cells.forget()
    assert not cells.known.any()
    for array, initial in cells.state_arrays():
        assert np.all(array == initial)
    initial_belief = make_rule(rule, N_CELLS, values).belief()
    assert np.array_equal(cells.belief(), initial_belief)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_update_reading_equals_its_two_updates(rule, data):
    # A sonar reading's emptiness cells and arc cells are disjoint: a rule may
    # apply both in one pass (majority does), with the same result.
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    fused, apart = make_rule(rule, N_CELLS, values), make_rule(rule, N_CELLS, values)
    for _ in range(data.draw(st.integers(1, 15), label='readings')):
        cells = data.draw(st.lists(st.integers(0, N_CELLS - 1), max_size=N_CELLS,
                                   unique=True), label='cells')
        split = data.draw(st.integers(0, len(cells)), label='split')
        empty = np.array(cells[:split], dtype=np.intp)
        arc = np.array(cells[split:], dtype=np.intp)
        empty_obs = -data.draw(st.sampled_from([1.0, 0.5]), label='empty obs')
        arc_obs = data.draw(st.sampled_from([1.0, 0.25]), label='arc obs')
        fused.update_reading(empty, empty_obs, arc, arc_obs)
        apart.update(empty, empty_obs)
        apart.update(arc, arc_obs)
        if data.draw(st.booleans(), label='forget'):
            fused.forget()
            apart.forget()
    assert fused.known.tolist() == apart.known.tolist()
    for (a, _), (b, _) in zip(fused.state_arrays(), apart.state_arrays()):
        np.testing.assert_array_equal(a, b)


def _published(belief: np.ndarray, known: np.ndarray) -> np.ndarray:
    """SPEC §2 by hand: -1 unknown, else round(50 (b + 1)) clipped to 0..100."""
    value = np.clip(np.array([round(50.0 * (b + 1.0)) for b in belief]), 0, 100)
    return np.where(known, value, -1).astype(np.int8)


def _history(rule, data):
    """Yield a rule with drawn parameters after each drawn event, some cells reset at times."""
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(random_series(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    for event in events:
        apply_events(cells, [event])
        if data.draw(st.integers(0, 7), label='reset') == 0:
            cells.reset(np.array([data.draw(st.integers(0, N_CELLS - 1), label='cell')]))
        yield cells


@pytest.mark.parametrize('rule', list(CELL_RULES))
@LIGHT
@given(data=st.data())
def test_published_values_are_the_belief_of_known_cells(rule, data):
    # The grid publishes the rule's published values as they are: after any
    # readings (one observation for all cells or one per cell), forgetting and
    # resets they must be SPEC §2's of belief(), and -1 exactly where unknown.
    for cells in _history(rule, data):
        known = cells.known
        assert np.array_equal(cells.published, _published(cells.belief(), known))
        assert np.array_equal(known, cells.published >= 0)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_a_cell_not_known_is_in_the_initial_state(rule, data):
    # SPEC §3: unknown is the initial state (forgetting skips unknown cells).
    for cells in _history(rule, data):
        for array, initial in cells.state_arrays():
            assert np.all(array[..., ~cells.known] == initial)


REFERENCE_RULES = ['probabilistic', 'evidence', 'fuzzy', 'histogramic', 'differential',
                   'majority']


def _gradual(rule: str) -> bool:
    # SPEC §3 scales the update by |o| for these; majority takes the sign alone, and
    # histogramic's table has no gradual reading.
    return rule not in ('histogramic',)


@pytest.mark.parametrize('rule', REFERENCE_RULES)
@PROPERTY
@given(data=st.data())
def test_every_cell_follows_the_specs_equations(rule, data):
    # One cell of the rule against the table of SPEC §3 written out in plain Python
    # (test/rule_reference.py, none of the package's code), reading by reading.
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    obs = OBS if _gradual(rule) else st.sampled_from([-1.0, 1.0])
    series = data.draw(st.lists(st.one_of(obs, st.none()), min_size=1, max_size=60),
                       label='series')
    _same_as_the_reference(rule, values, series)


@pytest.mark.parametrize('rule', REFERENCE_RULES)
def test_every_cell_follows_the_specs_equations_seeded(rule):
    # The same on seeded series (what the stock profile, without Hypothesis, runs).
    rng = np.random.default_rng(5)
    for values in VARIANTS[rule]:
        for _ in range(20):
            series = [None if rng.random() < 0.15 else
                      (float(rng.choice([-1.0, 1.0])) if rng.random() < 0.5 or not _gradual(rule)
                       else float(rng.uniform(0.01, 1.0) * rng.choice([-1.0, 1.0])))
                      for _ in range(int(rng.integers(1, 80)))]
            _same_as_the_reference(rule, values, series)


def _same_as_the_reference(rule, values, series) -> None:
    cell = make_rule(rule, 1, values)
    ref = reference(rule, values)
    for k, o in enumerate(series):
        if o is None:
            cell.forget()
            ref.forget()
        else:
            cell.update(ONE, o)
            ref.update(o)
        assert cell.belief()[0] == pytest.approx(ref.belief(), abs=1e-9), (k, series[:k + 1])
        # What the grid publishes: the same value, and unknown at the same steps. (A belief
        # within 1e-9 of a rounding edge could round apart: none is in these series.)
        assert cell.published[0] == ref.published(), (k, series[:k + 1])
