"""
One vocabulary: the node and every tool refuse the same input in the same words.

The same params file, the same ``-p NAME:=VALUE`` and ``--param NAME=VALUE``,
the same option names for the same things, and sonar topics in ring order.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from dyngrid_ros.data_io.bagio import BagWriter, ODOMETRY, odometry_msg, RANGE, range_msg
from dyngrid_ros.tools.cli import build_parser, main
from dyngrid_ros.tools.compare import parse_rules
import pytest
from scene_bags import scene_bag

MAPPER = [sys.executable, '-m', 'dyngrid_ros.nodes.mapper']


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _node_refusal(env: dict[str, str], *ros_args: str) -> str:
    """Start the node with ``ros_args``; give its one-line refusal (it must end with 2)."""
    done = subprocess.run([*MAPPER, '--ros-args', *ros_args], env=env, capture_output=True,
                          text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, (done.returncode, done.stderr)
    prefix = 'dyngrid_mapper: error: '
    assert lines[0].startswith(prefix), lines[0]
    return lines[0][len(prefix):]


def _tool_refusal(capsys, command: str, *argv: str) -> str:
    status, _, err = _run(capsys, command, *argv)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, (status, err)
    prefix = f'dyngrid {command}: error: '
    assert lines[0].startswith(prefix), lines[0]
    return lines[0][len(prefix):]


def _ring_bag(path: Path, names: list[str], odom: str) -> Path:
    """Write a few seconds of a ring under other names (a robot's namespace)."""
    with BagWriter(path) as writer:
        for topic in names:
            writer.add_topic(topic, RANGE)
        writer.add_topic(odom, ODOMETRY)
        for k in range(30):
            t = 10**12 + k * 10**8
            writer.write(odom, t, odometry_msg(t, 0.0, 0.0, 0.0, 0.0, 0.0))
            topic = names[k % len(names)]
            writer.write(topic, t, range_msg(t, topic, 1.5, 0.5, 0.1, 5.0))
    return path


@pytest.mark.ros
def test_a_misspelt_params_file_is_refused_in_the_same_words_by_the_node_and_every_tool(
        ros_env, capsys, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**/dyngrid_mapper:\n  ros__parameters:\n    resolutoin: 0.1\n')
    node = _node_refusal(ros_env, '--params-file', str(params))
    assert node.startswith('unknown parameter resolutoin (did you mean resolution?): refused')
    assert 'pioneer16.yaml' in node
    bag = str(tmp_path / 'no_bag_needed')
    for command, argv in (('process', [bag, '--out', str(tmp_path / 'out')]),
                          ('compare', [bag]),
                          ('convert', [bag, '--out', str(tmp_path / 'out')])):
        assert _tool_refusal(capsys, command, *argv, '--params-file', str(params)) == node


@pytest.mark.ros
def test_a_rule_parameter_without_its_rule_gets_the_same_guess_from_the_node_and_the_tools(
        ros_env, capsys, tmp_path):
    node = _node_refusal(ros_env, '-p', 'memory:=12')
    assert 'unknown parameter memory (did you mean majority.memory?)' in node
    bag = str(tmp_path / 'no_bag_needed')
    assert _tool_refusal(capsys, 'process', bag, '--metrics', str(tmp_path / 'm.json'),
                         '--param', 'memory=12') == node
    assert _tool_refusal(capsys, 'drive', '--scene', 'open', '--rule', 'majority',
                         '--param', 'memory=12') == node


def test_the_refusal_lists_a_bags_ring_in_numeric_order_and_text_order_is_refused(
        capsys, tmp_path):
    names = [f'/robot1/sonar_{i}' for i in range(16)]
    bag = _ring_bag(tmp_path / 'robot1', names, '/robot1/odom')
    status, _, err = _run(capsys, 'process', str(bag), '--metrics', str(tmp_path / 'm.json'))
    assert status == 1
    listed = err.partition('its topics: ')[2]
    assert listed.startswith(', '.join(['/robot1/odom'] + names[:11])), err
    # The bag's topics as a shell lists them, pasted in: each reading would go to the wrong pose.
    text_order = sorted(names)
    argv = ['process', str(bag), '--metrics', str(tmp_path / 'm.json'),
            '--odom-topic', '/robot1/odom', '--sonar-topics', *text_order]
    refusal = _tool_refusal(capsys, *argv)
    assert refusal.startswith('--sonar-topics: /robot1/sonar_10 is name 3 of the list where '
                              'ring order has /robot1/sonar_2'), refusal
    assert 'expected the numeric order /robot1/sonar_0, /robot1/sonar_1, /robot1/sonar_2' \
           in refusal and '--any-order' in refusal
    # In ring order it runs; so it does out of order when insisted on.
    assert _run(capsys, *argv[:-16], *names)[0] == 0
    argv[argv.index(str(tmp_path / 'm.json'))] = str(tmp_path / 'm2.json')
    assert _run(capsys, *argv, '--any-order')[0] == 0
    for command in ('compare', 'convert'):
        extra = ['--out', str(tmp_path / 'c')] if command == 'convert' else []
        refusal = _tool_refusal(capsys, command, str(bag), *extra, '--sonar-topics', *text_order)
        assert refusal.startswith('--sonar-topics: /robot1/sonar_10 is name 3'), refusal


def test_out_is_needed_only_where_a_bag_is_wanted(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, out, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--metrics',
                            str(tmp_path / 'm.json'))
    assert status == 0, err
    assert (tmp_path / 'm.json').exists() and sorted(p.name for p in tmp_path.iterdir()) == [
        'm.json']
    refusal = _tool_refusal(capsys, 'process', str(bag))
    assert refusal.startswith('nothing to write: give --out OUTBAG')


@pytest.mark.parametrize('given', [['majority,markov'], ['majority', 'markov'],
                                   ['majority,', 'markov']])
def test_rules_are_taken_with_commas_or_spaces(given):
    assert parse_rules(given) == ['majority', 'markov']
    args = build_parser().parse_args(['bench', '--rules', *given])
    assert args.rules == given
    assert build_parser().parse_args(['compare', 'bag', '--rules', *given]).rules == given


def test_an_unknown_rule_is_refused_with_a_guess(capsys):
    refusal = _tool_refusal(capsys, 'compare', 'bag', '--rules', 'majority', 'markow')
    assert "--rules 'majority markow' is not allowed (did you mean markov?)" in refusal
    assert _tool_refusal(capsys, 'bench', '--rules', 'majority,markow').startswith(
        "--rules 'majority,markow' is not allowed (did you mean markov?)")


@pytest.mark.parametrize('command', ['process', 'compare', 'convert', 'play'])
def test_the_same_things_have_the_same_option_names(command):
    parser = build_parser()
    base = [command, 'bag'] + (['--out', 'o'] if command == 'convert' else [])
    new = parser.parse_args(base + ['--cloud-topic', '/c'])
    old = parser.parse_args(base + ['--sonar-topic', '/c'])
    assert new.cloud_topic == old.cloud_topic == '/c'
    if command != 'play':
        args = parser.parse_args(base + ['--sonar-topics', '/a', '/b', '--axis-tolerance', '7'])
        assert args.sonar_topics == ['/a', '/b'] and args.axis_tolerance == 7.0
    if command == 'convert':
        old = parser.parse_args(base + ['--range-topics', '/a', '/b', '--tolerance', '7'])
        assert old.sonar_topics == ['/a', '/b'] and old.axis_tolerance == 7.0
        assert parser.parse_args(base).axis_tolerance == 10.0
