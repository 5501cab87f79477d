"""
``dyngrid bench``: how fast the pipeline runs, per rule.

The scenario is the default configuration (a 10 m window at 0.05 m, the Pioneer
ring, 30 degree cones, 5 m maximum range) with the robot driving and turning,
odometry at 10 Hz and the ring firing at its real rate. Ranges are a realistic
indoor mix (walls between 0.3 and 5 m, some readings with no echo), and a
second run uses only 5 m echoes, the worst case. The figures:

- ``readings_per_s``: readings through the whole pipeline (pose, scroll,
  cone, update) per second of wall time; ``reading_us_p50`` and
  ``reading_us_p99``: time of one reading; ``readings_per_s_5m`` and
  ``reading_us_p50_5m`` for the 5 m run;
- ``scroll_us``: one-cell scroll of the window (median; the window moves in
  its buffer and a strip of cells is reset); ``recentre_us`` the slow one-cell
  scroll, which copies the window back to the buffer's centre once every
  ``recentre_every`` cells (median of those);
- ``forget_us``: one forgetting step over the window with every cell known
  (median; the worst case);
- ``publish_us``: producing the published int8 grid right after a
  forgetting step (median; the rule keeps every cell's published value, so
  this is a copy of the window); ``publish_unchanged_us`` the same when no
  cell changed since the last one;
- ``cone_us_p50`` and ``update_us_p50``: where a reading's time goes, the
  cone model alone and the rule's update alone (empty cells and arc in one
  call, as the mapper makes it; median over the mix);
  ``cone_update_us_p50_5m`` the two together for a 5 m echo (median);
  ``cells_per_reading`` how many cells a reading of the mix touches;
- ``update_2600_us_p50``: one rule update of 2,600 distinct cells on a
  200 x 200 grid (median); ``forget_200x200_us``: forgetting on that grid,
  every cell known.

The nav2 baseline (nav2 RangeSensorLayer's model, ported) has no cone or
cell update of ours to time: ``dyngrid process BAG --rule nav2 --bench``
measures it on a bag.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Callable

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.mapper import Mapper
from dyngrid_ros.core.ring import PIONEER_FOV, PIONEER_MAX_RANGE, PIONEER_MIN_RANGE
from dyngrid_ros.core.rules import CELL_RULES, make_rule, RULES
from dyngrid_ros.evaluation.dynamics import cell_rule_class
from dyngrid_ros.tools import argtypes
import numpy as np

__all__ = ['bench_rule', 'missed_targets', 'register', 'run', 'TARGETS']

#: The figures to reach, checked in the text output.
TARGETS = {
    'readings_per_s': ('>=', 20000.0),
    'publish_us': ('<=', 500.0),
    'scroll_us': ('<=', 500.0),
    'recentre_us': ('<=', 500.0),
    'update_2600_us_p50': ('<=', 50.0),
    'forget_200x200_us': ('<=', 1000.0),
}

_PERIOD = 0.02          # the ring fires two transducers every 40 ms: 50 readings/s
_ODOM_PERIOD = 0.1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'bench', help='measure the speed of the pipeline, per rule',
        description=__doc__.split('\n\n', 1)[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object keyed by rule name')
    parser.add_argument('--rules', nargs='+', metavar='RULE', default=None,
                        help='rules to measure, separated by spaces or commas (default: all '
                        f'of {", ".join(CELL_RULES)}; '
                        'nav2: see dyngrid process --bench)')
    parser.add_argument('--readings', type=int, default=4000, metavar='N',
                        help='readings per rule and run (default 4000)')
    parser.add_argument('--seed', type=int, default=1,
                        help='random seed of the ranges (default 1)')
    parser.add_argument('--live', nargs=argparse.REMAINDER, default=None, metavar='ARGS',
                        help='measure the live node instead (dyngrid_ros.tools.live_bench); '
                             'the remaining arguments go to it')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print a table, or JSON with ``--json``."""
    if args.live is not None:
        return _live(args)
    for name in argtypes.split_names(args.rules or []):
        if name in RULES and name not in CELL_RULES:
            cell_rule_class(name)              # the nav2 baseline: where it is measured
    names = argtypes.rule_names(args.rules, list(CELL_RULES)) if args.rules else list(CELL_RULES)
    if args.readings < 100:
        print(f'dyngrid bench: error: --readings={args.readings} is too few: expected >= 100',
              file=sys.stderr)
        return 2
    results = {name: bench_rule(name, readings=args.readings, seed=args.seed)
               for name in names}
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        _print_table(results)
    return 0


