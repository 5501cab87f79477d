"""``dyngrid simulate``: write a synthetic sonar log of a scene as an MCAP rosbag2."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
import time

from dyngrid_ros.data_io.bagio import BagError
from dyngrid_ros.sim.scenes import SCENES
from dyngrid_ros.sim.simulator import MAX_DURATION, simulate
from dyngrid_ros.tools import argtypes

__all__ = ['register', 'run']


def _fov(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (0 < value < math.pi):
        raise argparse.ArgumentTypeError(f'{text} is out of range (0, pi) radians')
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    scenes = '\n'.join(textwrap.fill(f'{spec.description} (default {spec.default_duration:g} s)',
                                     79, initial_indent=f'  {name:14s}',
                                     subsequent_indent=' ' * 16)
                       for name, spec in SCENES.items())
    parser = subparsers.add_parser(
        'simulate', help='write a synthetic sonar log of a scene as an MCAP rosbag2',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            'Simulate a Pioneer 3-DX with its 16-sonar ring in a 2-D world and write '
            '/sonar_0 ... /sonar_15 (sensor_msgs/msg/Range, fired on the firmware schedule), '
            '/odom (nav_msgs/msg/Odometry, 20 Hz) and /ground_truth '
            '(nav_msgs/msg/OccupancyGrid of the true occupancy around the robot, 2 Hz by '
            'default) to a rosbag2 directory with MCAP storage that ros2 bag play plays. '
            'The same seed gives the same bag.', 79) + '\n\nscenes:\n' + scenes)
    parser.add_argument('--scene', required=True, choices=list(SCENES),
                        help='the scene to simulate')
    parser.add_argument('--duration', type=argtypes.positive_up_to(MAX_DURATION, 'seconds'),
                        default=None, metavar='S',
                        help="seconds of log (default: the scene's)")
    parser.add_argument('--seed', type=argtypes.seed, default=0, metavar='K',
                        help='random seed of the sonar noise and odometry drift (default 0)')
    parser.add_argument('--fov', type=_fov, default=None, metavar='RAD',
                        help='field of view of the transducers in radians (default 0.5236, '
                             'a Pioneer 3; 0.2618 for a Pioneer 2)')
    parser.add_argument('--drift', action='store_true',
                        help='odometry drifts from the true pose (scale errors and noise)')
    parser.add_argument('--rosaria', action='store_true',
                        help='write the sonar as the ROS 1 driver RosAria publishes it: one '
                             'sensor_msgs/PointCloud per 100 ms cycle on /RosAria/sonar '
                             "holding each transducer's last range (stale repeats until it "
                             'fires again), odometry on /RosAria/pose at 10 Hz')
    parser.add_argument('--front-only', action='store_true',
                        help='only the 8 front sonars fire (no /sonar_8 ... /sonar_15; with '
                             '--rosaria the rear points lie at the origin)')
    parser.add_argument('--gt-rate', type=argtypes.positive_up_to(100.0, 'Hz'), default=2.0,
                        metavar='HZ',
                        help='ground truth rate (default 2 Hz)')
    parser.add_argument('--gt-resolution', type=argtypes.positive_up_to(1.0, 'm'), default=0.05,
                        metavar='M',
                        help='ground truth cell size (default 0.05 m)')
    parser.add_argument('--gt-size', type=argtypes.positive_up_to(100.0, 'm'), default=10.0,
                        metavar='M',
                        help='side of the square ground truth window around the robot '
                             '(default 10 m)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace the output bag if it exists')
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='the rosbag2 directory to write (must not exist)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    show = sys.stderr.isatty()
    started = time.monotonic()

    def progress(fraction: float) -> None:
        print(f'\rsimulate {args.scene}: {100 * fraction:3.0f}%', end='', file=sys.stderr,
              flush=True)

    try:
        summary = simulate(args.out, args.scene, duration=args.duration, seed=args.seed,
                           fov=args.fov, drift=args.drift, overwrite=args.overwrite,
                           gt_rate=args.gt_rate, gt_resolution=args.gt_resolution,
                           gt_size=args.gt_size,
                           sonar_format='rosaria' if args.rosaria else 'range',
                           front_only=args.front_only,
                           progress=progress if show else None)
    except (BagError, ValueError) as error:
        if show:
            print(file=sys.stderr)
        print(f'dyngrid simulate: error: {error}', file=sys.stderr)
        return 1
    if show:
        print(file=sys.stderr)
    counts = summary['counts']
    if args.rosaria:
        sonar = (f"{counts['/RosAria/sonar']} sonar clouds "
                 f"({100 * summary['repeat_fraction']:.0f} % of the values repeats)")
        odom = counts['/RosAria/pose']
    else:
        readings = sum(n for t, n in counts.items() if t.startswith('/sonar_'))
        sonar = f'{readings} sonar readings'
        odom = counts['/odom']
    print(f"wrote {summary['path']}: {summary['scene']}, {summary['duration']:g} s, "
          f'{sonar}, {odom} odometry, '
          f"{counts['/ground_truth']} ground truth, {summary['size_bytes'] / 1e6:.2f} MB "
          f'in {time.monotonic() - started:.1f} s')
    return 0
