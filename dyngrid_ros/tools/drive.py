"""
``dyngrid drive``: closed-loop runs that score each rule by what the robot hits.

The simulator, the mapper and the avoider's VFH+ planner stepped together on
simulated time (:mod:`dyngrid_ros.evaluation.closed_loop`). Per run: goal reached or not, time
to goal, collisions with static structure and with people or doors, minimum
clearance, time stopped. ``--rule all`` runs every rule of the package (the
``nav2`` baseline among them when the package has it) and the reference
``ground_truth``: the same planner fed the true occupancy grid.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
import time
from typing import Any, Sequence

from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.bagio import BagError
from dyngrid_ros.evaluation.closed_loop import DriveResult, GROUND_TRUTH, run_drive, summarize
from dyngrid_ros.sim.drive_scenes import DRIVE_SCENES
from dyngrid_ros.sim.stepper import RobotParams
from dyngrid_ros.tools import argtypes
from dyngrid_ros.tools.process import build_config, make_output_directory, parse_param

__all__ = ['main', 'register', 'report', 'rule_names', 'run', 'seed_count', 'table', 'targets']

#: The most seeds one call runs.
MAX_SEEDS = 1000


def seed_count(text: str) -> int:
    """Parse a number of seeds (argparse type): an integer in [1, MAX_SEEDS]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if not 1 <= value <= MAX_SEEDS:
        raise argparse.ArgumentTypeError(f'{text} is out of range [1, {MAX_SEEDS}]')
    return value


def _gif(text: str) -> str:
    if not text.lower().endswith('.gif'):
        raise argparse.ArgumentTypeError(f'{text!r} is not a .gif file name')
    return text


def rule_names() -> list[str]:
    """Every rule of the package, then the ground-truth reference."""
    return [*RULES, GROUND_TRUTH]


def register(subparsers: Any) -> None:
    scenes = '\n'.join(textwrap.fill(info.description, 79, initial_indent=f'  {name:12s}',
                                     subsequent_indent=' ' * 14)
                       for name, info in DRIVE_SCENES.items())
    parser = subparsers.add_parser(
        'drive', help='closed-loop runs: simulator + mapper + VFH+ avoider, scored by what '
                      'the robot hits',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(' '.join(__doc__.split('\n\n')[1].split()), 79)
        + '\n\nscenes:\n' + scenes)
    parser.add_argument('--scene', required=True, choices=[*DRIVE_SCENES, 'all'],
                        help='the scene, or all of them (one table each)')
    parser.add_argument('--rule', required=True, choices=[*rule_names(), 'all'],
                        help=f'the map rule, {GROUND_TRUTH} (the planner fed the true grid), '
                             'or all of them')
    parser.add_argument('--seeds', type=seed_count, default=1, metavar='N',
                        help='runs per rule and scene, seeds K .. K+N-1 (default 1)')
    parser.add_argument('--seed', type=argtypes.seed, default=0, metavar='K',
                        help='the first seed (default 0)')
    parser.add_argument('--duration', type=argtypes.positive_up_to(3600.0, 'seconds'),
                        default=None, metavar='S',
                        help="seconds before a run gives up (default: the scene's, 60)")
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a mapper parameter (majority.memory=12), a planner one '
                             "(vfh.max_speed=0.3) or the robot's (robot.max_speed=0.8); "
                             'repeatable')
    parser.add_argument('--json', action='store_true',
                        help='print every run and the summaries as JSON')
    parser.add_argument('--render', type=_gif, metavar='FILE.gif',
                        help='draw the first run (first rule, first seed, first scene): the '
                             'map beside the ground truth, with the robot')
    parser.set_defaults(func=run)


def _split_params(texts: Sequence[str]) -> tuple[list[str], dict[str, Any], dict[str, Any]]:
    mapper, vfh, robot = [], {}, {}
    for text in texts:
        name, value = parse_param(text)
        if name.startswith('vfh.'):
            vfh[name[4:]] = value
        elif name.startswith('robot.'):
            robot[name[6:]] = value
        else:
            mapper.append(text)
    return mapper, vfh, robot


def _planner_factory(vfh: dict[str, Any]) -> Any:
    from dyngrid_ros.core.vfh import VFHParams, VFHPlanner
    params = VFHParams.from_mapping(vfh)
    return lambda: VFHPlanner(params)


def run(args: argparse.Namespace) -> int:
    mapper_params, vfh, robot_values = _split_params(args.param)
    config = build_config(params=mapper_params)
    robot = RobotParams.from_mapping(robot_values)
    planner = _planner_factory(vfh)
    if args.render:
        try:
            make_output_directory('--render', args.render)
        except BagError as error:
            print(f'dyngrid drive: error: {error}', file=sys.stderr)
            return 1
    scenes = list(DRIVE_SCENES) if args.scene == 'all' else [args.scene]
    rules = rule_names() if args.rule == 'all' else [args.rule]
    seeds = range(args.seed, args.seed + args.seeds)
    show = sys.stderr.isatty()
    results: list[DriveResult] = []
    frames: list[Any] | None = [] if args.render else None
    started = time.monotonic()
    total = len(scenes) * len(rules) * len(seeds)
    for scene in scenes:
        for rule in rules:
            for seed in seeds:
                record = frames if frames is not None and not results else None
                results.append(run_drive(scene, rule, seed, config=config, planner=planner,
                                         robot=robot, duration=args.duration, record=record))
                if show:
                    print(f'\rdyngrid drive: {len(results)}/{total} runs', end='',
                          file=sys.stderr, flush=True)
    if show:
        print(file=sys.stderr)
    summaries = {scene: {rule: summarize([r for r in results
                                          if r.scene == scene and r.rule == rule])
                         for rule in rules} for scene in scenes}
    if args.json:
        print(json.dumps({'runs': [r.as_dict() for r in results], 'summaries': summaries,
                          'seeds': list(seeds), 'wall_time': time.monotonic() - started},
                         indent=2, default=_json_value))
    else:
        print(report(summaries, list(seeds), config.rule))
        print(f'{len(results)} runs in {time.monotonic() - started:.1f} s')
    if frames:
        from dyngrid_ros.evaluation.render import render_gif
        first = results[0]
        try:
            render_gif(args.render, frames,
                       title=f'{first.scene}: {first.rule} map (seed {first.seed})')
        except OSError as error:
            print(f'dyngrid drive: error: cannot write {args.render}: '
                  f'{error.strerror or error}', file=sys.stderr)
            return 1
        print(f'wrote {args.render} ({len(frames)} frames)', file=sys.stderr)
    return 0


