"""Each rule's update, belief and forgetting equations (SPEC §2-§3), on hand-worked cells."""

from __future__ import annotations

import math

from dyngrid_ros.core.rules import CELL_RULES, make_rule
from dyngrid_ros.evaluation.dynamics import analyse, run_series
import numpy as np
import pytest
from rule_cases import ONE


@pytest.mark.parametrize('union,mu_o', [
    ('algebraic_sum', [0.5, 0.75, 0.75]),       # a + b - ab
    ('bounded_sum', [0.5, 1.0, 1.0]),           # min(1, a + b)
    ('max', [0.5, 0.5, 0.5]),
    ('weighted_average', [0.15, 0.255, 0.1785]),    # (1 - w) a + w b, w = 0.3
])
def test_fuzzy_unions(union, mu_o):
    rule = make_rule('fuzzy', 1, {'union': union, 'k_occ': 0.5, 'k_emp': 0.4})
    # The unions are equations of each membership: belief() shows only their difference.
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
    # Each membership on its own (belief() is their difference).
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
    p = (rule.belief() + 1) / 2                          # belief = 2 p - 1 (SPEC §2)
    assert p == pytest.approx([0.7, 0.3, odds / (1 + odds)])
    for _ in range(30):
        rule.update(np.array([0]), 1.0)
    assert (rule.belief()[0] + 1) / 2 == pytest.approx(1 - 1e-3)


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
    assert not rule.known.any() and rule.belief().tolist() == [0.0, 0.0]    # 2 p - 1, p = 0.5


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
    # Dempster's rule combines each mass: belief() shows only their difference.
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
    # 2 CV / cv_max - 1 exactly at CV = 15 (7 x 3, clamped) and CV = 0 (-7, clamped).
    assert rule.belief().tolist() == [1.0, -1.0]
    assert rule.known.tolist() == [True, True]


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
    seen = []
    for _ in range(10):
        rule.update(ONE, -0.2)      # gradual evidence votes its sign, pushing a +1 out
        seen.append(rule.belief()[0])
    # S = 8, 6, ..., -10: (|S| - noise_th) / (saturation_th - noise_th), signed.
    assert seen == pytest.approx([1, 4 / 6, 2 / 6, 0, 0, 0, -2 / 6, -4 / 6, -1, -1])


# -- forgetting and the known mask (SPEC §2, §3) -----------------------------------

@pytest.mark.parametrize('rule,values,state', [
    ('probabilistic', {'decay': 0.5}, lambda r: r.log_odds),
    # One cell with surface evidence only, one with emptiness only: the belief is
    # each membership (mass, e) on its own.
    ('evidence', {'decay': 0.5}, lambda r: r.belief()),
    ('fuzzy', {'decay': 0.5}, lambda r: r.belief()),
    ('differential', {'forgetting': 0.5}, lambda r: r.belief()),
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
        seen.append(rule.belief()[0])
    # CV = 15 (clamped), then floor(0.7 CV): 10, 7, 4, 2, 1, 0; belief 2 CV / 15 - 1.
    assert seen == pytest.approx([2 * cv / 15 - 1 for cv in (10, 7, 4, 2, 1, 0)])


@pytest.mark.parametrize('rule', ['probabilistic', 'evidence', 'fuzzy', 'histogramic'])
def test_without_decay_forgetting_changes_nothing(rule):
    cells, still = make_rule(rule, 3), make_rule(rule, 3)
    for r in (cells, still):
        r.update(np.array([0, 2]), np.array([1.0, -1.0]))
    assert not cells.forgets
    for _ in range(100):
        cells.forget()
    assert cells.known.tolist() == [True, False, True]
    # The same cells as the rule never forgetting, now and after more readings.
    for obs in (None, -1.0, 1.0, 0.5):
        if obs is not None:
            for r in (cells, still):
                r.update(np.array([0, 1, 2]), obs)
        assert np.array_equal(cells.belief(), still.belief()), obs
        assert np.array_equal(cells.published, still.published), obs


def test_majority_forgetting_pushes_neutral_votes():
    # No noise threshold and saturation at the memory: the belief is S / 10.
    values = {'noise_th': 0, 'saturation_th': 10}
    rule = make_rule('majority', 2, values)
    for _ in range(10):
        rule.update(np.array([0]), 1.0)
    for _ in range(5):
        rule.forget()
    assert rule.belief().tolist() == [0.5, 0.0] and rule.known.tolist() == [True, False]
    rule.update(np.array([1]), -1.0)
    rule.update(np.array([1]), 1.0)          # S = 0 but remembered: known
    assert rule.known.tolist() == [True, True]
    for _ in range(5):
        rule.forget()
    assert rule.belief().tolist() == [0.0, 0.0] and rule.known.tolist() == [False, True]
    for _ in range(4):
        rule.forget()
    assert rule.belief().tolist() == [0.0, 0.1]     # the -1 is pushed out first
    assert rule.known.tolist() == [False, True]
    rule.forget()
    assert rule.known.tolist() == [False, False]
    # The memory is empty: the cells take readings as a fresh rule's do.
    fresh = make_rule('majority', 2, values)
    for obs in (1.0, 1.0, -1.0, 1.0):
        for r in (rule, fresh):
            r.update(np.array([0, 1]), np.array([obs, -obs]))
        assert rule.belief().tolist() == fresh.belief().tolist()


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
    # e and the run of same-sign readings back at the start: the next reading moves
    # cell 4 as it moves cell 2, never touched (speed * seq = 0.4 * 1/3).
    assert rule.belief()[4] == 0.0
    rule.update(np.array([2, 4]), -1.0)
    assert rule.belief()[4] == rule.belief()[2] == pytest.approx(-0.4 / 3)
    rule.reset()
    assert not rule.known.any()


@pytest.mark.parametrize('rule', list(CELL_RULES))
def test_state_arrays_have_the_cell_on_the_last_axis(rule):
    # About the layout of the state arrays themselves (the grid scrolls them as they are).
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
