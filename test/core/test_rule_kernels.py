"""The rules' kernels: compiled ahead of time as numba compiles them, their types, the cache."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

from compiled import ahead_of_time
from dyngrid_ros.core import kernels
from dyngrid_ros.core.kernels import cache_dir
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, make_rule, rule_class, warm_up
import numpy as np
import pytest
from rule_runs import runs

HERE = pathlib.Path(__file__).resolve().parents[1]


def test_kernels_compiled_ahead_of_time_give_what_numbas_give(tmp_path):
    # The same seeded readings and forgetting steps, every rule and parameter set, run
    # by numba's kernels (this process) and by those compiled ahead of time (numba.pycc,
    # setup.py) in a process of their own: the same belief and known cells after every
    # event, bit for bit. (Each rule's equations are held to a plain-Python reference
    # of SPEC §3 in test_rule_properties.py.)
    ahead_of_time()                 # a clear failure if they are missing or stale
    path = tmp_path / 'aot.npz'
    env = dict(os.environ, DYNGRID_KERNELS='aot')
    subprocess.run([sys.executable, str(HERE / 'rule_runs.py'), str(path)], env=env,
                   check=True, timeout=300, cwd=HERE)
    theirs = np.load(path)
    assert str(theirs['mode']) == 'aot'
    ours = runs()
    assert set(ours) == set(theirs.files) - {'mode'}
    for key, value in ours.items():
        np.testing.assert_array_equal(value, theirs[key], err_msg=key)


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
    with pytest.raises(TypeError):      # the kernel itself, on the rule's own state arrays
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

def test_kernels_are_cached_under_the_cache_dir():
    # This process runs numba's kernels (conftest.py), compiled when the rules were
    # imported: numba keeps them in cache_dir() (under NUMBA_CACHE_DIR when it is set:
    # the test below), which it was given before the first compile.
    import numba

    assert kernels.MODE == 'jit' and numba.config.CACHE_DIR == cache_dir()
    warm_up('histogramic')
    cached = pathlib.Path(cache_dir())
    assert any('histogramic' in path.name for path in cached.rglob('*.nbi'))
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