def report(summaries: dict[str, dict[str, dict[str, Any]]], seeds: Sequence[int],
           default: str) -> str:
    """Format every scene's table, then the targets for ``default`` if the reference ran."""
    parts = []
    for scene, rows in summaries.items():
        first = f' from {seeds[0]}' if seeds else ''
        parts.append(f'scene {scene}: {len(seeds)} seed(s){first}, '
                     f'{DRIVE_SCENES[scene].description}\n{table(rows)}\n')
    rules = set.intersection(*(set(rows) for rows in summaries.values())) if summaries else set()
    if default in rules and GROUND_TRUTH in rules:
        parts.append('\n'.join(targets(summaries, default)) + '\n')
    return '\n'.join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the tables of a ``dyngrid drive --json`` output again (``make drive-table``)."""
    parser = argparse.ArgumentParser(prog='python -m dyngrid_ros.tools.drive',
                                     description=main.__doc__)
    parser.add_argument('json', help='the output of dyngrid drive --json')
    args = parser.parse_args(argv)
    try:
        with open(args.json, encoding='utf-8') as f:
            data = json.load(f)
        summaries, seeds = data['summaries'], data['seeds']
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f'error: cannot read {args.json}: {e}', file=sys.stderr)
        return 2
    for rows in summaries.values():
        for s in rows.values():
            if s.get('min_clearance') is None:
                s['min_clearance'] = math.nan
    from dyngrid_ros.core.config import MapperConfig
    print(report(summaries, seeds, MapperConfig().rule), end='')
    return 0


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f'cannot write {type(value).__name__} as JSON')


def targets(summaries: dict[str, dict[str, dict[str, Any]]], rule: str) -> list[str]:
    """
    Check the issue's figures for ``rule`` against the ground-truth reference.

    Over every scene: no collision with static structure in any run; the goal
    reached in at least 95 % of the runs; per scene, collisions with people and
    doors no more than the reference's plus one in twenty runs.
    """
    runs = sum(s[rule]['runs'] for s in summaries.values())
    static = sum(s[rule]['collisions_static'] for s in summaries.values())
    static_runs = sum(s[rule]['runs_with_static_collision'] for s in summaries.values())
    reached = sum(s[rule]['reached'] for s in summaries.values())
    share = 100 * reached / max(1, runs)
    lines = [f'targets for {rule} (the rule of these runs) over {runs} runs:',
             f'  no collision with static structure: {static} in {static_runs} runs '
             f"{'met' if static == 0 else 'MISSED'}",
             f'  goal reached in >= 95 % of runs: {reached}/{runs} = {share:.0f} % '
             f"{'met' if reached >= 0.95 * runs else 'MISSED'}"]
    for scene, s in summaries.items():
        n = s[rule]['runs']
        allowed = s[GROUND_TRUTH]['collisions_dynamic'] + n / 20
        have = s[rule]['collisions_dynamic']
        lines.append(f'  {scene}: people/doors {have} <= {GROUND_TRUTH} '
                     f"{s[GROUND_TRUTH]['collisions_dynamic']} + {n / 20:g}: "
                     f"{'met' if have <= allowed else 'MISSED'}")
    return lines


def table(summaries: dict[str, dict[str, Any]]) -> str:
    """Format one scene's summaries (rule -> :func:`~.closed_loop.summarize`)."""
    head = ('rule', 'reached', 'time s', 'hit static', 'hit people/doors', 'min clear m',
            'stopped s', 'cpu s')
    rows = []
    for rule, s in summaries.items():
        name = {GROUND_TRUTH: f'{GROUND_TRUTH} (ref)', 'nav2': 'nav2 (baseline)'}.get(rule, rule)
        time_text = 'never' if s['time_to_goal_median'] is None else \
            f"{s['time_to_goal_median']:.1f}"
        rows.append((name, f"{s['reached']}/{s['runs']}", time_text,
                     f"{s['collisions_static']} in {s['runs_with_static_collision']}",
                     f"{s['collisions_dynamic']} in {s['runs_with_dynamic_collision']}",
                     f"{s['min_clearance']:.2f}", f"{s['time_stopped_mean']:.1f}",
                     f"{s['cpu_time_mean']:.2f}"))
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    lines = ['  '.join(h.ljust(w) if i == 0 else h.rjust(w)
                       for i, (h, w) in enumerate(zip(head, widths))),
             '  '.join('-' * w for w in widths)]
    for r in rows:
        lines.append('  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))))
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
