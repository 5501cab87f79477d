"""
How a process gets its kernels (``dyngrid_ros.core.kernels``): compiled ahead of time, or JIT.

The kernels themselves are held to independent references and to each other
in ``test_rule_properties.py``, ``test_rule_kernels.py`` and ``test_sonar.py``;
here, which ones a process takes (``DYNGRID_KERNELS``, a missing or stale
extension, the instruction sets its processor has), that a replay gives the
same maps, bit for bit, every way, and that a build travels: its extensions
carry a digest of the source alone and the baseline's runs on any processor
of the architecture.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import warnings
import zipfile

from dyngrid_ros.core import cpu, kernels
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

#: Before the kernels are imported: another processor (a file for /proc/cpuinfo).
OTHER_PROCESSOR = """
import sys
from dyngrid_ros.core import cpu
cpu.CPUINFO = sys.argv.pop(1)
"""

#: The flags of processors of each x86-64 level (as /proc/cpuinfo has them).
BASELINE_FLAGS = 'fpu tsc cx8 cmov mmx fxsr sse sse2 syscall nx lm'
V3_FLAGS = BASELINE_FLAGS + (' pni ssse3 cx16 sse4_1 sse4_2 popcnt movbe xsave avx f16c fma '
                             'abm lahf_lm bmi1 bmi2 avx2 hypervisor')
V4_FLAGS = V3_FLAGS + ' avx512f avx512dq avx512cd avx512bw avx512vl'


def _run(env_value: str | None, path: Path | None = None, *,
         flags: str | None = None, tmp: Path | None = None) -> subprocess.CompletedProcess:
    """Run :data:`PROBE` with ``DYNGRID_KERNELS=env_value``, on a processor of ``flags``."""
    env = dict(os.environ)
    env.pop(kernels.ENV, None)
    if env_value is not None:
        env[kernels.ENV] = env_value
    if path is not None:
        env['PYTHONPATH'] = str(path)
    command = [sys.executable, '-c', PROBE]
    if flags is not None:
        cpuinfo = (tmp or path) / 'cpuinfo'
        cpuinfo.write_text(f'processor\t: 0\nflags\t\t: {flags}\n\n')
        command = [sys.executable, '-c', OTHER_PROCESSOR + PROBE.replace(
            "print(kernels.MODE, 'numba' in sys.modules)",
            "print(kernels.MODE, 'numba' in sys.modules, kernels.describe().split()[-1])"),
            str(cpuinfo)]
    return subprocess.run(command, env=env, cwd=path or PACKAGE.parent,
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


def test_a_processor_takes_the_best_instruction_set_it_has(copy):
    # A package built on one x86-64 machine, run on others: each takes the
    # kernels its processor runs, quietly, and never one it lacks.
    if [t.suffix for t in cpu.targets()] != ['x86_64_v4', 'x86_64_v3', '']:
        pytest.skip('not an x86-64 machine: the baseline only (cpu.targets)')
    name = kernels.extension_name()
    for flags, suffix in [(V4_FLAGS, '_x86_64_v4'), (V3_FLAGS, '_x86_64_v3'),
                          (BASELINE_FLAGS, ''), ('', '')]:
        result = _run(None, copy, flags=flags)
        assert result.returncode == 0, result.stderr
        assert result.stderr == ''
        assert result.stdout.split() == ['aot', 'False', f'(dyngrid_ros.core.{name}{suffix})'], (
            flags)


def test_a_processor_of_unknown_features_takes_the_baseline(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu, 'CPUINFO', str(tmp_path / 'no-such-file'))
    assert cpu.cpu_flags() is None
    assert cpu.runnable() == [cpu.targets()[-1]]
    baseline = cpu.Target('', '', frozenset())
    assert cpu.runnable('aarch64', frozenset(V4_FLAGS.split())) == [baseline]


def test_the_digest_is_of_the_source_alone(monkeypatch, tmp_path):
    # Nothing of the build machine in it: the same digest on any processor.
    digest = kernels.build_digest()
    for flags in ('', BASELINE_FLAGS, V4_FLAGS + ' avx512_vnni'):
        (tmp_path / 'cpuinfo').write_text(f'flags\t\t: {flags}\n')
        monkeypatch.setattr(cpu, 'CPUINFO', str(tmp_path / 'cpuinfo'))
        assert kernels.build_digest() == digest
    monkeypatch.setattr(cpu, 'CPUINFO', str(tmp_path / 'no-such-file'))
    assert cpu.cpu_flags() is None
    assert kernels.build_digest() == digest


@pytest.mark.slow
def test_a_build_for_the_baseline_runs_on_any_processor_of_the_architecture(tmp_path):
    # Built here for the architecture's baseline alone, taken by a processor
    # with none of this one's features, as by this one: the digest is the same.
    shutil.copytree(PACKAGE, tmp_path / 'dyngrid_ros', ignore=shutil.ignore_patterns(
        '__pycache__', '_kernels_np*'))
    path = tmp_path / 'dyngrid_ros' / 'core' / (kernels.extension_name() + _suffix())
    env = dict(os.environ, DYNGRID_KERNELS='jit', PYTHONPATH=str(tmp_path))
    result = subprocess.run([sys.executable, '-m', 'dyngrid_ros.core.aot',
                             json.dumps({'': str(path)})], env=env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert [p.name for p in path.parent.glob('_kernels_np*')] == [path.name]
    expected = ['aot', 'False', f'(dyngrid_ros.core.{kernels.extension_name()})']
    for flags in ('', BASELINE_FLAGS, ' '.join(sorted(cpu.cpu_flags() or ()))):
        probe = _run('aot', tmp_path, flags=flags)
        assert probe.returncode == 0, probe.stderr
        assert probe.stdout.split() == expected


def _suffix() -> str:
    import sysconfig
    return sysconfig.get_config_var('EXT_SUFFIX')


def test_the_installed_numba_still_has_numba_pycc():
    # numba has announced the removal of numba.pycc, which compiles the kernels
    # ahead of time (dyngrid_ros/core/aot.py): without it every process of the
    # package would run numba JIT, 24 s to start the node.
    import numba
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            import numba.pycc  # noqa: F401
    except ImportError as error:
        pytest.fail(f'numba {numba.__version__} has no numba.pycc ({error}): the build can no '
                    'longer compile the kernels ahead of time (dyngrid_ros/core/aot.py); pin a '
                    'numba that has it or compile them another way')


NO_PYCC = """
import runpy, sys
class NoPycc:
    def find_spec(self, name, path=None, target=None):
        if name == 'numba.pycc':
            raise ImportError('No module named numba.pycc')