def _live(args: argparse.Namespace) -> int:
    try:
        from dyngrid_ros.tools import live_bench
    except ImportError as error:
        print(f'dyngrid bench --live: not available ({error}); the live benchmark lives in '
              'dyngrid_ros/tools/live_bench.py', file=sys.stderr)
        return 2
    return int(live_bench.run(args) or 0)


# -- the measurements -----------------------------------------------------------


def _times_us(fn: Callable[[], Any], repeat: int) -> np.ndarray:
    times = []
    clock = time.perf_counter_ns
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return np.array(times) / 1000.0


def _median_us(fn: Callable[[], Any], repeat: int) -> float:
    return float(np.median(_times_us(fn, repeat)))


def _median_after_us(before: Callable[[], Any], fn: Callable[[], Any], repeat: int) -> float:
    """Median time of ``fn``, each time right after an untimed ``before``."""
    times = []
    for _ in range(repeat):
        before()
        t0 = time.perf_counter_ns()
        fn()
        times.append((time.perf_counter_ns() - t0) / 1000.0)
    return float(np.median(times))


def _scenario(n: int, seed: int, five_metres: bool) -> tuple[np.ndarray, np.ndarray]:
    """Ranges and sensor indices of ``n`` readings."""
    rng = np.random.default_rng(seed)
    sensors = np.arange(n) % 16
    if five_metres:
        ranges = np.full(n, 5.0 - 1e-3)
    else:
        # An indoor mix: walls anywhere in range, more of them near, 15 % no echo.
        ranges = PIONEER_MIN_RANGE + 0.2 + rng.triangular(0.0, 0.0, 4.7, n)
        ranges[rng.random(n) < 0.15] = PIONEER_MAX_RANGE
    return ranges, sensors


def _drive(mapper: Mapper, ranges: np.ndarray, sensors: np.ndarray,
           t_start: float) -> tuple[np.ndarray, float, float, float]:
    """Feed readings with odometry of a robot driving and turning; time each reading."""
    clock = time.perf_counter_ns
    times = np.empty(len(ranges), np.int64)
    v, w = 0.5, 0.4                     # m/s and rad/s: a wide circle
    next_odom = t_start
    t = t_start
    add_range, add_odometry = mapper.add_range, mapper.add_odometry
    fov, lo, hi = PIONEER_FOV, PIONEER_MIN_RANGE, PIONEER_MAX_RANGE
    wall0 = clock()
    cpu0 = time.thread_time_ns()
    for i in range(len(ranges)):
        t = t_start + i * _PERIOD
        while next_odom <= t + 1e-9:
            yaw = w * next_odom
            add_odometry(next_odom, v / w * math.sin(yaw), v / w * (1.0 - math.cos(yaw)), yaw)
            next_odom += _ODOM_PERIOD
        t0 = clock()
        add_range(t, int(sensors[i]), float(ranges[i]), field_of_view=fov, min_range=lo,
                  max_range=hi)
        times[i] = clock() - t0
    wall = (clock() - wall0) / 1e9
    cpu = (time.thread_time_ns() - cpu0) / 1e9
    return times, wall, cpu, t


