"""
``dyngrid drive``: closed-loop runs scored as navigation benchmarks score them.

The simulator, the mapper and the avoider's VFH+ planner stepped together on
simulated time (:mod:`dyngrid_ros.evaluation.closed_loop`), in parallel
across the cores. Per run: success (the goal reached with no collision the
robot is at fault for), timeout, time to goal, path length, SPL, BARN's
score; collisions with static structure and with people or doors, these at
fault (the robot closing on them at more than 0.05 m/s, nuPlan's rule) or
not; the least distance and the least time to collision. Per scene and rule,
totals with 95 % intervals over the seeds (Wilson for rates, Student's t for
means). ``--rule all`` runs every rule of the package (the ``nav2`` baseline
among them) and the two references: ``sonar_truth``, the same planner fed
the true grid where the ring's cones reached in the last second (what a
perfect sonar mapper could know), and ``ground_truth``, fed all of it.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import textwrap
import time
from typing import Any, Sequence

from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.bagio import BagError
from dyngrid_ros.evaluation.closed_loop import (
    DriveResult, GROUND_TRUTH, REFERENCES, run_drive, SONAR_TRUTH, summarize, wilson)
from dyngrid_ros.sim.drive_scenes import DRIVE_SCENES, RANDOM
from dyngrid_ros.sim.stepper import PEDESTRIANS, RobotParams
from dyngrid_ros.tools import argtypes
from dyngrid_ros.tools.process import build_config, make_output_directory, parse_param

__all__ = ['default_jobs', 'main', 'register', 'report', 'rule_names', 'run', 'seed_count',
           'table', 'targets']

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


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if not 1 <= value <= 256:
        raise argparse.ArgumentTypeError(f'{text} is out of range [1, 256]')
    return value


def default_jobs() -> int:
    """Give the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                  # not on Linux
        return max(1, os.cpu_count() or 1)


def _gif(text: str) -> str:
    if not text.lower().endswith('.gif'):
        raise argparse.ArgumentTypeError(f'{text!r} is not a .gif file name')
    return text


def rule_names() -> list[str]:
    """Every rule of the package, then the two references."""
    return [*RULES, *REFERENCES]


def register(subparsers: Any) -> None:
    scenes = '\n'.join(textwrap.fill(info.description, 79, initial_indent=f'  {name:12s}',
                                     subsequent_indent=' ' * 14)
                       for name, info in DRIVE_SCENES.items())
    scenes += '\n' + textwrap.fill(
        'seeded worlds in the manner of BARN: a hall, rooms with doorways and doors, or a '
        'corridor; boxes, pillars, table legs; 0-3 people; a free path from start to goal '
        '(--world N, or one per seed)', 79, initial_indent=f'  {RANDOM:12s}',
        subsequent_indent=' ' * 14)
    parser = subparsers.add_parser(
        'drive', help='closed-loop runs: simulator + mapper + VFH+ avoider, scored by what '
                      'the robot hits',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(' '.join(__doc__.split('\n\n')[1].split()), 79)
        + '\n\nscenes:\n' + scenes)
    parser.add_argument('--scene', required=True, choices=[*DRIVE_SCENES, RANDOM, 'all'],
                        help='the scene; all: every fixed scene (one table each); '
                             f'{RANDOM}: the generated worlds, one per seed unless --world')
    parser.add_argument('--rule', required=True, choices=[*rule_names(), 'all'],
                        help=f'the map rule, {SONAR_TRUTH} (the planner fed the true grid '
                             f'where the sonar cones reached in the last second), '
                             f'{GROUND_TRUTH} (fed all the true grid), or all of them')
    parser.add_argument('--seeds', type=seed_count, default=1, metavar='N',
                        help='runs per rule and scene, seeds K .. K+N-1 (default 1)')
    parser.add_argument('--seed', type=argtypes.seed, default=0, metavar='K',
                        help='the first seed (default 0)')
    parser.add_argument('--world', type=argtypes.seed, default=None, metavar='N',
                        help=f'with --scene {RANDOM}: drive world N with every seed (default: '
                             'world K+i for seed K+i, a new world per seed)')
    parser.add_argument('--pedestrians', choices=PEDESTRIANS, default='blind',
                        help='blind: people walk their keyframes whatever the robot does '
                             '(default); reactive: they see the robot and avoid it (the '
                             'social force model)')
    parser.add_argument('--jobs', type=_jobs, default=None, metavar='J',
                        help=f'runs in parallel (default: the cores, {default_jobs()} here)')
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
                             'map beside the ground truth, with the robot and the people')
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


