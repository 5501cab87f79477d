"""The rules' compiled kernels against their plain Python and those compiled ahead of time."""

from __future__ import annotations

from contextlib import contextmanager
import os
import pathlib
import subprocess
import sys

from compiled import ahead_of_time, plain
from dyngrid_ros.core import kernels
from dyngrid_ros.core.kernels import cache_dir
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, make_rule, Rule, rule_class, warm_up
from hypothesis import given, strategies as st
from numba.core.registry import CPUDispatcher as Dispatcher
import numpy as np
import pytest
from rule_cases import apply_events, LIGHT, N_CELLS, random_series, VARIANTS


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
        apply_events(jit, [event])
        for how, other in others.items():
            with _kernels(other, how):
                apply_events(other, [event])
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
    _same_every_way(rule, values, data.draw(random_series(), label='events'))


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
def test_warm_up_takes_the_rules_parameters_and_refuses_bad_ones(rule):
    # What the node warms up is the rule it runs, with its parameters: a bad value is
    # the same one-line refusal as the rule's, before the first reading.
    assert warm_up(rule, rule_class(rule).Params()) >= 0.0
    with pytest.raises(ParamError, match='no_such_parameter'):
        warm_up(rule, {'no_such_parameter': 1})


def test_warm_up_refuses_an_unknown_rule():
    with pytest.raises(ParamError, match='bogus'):
        warm_up('bogus')