def bench_rule(name: str, *, readings: int = 4000, seed: int = 1,
               rounds: int = 3) -> dict[str, float]:
    """
    Measure every figure of one rule (see the module's docstring).

    The machine may be shared: throughput is the best of ``rounds`` runs (as
    ``timeit`` does), and ``cpu_readings_per_s`` counts this thread's CPU time
    only, which other processes do not inflate.
    """
    out: dict[str, float] = {}
    mapper = Mapper(MapperConfig(rule=name))
    t = 0.0
    for label, five in (('', False), ('_5m', True)):
        ranges, sensors = _scenario(readings, seed, five)
        # A warm-up lap fills the grid.
        _, _, _, t = _drive(mapper, ranges[:500], sensors[:500], t)
        best = None
        for _ in range(rounds):
            times, wall, cpu, t = _drive(mapper, ranges, sensors, t + _PERIOD)
            if best is None or wall < best[1]:
                best = (times, wall, cpu)
        times, wall, cpu = best
        us = times / 1000.0
        out['readings_per_s' + label] = readings / wall
        out['reading_us_p50' + label] = float(np.percentile(us, 50))
        if not label:
            out['cpu_readings_per_s'] = readings / cpu
            out['reading_us_p99'] = float(np.percentile(us, 99))
            out['reading_us_mean'] = float(us.mean())
            # A Pioneer ring gives 50 readings/s: the share of one core that takes.
            out['pioneer_core_share'] = 50.0 * float(us.mean()) * 1e-6
    out['cells_per_reading'] = _mean_cells(mapper, readings, seed)
    grid = mapper.grid
    # One-cell scrolls in one direction: most move the window inside its buffer
    # and reset a strip; every `margin`-th copies the window back to the centre.
    plain, recentring = [], []
    clock = time.perf_counter_ns
    for _ in range(8 * grid.margin):
        before = grid.recentres
        t0 = clock()
        grid.shift(1, 0)
        took = (clock() - t0) / 1000.0
        (recentring if grid.recentres != before else plain).append(took)
    out['scroll_us'] = float(np.median(plain + recentring))
    out['recentre_us'] = float(np.median(recentring))
    out['recentre_every'] = float(grid.margin)
    out['scroll_rows_us'] = _median_us(lambda: grid.shift(0, 1), 4 * grid.margin)
    out['forget_us'] = _forget_us(grid.rule, mapper.forget, 20)
    out['publish_us'] = _median_after_us(mapper.forget, mapper.occupancy, 200)
    out['publish_unchanged_us'] = _median_us(mapper.occupancy, 200)
    out['belief_us'] = _median_us(mapper.rule.belief, 200)
    out['cone_us_p50'], out['update_us_p50'], _ = _cone_and_update_us(mapper, readings, seed)
    _, _, out['cone_update_us_p50_5m'] = _cone_and_update_us(mapper, readings, seed,
                                                             five_metres=True)
    out.update(_rule_figures(name, seed))
    out['cells'] = float(grid.n * grid.n)
    return {k: round(v, 3) for k, v in out.items()}


def _mean_cells(mapper: Mapper, n: int, seed: int) -> float:
    """Cells one reading of the mix touches, on average."""
    ranges, _ = _scenario(min(n, 1000), seed, False)
    sonar = mapper.sonar
    half = 0.5 * mapper.grid.side * mapper.grid.resolution
    total = 0
    for i, r in enumerate(ranges):
        echo = r < PIONEER_MAX_RANGE
        fp = sonar.footprint(half, half, 0.1 * i, float(r), PIONEER_FOV,
                             max_range=PIONEER_MAX_RANGE, echo=echo)
        total += len(fp.empty) + len(fp.arc)
    return total / len(ranges)


def _cone_and_update_us(mapper: Mapper, n: int, seed: int, *,
                        five_metres: bool = False) -> tuple[float, float, float]:
    """Median times of the cone model, of the rule's update, and of both, per reading."""
    ranges, _ = _scenario(min(n, 2000), seed, five_metres)
    sonar, half, rule = mapper.sonar, 0.5 * mapper.grid.side * mapper.grid.resolution, mapper.rule
    clock = time.perf_counter_ns
    cone, update = [], []
    for i, r in enumerate(ranges):
        echo = r < PIONEER_MAX_RANGE
        t0 = clock()
        cells, obs, _ = sonar.observations(half + 0.1, half - 0.07, 0.1 * i, float(r),
                                           PIONEER_FOV, max_range=PIONEER_MAX_RANGE, echo=echo,
                                           shown=rule.published if echo else None)
        t1 = clock()
        rule.update(cells, obs)             # the empty cells and the arc, as the mapper does
        t2 = clock()
        cone.append(t1 - t0)
        update.append(t2 - t1)
    both = np.add(cone, update)
    return tuple(float(np.median(t)) / 1000.0 for t in (cone, update, both))


