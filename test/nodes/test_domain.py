"""
``ROS_DOMAIN_ID`` outside 0-232, or not a number: one line and a non-zero exit, before DDS.

Without the check the mapper prints Fast DDS's "Calculated port number is too
high" and exits 1 for 233 and above, and runs on domain 0 for ``-1``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
import subprocess

from dyngrid_ros.nodes.domain import check_domain_id, domain_id, DomainIdError, MAX_DOMAIN_ID
import pytest

from processes import command  # noqa: I100 - the tests' own helpers

BAD = ['233', '300', '-1', 'abc', '1.5', '0x10', '7 7']


@pytest.mark.parametrize('value, expected', [('0', 0), ('232', 232), (' 7 ', 7), (42, 42)])
def test_a_domain_id_from_0_to_232(value, expected):
    assert domain_id(value) == expected
    assert MAX_DOMAIN_ID == 232


@pytest.mark.parametrize('value', BAD + [''])
def test_a_bad_domain_id_is_refused_in_one_line_naming_it(value):
    with pytest.raises(DomainIdError) as error:
        domain_id(value, '--domain-id')
    text = str(error.value)
    assert '\n' not in text and text.startswith('--domain-id=')
    assert value.strip() in text and 'from 0 to 232' in text


def test_the_environment_unset_or_empty_is_the_default_domain():
    assert check_domain_id({}) is None
    assert check_domain_id({'ROS_DOMAIN_ID': ''}) is None
    assert check_domain_id({'ROS_DOMAIN_ID': '17'}) == 17
    with pytest.raises(DomainIdError, match='ROS_DOMAIN_ID=233'):
        check_domain_id({'ROS_DOMAIN_ID': '233'})


def _refused(argv: list[str], env: dict[str, str], value: str, cwd: Path) -> None:
    result = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True,
                            timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(lines) == 1 and 'error:' in lines[0] and value in lines[0], result.stderr
    assert 'RTPS' not in result.stdout and 'Calculated port' not in result.stdout


@pytest.mark.parametrize('value', ['300', 'abc', '-1'])
def test_the_mapper_refuses_a_bad_domain(value, ros_env, tmp_path):
    _refused(command('mapper'), dict(ros_env, ROS_DOMAIN_ID=value), f'ROS_DOMAIN_ID={value}',
             tmp_path)


TOOLS = [
    (['play', 'any.bag'], 'ROS_DOMAIN_ID'),
    (['demo', '--out', 'never'], 'ROS_DOMAIN_ID'),
    (['bench', '--live', '--domain-id', '{value}', '--duration', '1'], '--domain-id'),
]


@pytest.mark.tools
@pytest.mark.parametrize('argv, name', TOOLS)
def test_the_tools_that_open_dds_refuse_a_bad_domain(argv, name, ros_env, tmp_path):
    value = '300'
    env = dict(ros_env, ROS_DOMAIN_ID=value)
    args = [a.format(value=value) for a in argv]
    _refused(command('dyngrid') + args, env, f'{name}={value}', tmp_path)
    assert not (tmp_path / 'never').exists()


@pytest.mark.skipif(importlib.util.find_spec('rosbags') is not None,
                    reason='the tools are installed here (the stock profile has no rosbags)')
def test_without_the_tools_dependencies_dyngrid_says_so_in_one_line():
    result = subprocess.run(command('dyngrid') + ['--help'], capture_output=True, text=True,
                            timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 1
    assert len(lines) == 1 and 'rosbags is not installed' in lines[0] and 'venv' in lines[0]
