"""
The nodes need only what ``rosdep install`` brings from package.xml.

On a ROS 2 Jazzy machine the mapper node (and the avoider) must run with
rclpy, the message packages, numpy, PyYAML and numba: ``rosbags``, ``mcap``
and matplotlib are the ``dyngrid`` tools' dependencies and have no place on
the node's import path. Each node module is imported in a fresh interpreter
and every top-level module it loads must be the standard library, this
package, a ROS package it declares (or one that rclpy itself loads), or the
Python module of a declared rosdep key. package.xml and setup.py must agree.

This file is one of the node's tests that ``make test`` also runs in the
stock-Jazzy environment (``.venv-stock``: no tools' dependencies at all).
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import json
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

REPO = Path(__file__).resolve().parent.parent

#: The nodes' modules. A module not written yet is skipped, so a new node is
#: checked from the moment it exists: add it here.
NODE_MODULES = ['dyngrid_ros.nodes.mapper', 'dyngrid_ros.nodes.avoider']

#: The Python modules of the rosdep keys package.xml may declare (rosdep's
#: python.yaml), and their names on PyPI for setup.py. A key missing here
#: fails the test: say what it brings.
KEYS = {
    'python3-numpy': ({'numpy'}, 'numpy'),
    'python3-yaml': ({'yaml'}, 'pyyaml'),
    'python3-numba': ({'numba', 'llvmlite'}, 'numba'),
    'python3-dev': (set(), None),       # Python's headers, for the build's C compiler
    'python3-pytest': ({'pytest'}, 'pytest'),
    'python3-hypothesis': ({'hypothesis'}, 'hypothesis'),
}

#: Modules compiled extensions register on import (numpy's and PyYAML's Cython runtime).
RUNTIME = re.compile(r'_cython_[0-9_]+|cython_runtime')

_NEW_MODULES = """
import json, sys
before = set(sys.modules)
for name in sys.argv[1:]:
    __import__(name)
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def _package_xml() -> dict[str, list[str]]:
    root = ET.parse(REPO / 'package.xml').getroot()
    tags = ('depend', 'exec_depend', 'test_depend', 'build_depend')
    return {tag: [e.text.strip() for e in root.iter(tag)] for tag in tags}


def _run_deps() -> list[str]:
    xml = _package_xml()
    return xml['depend'] + xml['exec_depend']


@functools.lru_cache(maxsize=None)
def _new_modules(*names: str) -> tuple[str, ...]:
    """Import ``names`` in a fresh interpreter; give every module that loaded (once per names)."""
    result = subprocess.run([sys.executable, '-c', _NEW_MODULES, *names], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return tuple(json.loads(result.stdout))


def _top(modules: tuple[str, ...]) -> set[str]:
    return {m.partition('.')[0] for m in modules}


@pytest.mark.parametrize('module', NODE_MODULES)
def test_a_node_imports_only_its_declared_dependencies(module):
    if importlib.util.find_spec(module) is None:
        pytest.skip(f'{module} is not written yet')
    loaded = _new_modules(module)
    # rclpy's own imports (for the parts of rclpy this node uses) come with it.
    rclpy_parts = [m for m in loaded if m == 'rclpy' or m.startswith('rclpy.')]
    with_rclpy = _top(_new_modules(*rclpy_parts)) if rclpy_parts else set()
    declared = {'dyngrid_ros'} | with_rclpy
    keys = set()
    for dep in _run_deps():
        keys |= KEYS[dep][0] if dep in KEYS else set()
        declared |= KEYS[dep][0] if dep in KEYS else {dep}
    # So do a declared module's own imports (numba's: multiprocessing's
    # __mp_main__, sysconfig's data, and coverage where it is installed).
    declared |= _top(_new_modules(*sorted(keys)))
    stdlib = set(sys.stdlib_module_names) | set(sys.builtin_module_names)
    outside = sorted(m for m in _top(loaded) - declared - stdlib if not RUNTIME.fullmatch(m))
    assert not outside, (f'import {module} loads {", ".join(outside)}, which package.xml '
                         f"does not declare (the tools' dependencies belong to the tools)")


TOOLS_ONLY = {'rosbags', 'mcap', 'mcap_ros2', 'matplotlib', 'tqdm'}


@pytest.mark.parametrize('module, kept_off', [
    ('dyngrid_ros.nodes.mapper', TOOLS_ONLY),
    ('dyngrid_ros.nodes.avoider', TOOLS_ONLY),
    ('dyngrid_ros.core.vfh', TOOLS_ONLY | {'rclpy'}),     # the planner imports no ROS at all
])
def test_the_tools_dependencies_stay_off_the_node_path(module, kept_off):
    # The same rule, said directly for the packages the issue was about.
    loaded = _top(_new_modules(module))
    assert not loaded & kept_off


def test_every_rosdep_key_says_what_it_brings():
    xml = _package_xml()
    keys = [d for tag in xml.values() for d in tag if d.startswith('python3-')]
    assert keys, 'package.xml declares no Python dependency'
    unknown = sorted(set(keys) - set(KEYS))
    assert not unknown, f'add the modules and PyPI names of {unknown} to KEYS'


def _requirements() -> tuple[dict[str, str], dict[str, set[str]]]:
    """setup.py's install_requires (name -> specifier) and extras (extra -> names)."""
    required, extras = {}, {}
    for line in importlib.metadata.requires('dyngrid_ros') or []:
        spec, _, marker = line.partition(';')
        name = re.match(r'[A-Za-z0-9_.-]+', spec.strip()).group(0).lower()
        # Quoted either way: setuptools 65 (the stock profile's build) writes 'test'.
        extra = re.search(r'extra\s*==\s*["\']([^"\']+)["\']', marker)
        if extra:
            extras.setdefault(extra.group(1), set()).add(name)
        else:
            required[name] = spec.strip()[len(name):].strip()
    return required, extras


def test_setup_py_requires_what_package_xml_declares():
    required, extras = _requirements()
    xml = _package_xml()
    run = {KEYS[d][1] for d in _run_deps() if d.startswith('python3-')}
    # setuptools: ament_python's build tool, as ros2 pkg create writes it.
    assert set(required) - {'setuptools'} == run
    test = {KEYS[d][1] for d in xml['test_depend'] if d.startswith('python3-')}
    assert test <= extras['test']


#: Run a node's module as ``python -m`` would with the tools' packages uninstallable.
WITHOUT_TOOLS = """
import runpy, sys
module, absent = sys.argv[1], set(sys.argv[2].split(','))
class NotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in absent:
            raise ModuleNotFoundError(f'No module named {name!r}', name=name)
sys.meta_path.insert(0, NotInstalled())
sys.argv[1:] = ['--help']
runpy.run_module(module, run_name='__main__')
"""


@pytest.mark.parametrize('module', NODE_MODULES)
def test_a_node_helps_without_the_tools_packages(module):
    # What a robot with only package.xml's keys installed runs: the node's --help
    # (and its start-up, which --help goes through) needs none of the lab's packages.
    result = subprocess.run(
        [sys.executable, '-c', WITHOUT_TOOLS, module, ','.join(sorted(TOOLS_ONLY | {'optuna'}))],
        cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'usage:' in result.stdout.lower() or '--ros-args' in result.stdout, result.stdout
    assert 'No module named' not in result.stderr
