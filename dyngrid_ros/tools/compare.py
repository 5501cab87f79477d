"""
``dyngrid compare``: every update rule on one bag, the scene metrics side by side.

``all`` includes the ``nav2`` baseline (nav2 RangeSensorLayer's model, ported):
its row is in every comparison unless ``--rules`` leaves it out.

The bag is read once and replayed through one mapper per rule, offline on bag
time exactly as ``dyngrid process`` does (Range topics or a RosAria sonar
cloud, as there). With the ground-truth topic the scene metrics (see
:mod:`dyngrid_ros.evaluation.scene`) are compared; a bag without it (a real log) gets
the path metrics of :mod:`dyngrid_ros.evaluation.path` instead: obstacles shown
under the robot and where it has just been, occupied among known cells. Every
bag gets the echo test of :mod:`dyngrid_ros.evaluation.echo` (the last three
columns, in per cent of the fresh echoes: the map just before an echo showed
its arc occupied, showed it free, showed an obstacle on its path).
A bag of ``dyngrid simulate`` also gets the scene TSO and TSH per kind of
event (what changed: the door, a person, a box; see
:mod:`dyngrid_ros.sim.event_kinds`), as a second table and under ``kinds`` in
the JSON. Prints the tables, or JSON with ``--json``, and draws a plot with
``--plot`` (scene metrics only).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
from pathlib import Path
import sys
from typing import Any, Callable, Sequence

from dyngrid_ros.core.clock import ClockOffset
from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.bagio import bag_info, BagError, normalize_topic
from dyngrid_ros.data_io.replay import load_messages, ReadingFrame, replay_messages
from dyngrid_ros.data_io.rosaria import CloudOptions
from dyngrid_ros.evaluation.echo import EchoScorer
from dyngrid_ros.evaluation.path import PathMetrics, PathScorer
from dyngrid_ros.evaluation.scene import LatencyStats, MetricsConfig, SceneMetrics, SceneScorer
from dyngrid_ros.sim.event_kinds import EventKinds, KINDS, OTHER
from dyngrid_ros.tools import argtypes
from dyngrid_ros.tools.process import (add_config_arguments, build_config, cloud_options,
                                       make_output_directory, sonar_plan)

__all__ = ['compare', 'format_kinds_table', 'format_table', 'parse_rules', 'plot_comparison',
           'register', 'run']


def parse_rules(text: str | Sequence[str]) -> list[str]:
    """``all`` or rule names separated by commas or spaces, in the order given."""
    return argtypes.rule_names([text] if isinstance(text, str) else list(text), list(RULES))


def compare(bag: str | os.PathLike[str], rules: Sequence[str], *,
            params: Sequence[str] = (), params_file: str | None = None,
            sonar_topics: Sequence[str] | None = None, odom_topic: str | None = None,
            sonar_frames: Sequence[str] | None = None,
            truth_topic: str = '/ground_truth', metrics: MetricsConfig | None = None,
            on_rule: Callable[[str, SceneMetrics], None] | None = None,
            on_clock: Callable[[str], None] | None = None,
            sonar: CloudOptions | None = None, require_truth: bool = True,
            ) -> dict[str, SceneMetrics | PathMetrics]:
    """
    Replay ``bag`` with each rule and score it against the ground truth.

    :param params: ``NAME=VALUE`` node parameters applied to every rule.
    :param on_rule: Called after each rule with its metrics.
    :param on_clock: Called once with the line that says a steady clock offset of
        the odometry's stamps (:mod:`dyngrid_ros.core.clock`), where there is one.
    :param sonar: How the sonar comes (Range topics or a RosAria cloud).
    :param require_truth: Refuse a bag without ground truth; when False, such
        a bag is scored with the path metrics.
    :returns: Rule name -> :class:`SceneMetrics` (:class:`PathMetrics` for a
        bag without ground truth), in the order of ``rules``.
    :raises BagError: for a bad bag or (``require_truth``) one without the
        ground-truth topic.
    :raises ParamError: for a bad parameter.
    """
    configs = {rule: build_config(rule=rule, params=params, params_file=params_file,
                                  sonar_topics=sonar_topics, odom_topic=odom_topic,
                                  sonar_frames=sonar_frames)
               for rule in rules}
    truth: str | None = normalize_topic(truth_topic)
    info = bag_info(bag)
    first: MapperConfig = next(iter(configs.values()))
    if truth not in info['topics']:
        if require_truth:
            raise BagError(f'bag {bag} has no ground truth ({truth}): the scene metrics need '
                           'it (--plot draws them; without it a real log gets the path metrics)')
        truth = None
    plan = sonar_plan(first, info, truth=truth, sonar=sonar)
    messages = load_messages(bag, plan)
    kinds = EventKinds.from_bag_info(info)
    results: dict[str, SceneMetrics | PathMetrics] = {}
    for rule, config in configs.items():
        scorer = SceneScorer(metrics, kinds=kinds) if truth is not None else PathScorer()
        echoes = EchoScorer()
        clock = ClockOffset((sonar or CloudOptions()).clock, source=plan.odom,
                            receiver="the bag's time")
        for frame in replay_messages(messages, config, plan=plan, readings=True, clock=clock):
            echoes.add(frame)
            if not isinstance(frame, ReadingFrame):
                scorer.add(frame)
        results[rule] = replace(scorer.result(), echo=echoes.result())
        if on_clock is not None and clock.describe() and len(results) == 1:
            on_clock(clock.describe())
        if on_rule is not None:
            on_rule(rule, results[rule])
    return results


def _num(value: float | None, digits: int = 3) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _sec(value: float | None, events: int) -> str:
    if events == 0:
        return '-'
    return 'never' if value is None else f'{value:.2f}'


COLUMNS = ('rule', 'precision', 'recall', 'false-free', 'face recall', 'face ff', 'TSO med',
           'TSO p90', 'TSO never', 'TSH med', 'TSH p90', 'TSH never', 'supported', 'contradicted',
           'phantom')
#: The echo test's columns (:mod:`dyngrid_ros.evaluation.echo`), in per cent.
ECHO_COLUMNS = COLUMNS[-3:]
#: What the columns of :func:`format_table` mean, in one line to print under it.
TABLE_KEY = ('precision, recall, false-free: occupied cells against the truth (face: only the '
             'faces in view); TSO/TSH med, p90: seconds until the map shows an obstacle / a '
             'hole, "never" once over half (p90: a tenth) of the events never show; never: '
             'events never shown / events; supported, contradicted, phantom: % of echoes the '
             'map shows, contradicts, sees through')


def _echo_cells(m: SceneMetrics | PathMetrics) -> tuple[str, str, str]:
    e = m.echo
    if e is None:
        return ('-', '-', '-')
    return tuple('-' if v is None else f'{100.0 * v:.1f}'
                 for v in (e.supported_share, e.contradicted_share, e.phantom_share))


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ['  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(row, widths))) for row in rows]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def format_table(results: dict[str, SceneMetrics]) -> str:
    """Format the metrics as a fixed-width text table (latencies in seconds)."""
    rows = [COLUMNS]
    for rule, m in results.items():
        rows.append((rule, _num(m.occupied_precision), _num(m.occupied_recall),
                     _num(m.false_free_rate), _num(m.face_recall), _num(m.face_false_free),
                     _sec(m.tso.median, m.tso.events), _sec(m.tso.p90, m.tso.events),
                     f'{m.tso.never}/{m.tso.events}',
                     _sec(m.tsh.median, m.tsh.events), _sec(m.tsh.p90, m.tsh.events),
                     f'{m.tsh.never}/{m.tsh.events}', *_echo_cells(m)))
    return _table(rows)


def _kinds(results: dict[str, SceneMetrics]) -> list[str]:
    """List the kinds of event any rule has, moving things in :data:`KINDS` order, other last."""
    seen = {k for m in results.values() for k in m.kinds}
    return [k for k in (*KINDS, OTHER) if k in seen] + sorted(seen - {*KINDS, OTHER})


def _latency(stats: LatencyStats) -> str:
    if stats.events == 0:
        return '-'
    return f'{_sec(stats.median, stats.events)} ({stats.never}/{stats.events})'


def format_kinds_table(results: dict[str, SceneMetrics]) -> str | None:
    """
    Format the scene TSO/TSH per kind of event: median s (never/events); None if no kinds.

    A kind shows only the sides it has events of (a door opens and closes, a box
    that only leaves has TSH alone).
    """
    kinds = _kinds(results)
    columns = [(kind, side) for kind in kinds for side in ('tso', 'tsh')
               if any(m.kinds.get(kind, {}).get(side, LatencyStats()).events
                      for m in results.values())]
    if not columns:
        return None
    rows = [('rule', *(f'{kind} {side.upper()}' for kind, side in columns))]
    for rule, m in results.items():
        rows.append((rule, *(_latency(m.kinds.get(kind, {}).get(side, LatencyStats()))
                             for kind, side in columns)))
    return _table(rows)


PATH_COLUMNS = ('rule', 'footprint occ', 'footprint known', 'swept occ', 'occupied/known',
                'final occ/known', *ECHO_COLUMNS)


def format_path_table(results: dict[str, PathMetrics]) -> str:
    """Format the path metrics (no ground truth) as a fixed-width text table."""
    rows = [PATH_COLUMNS]
    for rule, m in results.items():
        rows.append((rule, _num(m.footprint_occupied_fraction), _num(m.footprint_known_fraction),
                     _num(m.swept_occupied_fraction), _num(m.occupied_fraction_of_known),
                     _num(m.final_occupied_fraction_of_known), *_echo_cells(m)))
    return _table(rows)


def results_json(bag: str | os.PathLike[str],
                 results: dict[str, SceneMetrics | PathMetrics]) -> dict[str, Any]:
    """
    Give the comparison as a JSON-able dict: ``{'bag', 'rules': {rule: metrics}}``.

    Path metrics (a bag without ground truth) come as ``{rule: {'path': ...}}``.
    """
    return {'bag': str(bag), 'rules': {
        rule: {'path': m.as_dict()} if isinstance(m, PathMetrics) else m.as_dict()
        for rule, m in results.items()}}


def plot_comparison(path: str | os.PathLike[str], results: dict[str, SceneMetrics], *,
                    title: str = '') -> Path:
    """
    Draw the comparison to a PNG: map quality; TSO/TSH medians; the share never shown.

    The latencies a rule never reaches are drawn apart, in a panel of their own
    (the share of events never shown), not as bars off the chart; where a
    median is "never", its slot in the latency panel says so. Legends sit under
    the panels, clear of the bars.
    """
    import matplotlib
    matplotlib.use('Agg', force=False)
    from matplotlib.figure import Figure
    import numpy as np

    from dyngrid_ros.evaluation.render import save_png

    path = Path(path)
    rules = list(results)
    x = np.arange(len(rules))
    fig = Figure(figsize=(13, 6.2), dpi=100, layout='constrained')
    left_fig, right_fig = fig.subfigures(1, 2, width_ratios=[1, 1.1])
    left = left_fig.subplots()
    latency_ax, never_ax = right_fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1])
    _plot_quality(left, results, rules, x)
    _plot_latency(latency_ax, never_ax, results, rules, x)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


_QUALITY = (('occupied precision', 'occupied_precision', '#4c72b0'),
            ('occupied recall', 'occupied_recall', '#55a868'),
            ('false-free rate', 'false_free_rate', '#c44e52'))
_LATENCY = (('TSO', 'tso', '#dd8452'), ('TSH', 'tsh', '#8172b3'))


def _plot_quality(ax: Any, results: dict[str, SceneMetrics], rules: list[str], x: Any) -> None:
    width = 0.8 / len(_QUALITY)
    for i, (label, attr, colour) in enumerate(_QUALITY):
        values = [getattr(results[r], attr) for r in rules]
        ax.bar(x + (i - 1) * width, [0 if v is None else v for v in values], width,
               label=label, color=colour)
    ax.set_xticks(x, rules, rotation=20)
    ax.set_ylim(0, 1)
    ax.set_ylabel('fraction of cells')
    ax.set_title('map quality (higher precision/recall, lower false-free)')
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.14), ncols=3, frameon=False)


def _plot_latency(ax: Any, never_ax: Any, results: dict[str, SceneMetrics], rules: list[str],
                  x: Any) -> None:
    finite = [v for r in rules for _, a, _ in _LATENCY
              for v in (getattr(results[r], a).median, getattr(results[r], a).p90)
              if v is not None]
    top = max(finite, default=1.0) * 1.2 or 1.0
    from matplotlib.patches import Patch
    width = 0.8 / len(_LATENCY)
    handles = []
    for i, (label, attr, colour) in enumerate(_LATENCY):
        if not any(getattr(results[r], attr).events for r in rules):
            handles.append(Patch(facecolor='none', edgecolor=colour,
                                 label=f'{label}: no events in this bag'))
            continue
        handles.append(Patch(facecolor=colour, label=label))
        shares = []
        for j, rule in enumerate(rules):
            stats = getattr(results[rule], attr)
            pos = x[j] + (i - 0.5) * width
            shares.append(stats.never / stats.events if stats.events else 0.0)
            if stats.events == 0:
                ax.text(pos, 0.02 * top, 'no events', rotation=90, ha='center', va='bottom',
                        fontsize='x-small', color='grey')
            elif stats.median is None:
                ax.text(pos, 0.02 * top, 'never', rotation=90, ha='center', va='bottom',
                        fontsize='small', color=colour, fontweight='bold')
            else:
                ax.bar(pos, stats.median, width, color=colour)
                # A median of 0 s has no bar to see: a mark at it.
                ax.plot([pos - width / 2, pos + width / 2], [stats.median] * 2, color=colour,
                        lw=2.5, solid_capstyle='butt', clip_on=False)
                if stats.p90 is None:
                    # p90 never: a dashed whisker to the top, an arrow inside the frame.
                    ax.plot([pos, pos], [stats.median, 0.96 * top], color='black', lw=1,
                            linestyle=(0, (3, 2)))
                    ax.plot([pos], [0.96 * top], marker='^', color='black', markersize=6)
                else:
                    ax.plot([pos, pos], [stats.median, stats.p90], color='black', lw=1)
                    ax.plot([pos], [stats.p90], marker='_', color='black', markersize=9,
                            clip_on=False)
        bars = never_ax.bar(x + (i - 0.5) * width, shares, width, color=colour)
        for bar, rule in zip(bars, rules):
            stats = getattr(results[rule], attr)
            if stats.events:
                never_ax.annotate(f'{stats.never}/{stats.events}', (bar.get_x() + width / 2,
                                  bar.get_height()), xytext=(0, 2), textcoords='offset points',
                                  ha='center', va='bottom', fontsize='x-small')
    ax.set_ylim(0, top)
    ax.set_ylabel('seconds')
    ax.set_title('scene TSO / TSH: time until the map agrees\n'
                 '(bar: median, whisker: p90, dashed to ^: p90 never; "never": the median)',
                 fontsize='medium')
    never_ax.set_ylim(0, 1.25)
    never_ax.set_yticks([0, 0.5, 1])
    never_ax.set_ylabel('never shown\n(share of events)')
    never_ax.set_xticks(x, rules, rotation=20)
    never_ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.32), ncols=2,
                    frameon=False)


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write ``data`` as indented JSON, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.partial-{os.getpid()}')
    try:
        tmp.write_text(json.dumps(data, indent=2) + '\n')
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'compare', help='run every update rule on one bag and compare the scene metrics',
        description=' '.join(__doc__.split()))
    parser.add_argument('bag', help='rosbag2 directory with the sonar topics, odom and '
                                    '/ground_truth (e.g. from dyngrid simulate), or a real '
                                    'log (rosbag2 or ROS 1 bag, e.g. RosAria) without it')
    parser.add_argument('--rules', nargs='+', default=['all'], metavar='RULE',
                        help=f'the rules to compare, separated by spaces or commas (default '
                        f'all: {", ".join(RULES)}; nav2 is nav2 RangeSensorLayer\'s model, '
                        'ported, a baseline)')
    add_config_arguments(parser, with_rule=False)
    parser.add_argument('--json', nargs='?', const='-', default=None, metavar='FILE',
                        help='print JSON instead of the table (or write it to FILE)')
    parser.add_argument('--plot', metavar='FILE.png', help='draw the comparison to a PNG')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rules = parse_rules(args.rules)
    argtypes.check_ring_order(args.sonar_topics, args.any_order)
    if args.plot and Path(args.plot).suffix.lower() != '.png':
        raise ParamError(f'--plot {args.plot} must end in .png')
    try:
        for option, path in (('--json', args.json), ('--plot', args.plot)):
            if path not in (None, '-'):
                make_output_directory(option, path)
        results = compare(args.bag, rules, params=args.param, params_file=args.params_file,
                          sonar_topics=args.sonar_topics, odom_topic=args.odom_topic,
                          sonar_frames=args.sonar_frames, on_clock=_say_clock,
                          truth_topic=args.truth_topic, sonar=cloud_options(args),
                          require_truth=bool(args.plot))
        _report(args, results)
    except BagError as error:
        print(f'dyngrid compare: error: {error}', file=sys.stderr)
        return 1
    return 0


def _save(path: str, save: Callable[[], Any]) -> None:
    """Write one output: a failure is one line naming it."""
    try:
        save()
    except OSError as error:
        raise BagError(f'cannot write {path}: {error.strerror or error}') from None


def _say_clock(line: str) -> None:
    # On stderr: stdout may be the JSON (--json -).
    print(f'{line} (--clock receive refuses them)', file=sys.stderr)


def _report(args: argparse.Namespace, results: dict[str, Any]) -> None:
    data = results_json(args.bag, results)
    path_only = all(isinstance(m, PathMetrics) for m in results.values())
    if args.json == '-':
        print(json.dumps(data, indent=2))
    elif path_only:
        print(f'{args.bag}: no ground truth; path metrics per rule (fractions of cells: '
              f'occupied under the robot, on its last 2 s of path, among known cells)')
        print(format_path_table(results))
        if args.json:
            _save(args.json, lambda: write_json(args.json, data))
            print(f'{args.json}: written')
    else:
        print(f'{args.bag}: scene metrics per rule (latencies in s; never/events)')
        print(format_table(results))
        print(TABLE_KEY)
        by_kind = format_kinds_table(results)
        if by_kind is not None:
            print('\nscene TSO/TSH per kind of event: median s (never/events)')
            print(by_kind)
        if args.json:
            _save(args.json, lambda: write_json(args.json, data))
            print(f'{args.json}: written')
    if args.plot:
        _save(args.plot, lambda: plot_comparison(args.plot, results, title=str(args.bag)))
        if args.json != '-':
            print(f'{args.plot}: written')
