"""Test series, latencies (TSO/TSH) and robustness of SPEC §4."""

from __future__ import annotations

from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES
from dyngrid_ros.evaluation.dynamics import (analyse, Change, find_changes, parse_series,
                                             robustness, robustness_table, run_series, series_text,
                                             SeriesError, THETA, ticks, Token)
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

FAST = settings(max_examples=50, deadline=None)


# -- series ---------------------------------------------------------------------

@pytest.mark.parametrize('text,tokens', [
    ('-10 +40', [('-', 10), ('+', 40)]),
    ('+3,f2, -1', [('+', 3), ('f', 2), ('-', 1)]),
    ('  F7\t+1\n', [('f', 7), ('+', 1)]),
    ('+007', [('+', 7)]),
])
def test_series_tokens(text, tokens):
    parsed = parse_series(text)
    assert [(t.kind, t.count) for t in parsed] == tokens
    assert parse_series(series_text(parsed)) == parsed
    assert parse_series(text.replace(',', ' ').split()) == parsed


def test_ticks_expand_the_tokens():
    assert ticks('-2 +1 f2 -1').tolist() == [-1, -1, 1, 0, 0, -1]
    assert ticks([Token('+', 2)]).tolist() == [1, 1]
    assert len(ticks('-10 +40')) == 50


@pytest.mark.parametrize('text,bad,position', [
    ('+3 x4', "'x4'", 'token 2 of 2'),
    ('+0', "'+0'", 'token 1 of 1'),
    ('-10 +40 +', "'+'", 'token 3 of 3'),
    ('10', "'10'", 'token 1 of 1'),
    ('+1.5 -2', "'+1.5'", 'token 1 of 2'),
    ('++3', "'++3'", 'token 1 of 1'),
    ('-3a', "'-3a'", 'token 1 of 1'),
    ('f-2', "'f-2'", 'token 1 of 1'),
])
def test_bad_tokens_are_named(text, bad, position):
    with pytest.raises(SeriesError) as caught:
        parse_series(text)
    message = str(caught.value)
    assert bad in message and position in message
    assert '+N' in message and 'fN' in message
    assert isinstance(caught.value, ParamError) and '\n' not in message


@pytest.mark.parametrize('text', ['', '   ', ','])
def test_empty_series_is_refused(text):
    with pytest.raises(SeriesError, match='empty'):
        parse_series(text)


# -- latency definition on hand-made beliefs ------------------------------------------

def _changes(series: str, belief: list[float], theta: float = THETA) -> list[tuple]:
    return [(c.tick, c.to, c.latency)
            for c in find_changes(ticks(series), np.array(belief), theta)]


def test_first_run_is_a_change_from_unknown():
    assert _changes('+3', [0.5, 0.94, 0.95]) == [(0, 'occupied', 3)]
    assert _changes('-2', [-0.96, -0.99]) == [(0, 'empty', 1)]


def test_latency_never_when_the_threshold_is_not_reached_before_the_next_change():
    # The hole is shown only after the next change: it does not count for the first.
    assert _changes('+2 -2', [0.5, 0.9, 0.99, 0.99]) == [
        (0, 'occupied', None), (2, 'empty', None)]
    assert _changes('-3', [-0.1, -0.5, -0.94]) == [(0, 'empty', None)]


def test_forgetting_steps_neither_end_a_run_nor_count_as_readings():
    # Reached on the first reading after three forgetting steps: 3 readings.
    assert _changes('+2 f3 +2', [0.1, 0.5, 0.5, 0.5, 0.5, 0.96, 0.97]) == [
        (0, 'occupied', 3)]
    # Same sign after forgetting: still one change.
    assert _changes('-1 f4 -1', [-0.3, -0.2, -0.1, 0, 0, -0.3]) == [(0, 'empty', None)]
    # A change after forgetting starts at its first reading.
    assert _changes('+1 f2 -2', [0.99, 0.5, 0.2, -0.5, -0.96]) == [
        (0, 'occupied', 1), (3, 'empty', 2)]


def test_a_forgetting_step_can_show_the_change():
    # The belief crosses during forgetting: the readings so far are the latency.
    assert _changes('-2 f2 -5', [-0.5, -0.9, -0.96, -0.97, -1, -1, -1, -1, -1]) == [
        (0, 'empty', 2)]


def test_only_forgetting_has_no_changes():
    assert find_changes(ticks('f5'), np.zeros(5)) == []


def test_theta_is_reached_at_equality_and_validated():
    assert _changes('+2', [0.5, 0.5], theta=0.5) == [(0, 'occupied', 1)]
    for theta in (0, -0.5, 1.5, float('nan')):
        with pytest.raises(ParamError, match='theta'):
            find_changes(ticks('+1'), np.zeros(1), theta)


def test_lengths_must_match():
    with pytest.raises(ValueError, match='3 ticks but 2 beliefs'):
        find_changes(ticks('+3'), np.zeros(2))


# -- running rules ----------------------------------------------------------------

def test_run_series_gives_the_belief_after_every_tick():
    # Differential by hand (speed 0.4, seq_length 3, forgetting 0.98): e += o sat seq
    # speed, seq = 1/3, 2/3, then 1 within a run; forgetting steps multiply e.
    expected = [0.4 / 3, 0.36444, 0.61867, 0.77120,             # +4
                0.75578, 0.74066, 0.72585,                      # f3: e * 0.98
                0.72585 - 1.72585 * 0.4 / 3,                    # -1: sat = |-1 - e|
                0.09687]
    assert run_series('differential', '+4 f3 -2') == pytest.approx(expected, abs=1e-4)