_WORKER: dict[str, Any] = {}


def _work_init(settings: dict[str, Any]) -> None:
    _WORKER.clear()
    _WORKER.update(settings)


def _work(task: tuple[str, str, int, int | None]) -> DriveResult:
    scene, rule, seed, world = task
    w = _WORKER
    return run_drive(scene, rule, seed, config=w['config'], planner=w['planner'](),
                     robot=w['robot'], duration=w['duration'], pedestrians=w['pedestrians'],
                     world=world)


def run(args: argparse.Namespace) -> int:
    if args.world is not None and args.scene != RANDOM:
        print(f'dyngrid drive: error: --world {args.world} needs --scene {RANDOM} '
              f'(not {args.scene})', file=sys.stderr)
        return 2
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
    tasks = [(scene, rule, seed, args.world if scene == RANDOM else None)
             for scene in scenes for rule in rules for seed in seeds]
    settings = {'config': config, 'planner': planner, 'robot': robot,
                'duration': args.duration, 'pedestrians': args.pedestrians}
    jobs = min(args.jobs or default_jobs(), len(tasks))
    show = sys.stderr.isatty()
    started = time.monotonic()
    frames: list[Any] | None = [] if args.render else None
    results: list[DriveResult | None] = [None] * len(tasks)
    done = 0

    def progress() -> None:
        if show:
            print(f'\rdyngrid drive: {done}/{len(tasks)} runs', end='', file=sys.stderr,
                  flush=True)

    first = 0
    _work_init(settings)
    if frames is not None:                  # the drawn run here, with its snapshots
        scene, rule, seed, world = tasks[0]
        results[0] = run_drive(scene, rule, seed, config=config, planner=planner(),
                               robot=robot, duration=args.duration, record=frames,
                               pedestrians=args.pedestrians, world=world)
        first, done = 1, 1
        progress()
    rest = tasks[first:]
    if jobs <= 1 or len(rest) <= 1:
        for k, task in enumerate(rest):
            results[first + k] = _work(task)
            done += 1
            progress()
    else:
        # Fork: the workers inherit the settings (the planner factory is a closure).
        context = multiprocessing.get_context('fork')
        with context.Pool(jobs, initializer=_work_init, initargs=(settings,)) as pool:
            for k, result in pool.imap_unordered(_indexed, list(enumerate(rest))):
                results[first + k] = result
                done += 1
                progress()
    if show:
        print(file=sys.stderr)
    runs = [r for r in results if r is not None]
    summaries = {scene: {rule: summarize([r for r in runs
                                          if r.scene == scene and r.rule == rule])
                         for rule in rules} for scene in scenes}
    wall = time.monotonic() - started
    meta = {'pedestrians': args.pedestrians, 'world': args.world}
    if args.json:
        print(json.dumps({'runs': [r.as_dict() for r in runs], 'summaries': summaries,
                          'seeds': list(seeds), 'wall_time': wall, 'jobs': jobs, **meta},
                         indent=2, default=_json_value))
    else:
        print(report(summaries, list(seeds), config.rule, **meta))
        print(f'{len(runs)} runs in {wall:.1f} s ({jobs} in parallel)')
    if frames:
        from dyngrid_ros.evaluation.render import render_gif
        first_run = runs[0]
        try:
            render_gif(args.render, frames,
                       title=f'{_scene_title(first_run.scene, first_run.world)}: '
                             f'{first_run.rule} map (seed {first_run.seed}, '
                             f'{args.pedestrians} people)')
        except OSError as error:
            print(f'dyngrid drive: error: cannot write {args.render}: '
                  f'{error.strerror or error}', file=sys.stderr)
            return 1
        print(f'wrote {args.render} ({len(frames)} frames)', file=sys.stderr)
    return 0


def _indexed(item: tuple[int, tuple[str, str, int, int | None]]) -> tuple[int, DriveResult]:
    return item[0], _work(item[1])


def _scene_title(scene: str, world: int | None) -> str:
    return f'{scene} world {world}' if scene == RANDOM and world is not None else scene