sys.meta_path.insert(0, NoPycc())
sys.argv[0] = 'aot'
runpy.run_module('dyngrid_ros.core.aot', run_name='__main__')
"""


def test_a_numba_without_pycc_fails_the_build_in_one_line(tmp_path):
    env = dict(os.environ, DYNGRID_KERNELS='jit')
    result = subprocess.run([sys.executable, '-c', NO_PYCC,
                             json.dumps({'': str(tmp_path / 'k.so')})], env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 1
    [line] = result.stderr.strip().splitlines()
    assert line.startswith('dyngrid_ros: error: numba ') and 'has no numba.pycc' in line
    assert line.endswith('or build with DYNGRID_KERNELS=jit')
    assert not list(tmp_path.iterdir())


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

#: The bag is read once (reading it runs no kernel) and replayed with every configuration.
REPLAY = """
from dyngrid_ros.core import kernels
from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.data_io.replay import load_messages, MapFrame, replay_messages, TopicPlan
import hashlib, json, sys
configs = [MapperConfig.from_parameters(values) for values in json.loads(sys.argv[2])]
messages = load_messages(sys.argv[1], TopicPlan.from_config(configs[0]))
digests = []
for config in configs:
    digest, n = hashlib.sha256(), 0
    for frame in replay_messages(messages, config, plan=TopicPlan.from_config(config)):
        if isinstance(frame, MapFrame):
            g = frame.grid
            digest.update(repr((frame.stamp_ns, g.origin_x, g.origin_y)).encode())
            digest.update(g.data.tobytes())
            n += 1
    digests.append([n, digest.hexdigest()])