def test_analyse_with_forgetting_in_a_real_rule():
    # Majority: ten forgetting steps empty the memory, the cell is unknown, and the
    # readings of the same sign that follow are still the same run.
    result = analyse('majority', '+10 f10 +10')
    assert [(c.tick, c.to) for c in result.changes] == [(0, 'occupied')]
    assert result.changes[0].latency == 8
    assert result.belief[19] == 0.0
    result = analyse('majority', '+3 f10 +10')
    # 3 readings, then forgetting wipes them: 8 more readings of the run needed.
    assert result.changes[0].latency == 3 + 8


def test_result_json_shape():
    result = analyse('probabilistic', '-10 +40')
    js = result.as_json()
    assert list(js) == ['rule', 'params', 'theta', 'belief', 'changes']
    assert js['params'] == {'p_occ': 0.7, 'p_free': 0.3, 'delta': 1e-7, 'decay': 1.0}
    assert len(js['belief']) == 50 and all(isinstance(b, float) for b in js['belief'])
    assert js['changes'] == [{'tick': 0, 'to': 'empty', 'latency': 5},
                             {'tick': 10, 'to': 'occupied', 'latency': 15}]
    assert result.tso == [15] and result.tsh == [5]
    assert Change(3, 'occupied', None).kind == 'TSO'


def test_analyse_validates_its_inputs():
    with pytest.raises(ParamError, match='majority.memory'):
        analyse('majority', '+1', {'memory': 0})
    with pytest.raises(ParamError, match='rule='):
        analyse('nope', '+1')
    with pytest.raises(SeriesError):
        analyse('majority', '+1 *2')


_SERIES = st.lists(st.tuples(st.sampled_from('+-f'), st.integers(1, 25)), min_size=1,
                   max_size=8).map(lambda ts: [Token(k, n) for k, n in ts])


@pytest.mark.parametrize('rule', list(CELL_RULES))
@FAST
@given(tokens=_SERIES, low=st.floats(0.05, 0.9), high=st.floats(0.05, 1.0))
def test_latencies_fit_the_runs_and_grow_with_theta(rule, tokens, low, high):
    low, high = min(low, high), max(low, high)
    steps = ticks(tokens)
    belief = run_series(rule, steps)
    loose, strict = find_changes(steps, belief, low), find_changes(steps, belief, high)
    signs = [s for s in steps.tolist() if s]
    runs = 1 + sum(a != b for a, b in zip(signs, signs[1:])) if signs else 0
    assert len(loose) == len(strict) == runs
    ends = [c.tick for c in loose[1:]] + [len(steps)]
    for a, b, end in zip(loose, strict, ends):
        assert (a.tick, a.to) == (b.tick, b.to)
        assert steps[a.tick] == (1 if a.to == 'occupied' else -1)
        readings = int(np.count_nonzero(steps[a.tick:end]))
        for change in (a, b):
            assert change.latency is None or 1 <= change.latency <= readings
        if b.latency is not None:
            assert a.latency is not None and a.latency <= b.latency


# -- robustness -------------------------------------------------------------------

@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_robustness_is_a_fraction_and_reproducible(rule):
    table = robustness_table(rule, readings=1500)
    assert set(table) == {(t, p) for t in ('empty', 'occupied') for p in (0.1, 0.2)}
    assert all(0.0 <= v <= 1.0 for v in table.values())
    assert robustness_table(rule, readings=1500) == table
    assert robustness(rule, p_err=0.2, truth='occupied', readings=1500) == table[
        ('occupied', 0.2)]


@pytest.mark.parametrize('rule', ['majority', 'histogramic', 'probabilistic', 'evidence'])
@pytest.mark.parametrize('truth', ['empty', 'occupied'])
def test_more_errors_are_not_more_robust(rule, truth):
    for theta in (0.3, 0.6, THETA):
        values = [robustness(rule, p_err=p, truth=truth, theta=theta, readings=2000)
                  for p in (0.0, 0.1, 0.2, 0.35, 0.5)]
        assert values == sorted(values)
        if rule != 'histogramic':     # (its unknown state is belief -1: a transient)
            assert values[0] == 0.0


def test_robustness_sees_false_certainty():
    # Every reading wrong: after the latency, the belief sits on the wrong side.
    for rule in ('majority', 'differential', 'histogramic'):
        assert robustness(rule, p_err=1.0, truth='empty', readings=2000) > 0.99
    # Histogramic's 3:1 weights are fooled by 20 % errors on an empty cell; majority not.
    assert robustness('histogramic', p_err=0.2, truth='empty') > 0.0
    assert robustness('majority', p_err=0.2, truth='empty') == 0.0
    # A looser threshold is fooled at least as often.
    assert (robustness('majority', p_err=0.2, theta=0.3)
            >= robustness('majority', p_err=0.2, theta=0.9))


def test_robustness_validates_its_inputs():
    with pytest.raises(ParamError, match='p_err'):
        robustness('majority', p_err=1.5)
    with pytest.raises(ParamError, match='truth'):
        robustness('majority', p_err=0.1, truth='maybe')
    with pytest.raises(ParamError, match='readings'):
        robustness_table('majority', readings=0)
    with pytest.raises(ParamError, match='theta'):
        robustness_table('majority', theta=0.0)
