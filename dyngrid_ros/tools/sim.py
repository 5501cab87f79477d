"""
``dyngrid sim``: the closed-loop simulator as a live ROS node, driven by ``cmd_vel``.

See :mod:`dyngrid_ros.sim.node`. With ``mapper`` and ``avoider`` (both with
``use_sim_time:=true``) it closes the loop over DDS::

    dyngrid sim --scene cluttered --clock
    mapper --ros-args -p use_sim_time:=true
    avoider --ros-args -p use_sim_time:=true

This module imports no ROS (the node does, when it runs), so that ``dyngrid
--help`` works without it.
"""

from __future__ import annotations

import argparse
import textwrap
from typing import Any

from dyngrid_ros.sim.drive_scenes import DRIVE_SCENES
from dyngrid_ros.tools import argtypes

__all__ = ['add_arguments', 'register', 'run']

EXAMPLE = ('  dyngrid sim --scene cluttered --clock\n'
           '  mapper --ros-args -p use_sim_time:=true\n'
           '  avoider --ros-args -p use_sim_time:=true')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the simulator's options (``dyngrid sim``)."""
    parser.add_argument('--scene', required=True, choices=list(DRIVE_SCENES),
                        help='the scene (see dyngrid drive --help)')
    parser.add_argument('--seed', type=argtypes.seed, default=0, metavar='K',
                        help='seed of the scene and of the sonar noise (default 0)')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock (simulated time) for use_sim_time:=true nodes')
    parser.add_argument('--rate', type=argtypes.positive_up_to(100.0), default=1.0, metavar='X',
                        help='simulated seconds per wall second, with --clock (default 1)')
    parser.add_argument('--duration', type=argtypes.positive_up_to(86_400.0, 'seconds'),
                        default=None, metavar='S',
                        help="seconds of simulated time (default: the scene's, 60)")
    parser.add_argument('--no-goal', dest='goal', action='store_false',
                        help="do not publish the scene's goal on goal_pose")
    parser.add_argument('--exit', action='store_true',
                        help='exit when the scene ends or the goal is reached')


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'sim', help='the simulator as a live ROS node (sonar, odom, /clock, ground_truth) '
                    'driven by cmd_vel',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "The closed-loop simulator (dyngrid drive's) as a live ROS node: sonar_0..15, "
            'odom, /clock (with --clock), ground_truth and goal_pose out, cmd_vel in. With '
            'the mapper and the avoider, both on use_sim_time:=true, it closes the loop over '
            'DDS:', 79) + '\n\n' + EXAMPLE)
    add_arguments(parser)
    # An option, not a positional: argparse takes a positional REMAINDER that
    # starts with an option (--ros-args) for an unknown option.
    parser.add_argument('--ros-args', dest='ros_args', nargs=argparse.REMAINDER, default=[],
                        metavar='ARG', help='ROS arguments of the node, the rest of the line '
                        '(remappings, namespace: --ros-args -r __ns:=/robot1)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dyngrid_ros.sim.node import run as run_node
    return run_node(args, list(args.ros_args))