def _rule_figures(name: str, seed: int) -> dict[str, float]:
    """Give the kernel figures: one 2,600-cell update and forgetting on 200 x 200 cells."""
    rng = np.random.default_rng(seed)
    rule = make_rule(name, 200 * 200)
    picks = [np.sort(rng.choice(200 * 200, 2600, replace=False)) for _ in range(50)]
    for cells in picks[:10]:
        rule.update(cells, 1.0)
    signs = iter(range(10**9))

    def one() -> None:
        k = next(signs)
        rule.update(picks[k % 50], -1.0 if k % 3 else 1.0)

    figures = {'update_2600_us_p50': _median_us(one, 400)}
    figures['forget_200x200_us'] = _forget_us(rule, rule.forget, 20)
    return figures


def _forget_us(rule: Any, forget: Callable[[], Any], repeat: int) -> float:
    """
    Time ``forget`` with every cell of ``rule`` known (median), the worst case.

    Before each step every cell gets a reading again (untimed): forgetting
    repeatedly on its own would soon return the cells to unknown, which costs
    some rules nothing and would flatter them.
    """
    cells = np.arange(rule.n_cells)
    times = []
    for k in range(repeat):
        rule.update(cells, 1.0 if k % 2 else -1.0)
        t0 = time.perf_counter_ns()
        forget()
        times.append((time.perf_counter_ns() - t0) / 1000.0)
    return float(np.median(times))


def _print_table(results: dict[str, dict[str, float]]) -> None:
    columns = [('readings_per_s', 'readings/s', '{:>10.0f}'),
               ('reading_us_p50', 'p50 us', '{:>7.1f}'),
               ('reading_us_p99', 'p99 us', '{:>7.1f}'),
               ('readings_per_s_5m', '5m rd/s', '{:>8.0f}'),
               ('scroll_us', 'scroll us', '{:>9.1f}'),
               ('recentre_us', 'recentre', '{:>8.1f}'),
               ('forget_us', 'forget us', '{:>9.1f}'),
               ('publish_us', 'publish us', '{:>10.1f}'),
               ('update_2600_us_p50', 'upd2600 us', '{:>10.1f}'),
               ('forget_200x200_us', 'fgt200 us', '{:>9.1f}')]
    header = f'{"rule":<14}' + ' '.join(
        f'{title:>{len(fmt.format(0))}}' for _, title, fmt in columns)
    print('dyngrid bench: default configuration (10 m at 0.05 m, Pioneer ring, 30 deg, 5 m), '
          'robot driving and turning')
    print(header)
    for name, figures in results.items():
        print(f'{name:<14}' + ' '.join(fmt.format(figures[key]) for key, _, fmt in columns))
    print('where a reading goes (median us): cone model | rule update | the rest '
          '(pose, scroll, bookkeeping); cells per reading; CPU-time readings/s; cone and '
          'updates of a 5 m echo')
    for name, f in results.items():
        rest = f['reading_us_p50'] - f['cone_us_p50'] - f['update_us_p50']
        print(f'{name:<14}{f["cone_us_p50"]:>8.1f} {f["update_us_p50"]:>8.1f} {rest:>8.1f}'
              f'{f["cells_per_reading"]:>10.0f}{f["cpu_readings_per_s"]:>10.0f}'
              f'{f["cone_update_us_p50_5m"]:>8.1f}')
    print('targets: ' + ', '.join(f'{k} {op} {v:g}' for k, (op, v) in TARGETS.items()))
    missed = missed_targets(results)
    print('all targets met' if not missed else 'missed: ' + '; '.join(missed))


def missed_targets(results: dict[str, dict[str, float]]) -> list[str]:
    """Say which figures of :data:`TARGETS` miss their target, as ``rule key=value (target)``."""
    missed = []
    for name, figures in results.items():
        for key, (op, value) in TARGETS.items():
            if key not in figures:
                continue
            ok = figures[key] >= value if op == '>=' else figures[key] <= value
            if not ok:
                missed.append(f'{name} {key}={figures[key]:g} (target {op} {value:g})')
    return missed
