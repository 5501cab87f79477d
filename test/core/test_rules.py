"""The update rules of SPEC §3 (and markov, beyond the paper), the facts of SPEC §4 they reproduce."""

from __future__ import annotations

from contextlib import contextmanager
import importlib
import math
import os
import pathlib
import subprocess
import sys
import types

from dyngrid_ros.core import kernels
from dyngrid_ros.core.kernels import cache_dir
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, make_rule, Rule, rule_class, RULES, warm_up
from dyngrid_ros.core.rules.fuzzy import UNIONS
from dyngrid_ros.evaluation.dynamics import analyse, run_series, THETA
from hypothesis import given, HealthCheck, settings, strategies as st
from numba.core.registry import CPUDispatcher as Dispatcher
import numpy as np
import pytest

FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: SPEC §3: every rule's parameters and their defaults, in order.
DEFAULTS = {
    'probabilistic': {'p_occ': 0.7, 'p_free': 0.3, 'delta': 1e-7, 'decay': 1.0},
    'evidence': {'m_occ': 0.7, 'm_emp': 0.7, 'delta': 1e-7, 'decay': 1.0},
    'fuzzy': {'k_occ': 0.7, 'k_emp': 0.7, 'union': 'algebraic_sum', 'weight': 0.3,
              'decay': 1.0},
    'histogramic': {'cv_max': 15, 'increment': 3, 'decrement': 1, 'decay': 1.0},
    'differential': {'speed': 0.4, 'seq_length': 3, 'forgetting': 0.98},
    'majority': {'memory': 10, 'noise_th': 2, 'saturation_th': 8},
    'markov': {'p_occ': 0.7, 'p_free': 0.3, 'delta': 1e-7, 'transition': 0.05,
               'adaptive': False, 'prior_steps': 20.0, 'state_threshold': 0.5},
}

#: Parameter sets the properties run over: defaults, extremes, every union, decays.
VARIANTS = {
    'probabilistic': [{}, {'p_occ': 0.999999, 'p_free': 1e-6}, {'delta': 0.2},
                      {'decay': 0.5}, {'p_occ': 0.55, 'p_free': 0.45, 'decay': 0.9}],
    'evidence': [{}, {'m_occ': 0.999999, 'm_emp': 0.01}, {'delta': 0.3}, {'decay': 0.5},
                 {'decay': 0.9, 'm_occ': 0.3}],
    'fuzzy': [{'union': u} for u in UNIONS]
    + [{'union': u, 'decay': 0.6} for u in UNIONS]
    + [{'union': 'weighted_average', 'weight': 1.0, 'k_occ': 1.0, 'k_emp': 0.2}],
    'histogramic': [{}, {'cv_max': 1}, {'increment': 20, 'decrement': 7},
                    {'decay': 0.5}, {'decay': 0.99, 'cv_max': 40}],
    'differential': [{}, {'speed': 1.0, 'seq_length': 1}, {'seq_length': 10, 'speed': 0.05},
                     {'forgetting': 0.5}, {'forgetting': 1.0}],
    'majority': [{}, {'memory': 1, 'noise_th': 0, 'saturation_th': 1},
                 {'memory': 25, 'noise_th': 10, 'saturation_th': 11}],
    'markov': [{}, {'transition': 0.0}, {'p_occ': 0.999999, 'p_free': 1e-6},
               {'delta': 0.2, 'transition': 0.3}, {'p_occ': 0.55, 'p_free': 0.45,
                                                   'transition': 0.005},
               {'adaptive': True}, {'adaptive': True, 'prior_steps': 5.0, 'transition': 0.2,
                                    'state_threshold': 0.2}],
}