def _describe(scene: str, world: int | None) -> str:
    if scene == RANDOM:
        return (f'generated world {world}' if world is not None else
                'generated worlds, one per seed (rooms, halls, corridors; boxes, pillars, '
                'table legs, doors, 0-3 people)')
    return DRIVE_SCENES[scene].description


def report(summaries: dict[str, dict[str, dict[str, Any]]], seeds: Sequence[int],
           default: str, *, pedestrians: str = 'blind', world: int | None = None) -> str:
    """Format every scene's table, then the targets for ``default`` if the references ran."""
    parts = []
    for scene, rows in summaries.items():
        first = f' from {seeds[0]}' if seeds else ''
        parts.append(f'scene {scene}: {len(seeds)} seed(s){first}, {pedestrians} people, '
                     f'{_describe(scene, world)}\n{table(rows)}\n')
    rules = set.intersection(*(set(rows) for rows in summaries.values())) if summaries else set()
    if default in rules and SONAR_TRUTH in rules:
        parts.append('\n'.join(targets(summaries, default, pedestrians=pedestrians)) + '\n')
    parts.append(LEGEND)
    return '\n'.join(parts)


#: What the table's columns are.
LEGEND = textwrap.dedent("""\
    success: goal reached with no static contact and no contact at fault (95 % Wilson
    interval); time, SPL, BARN, least TTC: mean +- half the 95 % interval (Student's t)
    over the runs (time over those that reached the goal; least TTC capped at 60 s);
    static, at fault, not at fault: contacts in runs (95 % Wilson interval of the share of
    runs with any); at fault: the robot closing on the person or door at > 0.05 m/s at
    touch; min dist: the least clearance of any run (negative: something walked into it).
    """)


def main(argv: Sequence[str] | None = None) -> int:
    """
    Print the tables of ``dyngrid drive --json`` outputs again (``make drive-table``).

    Outputs of the same seeds and pedestrians (one rule each, say) are merged
    into one table per scene, the rules in the order given.
    """
    parser = argparse.ArgumentParser(prog='python -m dyngrid_ros.tools.drive',
                                     description=main.__doc__)
    parser.add_argument('json', nargs='+', help='outputs of dyngrid drive --json')
    args = parser.parse_args(argv)
    from dyngrid_ros.core.config import MapperConfig
    groups: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = {}
    for path in args.json:
        try:
            with open(path, encoding='utf-8') as f:
                data = json.load(f)
            summaries, seeds = data['summaries'], list(data['seeds'])
            key = (tuple(seeds), data.get('pedestrians', 'blind'), data.get('world'))
            merged = groups.setdefault(key, {})
            for scene, rows in summaries.items():
                merged.setdefault(scene, {}).update(rows)
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            print(f'error: cannot read {path}: {e}', file=sys.stderr)
            return 2
    for (seeds, pedestrians, world), summaries in groups.items():
        print(report(summaries, seeds, MapperConfig().rule, pedestrians=pedestrians,
                     world=world), end='')
    return 0


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f'cannot write {type(value).__name__} as JSON')


def _num(value: Any) -> float:
    return math.nan if value is None else float(value)


def _difference(a: dict[str, Any], b: dict[str, Any]) -> tuple[float, float, float]:
    # Newcombe's interval (hybrid Wilson score) of the difference of two rates a - b.
    p1, l1, u1 = _num(a['rate']), _num(a['low']), _num(a['high'])
    p2, l2, u2 = _num(b['rate']), _num(b['low']), _num(b['high'])
    d = p1 - p2
    return (d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2),
            d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2))


def _points(share: float) -> str:
    value = int(round(100 * share))
    return f'{value:+d}' if value else '0'


def _pct(rate: dict[str, Any]) -> str:
    return (f"{100 * _num(rate['rate']):.0f} % ({100 * _num(rate['low']):.0f}-"
            f"{100 * _num(rate['high']):.0f})")


