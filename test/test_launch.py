"""
The launch files (``launch/*.launch.xml``) start what exists, with parameters the nodes take.

``ros2 launch`` is not on this machine (launch is not on PyPI), so the files
are read here as launch XML is read: every ``$(var NAME)`` is an argument
the file declares, every ``<node>`` an executable of this package with a
parameter file whose top key is the node's name (or nav2's lifecycle manager
of this file's managed nodes), every parameter one the node declares, every
``$(find-pkg-share dyngrid_ros)/...`` path a file that ``setup.py`` installs
there, and every ``<include>`` passes only arguments that the included file
declares.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path
import re
import xml.etree.ElementTree as ET

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILES = sorted((REPO / 'launch').glob('*.launch.xml'))
SHARE = '$(find-pkg-share dyngrid_ros)/'
VAR = re.compile(r'\$\(var ([A-Za-z0-9_]+)\)')
#: The one node of another package a launch file may start: nav2's lifecycle manager.
LIFECYCLE_MANAGER = 'nav2_lifecycle_manager'


def _node_parameters() -> dict[str, set[str]]:
    """Every parameter each node declares, by node name."""
    from dyngrid_ros.nodes.avoider import AVOIDER_PARAMETERS, NODE_NAME as AVOIDER
    from dyngrid_ros.core.config import NODE_NAME as MAPPER, NODE_PARAMETERS
    from dyngrid_ros.nodes.ros_params import RCLPY_PARAMETERS
    from dyngrid_ros.data_io.rosaria import CLOUD_NODE_PARAMETERS
    return {MAPPER: set(NODE_PARAMETERS) | set(CLOUD_NODE_PARAMETERS) | set(RCLPY_PARAMETERS),
            AVOIDER: set(AVOIDER_PARAMETERS) | set(RCLPY_PARAMETERS)}


def _scripts() -> set[str]:
    """Give the console scripts of ``setup.py``, each checked to name a function that exists."""
    found = re.findall(r"'(\w+) = (dyngrid_ros[\w.]*):(\w+)'", (REPO / 'setup.py').read_text())
    for name, module, function in found:
        assert callable(getattr(importlib.import_module(module), function, None)), name
    return {name for name, _, _ in found}


def _installed(value: str) -> Path:
    """Give the file of the tree that ``setup.py`` installs at ``$(find-pkg-share ...)/X``."""
    assert value.startswith(SHARE), f"{value} is not in this package's share directory"
    path = REPO / value[len(SHARE):]
    assert path.is_file(), f'{value}: no {path.relative_to(REPO)} in the package'
    return path


def _flat(parameters: dict, prefix: str = '') -> set[str]:
    """Give the names of nested YAML parameters as ROS joins them (``vfh.max_speed``)."""
    names = set()
    for key, value in parameters.items():
        name = f'{prefix}{key}'
        names |= _flat(value, f'{name}.') if isinstance(value, dict) else {name}
    return names


def _args(root: ET.Element) -> dict[str, str | None]:
    return {arg.get('name'): arg.get('default') for arg in root.findall('arg')}


def _defaults(text: str, args: dict[str, str | None]) -> str:
    """``text`` with each ``$(var NAME)`` replaced by its argument's default."""
    return VAR.sub(lambda m: args[m.group(1)] or '', text)


