"""
How a process gets its kernels (``dyngrid_ros.core.kernels``): compiled ahead of time, or JIT.

The kernels themselves are held to independent references and to each other
in ``test_rule_properties.py``, ``test_rule_kernels.py`` and ``test_sonar.py``;
here, which ones a process takes (``DYNGRID_KERNELS``, a missing or stale
extension), and that a replay gives the same maps, bit for bit, either way.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import zipfile

from dyngrid_ros.core import kernels
import pytest

#: The package's root and the folder of its kernels.
PACKAGE = Path(kernels.__file__).parents[1]
CORE = PACKAGE / 'core'

#: What a process prints: its kernels, and whether numba is imported (with every kernel
#: defined when they are compiled ahead of time; numba's would compile them all).
PROBE = """
import sys
# A copy of the package only: an editable installation's finder would find the
# source tree's extension when the copy has none.
sys.meta_path = [f for f in sys.meta_path
                 if not getattr(f, '__module__', '').startswith('__editable_')]
from dyngrid_ros.core import kernels
if kernels.MODE == 'aot':
    import dyngrid_ros.core.rules, dyngrid_ros.core.sonar
print(kernels.MODE, 'numba' in sys.modules)
"""


def _run(env_value: str | None, path: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop(kernels.ENV, None)
    if env_value is not None:
        env[kernels.ENV] = env_value
    if path is not None:
        env['PYTHONPATH'] = str(path)
    return subprocess.run([sys.executable, '-c', PROBE], env=env, cwd=path or PACKAGE.parent,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture
def copy(tmp_path: Path) -> Path:
    """Give a copy of the package with its kernels compiled ahead of time, to change."""
    shutil.copytree(PACKAGE, tmp_path / 'dyngrid_ros',
                    ignore=shutil.ignore_patterns('__pycache__'))
    assert list((tmp_path / 'dyngrid_ros' / 'core').glob(f'{kernels.extension_name()}.*')), (
        'the package was built without its compiled kernels: make kernels')
    return tmp_path


def test_by_default_a_process_runs_the_compiled_kernels_without_numba(copy):
    result = _run(None, copy)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ''
    assert result.stdout.split() == ['aot', 'False']
    jit = _run('jit', copy)
    assert jit.returncode == 0, jit.stderr
    assert jit.stdout.split() == ['jit', 'True']


def test_a_change_of_a_kernels_source_falls_back_to_numba_with_one_warning(copy):
    with open(copy / 'dyngrid_ros' / 'core' / 'rules' / 'histogramic.py', 'a') as source:
        source.write('# changed\n')
    result = _run(None, copy)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['jit', 'True']
    [line] = result.stderr.splitlines()
    assert 'older than their source' in line and 'numba JIT' in line
    required = _run('aot', copy)
    assert required.returncode == 1 and required.stdout == ''
    [line] = required.stderr.splitlines()
    assert line.startswith('dyngrid_ros: error: DYNGRID_KERNELS=aot but ')


def test_without_the_extension_a_process_runs_numba_quietly(copy):
    for path in (copy / 'dyngrid_ros' / 'core').glob('_kernels_np*'):
        path.unlink()
    result = _run(None, copy)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['jit', 'True']
    assert result.stderr == ''
    required = _run('aot', copy)
    assert required.returncode == 1
    assert 'built without its compiled kernels' in required.stderr


def test_numpy_1_takes_the_build_against_numpy_2_when_it_has_none_of_its_own(copy):
    # What an isolated `pip install .` gives on a numpy 1 machine (its build
    # environment has numpy 2): numpy 2's extension loads in numpy 1 too.
    if not kernels.extension_name().endswith('1'):
        pytest.skip('numpy 2 does not load an extension built against numpy 1')
    if not list(CORE.glob(f'{kernels.extension_name("2")}.*')):
        pytest.skip("no extension built against numpy 2 here (the main profile's)")
    for path in (copy / 'dyngrid_ros' / 'core').glob(f'{kernels.extension_name()}.*'):
        path.unlink()
    result = _run(None, copy)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['aot', 'False']


def test_a_bad_setting_is_refused_in_one_line():
    result = _run('fast')
    assert result.returncode == 1
    assert result.stderr.strip() == ("dyngrid_ros: error: DYNGRID_KERNELS='fast' is not "
                                     'allowed: expected one of auto, aot, jit')


# -- the same maps either way ---------------------------------------------------

#: Every rule, and the options that take other kernels or other call sites
#: (forgetting, markov's adaptive rates, the held arc, the axis beam, no taper).
CONFIGS = [{'rule': rule} for rule in ('probabilistic', 'evidence', 'fuzzy', 'histogramic',
                                       'differential', 'majority', 'markov', 'nav2')] + [
    {'rule': 'probabilistic', 'probabilistic.decay': 0.95},
    {'rule': 'evidence', 'evidence.decay': 0.95},
    {'rule': 'fuzzy', 'fuzzy.decay': 0.95, 'fuzzy.union': 'max'},
    {'rule': 'histogramic', 'histogramic.decay': 0.9},
    {'rule': 'markov', 'markov.adaptive': True},
    {'rule': 'differential', 'sonar.echo_hold': 0.5, 'sonar.beam': 'axis'},
    {'rule': 'evidence', 'sonar.evidence_profile': 'uniform', 'sonar.explained_weight': 1.0},
]

REPLAY = """
from dyngrid_ros.core import kernels
from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.data_io.replay import MapFrame, replay
import hashlib, json, sys
digests = []
for values in json.loads(sys.argv[2]):
    digest, n = hashlib.sha256(), 0
    for frame in replay(sys.argv[1], MapperConfig.from_parameters(values)):
        if isinstance(frame, MapFrame):
            g = frame.grid
            digest.update(repr((frame.stamp_ns, g.origin_x, g.origin_y)).encode())
            digest.update(g.data.tobytes())
            n += 1
    digests.append([n, digest.hexdigest()])