print(json.dumps([kernels.MODE, 'numba' in sys.modules, digests,
                  kernels.describe().split()[-1]]))
"""


@pytest.mark.slow
def test_a_replay_gives_the_same_maps_with_every_kernels(tmp_path_factory):
    from scene_bags import scene_bag

    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    cpuinfo = tmp_path_factory.mktemp('cpuinfo')
    results = {}
    # This processor's best, then the other instruction sets as a processor without
    # AVX-512, and one without AVX, would take them.
    ways = {'aot': None, 'jit': None}
    if [t.suffix for t in cpu.targets()] == ['x86_64_v4', 'x86_64_v3', '']:
        ways.update({'aot x86_64_v3': V3_FLAGS, 'aot baseline': BASELINE_FLAGS})
    for way, flags in ways.items():
        env = dict(os.environ, DYNGRID_KERNELS=way.split()[0])
        command = [sys.executable, '-c', REPLAY, str(bag), json.dumps(CONFIGS)]
        if flags is not None:
            (cpuinfo / way).write_text(f'flags\t\t: {flags}\n')
            command = [sys.executable, '-c', OTHER_PROCESSOR + REPLAY, str(cpuinfo / way),
                       str(bag), json.dumps(CONFIGS)]
        result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, result.stderr
        results[way] = json.loads(result.stdout)
    assert results['aot'][:2] == ['aot', False]
    assert results['jit'][:2] == ['jit', True]
    for way in ways:
        if way.startswith('aot '):
            assert results[way][:2] == ['aot', False]
            assert results[way][3] == f'(dyngrid_ros.core.{kernels.extension_name()}' + (
                '' if way.endswith('baseline') else '_' + way.split()[1]) + ')'
        for values, aot, jit in zip(CONFIGS, results[way][2], results['jit'][2], strict=True):
            assert aot[0] > 100, values
            assert aot == jit, (way, values)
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


def _wheel(tmp_path: Path, **env: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """Build a wheel of a copy of the package quietly (pip --quiet), in ``env``; its files."""
    source = tmp_path / 'src'
    if not source.exists():
        shutil.copytree(PACKAGE.parent, source, ignore=shutil.ignore_patterns(
            '.git', '.venv*', 'build', 'install', 'log', 'out', '.pytest_cache', '.hypothesis',
            '__pycache__', '*.egg-info', '*.so', 'test'))
    shutil.rmtree(tmp_path / 'wheel', ignore_errors=True)
    result = subprocess.run(
        [sys.executable, '-m', 'pip', 'wheel', '--quiet', '--no-deps', '--no-build-isolation',
         '-w', str(tmp_path / 'wheel'), str(source)],
        env=dict(os.environ, **env), capture_output=True, text=True, timeout=900)
    names = []
    for wheel in (tmp_path / 'wheel').glob('*.whl'):
        with zipfile.ZipFile(wheel) as archive:
            names = archive.namelist()
    return result, names


@pytest.mark.slow
def test_a_compile_that_fails_fails_the_build_and_says_why(tmp_path):
    # Without a C compiler: pip --quiet shows the error, naming the way out, and
    # builds nothing; with DYNGRID_KERNELS=jit the package builds without its
    # compiled kernels (one line) and then runs numba JIT (test_without_the_extension_...).
    failed, names = _wheel(tmp_path, CC=str(tmp_path / 'no-such-cc'))
    assert failed.returncode != 0
    assert names == []
    errors = [line.strip() for line in (failed.stdout + failed.stderr).splitlines()
              if 'the kernels did not compile ahead of time' in line]
    assert errors and errors[-1].endswith('or build with DYNGRID_KERNELS=jit to run them with '
                                          'numba JIT'), failed.stdout + failed.stderr
    assert 'compiler' in errors[-1]
    built, names = _wheel(tmp_path, CC=str(tmp_path / 'no-such-cc'), DYNGRID_KERNELS='jit')
    assert built.returncode == 0, built.stdout + built.stderr
    assert 'dyngrid_ros/core/kernels.py' in names
    assert not [name for name in names if name.endswith('.so')]
