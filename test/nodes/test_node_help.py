"""``mapper --help`` explains the node instead of starting it."""

from __future__ import annotations

from pathlib import Path
import subprocess

from dyngrid_ros.core.config import NODE_PARAMETERS, PARAMETER_GROUPS, SONAR_MODEL
from dyngrid_ros.nodes.mapper import main
from processes import command
import pytest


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
    # What it says config/pioneer16.yaml lists, the file lists.
    from dyngrid_ros.core.config import load_params_file
    from dyngrid_ros.data_io.rosaria import CLOUD_NODE_PARAMETERS
    listed = set(load_params_file(Path(__file__).resolve().parents[2] / 'config' /
                                  'pioneer16.yaml'))
    assert "lists all but the sonar cloud ones and the sonar model's" in out
    # sonar_frames: an empty list, which has no type in a ROS parameter file.
    assert listed == set(NODE_PARAMETERS) - set(SONAR_MODEL) - {'sonar_frames'}
    assert not listed & set(CLOUD_NODE_PARAMETERS)


def test_help_groups_the_parameters_as_a_user_meets_them(capsys):
    assert main(['--help']) == 0
    out = capsys.readouterr().out.splitlines()
    headings = [line for line in out if line.startswith(' ') and not line.startswith('  ')
                and line.endswith(':')]
    assert [h.strip() for h in headings] == [f'{h}:' for h, _ in PARAMETER_GROUPS]
    # Every parameter under its own group's heading, the sonar model's last.
    for heading, names in PARAMETER_GROUPS:
        start = out.index(f' {heading}:')
        end = next((i for i in range(start + 1, len(out)) if out[i] in headings or not out[i]),
                   len(out))
        shown = {line.split(' = ')[0].strip() for line in out[start + 1:end]}
        assert set(names) <= shown, heading
    assert "sonar model's" in headings[-1] and 'read-only' in headings[-1]


def test_help_of_the_console_script_exits_at_once(ros_env):
    done = subprocess.run(command('mapper') + ['-h'], env=ros_env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0
    assert 'majority.memory = 10' in done.stdout
    assert '--ros-args' in done.stdout.splitlines()[0]


@pytest.mark.parametrize('argv', [['-p', 'rule:=majority'], ['--bogus', '--ros-args']])
def test_arguments_before_ros_args_are_refused_not_ignored(argv, ros_env):
    # rcl ignores them: `mapper -p rule:=majority` ran the default rule without a word.
    done = subprocess.run(command('mapper') + argv, env=ros_env, capture_output=True,
                          text=True, timeout=20)
    assert done.returncode == 2
    own = ' '.join(argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv)
    assert done.stderr.splitlines() == [
        f'dyngrid_mapper: error: unrecognized argument(s) {own}: ROS arguments '
        '(-p NAME:=VALUE, --params-file FILE, -r FROM:=TO) go after --ros-args']


@pytest.mark.parametrize('ros_args, words', [
    (['--help'], ["unknown ROS argument(s) after --ros-args: '--help'", 'before --ros-args']),
    (['-p', 'rule'], ["'-p rule'"]),
])
def test_ros_arguments_rcl_refuses_are_one_line_of_ours(ros_args, words, ros_env):
    done = subprocess.run(command('mapper') + ['--ros-args', *ros_args], env=ros_env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    ours = [line for line in done.stderr.splitlines() if line.startswith('dyngrid_mapper:')]
    assert len(ours) == 1 and all(w in ours[0] for w in words), done.stderr
    assert '.c:' not in ours[0]         # no source locations of rcl


def test_help_of_the_managed_mapper_says_how_a_lifecycle_manager_drives_it(capsys):
    from dyngrid_ros.nodes.mapper import main_managed

    assert main_managed(['--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: mapper_managed')
    assert 'node_names: [dyngrid_mapper]' in out and '~/change_state' in out
    for words in ('configure checks the parameters', 'deactivate stops (the grid kept)',
                  'cleanup frees the grid'):
        assert words in out
    assert main(['--help']) == 0
    assert '~/change_state' not in capsys.readouterr().out
