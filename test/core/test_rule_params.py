"""The rules' parameters (SPEC §3): defaults, ranges, cross-checks, one-line refusals."""

from __future__ import annotations

from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, make_rule, Rule, rule_class, RULES
import pytest
from rule_cases import DEFAULTS


def test_registry_has_the_rules_in_the_papers_order_then_markov():
    assert list(CELL_RULES) == list(DEFAULTS) and list(RULES) == [*DEFAULTS, 'nav2']
    for name, cls in RULES.items():
        assert issubclass(cls, Rule) and cls.name == name
        assert rule_class(name) is cls
    with pytest.raises(ParamError, match=r"rule='sixth'.*majority"):
        rule_class('sixth')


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