def test_there_are_launch_files_and_setup_py_installs_them():
    names = {path.name for path in LAUNCH_FILES}
    assert {'mapper.launch.xml', 'avoider.launch.xml', 'mapper_avoider.launch.xml'} <= names
    setup = (REPO / 'setup.py').read_text()
    assert "('share/' + package_name + '/launch', glob('launch/*.launch.xml'))" in setup


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_every_variable_is_a_declared_argument_with_a_description(path):
    root = ET.parse(path).getroot()
    assert root.tag == 'launch'
    args = _args(root)
    for arg in root.findall('arg'):
        assert arg.get('description'), f'{path.name}: argument {arg.get("name")} says nothing'
    used = set(VAR.findall(path.read_text()))
    assert used <= set(args), f'{path.name} uses undeclared {sorted(used - set(args))}'


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_nodes_are_this_packages_executables_with_parameters_they_declare(path):
    scripts = _scripts()
    declared = _node_parameters()
    root = ET.parse(path).getroot()
    args = _args(root)
    for node in root.iter('node'):
        if node.get('pkg') == LIFECYCLE_MANAGER:
            continue                # test_a_lifecycle_manager_manages_this_files_managed_nodes
        assert node.get('pkg') == 'dyngrid_ros'
        assert node.get('exec') in scripts, f'{path.name}: no executable {node.get("exec")}'
        name = node.get('name')
        assert name in declared, f'{path.name}: node {name} is not one of this package'
        for param in node.findall('param'):
            if param.get('from') is not None:
                # The default file is installed, and its parameters are for this node.
                params = _installed(_defaults(param.get('from'), args))
                content = yaml.safe_load(params.read_text())
                # One section, for the node under any namespace (rcl's /**/name).
                assert list(content) == [f'/**/{name}'], f'{params.name} is not for {name}'
                unknown = _flat(content[f'/**/{name}']['ros__parameters']) - declared[name]
                assert not unknown, f'{params.name}: {name} does not declare {unknown}'
            else:
                assert param.get('name') in declared[name], (
                    f'{path.name}: {name} does not declare {param.get("name")}')


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_includes_pass_only_arguments_the_included_file_declares(path):
    root = ET.parse(path).getroot()
    for include in root.iter('include'):
        included = ET.parse(_installed(include.get('file'))).getroot()
        passed = {arg.get('name') for arg in include.findall('arg')}
        assert passed <= set(_args(included)), (
            f'{path.name} passes {sorted(passed - set(_args(included)))} to '
            f'{include.get("file")}, which does not declare them')


def test_the_mapper_launch_gives_the_rule_after_the_file_so_that_it_wins():
    root = ET.parse(REPO / 'launch' / 'mapper.launch.xml').getroot()
    node = root.find('node')
    order = [p.get('from') and 'file' or p.get('name') for p in node.findall('param')]
    assert order.index('file') < order.index('rule')
    assert _args(root)['rule'] == 'differential'


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_a_lifecycle_manager_manages_this_files_managed_nodes(path):
    root = ET.parse(path).getroot()
    managers = [n for n in root.iter('node') if n.get('pkg') == LIFECYCLE_MANAGER]
    ours = {n.get('name'): n.get('exec') for n in root.iter('node')
            if n.get('pkg') == 'dyngrid_ros'}
    for manager in managers:
        assert manager.get('exec') == 'lifecycle_manager'
        # Optional: without nav2, lifecycle_manager:=false leaves it out.
        assert VAR.fullmatch(manager.get('if') or '')
        params = {p.get('name'): p.get('value') for p in manager.findall('param')}
        names = yaml.safe_load(params['node_names'])
        assert names and set(names) <= set(ours), f'{path.name}: it manages {names}'
        assert all(ours[name].endswith('_managed') for name in names), ours
        # The nodes keep no bond (nav2's heartbeat): with a bond timeout it would fail them.
        assert float(params['bond_timeout']) == 0.0
    if any(e.endswith('_managed') for e in ours.values()):
        assert path.name == 'managed.launch.xml' and managers


def test_the_managed_launch_file_exists_and_gives_the_rule_after_the_files():
    root = ET.parse(REPO / 'launch' / 'managed.launch.xml').getroot()
    mapper = next(n for n in root.iter('node') if n.get('name') == 'dyngrid_mapper')
    assert mapper.get('exec') == 'mapper_managed'
    order = [p.get('from') and 'file' or p.get('name') for p in mapper.findall('param')]
    assert order.count('file') == 2 and order.index('rule') > 1
