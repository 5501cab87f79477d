"""What the rule tests share: every rule's defaults (SPEC §3), parameter sets, random series."""

from __future__ import annotations

from dyngrid_ros.core.rules import Rule
from dyngrid_ros.core.rules.fuzzy import UNIONS
from hypothesis import HealthCheck, settings, strategies as st
import numpy as np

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


#: One cell.
ONE = np.array([0])
#: Cells of the random series.
N_CELLS = 6
#: A reading's observation: digital or gradual.
OBS = st.one_of(st.sampled_from([-1.0, 1.0]),
                st.floats(-1.0, 1.0, allow_nan=False).filter(lambda o: abs(o) > 1e-3))


@st.composite
def random_series(draw):
    """Draw a random sequence of readings (cells, obs) and forgetting steps (None)."""
    out = []
    for _ in range(draw(st.integers(1, 40))):
        if draw(st.integers(0, 5)) == 0:
            out.append(None)
            continue
        cells = draw(st.lists(st.integers(0, N_CELLS - 1), min_size=1, max_size=N_CELLS,
                              unique=True))
        if draw(st.booleans()):
            obs = draw(st.sampled_from([-1.0, 1.0]))
        else:
            obs = np.array(draw(st.lists(OBS, min_size=len(cells), max_size=len(cells))))
        out.append((np.array(cells, dtype=np.intp), obs))
    return out


def apply_events(rule: Rule, series) -> None:
    """Apply readings and forgetting steps (None) to ``rule``, in order."""
    for event in series:
        if event is None:
            rule.forget()
        else:
            rule.update(*event)