def targets(summaries: dict[str, dict[str, dict[str, Any]]], rule: str, *,
            pedestrians: str = 'blind') -> list[str]:
    """
    Check the figures for ``rule`` against the ``sonar_truth`` reference (and ``nav2``).

    Per scene: contacts at fault no more than the reference's plus one in twenty
    runs (none with reactive people); static contacts no more than the
    reference's. Success at least 95 % over the fixed scenes, within 5 points
    of the reference's on the random worlds. Ahead of ``nav2`` on success and
    on runs with a contact at fault, with Newcombe's 95 % interval of the
    difference saying whether it is real.
    """
    ref = SONAR_TRUTH
    lines = [f'targets for {rule} (the default rule) against {ref}:']

    def verdict(ok: bool) -> str:
        return 'met' if ok else 'MISSED'

    for scene, s in summaries.items():
        n = s[rule]['runs']
        have, theirs = s[rule]['collisions_at_fault'], s[ref]['collisions_at_fault']
        allowed = 0 if pedestrians == 'reactive' else theirs + n / 20
        words = '0 (reactive people)' if pedestrians == 'reactive' else \
            f'{ref} {theirs} + {n / 20:g}'
        static, static_ref = s[rule]['collisions_static'], s[ref]['collisions_static']
        lines.append(f'  {scene}: at fault {have} <= {words}: {verdict(have <= allowed)}; '
                     f'static {static} <= {ref} {static_ref}: {verdict(static <= static_ref)}')
    fixed = [scene for scene in summaries if scene != RANDOM]
    if fixed:
        k = sum(summaries[x][rule]['success']['count'] for x in fixed)
        n = sum(summaries[x][rule]['runs'] for x in fixed)
        low, high = wilson(k, n)
        lines.append(f'  success in the fixed scenes >= 95 %: {k}/{n} = {100 * k / n:.0f} % '
                     f'({100 * low:.0f}-{100 * high:.0f}): {verdict(k >= 0.95 * n)}')
    if RANDOM in summaries:
        mine, theirs = summaries[RANDOM][rule]['success'], summaries[RANDOM][ref]['success']
        gap = 100 * (_num(theirs['rate']) - _num(mine['rate']))
        lines.append(f'  success on the random worlds within 5 points of {ref}: '
                     f'{_pct(mine)} against {_pct(theirs)}: {verdict(gap <= 5)}')
    if all('nav2' in s for s in summaries.values()):
        kinds = (('success', 'success', 1), ('runs with a contact at fault', 'runs_at_fault', -1))
        for what, key, better in kinds:
            for scene, s in summaries.items():
                d, low, high = _difference(s[rule][key], s['nav2'][key])
                d, low, high = better * d, *sorted((better * low, better * high))
                real = 'real' if low > 0 else ('worse, real' if high < 0 else 'not told apart')
                lines.append(f'  {scene}: {rule} ahead of nav2 on {what}: '
                             f'{_points(d)} points ({_points(low)} to {_points(high)}): {real}')
    return lines


def _pm(stat: dict[str, Any], digits: int = 2) -> str:
    mean, low, high = _num(stat['mean']), _num(stat['low']), _num(stat['high'])
    if not math.isfinite(mean):
        return '-'
    if not math.isfinite(low):
        return f'{mean:.{digits}f}'
    return f'{mean:.{digits}f}\u00b1{0.5 * (high - low):.{digits}f}'


def _contacts(total: int, rate: dict[str, Any]) -> str:
    return (f"{total} in {rate['count']} ({100 * _num(rate['low']):.0f}-"
            f"{100 * _num(rate['high']):.0f} %)")


def table(summaries: dict[str, dict[str, Any]]) -> str:
    """Format one scene's summaries (rule -> :func:`~.closed_loop.summarize`)."""
    head = ('rule', 'success', 'timeout', 'time s', 'SPL', 'BARN', 'static', 'at fault',
            'not at fault', 'min dist m', 'least TTC s', 'cpu s')
    rows = []
    for rule, s in summaries.items():
        name = {GROUND_TRUTH: f'{GROUND_TRUTH} (ref)', SONAR_TRUTH: f'{SONAR_TRUTH} (ref)',
                'nav2': 'nav2 (baseline)'}.get(rule, rule)
        success = s['success']
        rows.append((name, f"{success['count']}/{s['runs']} ({100 * _num(success['low']):.0f}-"
                           f"{100 * _num(success['high']):.0f} %)",
                     str(s['timeout']['count']), _pm(s['time_to_goal'], 1), _pm(s['spl']),
                     _pm(s['barn_score']), _contacts(s['collisions_static'], s['runs_static']),
                     _contacts(s['collisions_at_fault'], s['runs_at_fault']),
                     _contacts(s['collisions_not_at_fault'], s['runs_not_at_fault']),
                     f"{_num(s['min_clearance']):.2f}", _pm(s['least_ttc'], 1),
                     f"{_num(s['cpu_time_mean']):.2f}"))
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
