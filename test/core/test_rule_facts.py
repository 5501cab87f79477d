"""The facts of SPEC §4 (the paper's): what the rules as specified must reproduce."""

from __future__ import annotations

from dyngrid_ros.core.rules import make_rule
from dyngrid_ros.evaluation.dynamics import analyse, run_series, THETA
from hypothesis import given, strategies as st
import numpy as np
import pytest
from rule_cases import FAST, OBS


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
    # The block is both memberships saturated; belief() shows only their difference.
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
    obs = data.draw(st.lists(OBS, min_size=1, max_size=longest))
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


#: The paper's TSO/TSH comparison, row by row: (rule, series, latencies), each worked
#: by hand from SPEC §3's equations with the paper's parameters, theta 0.95.
PAPERS_ROWS = [
    # Figure 2: the obstacle in 15 readings; a symmetric model (0.7/0.3) takes exactly
    # as long for the hole after the same evidence; more evidence, more inertia, up to
    # the clamp: L = n logit(0.7) = 0.8473 n, at most logit(1 - 1e-7) = 16.12; belief
    # 0.95 is L = logit(0.975) = 3.664: (8.47 + 3.66) / 0.847 = 14.3, (16.12 + 3.66) /
    # 0.847 = 23.3.
    ('probabilistic', '-10 +40', [5, 15]),
    ('probabilistic', '+10 -40', [5, 15]),
    ('probabilistic', '+40 -60', [5, 24]),
    # Like Bayes after the first readings (14 against 15), and the same inertia.
    ('evidence', '-10 +40', [3, 14]),
    ('evidence', '+40 -60', [3, 17]),
    # Algebraic sum blocks: after ten readings mu_O = 1 - 0.3^10, and mu_E grows to it,
    # so mu_O - mu_E never gets below 0.
    ('fuzzy', '+10 -40', [3, None]),
    # CV from 0 by 3 to 15: belief 2 CV / 15 - 1 >= 0.95 at CV = 15, after 5 readings; back
    # by 1: at CV = 0, after 15. Three times as long for the hole, at every change.
    ('histogramic', '+20 -20 +20 -20', [5, 15, 5, 15]),
    # e += o sat seq speed: 0.133, 0.364, then 1 - 0.636 * 0.6^(n-2): 7 readings to 0.95;
    # the hole after 9 whatever the run before (no inertia: e saturates).
    ('differential', '+10 -40', [7, 9]),
    ('differential', '+100 -40', [7, 9]),
    # N = 10, thresholds 2 and 8: S = n >= 2 + 0.95 * 6 = 7.7 from an empty memory; from a
    # full one S = 10 - 2n <= -7.7 after 9, every time (figure 5).
    ('majority', '+10 -40', [8, 9]),
    ('majority', '+20 -20 +20 -20', [8, 9, 9, 9]),
]


@pytest.mark.parametrize('rule,series,expected', PAPERS_ROWS)
def test_the_papers_tso_tsh_comparison(rule, series, expected):
    assert [c.latency for c in analyse(rule, series).changes] == expected
