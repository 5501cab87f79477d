"""``mapper --help`` explains the node instead of starting it."""

from __future__ import annotations

import subprocess

from dyngrid_ros.config import NODE_PARAMETERS
import pytest

pytest.importorskip('rclpy')

from dyngrid_ros.node import main  # noqa: E402, I100
from processes import command  # noqa: E402


def test_help_lists_the_interface_and_every_parameter(capsys):
    assert main(['--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: mapper')
    for name in ('local_map', '/diagnostics', '~/clear', 'sonar_0', 'odom'):
        assert name in out
    for name, info in NODE_PARAMETERS.items():
        line = next(line for line in out.splitlines() if line.startswith(f'  {name} = '))
        assert info.spec.description in line
    assert '  size = 10.0:' in out and "  rule = 'differential':" in out


def test_help_of_the_console_script_exits_at_once(ros_env):
    done = subprocess.run(command('mapper') + ['-h'], env=ros_env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0
    assert 'majority.memory = 10' in done.stdout
    assert '--ros-args' in done.stdout.splitlines()[0]
