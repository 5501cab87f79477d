"""
The package in layers: imports go down only, and none goes round in a circle.

``dyngrid_ros.core`` (the rules, the sonar model, the grid, the mapper, the
kernels) stands on numpy alone; the nodes on the core and the drivers
(``data_io``); the simulator, the evaluation and the tools above them. Every
``import`` of every module is read with :mod:`ast`, at module level and in
functions alike: an import deferred into a function is still a dependency.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path
import re
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / 'dyngrid_ros'

#: The lab: what the nodes never need.
LAB = ('dyngrid_ros.sim', 'dyngrid_ros.evaluation', 'dyngrid_ros.tools')
#: What each layer must not import: the package's higher layers and the libraries of others.
FORBIDDEN = {
    'dyngrid_ros.core': ('dyngrid_ros.nodes', 'dyngrid_ros.data_io') + LAB + (
        'rclpy', 'rosbags', 'mcap', 'mcap_ros2', 'matplotlib', 'optuna'),
    'dyngrid_ros.nodes': LAB + ('rosbags', 'mcap', 'mcap_ros2', 'matplotlib', 'optuna'),
}


def _name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix('').parts)
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


#: Every module of the package, by name, and its file.
MODULES = {_name(path): path for path in sorted(PACKAGE.rglob('*.py'))}


def _is_package(module: str) -> bool:
    return MODULES[module].name == '__init__.py'


def imports(module: str) -> set[str]:
    """
    Give every module ``module`` imports, anywhere in its file, by absolute name.

    ``from a import b`` imports ``a.b`` when that is a module of the package,
    else ``a`` (``b`` a name in it).
    """
    found = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text(), str(MODULES[module]))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split('.')
                base = base[:len(base) - node.level + (1 if _is_package(module) else 0)]
                source = '.'.join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            if source == '__future__':
                continue
            for alias in node.names:
                name = f'{source}.{alias.name}'
                found.add(name if name in MODULES else source)
    return found


def _within(name: str, prefixes: tuple[str, ...]) -> str | None:
    return next((p for p in prefixes if name == p or name.startswith(p + '.')), None)


def _graph() -> dict[str, set[str]]:
    return {module: {name for name in imports(module) if name in MODULES and name != module}
            for module in MODULES}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Give the strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return circles


def test_the_reader_of_imports_sees_every_kind():
    # What the checks below rely on: absolute and relative, module level and in a
    # function, a module and a name from a module.
    assert 'dyngrid_ros.core.kernels' in imports('dyngrid_ros.core.rules.base')
    assert imports('dyngrid_ros.core.aot') >= {'dyngrid_ros.core.rules', 'dyngrid_ros.core.sonar',
                                               'dyngrid_ros.core.kernels', 'numba'}
    assert 'dyngrid_ros.nodes.ros_params' in imports('dyngrid_ros.nodes.mapper')
    assert _circles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]


def test_no_import_circle():
    circles = _circles(_graph())
    assert not circles, 'modules that import each other, round a circle: ' + '; '.join(
        ' <-> '.join(circle) for circle in circles)


@pytest.mark.parametrize('layer', sorted(FORBIDDEN))
def test_imports_go_down_only(layer):
    wrong = sorted(f'{module} imports {name}' for module in MODULES
                   if _within(module, (layer,))
                   for name in imports(module) if _within(name, FORBIDDEN[layer]))
    assert not wrong, f'{layer} must not import {", ".join(FORBIDDEN[layer])}: ' + '; '.join(
        wrong)


NEW_MODULES = """
import json, sys
before = set(sys.modules)
__import__(sys.argv[1])
print(json.dumps(sorted(set(sys.modules) - before)))
"""


@pytest.mark.parametrize('node', ['dyngrid_ros.nodes.mapper', 'dyngrid_ros.nodes.avoider'])
def test_a_node_loads_none_of_the_lab(node):
    # What the process of a node really loads, its imports' imports included.
    result = subprocess.run([sys.executable, '-c', NEW_MODULES, node], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    loaded = json.loads(result.stdout)
    assert node in loaded
    lab = sorted(name for name in loaded if _within(name, FORBIDDEN['dyngrid_ros.nodes']))
    assert not lab, f'{node} loads {", ".join(lab)}'


def test_the_mapper_takes_every_rule_the_same_way():
    # A rule comes with the sensor model it takes (Rule.sensor); the mapper names no
    # rule and no sensor model: the nav2 baseline has no path of its own through it.
    from dyngrid_ros.core.rules import RULES
    from dyngrid_ros.core.sonar import SENSOR_MODELS

    tree = ast.parse(MODULES['dyngrid_ros.core.mapper'].read_text())
    words = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            words.add(node.id)
        elif isinstance(node, ast.Attribute):
            words.add(node.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and (
                ' ' not in node.value):
            words.add(node.value)               # a key or a name, not a message
    named = sorted(words & (set(RULES) | set(SENSOR_MODELS) | {'Nav2', 'Nav2SonarModel'}))
    assert not named, f'core/mapper.py names {named}'
    assert {'sensor_model', 'observe'} <= words


# -- the product speaks of itself alone -----------------------------------------

#: What names the making of the product rather than the product: a tracker's
#: numbers, numbered sessions or rounds of work, and what was tried and dropped.
HISTORY = re.compile(r'\bissues? (?:no\. )?#?\d+|(?<![\w&/#])#\d+\b|\bsessions? \d+|'
                     r'\brounds? \d+|\bcommits? [0-9a-f]{7,40}\b|'
                     r'\bmeasured and not (?:kept|adopted)\b', re.IGNORECASE)
#: A commit named in prose (hex of 7 to 12 digits, letters and figures both).
COMMIT = re.compile(r'\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,12}\b')

#: Where the product speaks: its README, docs, code, files and tests (CHANGELOG.rst is the
#: history, and says so).
SCANNED = ['README.md', 'docs/*.md', 'dyngrid_ros/**/*.py', 'config/*', 'launch/*',
           'test/**/*.py', 'setup.py', 'package.xml', 'Makefile']


def _history(path: Path) -> list[str]:
    found = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        match = HISTORY.search(line) or (COMMIT.search(line) if path.suffix == '.md' else None)
        if match:
            found.append(f'{path.relative_to(REPO)}:{number}: {match.group(0)!r}')
    return found


def test_the_history_finder_finds_what_it_should():
    # (Each example in two pieces: this file is scanned too.)
    for found in ('as issue' + ' 12 asks', 'fixes #' + '12', 'in Session' + ' 8,',
                  'rounds' + ' 3 to 5', 'Also measured and' + ' not kept:',
                  'printed at commit' + ' 6946413.'):
        assert HISTORY.search(found), found
    assert COMMIT.search('main at ' + '0f16409a')
    for fine in ('colour #1f77b4', 'see [the rule](#the-rule)', 'a round trip', 'rounding',
                 'int64 0xdeadbeef', 'the 2600 cells', 'sha256 of abcdef'):
        assert not HISTORY.search(fine) and not COMMIT.search(fine), fine


def test_the_product_names_no_issue_and_no_rounds_of_its_making():
    files = sorted({path for pattern in SCANNED for path in REPO.glob(pattern)
                    if path.is_file() and path.suffix != '.png'})
    assert {REPO / 'README.md', REPO / 'docs' / 'speed.md',
            REPO / 'test' / 'test_layout.py'} <= set(files)
    found = [line for path in files for line in _history(path)]
    assert not found, (f'{len(found)} mentions of how the product was made (say how it is; '
                       'the history goes in CHANGELOG.rst):\n' + '\n'.join(found[:40]))