PROPERTY = settings(max_examples=80, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
#: Fewer examples, for the two properties added with the kernels (the suite keeps its time).
LIGHT = settings(PROPERTY, max_examples=40)


def test_registry_has_the_rules_in_the_papers_order_then_markov():
    assert list(CELL_RULES) == list(DEFAULTS) and list(RULES) == [*DEFAULTS, 'nav2']
    for name, cls in RULES.items():
        assert issubclass(cls, Rule) and cls.name == name
        assert rule_class(name) is cls
    with pytest.raises(ParamError, match=r"rule='sixth'.*majority"):
        rule_class('sixth')


# -- the facts of SPEC §4 -----------------------------------------------------

def test_probabilistic_shows_the_obstacle_of_figure_2_in_15_readings():
    result = analyse('probabilistic', '-10 +40', {'p_occ': 0.7, 'p_free': 0.3})
    occupied = [c for c in result.changes if c.to == 'occupied']
    assert [(c.tick, c.latency) for c in occupied] == [(10, 15)]
    # Tick 10 to 25 in the paper: the belief crosses theta on the 15th surface reading.
    assert result.belief[23] < THETA <= result.belief[24]


@pytest.mark.parametrize('series', ['+20 -20', '+20 -20 +20 -20', '-5 +20 -30 +10'])
def test_histogramic_takes_three_times_as_long_to_show_a_hole(series):
    result = analyse('histogramic', series)
    tso = [t for t in result.tso if t is not None]
    tsh = [t for t in result.tsh[1 if series.startswith('-') else 0:] if t is not None]
    assert tso and tsh
    assert all(h == 3 * o for o in tso for h in tsh)


def test_histogramic_ratio_follows_its_increments():
    result = analyse('histogramic', '+30 -60', {'cv_max': 20, 'increment': 5, 'decrement': 2})
    assert result.tso == [4] and result.tsh == [10]     # ceil(20/5), ceil(20/2)


@pytest.mark.parametrize('union', ['algebraic_sum', 'bounded_sum'])
def test_fuzzy_non_idempotent_union_blocks(union):
    rule = make_rule('fuzzy', 1, {'union': union})
    one = np.array([0])
    for obs in [-1.0] * 10 + [1.0] * 40:
        rule.update(one, obs)
    assert rule.mu_empty[0] > 0.999 and rule.mu_occupied[0] > 0.999
    blocked = rule.belief()[0]
    for obs in [1.0] * 50 + [-1.0] * 50:
        rule.update(one, obs)
        assert abs(rule.belief()[0] - blocked) < 1e-4
    assert abs(blocked) < 1e-3
    # In the dynamics lab: the obstacle after ten hole readings never shows.
    assert analyse('fuzzy', '-10 +40', {'union': union}).tso == [None]


def test_fuzzy_weighted_average_follows_the_change_without_blocking():
    belief = run_series('fuzzy', '-10 +40', {'union': 'weighted_average'})
    assert belief[9] < -0.6 and belief[-1] > 0.69


def _final(rule: str, params: dict, obs: list[float]) -> float:
    cell = make_rule(rule, 1, params)
    for o in obs:
        cell.update(np.array([0]), o)
    return float(cell.belief()[0])


_OBS = st.one_of(st.sampled_from([-1.0, 1.0]),
                 st.floats(-1.0, 1.0, allow_nan=False).filter(lambda o: abs(o) > 1e-3))


@pytest.mark.parametrize('rule,params,longest,tol', [
    ('probabilistic', {}, 18, 1e-9),       # 18 * logit(0.7) < logit(1 - 1e-7): no clamp
    ('evidence', {}, 12, 1e-5),            # 0.3 ** 12 > 1e-7; the delta floor moves a bit
    ('fuzzy', {'union': 'algebraic_sum'}, 40, 1e-9),
    ('fuzzy', {'union': 'bounded_sum'}, 40, 1e-9),
    ('fuzzy', {'union': 'max'}, 40, 1e-12),
])
@FAST
@given(data=st.data())
def test_associative_rules_are_order_insensitive(rule, params, longest, tol, data):
    obs = data.draw(st.lists(_OBS, min_size=1, max_size=longest))
    forward = _final(rule, params, obs)
    backward = _final(rule, params, obs[::-1])
    shuffled = _final(rule, params, data.draw(st.permutations(obs)))
    assert forward == pytest.approx(backward, abs=tol)
    assert forward == pytest.approx(shuffled, abs=tol)


@pytest.mark.parametrize('rule', ['probabilistic', 'evidence', 'fuzzy'])
def test_papers_sequences_a_and_b_end_alike_for_associative_rules(rule):
    # Paper §4: sequence A (occupied then free) and its reverse B; short enough for no clamp.
    a = [1.0] * 6 + [-1.0] * 6
    assert _final(rule, {}, a) == pytest.approx(_final(rule, {}, a[::-1]), abs=1e-5)


@pytest.mark.parametrize('rule', ['differential', 'majority'])
def test_dynamic_rules_are_order_sensitive(rule):
    for a in ([1.0] * 8 + [-1.0] * 8, [1.0] * 100 + [-1.0] * 100, [1.0] * 10 + [-1.0] * 5):
        forward, backward = _final(rule, {}, a), _final(rule, {}, a[::-1])
        assert abs(forward - backward) > 0.5
        # The last readings win: sequence A ends empty, its reverse B occupied.
        assert forward < backward


# -- parameters ---------------------------------------------------------------

@pytest.mark.parametrize('rule', list(DEFAULTS))
def test_defaults_are_the_specs(rule):
    params = rule_class(rule).Params()
    assert params.as_dict() == DEFAULTS[rule]
    assert list(rule_class(rule).Params.specs()) == list(DEFAULTS[rule])
    assert params.qualified('decay') == f'{rule}.decay'
    assert make_rule(rule, 3).params == params


BAD = [
    ('probabilistic', 'p_occ', 1.0, '(0.0, 1.0)'),
    ('probabilistic', 'p_occ', 0.0, '(0.0, 1.0)'),
    ('probabilistic', 'p_free', -0.2, '(0.0, 1.0)'),
    ('probabilistic', 'delta', 0.5, '(0.0, 0.5)'),
    ('probabilistic', 'delta', 0.0, '(0.0, 0.5)'),
    ('probabilistic', 'decay', 0.0, '(0.0, 1.0]'),
    ('probabilistic', 'decay', 1.5, '(0.0, 1.0]'),
    ('probabilistic', 'p_occ', 'high', 'a number'),
    ('evidence', 'm_occ', 1.0, '(0.0, 1.0)'),
    ('evidence', 'm_emp', 0.0, '(0.0, 1.0)'),
    ('evidence', 'delta', 0.7, '(0.0, 0.5)'),
    ('evidence', 'decay', -1.0, '(0.0, 1.0]'),
    ('evidence', 'm_occ', True, 'a number'),
    ('fuzzy', 'k_occ', 0.0, '(0.0, 1.0]'),
    ('fuzzy', 'k_emp', 1.01, '(0.0, 1.0]'),
    ('fuzzy', 'union', 'min', "'algebraic_sum', 'bounded_sum', 'max', 'weighted_average'"),
    ('fuzzy', 'union', 3, "'algebraic_sum'"),
    ('fuzzy', 'weight', 0.0, '(0.0, 1.0]'),
    ('fuzzy', 'decay', 2.0, '(0.0, 1.0]'),
    ('histogramic', 'cv_max', 0, 'an integer in [1, 10000]'),
    ('histogramic', 'cv_max', 15.5, 'an integer'),
    ('histogramic', 'increment', 0, 'an integer in [1, 10000]'),
    ('histogramic', 'decrement', 'one', 'an integer'),
    ('histogramic', 'decay', 0.0, '(0.0, 1.0]'),
    ('differential', 'speed', 0.0, '(0.0, 1.0]'),
    ('differential', 'speed', 1.2, '(0.0, 1.0]'),
    ('differential', 'seq_length', 0, 'an integer in [1, 1000]'),
    ('differential', 'seq_length', 2.5, 'an integer'),
    ('differential', 'forgetting', 0.0, '(0.0, 1.0]'),
    ('differential', 'forgetting', 1.01, '(0.0, 1.0]'),
    ('majority', 'memory', 0, 'an integer in [1, 1000]'),
    ('majority', 'memory', '10.5', 'an integer'),
    ('majority', 'noise_th', -1, 'an integer in [0, 1000]'),
    ('majority', 'saturation_th', 0, 'an integer in [1, 1000]'),
    ('markov', 'p_occ', 1.0, '(0.0, 1.0)'),
    ('markov', 'p_free', 0.0, '(0.0, 1.0)'),
    ('markov', 'delta', 0.5, '(0.0, 0.5)'),
    ('markov', 'transition', 0.5, '[0.0, 0.5)'),
    ('markov', 'transition', -0.01, '[0.0, 0.5)'),
    ('markov', 'prior_steps', 0.0, '(0.0, inf)'),
    ('markov', 'state_threshold', 1.5, '(0.0, 1.0]'),
]


@pytest.mark.parametrize('rule,name,value,allowed', BAD)
def test_bad_values_are_refused_naming_parameter_value_and_range(rule, name, value, allowed):
    cls = rule_class(rule).Params
    with pytest.raises(ValueError) as caught:
        cls(**{name: value})
    message = str(caught.value)
    assert isinstance(caught.value, ParamError)
    assert f'{rule}.{name}=' in message
    text = repr(value) if isinstance(value, str) else str(value)
    assert text in message or f'{value:g}' in message
    assert allowed in message
    assert '\n' not in message
    # The same through the rule's constructor with a mapping.
    with pytest.raises(ParamError, match=f'{rule}.{name}='):
        make_rule(rule, 4, {name: value})


@pytest.mark.parametrize('value', [float('nan'), float('inf'), float('-inf')])
def test_non_finite_values_are_refused_as_param_errors(value):
    with pytest.raises(ParamError, match=r'probabilistic\.p_occ=-?(nan|inf) .*\(0\.0, 1\.0\)'):
        rule_class('probabilistic').Params(p_occ=value)


def test_strings_from_the_command_line_are_converted():
    assert rule_class('majority').Params(memory='12').memory == 12
    assert rule_class('differential').Params(speed='1').speed == 1.0
    assert isinstance(rule_class('differential').Params(speed=1).speed, float)
    assert rule_class('histogramic').Params(cv_max=20.0).cv_max == 20


@pytest.mark.parametrize('values,names', [
    ({'p_occ': 0.5, 'p_free': 0.3}, ['probabilistic.p_occ=0.5', 'p_occ > 0.5 > p_free']),
    ({'p_occ': 0.6, 'p_free': 0.6}, ['probabilistic.p_free=0.6', 'p_occ > 0.5 > p_free']),
    ({'p_occ': 0.4, 'p_free': 0.6}, ['probabilistic.p_occ=0.4']),
])
def test_probabilistic_cross_check(values, names):
    with pytest.raises(ParamError) as caught:
        rule_class('probabilistic').Params(**values)
    for name in names:
        assert name in str(caught.value)


@pytest.mark.parametrize('values', [
    {'noise_th': 8, 'saturation_th': 8},
    {'noise_th': 9},
    {'saturation_th': 11},
    {'memory': 5},
    {'memory': 20, 'noise_th': 20, 'saturation_th': 20},
])
def test_majority_cross_check(values):
    with pytest.raises(ParamError) as caught:
        rule_class('majority').Params(**values)
    message = str(caught.value)
    assert 'noise_th < saturation_th <= memory' in message
    for name, value in values.items():
        assert f'majority.{name}={value}' in message


def test_majority_cross_check_edges_are_allowed():
    params = rule_class('majority').Params(memory=8, noise_th=7, saturation_th=8)
    assert (params.memory, params.noise_th, params.saturation_th) == (8, 7, 8)
    rule_class('probabilistic').Params(p_occ=0.5000001, p_free=0.4999999)


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_unknown_parameter_names_are_refused_with_the_known_ones(rule):
    with pytest.raises(ParamError) as caught:
        make_rule(rule, 2, {'sped': 0.4})
    message = str(caught.value)
    assert f"'{rule}.sped'" in message
    for name in DEFAULTS[rule]:
        assert f'{rule}.{name}' in message


def test_a_rule_refuses_another_rules_parameter_set():
    with pytest.raises(TypeError, match='MajorityParams'):
        make_rule('majority', 2, rule_class('differential').Params())


# -- the update equations -------------------------------------------------------

ONE = np.array([0])


@pytest.mark.parametrize('union,mu_o', [
    ('algebraic_sum', [0.5, 0.75, 0.75]),       # a + b - ab
    ('bounded_sum', [0.5, 1.0, 1.0]),           # min(1, a + b)
    ('max', [0.5, 0.5, 0.5]),
    ('weighted_average', [0.15, 0.255, 0.1785]),    # (1 - w) a + w b, w = 0.3
])
def test_fuzzy_unions(union, mu_o):
    rule = make_rule('fuzzy', 1, {'union': union, 'k_occ': 0.5, 'k_emp': 0.4})
    seen = []
    for obs in (1.0, 1.0, -1.0):
        rule.update(ONE, obs)
        seen.append(rule.mu_occupied[0])
    assert seen == pytest.approx(mu_o)
    mu_e = {'algebraic_sum': 0.4, 'bounded_sum': 0.4, 'max': 0.4, 'weighted_average': 0.12}
    assert rule.mu_empty[0] == pytest.approx(mu_e[union])
    assert rule.belief()[0] == pytest.approx(mu_o[-1] - mu_e[union])


def test_fuzzy_gradual_reading_scales_the_membership():
    rule = make_rule('fuzzy', 2, {'k_occ': 0.8})
    rule.update(np.array([0, 1]), np.array([0.5, -0.25]))
    assert rule.mu_occupied == pytest.approx([0.4, 0.0])
    assert rule.mu_empty == pytest.approx([0.0, 0.175])


def test_probabilistic_is_bayes_in_log_odds_with_the_clamp():
    rule = make_rule('probabilistic', 3, {'delta': 1e-3})
    rule.update(np.array([0, 1, 2]), np.array([1.0, -1.0, 0.5]))
    p = (rule.belief() + 1) / 2
    assert p == pytest.approx([0.7, 0.3, 0.6])
    for _ in range(30):
        rule.update(np.array([0]), 1.0)
    assert (rule.belief()[0] + 1) / 2 == pytest.approx(1 - 1e-3)
    # Out of the clamp as fast as the clamp allows: one reading below it.
    rule.update(np.array([0]), -1.0)
    odds = (1 - 1e-3) / 1e-3 * (3 / 7)
    assert (rule.belief()[0] + 1) / 2 == pytest.approx(odds / (1 + odds))


def test_markov_is_bayes_in_log_odds_weighted_by_the_strength():
    rule = make_rule('markov', 3, {'delta': 1e-3, 'transition': 0.0})
    rule.update(np.array([0, 1, 2]), np.array([1.0, -1.0, 0.5]))
    odds = math.sqrt(0.7 / 0.3)                          # |o| = 0.5: half the log-odds
    assert rule.p == pytest.approx([0.7, 0.3, odds / (1 + odds)])
    for _ in range(30):
        rule.update(np.array([0]), 1.0)
    assert rule.p[0] == pytest.approx(1 - 1e-3)


@pytest.mark.parametrize('transition', [0.05, 0.2, 0.01])
def test_markov_left_alone_decays_toward_unknown_by_one_minus_two_lambda(transition):
    rule = make_rule('markov', 2, {'transition': transition})
    for _ in range(2):
        rule.update(np.array([0, 1]), np.array([1.0, -1.0]))
    first = 2 * 0.7 ** 2 / (0.7 ** 2 + 0.3 ** 2) - 1      # two readings: odds (7/3)^2
    belief = rule.belief()
    assert belief == pytest.approx([first, -first])
    steps = 0
    while rule.known.any():
        rule.forget()
        steps += 1
        belief = belief * (1 - 2 * transition)
        if rule.known.any():
            assert rule.belief() == pytest.approx(belief, rel=1e-12)
    # Unknown again once p is within the tolerance of 0.5, |b| < 2e-3, and back at 0.5.
    assert steps == math.ceil(math.log(2e-3 / first) / math.log(1 - 2 * transition))
    assert rule.p.tolist() == [0.5, 0.5] and rule.belief().tolist() == [0.0, 0.0]


@pytest.mark.parametrize('series', ['-10 +40 -40', '+5 -10 +15 -20 +25 -30 +35', '+300 -3'])
def test_markov_without_transitions_is_probabilistic(series):
    markov = run_series('markov', series, {'transition': 0.0})
    probabilistic = run_series('probabilistic', series)
    np.testing.assert_allclose(markov, probabilistic, rtol=0, atol=1e-9)
    assert not make_rule('markov', 1, {'transition': 0.0}).forgets
    # And with forgetting it shows a change sooner than probabilistic.
    fast = analyse('markov', '+40 f20 -40', {'transition': 0.05}).tsh
    slow = analyse('probabilistic', '+40 f20 -40').tsh
    assert fast[0] < slow[0]


def test_adaptive_markov_without_history_is_the_fixed_rate_rule():
    # No state reached yet (|b| < state_threshold): the prior, the fixed rate.
    series = '+1 f10 -1 f5 +1 f20'
    fixed = run_series('markov', series)
    adaptive = run_series('markov', series, {'adaptive': True})
    np.testing.assert_allclose(adaptive, fixed, rtol=0, atol=1e-12)
    rule = make_rule('markov', 3, {'adaptive': True, 'transition': 0.1})
    assert rule.rates().tolist() == [[0.1] * 3, [0.1] * 3]


def test_adaptive_markov_forgets_a_doorway_fast_and_a_wall_slowly():
    rule = make_rule('markov', 2, {'adaptive': True})
    door, wall = np.array([0]), np.array([1])
    for k in range(6):                  # the door opens and closes; the wall stays
        for _ in range(10):
            rule.update(door, 1.0 if k % 2 == 0 else -1.0)
            rule.update(wall, 1.0)
            rule.forget()
    entry, exit_ = rule.rates()
    # Door: 3 entries and 2 exits in about 30 steps free and 30 occupied.
    assert entry[0] > 0.05 and exit_[0] > 0.05
    assert exit_[1] < 0.02                                   # the wall: no exit in 60 steps
    rule.update(np.array([0, 1]), 1.0)
    steps = np.zeros(2, int)
    while rule.known.any():
        steps += rule.known
        rule.forget()
    assert steps[0] * 3 < steps[1]


def test_evidence_is_dempsters_rule():
    rule = make_rule('evidence', 1)
    rule.update(ONE, 1.0)
    assert (rule.m_empty[0], rule.m_full[0]) == pytest.approx((1e-7, 0.7))
    rule.update(ONE, -1.0)
    # m = (0, 0.7), reading (0.7, 0): conflict 0.49, k = 0.51.
    assert rule.m_empty[0] == pytest.approx(0.3 * 0.7 / 0.51, rel=1e-5)
    assert rule.m_full[0] == pytest.approx(0.7 * 0.3 / 0.51, rel=1e-5)
    assert rule.belief()[0] == pytest.approx(0.0, abs=1e-6)


def test_histogramic_clamps_its_integer_certainty_value():
    rule = make_rule('histogramic', 2)
    for _ in range(7):
        rule.update(np.array([0, 1]), np.array([1.0, -0.3]))
    assert rule.cv.tolist() == [15, 0]
    assert rule.belief().tolist() == [1.0, -1.0]


def test_differential_saturation_and_sequence_terms():
    rule = make_rule('differential', 1, {'speed': 0.5, 'seq_length': 3})
    expected = []
    for obs in (1, 1, 1, 1, -1, -1, -1, 1):
        rule.update(ONE, float(obs))
        expected.append(rule.belief()[0])
    # Recompute eq. 1-2 by hand: seq grows 1/3, 2/3, 1 with the run of one sign.
    e, last, n, out = 0.0, 0, 0, []
    for obs in (1, 1, 1, 1, -1, -1, -1, 1):
        n = min(n + 1, 3) if obs == last else 1
        last = obs
        sat = abs(1 - e) if obs > 0 else abs(-1 - e)
        e += obs * sat * (n / 3) * 0.5
        out.append(e)
    assert expected == pytest.approx(out)
    # The first contradiction matters less than the second and third.
    steps = np.diff([0.0] + out)
    assert abs(steps[4]) < abs(steps[5]) < abs(steps[6])


def test_majority_shaping_function():
    rule = make_rule('majority', 1)
    seen = []
    for _ in range(10):
        rule.update(ONE, 1.0)
        seen.append(rule.belief()[0])
    assert seen == pytest.approx([0, 0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 1, 1, 1])
    for _ in range(5):
        rule.update(ONE, -0.2)      # gradual evidence votes its sign
    assert rule.total[0] == 0 and rule.belief()[0] == 0.0


# -- forgetting and the known mask (SPEC §2, §3) -----------------------------------

@pytest.mark.parametrize('rule,values,state', [
    ('probabilistic', {'decay': 0.5}, lambda r: r.log_odds),
    ('evidence', {'decay': 0.5}, lambda r: np.stack([r.m_empty, r.m_full])),
    ('fuzzy', {'decay': 0.5}, lambda r: np.stack([r.mu_empty, r.mu_occupied])),
    ('differential', {'forgetting': 0.5}, lambda r: r.e),
])
def test_decay_multiplies_the_state(rule, values, state):
    cells = make_rule(rule, 2, values)
    cells.update(np.array([0, 1]), np.array([1.0, -1.0]))
    before = state(cells).copy()
    cells.forget()
    assert state(cells) == pytest.approx(before * 0.5)
    assert cells.forgets


def test_histogramic_decay_floors_the_certainty_value():
    rule = make_rule('histogramic', 1, {'decay': 0.7})
    for _ in range(5):
        rule.update(ONE, 1.0)
    seen = []
    while rule.known[0]:
        rule.forget()
        seen.append(int(rule.cv[0]))
    assert seen == [10, 7, 4, 2, 1, 0]


@pytest.mark.parametrize('rule', ['probabilistic', 'evidence', 'fuzzy', 'histogramic'])
def test_without_decay_forgetting_changes_nothing(rule):
    cells = make_rule(rule, 3)
    cells.update(np.array([0, 2]), np.array([1.0, -1.0]))
    before = [a.copy() for a, _ in cells.state_arrays()]
    assert not cells.forgets
    for _ in range(100):
        cells.forget()
    assert all(np.array_equal(a, b) for (a, _), b in zip(cells.state_arrays(), before))
    assert cells.known.tolist() == [True, False, True]


def test_majority_forgetting_pushes_neutral_votes():
    rule = make_rule('majority', 2)
    for _ in range(10):
        rule.update(np.array([0]), 1.0)
    for _ in range(5):
        rule.forget()
    assert rule.total.tolist() == [5, 0] and rule.known.tolist() == [True, False]
    rule.update(np.array([1]), -1.0)
    rule.update(np.array([1]), 1.0)          # S = 0 but remembered: known
    assert rule.known.tolist() == [True, True]
    for _ in range(5):
        rule.forget()
    assert rule.total.tolist() == [0, 0] and rule.known.tolist() == [False, True]
    for _ in range(4):
        rule.forget()
    assert rule.total.tolist() == [0, 1]     # the -1 is pushed out first
    assert rule.known.tolist() == [False, True]
    rule.forget()
    assert rule.known.tolist() == [False, False]
    for array, initial in rule.state_arrays():                  # the memory is empty
        assert np.all(array == initial)


def test_known_mask_follows_readings_forgetting_and_reset():
    rule = make_rule('differential', 5)
    assert not rule.known.any()
    rule.update(np.array([1, 3]), 1.0)
    assert rule.known.tolist() == [False, True, False, True, False]
    rule.update(np.array([], dtype=np.intp), 1.0)
    assert rule.known.sum() == 2
    # Differential: unknown again once |e| < 1e-3 after forgetting.
    steps = 0
    while rule.known.any():
        rule.forget()
        steps += 1
    e = 0.4 / 3                      # first reading: speed * seq = 0.4 * 1/3
    assert steps == math.ceil(math.log(1e-3 / e) / math.log(0.98))
    rule.update(np.array([0, 4]), -1.0)
    rule.reset(np.array([4]))
    assert rule.known.tolist() == [True, False, False, False, False]
    assert rule.e[4] == 0.0 and rule.run[4] == 0
    rule.reset()
    assert not rule.known.any()


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_state_arrays_have_the_cell_on_the_last_axis(rule):
    cells = make_rule(rule, 7)
    arrays = cells.state_arrays()
    assert any(a is cells.published for a, _ in arrays)
    for array, initial in arrays:
        assert array.shape[-1] == 7
        assert np.all(array == initial)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@pytest.mark.parametrize('bad', [7, 1000, -1])
def test_a_cell_out_of_range_raises_index_error(rule, bad):
    cells = make_rule(rule, 7)
    with pytest.raises(IndexError, match='out of range'):
        cells.update(np.array([2, bad, 3]), np.array([0.5, -0.5, 0.5]))
    with pytest.raises(IndexError, match='out of range'):
        cells.update(np.array([bad]), -1.0)


# -- properties over random series ----------------------------------------------

N_CELLS = 6


@st.composite
def _events(draw):
    """Draw a random sequence of readings (cells, obs) and forgetting steps (None)."""
    events = []
    for _ in range(draw(st.integers(1, 40))):
        if draw(st.integers(0, 5)) == 0:
            events.append(None)
            continue
        cells = draw(st.lists(st.integers(0, N_CELLS - 1), min_size=1, max_size=N_CELLS,
                              unique=True))
        if draw(st.booleans()):
            obs = draw(st.sampled_from([-1.0, 1.0]))
        else:
            obs = np.array(draw(st.lists(_OBS, min_size=len(cells), max_size=len(cells))))
        events.append((np.array(cells, dtype=np.intp), obs))
    return events


def _apply(rule: Rule, events) -> None:
    for event in events:
        if event is None:
            rule.forget()
        else:
            rule.update(*event)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_belief_is_finite_and_bounded(rule, data):
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(_events(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    for event in events:
        _apply(cells, [event])
        belief = cells.belief()
        assert belief.dtype == np.float64 and belief.shape == (N_CELLS,)
        assert np.all(np.isfinite(belief))
        assert np.all((belief >= -1.0) & (belief <= 1.0))


@pytest.mark.parametrize('rule', list(CELL_RULES))
@PROPERTY
@given(data=st.data())
def test_vectorised_update_equals_cells_one_at_a_time(rule, data):
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    events = data.draw(_events(), label='events')
    grid = make_rule(rule, N_CELLS, values)
    singles = [make_rule(rule, 1, values) for _ in range(N_CELLS)]
    _apply(grid, events)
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
    events = data.draw(_events(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    _apply(cells, events)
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
    events = data.draw(_events(), label='events')
    cells = make_rule(rule, N_CELLS, values)
    for event in events:
        _apply(cells, [event])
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


# -- the compiled kernels against their plain Python ------------------------------

def plain(kernel, done=None):
    """
    Give the Python function behind a numba kernel, calling plain versions of the kernels it calls.

    Nothing of it is compiled: every equation runs as the Python it is written in.
    """
    done = {} if done is None else done
    if kernel not in done:
        function = kernel.py_func
        namespace = dict(function.__globals__)
        done[kernel] = types.FunctionType(function.__code__, namespace, function.__name__,
                                          function.__defaults__, function.__closure__)
        for name, value in function.__globals__.items():
            if isinstance(value, Dispatcher):
                namespace[name] = plain(value, done)
    return done[kernel]


def ahead_of_time():
    """
    Give the extension module of the kernels compiled ahead of time (setup.py's build).

    This process runs numba's (conftest.py); a test fails here when the
    package was built without them or before a change of their source.
    """
    name = f'dyngrid_ros.core.{kernels.extension_name()}'
    try:
        module = importlib.import_module(name)
    except ImportError as error:
        pytest.fail(f'no kernels compiled ahead of time ({error}): make kernels')
    assert module.build_digest() == kernels.build_digest(), (
        f'{module.__file__} is stale (another source or processor): make kernels')
    return module


def exported(kernel) -> str:
    """Give the name under which ``kernel`` (numba's) is compiled ahead of time."""
    names = [name for name, (k, _) in kernels.KERNELS.items() if k is kernel]
    assert len(names) == 1, kernel
    return names[0]


@contextmanager
def _kernels(rule: Rule, how: str):
    """Run ``rule``'s kernels as plain Python (``how`` 'plain') or ahead of time ('aot')."""
    module = sys.modules[type(rule).__module__]
    with pytest.MonkeyPatch.context() as patch:
        for name, value in list(vars(module).items()):
            if how == 'plain' and isinstance(value, Dispatcher):
                patch.setattr(module, name, plain(value))
            elif how == 'aot' and isinstance(value, Dispatcher) and any(
                    k is value for k, _ in kernels.KERNELS.values()):
                patch.setattr(module, name, getattr(ahead_of_time(), exported(value)))
        yield


def _outputs(rule: Rule) -> list[np.ndarray]:
    """Give what a rule's belief loops give: its belief, and markov's rates."""
    return [rule.belief()] + ([rule.rates()] if hasattr(rule, 'rates') else [])


def _same_every_way(rule: str, values: dict, events) -> None:
    """
    Apply ``events`` to ``rule`` through numba's kernels, plain Python and the compiled ones.

    The same state after every event and the same belief (and rates) at the
    end, bit for bit.
    """
    jit = make_rule(rule, N_CELLS, values)
    others = {how: make_rule(rule, N_CELLS, values) for how in ('plain', 'aot')}
    for event in events:
        _apply(jit, [event])
        for how, other in others.items():
            with _kernels(other, how):
                _apply(other, [event])
            for (a, _), (b, _) in zip(jit.state_arrays(), other.state_arrays()):
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b, err_msg=how)
    for how, other in others.items():
        with _kernels(other, how):
            for a, b in zip(_outputs(jit), _outputs(other), strict=True):
                np.testing.assert_array_equal(a, b, err_msg=how)


@pytest.mark.parametrize('rule', list(CELL_RULES))
@LIGHT
@given(data=st.data())
def test_kernels_equal_their_plain_python_and_those_compiled_ahead_of_time(rule, data):
    # The same readings and forgetting steps through numba's kernels, through
    # the same functions uncompiled and through the kernels compiled ahead of
    # time (numba.pycc, setup.py): the same state, bit for bit.
    values = data.draw(st.sampled_from(VARIANTS[rule]), label='params')
    _same_every_way(rule, values, data.draw(_events(), label='events'))


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_kernels_equal_their_plain_python_and_those_compiled_ahead_of_time_seeded(rule):
    # The same on seeded random readings, every variant (what the stock
    # profile, which runs no Hypothesis, checks of its numba and its build).
    rng = np.random.default_rng(3)
    for values in VARIANTS[rule]:
        events = []
        for _ in range(60):
            if rng.random() < 0.2:
                events.append(None)
                continue
            cells = rng.permutation(N_CELLS)[:rng.integers(1, N_CELLS + 1)].astype(np.intp)
            if rng.random() < 0.5:
                obs = float(rng.choice([-1.0, 1.0]))
            else:
                obs = rng.uniform(-1.0, 1.0, len(cells))
                obs[np.abs(obs) < 1e-3] = 0.5
            events.append((cells, obs))
        _same_every_way(rule, values, events)


def test_plain_python_is_not_compiled():
    # What the reference runs: Python functions, down to the per-cell equations.
    from dyngrid_ros.core.rules import differential

    update = plain(differential.update_cells)
    assert not isinstance(update, Dispatcher)
    assert not isinstance(update.__globals__['step'], Dispatcher)
    assert not isinstance(update.__globals__['published_value'], Dispatcher)


def test_every_kernel_is_compiled_ahead_of_time_for_its_signature():
    # The extension holds exactly the kernels the modules define, and numba
    # compiled each for exactly the signature compiled ahead of time.
    import dyngrid_ros.core.sonar  # noqa: F401
    from numba.core import sigutils

    module = ahead_of_time()
    names = {n for n in dir(module) if not n.startswith('_')} - {'build_digest'}
    assert names == set(kernels.KERNELS)
    for name, (kernel, signature) in kernels.KERNELS.items():
        args, _ = sigutils.normalize_signature(signature)
        assert [s.args for s in kernel.nopython_signatures] == [args], name


@pytest.mark.parametrize('bad', [np.arange(3, dtype=np.int32), np.arange(3, dtype=np.float64),
                                 np.arange(6)[::2]])
def test_a_kernel_takes_only_the_types_of_its_signature(bad):
    # What the kernels compiled ahead of time would misread, numba's refuse.
    from dyngrid_ros.core.rules import differential

    rule = make_rule('differential', 8)
    with pytest.raises(TypeError):
        differential.update_cells(bad, np.array([1.0]), rule.e, rule.run, rule.published,
                                  0.4, 3)


@pytest.mark.parametrize('cells', [np.arange(3, dtype=np.int32), np.arange(6)[::2],
                                   np.array([5, 1], np.uint8), [2, 7]])
def test_a_rule_takes_cells_of_any_integer_type_and_layout(cells):
    rule = make_rule('majority', 8)
    rule.update(cells, 1.0)
    assert np.array_equal(np.flatnonzero(rule.known), np.sort(np.asarray(cells)))


def test_cells_that_are_not_integers_are_refused():
    with pytest.raises(TypeError, match='integers'):
        make_rule('majority', 8).update(np.array([0.0, 1.0]), 1.0)


# -- numba's cache and the warm-up --------------------------------------------------

def test_kernels_are_cached_under_numba_cache_dir(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), DYNGRID_KERNELS='jit')
    code = 'from dyngrid_ros.core.rules import warm_up; warm_up("histogramic")'
    subprocess.run([sys.executable, '-c', code], env=env, check=True, timeout=300)
    assert any('histogramic' in path.name for path in tmp_path.rglob('*.nbi'))
    # Nothing in the package itself, which may be read-only.
    package = pathlib.Path(sys.modules[rule_class('histogramic').__module__].__file__).parent
    assert not list(package.rglob('histogramic.*.nbi'))


def test_cache_dir_is_in_the_users_cache_without_numba_cache_dir(monkeypatch, tmp_path):
    monkeypatch.delenv('NUMBA_CACHE_DIR', raising=False)
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path))
    path = cache_dir()
    assert os.path.dirname(path) == str(tmp_path / 'dyngrid_ros' / 'numba')
    assert os.path.isdir(path) and os.access(path, os.W_OK)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'mine'))
    assert os.path.dirname(cache_dir()) == str(tmp_path / 'mine')


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_warm_up_runs_the_kernels_a_reading_runs(rule):
    assert warm_up(rule) > 0