print(json.dumps([kernels.MODE, 'numba' in sys.modules, digests]))
"""


@pytest.mark.slow
def test_a_replay_gives_the_same_maps_with_either_kernels(tmp_path_factory):
    from scene_bags import scene_bag

    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    results = {}
    for mode in ('aot', 'jit'):
        env = dict(os.environ, DYNGRID_KERNELS=mode)
        result = subprocess.run([sys.executable, '-c', REPLAY, str(bag), json.dumps(CONFIGS)],
                                env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, result.stderr
        results[mode] = json.loads(result.stdout)
    assert results['aot'][:2] == ['aot', False]
    assert results['jit'][:2] == ['jit', True]
    for values, aot, jit in zip(CONFIGS, results['aot'][2], results['jit'][2], strict=True):
        assert aot[0] > 100, values
        assert aot == jit, values
    # Different options, different maps: the digests see what the kernels do.
    assert len({d for _, d in results['aot'][2]}) == len(CONFIGS)


def test_the_digest_covers_every_module_with_kernels():
    # An extension is stale after a change of any module whose functions it compiled.
    import dyngrid_ros.core.rules  # noqa: F401
    import dyngrid_ros.core.sonar  # noqa: F401

    defining = {sys.modules[kernel.py_func.__module__].__file__
                for kernel, _ in kernels.KERNELS.values()}
    assert defining <= set(kernels.source_files())
    assert str(CORE / 'kernels.py') in kernels.source_files()


@pytest.mark.slow
def test_without_a_c_compiler_the_package_builds_without_its_compiled_kernels(tmp_path):
    # setup.py says so in one line and the wheel has no extension: the
    # package then runs numba JIT (test_without_the_extension_...).
    source = tmp_path / 'src'
    shutil.copytree(PACKAGE.parent, source, ignore=shutil.ignore_patterns(
        '.git', '.venv*', 'build', 'install', 'log', 'out', '.pytest_cache', '.hypothesis',
        '__pycache__', '*.egg-info', '*.so', 'test'))
    env = dict(os.environ, CC=str(tmp_path / 'no-such-cc'))
    result = subprocess.run(
        [sys.executable, '-m', 'pip', 'wheel', '-v', '--no-deps', '--no-build-isolation',
         '-w', str(tmp_path / 'wheel'), str(source)],
        env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    notices = [line.strip() for line in (result.stdout + result.stderr).splitlines()
               if 'kernels not compiled ahead of time' in line]
    assert len(notices) == 1 and notices[0].endswith('the package runs them with numba JIT')
    [wheel] = (tmp_path / 'wheel').glob('*.whl')
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    assert 'dyngrid_ros/core/kernels.py' in names
    assert not [name for name in names if name.endswith('.so')]
